"""Operating point of a closed loop: plant point by name, equilibrium check, trim.

For an ADRC loop (a loop with ``x0(plant_x0, p, disturbance)``, a ``plant`` state group,
``b0``, ``output`` and ``control_input``) the point is given on the plant: its states and
inputs by name (layout defaults otherwise). The set-point is the output's value, the ESO
starts on the true output (:meth:`~.adrc.ADRCLoop.x0`) with the disturbance estimate
``−b0·u_c0``: at a plant equilibrium held by ``u_c0`` that is the closed loop's equilibrium
(``y^(ρ) = f + b0 u_c = 0``, so the total disturbance is ``−b0 u_c0``). *Trim* solves the
disturbance estimate (equivalently the constant control input ``u_c0``) by Gauss-Newton on
``f(x0(d), u0, p0) = 0``. Any other loop takes its own states and inputs by name and cannot
be trimmed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, Signal

from .user_model import NamedModel, set_parameters

__all__ = ["operating_point", "is_adrc_loop", "EQUILIBRIUM_TOL", "TRIM_ITERATIONS"]

#: Equilibrium test: ``max |xdot| <= EQUILIBRIUM_TOL · max(1, |x0|, |u0|)`` (as
#: :func:`dmeda_ctrl.analysis.linearise`).
EQUILIBRIUM_TOL = 1e-8

#: Gauss-Newton iterations of the trim.
TRIM_ITERATIONS = 30


def is_adrc_loop(loop: Any) -> bool:
    """True if *loop* is an ADRC loop (operating point given on the plant).

    Parameters
    ----------
    loop : object

    Returns
    -------
    bool
        Whether the operating point is given on the plant's states.
    """
    return (
        callable(getattr(loop, "x0", None))
        and "plant" in getattr(loop.states, "groups", {})
        and all(hasattr(loop, a) for a in ("b0", "output", "control_input"))
    )


def _vector(lay: Layout, values: Mapping[str, Any], what: str, where: str) -> np.ndarray:
    """*lay*'s defaults with *values* by name (names, finiteness checked; no bounds on states)."""
    if not values:
        return lay.defaults
    free = Layout(lay.name, tuple(Signal(s.name, s.unit, s.description, s.default) for s in lay))
    return set_parameters(free, values, where, what=what).defaults


def _residual(loop: Any, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.asarray(loop.f(x, u, p), dtype=float).ravel()


def _check(loop: Any, x: np.ndarray, u: np.ndarray, p: np.ndarray, where: str, advice: str) -> float:
    r = _residual(loop, x, u, p)
    names = loop.states.names
    if not np.all(np.isfinite(r)):
        bad = names[int(np.flatnonzero(~np.isfinite(r))[0])]
        raise ModelError(f"{where}: d{bad}/dt is not finite at the operating point (check the parameters)")
    scale = max(1.0, float(np.abs(x).max(initial=0.0)), float(np.abs(u).max(initial=0.0)))
    drift = float(np.abs(r).max(initial=0.0))
    if drift > EQUILIBRIUM_TOL * scale:
        k = int(np.flatnonzero(np.abs(r) > EQUILIBRIUM_TOL * scale)[0])  # the first moving state
        raise ModelError(
            f"{where}: the operating point is not an equilibrium: d{names[k]}/dt = {r[k]:.3g}; {advice}"
        )
    return drift


def _trim(loop: Any, xp: np.ndarray, u: np.ndarray, p: np.ndarray, d0: float) -> np.ndarray:
    """The closed-loop state with the disturbance estimate that best zeroes ``f`` (Gauss-Newton)."""
    base = np.asarray(loop.x0(xp, p, disturbance=0.0), dtype=float)
    e = np.asarray(loop.x0(xp, p, disturbance=1.0), dtype=float) - base
    xs = ca.MX.sym("x", base.size)
    jac = ca.Function("trim_jacobian", [xs], [ca.jacobian(loop.f(xs, u, p), xs)])
    d = d0
    for _ in range(TRIM_ITERATIONS):
        x = base + e * d
        r = _residual(loop, x, u, p)
        J = np.asarray(jac(x), dtype=float) @ e
        den = float(J @ J)
        if not np.isfinite(den) or den == 0.0:
            break
        step = float(J @ r) / den
        d -= step
        if abs(step) <= 1e-15 * max(1.0, abs(d)):  # the step is at the rounding level of d
            break
    return base + e * d


def _adrc_point(
    loop: Any,
    named: NamedModel | None,
    x0: Mapping[str, Any],
    u0: Mapping[str, Any],
    trim: bool,
    where: str,
    p: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    plant = loop.states.group("plant")
    for name in x0:
        if name in loop.states.names and name not in plant.names:
            raise ModelError(f"--x0 {name}: an observer state; it starts on the plant's output")
    xp = _vector(plant, x0, "plant state", "--x0")
    ci = loop.control_input
    ref = loop.inputs.names[0]
    if ref in u0:
        raise ModelError(f"--u0 {ref}: the set-point is the value of {loop.output} at x0")
    others = loop.inputs.names[1:]
    if named is not None:
        uplant = _vector(named.inputs, u0, "plant input", "--u0")
        uc0 = float(uplant[named.inputs.index(ci)])
        rest = {n: float(uplant[named.inputs.index(n)]) for n in others}
    else:
        valid = Layout("u", (*loop.inputs.signals[1:],), title="plant input") if others else None
        uc0 = float(u0.get(ci, 0.0))
        extra = {n: v for n, v in u0.items() if n != ci}
        rest = dict(zip(others, _vector(valid, extra, "plant input", "--u0"))) if valid else {}
        if extra and valid is None:
            raise ModelError(f"--u0: unknown plant input {next(iter(extra))!r}; the loop's input is {ci!r}")
    u = np.array([xp[plant.index(loop.output)], *(rest[n] for n in others)], dtype=float)
    if trim:
        x = _trim(loop, xp, u, p, 0.0 - loop.b0 * uc0)
        advice = f"no constant {ci} holds this state (--trim)"
    else:
        x = np.asarray(loop.x0(xp, p, disturbance=0.0 - loop.b0 * uc0), dtype=float)
        advice = f"pass --trim to solve {ci} for it, or give --x0/--u0 at an equilibrium"
    return x, u, p, _check(loop, x, u, p, where, advice)


def operating_point(
    loop: Any,
    named: NamedModel | None,
    x0: Mapping[str, Any],
    u0: Mapping[str, Any],
    trim: bool,
    where: str,
    p: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The closed loop's equilibrium ``(x0, u0, p0)`` and its residual ``max |f|``.

    Parameters
    ----------
    loop : object
        The closed loop (:data:`~.entry.LOOP_PROTOCOL`).
    named : NamedModel or None
        The plant when the loop was closed from it (its input layout names ``u0``).
    x0, u0 : mapping
        States / inputs by name (the plant's for an ADRC loop).
    trim : bool
        Solve the constant control input (ADRC loops only).
    where : str
        The model, for messages.
    p : ndarray, optional
        Parameter vector (default: the loop's parameter defaults).

    Returns
    -------
    (ndarray, ndarray, ndarray, float)
        ``(x0, u0, p0, residual)``: a residual above :data:`EQUILIBRIUM_TOL` is refused.

    Raises
    ------
    ModelError
        Unknown names, a point that is not an equilibrium, a trim that finds none.
    """
    p = loop.parameters.defaults if p is None else np.asarray(p, dtype=float)
    if is_adrc_loop(loop):
        return _adrc_point(loop, named, x0, u0, trim, where, p)
    if trim:
        raise ModelError(f"{where}: --trim needs an ADRC loop (x0(plant_x0, p, disturbance), b0, output)")
    x = _vector(loop.states, x0, "state", "--x0")
    u = _vector(loop.inputs, u0, "input", "--u0")
    return x, u, p, _check(loop, x, u, p, where, "give --x0/--u0 at an equilibrium")
