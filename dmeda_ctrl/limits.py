"""Resource limits, checked before anything is allocated.

Every request whose size the user controls — simulation samples, map cells, bytes of an
input file or of an FMU archive — is checked against a named limit first.  A request over
the limit raises :class:`~dmeda_ctrl.errors.LimitError` (exit status 2 from the CLI) whose
one-line message names the limit and the environment variable that raises it::

    check_limit("samples", n_steps, "the simulation of 1e7 s at dt = 1e-3 s")
    # LimitError: the simulation of 1e7 s at dt = 1e-3 s needs 1e+10 samples, more than the
    # limit of 5e+07 (set DMEDA_MAX_SAMPLES to raise it)

Limits (defaults sized for a workstation; each raised by its variable):

============  ==========================  ==============================================
name          variable                    default
============  ==========================  ==============================================
samples       ``DMEDA_MAX_SAMPLES``       5e7 time samples of one simulation / sweep run
cells         ``DMEDA_MAX_CELLS``         5e7 cells of a grid map
input_bytes   ``DMEDA_MAX_INPUT_BYTES``   256 MiB read from one input file
fmu_bytes     ``DMEDA_MAX_FMU_BYTES``     1 GiB uncompressed content of one FMU archive
fmu_ratio     ``DMEDA_MAX_FMU_RATIO``     200: uncompressed / compressed size of an FMU member
batch         ``DMEDA_MAX_BATCH``         1e6 runs of one batch or sweep
population    ``DMEDA_MAX_POPULATION``    1e6 individuals × dimensions of an optimiser
workers       ``DMEDA_MAX_WORKERS``       64 worker processes or threads of one pool
============  ==========================  ==============================================
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .errors import ConfigError, LimitError
from .registry import Registry

__all__ = ["Limit", "LIMITS", "limit_value", "check_limit"]


@dataclass(frozen=True)
class Limit:
    """A named resource limit.

    Parameters
    ----------
    name : str
        Registry name.
    variable : str
        Environment variable that overrides the default.
    default : int
        Default value.
    unit : str
        What is counted (``"samples"``, ``"bytes"``...), for messages.
    """

    name: str
    variable: str
    default: int
    unit: str


#: Every limit of the toolbox by name.
LIMITS: Registry[Limit] = Registry("limit")
for _limit in (
    Limit("samples", "DMEDA_MAX_SAMPLES", 50_000_000, "samples"),
    Limit("cells", "DMEDA_MAX_CELLS", 50_000_000, "cells"),
    Limit("input_bytes", "DMEDA_MAX_INPUT_BYTES", 256 * 2**20, "bytes"),
    Limit("fmu_bytes", "DMEDA_MAX_FMU_BYTES", 2**30, "bytes"),
    Limit("fmu_ratio", "DMEDA_MAX_FMU_RATIO", 200, "times the compressed size"),
    Limit("batch", "DMEDA_MAX_BATCH", 1_000_000, "runs"),
    Limit("population", "DMEDA_MAX_POPULATION", 1_000_000, "individuals x dimensions"),
    Limit("workers", "DMEDA_MAX_WORKERS", 64, "workers"),
):
    LIMITS.register(_limit.name, _limit)


def limit_value(name: str) -> int:
    """The current value of limit *name* (its environment variable, else the default).

    Parameters
    ----------
    name : str
        A name of :data:`LIMITS`.

    Returns
    -------
    int
        The limit in force for this process.
    """
    lim = LIMITS[name]
    env = os.environ.get(lim.variable)
    if env is None or env.strip() == "":
        return lim.default
    try:
        value = int(float(env))
    except ValueError:
        raise ConfigError(f"{lim.variable} must be a number, got {env!r}") from None
    if value < 1:
        raise ConfigError(f"{lim.variable} must be >= 1, got {env!r}")
    return value


def check_limit(name: str, requested: float, what: str) -> None:
    """Raise :class:`LimitError` if *requested* exceeds limit *name*.

    Parameters
    ----------
    name : str
        A name of :data:`LIMITS`.
    requested : float
        The size asked for (may be huge or ``inf``; it is never allocated).
    what : str
        What asks for it (``"--duration 1e7 at --dt 1e-3"``), for the message.
    """
    lim = LIMITS[name]
    value = limit_value(name)
    if not requested <= value:  # also catches NaN
        raise LimitError(
            f"{what} needs {requested:.3g} {lim.unit}, more than the limit of {value:.3g} "
            f"(set {lim.variable} to raise it)"
        )
