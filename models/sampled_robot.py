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
robot's ``track`` (metrics, CSV, figure) on the sample grid.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_int, require_positive

from .discrete_robot import DiscreteDmeDa
from .integrators import rk4_step
from .plant import plant_model
from .results import SimulationResult, assemble_result
from .sampled import DEFAULT_STATE_BOUND, SampledSimulation
from .tracking_loop import ClosedLoop

__all__ = ["simulate_sampled_robot", "robot_sample_function", "sampled_robot_result"]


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

    Returns
    -------
    SampledSimulation
        ``u`` holds the torques (K, 2), ``y`` the measured plant states (K, 5).

    Raises
    ------
    DivergenceError
        A state became non-finite or exceeded *state_bound*.
    ModelError
        A loop with delay states, bad duration or state.
    """
    if not isinstance(loop, ClosedLoop) or loop.states.size != loop.n_core or loop.n_core < 9:
        raise ModelError("simulate_sampled_robot needs a ClosedLoop with its ESO and no delay states")
    T = controller.period
    K = int(round(require_positive("duration", duration, ModelError) / T))
    if K < 1:
        raise ModelError(f"duration {duration:g} s is shorter than one sample ({T:g} s)")
    bound = require_positive("state_bound", state_bound, ModelError)
    check_limit("samples", (K + 1) * (5 + controller.n_state), f"the sampled run of {K} samples")
    x_full = loop.x0() if x0 is None else loop.states.vector(base=x0)
    xp = x_full[:5]
    s0 = np.concatenate([x_full[5:9], np.zeros(controller.n_state - 4)])
    pp = loop.parameters.part(loop.p0, "plant")
    times = loop.t0 + np.arange(K) * T
    run = robot_sample_function(loop, controller, substeps).mapaccum("robot_sampled_run", K, [0, 1], [0, 1])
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
        t=loop.t0 + np.arange(K + 1) * T,
        plant_states=plant_states,
        controller_states=ctrl_states,
        u=taus.T,
        y=ys.T,
    )


def sampled_robot_result(
    loop: ClosedLoop, controller: DiscreteDmeDa, run: SampledSimulation, meta: dict[str, Any]
) -> SimulationResult:
    """The :class:`~.results.SimulationResult` of a sampled run, at its samples.

    The states are the plant's and the discrete ESO's (its first four states, the layout of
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
    states = np.hstack([run.plant_states, run.controller_states[:, :4]])
    return assemble_result(loop, run.t, states, loop.p0, meta, applied=tau, torques=tau)
