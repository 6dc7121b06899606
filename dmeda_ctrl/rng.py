"""The one random generator of a run.

Every stochastic routine of the toolbox takes a ``seed`` (an int, ``None`` or an existing
:class:`numpy.random.Generator`), makes one generator with :func:`make_rng` and passes it down.
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError

__all__ = ["make_rng"]


def make_rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    """The run's generator: a Generator passes through; a non-negative int (or None) seeds a new one.

    Parameters
    ----------
    seed : int, numpy.random.Generator or None
        A seed (``None``: fresh OS entropy, not reproducible) or an existing generator.

    Returns
    -------
    numpy.random.Generator
        The same integer seed gives the same numbers.

    Raises
    ------
    ConfigError
        *seed* is negative, a bool or not an integer.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng(seed)
