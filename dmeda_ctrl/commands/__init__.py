"""Implementations of the ``dmeda`` subcommands (one module per subcommand).

Shared helpers for command modules live here: loading the ``--config`` file.
"""

from __future__ import annotations

import argparse

from ..config import Config, default_config, load_config

__all__ = ["config_from_args"]


def config_from_args(args: argparse.Namespace) -> Config:
    """The :class:`~dmeda_ctrl.config.Config` selected by ``--config`` (default if absent).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    Config
        The loaded file's configuration, or :func:`~dmeda_ctrl.config.default_config`.
    """
    path = getattr(args, "config", None)
    return load_config(path) if path else default_config()
