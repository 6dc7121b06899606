"""The output folder of a robustness study: runs CSV, summary, plots and one HTML page.

:func:`write_study` writes into a folder (the caller's :func:`dmeda_ctrl.io.output_directory`)::

    runs.csv          one row per run: varied parameters, every metric, divergence
    summary.json      statistics (mean, p50, p95, max), diverged runs, worst case, timing
    histograms.png    distribution of the main metrics over the runs
    scatter.png       the ranking metric against each varied parameter
    worst.png         the worst runs re-simulated: trajectories and position errors (the robot),
                      output against reference and the command (a ``--model`` loop)
    index.html        all of it on one self-contained page (images embedded)
"""

from __future__ import annotations

import base64
import csv
import io
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dmeda_ctrl.errors import DivergenceError
from dmeda_ctrl.io import atomic_path, atomic_write_bytes, atomic_write_text, dumps_json

from .model_sweep import ModelLoopSpec
from .robustness import LoopRecipe, LoopSpec, RobustnessResult

__all__ = ["write_study", "HISTOGRAM_METRICS"]

#: Metrics drawn as histograms (the robot's; a recipe names its own ``histogram_metrics``).
HISTOGRAM_METRICS = LoopSpec.histogram_metrics


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def _histograms(result: RobustnessResult, names: tuple[str, ...] = HISTOGRAM_METRICS) -> bytes:
    fig = _figure(9.0, 5.5)
    axes = fig.subplots(2, 2).ravel()
    ok = ~result.batch.diverged
    for ax, name in zip(axes, names):
        v = result.batch.metric(name)[ok]
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(40, max(5, v.size // 5)), color="#3b73b9")
            ax.axvline(float(np.percentile(v, 95)), color="#c98a00", ls="--", label="p95")
            ax.legend(fontsize=8)
        ax.set_title(name, fontsize=9)
    return _png(fig)


def _scatter(result: RobustnessResult, metric: str) -> bytes:
    names = list(result.distributions)
    cols = min(3, len(names))
    rows = -(-len(names) // cols)
    fig = _figure(3.3 * cols, 2.8 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    b = result.batch
    y = b.metric(metric)
    for ax, name in zip(axes, names):
        x = b.parameters[:, b.parameter_names.index(name)]
        ax.scatter(x[~b.diverged], y[~b.diverged], s=6, color="#3b73b9", label="runs")
        if b.diverged.any():
            top = np.nanmax(y) if np.isfinite(y).any() else 1.0
            ax.scatter(
                x[b.diverged],
                np.full(int(b.diverged.sum()), top),
                s=14,
                marker="x",
                color="#a31515",
                label="diverged",
            )
            ax.legend(fontsize=7)
        ax.set_xlabel(name)
        ax.set_ylabel(metric, fontsize=8)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    return _png(fig)


def _worst_runs(spec: LoopRecipe, result: RobustnessResult, metric: str, count: int) -> list[tuple[int, Any]]:
    """Re-simulate the *count* worst finite runs with full traces."""
    b = result.batch
    y = np.where(b.diverged | ~np.isfinite(b.metric(metric)), -np.inf, b.metric(metric))
    order = [int(i) for i in np.argsort(-y)[:count] if np.isfinite(y[i])]
    if isinstance(spec, ModelLoopSpec):  # a --model loop re-simulates its own runs
        return spec.worst_runs(b, order, result.meta["duration"], result.meta["dt"])
    if not isinstance(spec, LoopSpec):  # another recipe: no traces to draw
        return []
    out = []
    for i in order:
        try:  # the run as the study ran it (continuous, or the discrete controller at its period)
            res = spec.rerun(
                b.parameters[i],
                b.seeds[i],
                result.meta["duration"],
                result.meta["dt"],
                result.meta.get("initial_offset", 0.0),
            )
        except DivergenceError:
            continue
        out.append((i, res))
    return out


def _loop_worst_figure(runs: list[tuple[int, Any]], metric: str) -> bytes:
    """Output against reference and the command of the worst runs of a ``--model`` loop."""
    fig = _figure(10.0, 4.0)
    ax_y, ax_u = fig.subplots(1, 2)
    for k, (i, res) in enumerate(runs):
        if k == 0:
            ax_y.plot(res.t, res.inputs[:, 0], "k--", lw=1, label=res.meta["reference"])
        ax_y.plot(res.t, res.outputs[:, 0], lw=1, label=f"run {i}")
        ax_u.plot(res.t, res.command, lw=1, label=f"run {i}")
    first = runs[0][1].meta
    ax_y.set_xlabel("t [s]")
    ax_y.set_ylabel(first["output"])
    ax_y.legend(fontsize=7)
    ax_u.set_xlabel("t [s]")
    ax_u.set_ylabel(f"{first['control_input']} (command)")
    ax_u.set_title(f"worst runs by {metric}", fontsize=9)
    return _png(fig)


def _worst_figure(runs: list[tuple[int, Any]], metric: str) -> bytes:
    fig = _figure(10.0, 4.0)
    ax_xy, ax_e = fig.subplots(1, 2)
    for k, (i, res) in enumerate(runs):
        if k == 0:
            ax_xy.plot(res.refs[:, 0], res.refs[:, 1], "k--", lw=1, label="reference")
        ax_xy.plot(res.states[:, 0], res.states[:, 1], lw=1, label=f"run {i}")
        ax_e.plot(res.t, res.position_error, lw=1, label=f"run {i}")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.legend(fontsize=7)
    ax_e.set_xlabel("t [s]")
    ax_e.set_ylabel("position error [m]")
    ax_e.set_yscale("log")
    ax_e.set_title(f"worst runs by {metric}", fontsize=9)
    return _png(fig)


def _write_csv(path: Path, result: RobustnessResult) -> None:
    b = result.batch
    metric_names = tuple(b.metrics)
    varied = list(result.distributions)
    idx = [b.parameter_names.index(n) for n in varied]
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["run", *varied, *metric_names, "diverged", "diverged_at_s", "reason", "seed"])
        for i in range(len(b)):
            w.writerow(
                [i, *(repr(float(b.parameters[i, j])) for j in idx)]
                + [repr(float(b.metrics[m][i])) for m in metric_names]
                + [
                    int(b.diverged[i]),
                    repr(float(b.diverged_at[i])),
                    b.reasons[i] or "",
                    b.seeds[i] if b.seeds[i] is not None else "",
                ]
            )


def _render(context: dict[str, Any]) -> str:
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("dmeda_ctrl.analysis", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
    )
    return env.get_template("robustness.html.j2").render(**context)


def write_study(
    folder: str | Path,
    spec: LoopRecipe,
    result: RobustnessResult,
    metric: str | None = None,
    worst: int = 3,
) -> list[str]:
    """Write the study's files into *folder* (which must exist).

    Parameters
    ----------
    folder : path-like
        Output folder.
    spec : LoopRecipe
        The studied closed loop (to re-simulate the worst runs): the robot's
        :class:`~.robustness.LoopSpec` or a :class:`~.model_sweep.ModelLoopSpec`.
    result : RobustnessResult
        The study.
    metric : str, optional
        Ranking metric (scatter plot, worst runs; default: the recipe's ``default_metric``).
    worst : int
        Worst runs re-simulated and drawn.

    Returns
    -------
    list of str
        The files written.
    """
    out = Path(folder)
    metric = spec.default_metric if metric is None else metric
    summary = result.summary()
    _write_csv(out / "runs.csv", result)
    atomic_write_text(out / "summary.json", dumps_json(summary, indent=2) + "\n")
    images = {
        "histograms.png": _histograms(result, tuple(spec.histogram_metrics)),
        "scatter.png": _scatter(result, metric),
    }
    runs = _worst_runs(spec, result, metric, worst)
    if runs:
        draw = _worst_figure if isinstance(spec, LoopSpec) else _loop_worst_figure
        images["worst.png"] = draw(runs, metric)
    for name, data in images.items():
        atomic_write_bytes(out / name, data)
    embedded = {
        name: "data:image/png;base64," + base64.b64encode(data).decode("ascii")
        for name, data in images.items()
    }
    context = {
        "summary": summary,
        "metric": metric,
        "images": embedded,
        "worst_runs": [{"run": i, "value": float(result.batch.metric(metric)[i])} for i, _ in runs],
        "varied": list(result.distributions),
        "parameters": result.batch.parameters,
        "names": result.batch.parameter_names,
    }
    atomic_write_text(out / "index.html", _render(context))
    return ["runs.csv", "summary.json", *images, "index.html"]
