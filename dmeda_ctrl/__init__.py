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

The entry points a user calls are importable from here, ``import dmeda_ctrl as dc``::

    dc.LagrangianSystem, dc.design_eso, dc.adrc_controller   # models of any system
    dc.closed_loop, dc.simulate                              # the robot's closed loop
    dc.load_map, dc.planner, dc.minimize                     # planning and optimisation
    dc.linearise, dc.stability_margins, dc.loop_analysis     # analysis
    dc.export_model, dc.System, dc.cosimulate                # FMUs and co-simulation

They are imported on first use (so ``import dmeda_ctrl`` and ``dmeda --help`` load neither
CasADi nor python-control); the configuration classes and the exceptions are imported
eagerly.  Each name is documented in the module that defines it.
"""

from pathlib import Path as _Path

from . import _checkout
from ._lazy import lazy_exports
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

#: Entry points, imported on first use: name -> module (relative to this package).
_ENTRY_POINTS = {
    # models of any system, and the robot's closed loop
    "LagrangianSystem": "models.lagrange",
    "MechanicalModel": "models.mechanics",
    "design_eso": "models.eso",
    "adrc_controller": "models.adrc",
    "ADRCLoop": "models.adrc",
    "plant_model": "models.plant",
    "closed_loop": "models.tracking_loop",
    "ClosedLoop": "models.tracking_loop",
    "ClosedLoopOptions": "models.tracking_loop",
    "line_reference": "models.reference",
    "circle_reference": "models.reference",
    "load_reference": "models.reference",
    "simulate": "models.simulation",
    "simulate_batch": "models.batch",
    "SimulationResult": "models.results",
    "ReferenceTable": "reference_table",
    # planning and optimisation
    "load_map": "planners.mapio",
    "PlanningProblem": "planners.base",
    "planner": "planners.base",
    "trajectory_from_path": "planners.trajectory",
    "minimize": "optim.base",
    # analysis
    "linearise": "analysis.linearisation",
    "stability": "analysis.stability_analysis",
    "stability_margins": "analysis.stability_analysis",
    "loop_analysis": "analysis.loops",
    "analyse_observer": "analysis.observer",
    "robustness_study": "analysis.robustness",
    "write_report": "analysis.report",
    # FMUs and co-simulation
    "export_model": "fmu.export",
    "export_plant_fmu": "fmu.export",
    "export_closed_loop_fmu": "fmu.export",
    "simulate_with_fmpy": "fmu.simulate",
    "System": "fmu.system",
    "SystemOptions": "fmu.system",
    "FMUBlock": "fmu.blocks",
    "NativeBlock": "fmu.native",
    "cosimulate": "fmu.master",
    "load_system": "fmu.systemfile",
}
_lazy_names, __getattr__, __dir__ = lazy_exports(__name__, _ENTRY_POINTS)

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
__all__ += _lazy_names
