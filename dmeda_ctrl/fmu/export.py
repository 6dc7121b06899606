"""Public export functions: the plant FMU and the closed-loop FMU.

``fmi=3`` writes FMI 3.0 Model Exchange, ``fmi=2`` FMI 2.0 Co-Simulation (fixed-step RK4
inside the FMU). Every FMU is validated with ``fmpy.validation.validate_fmu`` after it is
written (problems raise :class:`~dmeda_ctrl.errors.FMUError`) and written atomically.
"""

from __future__ import annotations

import os

from dmeda_ctrl.config import Config, RobotParameters, default_config

from .build import DEFAULT_FIXED_STEP, ExportResult, export_spec
from .spec import closed_loop_spec, plant_spec

__all__ = ["export_plant_fmu", "export_closed_loop_fmu", "build_closed_loop"]


def export_plant_fmu(
    path: str | os.PathLike[str],
    params: RobotParameters | None = None,
    fmi: int = 3,
    fixed_step: float = DEFAULT_FIXED_STEP,
    initial_state=(0.0, 0.0, 0.0, 0.0, 0.0),
) -> ExportResult:
    """Export the robot plant (DESIGN.md §3, variables of §9) as an FMU.

    Parameters
    ----------
    path : path
        Target ``.fmu`` file.
    params : RobotParameters, optional
        Defaults of the tunable parameters.
    fmi : {3, 2}
        3: FMI 3.0 Model Exchange (default); 2: FMI 2.0 Co-Simulation.
    fixed_step : float
        Internal RK4 step of the Co-Simulation FMU [s].
    initial_state : 5 floats
        Start values of x, y, theta, v, omega.
    """
    spec = plant_spec(params, initial_state)
    return export_spec(spec, path, fmi=fmi, kind="plant", fixed_step=fixed_step)


def build_closed_loop(reference="circle", config: Config | None = None, disturbance="constant"):
    """The native closed loop the closed-loop FMU is generated from."""
    from dmeda_ctrl.models.closed_loop import closed_loop

    return closed_loop(config or default_config(), reference=reference, disturbance_spec=disturbance)


def export_closed_loop_fmu(
    path: str | os.PathLike[str],
    reference="circle",
    config: Config | None = None,
    fmi: int = 3,
    disturbance="constant",
    fixed_step: float = DEFAULT_FIXED_STEP,
    x0=None,
    stop_time: float | None = None,
    loop=None,
) -> ExportResult:
    """Export the DME-DA closed loop with its reference as one FMU.

    Parameters
    ----------
    path : path
        Target ``.fmu`` file.
    reference : {"line", "circle"}, path or Reference
        Reference trajectory; a planned trajectory file (``dmeda-reference`` JSON) is
        compiled into the FMU as a linear-interpolation table.
    config : Config, optional
        Robot parameters and gains (defaults of the tunable FMU parameters).
    fmi : {3, 2}
        3: FMI 3.0 Model Exchange; 2: FMI 2.0 Co-Simulation.
    disturbance : {"constant", "none", "square"}
        Disturbance of the plant inside the loop.
    loop : ClosedLoop, optional
        Use this closed loop instead of building one from the other arguments.
    """
    loop = loop or build_closed_loop(reference, config, disturbance)
    spec = closed_loop_spec(loop, x0=x0, stop_time=stop_time)
    return export_spec(spec, path, fmi=fmi, kind="closed-loop", fixed_step=fixed_step)
