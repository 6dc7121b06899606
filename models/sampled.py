"""Sampled-data simulation: a discrete controller against the continuous plant of an ADRC loop.

:func:`simulate_sampled` runs, per sample k (period T)::

    y[k]            = x_plant(kT)[output]
    u[k], s[k+1]    = ctrl_step(s[k], y[k], r[k])
    x_plant((k+1)T) = RK4 (the toolbox's one, :func:`~.integrators.rk4_step`) over
                      ``substeps`` steps of T/substeps with u[k] held (zero-order hold)

The plant is the loop's own (``ADRCLoop.cut`` with the loop broken at the controlled input),
so the same model the continuous loop integrates; the other loop inputs (disturbances, further
plant inputs) are held per sample as well.  The whole run is one CasADi ``mapaccum``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_int, require_positive

from .adrc import ADRCLoop
from .discrete_control import DiscreteController
from .integrators import rk4_step

__all__ = ["SampledSimulation", "simulate_sampled", "sample_function", "DEFAULT_STATE_BOUND"]

#: Default magnitude beyond which a sampled run is reported as diverged.
DEFAULT_STATE_BOUND = 1e12


@dataclass(frozen=True)
class SampledSimulation:
    """A sampled-data run (:func:`simulate_sampled`).

    Attributes
    ----------
    t : ndarray (K + 1,)
        Sample times [s].
    plant_states : ndarray (K + 1, n_plant)
        Plant state at the samples.
    controller_states : ndarray (K + 1, n_state)
        Controller state at the samples.
    u : ndarray (K,) or (K, n_u)
        Command held over ``[kT, (k+1)T)``.
    y : ndarray (K,) or (K, n_y)
        Measurement at the samples.
    """

    t: np.ndarray
    plant_states: np.ndarray
    controller_states: np.ndarray
    u: np.ndarray
    y: np.ndarray


def sample_function(loop: ADRCLoop, controller: DiscreteController, substeps: int = 4) -> ca.Function:
    """One sample of the closed loop: ``sample(x, s, u, p) -> (x_next, s_next, u_c, y)``.

    Parameters
    ----------
    loop : ADRCLoop
        Supplies the plant (``cut``), the layouts and the output.
    controller : DiscreteController
        The discrete controller (its period is the sample).
    substeps : int
        RK4 steps per sample (≥ 1).

    Returns
    -------
    casadi.Function
        *x*: plant state, *s*: controller state, *u*: loop inputs ``(r, others)``, *p*: parameters.
    """
    m = require_int("substeps", substeps, 1, 10_000, ModelError)
    plant = loop.states.group("plant")
    nx, n_eso = plant.size, loop.states.size - plant.size
    j = plant.index(loop.output)
    x, t, uc = ca.SX.sym("x", nx), ca.SX.sym("t"), ca.SX.sym("u_c")
    u, p = ca.SX.sym("u", loop.inputs.size), ca.SX.sym("p", loop.parameters.size)
    xdot = loop.cut(ca.vertcat(x, ca.SX.zeros(n_eso)), uc, u, p)[0][:nx]
    rate = ca.Function("plant_rate", [x, t, uc, u, p], [xdot], ["x", "t", "u_c", "u", "p"], ["xdot"])
    rk = rk4_step(rate, controller.period / m)
    s = ca.SX.sym("s", controller.n_state)
    y = x[j]
    u_c, s_next = controller.ctrl_step(s, y, u[0])
    xk = x
    for i in range(m):
        xk = rk(xk, i * controller.period / m, u_c, u, p)
    return ca.Function(
        "sampled_step",
        [x, s, u, p],
        [xk, s_next, u_c, y],
        ["x", "s", "u", "p"],
        ["x_next", "s_next", "u_c", "y"],
    )


def simulate_sampled(
    loop: ADRCLoop,
    controller: DiscreteController,
    duration: float,
    *,
    substeps: int = 4,
    plant_x0: Any = None,
    controller_state: Any = None,
    u: Any = None,
    p: Any = None,
    state_bound: float = DEFAULT_STATE_BOUND,
) -> SampledSimulation:
    """Run *controller* against the continuous plant of *loop* (see the module text).

    Parameters
    ----------
    loop : ADRCLoop
        The plant and its layouts.
    controller : DiscreteController
        From :func:`~.discrete_control.discretise` (of this loop).
    duration : float
        Length [s]; ``K = round(duration / T)`` samples (≥ 1).
    substeps : int
        RK4 steps per sample.
    plant_x0 : array_like, optional
        Initial plant state (default: the layout's defaults).
    controller_state : array_like, optional
        Initial controller state (default: the observer started as the continuous loop's
        :meth:`~.adrc.ADRCLoop.x0`, empty history).
    u : array_like, optional
        Loop inputs ``(r, others)``: one vector held for the run, or one row per sample (K, n_u).
    p : array_like, optional
        Parameters (default: the layout's defaults).
    state_bound : float
        A plant or controller state beyond this magnitude is a divergence.

    Returns
    -------
    SampledSimulation

    Raises
    ------
    DivergenceError
        A state became non-finite or exceeded *state_bound* (the time is in the message).
    ModelError
        Bad duration, inputs or states.
    """
    T = controller.period
    K = int(round(require_positive("duration", duration, ModelError) / T))
    if K < 1:
        raise ModelError(f"duration {duration:g} s is shorter than one sample ({T:g} s)")
    bound = require_positive("state_bound", state_bound, ModelError)
    plant = loop.states.group("plant")
    check_limit("samples", (K + 1) * (plant.size + controller.n_state), f"the sampled run of {K} samples")
    pv = loop.parameters.defaults if p is None else loop.parameters.vector(base=p)
    xp = plant.defaults if plant_x0 is None else plant.vector(base=plant_x0)
    if controller_state is None:
        s0 = controller.state_from_observer(loop.x0(xp, pv)[plant.size :])
    else:
        s0 = controller.states.vector(base=controller_state)
    inputs = _inputs(loop, u, K)
    run = sample_function(loop, controller, substeps).mapaccum("sampled_run", K, [0, 1], [0, 1])
    xs, ss, uc, ys = (np.asarray(v, dtype=float) for v in run(xp, s0, inputs, pv))
    plant_states = np.vstack([xp, xs.T])
    ctrl_states = np.vstack([s0, ss.T])
    both = np.hstack([plant_states, ctrl_states])
    bad = ~np.all(np.isfinite(both) & (np.abs(both) <= bound), axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        kind = "non-finite" if not np.all(np.isfinite(both[k])) else f"beyond {bound:g}"
        raise DivergenceError(f"sampled loop diverged at t = {k * T:g} s: state {kind}", k * T, kind)
    return SampledSimulation(
        t=np.arange(K + 1) * T,
        plant_states=plant_states,
        controller_states=ctrl_states,
        u=uc.ravel(),
        y=ys.ravel(),
    )


def _inputs(loop: ADRCLoop, u: Any, K: int) -> np.ndarray:
    if u is None:
        return np.tile(loop.inputs.defaults[:, None], (1, K))
    arr = np.asarray(u, dtype=float)
    if arr.ndim == 1:
        return np.tile(loop.inputs.vector(base=arr)[:, None], (1, K))
    if arr.shape != (K, loop.inputs.size) or not np.all(np.isfinite(arr)):
        raise ModelError(
            f"u needs one finite row of {loop.inputs.size} inputs per sample ({K}), got {arr.shape}"
        )
    return arr.T.copy()
