"""Sampled-data simulation of the robot: the discrete DME-DA controller against the continuous plant.

:func:`simulate_sampled_robot` runs, per sample k at ``t_k = t0 + kT``::

    y[k]            = (x, y, θ, v, ω)(t_k)                  the plant state, measured
    r[k]            = reference(t_k)                        (REFERENCE_LAYOUT)
    τ[k], s[k+1]    = ctrl_step(s[k], y[k], r[k])           (:func:`~.discrete_robot.discretise_dme_da`)
    x(t_(k+1))      = RK4 over ``substeps`` steps with τ[k] held and the loop's disturbance w(t)

on the plant, reference and disturbance of a continuous :class:`~.tracking_loop.ClosedLoop` (its
plant parameters, its initial state, the ESO started as the continuous loop's).  The whole run
is one CasADi ``mapaccum``; the result is a :class:`~.sampled.SampledSimulation`, and
:func:`sampled_robot_result` turns it into the :class:`~.results.SimulationResult` of the
robot's ``track`` (metrics, CSV, figure) on the sample grid.  :func:`sampled_robot_batch`
runs it once per parameter set (``dmeda sweep --period``).
"""

from __future__ import annotations

import threading
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError, RunStopped
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_int, require_positive

from .batch import METRIC_NAMES, BatchResult
from .discrete_robot import DiscreteDmeDa
from .integrators import rk4_step
from .plant import plant_model
from .results import SimulationResult, assemble_result
from .sampled import DEFAULT_STATE_BOUND, SampledSimulation
from .tracking_loop import ClosedLoop

__all__ = [
    "simulate_sampled_robot",
    "robot_sample_function",
    "sampled_robot_batch",
    "sampled_robot_result",
    "unstable_eso_hint",
]


def robot_sample_function(loop: ClosedLoop, controller: DiscreteDmeDa, substeps: int = 4) -> ca.Function:
    """One sample: ``sample(x, s, t, p) -> (x_next, s_next, tau, y)`` (plant state x, controller state s).

    Parameters
    ----------
    loop : ClosedLoop
        Supplies the plant, the reference ``r(t)`` and the disturbance ``w(t)``.
    controller : DiscreteDmeDa
        The discrete controller (its period is the sample).
    substeps : int
        RK4 steps per sample (≥ 1).

    Returns
    -------
    casadi.Function
        *p*: the plant parameters (the ``plant`` group of the loop's parameters).
    """
    m = require_int("substeps", substeps, 1, 10_000, ModelError)
    plant = plant_model(loop.config.robot)
    x, t, tau = ca.SX.sym("x", 5), ca.SX.sym("t"), ca.SX.sym("tau", 2)
    p = ca.SX.sym("p", plant.f.numel_in(2))
    w = loop.disturbance.profile.function(t)
    rate = ca.Function(
        "robot_rate", [x, t, tau, p], [plant.f(x, tau, p, w)], ["x", "t", "tau", "p"], ["xdot"]
    )
    h = controller.period / m
    rk = rk4_step(rate, h)
    s, tk = ca.SX.sym("s", controller.n_state), ca.SX.sym("t_k")
    u, s_next = controller.ctrl_step(s, x, loop.reference.function(tk))
    xk = x
    for i in range(m):
        xk = rk(xk, tk + i * h, u, p)
    return ca.Function(
        "robot_sampled_step",
        [x, s, tk, p],
        [xk, s_next, u, x],
        ["x", "s", "t", "p"],
        ["x_next", "s_next", "tau", "y"],
    )


def simulate_sampled_robot(
    loop: ClosedLoop,
    controller: DiscreteDmeDa,
    duration: float,
    *,
    substeps: int = 4,
    x0: Any = None,
    state_bound: float = DEFAULT_STATE_BOUND,
    p: Any = None,
) -> SampledSimulation:
    """Run the discrete DME-DA *controller* on the plant of *loop* (see the module text).

    Parameters
    ----------
    loop : ClosedLoop
        Plant, reference, disturbance and initial state (:func:`~.tracking_loop.closed_loop`,
        without an actuation delay: a sampled delay is ``delay_samples`` of the controller).
    controller : DiscreteDmeDa
        From :func:`~.discrete_robot.discretise_dme_da`.
    duration : float
        Length [s]; ``K = round(duration / T)`` samples (≥ 1).
    substeps : int
        RK4 steps per sample.
    x0 : array_like, optional
        Initial closed-loop state of *loop* (plant then ESO; default ``loop.x0()``).
    state_bound : float
        A state beyond this magnitude is a divergence.
    p : array_like, optional
        The loop's parameter vector (default ``loop.p0``): its ``plant`` group is the simulated
        plant's (the controller keeps the design it was discretised with).

    Returns
    -------
    SampledSimulation
        ``u`` holds the torques (K, 2), ``y`` the measured plant states (K, 5).

    Raises
    ------
    DivergenceError
        A state became non-finite or exceeded *state_bound*.
    ModelError
        A loop with delay states, bad duration, state or parameter vector.
    """
    run, times, bound = _prepared(loop, controller, duration, substeps, state_bound)
    return _run(loop, controller, run, times, bound, x0, p)


def _prepared(
    loop: ClosedLoop, controller: DiscreteDmeDa, duration: float, substeps: int, state_bound: float
) -> tuple[ca.Function, np.ndarray, float]:
    """The checks and the mapped run of :func:`simulate_sampled_robot`: (run, sample times, bound)."""
    if not isinstance(loop, ClosedLoop) or loop.states.size != loop.n_core or loop.n_core < 9:
        raise ModelError("simulate_sampled_robot needs a ClosedLoop with its ESO and no delay states")
    T = controller.period
    K = int(round(require_positive("duration", duration, ModelError) / T))
    if K < 1:
        raise ModelError(f"duration {duration:g} s is shorter than one sample ({T:g} s)")
    bound = require_positive("state_bound", state_bound, ModelError)
    check_limit("samples", (K + 1) * (5 + controller.n_state), f"the sampled run of {K} samples")
    times = loop.t0 + np.arange(K) * T
    run = robot_sample_function(loop, controller, substeps).mapaccum("robot_sampled_run", K, [0, 1], [0, 1])
    return run, times, bound


def _run(
    loop: ClosedLoop,
    controller: DiscreteDmeDa,
    run: ca.Function,
    times: np.ndarray,
    bound: float,
    x0: Any,
    p: Any,
) -> SampledSimulation:
    """One run of the prepared *run* from *x0* with the parameters *p* (checked)."""
    T = controller.period
    x_full = loop.x0() if x0 is None else loop.states.vector(base=x0)
    pv = loop.p0 if p is None else np.asarray(p, dtype=float).ravel()
    if pv.size != loop.p0.size or not np.all(np.isfinite(pv)):
        raise ModelError(f"p needs {loop.p0.size} finite values, got {pv.size}")
    xp = loop.states.part(x_full, "plant")
    s0 = controller.start_state(loop.states.part(x_full, "eso"))
    pp = loop.parameters.part(pv, "plant")
    xs, ss, taus, ys = (np.asarray(v, dtype=float) for v in run(xp, s0, times[None, :], pp))
    plant_states, ctrl_states = np.vstack([xp, xs.T]), np.vstack([s0, ss.T])
    both = np.hstack([plant_states, ctrl_states])
    bad = ~np.all(np.isfinite(both) & (np.abs(both) <= bound), axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        kind = "non-finite" if not np.all(np.isfinite(both[k])) else f"beyond {bound:g}"
        raise DivergenceError(
            f"sampled robot loop diverged at t = {loop.t0 + k * T:g} s: state {kind}", k * T, kind
        )
    return SampledSimulation(
        t=loop.t0 + np.arange(times.size + 1) * T,
        plant_states=plant_states,
        controller_states=ctrl_states,
        u=taus.T,
        y=ys.T,
    )


def sampled_robot_result(
    loop: ClosedLoop, controller: DiscreteDmeDa, run: SampledSimulation, meta: dict[str, Any], p: Any = None
) -> SimulationResult:
    """The :class:`~.results.SimulationResult` of a sampled run, at its samples.

    The states are the plant's and the discrete ESO's (its ``observer`` states, the layout of
    the continuous loop's ``eso`` group), the applied and commanded torque the held ``τ[k]``
    (the last sample: the controller's next command); the loop's other outputs (reference,
    the kinematic command of the continuous law at the plant state, the ESO estimate, the
    true lumped disturbance under the applied torque, frame errors) and the tracking metrics
    are those of the continuous closed loop at these states (``core_outputs`` with the torque
    cut open).

    Parameters
    ----------
    loop : ClosedLoop
        The loop of :func:`simulate_sampled_robot` (a DME-DA loop without controller states).
    controller : DiscreteDmeDa
        The discrete controller of the run.
    run : SampledSimulation
        :func:`simulate_sampled_robot`'s result.
    meta : dict
        Settings recorded in the result.
    p : array_like, optional
        The run's parameter vector (default ``loop.p0``; :func:`simulate_sampled_robot`'s *p*).

    Returns
    -------
    SimulationResult
        The run at the controller's sampling instants (the module text lists the columns).

    Raises
    ------
    ModelError
        A loop with controller states (a baseline) or with the command as the delayed signal.
    """
    if loop.n_core != 9 or loop.options.delay_signal != "torque":
        raise ModelError("sampled_robot_result needs the DME-DA loop (plant, ESO) with torque actuation")
    last = controller.ctrl_step(
        run.controller_states[-1], run.plant_states[-1], loop.reference.function(run.t[-1])
    )
    tau = np.vstack([run.u, np.asarray(last[0], dtype=float).ravel()])
    states = np.hstack([run.plant_states, run.controller_states[:, controller.states.slice("observer")]])
    pv = loop.p0 if p is None else np.asarray(p, dtype=float).ravel()
    return assemble_result(loop, run.t, states, pv, meta, applied=tau, torques=tau)


def unstable_eso_hint(controller: DiscreteDmeDa) -> str:
    """What a diverged sampled run of the robot adds to its message when its ESO is unstable.

    Parameters
    ----------
    controller : DiscreteDmeDa
        The discrete controller of the run.

    Returns
    -------
    str
        ``"; the discrete ESO is unstable (METHOD at --period T s): try --method zoh"``, or empty
        when the discrete ESO is stable.
    """
    obs = controller.observer
    if obs.is_stable:
        return ""
    return f"; the discrete ESO is unstable ({obs.method} at --period {obs.period:g} s): try --method zoh"


def sampled_robot_batch(
    loop: ClosedLoop,
    controller: DiscreteDmeDa,
    parameters: Any,
    duration: float,
    *,
    substeps: int = 4,
    initial_offset: float = 0.0,
    stop: threading.Event | None = None,
) -> BatchResult:
    """:func:`simulate_sampled_robot` once per parameter set: the robot's sampled robustness runs.

    Every run is the run ``dmeda track --period`` makes of *loop* with that parameter vector
    (:func:`simulate_sampled_robot`, its metrics :func:`sampled_robot_result`'s, on the sample
    grid); the mapped run is built once.  The discrete controller keeps its design (from its
    configuration), so only the ``plant`` parameters may vary: a row that changes another one
    (a gain) would change nothing and is refused.

    Parameters
    ----------
    loop : ClosedLoop
        The DME-DA loop (plant, reference, disturbance).
    controller : DiscreteDmeDa
        The discrete controller.
    parameters : array_like (N, n_p)
        Full parameter vectors by the loop's ``parameters`` layout.
    duration : float
        Simulated time of each run [s].
    substeps : int
        RK4 steps of the plant per sample.
    initial_offset : float
        Lateral initial offset of every run [m].
    stop : threading.Event, optional
        Set to end the batch between two runs (:class:`~dmeda_ctrl.errors.RunStopped`).

    Returns
    -------
    BatchResult
        Metrics :data:`~.batch.METRIC_NAMES` (NaN for diverged runs), no seeds.

    Raises
    ------
    ModelError
        Parameter vectors of the wrong width, a varied parameter outside the ``plant`` group,
        or the refusals of :func:`simulate_sampled_robot`.
    """
    names = tuple(loop.parameters.names)
    p = np.atleast_2d(np.asarray(parameters, dtype=float))
    if p.ndim != 2 or p.shape[1] != len(names):
        raise ModelError(f"parameter sets must be N x {len(names)}, got shape {p.shape}")
    a, b = loop.parameters.groups["plant"]
    fixed = [j for j in range(len(names)) if not a <= j < b]
    changed = [names[j] for j in fixed if np.any(p[:, j] != loop.p0[j])]
    if changed:
        raise ModelError(
            f"{changed[0]}: the discrete controller keeps the design of its configuration, so with "
            "--period only the plant's parameters can vary (" + ", ".join(names[a:b]) + ")"
        )
    n = p.shape[0]
    metrics = {name: np.full(n, np.nan) for name in METRIC_NAMES}
    diverged, at = np.zeros(n, dtype=bool), np.full(n, np.nan)
    reasons: list[str | None] = [None] * n
    run, times, bound = _prepared(loop, controller, duration, substeps, DEFAULT_STATE_BOUND)
    x0 = loop.x0(initial_offset)
    hint = unstable_eso_hint(controller)
    for i in range(n):
        if stop is not None and stop.is_set():
            raise RunStopped("the batch was stopped")
        try:
            sim = _run(loop, controller, run, times, bound, x0, p[i])
        except DivergenceError as exc:
            diverged[i], reasons[i] = True, f"{exc}{hint}"
            at[i] = np.nan if exc.t is None else float(exc.t)
            continue
        values: dict[str, Any] = sampled_robot_result(loop, controller, sim, {}, p=p[i]).metrics.to_dict()
        for name in METRIC_NAMES:
            metrics[name][i] = np.nan if values[name] is None else float(values[name])
    meta = {"duration": float(duration), "runs": n, "period": controller.period, "substeps": int(substeps)}
    return BatchResult(p, names, metrics, diverged, tuple(reasons), at, (None,) * n, meta=meta)
