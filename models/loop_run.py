"""Simulate any closed loop: a set-point step and a disturbance on one named input.

:func:`simulate_loop` runs a resolved ``--model`` loop (:class:`~.entry.ModelLoop`, not the
robot) from its operating point with

* the loop's reference (its first input, ``<output>_ref`` of an ADRC loop) stepped to a
  set-point at t = 0, and
* optionally an :class:`InputDisturbance` ``NAME:step|square|sine:AMPLITUDE[:PERIOD]``
  added to one input, where it enters:

  - a **loop input** (the reference, or a plant input the controller does not drive):
    added to that input of ``f(x, u, p)``;
  - the **control input** (the channel the loop is cut at, ``F`` of a cart-pole loop):
    added to what the *plant* receives, ``u_plant = u_c + d``, while the controller (its
    ESO) is fed its own command ``u_c`` — an actuator disturbance the controller does not
    measure, which the ESO sees as part of the total disturbance.  The loop's states must
    then name the plant's rows (a ``plant`` group, as an ADRC loop's do).

Integration is the toolbox's fixed-step RK4 (:func:`~.integrators.rk4_step`, the time
varying input evaluated at the stages; a square edge on the grid is not seen inside the
step before it).  The run is checked before anything is reported: every state finite and
within ``state_bound × scale`` (``scale = max(1, |x0_i|, |r0|, |r|, |A|)``), and at a few
samples the RK4 stability region (eigenvalues of ``∂ẋ/∂x``) and the step-doubling error
(the same checks as :mod:`.monitor`); a failure raises
:class:`~dmeda_ctrl.errors.DivergenceError` with one line.  Metrics: :mod:`.loop_metrics`;
the disturbance: :mod:`.input_disturbance`; the result: :mod:`.loop_simulation` (both
re-exported here).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_finite, require_positive

from .adrc import ADRCLoop
from .adrc_parts import control_index
from .input_disturbance import DISTURBANCE_KINDS, InputDisturbance
from .integrators import rk4_step
from .loop_checks import check_run
from .loop_simulation import LoopSimulation, loop_result, output_names, unique_names
from .monitor import MonitorOptions

__all__ = [
    "DISTURBANCE_KINDS",
    "InputDisturbance",
    "LoopSimulation",
    "PreparedRun",
    "loop_result",
    "output_names",
    "prepare_loop_run",
    "simulate_loop",
    "unique_names",
]


# --------------------------------------------------------------------------- the loop's pieces
@dataclass(frozen=True)
class _Wiring:
    """Symbolic closed loop with the disturbance in place: ``rate(x, t, p, u)`` and helpers."""

    rate: ca.Function
    signals: ca.Function  # (x, t, p, u) -> (u applied, command, disturbance, y, estimation)


def disturbance_target(ml: Any, dist: InputDisturbance | None) -> tuple[str, int] | None:
    """("input" | "control", index) of the disturbed input."""
    if dist is None:
        return None
    loop = ml.loop
    if dist.name in loop.inputs.names:
        return "input", loop.inputs.index(dist.name)
    controls = ml.control_inputs
    if dist.name in controls:
        if "plant" not in getattr(loop.states, "groups", {}):
            raise ModelError(
                f"--disturbance {dist.name}: a disturbance on the control input needs the loop's "
                "states to have a 'plant' group (which rows are the plant's)"
            )
        return "control", controls.index(dist.name)
    valid = [*loop.inputs.names, *controls]
    close = difflib.get_close_matches(dist.name, valid, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise ModelError(f"--disturbance: the loop has no input {dist.name!r}; {hint}valid: {', '.join(valid)}")


def _estimation(loop: ADRCLoop, x: Any, u: Any, p: Any, command: Any, d_plant: Any) -> Any:
    """``(z_{ρ+1} − f, z_1 − y)``: f = y^(ρ) along the plant with its applied input − b0·u_c."""
    xp = loop.states.part(x, "plant")
    z = loop.states.part(x, "eso")
    uplant = loop.control(x, u, p)
    if d_plant is not None:
        uplant = uplant + d_plant
    j = loop.states.group("plant").index(loop.output)
    xs, us = ca.SX.sym("xp", xp.numel()), ca.SX.sym("up", uplant.numel())
    xdot = loop.plant(xs, us, p)
    deriv = xs[j]
    for _ in range(loop.relative_degree):  # the inputs held over the derivative
        deriv = ca.jtimes(deriv, xs, xdot)
    y_rho = ca.substitute([deriv], [xs, us], [xp, uplant])[0]
    f_true = y_rho - loop.b0 * command
    return ca.vertcat(z[z.numel() - 1] - f_true, z[0] - xp[j])


def _wire(ml: Any, dist: InputDisturbance | None, target: tuple[str, int] | None) -> _Wiring:
    loop = ml.loop
    nx, nu, npar = loop.states.size, loop.inputs.size, loop.parameters.size
    n_cut = loop.cut.numel_in(1)
    x, t, p, u = ca.SX.sym("x", nx), ca.SX.sym("t"), ca.SX.sym("p", npar), ca.SX.sym("u", nu)
    d = dist.part().expr(t) if dist is not None else ca.SX(0)
    ua = u
    if target is not None and target[0] == "input":
        ua = u + d * ca.DM.eye(nu)[:, target[1]]
    up_sym = ca.SX.sym("u_p", n_cut)
    command_all = loop.cut(x, up_sym, ua, p)[1]
    if ca.depends_on(command_all, up_sym):
        raise ModelError("the loop's cut: the controller's output u_c must not depend on u_p")
    command_all = ca.substitute(command_all, up_sym, ca.SX.zeros(n_cut))
    xdot = loop.f(x, ua, p)
    d_plant = None
    if target is not None and target[0] == "control":
        e = ca.DM.eye(n_cut)[:, target[1]]
        disturbed = loop.cut(x, command_all + d * e, ua, p)[0]
        a, b = loop.states.groups["plant"]
        xdot = ca.vertcat(xdot[:a], disturbed[a:b], xdot[b:])
        if isinstance(loop, ADRCLoop):
            d_plant = d * ca.DM.eye(loop.control(x, ua, p).numel())[:, control_index(loop)]
    command = command_all[0]
    y = loop.outputs(x, ua, p)
    est = _estimation(loop, x, ua, p, command, d_plant) if isinstance(loop, ADRCLoop) else ca.SX(0, 1)
    names = ["x", "t", "p", "u"]
    rate = ca.Function("loop_rate", [x, t, p, u], [xdot], names, ["xdot"])
    signals = ca.Function(
        "loop_signals", [x, t, p, u], [ua, command, d, y, est], names, ["ua", "command", "d", "y", "est"]
    )
    return _Wiring(rate, signals)


# --------------------------------------------------------------------------- the run
def simulate_loop(
    ml: Any,
    duration: float,
    dt: float,
    *,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
    options: MonitorOptions | None = None,
) -> LoopSimulation:
    """Run a resolved loop from its operating point (module docstring).

    Parameters
    ----------
    ml : ModelLoop
        :func:`~.entry.resolve_model` of a model other than the robot.
    duration, dt : float
        Simulated time and fixed RK4 step [s] (``dt < duration``).
    setpoint : float, optional
        The reference from t = 0 (default: its operating-point value — no step).
    disturbance : InputDisturbance, optional
        A disturbance on one input of the loop.
    options : MonitorOptions, optional
        ``state_bound`` and ``step_tolerance`` of the checks.

    Returns
    -------
    LoopSimulation
        The checked run's signals by name and its step metrics.

    Raises
    ------
    ModelError
        The robot, bad times, an unknown disturbance input, a set-point that is not finite.
    LimitError
        More samples than the ``samples`` limit.
    DivergenceError
        A non-finite or unbounded state, or a failed fixed-step check.
    """
    prep = prepare_loop_run(ml, duration, dt, setpoint=setpoint, disturbance=disturbance, options=options)
    return prep.simulate(np.asarray(ml.p0, dtype=float))


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """A loop's run compiled once, for any parameter vector (:func:`prepare_loop_run`).

    Attributes
    ----------
    ml : ModelLoop
        The loop.
    run : casadi.Function
        ``(x0, t, p, u) -> states`` after each of the steps (fixed-step RK4, ``mapaccum``).
    times : ndarray
        The sample times [s].
    x0, u : ndarray
        Initial state and the held inputs (the set-point in the reference).
    wiring : _Wiring
        The symbolic loop with the disturbance in place.
    bound : ndarray
        The states' bounds of the checks (``state_bound × scale``).
    disturbance : InputDisturbance or None
        The input disturbance.
    options : MonitorOptions
        The checks' settings.
    """

    ml: Any
    wiring: _Wiring
    run: ca.Function
    times: np.ndarray
    x0: np.ndarray
    u: np.ndarray
    bound: np.ndarray
    disturbance: InputDisturbance | None
    options: MonitorOptions

    def simulate(self, p: np.ndarray) -> LoopSimulation:
        """One run with the parameters *p*: integrate, then :meth:`finish`.

        The same call as :meth:`~.sampled_loop.PreparedSampledRun.simulate`, so that a caller
        runs a prepared continuous or sampled loop alike.

        Parameters
        ----------
        p : ndarray (n_p,)
            The parameter vector.

        Returns
        -------
        LoopSimulation
            The checked run's signals and metrics.

        Raises
        ------
        DivergenceError
            A non-finite or unbounded state, or a failed fixed-step check.
        """
        p = np.asarray(p, dtype=float)
        traj = np.asarray(self.run(self.x0, self.times[None, :-1], p, self.u), dtype=float)
        return self.finish(traj, p)

    def finish(self, traj: np.ndarray, p: np.ndarray) -> LoopSimulation:
        """Check one integrated run and compute its signals and metrics.

        Parameters
        ----------
        traj : ndarray (n_x, steps)
            The states after each step (:attr:`run`'s output for parameters *p*).
        p : ndarray (n_p,)
            Its parameter vector.

        Returns
        -------
        LoopSimulation
            The checked run's signals and metrics (a diverged run raises instead).

        Raises
        ------
        DivergenceError
            A non-finite or unbounded state, or a failed fixed-step check.
        """
        times, u, wiring = self.times, self.u, self.wiring
        states = np.vstack([self.x0, traj.T])
        names = self.ml.loop.states.names
        probe = check_run(wiring.rate, times, states, p, u, self.bound, names, self.options)
        return loop_result(self.ml, times, states, wiring.signals, p, u, self.disturbance, probe)


def prepare_loop_run(
    ml: Any,
    duration: float,
    dt: float,
    *,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
    options: MonitorOptions | None = None,
) -> PreparedRun:
    """The run of :func:`simulate_loop` built once, to integrate many parameter vectors.

    The checks' bounds do not depend on the parameters, so every run of a batch is checked
    as :func:`simulate_loop` checks it.

    Parameters
    ----------
    ml : ModelLoop
        A resolved loop other than the robot.
    duration, dt : float
        Simulated time and fixed RK4 step [s].
    setpoint : float, optional
        The reference from t = 0.
    disturbance : InputDisturbance, optional
        A disturbance on one input.
    options : MonitorOptions, optional
        The checks' settings.

    Returns
    -------
    PreparedRun
        The compiled integrator, time grid, initial state and checks of the run.
    """
    steps, h = check_times(ml, duration, dt)
    opts = options or MonitorOptions()
    u = np.array(ml.u0, dtype=float)
    r0 = float(u[0])
    if setpoint is not None:
        u[0] = require_finite("--setpoint", setpoint, ModelError)
    target = disturbance_target(ml, disturbance)
    wiring = _wire(ml, disturbance, target)
    x0 = np.asarray(ml.x0, dtype=float)
    times = np.arange(steps + 1) * h
    run = rk4_step(wiring.rate, h).mapaccum("loop_run", steps)
    amplitude = abs(disturbance.amplitude) if disturbance is not None else 0.0
    scale = np.maximum.reduce(
        [np.ones_like(x0), np.abs(x0), np.full_like(x0, max(abs(r0), abs(u[0]), amplitude))]
    )
    return PreparedRun(ml, wiring, run, times, x0, u, opts.state_bound * scale, disturbance, opts)


def check_times(ml: Any, duration: float, dt: float) -> tuple[int, float]:
    """(steps, dt) of a run, refused before any work: not the robot, bad times, the sample limit."""
    if getattr(ml, "is_robot", False) or getattr(ml, "loop", None) is None:
        raise ModelError("simulate_loop runs a --model loop; the robot has its own simulate()")
    T = require_positive("--duration", duration, ModelError)
    h = require_positive("--dt", dt, ModelError)
    if h >= T:
        raise ModelError(f"--dt {h:g} s must be smaller than the simulated time ({T:g} s)")
    loop = ml.loop
    if loop.inputs.size == 0:
        raise ModelError(f"{ml.name}: the loop has no inputs, so no reference to step (its first input)")
    steps = int(round(T / h))
    width = loop.states.size + loop.inputs.size + loop.outputs.numel_out(0) + 3
    check_limit("samples", (steps + 1) * width, f"the simulation of {T:g} s at --dt {h:g} s")
    return steps, h
