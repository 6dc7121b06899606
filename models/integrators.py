"""The one classical RK4 step of the toolbox, symbolic and numeric.

Every fixed-step integration — the compiled simulator, the shift-register delay path, the
Co-Simulation FMU's internal step and the co-simulation master — uses these functions, so
the stage times and coefficients are the same everywhere.

Stage times
    ``k1`` at ``t``, ``k2``/``k3`` at ``t + h/2`` and ``k4`` at ``t + END_FRACTION·h`` with
    ``END_FRACTION = 1 − 1e-9``: the last stage sees the open interval ``(t, t + h)``, so
    a piecewise-constant input with a jump exactly on the time grid (a square-wave edge, a
    table kink, a zero-order-held input) acts from the step it starts in, not a quarter of
    a step early.  For smooth right-hand sides the difference to ``t + h`` is O(1e-9·h).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["END_FRACTION", "rk4_expr", "rk4_step", "rk4_numeric"]

#: Fraction of the step at which the last RK4 stage is evaluated (see the module docstring).
END_FRACTION = 1.0 - 1e-9


def rk4_expr(rate: Callable[[Any, Any], Any], x: Any, t: Any, h: Any) -> Any:
    """One RK4 step as an expression (CasADi or NumPy), ``x_next = x + h/6 (k1 + 2k2 + 2k3 + k4)``.

    Parameters
    ----------
    rate : callable
        ``rate(x, t) -> xdot``.
    x, t, h : expression or number
        State, time and step.

    Returns
    -------
    expression
        The state after the step.
    """
    k1 = rate(x, t)
    k2 = rate(x + 0.5 * h * k1, t + 0.5 * h)
    k3 = rate(x + 0.5 * h * k2, t + 0.5 * h)
    k4 = rate(x + h * k3, t + END_FRACTION * h)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step(f: ca.Function, dt: float | None = None, name: str = "rk4_step") -> ca.Function:
    """One RK4 step of ``f(x, t, *rest) -> xdot`` as a named CasADi Function.

    Parameters
    ----------
    f : casadi.Function
        Right-hand side; its first two inputs are the state and the time, further inputs
        (parameters, noise, held inputs) are constant over the step.
    dt : float, optional
        Fixed step.  ``None`` adds a last input ``h`` (the step as an argument).
    name : str
        Name of the Function.

    Returns
    -------
    casadi.Function
        ``name(x, t, *rest[, h]) -> x_next`` with the input names of *f*.
    """
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    names = [f.name_in(i) for i in range(f.n_in())]
    h: Any = dt
    if dt is None:
        h = ca.SX.sym("h")
        ins, names = ins + [h], names + ["h"]
    x, t, rest = ins[0], ins[1], ins[2 : len(names) - (dt is None)]

    def rate(xx: Any, tt: Any) -> Any:
        return f(xx, tt, *rest)

    x_next = rk4_expr(rate, x, t, h)
    return ca.Function(name, ins, [x_next], names, ["x_next"], {"cse": True})


def rk4_numeric(
    rate: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, h: float
) -> np.ndarray:
    """One RK4 step on NumPy arrays (the co-simulation master's master-side integration).

    Parameters
    ----------
    rate : callable
        ``rate(t, x) -> xdot`` (must return a fresh array or a copy).
    t : float
        Time at the start of the step.
    x : ndarray
        State at *t*.
    h : float
        Step.

    Returns
    -------
    ndarray
        The state at ``t + h``.
    """
    return np.asarray(rk4_expr(lambda xx, tt: np.array(rate(tt, xx), dtype=float), x, t, h))
