"""Native reference solutions to compare FMU simulations against.

:func:`plant_solution` integrates the symbolic plant (``models.plant``) with CasADi's
CVODES under piecewise-linear torques — the same signal FMPy applies from an input table —
integrating each linear piece separately so no kink lies inside an integration interval.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ModelError, SimulationError
from dmeda_ctrl.models.plant import plant_model

__all__ = ["plant_solution", "relative_difference", "rk4_fixed"]


def relative_difference(a: ArrayLike, b: ArrayLike) -> float:
    """max |a − b| / (1 + |b|) over all entries (mixed absolute/relative difference).

    Parameters
    ----------
    a : array_like
        The values to check.
    b : array_like
        The reference (same shape).

    Returns
    -------
    float
        0 for equal arrays; absolute for small values, relative for large ones.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ModelError(f"shapes differ: {a.shape} vs {b.shape}")
    return float(np.max(np.abs(a - b) / (1.0 + np.abs(b))))


def plant_solution(
    times: ArrayLike,
    table_t: ArrayLike,
    table_u: ArrayLike,
    params: RobotParameters | None = None,
    x0: ArrayLike | None = None,
    p: ArrayLike | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> np.ndarray:
    """Plant states at *times* under torques linearly interpolated from a table.

    A repeated time stamp in the table is a jump (FMPy's convention for input events).

    Notes
    -----
    ``fmpy.simulate_fmu`` (0.3.32) applies an input table to a Model Exchange FMU only at
    communication points and input events (its CVode right-hand side does not re-apply
    it), so its result matches this solution tightly for *piecewise-constant* tables
    with explicit jumps (the solver is reset at each jump); for ramps it holds the input
    between output points.

    Parameters
    ----------
    times : array (N,)
        Output times (increasing; ``times[0]`` is the start).
    table_t, table_u : arrays (M,), (M, 2)
        Torque table (held constant outside its range, like FMPy's input).
    params : RobotParameters, optional
        Plant parameters (default: the paper's).
    x0 : array_like, optional
        Initial state (``PLANT_STATES`` order; default 0).
    p : array_like, optional
        Parameter vector (``PLANT_PARAMETERS`` order; default ``params.as_vector()``).
    rtol, atol : float
        CVODES tolerances.

    Returns
    -------
    ndarray (N, n_states)
        The states at *times*.
    """
    params = params or RobotParameters()
    plant = plant_model(params)
    times = np.asarray(times, dtype=float)
    tt = np.asarray(table_t, dtype=float)
    uu = np.asarray(table_u, dtype=float).reshape(tt.size, plant.inputs.size)
    pv = np.asarray(params.as_vector() if p is None else p, dtype=float)
    nx, nu = plant.states.size, plant.inputs.size
    x = plant.states.sym()
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 2 * nu + 1)  # u_a, slope, t_a
    u = q[0:nu] + q[nu : 2 * nu] * (t - q[2 * nu])
    dae = {"x": x, "t": t, "p": q, "ode": plant.f(x, u, ca.DM(pv), ca.DM.zeros(plant.disturbances.size))}
    breaks = sorted({float(v) for v in tt if times[0] < v < times[-1]})
    bounds = [float(times[0]), *breaks, float(times[-1])]
    out = np.empty((times.size, nx))
    xk = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float)
    out[0] = xk
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 1_000_000}
    for a, b in zip(bounds[:-1], bounds[1:]):
        eps = 1e-6 * (b - a)  # evaluate inside the piece: jumps sit on its ends
        ua = np.array([np.interp(a + eps, tt, uu[:, i]) for i in range(nu)])
        ub = np.array([np.interp(b - eps, tt, uu[:, i]) for i in range(nu)])
        slope = (ub - ua) / (b - a - 2 * eps)
        ua = ua - slope * eps
        idx = np.flatnonzero((times > a) & (times <= b))
        grid = list(times[idx])
        if not grid or grid[-1] < b:
            grid.append(b)
        try:
            integ = ca.integrator("plant_ref", "cvodes", dae, a, grid, opts)
            res = np.asarray(integ(x0=xk, p=np.concatenate([ua, slope, [a]]))["xf"], dtype=float)
        except RuntimeError as exc:
            raise SimulationError(f"CVODES failed on [{a:g}, {b:g}]: {exc}") from None
        out[idx] = res[:, : idx.size].T
        xk = res[:, -1]
    return out


def rk4_fixed(
    step_function: ca.Function, x0: ArrayLike, t0: float, h: float, n: int, u: Any, p: Any
) -> np.ndarray:
    """Iterate ``step_function(t, x, u, p, h)`` n times.

    Parameters
    ----------
    step_function : casadi.Function
        ``(t, x, u, p, h) -> x_next`` (e.g. :func:`~.build.rk4_step_function`).
    x0 : array_like
        Initial state.
    t0 : float
        Start time [s].
    h : float
        Step [s].
    n : int
        Number of steps.
    u, p : array_like
        Inputs and parameters, held constant.

    Returns
    -------
    ndarray (n + 1, len(x0))
        The states after each step, x0 included.
    """
    x = np.asarray(x0, dtype=float).ravel()
    out = np.empty((n + 1, x.size))
    out[0] = x
    for k in range(n):
        x = np.asarray(step_function(t0 + k * h, x, u, p, h), dtype=float).ravel()
        out[k + 1] = x
    return out
