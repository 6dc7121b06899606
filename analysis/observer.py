"""Observer gain study of the second-order ESO (:ref:`model-eso`, :ref:`model-analysis`).

Per velocity channel the linear ESO (``fal`` with α = 1) is::

    e = z1 − y,   ż1 = z2 − β1 e + u,   ż2 = −β2 e

Its estimation error obeys s² + β1 s + β2 = 0, and with Δ(s) = s² + β1 s + β2:

* disturbance estimate   z2 / x_t = β2 / Δ(s)            (low pass, ω_n = √β2, 2ζω_n = β1)
* measurement noise      z2 / y   = β2 s / Δ(s)          (band pass: peak β2/β1 at ω = √β2,
  H2 norm β2 / √(2 β1), roll-off β2/ω at high frequency)
* −3 dB bandwidth of β2/Δ: ω_b = ω_n √(1 − 2ζ² + √((1 − 2ζ²)² + 1))

The ``fal`` ESO (α < 1) is studied through its linear-zone gain β2·δ^(α−1) (|e| ≤ δ)
here, and by simulation in :mod:`dmeda_ctrl.analysis.observer_sim`.

The time-domain square-wave check (the Fig. 10 test, :ref:`model-experiments`) is computed
exactly for the linear error dynamics (:func:`square_wave_error_linear`): the estimation
error e2 = z2 − x_t jumps by −H at an edge of height H and then decays with the observer
poles.

ESOs of any order (:func:`dmeda_ctrl.models.eso.design_eso`, order n = relative degree
ρ + 1) are analysed the same way: ``Δ(s) = s^n + β1 s^(n−1) + … + βn``, disturbance
estimate ``z_n/f = βn/Δ``, noise ``z_n/y = βn s^ρ/Δ`` (its H2 norm from a Lyapunov
equation, its peak by a refined frequency search) and the exact square-wave error of
``ė = A_e e − e_n ḟ`` by matrix exponentials. An order-2 design is analysed with the closed
forms above.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.models.eso import ESODesign, design_eso

from .observer_linear import _analyse_order2

# moved to observer_linear; they stay importable from here
from .observer_linear import analytic_disturbance_bandwidth as analytic_disturbance_bandwidth
from .observer_linear import control_noise_peak as control_noise_peak
from .observer_linear import disturbance_transfer as disturbance_transfer
from .observer_linear import eso_gains as eso_gains
from .observer_linear import eso_statespace as eso_statespace
from .observer_linear import noise_transfer as noise_transfer
from .observer_order import ObserverAnalysis, analyse_design
from .square_wave import SquareWaveError, SquareWaveSpec, square_wave_error_eso, square_wave_error_linear

__all__ = [
    "SquareWaveSpec",
    "SquareWaveError",
    "ObserverAnalysis",
    "ObserverSweep",
    "Recommendation",
    "square_wave_error_linear",
    "square_wave_error_eso",
    "analyse_observer",
    "analyse_design",
    "observer_sweep",
    "observer_grid",
    "parse_sweep_range",
    "recommend_bandwidth",
    "DEFAULT_CANDIDATES",
]


def analyse_observer(
    gains: ESOGains | ESODesign, sample_time: float | None = None, square_wave: SquareWaveSpec | None = None
) -> ObserverAnalysis:
    """Analyse one ESO gain choice.

    Parameters
    ----------
    gains : ESOGains or ESODesign
        Observer gains (validated: positive and finite), or an ESO design of any order
        (:func:`dmeda_ctrl.models.eso.design_eso`).
    sample_time : float, optional
        Also check the forward-Euler discretisation ``z⁺ = z + T ż`` (unstable if T is
        too large for the fast pole: |1 + T λ| ≥ 1).
    square_wave : SquareWaveSpec, optional
        Square-wave test (default: ``SquareWaveSpec()``, the Fig. 10 test).

    Returns
    -------
    ObserverAnalysis
        An order-2 design whose first gain is linear is an :class:`ESOGains`
        (``design.to_gains()``): it is analysed in closed form as those gains, which
        ``gains`` holds (and ``design`` the design).  Any other design goes through
        :func:`~.observer_order.analyse_design` (``gains`` is None).

    See Also
    --------
    dmeda_ctrl.models.eso.design_eso : An observer of any order.
    observer_sweep : The same numbers over a range of bandwidths.
    recommend_bandwidth : The smallest bandwidth that meets the design rules.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> result = dc.analyse_observer(dc.ESOGains(beta1=80.0, beta2=1600.0))
    >>> result.poles.real.tolist(), result.damping            # s² + β1 s + β2 = (s + 40)²
    ([-40.0, -40.0], 1.0)
    >>> print(f"2 % settling {result.settling_time_2pct_s:.3f} s")
    2 % settling 0.147 s

    Sampled with forward Euler at T = 1 ms the fast pole maps to ``1 - 40 T``:

    >>> round(dc.analyse_observer(dc.ESOGains(), sample_time=0.001).discrete_pole_radius, 6)
    0.96
    """
    if isinstance(gains, ESODesign):
        if gains.order == 2 and gains.alpha[0] == 1.0:
            res = _analyse_order2(gains.to_gains(), sample_time, square_wave)
            return dataclasses.replace(res, design=gains, beta=(res.beta1, res.beta2))
        return analyse_design(gains, sample_time, square_wave)
    if not isinstance(gains, ESOGains):
        raise AnalysisError(f"gains must be ESOGains or an ESODesign, got {type(gains).__name__}")
    return _analyse_order2(gains, sample_time, square_wave)


@dataclass(frozen=True)
class ObserverSweep:
    """Metrics of a family of gain choices (columns of equal length)."""

    analyses: tuple[ObserverAnalysis, ...]
    parameter: str
    values: np.ndarray

    def column(self, key: str) -> np.ndarray:
        """One metric (a key of :meth:`ObserverAnalysis.to_dict`) over the sweep.

        Parameters
        ----------
        key : str
            The metric.

        Returns
        -------
        ndarray
            One value per swept bandwidth, in sweep order.
        """
        return np.array([a.to_dict()[key] for a in self.analyses], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """Column-wise plain dict.

        Returns
        -------
        dict
            Metric name -> list over the sweep (JSON-ready).
        """
        keys = (
            "beta1",
            "beta2",
            "disturbance_bandwidth_rad_s",
            "slowest_time_constant_s",
            "noise_gain_peak",
            "noise_gain_h2",
            "square_wave_error_max_linear",
        )
        out: dict[str, Any] = {"parameter": self.parameter, "values": self.values}
        out.update({k: self.column(k) for k in keys})
        out["stable"] = [a.stable for a in self.analyses]
        return out


def _check_values(values: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size == 0:
        raise AnalysisError(f"empty sweep of {name}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise AnalysisError(f"sweep values of {name} must be finite and > 0")
    return arr


def observer_sweep(
    bandwidths: Sequence[float] | np.ndarray,
    alpha: float = 1.0,
    delta: float = 0.01,
    square_wave: SquareWaveSpec | None = None,
    sample_time: float | None = None,
    *,
    design: ESODesign | None = None,
) -> ObserverSweep:
    """Analyse the bandwidth parameterisation for each bandwidth ω_o.

    Parameters
    ----------
    bandwidths : sequence of float
        ω_o values [rad/s] (positive, finite).
    alpha, delta : float
        ``fal`` shape of the second-order ESO (β1 = 2ω_o, β2 = ω_o²).
    square_wave : SquareWaveSpec, optional
        Square-wave test.
    sample_time : float, optional
        Forward-Euler check.
    design : ESODesign, optional
        Sweep this design's order, b0 and ``fal`` settings instead (β_i = C(n, i) ω_o^i);
        *alpha* and *delta* are then ignored.

    Returns
    -------
    ObserverSweep
        One :class:`ObserverAnalysis` per ω_o, as columns (:meth:`ObserverSweep.column`).

    See Also
    --------
    analyse_observer : One bandwidth.
    recommend_bandwidth : The smallest admissible bandwidth.
    """
    arr = _check_values(bandwidths, "bandwidth")

    def chosen(w: float) -> ESOGains | ESODesign:
        if design is None:
            return ESOGains.from_bandwidth(w, alpha=alpha, delta=delta)
        fal = None if design.is_linear else {"alpha": list(design.alpha), "delta": design.delta}
        return design_eso(design.order, design.b0, bandwidth=w, nonlinear=fal)

    res = tuple(
        analyse_observer(chosen(float(w)), sample_time=sample_time, square_wave=square_wave) for w in arr
    )
    return ObserverSweep(analyses=res, parameter="bandwidth", values=arr)


def observer_grid(
    beta1_values: Sequence[float], beta2_values: Sequence[float], square_wave: SquareWaveSpec | None = None
) -> dict[str, np.ndarray]:
    """Metrics on a (β1, β2) grid: arrays of shape (len(beta1), len(beta2)).

    Parameters
    ----------
    beta1_values, beta2_values : sequence of float
        Grid axes (positive).
    square_wave : SquareWaveSpec, optional
        Square-wave test.

    Returns
    -------
    dict
        Metric name -> 2-D array, plus the axes ``beta1``, ``beta2``.
    """
    b1s = _check_values(beta1_values, "beta1")
    b2s = _check_values(beta2_values, "beta2")
    keys = (
        "disturbance_bandwidth_rad_s",
        "slowest_time_constant_s",
        "noise_gain_peak",
        "noise_gain_h2",
        "square_wave_error_max_linear",
    )
    out = {k: np.zeros((b1s.size, b2s.size)) for k in keys}
    for i, b1 in enumerate(b1s):
        for j, b2 in enumerate(b2s):
            d = analyse_observer(
                ESOGains(beta1=float(b1), beta2=float(b2)), square_wave=square_wave
            ).to_dict()
            for k in keys:
                out[k][i, j] = d[k]
    out["beta1"] = b1s
    out["beta2"] = b2s
    return out


def parse_sweep_range(text: str) -> np.ndarray:
    """Parse ``"LO:HI:N"`` into N log-spaced values from LO to HI (inclusive).

    Parameters
    ----------
    text : str
        ``"LO:HI:N"``.

    Returns
    -------
    ndarray
        The N bandwidths [rad/s], geometrically spaced.

    Raises
    ------
    AnalysisError
        Malformed text, LO/HI not positive finite, LO > HI, or N < 1 (empty range).
    """
    parts = str(text).split(":")
    if len(parts) != 3:
        raise AnalysisError(f"sweep range must be LO:HI:N, got {text!r}")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise AnalysisError(f"sweep range must be LO:HI:N with numbers, got {text!r}") from None
    if n < 1:
        raise AnalysisError(f"empty sweep range {text!r}: N must be >= 1")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0 or hi <= 0:
        raise AnalysisError(f"sweep range {text!r}: LO and HI must be finite and > 0")
    if lo > hi:
        raise AnalysisError(f"empty sweep range {text!r}: LO > HI")
    check_limit("batch", n, f"sweep range {text!r} ({n} analyses)")
    if n == 1 or lo == hi:
        return np.full(n, lo)
    return np.geomspace(lo, hi, n)


@dataclass(frozen=True)
class Recommendation:
    """A recommended ESO bandwidth, the rules it satisfies and the candidates' numbers.

    The observer design rules:

    1. estimation speed: the exact linear square-wave error outside the edge windows is
       at most ``error_fraction`` of the edge height;
    2. separation: ω_o ≥ ``separation`` × the fastest natural frequency of the kinematic
       loop at ``v_ref`` (the ESO must follow the disturbance changes caused by the
       robot's own motion);
    3. small-signal damping: the linearised full tracking loop (with friction) has every
       damping ratio ≥ ``min_damping``. A slow ESO lags behind the linearised yaw
       friction F_θ/(I v_s) and erodes the lateral mode's damping (for ω_o ≈ 3–12 rad/s
       with the paper's robot the loop is small-signal unstable and the nonlinear loop
       settles into a friction limit cycle);
    4. control noise: the ESO raises the controller's measured-velocity noise gain
       ‖K S‖∞ by at most ``control_noise_increase`` over K_f.

    The smallest admissible ω_o is chosen because the noise in the estimate z2 itself
    grows as ω_o^1.5 (H2 norm β2/√(2β1) = ω_o^1.5/2).
    """

    bandwidth: float
    gains: ESOGains
    criteria: dict[str, float]
    reasons: tuple[str, ...]
    table: tuple[dict[str, Any], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form.

        Returns
        -------
        dict
            The recommended ω_o and gains, the criteria and the reasons (JSON-ready).
        """
        return {
            "bandwidth_rad_s": self.bandwidth,
            "beta1": self.gains.beta1,
            "beta2": self.gains.beta2,
            "criteria": self.criteria,
            "reasons": list(self.reasons),
            "candidates": list(self.table),
        }


DEFAULT_CANDIDATES = (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 80.0, 100.0)


def recommend_bandwidth(
    config: Any = None,
    v_ref: float = 0.5,
    square_wave: SquareWaveSpec | None = None,
    separation: float = 5.0,
    error_fraction: float = 0.01,
    min_damping: float = 0.2,
    control_noise_increase: float = 0.05,
    candidates: Sequence[float] = DEFAULT_CANDIDATES,
) -> Recommendation:
    """Smallest candidate ω_o (β1 = 2ω_o, β2 = ω_o²) meeting the observer design rules.

    The rules are those of :class:`Recommendation`.

    Parameters
    ----------
    config : Config, optional
        Robot and gains (default configuration).
    v_ref : float
        Straight-line speed of the tracking-loop checks.
    square_wave : SquareWaveSpec, optional
        Square-wave test.
    separation, error_fraction, min_damping, control_noise_increase : float
        Thresholds of rules 2, 1, 3 and 4.
    candidates : sequence of float, default (1, 2, 5, 10, 15, 20, 25, 30, 40, 50, 60, 80, 100)
        Bandwidths tried [rad/s], smallest first (:data:`DEFAULT_CANDIDATES`).

    Returns
    -------
    Recommendation
        The chosen ω_o and gains, the criteria checked and one reason per criterion.

    See Also
    --------
    observer_sweep : The numbers over a range of bandwidths.
    """
    from .error_models import straight_line_kinematic_poles, tracking_error_model
    from .stability_analysis import stability

    config = config or default_config()
    spec = square_wave or SquareWaveSpec()
    kf = min(config.dynamic.kv, config.dynamic.komega)
    crit = {
        "tracking_bandwidth_rad_s": float(
            np.abs(straight_line_kinematic_poles(config.kinematic, v_ref)).max()
        ),
        "velocity_gain": kf,
        "separation": separation,
        "error_fraction": error_fraction,
        "min_damping": min_damping,
        "control_noise_increase": control_noise_increase,
        "v_ref": v_ref,
        "jump": spec.amplitude * (2.0 if spec.symmetric else 1.0),
    }
    table = []
    chosen = None
    for w in sorted(_check_values(candidates, "candidates")):
        a = analyse_observer(ESOGains.from_bandwidth(float(w)), square_wave=spec)
        zeta = stability(tracking_error_model(config, v_ref=v_ref, eso=a.gains), lyapunov=False).min_damping
        row = _candidate_row(float(w), a, zeta, control_noise_peak(kf, a.beta1, a.beta2), crit)
        table.append(row)
        if chosen is None and row["admissible"]:
            chosen = (a, row)
    if chosen is None:
        raise AnalysisError(
            "no candidate bandwidth meets the observer design rules; relax them "
            "(separation, error_fraction, min_damping, control_noise_increase)"
        )
    a, row = chosen
    jump = crit.pop("jump")
    return Recommendation(
        bandwidth=float(row["bandwidth_rad_s"]),
        gains=ESOGains.from_bandwidth(float(row["bandwidth_rad_s"])),
        reasons=_reasons(a, row, spec, jump, crit),
        table=tuple(table),
        criteria=crit,
    )


_RULES = ("rule_speed", "rule_separation", "rule_damping", "rule_control_noise")


def _candidate_row(
    w: float, a: ObserverAnalysis, zeta: float, ksp: float, crit: dict[str, float]
) -> dict[str, Any]:
    """One row of the recommendation table: the candidate's numbers and the four rules."""
    kf = crit["velocity_gain"]
    row: dict[str, Any] = {
        "bandwidth_rad_s": w,
        "square_wave_error_linear": a.square_wave.max_outside_windows,
        "tracking_loop_min_damping": zeta,
        "control_noise_peak": ksp,
        "z2_noise_peak": a.noise_gain_peak,
        "z2_noise_h2": a.noise_gain_h2,
        "rule_speed": bool(a.square_wave.max_outside_windows <= crit["error_fraction"] * crit["jump"]),
        "rule_separation": bool(w >= crit["separation"] * crit["tracking_bandwidth_rad_s"]),
        "rule_damping": bool(zeta >= crit["min_damping"]),
        "rule_control_noise": bool(ksp <= (1.0 + crit["control_noise_increase"]) * kf),
    }
    row["admissible"] = all(row[k] for k in _RULES)
    return row


def _reasons(
    a: ObserverAnalysis, row: dict[str, Any], spec: SquareWaveSpec, jump: float, crit: dict[str, float]
) -> tuple[str, ...]:
    """Why the chosen candidate meets each rule (one line per rule)."""
    w, kf, inc = row["bandwidth_rad_s"], crit["velocity_gain"], crit["control_noise_increase"]
    return (
        f"speed: square-wave error outside the {spec.edge_window:g} s windows "
        f"{a.square_wave.max_outside_windows:.3g} m/s^2 <= {crit['error_fraction']:.0%} of the {jump:g} m/s^2 edge",
        f"separation: omega_o = {w:g} rad/s >= {crit['separation']:g} x kinematic-loop natural frequency "
        f"{crit['tracking_bandwidth_rad_s']:.3g} rad/s",
        f"damping: smallest damping ratio of the linearised tracking loop {row['tracking_loop_min_damping']:.3g} "
        f">= {crit['min_damping']:g}",
        f"control noise: ||K S||inf = {row['control_noise_peak']:.4g} <= (1 + {inc:g}) K_f = {(1 + inc) * kf:.4g}",
        f"smallest admissible candidate: z2 noise grows as omega_o^1.5 (H2 = {a.noise_gain_h2:.3g}, "
        f"peak beta2/beta1 = {a.noise_gain_peak:.3g} 1/s)",
    )
