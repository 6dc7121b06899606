"""The self-contained HTML analysis report (``dmeda report``) and the demo's analysis stage.

The robot's report is the report of every loop (:func:`~.loop_report.build_loop_report`)
run on the robot's loop (:func:`~dmeda_ctrl.models.entry.robot_model_loop`: the velocity
loops about the straight line, pose frozen) — the model summary, the operating point, the
poles, the margins per loop with Bode/Nyquist/pole-map/S-T figures, the nonlinear
disturbance responses against the linear prediction, ``summary.json`` — its analysis being
the robot's reading of the cut (:func:`~.loops.robot_loop_analysis`: the control
accelerations) with the torque cut and the full tracking loop shown beside it.  The
robot's sections are additions to it (:func:`build_report_data`): the headline (the
tracking loop's verdict, the velocity-loop margins), why the paper's ESO gains estimate
slowly, the kinematic loop, the full tracking loop with the paper's and the recommended
ESO and its frozen circle, the robot's observer gain study (linear sweep, nonlinear
square-wave simulations, the recommendation rule) in place of the common one (which needs
a model closed by ADRC here), and the configuration.  :func:`write_report` renders it with
``templates/report.html.j2`` (an extension of the common ``loop_report.html.j2``) into one
HTML file whose plots are embedded as base64 PNG, written atomically.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from dmeda_ctrl.config import RECOMMENDED_ESO_BANDWIDTH, Config, ESOGains, config_to_dict, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import ModelLoop, robot_model_loop

from . import frequency as fq
from .error_models import kinematic_error_model, straight_line_kinematic_poles, tracking_error_model
from .loop_report import build_loop_report
from .loop_response import check_amplitudes
from .loops import LoopAnalysis, loop_analysis, robot_loop_analysis
from .observer import (
    recommend_bandwidth,
)
from .report_html import ReportData, ReportResult, write_html_report
from .report_html import fmt as _fmt
from .report_html import pole_text as _pole_text
from .report_observer import observer_section
from .stability_analysis import stability

__all__ = [
    "ReportData",
    "ReportResult",
    "build_report_data",
    "write_report",
    "eso_choice",
    "robot_cuts",
    "CUT_LABELS",
]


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


#: The cuts of the robot's loop the report shows (labels of the tables and figures).
CUT_LABELS = {
    "velocity_acceleration": "velocity, acceleration cut",
    "velocity_torque": "velocity, torque cut",
    "tracking_acceleration": "full loop, acceleration cut",
}


def robot_cuts(ml: ModelLoop) -> dict[str, LoopAnalysis]:
    """The robot's readings of the cut of its loop *ml* and its full tracking loop.

    Parameters
    ----------
    ml : ModelLoop
        The robot's velocity loops (:func:`~dmeda_ctrl.models.entry.robot_model_loop`).

    Returns
    -------
    dict of str to LoopAnalysis
        ``velocity_acceleration`` (the report's analysis), ``velocity_torque`` and
        ``tracking_acceleration`` (the kinematic loop closed, same gains).
    """
    loop = ml.loop
    return {
        "velocity_acceleration": robot_loop_analysis(ml, "acceleration"),
        "velocity_torque": robot_loop_analysis(ml, "torque"),
        "tracking_acceleration": loop_analysis(
            ml.config,
            v_ref=loop.v_ref,
            omega_ref=loop.omega_ref,
            heading=loop.heading,
            eso=loop.eso,
            outer_loop=True,
        ),
    }


def _loop_section(data: ReportData, cuts: dict[str, LoopAnalysis]) -> None:
    """The robot's numbers of the cuts (``summary["loops"]``) and the friction note."""
    data.context["loop_notes"] = list(cuts["velocity_acceleration"].notes)
    data.summary["loops"] = {key: res.to_dict() for key, res in cuts.items()}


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


#: Height of the robot report's wheel-torque disturbance steps [N·m].
_ROBOT_DISTURBANCE = 0.1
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
    disturbance: float | None = None,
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
        Coarser sweeps and a 120 s square-wave run (a quick look, not the full resolution).
    simulate_square : bool
        Run the nonlinear simulations (the common disturbance responses; square wave,
        residual oscillation, noise).
    disturbance : float, optional
        Height of the wheel-torque disturbance steps of the common responses [N·m]
        (default 0.1: the robot's loop has no set-point input whose effort would set it).

    Returns
    -------
    ReportData
        The template context, the figures and the key numbers: those of the common loop
        report (:func:`~.loop_report.build_loop_report`) with the robot's added (the robot's
        ``stable``, ``verdict`` and ``observer`` in place of the common ones).
    """
    config = config or default_config()
    analysed = eso_choice(eso, config)
    cfg = dataclasses.replace(config, eso=analysed)
    rec = recommend_bandwidth(cfg, v_ref=0.5)
    other = rec.gains if analysed == ESOGains.paper() else ESOGains.paper()
    ml = robot_model_loop(cfg, eso=analysed)
    cuts = robot_cuts(ml)
    common = build_loop_report(
        ml,
        quick=quick,
        simulate=simulate_square,
        disturbance=_ROBOT_DISTURBANCE if disturbance is None else disturbance,
        cuts={CUT_LABELS[k]: res.common for k, res in cuts.items() if res.common is not None},
    )
    data = ReportData(dict(common.context), dict(common.figures), dict(common.summary))
    data.context["config"] = config_to_dict(cfg)
    data.context["analysed"] = {
        "beta1": _fmt(analysed.beta1),
        "beta2": _fmt(analysed.beta2),
        "alpha": _fmt(analysed.alpha),
        "delta": _fmt(analysed.delta),
    }
    data.context["other"] = {"beta1": _fmt(other.beta1), "beta2": _fmt(other.beta2)}
    _tracking_section(data, cfg, analysed, other)
    _loop_section(data, cuts)
    observer_section(data, cfg, analysed, other, quick, simulate_square, rec)
    _headline(data, analysed)
    return data


def write_report(
    out_dir: str | os.PathLike[str],
    config: Config | None = None,
    eso: str | ESOGains = "paper",
    quick: bool = False,
    png: bool = False,
    simulate_square: bool = True,
    svg: bool = False,
    force: bool = False,
    disturbance: float | None = None,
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
        Coarser sweeps and a 120 s square-wave run (a quick look, not the full resolution).
    png : bool
        Also write each figure as a PNG file.
    svg : bool
        Also write each figure as an SVG file.
    simulate_square : bool
        Run the nonlinear square-wave simulations (the time-domain column).
    force : bool
        Replace *out_dir* if it holds earlier dmeda output.
    disturbance : float, optional
        Height of the wheel-torque disturbance steps [N·m] (default 0.1).

    Returns
    -------
    ReportResult
        The files written (paths in *out_dir*), the summary and the wall time.

    Raises
    ------
    OutputPathError
        *out_dir* may not be written (checked before any work).
    AnalysisError
        A zero or non-finite *disturbance* (checked before any work).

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
    config = config or default_config()
    check_amplitudes(_ROBOT_DISTURBANCE, disturbance)  # before any work

    def build() -> tuple[dict[str, Any], dict[str, Figure], dict[str, Any]]:
        data = build_report_data(config, eso, quick, simulate_square, disturbance)
        return data.context, data.figures, data.summary

    return write_html_report(out_dir, build, "report.html.j2", quick=quick, png=png, svg=svg, force=force)
