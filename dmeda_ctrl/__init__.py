"""dmeda_ctrl: a control-engineering toolbox on CasADi.

DE-MMACO path planning on 2D/3D grids, the DME-DA tracking controller (Kanayama
kinematic law, dynamic controller, Extended State Observer), exact linearisation and
frequency-domain analysis with python-control, FMU export/co-simulation with FMPy, and
reproduction of the source paper's experiments.

Subpackages: :mod:`dmeda_ctrl.models`, :mod:`dmeda_ctrl.planners`,
:mod:`dmeda_ctrl.analysis`, :mod:`dmeda_ctrl.optim`, :mod:`dmeda_ctrl.fmu`.

Importing the package in a source checkout maps the top-level ``models/``, ``planners/``
and ``analysis/`` folders to ``dmeda_ctrl.models`` … as the build does
(:mod:`dmeda_ctrl._checkout`); it touches no file (the planners point numba's on-disk cache
at the toolbox's user cache folder when they first import numba,
:func:`dmeda_ctrl.cache.configure_numba`).
"""

from pathlib import Path as _Path

from . import _checkout
from ._version import __version__
from .config import (
    Config,
    DynamicGains,
    ESOGains,
    KinematicGains,
    RobotParameters,
    default_config,
    load_config,
)
from .errors import (
    AnalysisError,
    BenchmarkError,
    ConfigError,
    DmedaError,
    FMUError,
    MapError,
    ModelError,
    PlanningError,
    ReferenceFileError,
    SimulationError,
)

_checkout.install(__name__, _Path(__file__).parent)

__all__ = [
    "__version__",
    "Config",
    "RobotParameters",
    "KinematicGains",
    "DynamicGains",
    "ESOGains",
    "default_config",
    "load_config",
    "DmedaError",
    "ConfigError",
    "MapError",
    "ModelError",
    "ReferenceFileError",
    "AnalysisError",
    "PlanningError",
    "SimulationError",
    "FMUError",
    "BenchmarkError",
]
