"""Co-simulation of the DME-DA controller with a plant FMU (a two-block :class:`~.system.System`).

The robot-specific layer of the co-simulation package. The controller side is the closed
loop's own CasADi model (:attr:`~dmeda_ctrl.models.tracking_loop.ClosedLoop.core`: kinematic
law, its exact rate, dynamic controller with ESO compensation, ESO), cut out by
:func:`controller_function` and used as a native block (:func:`controller_block`); the
plant is any FMU with the robot's inputs and outputs.

Coupling
--------
``"zoh"`` (default; the only choice for Co-Simulation FMUs)
    Sampled-data loop: at each communication point t_k the master reads the plant
    outputs, evaluates the controller, holds the torques over [t_k, t_k + h] and advances
    the plant — by ``doStep`` (CS) or by the master's ME solver (RK4 sub-steps or CVODE,
    events handled). The controller states (ESO) advance by forward Euler with the same h
    (the sampled-data controller; see :func:`controller_block`). Difference to the
    continuous closed loop: O(h).
``"stage"`` (Model Exchange only)
    Monolithic RK4 over (FMU states, controller states) with the controller evaluated at
    every RK4 stage: agrees with the native RK4 closed loop to round-off.

With a discrete controller (``controller=``, a
:class:`~dmeda_ctrl.models.discrete_robot.DiscreteDmeDa` of period T) the controller block is
that controller (:func:`~.sampled_block.sampled_controller_block`): it samples the plant at
every ``T / step``-th communication point and holds its torques in between, as
``dmeda track --period T`` runs it against the toolbox's own plant (``"zoh"`` coupling only;
the communication step must divide T).

Variable names are mapped by name (:data:`CANONICAL_NAMES` -> FMU names), so third-party
FMUs with other names can be driven: ``mapping={"x": "pos_x", "tau_r": "torque_right"}``.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import FMUInputError, ModelError
from dmeda_ctrl.models.monitor import divergence_monitor
from dmeda_ctrl.models.plant import PLANT_DISTURBANCES, PLANT_INPUTS, PLANT_PARAMETERS, PLANT_STATES
from dmeda_ctrl.models.results import SimulationResult, assemble_result
from dmeda_ctrl.options import require_positive

from .blocks import FMUBlock
from .native import NativeBlock, SignalBlock
from .results import SystemResult
from .sampled_block import sampled_controller_block
from .system import System, SystemOptions

__all__ = [
    "CANONICAL_NAMES",
    "COUPLINGS",
    "cosimulate",
    "controller_function",
    "controller_block",
    "resolve_mapping",
    "check_divergence",
]

_STATES = PLANT_STATES.names
_TORQUES = PLANT_INPUTS.names
_W = PLANT_DISTURBANCES.names
#: Plant parameters the master leaves at the FMU's own values: the centre-of-mass offset,
#: which joined the plant's parameters after the master's name set was fixed (so a mapping
#: cannot name it and the FMU keeps the value it was exported with); a loop with a non-zero
#: value is refused rather than co-simulated against a plant that ignores it.
_NOT_SET = ("com_offset",)
_PARAMS = tuple(n for n in PLANT_PARAMETERS.names if n not in _NOT_SET)
#: Names the master knows: plant outputs, torque inputs, disturbance inputs, parameters.
CANONICAL_NAMES = _STATES + _TORQUES + _W + _PARAMS
COUPLINGS = ("zoh", "stage")


def resolve_mapping(mapping: Mapping[str, str] | None) -> dict[str, str]:
    """Full canonical -> FMU name mapping (unmapped names map to themselves).

    Parameters
    ----------
    mapping : mapping or None
        Canonical name -> FMU variable name.

    Returns
    -------
    dict
        Every canonical name with the FMU variable it is read from or written to.
    """
    mapping = dict(mapping or {})
    for key, value in mapping.items():
        if key not in CANONICAL_NAMES:
            close = difflib.get_close_matches(str(key), CANONICAL_NAMES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise FMUInputError(f"unknown name {key!r} in the FMU variable mapping{hint}")
        if not isinstance(value, str) or not value:
            raise FMUInputError(f"FMU variable mapping for {key!r} must be a non-empty string")
    return {name: mapping.get(name, name) for name in CANONICAL_NAMES}


def controller_function(loop: Any) -> ca.Function:
    """``cosim_controller(xc, meas[5], t, p) -> (tau[2], xc_dot)`` from ``loop.core``.

    ``xc`` are the closed-loop states after the plant's five (ESO, controller states);
    ``meas`` the measured plant state (x, y, θ, v, ω).

    Parameters
    ----------
    loop : ClosedLoop
        A closed loop without actuation delay.

    Returns
    -------
    casadi.Function
        The controller of the closed loop with the plant cut out: measurements in, torques
        out.

    See Also
    --------
    controller_block : The Function as a block of a :class:`~dmeda_ctrl.fmu.system.System`.
    """
    if loop.n_states != loop.n_core:
        raise ModelError(
            "the co-simulation master does not model actuation delay; build the closed loop with delay = 0"
        )
    nc = loop.n_core - len(_STATES)
    xc, meas = ca.SX.sym("xc", nc), ca.SX.sym("meas", len(_STATES))
    t, p = ca.SX.sym("t"), ca.SX.sym("p", loop.p0.size)
    xk, noise = ca.vertcat(meas, xc), ca.SX.zeros(2)
    # without delay the signal received equals the signal sent (torque or kinematic command)
    _, sent = loop.core(xk, t, p, noise, ca.SX.zeros(loop.core.size1_in(4)))
    xdot, _ = loop.core(xk, t, p, noise, sent)
    outs = loop.core_outputs(xk, t, p, noise, sent)
    tau = outs[list(loop.core_outputs.name_out()).index("tau")]
    return ca.Function(
        "cosim_controller",
        [xc, meas, t, p],
        [tau, xdot[len(_STATES) :]],
        ["xc", "meas", "t", "p"],
        ["tau", "xc_dot"],
    )


def controller_block(loop: Any, name: str = "ctrl", p: Any = None, x0: Any = None) -> NativeBlock:
    """The closed loop's controller (kinematic law, dynamic controller, ESO) as a native block.

    Inputs are the measured plant states ``x, y, theta, v, omega``; outputs the wheel torques
    ``tau_r, tau_l``; states the closed loop's states after the plant's (ESO, controller
    states); parameters the closed loop's parameter vector (named by its layout).

    Between communication points the controller states advance by forward Euler — the
    sampled-data controller a digital implementation runs. Measured on the circle
    reference at h = 1 ms against the continuous loop (CVODES): 2.0e-6 m position
    difference with Euler, 2.5e-4 m with an RK4 step on the held measurement (the ESO's
    high gains integrate the held innovation too far); both O(h).

    Parameters
    ----------
    loop : ClosedLoop
        Closed loop without actuation delay.
    name : str
        Instance name.
    p : array-like, optional
        Parameter vector (default ``loop.p0``).
    x0 : array-like, optional
        Closed-loop initial state (default ``loop.x0()``); entries after the plant's are used.

    Returns
    -------
    NativeBlock
        A block named *name* whose inputs are the plant's measurements and whose outputs are
        the torques.

    See Also
    --------
    controller_function : The Function inside the block.
    cosimulate : Runs it against a plant FMU.
    """
    fun = controller_function(loop)
    n_plant = PLANT_STATES.size
    x_full = loop.x0() if x0 is None else np.asarray(x0, dtype=float).ravel()
    states = list(loop.state_names[n_plant : loop.n_core])
    adapted = _as_block_function(fun)
    return NativeBlock(
        name,
        adapted,
        inputs=PLANT_STATES.names,
        outputs=PLANT_INPUTS.names,
        states=states,
        parameters=loop.parameters.names,
        x0=x_full[n_plant : loop.n_core],
        p0=loop.p0 if p is None else p,
        discretization="euler",
    )


def _as_block_function(fun: ca.Function) -> ca.Function:
    """``(xc, meas, t, p) -> (tau, xc_dot)`` already has the block signature; name its ports."""
    ins = [ca.SX.sym(n, fun.sparsity_in(i)) for i, n in enumerate(("x", "u", "t", "p"))]
    outs = fun(*ins)
    return ca.Function(fun.name(), ins, list(outs), ["x", "u", "t", "p"], ["y", "xdot"])


def _check(handle: Any, names: dict[str, str], need_w: bool, explicit: Mapping[str, str]) -> list[str]:
    required = [names[n] for n in _STATES + _TORQUES] + ([names[n] for n in _W] if need_w else [])
    missing = [n for n in required if n not in handle.variables]
    if missing:
        hint = "" if not need_w else " (a time-varying disturbance needs the force_*/accel_* inputs)"
        raise FMUInputError(
            f"{handle.path.name}: missing expected variable(s) {', '.join(missing)}{hint}; "
            "map other names with mapping={'x': 'pos_x', ...}"
        )
    wrong = [n for n in explicit if n in _PARAMS and names[n] not in handle.variables]
    if wrong:
        raise FMUInputError(
            f"{handle.path.name}: mapped parameter(s) not in the FMU: "
            + ", ".join(f"{n}->{names[n]}" for n in wrong)
        )
    return [n for n in _PARAMS if names[n] in handle.variables]


def cosimulate(
    fmu_path: str | os.PathLike[str],
    loop: Any = None,
    duration: float = 10.0,
    step: float = 1e-3,
    coupling: str = "zoh",
    interface: str = "auto",
    mapping: Mapping[str, str] | None = None,
    x0: Any = None,
    p: Any = None,
    reference: Any = "circle",
    config: Any = None,
    solver: str = "rk4",
    order: str = "jacobi",
    tolerance: float = 1e-6,
    me_step: float | None = None,
    timeout: float | None = None,
    controller: Any = None,
) -> SimulationResult:
    """Co-simulate the DME-DA controller (a native block) with a plant FMU.

    Built on :class:`~dmeda_ctrl.fmu.system.System`: the plant FMU, the controller cut out
    of the closed loop (:func:`controller_block`) and, for a
    time-varying disturbance, a signal block feeding the FMU's ``force_*``/``accel_*``
    inputs, tabulated once over the time grid.

    Parameters
    ----------
    fmu_path : path
        Plant FMU (FMI 2.0 or 3.0; ME or CS) with the robot's outputs and torque inputs.
    loop : ClosedLoop, optional
        The closed loop whose controller/ESO/reference is used (default: built from
        *reference* and *config*). Its plant parameters are set on the FMU.
    duration, step : float
        Simulated time and communication step h [s].
    coupling : {"zoh", "stage"}
        See the module docstring; ``"stage"`` needs a Model Exchange FMU.
    interface : {"auto", "ME", "CS"}
        FMU interface to use (``auto`` prefers CS).
    mapping : mapping, optional
        Canonical name -> FMU variable name (:data:`CANONICAL_NAMES`).
    x0, p : array-like, optional
        Closed-loop initial state and parameters (default ``loop.x0()``, ``loop.p0``).
        The plant part of *x0* is set as start values only on FMU variables that accept
        one (states with ``initial="exact"``/``"approx"``); others are left to the FMU.
    reference : str or Reference
        Reference when *loop* is not given.
    config : Config, optional
        Configuration when *loop* is not given.
    solver : {"rk4", "cvode"}
        Master-side solver of an ME plant (``coupling="zoh"``).
    order : {"jacobi", "gauss-seidel"}
        Advancing order of plant and controller.
    tolerance : float
        Relative tolerance of CVODE (``solver="cvode"``).
    me_step : float, optional
        RK4 sub-step of an ME plant [s] (default: the communication step).
    timeout : float, optional
        Wall-time limit of the run [s]: :class:`~dmeda_ctrl.errors.SimulationError` beyond.
    controller : DiscreteDmeDa, optional
        Run this discrete controller (period T, held between samples) instead of the
        loop's continuous one (module docstring): ``coupling="zoh"``, *step* dividing T,
        the DME-DA loop.  The result's controller states are the discrete observer's
        (the loop's ESO columns), its ``meta`` adds ``period``, ``discretisation``,
        ``form``, ``delay_samples`` and ``steps_per_sample``.

    Returns
    -------
    dmeda_ctrl.models.results.SimulationResult
        Same fields and metrics as the native simulation; ``meta`` records the FMU,
        interface, coupling, step, wall time, steps per second (and ``stopped`` when the
        FMU ended the run early).

    Raises
    ------
    DivergenceError
        When :func:`check_divergence` rejects the run (non-finite values, a position error or
        speeds beyond the monitor's bounds, exponential growth).

    See Also
    --------
    dmeda_ctrl.models.simulation.simulate : The same loop simulated natively.
    dmeda_ctrl.fmu.export.export_plant_fmu : A plant FMU to co-simulate.

    Examples
    --------
    (Skipped by the doctest run, it needs a plant FMU.)

    >>> import dmeda_ctrl as dc
    >>> plant = dc.export_plant_fmu("plant.fmu")                               # doctest: +SKIP
    >>> result = dc.cosimulate(plant.path, duration=2.0, step=0.001)           # doctest: +SKIP
    >>> result.meta["coupling"]                                               # doctest: +SKIP
    'zoh'
    """
    duration, step, loop, x0, p = _inputs(duration, step, coupling, loop, reference, config, x0, p)
    ctrl = _controller(loop, controller, coupling, step, x0, p)
    names = resolve_mapping(mapping)
    options = SystemOptions(
        order=order, coupling=coupling, solver=solver, tolerance=tolerance, me_step=me_step, timeout=timeout
    )
    res, plant, param_names, skipped = _run_plant(
        fmu_path, interface, loop, names, x0, p, mapping, options, duration, step, ctrl
    )
    meta = _meta(res, plant, loop, names, param_names, skipped, coupling)
    if controller is not None:
        meta.update(_sampled_meta(controller, step))
    return _closed_loop_result(res, loop, names, p, meta, controller)


def _controller(loop: Any, controller: Any, coupling: str, step: float, x0: Any, p: Any) -> NativeBlock:
    """The controller block: the loop's continuous controller, or the discrete *controller*."""
    if controller is None:
        return controller_block(loop, "ctrl", p=p, x0=x0)
    if coupling != "zoh":
        raise FMUInputError(
            f"a discrete controller samples at communication points: coupling 'zoh', not {coupling!r}"
        )
    return sampled_controller_block(loop, controller, step, "ctrl", x0=x0)


def _sampled_meta(controller: Any, step: float) -> dict[str, Any]:
    obs = controller.observer
    return {
        "period": float(controller.period),
        "discretisation": obs.method,
        "form": obs.form,
        "delay_samples": int(controller.delay_samples),
        "torque_limit": controller.torque_limit,
        "steps_per_sample": int(round(controller.period / step)),
        "observer_stable": bool(obs.is_stable),
    }


def _closed_loop_result(
    res: SystemResult,
    loop: Any,
    names: dict[str, str],
    p: np.ndarray,
    meta: dict[str, Any],
    controller: Any = None,
) -> SimulationResult:
    """The system's records as the closed loop's SimulationResult, checked for divergence.

    A discrete *controller*'s states: its ``observer`` group (``z1_v, z1_ω, z2_v, z2_ω``, the
    loop's ESO columns) as :func:`~dmeda_ctrl.models.sampled_robot.sampled_robot_result` takes
    them; its torques are the applied ones as well.
    """
    discrete = controller is not None
    ctrl = res.states["ctrl"][:, controller.states.slice("observer")] if discrete else res.states["ctrl"]
    states = np.column_stack([res.outputs[f"plant.{names[n]}"] for n in _STATES] + [ctrl])
    taus = np.column_stack([res.outputs["ctrl.tau_r"], res.outputs["ctrl.tau_l"]])
    check_divergence(loop, res.time, states, p)
    if discrete:
        return assemble_result(loop, res.time, states, p, meta, applied=taus, torques=taus)
    return assemble_result(loop, res.time, states, p, meta, torques=taus)


def check_divergence(loop: Any, t: np.ndarray, states: np.ndarray, p: np.ndarray) -> None:
    """Check a co-simulated run with the toolbox's one divergence monitor.

    The same bounds as every native simulation (position beyond the reference's
    neighbourhood, speeds, other states, exponential growth); the fixed-step checks are off
    because the plant is an FMU, not the closed loop's own model.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop whose states are the columns of *states*.
    t : ndarray (n,)
        Communication points [s].
    states : ndarray (n, n_states)
        The closed loop's states at those points.
    p : ndarray
        Parameter vector.

    Raises
    ------
    DivergenceError
        At the first sample the monitor rejects (the message suggests a smaller step).
    """
    duration = float(t[-1] - t[0]) if t.size else 0.0
    mon = divergence_monitor(loop, max(duration, 1e-9), method="fmu", x0=states[0], p=p)
    mon.start(float(t[0]), states[0])
    if t.size > 1:
        mon.check_chunk(t[1:], states[1:])


def _run_plant(
    fmu_path: Any,
    interface: str,
    loop: Any,
    names: dict[str, str],
    x0: np.ndarray,
    p: np.ndarray,
    mapping: Mapping[str, str] | None,
    options: SystemOptions,
    duration: float,
    step: float,
    ctrl: NativeBlock,
) -> tuple[SystemResult, FMUBlock, list[str], list[str]]:
    """Open the plant, build and run the plant + controller (+ disturbance) system."""
    coupling = options.coupling
    need_w = not loop.disturbance.profile.is_zero
    plant = FMUBlock("plant", fmu_path, interface=interface)
    try:
        if coupling == "stage" and plant.interface != "ME":
            raise FMUInputError(
                f"{plant.handle.path.name}: coupling 'stage' needs a Model Exchange FMU "
                f"(this one is used as {plant.interface})"
            )
        param_names = _check(plant.handle, names, need_w, mapping or {})
        system, skipped = _plant_system(plant, ctrl, loop, names, x0, p, need_w, param_names, options)
        res = system.run(duration, step, start_time=float(loop.t0))
    finally:
        plant.close()
    return res, plant, param_names, skipped


def _inputs(
    duration: float, step: float, coupling: str, loop: Any, reference: Any, config: Any, x0: Any, p: Any
) -> tuple[float, float, Any, np.ndarray, np.ndarray]:
    """Checked duration, step, closed loop, x0 and p (before any FMU is opened)."""
    from .export import build_closed_loop

    duration = require_positive("duration", duration, error=FMUInputError)
    step = require_positive("step", step, error=FMUInputError)
    if step > duration:
        raise FMUInputError(f"step ({step:g} s) must not exceed the duration ({duration:g} s)")
    if coupling not in COUPLINGS:
        raise FMUInputError(f"coupling must be one of {', '.join(COUPLINGS)}, got {coupling!r}")
    loop = loop or build_closed_loop(reference, config)
    controller_function(loop)  # refuses a delayed loop
    x0 = loop.x0() if x0 is None else np.asarray(x0, dtype=float).ravel()
    p = loop.p0 if p is None else np.asarray(p, dtype=float).ravel()
    if x0.size != loop.n_states or p.size != loop.p0.size:
        raise ModelError(f"x0 needs {loop.n_states} and p {loop.p0.size} values")
    names = list(loop.parameters.names)
    for name in _NOT_SET:  # the FMU keeps its own value: a different one would go unseen
        if name in names and p[names.index(name)] != 0.0:
            raise FMUInputError(
                f"{name} = {p[names.index(name)]:g}: the master does not set it on the plant FMU "
                "(the exported plant has the centre of mass on the axle); co-simulate with "
                f"{name} = 0 or compare with the native simulation"
            )
    return duration, step, loop, x0, p


def _plant_system(
    plant: FMUBlock,
    ctrl: NativeBlock,
    loop: Any,
    names: dict[str, str],
    x0: np.ndarray,
    p: np.ndarray,
    need_w: bool,
    param_names: list[str],
    options: SystemOptions,
) -> tuple[System, list[str]]:
    blocks: list[Any] = [plant, ctrl]
    conns = [(f"plant.{names[n]}", f"ctrl.{n}") for n in _STATES]
    conns += [(f"ctrl.{n}", f"plant.{names[n]}") for n in _TORQUES]
    if need_w:
        blocks.append(SignalBlock("disturbance", _W, loop.disturbance.profile.sample))
        conns += [(f"disturbance.{n}", f"plant.{names[n]}") for n in _W]
    params = {f"plant.{names[n]}": float(p[PLANT_PARAMETERS.index(n)]) for n in param_names}
    start, skipped = {}, []
    for n, value in zip(_STATES, x0[: len(_STATES)]):
        var = plant.info[names[n]]
        if var.settable_start:
            start[f"plant.{names[n]}"] = float(value)
        else:
            skipped.append(names[n])
    return System(blocks, conns, parameters=params, start=start, options=options), skipped


def _meta(
    res: SystemResult,
    plant: FMUBlock,
    loop: Any,
    names: dict[str, str],
    param_names: list[str],
    skipped: list[str],
    coupling: str,
) -> dict[str, Any]:
    m = res.meta
    return {
        "method": f"cosim-{plant.interface}",
        "fmu": str(plant.handle.path),
        "fmi_version": plant.handle.fmi_version,
        "interface": plant.interface,
        "coupling": coupling,
        "order": m["order"],
        "solver": m["solver"],
        "step": m["step"],
        "dt": m["step"],
        "duration": m["steps"] * m["step"],
        "steps": m["steps"],
        "loop_seconds": m["loop_seconds"],
        "loop_cpu_seconds": m.get("loop_cpu_seconds"),
        "wall_seconds": m["wall_seconds"],
        "steps_per_second": m["steps_per_second"],
        "parameters_set": list(param_names),
        "start_values_skipped": skipped,
        "mapping": {k: v for k, v in names.items() if k != v},
        "controller": loop.controller.name,
        "reference": loop.reference.name,
        "disturbance": loop.disturbance.name,
        "fmu_messages": m["blocks"]["plant"].get("messages", []),
        "stopped": res.stopped,
    }
