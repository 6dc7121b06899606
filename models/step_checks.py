"""Fixed-step checks of the divergence monitor: the RK4 stability region and the probe.

``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24`` is the amplification of one classical RK4 step on
``ẋ = λx`` with ``z = dt·λ``.  :func:`probe_function` builds, for a closed loop and a step,
one CasADi Function returning the Jacobian ``∂ẋ/∂x``, the step-doubling difference
``x_dt/2,dt/2 − x_dt`` (the Richardson estimate of the step's local error is 16/15 of it)
and the norms and finiteness flags the monitor compares (so a check costs one call),
evaluated by :class:`~.monitor.DivergenceMonitor` at a few samples of a run; it is compiled
and cached like the simulator (a new process loads it, :func:`~.compiled.compile_cached`).
"""

from __future__ import annotations

import hashlib
import math
import weakref
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .compiled import compile_cached
from .fixed_step import loop_digest
from .integrators import rk4_expr
from .tracking_loop import ClosedLoop


def _sources() -> str:
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in ("step_checks.py", "integrators.py"):
        try:
            h.update((here / name).read_bytes())
        except OSError:  # pragma: no cover - a zip import: the module name stands in
            h.update(name.encode())
    return h.hexdigest()[:16]


_SOURCES = _sources()

__all__ = ["rk4_amplification", "unstable_modes", "stable_step", "round_down", "probe_function"]

_PROBES: weakref.WeakKeyDictionary[ClosedLoop, dict[tuple[float, bool], ca.Function]] = (
    weakref.WeakKeyDictionary()
)


def rk4_amplification(z: np.ndarray | complex) -> np.ndarray:
    """RK4 amplification factor ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24`` (complex).

    Parameters
    ----------
    z : complex or ndarray
        ``dt·λ``.

    Returns
    -------
    ndarray
        ``R(z)``; ``inf`` or ``nan`` (without a warning) where it overflows.
    """
    z = np.asarray(z, dtype=complex)
    with np.errstate(over="ignore", invalid="ignore"):  # |z| ~ 1e80 and more: inf or nan, no warning
        return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


def unstable_modes(dt: float, eig: np.ndarray) -> np.ndarray:
    """Eigenvalues the RK4 step amplifies although the exact flow does not.

    Parameters
    ----------
    dt : float
        Step [s].
    eig : ndarray
        Eigenvalues [1/s].

    Returns
    -------
    ndarray of bool
        ``|R(dt·λ)| > 1`` and ``> 1.05·e^{dt·Re λ}``.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # an infinite eigenvalue: no warning
        z = dt * np.asarray(eig, dtype=complex)
        amp = np.abs(rk4_amplification(z))
        amp = np.where(np.isnan(amp), np.inf, amp)  # an overflowed R(z) is unbounded, not stable
        # 1 + 1e-9: a marginal mode (|R| = 1 up to rounding) is not a blow-up; 1.05·e^{Re z}: a
        # mode whose RK4 growth stays within 5 % of the exact |e^{dt·λ}| is the ODE's own growth,
        # not the integrator's; Re z is capped at 700 because e^z overflows a double above ~709
        return (amp > 1.0 + 1e-9) & (amp > 1.05 * np.exp(np.minimum(np.nan_to_num(z.real), 700.0)))


def stable_step(dt: float, eig: np.ndarray) -> float:
    """Largest step ``≤ dt`` that keeps every stable eigenvalue inside the RK4 region.

    Parameters
    ----------
    dt : float
        Current step [s].
    eig : ndarray
        Eigenvalues of the Jacobian [1/s].

    Returns
    -------
    float
        The step (``dt`` itself when it is already stable, 0 when none above 1e-300 s is).
    """
    eig = np.asarray(eig, dtype=complex).ravel()
    if not unstable_modes(dt, eig).any():
        return dt
    lo, hi = 0.5 * dt, dt
    while unstable_modes(lo, eig).any():  # halve first: the stable step may be 1e-300 of dt
        if lo < 1e-300:
            return 0.0
        lo, hi = 0.5 * lo, lo
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not unstable_modes(mid, eig).any() else (lo, mid)
    return lo


def round_down(x: float) -> float:
    """*x* rounded down to one significant digit (for a suggested step).

    Parameters
    ----------
    x : float
        A positive number.

    Returns
    -------
    float
        Never larger than *x*.
    """
    if not (x > 0 and math.isfinite(x)):
        return 1e-4
    e = math.floor(math.log10(x))
    return math.floor(x / 10**e) * 10**e


def probe_function(loop: ClosedLoop, dt: float, shift: bool) -> ca.Function:
    """``probe(x, t, p, noise[, applied], scale) -> (J, d, stats)``: the checks at one sample.

    Cached per closed loop, step and delay representation.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    dt : float
        Fixed step [s].
    shift : bool
        Probe the core dynamics with the delayed input held (shift-register delay).

    Returns
    -------
    casadi.Function
        Inputs named ``x``, ``t``, ``p``, ``noise`` (, ``applied``), ``scale`` (each state's
        scale); outputs ``J`` (the dense Jacobian, n × n), ``d`` (``x_dt/2,dt/2 − x_dt``, n)
        and ``stats`` (5): ``‖J‖∞``, ``‖J²‖∞^½``, the relative error estimate
        ``max(16/15·|d| / scale)``, and two flags, 1 when every entry of J (of d) is finite
        and 0 otherwise.  The three norms mean something only when both flags are 1
        (CasADi's ``fmax`` skips NaN).
    """
    cache = _PROBES.setdefault(loop, {})
    key = (float(dt), bool(shift))
    if key in cache:
        return cache[key]
    recipe = f"probe|{_SOURCES}|{loop_digest(loop)}|dt={float(dt)!r}|shift={bool(shift)}"
    fun = compile_cached("monitor_probe", recipe, lambda: _build_probe(loop, float(dt), bool(shift))).function
    cache[key] = fun
    return fun


def _all_finite(v: Any) -> Any:
    """1 when every entry of *v* is finite, else 0 (NaN and ±inf fail ``|v| ≤ max float``)."""
    return ca.mmin(ca.fabs(v) <= float(np.finfo(float).max))


def _build_probe(loop: ClosedLoop, dt: float, shift: bool) -> ca.Function:
    t, p, noise = ca.SX.sym("t"), ca.SX.sym("p", loop.p0.size), ca.SX.sym("noise", 2)
    if shift:
        x, held = ca.SX.sym("x", loop.n_core), ca.SX.sym("applied", loop.delay_width)
        args, names = [x, t, p, noise, held], ["x", "t", "p", "noise", "applied"]

        def rate(xx: Any, tt: Any) -> Any:
            return loop.core(xx, tt, p, noise, held)[0]
    else:
        x = ca.SX.sym("x", loop.n_states)
        args, names = [x, t, p, noise], ["x", "t", "p", "noise"]

        def rate(xx: Any, tt: Any) -> Any:
            return loop.f_noisy(xx, tt, p, noise)

    scale = ca.SX.sym("scale", x.numel())
    jac = ca.densify(ca.jacobian(rate(x, t), x))
    half = 0.5 * dt
    two = rk4_expr(rate, rk4_expr(rate, x, t, half), t + half, half)
    diff = two - rk4_expr(rate, x, t, dt)
    row_sums = ca.sum2(ca.fabs(jac))
    stats = ca.vertcat(
        ca.mmax(row_sums),
        ca.sqrt(ca.mmax(ca.sum2(ca.fabs(ca.mtimes(jac, jac))))),
        ca.mmax(ca.fabs(diff) * (16.0 / 15.0) / scale),
        _all_finite(ca.vec(jac)),
        _all_finite(diff),
    )
    return ca.Function(
        "monitor_probe",
        [*args, scale],
        [jac, diff, stats],
        [*names, "scale"],
        ["J", "d", "stats"],
        {"cse": True},
    )
