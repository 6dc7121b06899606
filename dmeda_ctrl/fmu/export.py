"""Public export functions: any CasADi model, the plant, the closed loop and the controller.

Every exporter writes FMI 3.0 or 2.0, Model Exchange or Co-Simulation (fixed-step RK4
inside, :func:`dmeda_ctrl.models.integrators.rk4_expr`), with directional derivatives
from CasADi's AD, units in the modelDescription and the C sources in the archive.  Every
FMU is validated with ``fmpy.validation.validate_fmu`` after it is written (problems
raise :class:`~dmeda_ctrl.errors.FMUError`) and written atomically.

The plant, closed-loop and controller exporters are users of the same path as
:func:`export_model`: a :class:`~.spec.ModelSpec` built from the models' layouts
(:mod:`.robot`).
"""

from __future__ import annotations

import difflib
import inspect
import os
import re
import sys
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca

from dmeda_ctrl.config import Config, RobotParameters, default_config
from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.io import read_text_file
from dmeda_ctrl.models.closed_loop import ClosedLoop, closed_loop

from .build import DEFAULT_FIXED_STEP, ExportResult, export_spec
from .ode import NamedSignals, model_spec
from .robot import closed_loop_spec, controller_spec, plant_spec

__all__ = [
    "export_model",
    "export_plant_fmu",
    "export_closed_loop_fmu",
    "export_controller_fmu",
    "build_closed_loop",
    "load_model",
    "MODEL_KEYS",
]

#: Keys a model file's function may return in a dict (the keyword arguments of export_model).
MODEL_KEYS = (
    "ode",
    "states",
    "inputs",
    "parameters",
    "outputs",
    "start",
    "units",
    "step",
    "identifier",
    "description",
    "start_time",
    "stop_time",
)


def _identifier_from(path: str | os.PathLike[str]) -> str:
    stem = re.sub(r"\W", "_", Path(path).stem, flags=re.ASCII) or "model"
    return stem if not stem[0].isdigit() else f"m_{stem}"


def export_model(
    ode: Any,
    path: str | os.PathLike[str],
    *,
    fmi: Any = "3.0",
    interface: str = "me",
    states: NamedSignals | None = None,
    inputs: NamedSignals | None = None,
    parameters: NamedSignals | None = None,
    outputs: Any = None,
    start: Mapping[str, float] | None = None,
    units: Mapping[str, str] | None = None,
    step: float | None = None,
    identifier: str | None = None,
    description: str = "",
    start_time: float = 0.0,
    stop_time: float = 10.0,
) -> ExportResult:
    """Export any CasADi model ``ode(x, u, p) -> xdot`` as a validated FMU.

    Parameters
    ----------
    ode : casadi.Function or model object
        ``casadi.Function('ode', [x, u, p], [xdot])`` (a first scalar input ``t`` makes it
        time-varying), or an object with ``ode()`` and ``states``/``inputs``/``parameters``
        Layouts such as ``MechanicalModel`` (see :func:`.ode.model_spec`).
    path : path
        Target ``.fmu`` file.
    fmi : {"3.0", "2.0", 3, 2}
        FMI version.
    interface : {"me", "cs"}
        Model Exchange, or Co-Simulation with fixed-step RK4 inside.
    states, inputs, parameters, outputs, start, units : optional
        Names and signals as in :func:`.ode.model_spec`.
    step : float, optional
        Internal RK4 step of a CS FMU (default 1 ms); the default experiment step.
    identifier : str, optional
        FMI model identifier (default: from the file name).
    description, start_time, stop_time : optional
        Text and default experiment [s] for the modelDescription.

    Returns
    -------
    ExportResult

    Raises
    ------
    FMUInputError
        Bad model, names, units or arguments (one line naming the argument).
    FMUError
        Compilation or validation failed.
    """
    spec = model_spec(
        ode,
        states=states,
        inputs=inputs,
        parameters=parameters,
        outputs=outputs,
        start=start,
        units=units,
        identifier=identifier or _identifier_from(path),
        description=description,
        start_time=start_time,
        stop_time=stop_time,
    )
    return export_spec(
        spec,
        path,
        fmi=fmi,
        interface=interface,
        kind="model",
        fixed_step=DEFAULT_FIXED_STEP if step is None else step,
    )


def export_plant_fmu(
    path: str | os.PathLike[str],
    params: RobotParameters | None = None,
    fmi: Any = 3,
    fixed_step: float = DEFAULT_FIXED_STEP,
    initial_state: Any = (0.0, 0.0, 0.0, 0.0, 0.0),
    interface: str | None = None,
) -> ExportResult:
    """Export the robot plant as an FMU.

    Parameters
    ----------
    path : path
        Target ``.fmu`` file.
    params : RobotParameters, optional
        Defaults of the tunable parameters.
    fmi : {3, 2, "3.0", "2.0"}
        FMI version.
    fixed_step : float
        Internal RK4 step of a Co-Simulation FMU [s].
    initial_state : array_like
        Start values of x, y, theta, v, omega.
    interface : {"me", "cs"}, optional
        Default: Model Exchange for FMI 3, Co-Simulation for FMI 2.

    Returns
    -------
    ExportResult
    """
    spec = plant_spec(params, initial_state)
    return export_spec(spec, path, fmi=fmi, interface=interface, kind="plant", fixed_step=fixed_step)


def build_closed_loop(
    reference: Any = "circle", config: Config | None = None, disturbance: Any = "constant"
) -> ClosedLoop:
    """The native closed loop the closed-loop and controller FMUs are generated from.

    Parameters
    ----------
    reference : {"line", "circle"}, path or Reference
        Reference trajectory.
    config : Config, optional
        Robot parameters and gains.
    disturbance : {"constant", "none", "square"} or DisturbanceSpec
        Plant disturbance.

    Returns
    -------
    ClosedLoop
    """
    return closed_loop(config or default_config(), reference=reference, disturbance_spec=disturbance)


def export_closed_loop_fmu(
    path: str | os.PathLike[str],
    reference: Any = "circle",
    config: Config | None = None,
    fmi: Any = 3,
    disturbance: Any = "constant",
    fixed_step: float = DEFAULT_FIXED_STEP,
    x0: Any = None,
    stop_time: float | None = None,
    loop: ClosedLoop | None = None,
    interface: str | None = None,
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
    fmi : {3, 2, "3.0", "2.0"}
        FMI version.
    disturbance : {"constant", "none", "square"}
        Disturbance of the plant inside the loop.
    fixed_step : float
        Internal RK4 step of a Co-Simulation FMU [s].
    x0 : array_like, optional
        Start values of the states (default ``loop.x0()``).
    stop_time : float, optional
        Default experiment stop time.
    loop : ClosedLoop, optional
        Use this closed loop instead of building one from the other arguments.
    interface : {"me", "cs"}, optional
        Default: Model Exchange for FMI 3, Co-Simulation for FMI 2.

    Returns
    -------
    ExportResult
    """
    loop = loop or build_closed_loop(reference, config, disturbance)
    spec = closed_loop_spec(loop, x0=x0, stop_time=stop_time)
    return export_spec(spec, path, fmi=fmi, interface=interface, kind="closed-loop", fixed_step=fixed_step)


def export_controller_fmu(
    path: str | os.PathLike[str],
    reference: Any = "circle",
    config: Config | None = None,
    fmi: Any = 3,
    fixed_step: float = DEFAULT_FIXED_STEP,
    stop_time: float | None = None,
    loop: ClosedLoop | None = None,
    interface: str | None = None,
) -> ExportResult:
    """Export the DME-DA controller (Kanayama + dynamic controller + ESO + reference) as an FMU.

    Parameters
    ----------
    path : path
        Target ``.fmu`` file.
    reference : {"line", "circle"}, path or Reference
        Reference trajectory compiled into the FMU (table, line or circle).
    config : Config, optional
        Gains (tunable FMU parameters) and the controller's nominal robot model.
    fmi : {3, 2, "3.0", "2.0"}
        FMI version.
    fixed_step : float
        Internal RK4 step of a Co-Simulation FMU [s].
    stop_time : float, optional
        Default experiment stop time.
    loop : ClosedLoop, optional
        Cut the controller out of this closed loop (no actuation delay).
    interface : {"me", "cs"}, optional
        Default: Model Exchange for FMI 3, Co-Simulation for FMI 2.

    Returns
    -------
    ExportResult
        Inputs ``x, y, theta, v, omega``; outputs ``tau_r, tau_l``, ``position_error``,
        the ESO states (``z2_v``, ``z2_omega`` ...), reference and tracking errors.
    """
    loop = loop or build_closed_loop(reference, config)
    spec = controller_spec(loop, stop_time=stop_time)
    return export_spec(spec, path, fmi=fmi, interface=interface, kind="controller", fixed_step=fixed_step)


def _model_kwargs(value: Any, where: str) -> dict[str, Any]:
    """export_model keyword arguments from what a model file's function returned."""
    if isinstance(value, Mapping):
        for key in value:
            if key not in MODEL_KEYS:
                close = difflib.get_close_matches(str(key), MODEL_KEYS, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; valid: {', '.join(MODEL_KEYS)}"
                raise FMUInputError(f"{where} returned an unknown key {key!r}{hint}")
        if "ode" not in value:
            raise FMUInputError(f"{where} returned a dict without 'ode'")
        return dict(value)
    if isinstance(value, (tuple, list)):
        if not 4 <= len(value) <= 5:
            raise FMUInputError(
                f"{where} must return (ode, states, inputs, parameters[, outputs]), got {len(value)} items"
            )
        return dict(zip(("ode", "states", "inputs", "parameters", "outputs"), value))
    if isinstance(value, ca.Function) or callable(getattr(value, "ode", None)):
        return {"ode": value}
    raise FMUInputError(
        f"{where} must return a model with ode() and layouts, an ode Function, a dict of "
        f"export_model arguments or (ode, states, inputs, parameters[, outputs]); got {type(value).__name__}"
    )


def _run_model_file(module: types.ModuleType, source: str, path: Path, func: str) -> Any:
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)
    except SystemExit as exc:  # sys.exit() in user code ends the model file, not the run
        raise FMUInputError(
            f"--model {path.name}: running the file failed: it called sys.exit({exc.code!r})"
        ) from None
    except Exception as exc:
        raise FMUInputError(
            f"--model {path.name}: running the file failed: {type(exc).__name__}: {exc}"
        ) from exc
    fn = getattr(module, func, None)
    if not callable(fn):
        names = [
            n for n, v in vars(module).items() if inspect.isfunction(v) and v.__module__ == module.__name__
        ]
        close = difflib.get_close_matches(func, names, n=1)
        hint = (
            f"; did you mean {close[0]!r}?"
            if close
            else (f"; functions: {', '.join(names)}" if names else "")
        )
        raise FMUInputError(f"--model {path.name}: no function {func!r}{hint}")
    try:
        return fn()
    except SystemExit as exc:
        raise FMUInputError(
            f"--model {path.name}:{func}() failed: it called sys.exit({exc.code!r})"
        ) from None
    except Exception as exc:
        raise FMUInputError(f"--model {path.name}:{func}() failed: {type(exc).__name__}: {exc}") from exc


def load_model(reference: str) -> dict[str, Any]:
    """Run ``FILE.py:FUNC`` and turn its result into :func:`export_model` arguments.

    Parameters
    ----------
    reference : str
        ``path/to/file.py:function``; the function is called without arguments and returns
        a MechanicalModel-like object, an ``ode`` Function (names then missing), a dict of
        :data:`MODEL_KEYS` or a tuple ``(ode, states, inputs, parameters[, outputs])``.

    Returns
    -------
    dict
        Keyword arguments for :func:`export_model` (``ode`` included).

    Raises
    ------
    FMUInputError
        Malformed reference, unreadable file, missing function, or the file/function failed.
    """
    path_text, sep, func = str(reference).rpartition(":")
    if not sep or not path_text or not func.isidentifier():
        raise FMUInputError(f"--model must be FILE.py:FUNC, got {reference!r}")
    path = Path(path_text)
    if path.suffix != ".py":
        raise FMUInputError(f"--model file must be a .py file, got {path.name!r}")
    source = read_text_file(path, "--model file", error=FMUInputError)
    module = types.ModuleType(f"dmeda_user_model_{_identifier_from(path)}")
    module.__file__ = str(path)
    previous = sys.modules.get(module.__name__)
    sys.modules[module.__name__] = module  # while it runs (dataclasses, pickling look it up)
    try:
        value = _run_model_file(module, source, path, func)
    finally:
        if previous is None:
            sys.modules.pop(module.__name__, None)
        else:
            sys.modules[module.__name__] = previous
    return _model_kwargs(value, f"--model {path.name}:{func}()")
