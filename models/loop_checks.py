"""The checks of :func:`~.loop_run.simulate_loop` before a run is reported (any loop).

* every state finite and within its bound (``state_bound × scale``, :func:`first_bad`);
* at :data:`PROBE_SAMPLES` evenly spaced samples before the first bad one (and the last
  good one), the fixed-step checks of :mod:`.monitor` on the loop's own rate: every
  eigenvalue of ``∂ẋ/∂x`` inside the RK4 stability region (:func:`~.step_checks.unstable_modes`)
  and the step-doubling estimate ``16/15·|x_dt − x_dt/2,dt/2| / max(1, |x|)`` below
  ``step_tolerance`` (:class:`Probe`).

A failed fixed-step check is numerical (the advice: a smaller ``--dt``); a bound crossed
after the checks passed means the loop itself is unstable at these settings.  Each raises
:class:`~dmeda_ctrl.errors.DivergenceError` with one line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import DivergenceError

from .integrators import rk4_step
from .monitor import MonitorOptions
from .step_checks import round_down, stable_step, unstable_modes

__all__ = ["PROBE_SAMPLES", "Probe", "check_run", "fail", "first_bad"]

#: Evenly spaced samples at which the fixed-step checks run (besides the last good one).
PROBE_SAMPLES = 4


def fail(t: float, reason: str, hint: str) -> None:
    """Raise the one-line :class:`~dmeda_ctrl.errors.DivergenceError`.

    Parameters
    ----------
    t : float
        Time of the failure [s].
    reason : str
        What was found.
    hint : str
        What to do (or what it means).

    Raises
    ------
    DivergenceError
        ``diverged at t = … s: <reason>; <hint>``.
    """
    raise DivergenceError(f"diverged at t = {t:.6g} s: {reason}; {hint}", t=float(t), reason=reason)


def first_bad(states: np.ndarray, bound: np.ndarray, names: tuple[str, ...]) -> tuple[int, str] | None:
    """The first sample with a non-finite state or one beyond its bound.

    Parameters
    ----------
    states : ndarray (N, n)
        The run's states.
    bound : ndarray (n,)
        Largest magnitude of each state.
    names : tuple of str
        The states' names (for the reason).

    Returns
    -------
    (int, str) or None
        The sample's index and the reason, or ``None`` when every sample is good.
    """
    finite = np.isfinite(states).all(axis=1)
    beyond = (np.abs(np.where(np.isfinite(states), states, 0.0)) > bound).any(axis=1)
    bad = ~finite | beyond
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    if not finite[k]:
        j = int(np.argmax(~np.isfinite(states[k])))
        return k, f"state {names[j]} is not finite"
    j = int(np.argmax(np.abs(states[k]) / bound))
    return k, f"state {names[j]} = {states[k, j]:.3g} beyond the bound {bound[j]:.3g}"


@dataclass
class Probe:
    """The fixed-step checks at one sample: RK4 stability and the step-doubling error.

    Parameters
    ----------
    rate : casadi.Function
        ``rate(x, t, p, u) -> xdot`` of the loop as simulated.
    dt : float
        The RK4 step [s].
    tolerance : float
        Largest accepted step-doubling error per step (relative to ``max(1, |x|)``).
    """

    rate: ca.Function
    dt: float
    tolerance: float
    count: int = 0
    max_dt_rho: float = 0.0
    max_step_error: float = 0.0

    def __post_init__(self) -> None:
        x = ca.SX.sym("x", self.rate.numel_in(0))
        t, p, u = (ca.SX.sym(self.rate.name_in(i), self.rate.sparsity_in(i)) for i in (1, 2, 3))
        full, half = rk4_step(self.rate, self.dt), rk4_step(self.rate, 0.5 * self.dt)
        two = half(half(x, t, p, u), t + 0.5 * self.dt, p, u)
        jac = ca.jacobian(self.rate(x, t, p, u), x)
        self._fn = ca.Function("loop_probe", [x, t, p, u], [ca.densify(jac), two - full(x, t, p, u)])

    def check(self, t: float, x: np.ndarray, p: np.ndarray, u: np.ndarray) -> None:
        """Check the sample *x* at time *t* (counts it; records dt·ρ(J) and the error).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            State.
        p, u : ndarray
            Parameters and the loop inputs (before the disturbance, which ``rate`` adds).

        Raises
        ------
        DivergenceError
            An eigenvalue outside the RK4 region or a step-doubling error above tolerance.
        """
        jac, diff = (np.asarray(v, dtype=float) for v in self._fn(x, t, p, u))
        self.count += 1
        eig = np.linalg.eigvals(jac) if np.isfinite(jac).all() else np.array([complex(np.inf)])
        rho = float(np.max(np.abs(eig))) if eig.size else 0.0
        self.max_dt_rho = max(self.max_dt_rho, self.dt * rho)
        if not np.isfinite(eig).all() or unstable_modes(self.dt, eig).any():
            dt_ok = stable_step(self.dt, eig) if np.isfinite(eig).all() else 0.0
            fail(
                t,
                f"fixed-step RK4 is unstable at dt = {self.dt:g} s (dt·ρ(J) = {self.dt * rho:.3g})",
                f"try --dt {round_down(dt_ok):g}",
            )
        err = (
            float(np.max(16.0 / 15.0 * np.abs(diff.ravel()) / np.maximum(1.0, np.abs(x)))) if x.size else 0.0
        )
        err = err if math.isfinite(err) else math.inf
        self.max_step_error = max(self.max_step_error, err)
        if err > self.tolerance:
            fail(
                t,
                f"step-doubling error estimate {err:.3g} per step exceeds {self.tolerance:g}",
                f"try --dt {round_down(0.5 * self.dt):g}",
            )


def check_run(
    rate: ca.Function,
    t: np.ndarray,
    states: np.ndarray,
    p: np.ndarray,
    u: np.ndarray,
    bound: np.ndarray,
    names: tuple[str, ...],
    options: MonitorOptions,
) -> Probe:
    """Check a run (module docstring); raise for one that cannot be trusted.

    Parameters
    ----------
    rate : casadi.Function
        ``rate(x, t, p, u) -> xdot`` as simulated.
    t : ndarray (N,)
        Sample times (uniform step).
    states : ndarray (N, n)
        The run's states.
    p, u : ndarray
        Parameters and loop inputs: one vector for the run, or one row per sample (N, ·)
        (a sampled run's held command).
    bound : ndarray (n,)
        Largest magnitude of each state.
    names : tuple of str
        The states' names.
    options : MonitorOptions
        ``step_tolerance``.

    Returns
    -------
    Probe
        The checks made (their count, largest dt·ρ(J) and step error).

    Raises
    ------
    DivergenceError
        A failed check or a bad sample.
    """
    dt = float(t[1] - t[0])
    bad = first_bad(states, bound, names)
    last = states.shape[0] - 1 if bad is None else bad[0] - 1
    probe = Probe(rate, dt, options.step_tolerance)
    picks = sorted({*np.linspace(0, max(last, 0), PROBE_SAMPLES).round().astype(int).tolist(), max(last, 0)})
    for k in picks:
        if 0 <= k <= last:
            probe.check(float(t[k]), states[k], p, u[k] if np.ndim(u) == 2 else u)
    if bad is not None:
        k, reason = bad
        fail(
            float(t[k]),
            reason,
            f"the fixed-step checks passed at {probe.count} points (largest dt·ρ(J) = "
            f"{probe.max_dt_rho:.2g}): the loop itself looks unstable at these settings",
        )
    return probe
