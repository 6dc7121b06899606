"""The self-contained HTML analysis report (``dmeda report``) and the demo's analysis stage.

:func:`build_report_data` runs every study on one configuration — kinematic error model,
full tracking loop (small-signal), velocity loops broken at the plant input (margins,
S, T), the ESO gain study (linear sweep plus nonlinear square-wave simulations, the
paper's and the recommended gains side by side) — and :func:`write_report` renders it
with the jinja2 template ``templates/report.html.j2`` into one HTML file whose plots are
embedded as base64 PNG (no external files needed), written atomically.
"""

from __future__ import annotations

import base64
import dataclasses
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jinja2
import numpy as np
from matplotlib.figure import Figure

from dmeda_ctrl.config import RECOMMENDED_ESO_BANDWIDTH, Config, ESOGains, config_to_dict, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.io import (
    atomic_write_bytes,
    atomic_write_text,
    check_output_directory,
    dumps_json,
    output_directory,
)

from . import frequency as fq
from .error_models import kinematic_error_model, straight_line_kinematic_poles, tracking_error_model
from .loops import loop_analysis
from .observer import (
    ObserverAnalysis,
    ObserverSweep,
    Recommendation,
    SquareWaveSpec,
    analyse_observer,
    observer_sweep,
    recommend_bandwidth,
)
from .observer_sim import noise_response, residual_oscillation, simulated_square_wave_error
from .stability import stability

__all__ = ["ReportData", "ReportResult", "build_report_data", "write_report", "eso_choice"]


def eso_choice(choice: str | ESOGains, config: Config | None = None) -> ESOGains:
    """Observer gains by name.

    Parameters
    ----------
    choice : {"paper", "recommended", "config"} or ESOGains
        ``"paper"`` (β1 = 160, β2 = 110), ``"recommended"`` (bandwidth parameterisation at
        ω_o = ``RECOMMENDED_ESO_BANDWIDTH``), ``"config"`` (``config.eso``) or gains
        (returned as they are).
    config : Config, optional
        Configuration for ``"config"`` (default :func:`~dmeda_ctrl.config.default_config`).

    Returns
    -------
    ESOGains
        The gains the report analyses.

    Raises
    ------
    AnalysisError
        Unknown name.
    """
    if isinstance(choice, ESOGains):
        return choice
    if choice == "paper":
        return ESOGains.paper()
    if choice == "recommended":
        return ESOGains.from_bandwidth(RECOMMENDED_ESO_BANDWIDTH)
    if choice == "config":
        return (config or default_config()).eso
    raise AnalysisError(f"eso must be 'paper', 'recommended' or 'config', got {choice!r}")


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote.

    Attributes
    ----------
    html : Path
        The report.
    files : tuple of Path
        Every file written (HTML, summary JSON, optional PNGs).
    summary : dict
        The key numbers (also in ``summary.json``).
    seconds : float
        Wall time.
    """

    html: Path
    files: tuple[Path, ...]
    summary: dict[str, Any]
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for JSON).

        Returns
        -------
        dict
            ``html``, ``files`` (str), ``seconds`` and ``summary``.
        """
        return {
            "html": str(self.html),
            "files": [str(f) for f in self.files],
            "seconds": self.seconds,
            "summary": self.summary,
        }


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "—"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, complex):
        return f"{x.real:.{digits}g} {'+' if x.imag >= 0 else '−'} {abs(x.imag):.{digits}g}j"
    if isinstance(x, (int, float, np.floating, np.integer)):
        v = float(x)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞"
        return f"{v:.{digits}g}"
    return str(x)


def _small(x: float, floor: float = 1e-9) -> str:
    """Format an error that may be below any physical meaning (exact solution ~1e-30)."""
    return f"< {floor:g}" if abs(float(x)) < floor else _fmt(x, 3)


def _pole_text(poles: Any) -> str:
    out = []
    poles = np.asarray(poles, dtype=complex)
    poles = poles[np.lexsort((poles.imag, -poles.real))]
    for p in poles:
        p = complex(p)
        out.append(_fmt(p.real) if abs(p.imag) < 1e-9 else _fmt(p))
    return ", ".join(out)


@dataclass
class ReportData:
    """What the studies produce (:func:`build_report_data`).

    Attributes
    ----------
    context : dict
        Template context of ``report.html.j2`` (formatted strings and rows).
    figures : dict of str to matplotlib.figure.Figure
        The report's figures by name.
    summary : dict
        The key numbers (``summary.json``): stability verdict, margins, observer study.
    """

    context: dict[str, Any] = field(default_factory=dict)
    figures: dict[str, Figure] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)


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


def _observer_section(
    data: ReportData,
    config: Config,
    analysed: ESOGains,
    other: ESOGains,
    quick: bool,
    simulate_square: bool,
    rec: Recommendation,
) -> None:
    """The ESO gain study: table of gain sets, recommendation, paper's observer, sweep, checks."""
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


def _loop_section(data: ReportData, config: Config, analysed: ESOGains, other: ESOGains) -> None:
    la = loop_analysis(config, eso=analysed)
    lo = loop_analysis(config, eso=analysed, outer_loop=True)
    lt = loop_analysis(config, eso=analysed, coordinates="torque")
    rows = []
    for tag, res in (
        ("velocity loop, cut at control acceleration", la),
        ("velocity loop, cut at wheel torque", lt),
        ("full tracking loop (kinematic loop closed), cut at control acceleration", lo),
    ):
        for c in res.channels:
            d = c.to_dict()
            rows.append(
                {
                    "loop": tag,
                    "channel": c.channel,
                    "gm": _fmt(c.gain_margin),
                    "gm_db": _fmt(d["gain_margin_db"], 3),
                    "pm": _fmt(d["phase_margin_deg"], 3),
                    "wgc": _fmt(d["gain_crossover_rad_s"]),
                    "dm": _fmt(d["delay_margin_s"] * 1e3, 3),
                    "ms": _fmt(d["Ms"]),
                    "mt": _fmt(d["Mt"]),
                    "wbs": _fmt(d["sensitivity_bandwidth_rad_s"]),
                    "wbt": _fmt(d["bandwidth_rad_s"]),
                    "rhp": d["open_loop_rhp_poles"],
                }
            )
    data.context["loop_rows"] = rows
    data.context["loop_notes"] = list(la.notes)
    data.summary["loops"] = {
        "velocity_acceleration": la.to_dict(),
        "velocity_torque": lt.to_dict(),
        "tracking_acceleration": lo.to_dict(),
    }
    w = fq.default_grid(1e-2, 1e4, 1500)
    Ls = {f"L_{c.channel} (velocity)": c.L for c in la.channels}
    Ls.update({f"L_{c.channel} (full loop)": c.L for c in lo.channels})
    margins = {f"L_{c.channel} (velocity)": c.to_dict() for c in la.channels}
    margins.update({f"L_{c.channel} (full loop)": c.to_dict() for c in lo.channels})
    data.figures["bode"] = fq.bode_figure(
        Ls, w, title="Loop transfer functions, cut at the plant input", margins=margins
    )
    data.figures["nyquist"] = fq.nyquist_figure(Ls, title="Nyquist (zoomed on −1)")
    data.figures["sensitivity"] = fq.sensitivity_figure(
        {c.channel + " (velocity)": (c.S, c.T) for c in la.channels}
        | {c.channel + " (full)": (c.S, c.T) for c in lo.channels},
        w,
    )
    data.context["loop_verdict"] = {
        "verdict": la.closed_loop.verdict,
        "poles": _pole_text(la.closed_loop.eigenvalues),
    }


def _tracking_section(data: ReportData, config: Config, analysed: ESOGains, other: ESOGains) -> None:
    kg = config.kinematic
    rows = []
    for v in (0.25, 0.5, 1.0):
        lin = kinematic_error_model(kg, v)
        closed = straight_line_kinematic_poles(kg, v)
        st = stability(lin)
        rows.append(
            {
                "case": f"line, v_r = {v:g} m/s",
                "poles": _pole_text(st.eigenvalues),
                "closed": _pole_text(closed),
                "zeta": _fmt(st.min_damping, 3),
                "ts": _fmt(st.settling_time_2pct, 3),
                "verdict": st.verdict,
                "lyap": _fmt(st.lyapunov.certified if st.lyapunov else None),
            }
        )
    circ = kinematic_error_model(kg, 0.5, 0.25)
    st = stability(circ)
    rows.append(
        {
            "case": "circle R = 2 m, v_r = 0.5 m/s (rotating frame)",
            "poles": _pole_text(st.eigenvalues),
            "closed": "—",
            "zeta": _fmt(st.min_damping, 3),
            "ts": _fmt(st.settling_time_2pct, 3),
            "verdict": st.verdict,
            "lyap": _fmt(st.lyapunov.certified if st.lyapunov else None),
        }
    )
    data.context["kin_rows"] = rows
    full = {}
    groups = {}
    for label, g in (("analysed ESO", analysed), ("comparison ESO", other)):
        m = tracking_error_model(config, eso=g)
        s = stability(m)
        full[label] = {
            "gains": f"β1={_fmt(g.beta1)}, β2={_fmt(g.beta2)}, α={_fmt(g.alpha)}",
            "poles": _pole_text(s.eigenvalues),
            "verdict": s.verdict,
            "zeta": _fmt(s.min_damping, 3),
            "abscissa": _fmt(s.spectral_abscissa),
            "ts": _fmt(s.settling_time_2pct, 3),
            "lyap": _fmt(s.lyapunov.certified if s.lyapunov else None),
        }
        groups[f"{label}: β1={g.beta1:g}, β2={g.beta2:g}"] = s.eigenvalues
        data.summary.setdefault("tracking_loop", {})[label] = s.to_dict()
        worst = [
            stability(
                tracking_error_model(config, v_ref=0.5, omega_ref=0.25, heading=h, eso=g), lyapunov=False
            )
            for h in np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
        ]
        full[f"{label}, circle R = 2 m (frozen at 12 headings)"] = {
            "gains": full[label]["gains"],
            "poles": "worst case over the headings",
            "verdict": "stable" if all(w.stable for w in worst) else "unstable",
            "zeta": _fmt(min(w.min_damping for w in worst), 3),
            "abscissa": _fmt(max(w.spectral_abscissa for w in worst)),
            "ts": _fmt(max(w.settling_time_2pct for w in worst), 3),
            "lyap": "—",
        }
    groups["kinematic loop only"] = kinematic_error_model(kg, 0.5).eigenvalues
    data.context["full_rows"] = full
    data.figures["loop_poles"] = fq.pole_map_figure(
        groups, title="Closed tracking loop poles, straight line v_r = 0.5 m/s"
    )
    data.summary["kinematic_line_poles"] = kinematic_error_model(kg, 0.5).eigenvalues


_MARGIN_KEYS = ("gain_margin", "phase_margin_deg", "delay_margin_s", "Ms", "Mt", "bandwidth_rad_s")


def _headline(data: ReportData, analysed: ESOGains) -> None:
    """The verdict, the ESO gains and the velocity-loop margins at the top of the report."""
    verdict = data.summary["tracking_loop"]["analysed ESO"]["verdict"]
    vel = data.summary["loops"]["velocity_acceleration"]
    data.summary.update(
        {
            "stable": verdict == "stable",
            "verdict": verdict,
            "eso": {
                "beta1": analysed.beta1,
                "beta2": analysed.beta2,
                "alpha": analysed.alpha,
                "delta": analysed.delta,
            },
            "margins": {ch: {k: d[k] for k in _MARGIN_KEYS} for ch, d in vel["channels"].items()},
        }
    )
    tl = data.summary["tracking_loop"]["analysed ESO"]
    data.context["headline"] = {
        "verdict": verdict,
        "abscissa": _fmt(tl["spectral_abscissa"]),
        "zeta": _fmt(tl["min_damping"], 3),
        "channels": [
            {
                "name": ch,
                "pm": _fmt(d["phase_margin_deg"], 3),
                "gm": _fmt(math.inf if d["gain_margin"] is None else d["gain_margin"]),
                "dm": _fmt(d["delay_margin_s"] * 1e3, 3),
                "ms": _fmt(d["Ms"], 3),
                "mt": _fmt(d["Mt"], 3),
                "wgc": _fmt(d["gain_crossover_rad_s"], 3),
            }
            for ch, d in vel["channels"].items()
        ],
    }


def build_report_data(
    config: Config | None = None,
    eso: str | ESOGains = "paper",
    quick: bool = False,
    simulate_square: bool = True,
) -> ReportData:
    """Run all studies of the report on one configuration.

    Parameters
    ----------
    config : Config, optional
        Configuration (default: the paper's parameters).
    eso : {"paper", "recommended", "config"} or ESOGains
        Observer gains analysed (see :func:`eso_choice`); the other of paper/recommended
        is shown beside them.
    quick : bool
        Coarser sweeps and a 120 s square-wave run (tests, CI).
    simulate_square : bool
        Run the nonlinear simulations (square wave, residual oscillation, noise).

    Returns
    -------
    ReportData
        The template context, the figures and the key numbers.
    """
    config = config or default_config()
    analysed = eso_choice(eso, config)
    cfg = dataclasses.replace(config, eso=analysed)
    rec = recommend_bandwidth(cfg, v_ref=0.5)
    other = rec.gains if analysed == ESOGains.paper() else ESOGains.paper()
    data = ReportData()
    data.context["config"] = config_to_dict(cfg)
    data.context["analysed"] = {
        "beta1": _fmt(analysed.beta1),
        "beta2": _fmt(analysed.beta2),
        "alpha": _fmt(analysed.alpha),
        "delta": _fmt(analysed.delta),
    }
    data.context["other"] = {"beta1": _fmt(other.beta1), "beta2": _fmt(other.beta2)}
    _tracking_section(data, cfg, analysed, other)
    _loop_section(data, cfg, analysed, other)
    _observer_section(data, cfg, analysed, other, quick, simulate_square, rec)
    _headline(data, analysed)
    return data


def _render(context: dict[str, Any]) -> str:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("dmeda_ctrl.analysis", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
    )
    return env.get_template("report.html.j2").render(**context)


def write_report(
    out_dir: str | os.PathLike[str],
    config: Config | None = None,
    eso: str | ESOGains = "paper",
    quick: bool = False,
    png: bool = False,
    simulate_square: bool = True,
    svg: bool = False,
    force: bool = False,
) -> ReportResult:
    """Write ``report.html`` (self-contained) and ``summary.json`` into the folder *out_dir*.

    Parameters
    ----------
    out_dir : path
        Output folder: new or empty, or earlier dmeda output (replaced only with *force*);
        written as a whole when the report is complete (:func:`dmeda_ctrl.io.output_directory`).
    config : Config, optional
        Configuration (default: the paper's parameters).
    eso : {"paper", "recommended", "config"} or ESOGains
        Observer gains analysed; the other of paper/recommended is shown beside them.
    quick : bool
        Coarser sweeps and a 120 s square-wave run (tests, CI).
    png : bool
        Also write each figure as a PNG file.
    svg : bool
        Also write each figure as an SVG file.
    simulate_square : bool
        Run the nonlinear square-wave simulations (the time-domain column).
    force : bool
        Replace *out_dir* if it holds earlier dmeda output.

    Returns
    -------
    ReportResult
        The files written (paths in *out_dir*), the summary and the wall time.

    Raises
    ------
    OutputPathError
        *out_dir* may not be written (checked before any work).

    See Also
    --------
    dmeda_ctrl.analysis.loops.loop_analysis : The loop margins the report shows.
    dmeda_ctrl.analysis.observer.analyse_observer : The observer analysis the report shows.

    Examples
    --------
    The quick report without the time-domain simulations (a few seconds):

    >>> import tempfile, pathlib
    >>> import dmeda_ctrl as dc
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     report = dc.write_report(pathlib.Path(folder) / "report", quick=True, simulate_square=False)
    ...     written = sorted(path.name for path in report.files)
    >>> written
    ['report.html', 'summary.json']
    >>> report.summary["stable"]
    True
    """
    t0 = time.perf_counter()
    final = check_output_directory(out_dir, force)
    with output_directory(out_dir, "dmeda report", force=force) as out:  # fails fast if unwritable
        config = config or default_config()
        data = build_report_data(config, eso, quick, simulate_square)
        dpi = 80 if quick else 110
        pngs = {name: fq.figure_png(fig, dpi=dpi) for name, fig in data.figures.items()}
        images = {
            name: "data:image/png;base64," + base64.b64encode(b).decode("ascii") for name, b in pngs.items()
        }
        ctx = dict(
            data.context,
            images=images,
            generated=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
            quick=quick,
        )
        html = _render(ctx)
        files = [atomic_write_text(out / "report.html", html)]
        files.append(atomic_write_text(out / "summary.json", dumps_json(data.summary, indent=1)))
        if png:
            for name, b in pngs.items():
                files.append(atomic_write_bytes(out / f"{name}.png", b))
        if svg:
            for name, fig in data.figures.items():
                files.append(atomic_write_bytes(out / f"{name}.svg", fq.figure_svg(fig)))
    files = [final / f.name for f in files]
    return ReportResult(
        html=files[0], files=tuple(files), summary=data.summary, seconds=time.perf_counter() - t0
    )
