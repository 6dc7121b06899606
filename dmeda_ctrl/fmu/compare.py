"""Native reference solutions to compare FMU simulations against.

:func:`plant_solution` integrates the symbolic plant (``models.plant``) with CasADi's
CVODES under piecewise-linear torques — the same signal FMPy applies from an input table —
integrating each linear piece separately so no kink lies inside an integration interval.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ModelError, SimulationError

__all__ = ["plant_solution", "relative_difference", "rk4_fixed"]


def relative_difference(a, b) -> float:
    """max |a − b| / (1 + |b|) over all entries (mixed absolute/relative difference)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ModelError(f"shapes differ: {a.shape} vs {b.shape}")
    return float(np.max(np.abs(a - b) / (1.0 + np.abs(b))))


def plant_solution(
    times,
    table_t,
    table_u,
    params: RobotParameters | None = None,
    x0=None,
    p=None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> np.ndarray:
    """Plant states at *times* under torques linearly interpolated from a table.

    A repeated time stamp in the table is a jump (FMPy's convention for input events).

    Note
    ----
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
    x0 : 5 floats, optional
        Initial state (default 0).
    p : 11 floats, optional
        Parameter vector (default ``params.as_vector()``).
    """
    from dmeda_ctrl.models.plant import plant_model

    params = params or RobotParameters()
    plant = plant_model(params)
    times = np.asarray(times, dtype=float)
    tt = np.asarray(table_t, dtype=float)
    uu = np.asarray(table_u, dtype=float).reshape(tt.size, 2)
    pv = np.asarray(params.as_vector() if p is None else p, dtype=float)
    x = ca.SX.sym("x", 5)
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 5)  # u_a (2), slope (2), t_a
    u = q[0:2] + q[2:4] * (t - q[4])
    dae = {"x": x, "t": t, "p": q, "ode": plant.f(x, u, ca.DM(pv), ca.DM.zeros(5))}
    breaks = sorted({float(v) for v in tt if times[0] < v < times[-1]})
    bounds = [float(times[0]), *breaks, float(times[-1])]
    out = np.empty((times.size, 5))
    xk = np.zeros(5) if x0 is None else np.asarray(x0, dtype=float)
    out[0] = xk
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 1_000_000}
    for a, b in zip(bounds[:-1], bounds[1:]):
        eps = 1e-6 * (b - a)  # evaluate inside the piece: jumps sit on its ends
        ua = np.array([np.interp(a + eps, tt, uu[:, i]) for i in range(2)])
        ub = np.array([np.interp(b - eps, tt, uu[:, i]) for i in range(2)])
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


def rk4_fixed(step_function: ca.Function, x0, t0: float, h: float, n: int, u, p) -> np.ndarray:
    """Iterate ``step_function(t, x, u, p, h)`` n times (states after each step, incl. x0)."""
    out = np.empty((n + 1, len(x0)))
    out[0] = x = np.asarray(x0, dtype=float)
    for k in range(n):
        x = np.asarray(step_function(t0 + k * h, x, u, p, h), dtype=float).ravel()
        out[k + 1] = x
    return out
