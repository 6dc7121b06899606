"""The sample period of an ADRC loop: sweeps, the first-order phase loss, a recommendation, a figure.

:func:`phase_loss_terms` splits the phase-margin loss of the sampled loop
(:func:`~.sampled_loop.analyse_sampled_loop`) against the continuous one into its two
first-order parts:

* the zero-order hold, half a sample of delay on the plant's input: the continuous
  controller with ``P(jω) e^(−jωT/2)`` — about ``ω_gc T/2`` [rad] (exactly that when the
  observer's own input path carries no weight at the crossover);
* the controller's own discretisation: the discrete controller on the continuous plant
  (no hold) — the predictive observer's sample of measurement delay, the method's
  frequency warping.

Their sum predicts the loss to first order in T (the residual is O(T²)).  The textbook
``ω_gc T/2`` alone does not: the observer is told the applied input without the hold, and
its zoh model of the channel already accounts for part of the hold's delay.

:func:`sampling_sweep` analyses the sampled loop over a range of periods per method and
recommends a period by a stated rule (:data:`RECOMMENDATION_RULE`); :func:`sampling_figure`
draws the phase margin against T per method.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.models.entry import ModelLoop

from .sampled_loop import SampledLoop, sampled_loop
from .sampled_margins import unit_circle_margins

__all__ = [
    "ContinuousBlocks",
    "continuous_blocks",
    "phase_loss_terms",
    "SamplingRow",
    "SamplingSweep",
    "sampling_sweep",
    "default_periods",
    "sampling_figure",
    "RECOMMENDATION_RULE",
    "DEFAULT_MAX_PHASE_LOSS_DEG",
]

#: Default largest phase-margin loss [deg] of a recommended period.
DEFAULT_MAX_PHASE_LOSS_DEG = 5.0

#: The rule of :func:`sampling_sweep`'s recommendation ({loss}: the allowed loss).
RECOMMENDATION_RULE = (
    "the largest swept period T such that at T and at every shorter swept period the sampled loop "
    "is stable, its phase margin is at most {loss:g} deg below the continuous loop's, and the "
    "discrete observer's error decays at least half as fast as designed (every pole inside "
    "|z| = exp(-w_o T / 2))"
)


class ContinuousBlocks:
    """The continuous loop of an ADRC model cut at the plant input, as plant and controller blocks.

    ``L(jω) = −C_z (jω − A_zz)⁻¹ (A_zp x_p(jω) + B_z)`` with the plant's state response
    ``x_p(jω) = (jω − A_p)⁻¹ B_p`` (``A_zp``: the observer's dependence on the plant states).

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC.
    sl : SampledLoop
        Its sampled loop (supplies the plant linearised at the operating command).
    """

    def __init__(self, ml: ModelLoop, sl: SampledLoop) -> None:
        loop = ml.loop
        nx = sl.Ap.shape[0]
        u_c0 = float(np.asarray(loop.cut(ml.x0, 0.0, ml.u0, ml.p0)[1]).ravel()[0])
        x, up = ca.SX.sym("x", loop.states.size), ca.SX.sym("u_p")
        xdot, u_c = loop.cut(x, up, ml.u0, ml.p0)
        jac = ca.Function(
            "cut_jac", [x, up], [ca.jacobian(xdot, x), ca.jacobian(xdot, up), ca.jacobian(u_c, x)]
        )
        A, B, C = (np.asarray(m, dtype=float) for m in jac(np.asarray(ml.x0, dtype=float), u_c0))
        self.Ap, self.Bp, self.Cp = sl.Ap, sl.Bp, sl.Cp
        self.Azp, self.Azz, self.Bz, self.Cz = A[nx:, :nx], A[nx:, nx:], B[nx:], C[:, nx:]

    def plant_state(self, omega: np.ndarray) -> np.ndarray:
        """The plant's state response ``x_p(jω)``.

        Parameters
        ----------
        omega : ndarray
            Frequencies [rad/s] (K).

        Returns
        -------
        ndarray (K, nx, 1)
            ``x_p(jω)`` per frequency of *omega* [rad/s] for a unit input: shape
            ``(len(omega), n_x, 1)``.
        """
        w = np.asarray(omega, dtype=float).ravel()
        n = self.Ap.shape[0]
        return np.linalg.solve(
            1j * w[:, None, None] * np.eye(n) - self.Ap, np.broadcast_to(self.Bp + 0j, (w.size, n, 1))
        )

    def response(self, omega: np.ndarray, plant_delay: float = 0.0) -> np.ndarray:
        """``L(jω)`` with an optional pure delay on the plant's input path.

        Parameters
        ----------
        omega : ndarray
            Frequencies [rad/s].
        plant_delay : float
            Delay [s] (``T/2``: the hold's first-order model).

        Returns
        -------
        ndarray of complex
            ``L(jω)`` at each frequency of *omega* [rad/s], shape ``(len(omega),)``.
        """
        w = np.asarray(omega, dtype=float).ravel()
        n = self.Azz.shape[0]
        xp = self.plant_state(w) * np.exp(-1j * w * plant_delay)[:, None, None]
        rhs = self.Azp[None] @ xp + self.Bz[None]
        z = np.linalg.solve(1j * w[:, None, None] * np.eye(n) - self.Azz, rhs)
        return -(self.Cz[None] @ z)[:, 0, 0]


def continuous_blocks(ml: ModelLoop, sl: SampledLoop) -> ContinuousBlocks:
    """:class:`ContinuousBlocks` of *ml* (at the plant linearisation of *sl*).

    Parameters
    ----------
    ml : ModelLoop
    sl : SampledLoop

    Returns
    -------
    ContinuousBlocks
        The plant and controller blocks whose frequency responses give ``L(jω)``.
    """
    return ContinuousBlocks(ml, sl)


def _controller_only(sl: SampledLoop, cont: ContinuousBlocks, omega: np.ndarray) -> np.ndarray:
    """The discrete controller on the continuous plant, no hold: ``−C_y(z) P(jω)``."""
    w = np.asarray(omega, dtype=float).ravel()
    P = (cont.Cp[None] @ cont.plant_state(w))[:, 0, 0]
    z = np.exp(1j * w * sl.period)[:, None, None]
    ns = sl.Ac.shape[0]
    xs = np.linalg.solve(z * np.eye(ns) - sl.Ac, np.broadcast_to(sl.By + 0j, (w.size, ns, 1)))
    cy = (sl.Cc[None] @ xs)[:, 0, 0] + sl.Dy[0, 0]
    return -(cy * P)


def phase_loss_terms(
    ml: ModelLoop, period: float, method: str = "zoh", form: str = "predictive", delay_samples: int = 0
) -> dict[str, Any]:
    """Phase-margin loss of the sampled loop and its first-order parts (see the module text).

    Every margin here comes from :func:`~.sampled_margins.unit_circle_margins` (root finding on
    the frequency response, up to π/T).

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC.
    period : float
        T [s].
    method, form : str
        Observer discretisation.
    delay_samples : int
        Computation delay N.

    Returns
    -------
    dict
        ``continuous_phase_margin_deg``, ``sampled_phase_margin_deg``, ``loss_deg`` (actual),
        ``half_sample_deg`` (``ω_gc T/2`` in degrees), ``zoh_deg`` (the hold's part),
        ``controller_deg`` (the controller's part), ``predicted_deg`` (their sum),
        ``gain_crossover_rad_s`` (continuous).
    """
    sl = sampled_loop(ml, period, method, form, delay_samples)
    T = sl.period
    cont = continuous_blocks(ml, sl)
    pm_c, wgc = unit_circle_margins(cont.response, T)
    pm_d, _ = unit_circle_margins(sl.response, T)
    pm_h, _ = unit_circle_margins(lambda w: cont.response(w, T / 2.0), T)
    pm_k, _ = unit_circle_margins(lambda w: _controller_only(sl, cont, w), T)
    zoh, ctrl = pm_c - pm_h, pm_c - pm_k
    return {
        "period_s": T,
        "continuous_phase_margin_deg": pm_c,
        "sampled_phase_margin_deg": pm_d,
        "gain_crossover_rad_s": wgc,
        "loss_deg": pm_c - pm_d,
        "half_sample_deg": math.degrees(wgc * T / 2.0),
        "zoh_deg": zoh,
        "controller_deg": ctrl,
        "predicted_deg": zoh + ctrl,
    }


@dataclass(frozen=True)
class SamplingRow:
    """One sampled loop of a sweep.

    Attributes
    ----------
    method : str
        Observer discretisation.
    period : float
        T [s].
    omega_o_T : float
        ω_o T (observer bandwidth times period; NaN for an observer without a bandwidth).
    stable : bool
        The sampled loop's verdict is ``"stable"``.
    phase_margin_deg, gain_margin, gain_crossover_rad_s, delay_margin_s : float
        Margins of the control channel.
    phase_loss_deg : float
        Continuous minus sampled phase margin.
    min_damping : float
        Smallest damping of the s-equivalent closed-loop poles.
    observer_stable, observer_margin : bool
        Observer poles inside the unit circle / inside ``exp(−ω_o T/2)``.
    """

    method: str
    period: float
    omega_o_T: float
    stable: bool
    phase_margin_deg: float
    gain_margin: float
    gain_crossover_rad_s: float
    delay_margin_s: float
    phase_loss_deg: float
    min_damping: float
    observer_stable: bool
    observer_margin: bool

    def meets(self, max_loss: float) -> bool:
        """Whether this row satisfies the rule (:data:`RECOMMENDATION_RULE`).

        Parameters
        ----------
        max_loss : float
            Allowed phase-margin loss [deg].

        Returns
        -------
        bool
            True if the sampled loop is stable, its observer has margin and the phase loss
            is finite and at most *max_loss* degrees.
        """
        return bool(
            self.stable
            and self.observer_margin
            and math.isfinite(self.phase_loss_deg)
            and self.phase_loss_deg <= max_loss
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (infinite gain margin: null).

        Returns
        -------
        dict
            The row's fields by name (JSON-ready).
        """
        from .stability_analysis_margins import gain_margin_json

        return {
            "method": self.method,
            "period_s": self.period,
            "omega_o_T": self.omega_o_T,
            "stable": self.stable,
            "phase_margin_deg": self.phase_margin_deg,
            "gain_margin": gain_margin_json(self.gain_margin),
            "gain_crossover_rad_s": self.gain_crossover_rad_s,
            "delay_margin_s": self.delay_margin_s,
            "phase_loss_deg": self.phase_loss_deg,
            "min_damping": self.min_damping,
            "observer_stable": self.observer_stable,
            "observer_margin": self.observer_margin,
        }


@dataclass(frozen=True)
class SamplingSweep:
    """A period sweep of the sampled loop (:func:`sampling_sweep`).

    Attributes
    ----------
    name : str
        The model.
    form : str
        Observer form.
    delay_samples : int
        Computation delay.
    periods : tuple of float
        The swept periods [s], increasing.
    rows : tuple of SamplingRow
        One per method and period.
    continuous_phase_margin_deg, continuous_gain_crossover_rad_s : float
        The continuous loop's.
    observer_bandwidth : float
        ω_o [rad/s] (NaN without a bandwidth design).
    max_phase_loss_deg : float
        The rule's allowed loss.
    channel : str or None
        The channel the rows report when the loop has several (the robot's), else None.
    """

    name: str
    form: str
    delay_samples: int
    periods: tuple[float, ...]
    rows: tuple[SamplingRow, ...]
    continuous_phase_margin_deg: float
    continuous_gain_crossover_rad_s: float
    observer_bandwidth: float
    max_phase_loss_deg: float
    channel: str | None = None

    @property
    def methods(self) -> tuple[str, ...]:
        """The swept methods, in order."""
        return tuple(dict.fromkeys(r.method for r in self.rows))

    def method_rows(self, method: str) -> tuple[SamplingRow, ...]:
        """The rows of one method, by increasing period.

        Parameters
        ----------
        method : str

        Returns
        -------
        tuple of SamplingRow
            Empty if *method* was not swept.
        """
        return tuple(r for r in self.rows if r.method == method)

    def _prefix(self, method: str, test: Any) -> SamplingRow | None:
        last = None
        for r in self.method_rows(method):
            if not test(r):
                break
            last = r
        return last

    def largest_stable_omega_o_T(self, method: str) -> float | None:
        """Largest swept ω_o T with a stable loop at it and at every shorter period.

        Parameters
        ----------
        method : str

        Returns
        -------
        float or None
            None when the shortest period is already unstable.
        """
        r = self._prefix(method, lambda r: r.stable)
        return None if r is None else r.omega_o_T

    def recommended_period(self, method: str) -> float | None:
        """The rule's period for *method*.

        Parameters
        ----------
        method : str

        Returns
        -------
        float or None
            None when no swept period meets it.
        """
        r = self._prefix(method, lambda r: r.meets(self.max_phase_loss_deg))
        return None if r is None else r.period

    @property
    def recommendation(self) -> tuple[str, float] | None:
        """``(method, period)`` with the longest recommended period (earlier method on ties)."""
        best = None
        for m in self.methods:
            T = self.recommended_period(m)
            if T is not None and (best is None or best[1] < T):
                best = (m, T)
        return best

    @property
    def rule(self) -> str:
        """The recommendation rule with this sweep's allowed loss."""
        return RECOMMENDATION_RULE.format(loss=self.max_phase_loss_deg)

    def to_dict(self) -> dict[str, Any]:
        """JSON form of ``dmeda analyse sampling``.

        Returns
        -------
        dict
            Model, form, periods, the continuous margins, every row and the recommendation.
        """
        per = {}
        for m in self.methods:
            T = self.recommended_period(m)
            per[m] = {
                "rows": [r.to_dict() for r in self.method_rows(m)],
                "largest_stable_omega_o_T": self.largest_stable_omega_o_T(m),
                "recommended_period_s": T,
                "recommended_rate_hz": None if T is None else 1.0 / T,
            }
        rec = self.recommendation
        chan = {} if self.channel is None else {"channel": self.channel}
        return {
            "model": self.name,
            **chan,
            "form": self.form,
            "delay_samples": self.delay_samples,
            "periods_s": list(self.periods),
            "continuous": {
                "phase_margin_deg": self.continuous_phase_margin_deg,
                "gain_crossover_rad_s": self.continuous_gain_crossover_rad_s,
                "observer_bandwidth_rad_s": self.observer_bandwidth,
            },
            "max_phase_loss_deg": self.max_phase_loss_deg,
            "rule": self.rule,
            "methods": per,
            "recommended": None
            if rec is None
            else {
                "method": rec[0],
                "period_s": rec[1],
                "rate_hz": 1.0 / rec[1],
                "omega_o_T": rec[1] * self.observer_bandwidth,
            },
        }


def default_periods(ml: ModelLoop, n: int = 13) -> np.ndarray:
    """*n* log-spaced periods from ω_o T = 0.01 to 3 (the Euler observer's limit is 2).

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC (its ESO has a bandwidth; else ω_c stands in for it).
    n : int
        Number of periods.

    Returns
    -------
    ndarray
        *n* periods [s], increasing.
    """
    w = _bandwidth(ml)
    w = w if math.isfinite(w) else 5.0 * float(ml.loop.controller_bandwidth)
    return np.logspace(math.log10(0.01 / w), math.log10(3.0 / w), int(n))


def _bandwidth(ml: ModelLoop) -> float:
    bw = getattr(getattr(ml.loop, "eso", None), "bandwidth", None)
    return float(bw) if bw else math.nan


def _observer_margin(obs: Any) -> bool:
    from dmeda_ctrl.models.discrete import schur_stable

    poles = np.asarray(obs.design.poles(), dtype=complex) if obs.design.bandwidth is None else None
    slowest = -float(obs.design.bandwidth) if poles is None else float(poles.real.max())
    radius = math.exp(slowest * obs.period / 2.0)
    return bool(schur_stable(obs.error_matrix() / radius))


def _checked_periods(periods: Any, methods: Sequence[str], max_phase_loss_deg: float) -> np.ndarray:
    """The sorted periods of a sweep, its methods and rule checked (and the ``batch`` limit)."""
    Ts = np.sort(np.asarray(periods, dtype=float).ravel())
    if Ts.size == 0 or not np.all(np.isfinite(Ts) & (Ts > 0)):
        raise AnalysisError("the periods must be finite and > 0 (at least one)")
    if not methods:
        raise AnalysisError("no discretisation method to sweep")
    if not (math.isfinite(max_phase_loss_deg) and max_phase_loss_deg > 0):
        raise AnalysisError(f"the allowed phase loss must be > 0, got {max_phase_loss_deg!r}")
    check_limit("batch", Ts.size * len(methods), f"{Ts.size} periods x {len(methods)} methods")
    return Ts


def _sweep_row(res: Any, c: Any, cont: Any, w_o: float, observer: Any) -> SamplingRow:
    """The row of one sampled analysis *res*: its channel *c* against the continuous *cont*."""
    return SamplingRow(
        method=res.method,
        period=res.period,
        omega_o_T=w_o * res.period,
        stable=res.stable,
        phase_margin_deg=c.phase_margin_deg,
        gain_margin=c.gain_margin,
        gain_crossover_rad_s=c.gain_crossover_rad_s,
        delay_margin_s=c.delay_margin_s,
        phase_loss_deg=cont.phase_margin_deg - c.phase_margin_deg,
        min_damping=res.min_damping,
        observer_stable=res.observer_stable,
        observer_margin=_observer_margin(observer),
    )


def sampling_sweep(
    ml: ModelLoop,
    periods: Sequence[float] | None = None,
    methods: Sequence[str] = ("zoh", "tustin", "euler"),
    form: str = "predictive",
    delay_samples: int = 0,
    max_phase_loss_deg: float = DEFAULT_MAX_PHASE_LOSS_DEG,
) -> SamplingSweep:
    """Analyse the sampled loop of *ml* at every period and method; recommend a period.

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC.
    periods : sequence of float, optional
        Periods [s] (default :func:`default_periods`); sorted increasing.
    methods : sequence of str
        Observer discretisations.
    form : str
        Observer form.
    delay_samples : int
        Computation delay N.
    max_phase_loss_deg : float
        The rule's allowed phase-margin loss [deg] (> 0).

    Returns
    -------
    SamplingSweep
        One row per period and method and the continuous phase margin; the recommended
        period per method is :meth:`SamplingSweep.recommended_period`.

    Raises
    ------
    AnalysisError
        No periods or methods, a non-positive period or loss, the robot (see
        :func:`~.sampling_robot.robot_sampling_sweep`).
    LimitError
        More analyses than the ``batch`` limit.
    """
    from .model_loop import analyse_model_loop
    from .sampled_loop import analyse_sampled_loop

    Ts = _checked_periods(default_periods(ml) if periods is None else periods, methods, max_phase_loss_deg)
    (cont,) = analyse_model_loop(ml).channels[:1]
    w_o = _bandwidth(ml)
    rows = []
    for m in methods:
        for T in Ts:
            res = analyse_sampled_loop(ml, float(T), m, form, delay_samples)
            rows.append(_sweep_row(res, res.channels[0], cont, w_o, _observer_of(ml, res)))
    return SamplingSweep(
        name=ml.name,
        form=form,
        delay_samples=int(delay_samples),
        periods=tuple(float(t) for t in Ts),
        rows=tuple(rows),
        continuous_phase_margin_deg=cont.phase_margin_deg,
        continuous_gain_crossover_rad_s=cont.gain_crossover_rad_s,
        observer_bandwidth=w_o,
        max_phase_loss_deg=float(max_phase_loss_deg),
    )


def _observer_of(ml: ModelLoop, res: Any) -> Any:
    from dmeda_ctrl.models.discrete import discretise_eso

    return discretise_eso(ml.loop.eso, res.period, res.method, res.form)


def sampling_figure(sweep: SamplingSweep) -> Any:
    """Phase margin against the sample period, one curve per method (for the report).

    Stable sampled loops are filled markers, unstable ones hollow; the continuous phase
    margin is the dashed line and the recommended period (if any) the dotted one.

    Parameters
    ----------
    sweep : SamplingSweep

    Returns
    -------
    matplotlib.figure.Figure
        A new figure (not saved; close it after use).
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    for m in sweep.methods:
        rows = sweep.method_rows(m)
        T = np.array([r.period for r in rows])
        pm = np.array([r.phase_margin_deg for r in rows])
        ok = np.array([r.stable for r in rows]) & np.isfinite(pm)
        (line,) = ax.plot(T[np.isfinite(pm)], pm[np.isfinite(pm)], label=m)
        ax.plot(T[ok], pm[ok], "o", color=line.get_color(), ms=4)
        bad = ~np.array([r.stable for r in rows]) & np.isfinite(pm)
        ax.plot(T[bad], pm[bad], "o", mfc="none", color=line.get_color(), ms=5)
    ax.axhline(sweep.continuous_phase_margin_deg, color="k", ls="--", lw=0.8, label="continuous")
    rec = sweep.recommendation
    if rec is not None:
        ax.axvline(rec[1], color="g", ls=":", lw=1.0, label=f"recommended T = {rec[1]:.3g} s ({rec[0]})")
    ax.set_xscale("log")
    ax.set_xlabel("sample period T [s]")
    ax.set_ylabel("phase margin [deg]")
    ax.set_title(
        f"{sweep.name}{'' if sweep.channel is None else f' ({sweep.channel})'}: sampled-loop phase margin "
        f"({sweep.form} observer; hollow: unstable)",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig
