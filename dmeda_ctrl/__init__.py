"""dmeda_ctrl: a control-engineering toolbox on CasADi.

DE-MMACO path planning on 2D/3D grids, the DME-DA tracking controller (Kanayama
kinematic law, dynamic controller, Extended State Observer), exact linearisation and
frequency-domain analysis with python-control, FMU export/co-simulation with FMPy, and
reproduction of the source paper's experiments.

Subpackages: :mod:`dmeda_ctrl.models`, :mod:`dmeda_ctrl.planners`,
:mod:`dmeda_ctrl.analysis`.
"""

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
