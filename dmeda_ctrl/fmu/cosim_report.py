"""Plots and the HTML summary of a system run (``dmeda fmu cosim --system … --plot/--out``).

:func:`signal_units` reads the unit of every FMU variable from the model descriptions;
:func:`result_figure` draws the recorded signals over time, one axis per unit (unitless
signals on an axis of their own); :func:`write_plot` writes it as PNG or SVG (matplotlib's
Agg canvas, atomically); :func:`write_summary` writes an output folder's files::

    index.html     system, blocks, step and duration, recorded signals with final/min/max,
                   the figure embedded
    result.csv     every recorded sample (exact: every float reads back bit for bit)
    signals.png    the figure
    summary.json   the run's summary (SystemResult.to_dict) and the units
"""

from __future__ import annotations

import base64
import io
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dmeda_ctrl.io import atomic_write_bytes, atomic_write_text, dumps_json
from dmeda_ctrl.models.plots import save_figure

from .blocks import FMUBlock
from .results import SystemResult, require_finite_columns, suffix_format, write_columns

__all__ = [
    "PLOT_FORMATS",
    "plot_format",
    "signal_units",
    "result_figure",
    "write_plot",
    "write_summary",
]

#: Figure formats by suffix.
PLOT_FORMATS = {".png": "png", ".svg": "svg"}

_NO_UNIT = ""


def plot_format(path: str | os.PathLike[str], option: str = "--plot") -> str:
    """The figure format a file's suffix chooses (``png`` or ``svg``).

    Parameters
    ----------
    path : path
        The figure file.
    option : str
        The option that named it, for the message.

    Returns
    -------
    str
        ``"png"`` or ``"svg"`` (the matplotlib format of *path*'s suffix, any case).

    Raises
    ------
    FMUInputError
        Any other suffix (the message names the valid ones).
    """
    return suffix_format(path, PLOT_FORMATS, "figure", option)


def _unit(v: Any) -> str:
    unit = getattr(v, "unit", None)
    declared = getattr(v, "declaredType", None)
    if not unit and declared is not None:
        unit = getattr(declared, "unit", None)
    return str(unit) if unit else _NO_UNIT


def signal_units(blocks: Iterable[Any], connections: Iterable[Any] = ()) -> dict[str, str]:
    """The unit of every variable of the FMU blocks, as their model descriptions declare it.

    A native or signal block declares no units: its output takes the unit of the FMU
    inputs it is connected to, when they declare one and the same.

    Parameters
    ----------
    blocks : iterable of Block
        A system's blocks.
    connections : iterable of Connection
        The system's connections (``source``, ``target``: ``instance.variable``).

    Returns
    -------
    dict
        ``"instance.variable"`` -> unit (``""``: none known; an FMU variable's own ``unit``,
        else its declared type's).
    """
    out: dict[str, str] = {}
    for b in blocks:
        if isinstance(b, FMUBlock):
            for v in b.handle.model_description.modelVariables:
                out[f"{b.name}.{v.name}"] = _unit(v)
    fed: dict[str, set[str]] = {}
    for c in connections:
        source, target = (str(x).split("[", 1)[0] for x in (c.source, c.target))
        if source not in out:
            fed.setdefault(source, set()).add(out.get(target, _NO_UNIT))
    for source, units in fed.items():
        if len(units) == 1 and _NO_UNIT not in units:
            out[source] = units.pop()
    return out


def _numeric_columns(result: SystemResult) -> dict[str, np.ndarray]:
    cols = result.columns()
    return {k: v for k, v in cols.items() if k != "time" and np.asarray(v).dtype.kind in "fiub"}


def _unit_of(column: str, units: Mapping[str, str]) -> str:
    return units.get(column.split("[", 1)[0], _NO_UNIT)  # y[2] has the unit of y


def _groups(columns: Iterable[str], units: Mapping[str, str]) -> dict[str, list[str]]:
    groups: dict[str, list[str]] = {}
    for name in columns:
        groups.setdefault(_unit_of(name, units), []).append(name)
    return groups


def result_figure(result: SystemResult, units: Mapping[str, str], title: str = "") -> Figure:
    """The recorded signals over time, one axis per unit (unitless signals on their own axis).

    Parameters
    ----------
    result : SystemResult
        A finished run.
    units : mapping
        ``"instance.variable"`` -> unit (:func:`signal_units`).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        On an Agg canvas (no pyplot, no display).

    Raises
    ------
    DivergenceError
        A NaN or infinity in a recorded signal (no figure of a diverged run).
    """
    cols = _numeric_columns(result)
    require_finite_columns({"time": result.time, **cols})
    groups = _groups(cols, units) or {_NO_UNIT: []}
    fig = Figure(figsize=(8.0, 1.2 + 2.0 * len(groups)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (unit, names) in zip(axes, groups.items()):
        for name in names:
            ax.plot(result.time, np.asarray(cols[name], dtype=float), lw=1.0, label=name)
        ax.set_ylabel(f"[{unit}]" if unit else "(no unit)")
        ax.grid(True, alpha=0.3)
        if names:
            ax.legend(fontsize=7, loc="best", ncol=1 + (len(names) - 1) // 8)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _png_bytes(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def write_plot(
    path: str | os.PathLike[str], result: SystemResult, units: Mapping[str, str], title: str = ""
) -> None:
    """Write :func:`result_figure` atomically as PNG or SVG, by the suffix (:func:`~dmeda_ctrl.models.plots.save_figure`).

    Parameters
    ----------
    path : path
        ``.png`` or ``.svg`` file.
    result : SystemResult
        A finished run.
    units : mapping
        ``"instance.variable"`` -> unit.
    title : str
        Figure title.
    """
    plot_format(path)
    save_figure(result_figure(result, units, title), path, dpi=110)


def _signal_rows(cols: Mapping[str, np.ndarray], units: Mapping[str, str]) -> list[dict[str, str]]:
    rows = []
    for name, v in cols.items():
        a = np.asarray(v)
        if a.size == 0:
            continue
        rows.append(
            {
                "name": name,
                "unit": _unit_of(name, units),
                "final": f"{a[-1]:.6g}" if a.dtype.kind == "f" else str(a[-1].item()),
                "min": f"{a.min():.6g}" if a.dtype.kind == "f" else str(a.min().item()),
                "max": f"{a.max():.6g}" if a.dtype.kind == "f" else str(a.max().item()),
            }
        )
    return rows


def _render(context: dict[str, Any]) -> str:
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("dmeda_ctrl.fmu", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
    )
    return env.get_template("cosim.html.j2").render(**context)


def write_summary(
    folder: str | os.PathLike[str], result: SystemResult, units: Mapping[str, str], system: str
) -> list[str]:
    """Write the run's summary files into *folder* (which must exist; see the module docstring).

    Parameters
    ----------
    folder : path
        The output folder (the caller's :func:`dmeda_ctrl.io.output_directory`).
    result : SystemResult
        A finished run.
    units : mapping
        ``"instance.variable"`` -> unit.
    system : str
        The system file (shown).

    Returns
    -------
    list of str
        The files written.
    """
    out = Path(folder)
    cols = _numeric_columns(result)
    write_columns(out / "result.csv", result.columns())  # refuses a non-finite value first
    png = _png_bytes(result_figure(result, units, Path(system).name))
    atomic_write_bytes(out / "signals.png", png)
    summary = {"system": system, **result.to_dict(), "units": {k: _unit_of(k, units) for k in cols}}
    atomic_write_text(out / "summary.json", dumps_json(summary, indent=2) + "\n")
    m = result.meta
    run = {
        "steps": m.get("steps"),
        "step": m.get("step"),
        "t_start": float(result.time[0]),
        "t_end": float(result.time[-1]),
        "samples": int(result.time.size),
        "order": m.get("order"),
        "coupling": m.get("coupling"),
        "loop": m.get("loop"),
        "loop_seconds": m.get("loop_seconds") or 0.0,
    }
    blocks = [
        {"name": name, "kind": b.get("kind", ""), "path": b.get("fmu")}
        for name, b in m.get("blocks", {}).items()
    ]
    context = {
        "system": system,
        "run": run,
        "stopped": result.stopped,
        "blocks": blocks,
        "signals": _signal_rows(cols, units),
        "result_file": "result.csv",
        "figure": "data:image/png;base64," + base64.b64encode(png).decode("ascii") if cols else None,
    }
    atomic_write_text(out / "index.html", _render(context))
    return ["result.csv", "signals.png", "summary.json", "index.html"]
