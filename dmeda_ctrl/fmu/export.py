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

import dataclasses
import os
from collections.abc import Mapping
from typing import Any

from dmeda_ctrl.config import Config, RobotParameters, default_config
from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.models.model_file import MODEL_KEYS, identifier_from, load_model_arguments
from dmeda_ctrl.models.tracking_loop import ClosedLoop, closed_loop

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
    "LOOP_KINDS",
    "export_model_loop",
    "resolve_plant",
]

#: What :func:`export_model_loop` exports of a ``--model``.
LOOP_KINDS = ("plant", "closed-loop", "controller")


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
        Where the FMU was written, its FMI version, interface, identifier and variables, and
        the problems the validation found (none: the export succeeded).

    Raises
    ------
    FMUInputError
        Bad model, names, units or arguments (one line naming the argument).
    FMUError
        Compilation or validation failed.

    See Also
    --------
    export_plant_fmu, export_closed_loop_fmu : The robot's plant and closed loop.
    dmeda_ctrl.fmu.simulate.simulate_with_fmpy : Simulate the FMU with FMPy.
    dmeda_ctrl.fmu.system.System : Co-simulate it with other blocks.

    Examples
    --------
    A 2 kg mass on an 8 N/m spring released at x = 1 m, exported (compiled with the C
    compiler, about a second) and simulated by FMPy: ``x(t) = cos(2 t)``.

    >>> import casadi as ca, math, pathlib, tempfile
    >>> import dmeda_ctrl as dc
    >>> x, v, F = ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("F")
    >>> model = dc.LagrangianSystem(x, v, kinetic=v**2, potential=4.0 * x**2, inputs=F).derive()
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     fmu = dc.export_model(model, pathlib.Path(folder) / "spring.fmu", start={"x": 1.0})
    ...     table = dc.simulate_with_fmpy(fmu.path, duration=1.0, step=0.01)
    >>> fmu.fmi, fmu.interface, fmu.variables, fmu.problems
    (3, 'me', ('x', 'v', 'F'), ())
    >>> bool(abs(table["x"][-1] - math.cos(2.0)) < 1e-6)
    True
    """
    spec = model_spec(
        ode,
        states=states,
        inputs=inputs,
        parameters=parameters,
        outputs=outputs,
        start=start,
        units=units,
        identifier=identifier or identifier_from(path),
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
        Where the FMU was written, its FMI version, interface and variables, and the
        validation's problems (none: success).

    See Also
    --------
    export_model : Any CasADi model.
    dmeda_ctrl.fmu.master.cosimulate : The robot's controller with this FMU as its plant.

    Examples
    --------
    (Skipped by the doctest run, which compiles one FMU only: see :func:`export_model`.)

    >>> import dmeda_ctrl as dc
    >>> fmu = dc.export_plant_fmu("plant.fmu")                              # doctest: +SKIP
    >>> fmu.kind, fmu.interface                                             # doctest: +SKIP
    ('plant', 'me')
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
        The closed loop with *reference* and *config*.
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
        Where the FMU was written, its FMI version, interface and variables, and the
        validation's problems (none: success).

    See Also
    --------
    dmeda_ctrl.models.tracking_loop.closed_loop : The loop exported.
    export_plant_fmu : The plant alone.

    Examples
    --------
    (Skipped by the doctest run, which compiles one FMU only: see :func:`export_model`.)

    >>> import dmeda_ctrl as dc
    >>> fmu = dc.export_closed_loop_fmu("loop.fmu", reference="line", stop_time=5.0)  # doctest: +SKIP
    >>> table = dc.simulate_with_fmpy(fmu.path)                                      # doctest: +SKIP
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


def load_model(reference: str) -> dict[str, Any]:
    """Run ``FILE.py:FUNC`` and turn its result into :func:`export_model` arguments.

    The loader is :func:`dmeda_ctrl.models.model_file.load_model_arguments` (shared with
    every ``--model`` option); here its errors are :class:`~dmeda_ctrl.errors.FMUInputError`.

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
        Malformed reference, unreadable file, missing function, or the file/function failed
        (raised or called ``sys.exit``).
    """
    return load_model_arguments(reference, FMUInputError)


def resolve_plant(model: str, parameters: Mapping[str, Any] | None = None) -> Any:
    """The ``--model`` of a plant FMU, not closed: a :class:`~dmeda_ctrl.models.entry.ModelLoop` with the plant.

    :func:`~dmeda_ctrl.models.entry.resolve_model` closes a model with ADRC (it needs the
    controller settings); the plant FMU exports the model as its function returns it, so
    here the model is only named and its parameters set.

    Parameters
    ----------
    model : str
        A built-in name or ``FILE.py:FUNC`` (not the robot: its plant is ``resolve_model("robot")``'s).
    parameters : mapping, optional
        Parameter values by name (``--set``), checked against the model's.

    Returns
    -------
    ModelLoop
        ``model`` the named model (``loop`` None), or, when the function returns an ADRC
        loop, ``loop`` that loop with the parameters set.

    Raises
    ------
    FMUInputError
        The robot, a failing model file, unknown parameters or parameters without values, a
        returned closed loop that has no separate plant (not an ADRC loop).
    """
    from dmeda_ctrl.errors import ModelError
    from dmeda_ctrl.models.adrc import ADRCLoop
    from dmeda_ctrl.models.builtin import BUILTIN_MODELS
    from dmeda_ctrl.models.entry import ModelLoop, is_loop
    from dmeda_ctrl.models.model_file import model_arguments, run_model_file
    from dmeda_ctrl.models.user_model import named_model, set_parameters

    if model == "robot":
        raise FMUInputError(
            "the robot's plant is resolve_model('robot')'s: export_loop_fmu(ml, 'plant', ...)"
        )
    parameters = dict(parameters or {})
    if model in BUILTIN_MODELS:
        value, where = BUILTIN_MODELS[model].build(), f"--model {model}"
    else:
        value, where = run_model_file(model, FMUInputError)
    try:
        if is_loop(value):
            if not isinstance(value, ADRCLoop):
                raise FMUInputError(
                    f"{where} returned a closed loop that is not an ADRC loop: it has no separate "
                    "plant; export --kind closed-loop"
                )
            lay = set_parameters(value.parameters, parameters, "--set")
            return ModelLoop(name=model, loop=dataclasses.replace(value, parameters=lay), p0=lay.defaults)
        named = named_model(model_arguments(value, where, FMUInputError), where).with_parameters(parameters)
        named.require_defined(where)
    except ModelError as exc:
        raise FMUInputError(str(exc)) from None
    return ModelLoop(name=model, model=named, p0=named.p0)


def _plant_source(ml: Any) -> dict[str, Any]:
    """:func:`export_model` arguments of the plant of a resolved (or :func:`resolve_plant`) ``--model``."""
    from dmeda_ctrl.models.adrc import ADRCLoop
    from dmeda_ctrl.models.adrc_parts import plant_inputs

    if ml.model is not None:
        named = ml.model
        out = dict(ode=named.f, states=named.states, inputs=named.inputs, parameters=named.parameters)
        if named.output_function is not None:
            out["outputs"] = named.output_function
        return out
    loop = ml.loop
    if not isinstance(loop, ADRCLoop):
        raise FMUInputError(
            f"--model {ml.name} is a closed loop that is not an ADRC loop: it has no separate plant; "
            "export --kind closed-loop"
        )
    return dict(
        ode=loop.plant,
        states=loop.states.group("plant").renamed("x"),
        inputs=plant_inputs(loop),
        parameters=loop.parameters,
    )


def _loop_source(ml: Any, kind: str) -> dict[str, Any]:
    """:func:`export_model` arguments of the closed loop or the controller of a resolved ``--model``."""
    from dmeda_ctrl.layouts import layout
    from dmeda_ctrl.models.adrc_parts import controller_alone
    from dmeda_ctrl.models.loop_run import unique_names

    loop: Any
    if kind == "controller":
        part = controller_alone(ml.loop, ml.x0, ml.u0)
        loop, ode, x0, u0 = part, part.ode, part.x0, part.u0
    else:
        loop, ode, x0, u0 = ml.loop, ml.loop.f, ml.x0, ml.u0
    taken = [*loop.states.names, *loop.inputs.names]
    signals = getattr(loop, "output_layout", None)
    if signals is None or signals.size != loop.outputs.numel_out(0):
        signals = layout("y", [f"y{i}" for i in range(loop.outputs.numel_out(0))])
    names = unique_names(taken, signals.names, "output")
    outputs = layout("y", [(n, s.unit, s.description) for n, s in zip(names, signals.signals)])
    start = {**dict(zip(loop.states.names, map(float, x0))), **dict(zip(loop.inputs.names, map(float, u0)))}
    return dict(
        ode=ode,
        states=loop.states,
        inputs=loop.inputs,
        parameters=loop.parameters,
        outputs=(loop.outputs, outputs),
        start=start,
    )


def export_model_loop(
    model: str,
    kind: str,
    path: str | os.PathLike[str],
    *,
    ml: Any = None,
    parameters: Mapping[str, Any] | None = None,
    fmi: Any = "3.0",
    interface: str | None = "me",
    step: float | None = None,
) -> ExportResult:
    """Export the plant, the closed loop or the controller of a ``--model`` as a validated FMU.

    * ``plant``: the user's model as its function returns it (``--set`` on its parameter
      defaults), or the plant of a returned ADRC loop;
    * ``closed-loop``: the loop ``f(x, u, p)`` — inputs the reference and the other plant
      inputs, outputs the loop's (an output named like a state gets ``_output``), start
      values the operating point;
    * ``controller``: the ADRC controller alone (:func:`~dmeda_ctrl.models.adrc_parts.controller_alone`):
      inputs ``(y, r)``, output the command ``u``, states the ESO's.

    Parameters
    ----------
    model : str
        A built-in name or ``FILE.py:FUNC`` (not the robot: see the robot exporters).
    kind : {"plant", "closed-loop", "controller"}
        What to export.
    path : path
        Target ``.fmu`` file.
    ml : ModelLoop, optional
        The resolved loop (:func:`~dmeda_ctrl.models.entry.resolve_model`); required for
        ``closed-loop`` and ``controller``; for ``plant`` its plant is exported (without
        *ml*, *model* is resolved by :func:`resolve_plant` with *parameters*).
    parameters : mapping, optional
        ``--set`` values (``plant`` without *ml*; a resolved loop already carries them).
    fmi, interface, step : optional
        As for :func:`export_model`.

    Returns
    -------
    ExportResult
        The FMU's path, FMI version, interface, variables and the validation's problems
        (none when it passed).

    Raises
    ------
    FMUInputError
        An unknown kind, the robot, a loop without a plant or controller to cut out.
    FMUError
        Compilation or validation failed.
    """
    from dmeda_ctrl.errors import ModelError

    if kind not in LOOP_KINDS:
        raise FMUInputError(f"--kind {kind!r}: a --model exports as {', '.join(LOOP_KINDS)}")
    if model == "robot":
        raise FMUInputError(
            "the robot exports through export_plant_fmu / export_closed_loop_fmu / export_controller_fmu"
        )
    if ml is not None and parameters:
        raise FMUInputError(
            "parameters go with a model name: the resolved loop ml already carries its values"
        )
    if ml is None and kind != "plant":
        raise FMUInputError(f"--kind {kind} needs the resolved loop (ml=resolve_model(...))")
    ml = resolve_plant(model, parameters) if ml is None else ml
    try:
        kwargs = _plant_source(ml) if kind == "plant" else _loop_source(ml, kind)
    except ModelError as exc:
        raise FMUInputError(str(exc)) from None
    spec = model_spec(**kwargs, identifier=identifier_from(path), description=f"{model} ({kind})")
    step = DEFAULT_FIXED_STEP if step is None else step
    return export_spec(spec, path, fmi=fmi, interface=interface, kind=kind, fixed_step=step)
