"""Co-simulation master: the DME-DA controller and ESO in Python driving a plant FMU.

The controller side is the closed loop's own CasADi model
(:attr:`~dmeda_ctrl.models.closed_loop.ClosedLoop.core`: kinematic law, its exact rate,
dynamic controller with ESO compensation, ESO); the plant is any FMU with the robot's
inputs and outputs, driven through FMPy's low-level API at a fixed communication step h.

Coupling
--------
``"zoh"`` (default; the only choice for Co-Simulation FMUs)
    Sampled-data loop: at each communication point t_k the master reads the plant
    outputs, evaluates the controller, holds the torques over [t_k, t_k + h] and advances
    the plant — by ``doStep`` (CS) or by a master-side RK4 on the FMU's derivatives (ME).
    The controller states (ESO) advance by forward Euler with the same h. Difference to the
    continuous closed loop: O(h).
``"stage"`` (Model Exchange only)
    Monolithic RK4 over (FMU states, controller states) with the controller evaluated at
    every RK4 stage: agrees with the native RK4 closed loop to round-off.

Variable names are mapped by name (:data:`CANONICAL_NAMES` -> FMU names), so third-party
FMUs with other names can be driven: ``mapping={"x": "pos_x", "tau_r": "torque_right"}``.
"""

from __future__ import annotations

import difflib
import math
import os
import time
from collections.abc import Mapping

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import FMUInputError, ModelError, SimulationError
from dmeda_ctrl.models.evaluate import BufferedFunction
from dmeda_ctrl.models.integrators import rk4_numeric
from dmeda_ctrl.models.results import SimulationResult, assemble_result
from dmeda_ctrl.options import require_positive

from .adapter import FMUAdapter
from .reader import open_fmu

__all__ = ["CANONICAL_NAMES", "COUPLINGS", "cosimulate", "controller_function", "resolve_mapping"]

_STATES = ("x", "y", "theta", "v", "omega")
_TORQUES = ("tau_r", "tau_l")
_W = ("force_x", "force_y", "force_theta", "accel_v", "accel_omega")
_PARAMS = (
    "mass",
    "inertia",
    "wheel_radius",
    "track_width",
    "friction_x",
    "friction_y",
    "friction_theta",
    "disturbance_x",
    "disturbance_y",
    "disturbance_theta",
    "friction_smoothing",
)
#: Names the master knows: plant outputs, torque inputs, disturbance inputs, parameters.
CANONICAL_NAMES = _STATES + _TORQUES + _W + _PARAMS
COUPLINGS = ("zoh", "stage")


def resolve_mapping(mapping: Mapping[str, str] | None) -> dict[str, str]:
    """Full canonical -> FMU name mapping (unmapped names map to themselves)."""
    mapping = dict(mapping or {})
    for key, value in mapping.items():
        if key not in CANONICAL_NAMES:
            close = difflib.get_close_matches(str(key), CANONICAL_NAMES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise FMUInputError(f"unknown name {key!r} in the FMU variable mapping{hint}")
        if not isinstance(value, str) or not value:
            raise FMUInputError(f"FMU variable mapping for {key!r} must be a non-empty string")
    return {name: mapping.get(name, name) for name in CANONICAL_NAMES}


def controller_function(loop) -> ca.Function:
    """``cosim_controller(xc, meas[5], t, p) -> (tau[2], xc_dot)`` from ``loop.core``.

    ``xc`` are the closed-loop states after the plant's five (ESO, controller states);
    ``meas`` the measured plant state (x, y, θ, v, ω).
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


def _check(handle, names: dict[str, str], need_w: bool, explicit: Mapping[str, str]) -> list[str]:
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


def _advance_me_zoh(fmu: FMUAdapter, t: float, h: float) -> None:
    x = fmu.read_states().copy()
    fmu.set_continuous(t + h, rk4_numeric(lambda tt, xx: fmu.derivatives(tt, xx).copy(), t, x, h))
    fmu.completed_step()


class _StageRHS:
    """Combined right-hand side (FMU states, controller states) for ``coupling="stage"``."""

    def __init__(self, fmu, ctrl, meas_buf, in_buf, n_tau):
        self.fmu, self.ctrl, self.meas, self.inp, self.n_tau = fmu, ctrl, meas_buf, in_buf, n_tau

    def __call__(self, t, xs, xc):
        self.fmu.set_continuous(t, xs)
        a = self.ctrl.args
        a[0][:] = xc
        a[1][:] = self.fmu.get(self.meas)
        a[2][0] = t
        tau, xc_dot = self.ctrl()
        self.inp.view[: self.n_tau] = tau
        self.fmu.set(self.inp)
        return self.fmu.get_derivatives().copy(), xc_dot.copy()


def _stage_step(rhs: _StageRHS, t, xs, xc, h):
    n = xs.size

    def rate(tt: float, xx: np.ndarray) -> np.ndarray:
        ds, dc = rhs(tt, xx[:n], xx[n:])
        return np.concatenate([ds, dc])

    xn = rk4_numeric(rate, t, np.concatenate([xs, xc]), h)
    xs_n, xc_n = xn[:n], xn[n:]
    rhs.fmu.set_continuous(t + h, xs_n)
    rhs.fmu.completed_step()
    return xs_n, xc_n


def cosimulate(
    fmu_path: str | os.PathLike[str],
    loop=None,
    duration: float = 10.0,
    step: float = 1e-3,
    coupling: str = "zoh",
    interface: str = "auto",
    mapping: Mapping[str, str] | None = None,
    x0=None,
    p=None,
    reference="circle",
    config=None,
):
    """Co-simulate the DME-DA controller (Python) with a plant FMU.

    Parameters
    ----------
    fmu_path : path
        Plant FMU (FMI 2.0 or 3.0; ME or CS) with the robot's outputs and torque inputs.
    loop : ClosedLoop, optional
        The closed loop whose controller/ESO/reference is used (default: built from
        *reference* and *config*). Its plant parameters ``p[:11]`` are set on the FMU.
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

    Returns
    -------
    dmeda_ctrl.models.simulate.SimulationResult
        Same fields and metrics as the native simulation; ``meta`` records the FMU,
        interface, coupling, step, wall time and steps per second.
    """
    from .export import build_closed_loop

    duration = require_positive("duration", duration)
    step = require_positive("step", step)
    if step > duration:
        raise FMUInputError(f"step ({step:g} s) must not exceed the duration ({duration:g} s)")
    if coupling not in COUPLINGS:
        raise FMUInputError(f"coupling must be one of {', '.join(COUPLINGS)}, got {coupling!r}")
    loop = loop or build_closed_loop(reference, config)
    ctrl_fun = controller_function(loop)
    names = resolve_mapping(mapping)
    x0 = loop.x0() if x0 is None else np.asarray(x0, dtype=float).ravel()
    p = loop.p0 if p is None else np.asarray(p, dtype=float).ravel()
    if x0.size != loop.n_states or p.size != loop.p0.size:
        raise ModelError(f"x0 needs {loop.n_states} and p {loop.p0.size} values")
    need_w = not loop.disturbance.profile.is_zero
    n_steps = int(math.ceil(duration / step - 1e-9))

    with open_fmu(fmu_path, interface=interface) as handle:
        if coupling == "stage" and handle.interface != "ME":
            raise FMUInputError(
                f"{handle.path.name}: coupling 'stage' needs a Model Exchange FMU "
                f"(this one is used as {handle.interface})"
            )
        param_names = _check(handle, names, need_w, mapping or {})
        vr = handle.vr
        start = {vr(names[n]): float(v) for n, v in zip(_STATES, x0[:5])}
        start.update({vr(names[n]): float(p[_PARAMS.index(n)]) for n in param_names})
        fmu = FMUAdapter(handle)
        try:
            return _run(
                loop, handle, fmu, ctrl_fun, names, start, x0, p, need_w, n_steps, step, coupling, param_names
            )
        finally:
            fmu.close()


def _run(loop, handle, fmu, ctrl_fun, names, start, x0, p, need_w, n_steps, h, coupling, param_names):
    t0 = float(loop.t0)
    vr = handle.vr
    wall = time.perf_counter()
    fmu.instantiate(t0, start)
    meas_buf = fmu.buffer([vr(names[n]) for n in _STATES])
    in_names = _TORQUES + (_W if need_w else ())
    in_buf = fmu.buffer([vr(names[n]) for n in in_names])
    ctrl = BufferedFunction(ctrl_fun)
    ctrl.args[3][:] = p
    w_fun = loop.disturbance.profile.function if need_w else None
    states = np.empty((n_steps + 1, loop.n_core))
    taus = np.empty((n_steps + 1, 2))
    xc = np.array(x0[5 : loop.n_core], dtype=float)
    meas = fmu.get(meas_buf).copy()
    states[0] = np.concatenate([meas, xc])
    loop_start = time.perf_counter()
    rhs = _StageRHS(fmu, ctrl, meas_buf, in_buf, 2) if coupling == "stage" else None
    xs = fmu.read_states().copy() if fmu.interface == "ME" else None
    for k in range(n_steps):
        t = t0 + k * h
        if need_w:
            in_buf.view[2:] = np.asarray(w_fun(t), dtype=float).ravel()
        if coupling == "stage":
            ctrl.args[0][:] = xc
            ctrl.args[1][:] = meas
            ctrl.args[2][0] = t
            taus[k] = ctrl()[0]
            xs, xc = _stage_step(rhs, t, xs, xc, h)
        else:
            ctrl.args[0][:] = xc
            ctrl.args[1][:] = meas
            ctrl.args[2][0] = t
            tau, xc_dot = ctrl()
            taus[k] = tau
            in_buf.view[:2] = tau
            fmu.set(in_buf)
            if fmu.interface == "CS":
                fmu.do_step(t, h)
            else:
                _advance_me_zoh(fmu, t, h)
            xc = xc + h * xc_dot
        meas = fmu.get(meas_buf).copy()
        if not math.isfinite(float(meas.sum()) + float(xc.sum())):
            raise SimulationError(f"co-simulation diverged at t = {t + h:.6g} s")
        states[k + 1, :5] = meas
        states[k + 1, 5:] = xc
    loop_seconds = time.perf_counter() - loop_start
    ctrl.args[0][:] = xc
    ctrl.args[1][:] = meas
    ctrl.args[2][0] = t0 + n_steps * h
    taus[n_steps] = ctrl()[0]
    meta = {
        "method": f"cosim-{fmu.interface}",
        "fmu": str(handle.path),
        "fmi_version": handle.fmi_version,
        "interface": fmu.interface,
        "coupling": coupling,
        "step": h,
        "dt": h,
        "duration": n_steps * h,
        "steps": n_steps,
        "loop_seconds": loop_seconds,
        "wall_seconds": time.perf_counter() - wall,
        "steps_per_second": n_steps / loop_seconds if loop_seconds > 0 else None,
        "parameters_set": list(param_names),
        "mapping": {k: v for k, v in names.items() if k != v},
        "controller": loop.controller.name,
        "reference": loop.reference.name,
        "disturbance": loop.disturbance.name,
        "fmu_messages": fmu.messages[-5:],
    }
    return _result(loop, states, taus, p, t0, h, meta)


def _result(loop, states, taus, p, t0, h, meta) -> SimulationResult:
    times = t0 + h * np.arange(states.shape[0])
    return assemble_result(loop, times, states, p, meta, torques=taus)
