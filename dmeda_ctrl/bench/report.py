"""Writers of the ``dmeda bench`` folder: CSV tables and raw runs, summary.md, index.html.

Layout::

    OUT/summary.md              every table (ours beside the paper's) and the verdict notes
    OUT/index.html              the same, self-contained (PNG figures embedded as base64)
    OUT/fig7_convergence.png …  figures named after the paper's
    OUT/tables/<table>.csv      one CSV per table (``*_timing.csv``: machine-dependent)
    OUT/raw/<experiment>_runs.csv   one row per simulation / optimiser / planner run
    OUT/results.json            settings, wall times, notes (machine-dependent)
"""

from __future__ import annotations

import base64
import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import jinja2

from dmeda_ctrl.io import atomic_write_text, dumps_json

from .results import ExperimentResult, Table, fmt

__all__ = ["write_report", "csv_text", "markdown_table"]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


def csv_text(rows: list[dict[str, Any]], columns: list[str] | None = None) -> str:
    """Rows as CSV text (exact float reprs, so equal numbers give equal files).

    Parameters
    ----------
    rows : list of dict
        The rows.
    columns : list of str, optional
        Column order (default: the union of the rows' keys in first-seen order).

    Returns
    -------
    str
        CSV with a header line; ``None``/NaN cells are empty, lists and dicts JSON.
    """
    if columns is None:
        columns = Table("", "", rows).columns
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def _display(v: Any) -> str:
    return fmt(v) if not isinstance(v, str) else v


def markdown_table(t: Table) -> str:
    """GitHub-flavoured Markdown table of *t*.

    Parameters
    ----------
    t : Table
        The table.

    Returns
    -------
    str
        Header, separator and one line per row, ``|``-delimited.
    """
    cols = t.columns
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for r in t.rows:
        lines.append("| " + " | ".join(_display(r.get(c)).replace("|", "\\|") for c in cols) + " |")
    return "\n".join(lines)


def _settings_text(settings: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in settings.items())


def _markdown(results: list[ExperimentResult], settings: dict[str, Any], seconds: float) -> str:
    out = [
        "# dmeda bench — reproduction of the paper's §4",
        "",
        f"Settings: `{_settings_text(settings)}`; total wall time {seconds:.1f} s on {os.cpu_count()} CPU(s) "
        "(shared machine: timings are noisy).",
        "",
        "Columns named `paper…` (and the `paper` column of Table 2) hold the paper's numbers; A* is the "
        "planning anchor, scipy DE and CMA-ES the optimisation anchors. Notes state plainly which claims "
        "we do not reproduce.",
        "",
    ]
    for r in results:
        out += [f"## {r.title}", "", f"Run time {r.seconds:.1f} s.", ""]
        out += [f"- {n}" for n in r.notes]
        if r.notes:
            out.append("")
        for t in r.tables:
            out += [f"### {t.title}", ""]
            if t.note:
                out += [t.note, ""]
            out += [markdown_table(t) if t.rows else "_(no rows)_", "", f"CSV: `tables/{t.name}.csv`", ""]
        for f in r.figures:
            out += [f"![{f}]({f})", ""]
    return "\n".join(out) + "\n"


def _html(results: list[ExperimentResult], settings: dict[str, Any], seconds: float, folder: Path) -> str:
    template_dir = Path(__file__).with_name("templates")
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(template_dir)), autoescape=True)
    view = []
    for r in results:
        tables = []
        for t in r.tables:
            cols = t.columns
            cells = [[(c, _display(row.get(c)), isinstance(row.get(c), str)) for c in cols] for row in t.rows]
            tables.append({"name": t.name, "title": t.title, "note": t.note, "columns": cols, "cells": cells})
        images = []
        for f in r.figures:
            p = folder / f
            if p.is_file():
                images.append({"name": f, "data": base64.b64encode(p.read_bytes()).decode("ascii")})
        view.append(
            {
                "name": r.name,
                "title": r.title,
                "seconds": r.seconds,
                "notes": r.notes,
                "tables": tables,
                "images": images,
            }
        )
    return env.get_template("index.html.j2").render(
        results=view, settings_text=_settings_text(settings), seconds=seconds, cpu=os.cpu_count()
    )


def write_report(
    folder: Path, results: list[ExperimentResult], settings: dict[str, Any], seconds: float
) -> None:
    """Write every CSV, summary.md, index.html and results.json into *folder*.

    Parameters
    ----------
    folder : Path
        The output folder (exists; ``tables/`` and ``raw/`` are created in it).
    results : list of ExperimentResult
        The experiments, in report order.
    settings : dict
        The call's settings (shown in the reports, saved in ``results.json``).
    seconds : float
        Total wall time.
    """
    (folder / "tables").mkdir(exist_ok=True)
    (folder / "raw").mkdir(exist_ok=True)
    for r in results:
        for t in r.tables:
            atomic_write_text(folder / "tables" / f"{t.name}.csv", csv_text(t.rows))
        if r.raw:
            atomic_write_text(folder / "raw" / f"{r.name}_runs.csv", csv_text(r.raw))
    atomic_write_text(folder / "summary.md", _markdown(results, settings, seconds))
    atomic_write_text(folder / "index.html", _html(results, settings, seconds, folder))
    meta = {
        "settings": settings,
        "seconds": seconds,
        "cpu_count": os.cpu_count(),
        "experiments": {
            r.name: {
                "title": r.title,
                "seconds": r.seconds,
                "notes": r.notes,
                "figures": r.figures,
                "tables": [t.name for t in r.tables],
                "data": r.data,
            }
            for r in results
        },
    }
    atomic_write_text(folder / "results.json", dumps_json(meta, indent=2) + "\n")
