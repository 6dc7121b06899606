"""The observer gain study of any ADRC loop: an ω_o sweep and the recommendation rule.

For a loop closed here by linear ADRC (:func:`dmeda_ctrl.models.entry.resolve_model` with a
model and a controller) :func:`loop_observer_study` re-closes the loop for each candidate
observer bandwidth ω_o (:func:`~dmeda_ctrl.models.entry.with_observer_bandwidth`: same
plant point, same controller bandwidth ω_c) and measures

* **disturbance-step estimation error**: the exact linear error ``e_n = z_n − f`` of the
  ESO after a unit step of the total disturbance f, largest for ``t ≥ T_w`` with the
  window ``T_w = window_factor / ω_c`` (:func:`~.observer.analyse_observer` with a
  one-edge :class:`~.square_wave.SquareWaveSpec`);
* **noise gains**: measured output → disturbance estimate (peak and H2 norm of
  ``βn s^ρ/Δ``, the ESO alone) and measured output → control input (‖K S‖∞ of the
  linearised loop with the plant: what a noisy sensor does to the actuator);
* **loop damping**: verdict, spectral abscissa and smallest damping ratio of the
  linearised closed loop (the plant's own dynamics included).

The recommendation rule (:class:`LoopObserverCriteria`), the analogue of the robot's
(:func:`~.observer.recommend_bandwidth`): the **smallest** candidate ω_o that meets

1. *speed* — the estimation error after the window is at most ``error_fraction`` of the
   step (the estimate has settled within the controller's time constant);
2. *separation* — ω_o ≥ ``separation`` × ω_c (the estimate is faster than the loop it
   serves);
3. *damping* — the linearised loop has no pole to the right of the imaginary axis and
   every oscillatory mode has a damping ratio ≥ ``min_damping``;

the smallest because both noise gains grow with ω_o.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import ModelLoop, with_observer_bandwidth
from dmeda_ctrl.options import require_positive

from .linearisation import linearise_function
from .model_loop import loop_linearisation
from .observer import analyse_observer
from .square_wave import SquareWaveSpec
from .stability_analysis import stability

__all__ = [
    "LoopObserverCriteria",
    "LoopObserverRow",
    "LoopObserverStudy",
    "loop_observer_study",
    "observer_study_unavailable",
    "CANDIDATE_FACTORS",
]

#: Candidate observer bandwidths as multiples of the controller bandwidth ω_c.
CANDIDATE_FACTORS = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0)
_RULES = ("rule_speed", "rule_separation", "rule_damping")


@dataclass(frozen=True)
class LoopObserverCriteria:
    """Thresholds of the recommendation rule (module docstring).

    Attributes
    ----------
    error_fraction : float
        Rule 1: largest estimation error after the window, as a fraction of the step.
    window_factor : float
        Rule 1: the window is ``window_factor / ω_c`` seconds.
    separation : float
        Rule 2: ω_o ≥ ``separation`` × ω_c.
    min_damping : float
        Rule 3: smallest damping ratio of the oscillatory closed-loop modes.
    """

    error_fraction: float = 0.02
    window_factor: float = 1.0
    separation: float = 3.0
    min_damping: float = 0.2

    def __post_init__(self) -> None:
        for name in ("error_fraction", "window_factor", "separation"):
            require_positive(name, getattr(self, name), AnalysisError)
        if not (math.isfinite(self.min_damping) and 0.0 <= self.min_damping <= 1.0):
            raise AnalysisError(f"min_damping must be in [0, 1], got {self.min_damping!r}")


@dataclass(frozen=True)
class LoopObserverRow:
    """The numbers of one observer bandwidth.

    Attributes
    ----------
    bandwidth : float
        ω_o [rad/s].
    beta : tuple of float
        The ESO gains.
    step_error : float
        Largest |e_n| after the window, per unit disturbance step.
    disturbance_bandwidth_rad_s : float
        −3 dB bandwidth of the disturbance estimate ``βn/Δ`` [rad/s].
    noise_gain_peak, noise_gain_h2 : float
        Measured output → disturbance estimate (ESO alone).
    control_noise_peak : float
        ‖K S‖∞: measured output → control input in the linearised loop (inf if unstable).
    loop_verdict : str
        ``stable``, ``marginal`` or ``unstable``.
    loop_abscissa, loop_min_damping : float
        Largest real part of the closed-loop poles, smallest damping ratio.
    rule_speed, rule_separation, rule_damping : bool
        The three rules.
    """

    bandwidth: float
    beta: tuple[float, ...]
    step_error: float
    disturbance_bandwidth_rad_s: float
    noise_gain_peak: float
    noise_gain_h2: float
    control_noise_peak: float
    loop_verdict: str
    loop_abscissa: float
    loop_min_damping: float
    rule_speed: bool
    rule_separation: bool
    rule_damping: bool

    @property
    def admissible(self) -> bool:
        """All three rules hold."""
        return self.rule_speed and self.rule_separation and self.rule_damping

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form.

        Returns
        -------
        dict
            The row's fields with ``beta`` as a list and ``admissible`` (JSON-ready).
        """
        return {**asdict(self), "beta": list(self.beta), "admissible": self.admissible}


@dataclass(frozen=True)
class LoopObserverStudy:
    """The ω_o sweep of a loop and its recommendation.

    Attributes
    ----------
    available : bool
        False when the loop cannot be re-closed (``reason`` says why; nothing else is set).
    reason : str
        Why the study is not available, or an empty string.
    controller_bandwidth : float
        ω_c of the loop [rad/s].
    window_s : float
        The window of rule 1 [s].
    criteria : LoopObserverCriteria
        The thresholds.
    current : LoopObserverRow or None
        The loop's own observer bandwidth.
    candidates : tuple of LoopObserverRow
        The rule's candidates (:data:`CANDIDATE_FACTORS` × ω_c).
    sweep : tuple of LoopObserverRow
        The figure's curve (the candidates, or a finer grid).
    recommended : LoopObserverRow or None
        The smallest admissible candidate (None if none is).
    reasons : tuple of str
        The rule applied to the recommendation, one line per rule (or why none).
    """

    available: bool
    reason: str = ""
    controller_bandwidth: float = math.nan
    window_s: float = math.nan
    criteria: LoopObserverCriteria = LoopObserverCriteria()
    current: LoopObserverRow | None = None
    candidates: tuple[LoopObserverRow, ...] = ()
    sweep: tuple[LoopObserverRow, ...] = ()
    recommended: LoopObserverRow | None = None
    reasons: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (``summary.json``).

        Returns
        -------
        dict
            ``available``, the settings, criteria and rows of the sweep and the recommendation;
            ``{"available": False, "reason": ...}`` when the loop cannot be swept.
        """
        if not self.available:
            return {"available": False, "reason": self.reason}
        return {
            "available": True,
            "controller_bandwidth_rad_s": self.controller_bandwidth,
            "window_s": self.window_s,
            "criteria": asdict(self.criteria),
            "current": self.current.to_dict() if self.current else None,
            "recommended_bandwidth_rad_s": self.recommended.bandwidth if self.recommended else None,
            "reasons": list(self.reasons),
            "candidates": [r.to_dict() for r in self.candidates],
            "sweep": [r.to_dict() for r in self.sweep],
        }


def observer_study_unavailable(ml: ModelLoop) -> str:
    """Why *ml*'s observer cannot be swept (an empty string when it can).

    Parameters
    ----------
    ml : ModelLoop

    Returns
    -------
    str
        The reason in words, ``""`` when the sweep is possible.
    """
    if getattr(ml.loop, "eso", None) is None:
        return f"the loop of {ml.name} has no ESO"
    if ml.model is None or ml.controller is None:
        return (
            f"the loop of {ml.name} is used as given (a model file that returned a closed loop, or a "
            "built-in loop): only a model closed by ADRC here can be re-closed with other observer bandwidths"
        )
    return ""


def _step_spec(window: float, bandwidth: float) -> SquareWaveSpec:
    """One unit edge at t = 0 and nothing after it: the disturbance-step test.

    The sample step divides the window, so the first sample counted is at T_w itself.
    """
    length = window + 10.0 / bandwidth
    return SquareWaveSpec(
        amplitude=1.0,
        period=2.0 * length,
        duration=length,
        edge_window=window * (1.0 - 1e-9),
        symmetric=False,
        dt=window / 400.0,
    )


def _control_noise(loop: Any, x0: np.ndarray, u0: np.ndarray, p0: np.ndarray, grid: np.ndarray) -> float:
    """‖K S‖∞: noise added to the ESO's measurement → the control input, linearised loop."""
    import control

    from .loops import peak_gain

    x, n = loop.states.sym(), ca.SX.sym("n")
    u, p = loop.inputs.sym(), loop.parameters.sym()
    plant = loop.states.group("plant")
    xp, z = loop.states.part(x, "plant"), loop.states.part(x, "eso")
    y = xp[plant.index(loop.output)] + n
    u_c = loop.outputs(x, u, p)[1]
    rates = ca.vertcat(loop.plant(xp, loop.control(x, u, p), p), loop.eso.function(z, y, u_c))
    fn = ca.Function("noisy", [x, n, u, p], [rates, u_c], ["x", "n", "u", "p"], ["xdot", "u_c"])
    lin = linearise_function(
        fn, {"x": x0, "n": 0.0, "u": u0, "p": p0}, states="x", inputs=("n",), outputs="u_c", derivative="xdot"
    )
    sys = control.ss(lin.A, lin.B, lin.C, lin.D)
    return peak_gain(sys, grid)[0]


def _row(
    ml: ModelLoop, w: float, window: float, crit: LoopObserverCriteria, grid: np.ndarray
) -> LoopObserverRow:
    """Re-close *ml* at ω_o = *w* and measure it."""
    sub = ml if math.isclose(w, ml.loop.eso.bandwidth or math.nan) else with_observer_bandwidth(ml, w)
    a = analyse_observer(sub.loop.eso, square_wave=_step_spec(window, w))
    st = stability(loop_linearisation(sub), lyapunov=False)
    wc = ml.loop.controller_bandwidth
    point = sub.point()
    ksn = (
        _control_noise(sub.loop, point["x"], point["u"], point["p"], grid)
        if st.verdict != "unstable"
        else math.inf
    )
    return LoopObserverRow(
        bandwidth=float(w),
        beta=tuple(float(b) for b in sub.loop.eso.beta),
        step_error=a.square_wave.max_outside_windows,
        disturbance_bandwidth_rad_s=a.disturbance_bandwidth_rad_s,
        noise_gain_peak=a.noise_gain_peak,
        noise_gain_h2=a.noise_gain_h2,
        control_noise_peak=float(ksn),
        loop_verdict=st.verdict,
        loop_abscissa=st.spectral_abscissa,
        loop_min_damping=st.min_damping,
        rule_speed=bool(a.square_wave.max_outside_windows <= crit.error_fraction),
        rule_separation=bool(w >= crit.separation * wc * (1.0 - 1e-12)),
        rule_damping=bool(st.verdict != "unstable" and st.min_damping >= crit.min_damping),
    )


def _reasons(
    rec: LoopObserverRow | None, crit: LoopObserverCriteria, wc: float, window: float
) -> tuple[str, ...]:
    if rec is None:
        return (
            "no candidate meets the three rules; relax them (error_fraction, window_factor, separation, "
            "min_damping) or change the controller bandwidth",
        )
    return (
        f"speed: estimation error {window:.3g} s (= {crit.window_factor:g}/omega_c) after a unit disturbance "
        f"step {rec.step_error:.3g} <= {crit.error_fraction:g}",
        f"separation: omega_o = {rec.bandwidth:.4g} rad/s >= {crit.separation:g} x omega_c = "
        f"{crit.separation * wc:.4g} rad/s",
        f"damping: linearised loop {rec.loop_verdict}, smallest damping ratio {rec.loop_min_damping:.3g} "
        f">= {crit.min_damping:g}",
        f"smallest admissible candidate: the noise gains grow with omega_o (output -> estimate H2 "
        f"{rec.noise_gain_h2:.3g}, output -> control input peak {rec.control_noise_peak:.3g})",
    )


def loop_observer_study(
    ml: ModelLoop,
    criteria: LoopObserverCriteria | None = None,
    sweep: Sequence[float] | None = None,
) -> LoopObserverStudy:
    """Sweep the observer bandwidth of *ml*'s ADRC loop and recommend one.

    Parameters
    ----------
    ml : ModelLoop
        A model closed by ADRC here (:func:`observer_study_unavailable` is empty).
    criteria : LoopObserverCriteria, optional
        Thresholds of the rule (defaults: 2 %, 1/ω_c, 3 ω_c, ζ ≥ 0.2).
    sweep : sequence of float, optional
        Extra bandwidths [rad/s] of the figure's curve (default: the candidates only).

    Returns
    -------
    LoopObserverStudy
        ``available=False`` with the reason for a loop that cannot be re-closed.
    """
    why = observer_study_unavailable(ml)
    if why:
        return LoopObserverStudy(available=False, reason=why)
    crit = criteria or LoopObserverCriteria()
    wc = float(ml.loop.controller_bandwidth)
    window = crit.window_factor / wc
    grid = np.logspace(math.log10(wc) - 3, math.log10(wc) + 5, 1500)
    rows: dict[float, LoopObserverRow] = {}

    def row(w: float) -> LoopObserverRow:
        if w not in rows:
            rows[w] = _row(ml, w, window, crit, grid)
        return rows[w]

    candidates = tuple(row(f * wc) for f in CANDIDATE_FACTORS)
    current = row(float(ml.loop.eso.bandwidth)) if ml.loop.eso.bandwidth else None
    extra = [float(w) for w in (sweep or ())]
    if any(not (math.isfinite(w) and w > 0) for w in extra):
        raise AnalysisError("observer sweep bandwidths must be finite and > 0")
    curve = tuple(
        sorted(
            {r.bandwidth: r for r in (*candidates, *(row(w) for w in extra))}.values(),
            key=lambda r: r.bandwidth,
        )
    )
    rec = next((r for r in candidates if r.admissible), None)
    return LoopObserverStudy(
        available=True,
        controller_bandwidth=wc,
        window_s=window,
        criteria=crit,
        current=current,
        candidates=candidates,
        sweep=curve,
        recommended=rec,
        reasons=_reasons(rec, crit, wc, window),
    )
