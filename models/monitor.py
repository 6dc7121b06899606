"""The one divergence / validity monitor of every simulation path.

A run whose numbers cannot be trusted must fail, not be reported.  :class:`DivergenceMonitor`
watches the samples of a run as they are produced (chunk by chunk, or sample by sample) and
raises :class:`~dmeda_ctrl.errors.DivergenceError` with one line::

    diverged at t = 1.07 s: speed |v| = 3.1e+04 m/s beyond the bound 15 m/s; try --dt 0.0005 / --method cvodes

Criteria (bounds derived from the problem by :func:`divergence_monitor`):

non-finite
    any NaN/inf state.
position
    the robot farther from the reference's bounding box (over the simulated interval) than
    ``position_factor × extent + 2 × initial position error + position_margin``
    (extent = the box's diagonal).
speeds
    ``|v| > speed_factor × max(|v_r|, |v(t0)|) + speed_margin`` and likewise ``|ω|`` (margin
    ``yaw_rate_margin``); any other state (observer, controller, delay states) beyond
    ``state_bound`` in magnitude.
exponential growth
    the spread (max − min) of v and ω within consecutive windows of at least
    ``growth_window`` seconds (whole checked chunks: a window closes with the first chunk
    that completes it), relative to their bounds, grows by ``growth_factor`` or more in each
    of ``growth_windows`` consecutive windows and exceeds ``growth_floor``.
fixed-step stability (RK4 only)
    at the start, at a few evenly spaced samples and wherever the state has moved far from
    the last check, the Jacobian ``J = ∂ẋ/∂x`` is evaluated and every eigenvalue λ must keep
    ``dt·λ`` inside the RK4 stability region where the exact flow is stable:
    ``|R(dt·λ)| ≤ 1`` or ``≤ 1.05·e^{dt·Re λ}``, ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24``;
    reported with the spectral radius ``dt·ρ(J)``.  When ``dt·min(‖J‖∞, ‖J²‖∞^½) ≤ 1`` no
    eigenvalue is computed: then ``|dt·λ| ≤ 1`` for all of them and ``|R − e^z| ≤ 0.01`` there.
step doubling (RK4 only)
    at the same samples, the step of dt against two steps of dt/2 (inputs held): the
    Richardson estimate of the step's local error ``16/15·|x_dt − x_dt/2,dt/2|``, relative to
    each state's scale, must stay below ``step_tolerance`` per step.

The monitor keeps a few numbers of a run (:meth:`DivergenceMonitor.summary`) and the time
it spent (:attr:`DivergenceMonitor.seconds`: CPU time of the calling thread, set-up included,
so neither other threads nor a busy machine count; the overhead is measured by
``dmeda bench speed``).

Use from any simulation path (the rows are the closed loop's states, ``loop.state_names``)::

    mon = divergence_monitor(loop, duration, dt=step, method="rk4")   # or method="fmu", dt=None
    mon.start(t0, x0)
    for t, x in samples:            # or mon.check_chunk(times, states) per block of samples
        mon.check_sample(t, x)      # raises DivergenceError("diverged at t = ... s: ...; try ...")

``method="rk4"`` with a step adds the stability and step-doubling checks (they evaluate the
closed loop's own model, so use it only where that model is what is integrated); any other
method keeps the bounds, the finiteness and the growth test.
"""

from __future__ import annotations

import math
import operator
import time
import weakref
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.options import require_int, require_positive

from .evaluate import BufferedFunction
from .plant import PLANT_STATES
from .step_checks import probe_function, rk4_amplification, round_down, stable_step, unstable_modes
from .tracking_loop import ClosedLoop

__all__ = [
    "MonitorOptions",
    "DivergenceBounds",
    "DivergenceMonitor",
    "divergence_monitor",
    "rk4_amplification",
    "stable_step",
]


@dataclass(frozen=True)
class MonitorOptions:
    """Thresholds of the divergence monitor (module docstring; all > 0).

    Parameters
    ----------
    position_factor, position_margin : float
        Position bound = factor × reference extent + 2 × initial error + margin [m].
    speed_factor, speed_margin, yaw_rate_margin : float
        Speed bounds = factor × reference maximum + margin [m/s, rad/s].
    state_bound : float
        Bound on the magnitude of every other state.
    growth_window, growth_factor, growth_floor : float
        Exponential-growth test: window [s], growth per window, minimum relative spread.
    growth_windows : int
        Consecutive growing windows that count as exponential growth.
    step_tolerance : float
        Largest relative local error per step of the step-doubling estimate.
    far : float
        Relative change of the state since the last check that triggers a new check.
    probes, max_probes : int
        Evenly spaced checks over the run; most checks of one run.
    """

    position_factor: float = 5.0
    position_margin: float = 1.0
    speed_factor: float = 10.0
    speed_margin: float = 10.0
    yaw_rate_margin: float = 20.0
    state_bound: float = 1e8
    growth_window: float = 0.25
    growth_factor: float = 2.0
    growth_floor: float = 0.02
    growth_windows: int = 4
    step_tolerance: float = 1e-2
    far: float = 0.5
    probes: int = 2
    max_probes: int = 6

    def __post_init__(self) -> None:
        for name in (
            "position_factor",
            "position_margin",
            "speed_factor",
            "speed_margin",
            "yaw_rate_margin",
            "state_bound",
            "growth_window",
            "growth_factor",
            "growth_floor",
            "step_tolerance",
            "far",
        ):
            object.__setattr__(self, name, require_positive(name, getattr(self, name)))
        for name, low in (("growth_windows", 1), ("probes", 0), ("max_probes", 1)):
            object.__setattr__(self, name, require_int(name, getattr(self, name), low))


_DEFAULT_OPTIONS = MonitorOptions()
_POSE, _VELOCITY = PLANT_STATES.group("pose").names, PLANT_STATES.group("velocity").names


@dataclass(frozen=True)
class DivergenceBounds:
    """The bounds of one run (see :func:`divergence_monitor`).

    Parameters
    ----------
    box : tuple of 4 float
        Reference's bounding box ``(x_min, x_max, y_min, y_max)`` over the run [m].
    position : float
        Largest distance of the robot from the box [m].
    speed : float
        Bound on |v| [m/s].
    yaw_rate : float
        Bound on |ω| [rad/s].
    state : float
        Bound on the magnitude of every other monitored state.
    scale : tuple of float
        Scale of each state (step-doubling error and "far" test).
    """

    box: tuple[float, float, float, float]
    position: float
    speed: float
    yaw_rate: float
    state: float
    scale: tuple[float, ...]


class DivergenceMonitor:
    """Checks the samples of one run; raises :class:`~dmeda_ctrl.errors.DivergenceError`.

    Build it with :func:`divergence_monitor` (bounds from the closed loop and the run), then
    call :meth:`start` once and :meth:`check_chunk` / :meth:`check_sample` as samples come.

    Parameters
    ----------
    bounds : DivergenceBounds
        The run's bounds.
    position : tuple of 2 int
        Columns of x and y in a state row.
    velocity : tuple of 2 int
        Columns of v and ω.
    others : sequence of int
        Columns of the other bounded states (not the heading).
    t0 : float
        Start time [s].
    duration : float
        Simulated time [s] (spacing of the evenly spaced checks).
    dt : float, optional
        Fixed step [s]; ``None`` (adaptive or unknown step): no stability / step checks.
    method : str
        ``"rk4"``, ``"cvodes"``, ... (the hint of the message).
    probe : casadi.Function, optional
        :func:`~.step_checks.probe_function`'s Function: named inputs ``x, t, p, noise[,
        applied], scale`` and outputs ``J, d, stats`` (Jacobian, step-doubling difference,
        norms and finiteness flags).
    p : ndarray, optional
        Parameter vector of the run (for *probe*).
    options : MonitorOptions, optional
        Thresholds.
    """

    def __init__(
        self,
        bounds: DivergenceBounds,
        position: tuple[int, int],
        velocity: tuple[int, int],
        others: tuple[int, ...] | list[int],
        t0: float = 0.0,
        duration: float = math.inf,
        dt: float | None = None,
        method: str = "rk4",
        probe: ca.Function | None = None,
        p: np.ndarray | None = None,
        options: MonitorOptions | None = None,
    ) -> None:
        self.bounds = bounds
        self.options = options or _DEFAULT_OPTIONS
        self.position, self.velocity = tuple(position), tuple(velocity)
        self.others = np.asarray(others, dtype=int)
        self.n = len(bounds.scale)
        self.t0, self.duration, self.dt, self.method = float(t0), float(duration), dt, method
        self._scale = np.asarray(bounds.scale, dtype=float)
        self._probe = BufferedFunction(probe) if probe is not None and dt is not None else None
        self._applied_arg: int | None = None
        if self._probe is not None:
            fun = self._probe.function
            self._probe.args[fun.index_in("scale")][:] = self._scale
            if p is not None:
                self._probe.args[fun.index_in("p")][:] = p
            if "applied" in fun.name_in():
                self._applied_arg = fun.index_in("applied")
        self._watch = np.concatenate([self.others, np.asarray(self.velocity, dtype=int)])
        self._others = [int(i) for i in self.others]
        self._watch_list = self._watch.tolist()
        self._far_ref: list[float] = []
        self._far_tol: list[float] = []
        self._hi, self._lo = self._limit_vectors()
        self._spreads: deque[float] = deque(maxlen=self.options.growth_windows + 1)
        self._window: tuple[float, list[float], list[float]] | None = None
        o = self.options
        self._planned = [self.t0 + self.duration * (i + 1) / (o.probes + 1) for i in range(o.probes)]
        self._planned = [t for t in self._planned if math.isfinite(t)]
        self._last_probe: np.ndarray | None = None
        self._eig = np.zeros(0, dtype=complex)
        self.probes = 0
        self.max_step_error = 0.0
        self.max_dt_rho = 0.0
        self.seconds = 0.0

    # ------------------------------------------------------------------ reporting
    def suggested_dt(self) -> float:
        """A step to try after a failure (half the largest stable step found, rounded).

        Returns
        -------
        float
            The step [s] the error message suggests; 0 when no step above 1e-300 s is stable.
        """
        if self.dt is None:
            return 1e-3
        best = stable_step(self.dt, self._eig) if self._eig.size else self.dt
        if best <= 0.0:
            return 0.0  # no step above 1e-300 s is stable: nothing to suggest
        return round_down(0.5 * min(best, self.dt) if best < self.dt else 0.25 * self.dt)

    def fail(self, t: float, reason: str, numerical: bool = False) -> None:
        """Raise the one-line :class:`~dmeda_ctrl.errors.DivergenceError`.

        Parameters
        ----------
        t : float
            Time of the failure [s].
        reason : str
            What was detected.
        numerical : bool
            The failure is a fixed-step check's (RK4 stability or step doubling); otherwise,
            when those checks had passed, the message says the loop itself looks unstable.
        """
        detail = reason
        if self.probes and not numerical:
            detail += (
                f" although the fixed-step checks passed at {self.probes} point{'s' if self.probes > 1 else ''} "
                f"(largest dt·ρ(J) = "
                f"{self.max_dt_rho:.2g}): the loop itself looks unstable at these settings"
            )
        if self.method == "cvodes":
            hint = "the adaptive solver diverges too: the closed loop is unstable at these settings"
        elif self.method == "fmu":
            hint = "try a smaller communication step (--step)"
        else:
            step = self.suggested_dt()
            hint = f"try --dt {step:g} / --method cvodes" if step > 0 else "try --method cvodes"
        raise DivergenceError(f"diverged at t = {t:.6g} s: {detail}; {hint}", t=float(t), reason=reason)

    def summary(self) -> dict[str, Any]:
        """What the monitor checked: probes, largest dt·ρ(J) and step-error estimate, seconds.

        Returns
        -------
        dict
            JSON-ready, kept in the run's ``meta``.
        """
        return {
            "probes": self.probes,
            "max_dt_spectral_radius": self.max_dt_rho if self.probes else None,  # or its bound dt·‖J‖∞ ≤ 1
            "max_step_error": self.max_step_error if self.probes else None,
            "position_bound_m": self.bounds.position,
            "speed_bound_m_s": self.bounds.speed,
            "yaw_rate_bound_rad_s": self.bounds.yaw_rate,
            "seconds": self.seconds,
        }

    # ------------------------------------------------------------------ checks
    def start(self, t: float, state: np.ndarray, applied: np.ndarray | None = None) -> None:
        """Check the initial sample, including the fixed-step stability at the start.

        Parameters
        ----------
        t : float
            Start time [s].
        state : ndarray
            Initial state.
        applied : ndarray, optional
            The delayed value applied at *t* (shift-register delay).
        """
        begin = time.thread_time()
        try:
            x = np.asarray(state, dtype=float)
            self._bounds(np.array([t], dtype=float), x[None, :], None)
            self._check_probe(t, x, None if applied is None else np.asarray(applied, dtype=float))
        finally:
            self.seconds += time.thread_time() - begin

    def check_sample(self, t: float, state: np.ndarray, applied: np.ndarray | None = None) -> None:
        """Check one sample (for paths that produce one sample at a time).

        Parameters
        ----------
        t : float
            Time [s].
        state : ndarray
            State.
        applied : ndarray, optional
            The delayed value applied at *t* (shift-register delay).
        """
        x = np.asarray(state, dtype=float)[None, :]
        self.check_chunk(
            np.array([t], dtype=float), x, None if applied is None else np.asarray(applied)[None, :]
        )

    def check_chunk(
        self,
        times: np.ndarray,
        states: np.ndarray,
        applied: np.ndarray | None = None,
        extremes: np.ndarray | None = None,
    ) -> None:
        """Check consecutive samples (in time order).

        Parameters
        ----------
        times : ndarray (k,)
            Sample times [s].
        states : ndarray (k, >= n)
            States (further columns are ignored).
        applied : ndarray (k, w), optional
            The delayed value applied at each sample (shift-register delay).
        extremes : ndarray (3, >= n), optional
            Precomputed maximum, minimum and sum of each state over the chunk (the compiled
            simulator's; saves the reductions).

        Raises
        ------
        ModelError
            *times* and *states* (or *applied*) do not have one row per sample: a check
            would pair a state with another sample's time.
        DivergenceError
            A sample is out of bounds or the probe finds growth.
        """
        if times.shape[0] != states.shape[0] or (applied is not None and applied.shape[0] != times.shape[0]):
            raise ModelError(
                f"divergence monitor: {times.shape[0]} times for {states.shape[0]} state rows"
                + ("" if applied is None else f" and {applied.shape[0]} applied rows")
            )
        if times.size == 0:
            return
        begin = time.thread_time()
        try:
            self._bounds(times, states, extremes)
            if self._probe is not None and self.probes < self.options.max_probes:
                due = bool(self._planned) and times[-1] >= self._planned[0]
                if due:
                    self._planned = [t for t in self._planned if t > times[-1]]
                if due or self._far(states[-1]):
                    self._check_probe(float(times[-1]), states[-1], None if applied is None else applied[-1])
        finally:
            self.seconds += time.thread_time() - begin

    def _limit_vectors(self) -> tuple[list[float], list[float]]:
        """Upper and lower limit of each state column (±inf where unbounded: the heading)."""
        b, (ix, iy), (iv, iw) = self.bounds, self.position, self.velocity
        x0, x1, y0, y1 = b.box
        hi, lo = np.full(self.n, np.inf), np.full(self.n, -np.inf)
        hi[self.others], lo[self.others] = b.state, -b.state
        hi[[ix, iy, iv, iw]] = [x1 + b.position, y1 + b.position, b.speed, b.yaw_rate]
        lo[[ix, iy, iv, iw]] = [x0 - b.position, y0 - b.position, -b.speed, -b.yaw_rate]
        return hi.tolist(), lo.tolist()

    def _bounds(self, times: np.ndarray, states: np.ndarray, extremes: np.ndarray | None) -> None:
        st = states[:, : self.n]
        if extremes is not None:
            hi, lo, total = extremes[:, : self.n].tolist()
        else:
            hi, lo = st.max(axis=0).tolist(), st.min(axis=0).tolist()
            total = hi
        # one pass per side against the limits; only a violation pays for the detailed search
        if any(map(operator.gt, hi, self._hi)) or any(map(operator.lt, lo, self._lo)):
            self._limits(times, st, lo, hi)
        if not math.isfinite(sum(hi) + sum(lo) + sum(total)):  # NaN compares False above
            self._locate(times, st, lambda s: ~np.isfinite(s).all(axis=1), "non-finite state")
        iv, iw = self.velocity
        self._growth(times, lo[iv], hi[iv], lo[iw], hi[iw])

    def _outside(self, cols: Iterable[int], lo: list[float], hi: list[float]) -> bool:
        """Is a column's range [lo, hi] outside its limits (:meth:`_limit_vectors`)?"""
        return any(lo[c] < self._lo[c] or hi[c] > self._hi[c] for c in cols)

    def _limits(self, times: np.ndarray, states: np.ndarray, lo: list[float], hi: list[float]) -> None:
        """Fail with the first violated limit (position, then speeds, then other states)."""
        b = self.bounds
        ix, iy = self.position
        x0, x1, y0, y1 = b.box
        d = b.position
        if self._outside((ix, iy), lo, hi):

            def far(s: np.ndarray) -> np.ndarray:
                dx = np.maximum(np.maximum(x0 - s[:, ix], s[:, ix] - x1), 0.0)
                dy = np.maximum(np.maximum(y0 - s[:, iy], s[:, iy] - y1), 0.0)
                return np.hypot(dx, dy) > d

            k = self._first(states, far)
            dist = math.hypot(
                max(x0 - states[k, ix], states[k, ix] - x1, 0.0),
                max(y0 - states[k, iy], states[k, iy] - y1, 0.0),
            )
            self.fail(float(times[k]), f"position {dist:.3g} m away from the reference (bound {d:.3g} m)")
        for col, bound, label, unit in (
            (self.velocity[0], b.speed, "speed |v|", "m/s"),
            (self.velocity[1], b.yaw_rate, "yaw rate |omega|", "rad/s"),
        ):
            if self._outside((col,), lo, hi):
                k = self._first(states, lambda s, c=col, lim=bound: np.abs(s[:, c]) > lim)
                self.fail(
                    float(times[k]),
                    f"{label} = {abs(states[k, col]):.3g} {unit} beyond the bound {bound:.3g} {unit}",
                )
        if self._outside(self._others, lo, hi):
            k = self._first(states, lambda s: (np.abs(s[:, self.others]) > b.state).any(axis=1))
            j = int(self.others[np.argmax(np.abs(states[k, self.others]))])
            self.fail(float(times[k]), f"state {j} = {states[k, j]:.3g} beyond the bound {b.state:.3g}")

    def _growth(self, times: np.ndarray, lo_v: float, hi_v: float, lo_w: float, hi_w: float) -> None:
        """Accumulate the v/ω range into the open window; close it once it spans growth_window."""
        t_start = self._window[0] if self._window is not None else float(times[0])
        if self._window is not None:
            _, h, l = self._window
            h = [max(h[0], hi_v), max(h[1], hi_w)]
            l = [min(l[0], lo_v), min(l[1], lo_w)]
        else:
            h, l = [hi_v, hi_w], [lo_v, lo_w]
        if float(times[-1]) - t_start >= self.options.growth_window:
            self._window = None
            self._spread(h[0] - l[0], h[1] - l[1], float(times[-1]), float(times[-1]) - t_start)
        else:
            self._window = (t_start, h, l)

    def _spread(self, span_v: float, span_w: float, t: float, length: float) -> None:
        """Record the relative v/ω spread of a closed window; fail on sustained exponential growth."""
        o = self.options
        spread = max(span_v / self.bounds.speed, span_w / self.bounds.yaw_rate)
        self._spreads.append(spread)
        if not spread >= o.growth_floor or len(self._spreads) <= o.growth_windows:
            return
        s = list(self._spreads)
        if all(b >= o.growth_factor * a and a > 0 for a, b in zip(s[:-1], s[1:])):
            self.fail(
                t,
                f"exponential growth of the speed oscillation (x{s[-1] / s[0]:.3g} over {o.growth_windows} windows of {length:.3g} s)",
            )

    def _first(self, states: np.ndarray, bad: Any) -> int:
        mask = np.asarray(bad(states))
        return int(np.argmax(mask)) if mask.any() else states.shape[0] - 1

    def _locate(self, times: np.ndarray, states: np.ndarray, bad: Any, reason: str) -> None:
        self.fail(float(times[self._first(states, bad)]), reason)

    def _far(self, row: np.ndarray) -> bool:
        """Has a watched state moved by more than ``far`` × max(scale, |value|) since the last check?"""
        if self._last_probe is None:
            return True
        x = row.tolist()
        return any(abs(x[i] - r) > tol for i, r, tol in zip(self._watch_list, self._far_ref, self._far_tol))

    def _check_probe(self, t: float, row: np.ndarray, applied: np.ndarray | None) -> None:
        if self._probe is None or self.dt is None:
            return
        pr, dt = self._probe, self.dt
        pr.args[0][:] = row[: self.n]
        pr.args[1][0] = t
        if self._applied_arg is not None and applied is not None:
            pr.args[self._applied_arg][:] = applied
        jac, _diff, stats = pr()
        self.probes += 1
        self._last_probe = np.array(row[: self.n], dtype=float)
        ref = self._last_probe[self._watch]
        self._far_ref = ref.tolist()
        self._far_tol = (self.options.far * np.maximum(self._scale[self._watch], np.abs(ref))).tolist()
        norm, norm2, err, jac_finite, diff_finite = stats.tolist()
        # ρ(J) ≤ ‖J‖∞ and ρ(J) ≤ ‖J²‖∞^½, both computed in the probe (NaN if J is not finite)
        finite = jac_finite == 1.0 and math.isfinite(norm)
        bound = (min(norm, norm2) if dt * norm > 1.0 else norm) if finite else math.nan
        if dt * bound <= 1.0:
            # |z| ≤ 1: |R(z) − e^z| ≤ 0.01 ≤ 0.05·e^{Re z}: inside the accepted region, no eigenproblem
            eig, rho = np.zeros(0, dtype=complex), bound
        else:
            n = self.n
            eig = np.linalg.eigvals(jac.reshape(n, n, order="F")) if finite else np.array([complex(np.inf)])
            rho = float(np.max(np.abs(eig)))
            self._eig = eig
        self.max_dt_rho = max(self.max_dt_rho, dt * rho)
        bad = np.zeros(0, dtype=bool)
        if eig.size:
            bad = unstable_modes(dt, eig) if np.isfinite(eig).all() else np.ones(eig.size, dtype=bool)
        if bad.any():
            lam = eig[bad][np.argmax(np.abs(eig[bad]))] if np.isfinite(eig).all() else complex(np.inf)
            amp = float(np.abs(rk4_amplification(dt * lam))) if np.isfinite(lam) else math.inf
            amp = math.inf if math.isnan(amp) else amp
            self.fail(
                t,
                f"fixed-step RK4 is unstable at dt = {dt:g} s: dt·ρ(J) = {dt * rho:.3g}, "
                f"eigenvalue {lam:.4g} 1/s gives |R(dt·λ)| = {amp:.3g} > 1",
                numerical=True,
            )
        err = err if diff_finite == 1.0 else math.inf
        self.max_step_error = max(self.max_step_error, err)
        if err > self.options.step_tolerance:
            self.fail(
                t,
                f"step-doubling error estimate {err:.3g} per step exceeds {self.options.step_tolerance:g} "
                f"(dt·ρ(J) = {dt * rho:.3g})",
                numerical=True,
            )


_BOXES: weakref.WeakKeyDictionary[ClosedLoop, dict[float, tuple[Any, ...]]] = weakref.WeakKeyDictionary()


def _reference_box(loop: ClosedLoop, duration: float) -> tuple[Any, ...]:
    """Bounding box of the reference positions over the run, max |v_r| and max |ω_r| (cached)."""
    cache = _BOXES.setdefault(loop, {})
    found = cache.get(duration)
    if found is not None:
        return found  # type: ignore[no-any-return]
    t0 = loop.t0
    n = 2001 if math.isfinite(duration) else 1
    times = t0 + np.linspace(0.0, duration if math.isfinite(duration) else 0.0, n)
    refs = loop.reference.sample(times)
    if not np.isfinite(refs).all():
        raise ModelError("the reference is not finite over the simulated interval")
    box = (float(refs[:, 0].min()), float(refs[:, 0].max()), float(refs[:, 1].min()), float(refs[:, 1].max()))
    out = (box, float(np.abs(refs[:, 3]).max()), float(np.abs(refs[:, 4]).max()), refs[0])
    if len(cache) > 64:
        cache.clear()
    cache[duration] = out
    return out


def divergence_monitor(
    loop: ClosedLoop,
    duration: float,
    dt: float | None = None,
    method: str = "rk4",
    x0: np.ndarray | None = None,
    p: np.ndarray | None = None,
    shift: bool = False,
    options: MonitorOptions | None = None,
) -> DivergenceMonitor:
    """A :class:`DivergenceMonitor` for one run of *loop*, with bounds derived from the problem.

    Parameters
    ----------
    loop : ClosedLoop
        The simulated closed loop (its states are the columns of the checked states; the
        core states with ``shift=True``).
    duration : float
        Simulated time [s].
    dt : float, optional
        Fixed step [s] (enables the stability and step-doubling checks with ``method="rk4"``).
    method : str
        ``"rk4"`` (fixed step: all checks), ``"cvodes"`` or another adaptive/external path
        (bounds, finiteness and growth only).
    x0 : ndarray, optional
        Initial state (default ``loop.x0()``).
    p : ndarray, optional
        Parameter vector (default ``loop.p0``).
    shift : bool
        The run uses a shift-register delay: the checked states are the core states and
        the stability probe holds the applied delayed value (``applied=`` of the checks).
    options : MonitorOptions, optional
        Thresholds.

    Returns
    -------
    DivergenceMonitor
        Watches the run's states and raises :class:`~dmeda_ctrl.errors.DivergenceError` with
        the time and the reason.
    """
    begin = time.thread_time()
    o = options or _DEFAULT_OPTIONS
    x0 = loop.x0() if x0 is None else np.asarray(x0, dtype=float).ravel()
    p = loop.p0 if p is None else np.asarray(p, dtype=float).ravel()
    names = loop.states.names[: loop.n_core] if shift else loop.states.names
    pose, vel = _POSE, _VELOCITY
    ix, iy, ith = (loop.states.index(nm) for nm in pose)
    iv, iw = (loop.states.index(nm) for nm in vel)
    box, vmax, wmax, r0 = _reference_box(loop, duration)
    e0 = math.hypot(x0[ix] - r0[0], x0[iy] - r0[1])
    extent = math.hypot(box[1] - box[0], box[3] - box[2])
    speed = o.speed_factor * max(vmax, abs(x0[iv])) + o.speed_margin
    yaw = o.speed_factor * max(wmax, abs(x0[iw])) + o.yaw_rate_margin
    scale = np.maximum(1.0, np.abs(x0[: len(names)]))
    scale[[ix, iy]] = extent + 1.0
    scale[[iv, iw]] = [0.1 * speed, 0.1 * yaw]
    bounds = DivergenceBounds(
        box=box,
        position=o.position_factor * extent + 2.0 * e0 + o.position_margin,
        speed=speed,
        yaw_rate=yaw,
        state=o.state_bound,
        scale=tuple(float(s) for s in scale),
    )
    others = [i for i in range(len(names)) if i not in (ix, iy, ith, iv, iw)]
    fixed = method == "rk4" and dt is not None
    probe = probe_function(loop, float(dt), shift) if fixed and dt is not None else None
    mon = DivergenceMonitor(
        bounds, (ix, iy), (iv, iw), others, loop.t0, duration, dt if fixed else None, method, probe, p, o
    )
    mon.seconds += time.thread_time() - begin  # the monitor's cost includes setting it up
    return mon
