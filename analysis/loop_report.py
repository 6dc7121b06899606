"""The self-contained HTML frequency-domain report of any closed loop (``dmeda report --model``).

:func:`build_loop_report` runs every study on a resolved
:class:`~dmeda_ctrl.models.entry.ModelLoop` (a built-in such as ``cartpole``, a user's
``FILE.py:FUNC``, or the robot, whose report :mod:`.report` is this pipeline plus the
robot's own sections):

1. the model: states, inputs and parameters with units, their values at the operating
   point analysed (not the layouts' defaults; a control input's is the controller's command
   there) and bounds; the ADRC controller it was closed with;
2. the operating point and the linearisation there
   (:func:`~.model_loop.analyse_model_loop`, the numbers of ``dmeda analyse loop --model``):
   poles, damping, the stability verdict and its reason, loop-at-a-time margins per
   control input, Ms/Mt and bandwidths, with Bode, Nyquist, pole-map and S/T figures — of
   the loop's own reading of its cut and of further cuts or variants of the loop when the
   caller gives them (``cuts``: the robot's acceleration and torque coordinates, its
   full tracking loop);
3. the observer gain study of this loop (:func:`~.loop_observer.loop_observer_study`):
   the ω_o sweep and the recommendation rule applied, where the loop can be re-closed
   (else the reason);
4. nonlinear set-point-step and disturbance-step responses against the linear prediction
   (:func:`~.loop_response.loop_responses`; no set-point step for a loop without a
   reference input, such as the robot's, whose inputs are disturbances).

:func:`write_loop_report` renders ``templates/loop_report.html.j2`` into one HTML file
(figures as base64 PNG) with ``summary.json`` beside it (:func:`~.report_html.write_html_report`).
A report with additions (the robot's) renders a template that extends that one, its
blocks ``header``, ``loop_remarks``, ``observer`` and ``additions``.
An unstable loop is a result: the report's first line says so, the responses are marked
diverged (not simulated, nothing plotted), and the report is written as usual.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from dmeda_ctrl.layouts import Layout
from dmeda_ctrl.models.entry import ModelLoop

from . import frequency as fq
from .loop_observer import LoopObserverStudy, loop_observer_study
from .loop_response import (
    DIVERGENCE_FACTOR,
    ResponseComparison,
    check_amplitudes,
    loop_responses,
    reference_input,
)
from .model_loop import ModelLoopAnalysis, analyse_model_loop, operating_command
from .report_html import ReportResult, fmt, pole_text, small, write_html_report

__all__ = ["LoopReport", "build_loop_report", "write_loop_report", "first_line"]

#: Extra ω_o of the observer figure's curve in a full report (multiples of ω_c).
_FULL_SWEEP_FACTORS = tuple(float(f) for f in np.geomspace(0.7, 50.0, 24))
_STEP_PANEL = "estimation error after the window, unit disturbance step"
_NOISE_PANEL = "noise gains of the measured output"
_DAMP_PANEL = "linearised loop: smallest damping ratio"
_ABSC_PANEL = "linearised loop: largest real part of the poles [rad/s]"
_TINY = 1e-12


@dataclass(frozen=True)
class LoopReport:
    """Everything the loop report shows.

    Attributes
    ----------
    model : ModelLoop
        The loop.
    analysis : ModelLoopAnalysis
        Linearisation, poles, verdict, margins.
    observer : LoopObserverStudy
        The ω_o study (``available=False`` with a reason when the loop cannot be re-closed).
    responses : tuple of ResponseComparison
        Step and disturbance responses (empty with ``simulate=False``).
    context : dict
        The template's context.
    figures : dict of str to matplotlib.figure.Figure
        The figures by name.
    summary : dict
        ``summary.json``: every number.
    cuts : dict of str to ModelLoopAnalysis
        Every analysis shown by label, *analysis* first.
    """

    model: ModelLoop
    analysis: ModelLoopAnalysis
    observer: LoopObserverStudy
    responses: tuple[ResponseComparison, ...]
    context: dict[str, Any]
    figures: dict[str, Figure]
    summary: dict[str, Any]
    cuts: dict[str, ModelLoopAnalysis] = field(default_factory=dict)


def _bare_reason(reason: str) -> str:
    """The reason without its leading verdict (the report says the verdict once, in front)."""
    for prefix in ("unstable: ", "marginally stable: ", "stable: "):
        if reason.startswith(prefix):
            return reason[len(prefix) :]
    return reason


def first_line(name: str, analysis: ModelLoopAnalysis) -> str:
    """The report's first line: the verdict and its reason.

    Parameters
    ----------
    name : str
        The model.
    analysis : ModelLoopAnalysis

    Returns
    -------
    str
        ``"UNSTABLE closed loop (NAME): … — simulations marked diverged"``,
        ``"MARGINALLY STABLE closed loop (NAME): …"`` or ``"Stable closed loop (NAME): …"``.
    """
    verdict, reason = analysis.closed_loop.verdict, _bare_reason(analysis.reason)
    if verdict == "unstable":
        return f"UNSTABLE closed loop ({name}): {reason} — simulation sections marked diverged"
    if verdict == "marginal":
        return f"MARGINALLY STABLE closed loop ({name}): {reason}"
    return f"Stable closed loop ({name}): {reason}"


def _signal_rows(lay: Layout, values: Mapping[str, float]) -> list[dict[str, str]]:
    return [
        {
            "name": s.name,
            "unit": s.unit or "—",
            "value": fmt(values.get(s.name), 6),
            "bounds": "—"
            if s.minimum is None and s.maximum is None
            else f"[{fmt(s.minimum, 4) if s.minimum is not None else '−∞'}, "
            f"{fmt(s.maximum, 4) if s.maximum is not None else '∞'}]",
            "description": s.description,
        }
        for s in lay.signals
    ]


def _layout_dict(lay: Layout, values: Mapping[str, float]) -> list[dict[str, Any]]:
    return [
        {"name": s.name, "unit": s.unit, "description": s.description, "default": s.default,
         "minimum": s.minimum, "maximum": s.maximum, "operating_point": values.get(s.name)}
        for s in lay.signals
    ]  # fmt: skip


def _operating_values(ml: ModelLoop, a: ModelLoopAnalysis) -> dict[str, dict[str, float]]:
    """Per model table, the values the linearisation was taken at (not the layouts' defaults).

    The loop's states and inputs by name, a plant's control input the controller's command
    there (:func:`~.model_loop.operating_command`), the parameters analysed; a plant signal
    that is none of these has no value (``None``)."""
    inputs = dict(a.point["u"])
    if ml.model is not None:
        inputs.update(zip(ml.control_inputs, (float(v) for v in operating_command(ml))))
    return {"states": dict(a.point["x"]), "inputs": inputs, "parameters": dict(a.point["p"])}


def _model_section(ml: ModelLoop, a: ModelLoopAnalysis) -> tuple[dict[str, Any], dict[str, Any]]:
    """Tables of the plant (or the loop) at the operating point analysed and of the controller; their summary."""
    loop = ml.loop
    src = ml.model if ml.model is not None else loop
    parts = {"states": src.states, "inputs": src.inputs, "parameters": loop.parameters}
    values = _operating_values(ml, a)
    ctx: dict[str, Any] = {
        "description": getattr(ml.model, "description", "") or "",
        "tables": {k: _signal_rows(v, values[k]) for k, v in parts.items()},
        "loop_states": ", ".join(loop.states.labels()),
        "loop_inputs": ", ".join(loop.inputs.labels()),
        "of": "plant" if ml.model is not None else "closed loop",
        "control_inputs": ", ".join(ml.control_inputs) if ml.model is not None else "",
    }
    summary: dict[str, Any] = {k: _layout_dict(v, values[k]) for k, v in parts.items()}
    summary["loop_states"], summary["loop_inputs"] = list(loop.states.names), list(loop.inputs.names)
    eso = getattr(loop, "eso", None)
    ctrl = None
    if eso is not None and hasattr(loop, "gains"):
        ctrl = {
            "output": loop.output,
            "control_input": loop.control_input,
            "b0": loop.b0,
            "relative_degree": len(loop.gains),
            "controller_bandwidth_rad_s": loop.controller_bandwidth,
            "controller_gains": list(loop.gains),
            "observer_order": eso.order,
            "observer_bandwidth_rad_s": eso.bandwidth,
            "observer_gains": list(eso.beta),
        }
    ctx["controller"] = (
        None
        if ctrl is None
        else {
            k: (", ".join(fmt(x, 6) for x in v) if isinstance(v, list) else fmt(v, 6))
            for k, v in ctrl.items()
        }
    )
    summary["controller"] = ctrl
    return ctx, summary


def _point_context(a: ModelLoopAnalysis, ml: ModelLoop) -> dict[str, Any]:
    return {
        "rows": [
            {"part": part, "name": k, "value": fmt(v, 6)} for part, d in a.point.items() for k, v in d.items()
        ],
        "trimmed": a.trimmed,
        "residual": fmt(ml.residual, 3),
    }


def _channel_rows(cuts: Mapping[str, ModelLoopAnalysis]) -> list[dict[str, Any]]:
    rows = []
    for label, a in cuts.items():
        for c in a.channels:
            d = c.to_dict()
            rows.append(
                {
                    "loop": label,
                    "channel": c.channel,
                    "gm": fmt(c.gain_margin),
                    "gm_db": fmt(d["gain_margin_db"], 3),
                    "pm": fmt(d["phase_margin_deg"], 3),
                    "wgc": fmt(d["gain_crossover_rad_s"]),
                    "wpc": fmt(d["phase_crossover_rad_s"]),
                    "dm": fmt(d["delay_margin_s"]),
                    "ms": fmt(d["Ms"]),
                    "mt": fmt(d["Mt"]),
                    "wbs": fmt(d["sensitivity_bandwidth_rad_s"]),
                    "wbt": fmt(d["bandwidth_rad_s"]),
                    "rhp": d["open_loop_rhp_poles"],
                }
            )
    return rows


def _loop_context(cuts: Mapping[str, ModelLoopAnalysis]) -> dict[str, Any]:
    a = next(iter(cuts.values()))
    cl = a.closed_loop
    names = a.linear.state_names
    modes = [
        {
            "pole": fmt(complex(m["real"], m["imag"])) if abs(m["imag"]) > 1e-12 else fmt(m["real"]),
            "wn": fmt(m["natural_frequency_rad_s"]),
            "zeta": fmt(m["damping"], 3),
            "tau": fmt(m["time_constant_s"]),
        }
        for m in cl.modes()
    ]
    return {
        "verdict": cl.verdict,
        "reason": _bare_reason(a.reason),
        "poles": pole_text(cl.eigenvalues),
        "abscissa": fmt(cl.spectral_abscissa),
        "zeta": fmt(cl.min_damping, 3),
        "n_states": len(names),
        "modes": modes,
        "channels": _channel_rows(cuts),
        "labelled": any(cuts),
        "notes": list(dict.fromkeys(n for c in cuts.values() for n in c.notes)),
    }


def _loop_figures(cuts: Mapping[str, ModelLoopAnalysis], figures: dict[str, Figure]) -> None:
    a = next(iter(cuts.values()))
    poles = np.asarray(a.closed_loop.eigenvalues, dtype=complex)
    scale = max(1e-3, float(np.abs(poles).max(initial=1.0)))
    w = fq.default_grid(scale * 1e-4, scale * 1e2, 1500)
    named = {
        (f"{c.channel} ({label})" if label else c.channel): c
        for label, cut in cuts.items()
        for c in cut.channels
    }
    Ls = {f"L_{name}": c.L for name, c in named.items()}
    margins = {f"L_{name}": c.to_dict() for name, c in named.items()}
    figures["bode"] = fq.bode_figure(
        Ls, w, title="Loop transfer functions, cut at each control input", margins=margins
    )
    figures["nyquist"] = fq.nyquist_figure(
        Ls, fq.default_grid(scale * 1e-5, scale * 1e3, 4000), title="Nyquist (zoomed on −1)"
    )
    figures["sensitivity"] = fq.sensitivity_figure({name: (c.S, c.T) for name, c in named.items()}, w)
    figures["poles"] = fq.pole_map_figure(
        {"closed loop": poles}, title="Closed-loop poles at the operating point"
    )


def _obs_row(r: Any, tag: str = "") -> dict[str, Any]:
    return {
        "tag": tag,
        "w": fmt(r.bandwidth, 4),
        "beta": ", ".join(fmt(b, 4) for b in r.beta),
        "err": small(r.step_error, _TINY),
        "bw": fmt(r.disturbance_bandwidth_rad_s, 4),
        "h2": fmt(r.noise_gain_h2, 4),
        "ks": fmt(r.control_noise_peak, 4),
        "verdict": r.loop_verdict,
        "zeta": fmt(r.loop_min_damping, 3),
        "abscissa": fmt(r.loop_abscissa, 4),
        "rules": " ".join("✔" if ok else "✘" for ok in (r.rule_speed, r.rule_separation, r.rule_damping)),
        "ok": r.admissible,
    }


def _observer_figure(study: LoopObserverStudy) -> Figure:
    rows = study.sweep
    ws = np.array([r.bandwidth for r in rows])
    col = {k: np.array([getattr(r, k) for r in rows], dtype=float) for k in (
        "step_error", "noise_gain_h2", "control_noise_peak", "loop_min_damping", "loop_abscissa")}  # fmt: skip
    curves = {
        _STEP_PANEL: {"exact linear ESO error": np.maximum(col["step_error"], _TINY)},
        _NOISE_PANEL: {"→ disturbance estimate (H2)": col["noise_gain_h2"], "→ control input ‖KS‖∞": col["control_noise_peak"]},
        _DAMP_PANEL: {"linearised loop": col["loop_min_damping"]},
        _ABSC_PANEL: {"linearised loop": col["loop_abscissa"]},
    }  # fmt: skip
    marks = {}
    for label, r in (("this loop", study.current), ("recommended", study.recommended)):
        if r is not None:
            marks[f"{label}: ω_o = {r.bandwidth:.4g}"] = {
                "x": r.bandwidth,
                _STEP_PANEL: max(r.step_error, _TINY),
                _NOISE_PANEL: r.control_noise_peak,
                _DAMP_PANEL: r.loop_min_damping,
                _ABSC_PANEL: r.loop_abscissa,
            }
    fig = fq.sweep_figure(
        ws, curves, marks, linear_panels=(_DAMP_PANEL, _ABSC_PANEL), floor={_STEP_PANEL: _TINY},
        xlabel="ESO bandwidth ω_o [rad/s]", title="Observer gain study of this loop (β_i = C(n,i) ω_o^i)",
    )  # fmt: skip
    ax = fig.axes[0]
    ax.axhline(study.criteria.error_fraction, color="r", lw=0.8, ls="--")
    fig.axes[2].axhline(study.criteria.min_damping, color="r", lw=0.8, ls=":")
    return fig


def _observer_context(study: LoopObserverStudy, figures: dict[str, Figure]) -> dict[str, Any]:
    if not study.available:
        return {"available": False, "reason": study.reason}
    rec, cur = study.recommended, study.current
    rows = [
        _obs_row(r, "this loop" if cur is not None and r.bandwidth == cur.bandwidth else "")
        for r in study.candidates
    ]
    figures["observer_sweep"] = _observer_figure(study)
    c = study.criteria
    return {
        "available": True,
        "wc": fmt(study.controller_bandwidth, 4),
        "window": fmt(study.window_s, 4),
        "criteria": {"error": fmt(c.error_fraction), "window": fmt(c.window_factor), "sep": fmt(c.separation),
                     "zeta": fmt(c.min_damping)},
        "current": _obs_row(cur, "this loop") if cur else None,
        "recommended": _obs_row(rec, "recommended") if rec else None,
        "reasons": list(study.reasons),
        "rows": rows,
    }  # fmt: skip


def _response_figure(r: ResponseComparison) -> Figure:
    n = len(r.output_names)
    fig = Figure(figsize=(8.0, 1.9 * n + 0.6), dpi=100, layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for k, (name, ax) in enumerate(zip(r.output_names, axes)):
        ax.plot(r.t, r.nonlinear[:, k], label="nonlinear (RK4)")
        ax.plot(r.t, r.linear[:, k], "--", label="linear prediction")
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(r.title)
    return fig


def _response_context(rs: tuple[ResponseComparison, ...], figures: dict[str, Figure]) -> list[dict[str, Any]]:
    out = []
    for k, r in enumerate(rs):
        item: dict[str, Any] = {
            "title": r.title,
            "status": r.status,
            "reason": r.reason,
            "figure": None,
            "rows": [],
        }
        if not r.diverged:
            key = f"response_{k}"
            figures[key] = _response_figure(r)
            item["figure"] = key
            item["rows"] = [
                {"name": n, "diff": fmt(r.max_difference[n], 3), "peak": fmt(r.peak_deviation[n], 4),
                 "rel": fmt(r.max_difference[n] / r.peak_deviation[n], 3) if r.peak_deviation[n] > 0 else "—"}
                for n in r.output_names
            ]  # fmt: skip
        out.append(item)
    return out


def build_loop_report(
    ml: ModelLoop,
    *,
    quick: bool = False,
    simulate: bool = True,
    step: float = 0.1,
    disturbance: float | None = None,
    cuts: Mapping[str, ModelLoopAnalysis] | None = None,
) -> LoopReport:
    """Run every study of the loop report on *ml*.

    Parameters
    ----------
    ml : ModelLoop
        A resolved model (:func:`~dmeda_ctrl.models.entry.resolve_model`), the robot's included.
    quick : bool
        The observer figure on the rule's candidates only, at most 4 000 samples per response.
    simulate : bool
        Run the nonlinear responses.
    step, disturbance : float
        Heights of the reference step and of the disturbance steps
        (:func:`~.loop_response.loop_responses`).
    cuts : mapping of str to ModelLoopAnalysis, optional
        The analyses shown, by label (non-empty labels name them in the tables and figures):
        the first is the report's analysis of *ml* — its verdict, poles, operating point and
        linearisation are the report's — the others (other cuts of the loop, variants of it)
        are tabulated and drawn beside it and kept in ``summary["cuts"]``. Default
        ``{"": analyse_model_loop(ml)}``.

    Returns
    -------
    LoopReport
        The analysis, observer study, responses, figures and summary of the report (no
        file is written: :func:`write_loop_report` writes them).

    Raises
    ------
    AnalysisError
        A model without a loop, or a loop that cannot be cut.
    """
    cuts = dict(cuts) if cuts else {"": analyse_model_loop(ml)}
    a = next(iter(cuts.values()))
    figures: dict[str, Figure] = {}
    model_ctx, model_summary = _model_section(ml, a)
    wc = getattr(ml.loop, "controller_bandwidth", None)
    extra = () if quick or wc is None else tuple(f * float(wc) for f in _FULL_SWEEP_FACTORS)
    study = loop_observer_study(ml, sweep=extra)
    responses = (
        loop_responses(ml, a.linear, a.closed_loop.verdict, step=step, disturbance=disturbance, quick=quick, reason=a.reason)
        if simulate
        else ()
    )  # fmt: skip
    _loop_figures(cuts, figures)
    line = first_line(ml.name, a)
    context = {
        "first_line": line,
        "name": ml.name,
        "model": model_ctx,
        "point": _point_context(a, ml),
        "loop": _loop_context(cuts),
        "observer": _observer_context(study, figures),
        "responses": _response_context(responses, figures),
        "simulated": simulate,
        "step_input": getattr(reference_input(ml.loop), "name", ""),
        "divergence_factor": f"{DIVERGENCE_FACTOR:g}",
    }
    summary = {
        "first_line": line,
        **a.to_dict(),
        "residual": ml.residual,
        "model_summary": model_summary,
        "observer": study.to_dict(),
        "responses": [r.to_dict() for r in responses],
        "quick": quick,
    }
    if len(cuts) > 1:
        summary["cuts"] = {label: c.to_dict() for label, c in list(cuts.items())[1:]}
    return LoopReport(ml, a, study, responses, context, figures, summary, cuts)


def write_loop_report(
    out_dir: str | os.PathLike[str],
    ml: ModelLoop,
    *,
    quick: bool = False,
    simulate: bool = True,
    step: float = 0.1,
    disturbance: float | None = None,
    png: bool = False,
    svg: bool = False,
    force: bool = False,
) -> ReportResult:
    """Write the loop report (``report.html``, ``summary.json``) into the folder *out_dir*.

    Parameters
    ----------
    out_dir : path
        Output folder: new or empty, or earlier dmeda output (replaced only with *force*).
    ml : ModelLoop
        The loop (for the robot's report with its additions see :func:`~.report.write_report`).
    quick, simulate, step, disturbance
        As :func:`build_loop_report`.
    png, svg : bool
        Also write each figure as a PNG / SVG file.
    force : bool
        Replace *out_dir* if it holds earlier dmeda output.

    Returns
    -------
    ReportResult
        Exit-status neutral: an unstable loop is a result (``summary["stable"]`` is False).

    Raises
    ------
    OutputPathError
        *out_dir* may not be written (checked before any work).
    AnalysisError
        A zero or non-finite *step* or *disturbance* (checked before any work).
    """

    check_amplitudes(step, disturbance)  # before any work

    def build() -> tuple[dict[str, Any], dict[str, Figure], dict[str, Any]]:
        rep = build_loop_report(ml, quick=quick, simulate=simulate, step=step, disturbance=disturbance)
        return rep.context, rep.figures, rep.summary

    return write_html_report(
        out_dir, build, "loop_report.html.j2", quick=quick, png=png, svg=svg, force=force
    )
