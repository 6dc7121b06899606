"""The ESO gain study section of the robot's report (:mod:`.report`).

The paper's, the toolbox default's and this study's recommended gains (plus a ``fal``
variant) side by side: linear analysis, nonlinear square-wave simulations, the bandwidth
sweep with its figure, the recommendation and its rules, the paper's slow observer
explained, residual oscillation and measurement-noise checks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from dmeda_ctrl.config import RECOMMENDED_ESO_BANDWIDTH, Config, ESOGains

from . import frequency as fq
from .error_models import tracking_error_model
from .observer import (
    ObserverAnalysis,
    ObserverSweep,
    Recommendation,
    SquareWaveSpec,
    analyse_observer,
    observer_sweep,
)
from .observer_sim import noise_response, residual_oscillation, simulated_square_wave_error
from .report_html import ReportData
from .report_html import fmt as _fmt
from .report_html import pole_text as _pole_text
from .report_html import small as _small
from .stability_analysis import stability

__all__ = ["observer_section"]


@dataclass(frozen=True)
class _Study:
    """Settings shared by the parts of the observer study."""

    spec: SquareWaveSpec
    duration: float  # nonlinear square-wave runs [s]
    quick: bool
    simulate: bool  # run the nonlinear simulations at all


#: Label of the paper's gains in the observer tables (the reference row of the study).
_PAPER_LABEL = "paper (β1=160, β2=110)"
_SQUARE_PANEL = "square-wave error outside 2 s windows [m/s²]"
_BW_PANEL = "disturbance bandwidth ω_b [rad/s]"
_NOISE_PANEL = "noise gain y → z2 [1/s]"
_DAMPING_PANEL = "tracking loop: smallest damping ratio"
#: Floor of the log axes: the exact linear error of fast observers is ~1e-30.
_TINY = 1e-9


def _loop_damping(config: Config, gains: ESOGains) -> float:
    """Smallest damping ratio of the linearised tracking loop with observer *gains*."""
    return float(stability(tracking_error_model(config, eso=gains), lyapunov=False).min_damping)


def _observer_choices(
    analysed: ESOGains, other: ESOGains, rec: Recommendation, quick: bool
) -> tuple[dict[str, ESOGains], set[str]]:
    """The gain sets of the observer table and the labels simulated in the time domain."""
    choices = {
        _PAPER_LABEL: ESOGains.paper(),
        f"toolbox default (RECOMMENDED_ESO_BANDWIDTH = {RECOMMENDED_ESO_BANDWIDTH:g})": ESOGains.from_bandwidth(
            RECOMMENDED_ESO_BANDWIDTH
        ),
    }
    if rec.gains not in choices.values():
        choices[f"this study's recommendation (ω_o = {rec.bandwidth:g})"] = rec.gains
    choices["fal α=0.5, δ=0.01 with paper β"] = ESOGains(160.0, 110.0, alpha=0.5, delta=0.01)
    simulated = set(choices) if not quick else {_PAPER_LABEL}
    if analysed not in choices.values():
        choices["analysed (config)"] = analysed
    if other not in choices.values():
        choices["comparison"] = other
    return choices, simulated


def _observer_row(label: str, g: ESOGains, a: ObserverAnalysis, sim: Any, tl: Any) -> dict[str, Any]:
    """One formatted row of the observer table."""
    return {
        "label": label,
        "beta1": _fmt(g.beta1),
        "beta2": _fmt(g.beta2),
        "alpha": _fmt(g.alpha),
        "beta2_eff": _fmt(a.beta2),
        "poles": _pole_text(a.poles),
        "zeta": _fmt(a.damping, 3),
        "tau": _fmt(a.slowest_time_constant_s),
        "ts": _fmt(a.settling_time_2pct_s),
        "bw": _fmt(a.disturbance_bandwidth_rad_s),
        "bw_an": _fmt(a.disturbance_bandwidth_analytic_rad_s),
        "noise_peak": _fmt(a.noise_gain_peak),
        "noise_h2": _fmt(a.noise_gain_h2),
        "sq_lin": _small(a.square_wave.max_outside_windows),
        "sq_sim": _fmt(sim.max_outside_windows) if sim else "not run",
        "euler": _fmt(a.stable),
        "loop_zeta": _fmt(tl.min_damping, 3),
        "loop_abscissa": _fmt(tl.spectral_abscissa),
    }


def _observer_table(
    data: ReportData, config: Config, choices: dict[str, ESOGains], simulated: set[str], study: _Study
) -> dict[str, dict[str, Any]]:
    """Analyse every gain set of *choices*: the table rows and the summary by label."""
    rows, summary = [], {}
    for label, g in choices.items():
        a = analyse_observer(g, sample_time=1e-3, square_wave=study.spec)
        sim = (
            simulated_square_wave_error(g, config, duration=study.duration)[0]
            if study.simulate and label in simulated
            else None
        )
        tl = stability(tracking_error_model(config, eso=g), lyapunov=False)
        rows.append(_observer_row(label, g, a, sim, tl))
        summary[label] = {
            "poles": a.poles,
            "disturbance_bandwidth_rad_s": a.disturbance_bandwidth_rad_s,
            "slowest_time_constant_s": a.slowest_time_constant_s,
            "noise_gain_peak": a.noise_gain_peak,
            "noise_gain_h2": a.noise_gain_h2,
            "square_wave_error_max_linear": a.square_wave.max_outside_windows,
            "square_wave_error_max_simulated": sim.max_outside_windows if sim else None,
            "tracking_loop_min_damping": tl.min_damping,
        }
    data.context["observer_rows"] = rows
    data.summary["observer"] = summary
    return summary


def _recommendation_context(data: ReportData, rec: Recommendation) -> None:
    """The recommended bandwidth, its reasons and the table of candidates."""
    data.context["recommendation"] = rec.to_dict()
    data.context["rec_rows"] = [
        {
            "w": _fmt(r["bandwidth_rad_s"], 3),
            "sq": _small(r["square_wave_error_linear"]),
            "z": _fmt(r["tracking_loop_min_damping"], 3),
            "ks": _fmt(r["control_noise_peak"], 4),
            "h2": _fmt(r["z2_noise_h2"], 3),
            "rules": " ".join(
                ("✔" if r[k] else "✘")
                for k in ("rule_speed", "rule_separation", "rule_damping", "rule_control_noise")
            ),
            "ok": r["admissible"],
        }
        for r in rec.table
    ]
    data.summary["recommendation"] = {k: v for k, v in rec.to_dict().items() if k != "candidates"}


def _paper_context(data: ReportData, paper: ObserverAnalysis, simulated: float | None, study: _Study) -> None:
    """The numbers of the report's paragraph on the paper's (slow) observer."""
    linear = paper.square_wave.max_outside_windows
    sim_text = (
        "not run"
        if simulated is None
        else (
            f"{simulated:.4g} m/s², {100 * abs(simulated / linear - 1):.2g} % from the linear value"
            f" ({study.duration:g} s run)"
        )
    )
    data.context["paper"] = {
        "poles": _pole_text(paper.poles),
        "slow": _fmt(complex(paper.poles[-1]).real),
        "tau": _fmt(paper.slowest_time_constant_s, 3),
        "wn": _fmt(paper.natural_frequency, 3),
        "approx_slow": _fmt(paper.beta2 / paper.beta1, 4),
        "sim": sim_text,
        "approx_tau": _fmt(paper.beta1 / paper.beta2, 3),
        "ts": _fmt(paper.settling_time_2pct_s, 3),
        "zeta": _fmt(paper.damping, 3),
        "bw": _fmt(paper.disturbance_bandwidth_rad_s, 3),
        "residual_2s": _fmt(linear / (2 * study.spec.amplitude) * 100, 3),
        "sq": _fmt(linear, 3),
        "edge": _fmt(2 * study.spec.amplitude),
    }


def _mark(analysis: ObserverAnalysis, x: float, damping: float) -> dict[str, float]:
    """One gain set as a point on each panel of the sweep figure."""
    return {
        "x": x,
        _BW_PANEL: analysis.disturbance_bandwidth_rad_s,
        _NOISE_PANEL: analysis.noise_gain_peak,
        _SQUARE_PANEL: max(analysis.square_wave.max_outside_windows, _TINY),
        _DAMPING_PANEL: damping,
    }


def _sweep_figure(
    ws: np.ndarray,
    sw: ObserverSweep,
    loop_zeta: list[float],
    marks: dict[str, dict[str, float]],
    simulated: tuple[np.ndarray, list[float], float | None, float],
) -> Figure:
    """The four-panel bandwidth sweep, with the nonlinear simulations on the error panel."""
    curves = {
        _BW_PANEL: {"β2/(s²+β1 s+β2), −3 dB": sw.column("disturbance_bandwidth_rad_s")},
        _NOISE_PANEL: {
            "peak β2/β1": sw.column("noise_gain_peak"),
            "H2 β2/√(2β1)": sw.column("noise_gain_h2"),
        },
        _SQUARE_PANEL: {"linear, exact": np.maximum(sw.column("square_wave_error_max_linear"), _TINY)},
        _DAMPING_PANEL: {"linearised full loop": np.array(loop_zeta)},
    }
    fig = fq.sweep_figure(
        ws,
        curves,
        marks,
        linear_panels=(_DAMPING_PANEL,),
        floor={_SQUARE_PANEL: _TINY},
        xlabel="ω_o [rad/s] (paper's gains at ω_n = √β2)",
        title="ESO gain study: speed vs noise (bandwidth parameterisation β1=2ω_o, β2=ω_o²)",
    )
    sim_ws, sims, paper_sim, paper_wn = simulated
    if sims or paper_sim:
        ax = fig.axes[2]
        ax.loglog(sim_ws, np.maximum(sims, _TINY), "s", mfc="none", label="nonlinear simulation")
        if paper_sim:
            ax.loglog([paper_wn], [paper_sim], "D", mfc="none", label="paper, simulation")
        ax.legend(fontsize=7)
    return fig


def _sweep_section(
    data: ReportData,
    config: Config,
    rec: Recommendation,
    paper: ObserverAnalysis,
    paper_row: Mapping[str, Any],
    study: _Study,
) -> None:
    """Linear sweep over the ESO bandwidth, nonlinear spot checks, figure and tables."""
    ws = np.geomspace(1.0, 300.0, 7 if study.quick else 16)
    sw = observer_sweep(ws.tolist(), square_wave=study.spec)
    loop_zeta = [_loop_damping(config, ESOGains.from_bandwidth(float(w))) for w in ws]
    sim_ws = np.array([2.0, 5.0, 10.0, 20.0, 50.0, 100.0]) if not study.quick else np.zeros(0)
    sims = (
        [
            simulated_square_wave_error(ESOGains.from_bandwidth(float(w)), config, duration=study.duration)[
                0
            ].max_outside_windows
            for w in sim_ws
        ]
        if study.simulate
        else []
    )
    paper_sim = paper_row["square_wave_error_max_simulated"]
    marks = {
        "paper gains": _mark(
            paper, paper.natural_frequency, paper_row["tracking_loop_min_damping"] or math.nan
        ),
        f"recommended ω_o = {rec.bandwidth:g}": _mark(
            analyse_observer(rec.gains, square_wave=study.spec),
            rec.bandwidth,
            _loop_damping(config, rec.gains),
        ),
    }
    data.figures["observer_sweep"] = _sweep_figure(
        ws, sw, loop_zeta, marks, (sim_ws, sims, paper_sim, paper.natural_frequency)
    )
    data.context["sweep_rows"] = [
        {
            "w": _fmt(w, 3),
            "bw": _fmt(b, 4),
            "np": _fmt(n1, 4),
            "h2": _fmt(h2, 4),
            "sq": _small(s),
            "lz": _fmt(z, 3),
        }
        for w, b, n1, h2, s, z in zip(
            ws,
            sw.column("disturbance_bandwidth_rad_s"),
            sw.column("noise_gain_peak"),
            sw.column("noise_gain_h2"),
            sw.column("square_wave_error_max_linear"),
            loop_zeta,
        )
    ]
    data.context["sim_rows"] = [{"w": _fmt(w, 3), "sq": _fmt(s, 3)} for w, s in zip(sim_ws, sims)]


def _oscillation_rows(config: Config, rec: Recommendation, quick: bool) -> list[dict[str, Any]]:
    """Nonlinear check of the damping rule: residual oscillation after a lateral offset."""
    rows = []
    for w in dict.fromkeys((5.0, 10.0, 20.0, rec.bandwidth) if not quick else (10.0,)):
        g = ESOGains.from_bandwidth(float(w))
        st = stability(tracking_error_model(config, eso=g), lyapunov=False)
        r = residual_oscillation(g, config, duration=40.0 if quick else 80.0, settle=25.0 if quick else 50.0)
        rows.append(
            {
                "w": _fmt(w, 3),
                "abscissa": _fmt(st.spectral_abscissa, 3),
                "zeta": _fmt(st.min_damping, 3),
                "verdict": st.verdict,
                "ey": _fmt(r["lateral_error_peak_to_peak_m"], 3),
                "om": _fmt(r["yaw_rate_peak_rad_s"], 3),
            }
        )
    return rows


def _noise_rows(config: Config, choices: Mapping[str, ESOGains]) -> list[dict[str, Any]]:
    """Measurement noise in the time domain for every linear gain set."""
    rows = []
    for label, g in choices.items():
        if not g.is_linear:
            continue
        r = noise_response(g, config)
        rows.append(
            {
                "label": label,
                "z2": _fmt(r["z2_error_std"], 3),
                "tau": _fmt(r["torque_std"], 3),
                "pos": _fmt(r["steady_position_error_max_m"] * 1e3, 3),
            }
        )
    return rows


def observer_section(
    data: ReportData,
    config: Config,
    analysed: ESOGains,
    other: ESOGains,
    quick: bool,
    simulate_square: bool,
    rec: Recommendation,
) -> None:
    """The ESO gain study: table of gain sets, recommendation, paper's observer, sweep, checks.

    Parameters
    ----------
    data : ReportData
        Filled in place (context rows, ``observer``/``recommendation`` summary, figures
        ``observer_sweep`` and ``eso_poles``).
    config : Config
        The configuration (its ESO is *analysed*).
    analysed, other : ESOGains
        The gains analysed and the ones shown beside them.
    quick : bool
        Coarse sweep, 120 s square-wave runs, only the paper's gains simulated.
    simulate_square : bool
        Run the nonlinear simulations.
    rec : Recommendation
        The recommended bandwidth (:func:`~.observer.recommend_bandwidth`).
    """
    study = _Study(SquareWaveSpec(), 120.0 if quick else 300.0, quick, simulate_square)
    choices, simulated = _observer_choices(analysed, other, rec, quick)
    summary = _observer_table(data, config, choices, simulated, study)
    _recommendation_context(data, rec)
    paper = analyse_observer(ESOGains.paper(), square_wave=study.spec)
    paper_row = summary[_PAPER_LABEL]
    _paper_context(data, paper, paper_row["square_wave_error_max_simulated"], study)
    _sweep_section(data, config, rec, paper, paper_row, study)
    data.context["osc_rows"] = _oscillation_rows(config, rec, quick) if simulate_square else []
    data.context["noise_rows"] = _noise_rows(config, choices) if simulate_square and not quick else []
    groups = {label: analyse_observer(g).poles for label, g in choices.items()}
    data.figures["eso_poles"] = fq.pole_map_figure(groups, title="ESO error-dynamics poles (per channel)")
