"""What the HTML reports share: number formatting, the jinja2 rendering and the atomic writing.

:func:`write_html_report` is the one writer of ``dmeda report`` (the robot's
:mod:`.report` and any loop's :mod:`.loop_report`): it checks the output folder before any
work, runs the studies, embeds every figure as a base64 PNG in one HTML file rendered from
a template in ``templates/``, and writes ``summary.json`` beside it — all into a temporary
folder that replaces the output folder only when everything is written
(:func:`dmeda_ctrl.io.output_directory`).
"""

from __future__ import annotations

import base64
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jinja2
import numpy as np
from matplotlib.figure import Figure

from dmeda_ctrl.io import (
    atomic_write_bytes,
    atomic_write_text,
    check_output_directory,
    dumps_json,
    output_directory,
)

from . import frequency as fq

__all__ = ["ReportData", "ReportResult", "fmt", "small", "pole_text", "render", "write_html_report"]


@dataclass(frozen=True)
class ReportResult:
    """What a report writer wrote.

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


@dataclass
class ReportData:
    """What the studies of a report produce (the robot's :func:`~.report.build_report_data`).

    Attributes
    ----------
    context : dict
        Template context (formatted strings and rows).
    figures : dict of str to matplotlib.figure.Figure
        The report's figures by name.
    summary : dict
        The key numbers (``summary.json``): stability verdict, margins, observer study.
    """

    context: dict[str, Any] = field(default_factory=dict)
    figures: dict[str, Figure] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)


def fmt(x: Any, digits: int = 4) -> str:
    """A number for a report table: ``—`` for None/NaN, ``∞`` for infinity, *digits* significant.

    Parameters
    ----------
    x : object
        Number, complex, bool or anything printable.
    digits : int
        Significant digits.

    Returns
    -------
    str
        The cell's text (``yes``/``no`` for Booleans, ``a + bj`` for complex numbers).
    """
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


def small(x: float, floor: float = 1e-9) -> str:
    """An error that may be below any physical meaning (an exact solution reaches ~1e-30).

    Parameters
    ----------
    x : float
    floor : float
        Values below it print as ``< floor``.

    Returns
    -------
    str
        ``< floor`` below *floor* in magnitude, else the value to 3 significant digits.
    """
    return f"< {floor:g}" if abs(float(x)) < floor else fmt(x, 3)


def pole_text(poles: Any) -> str:
    """Poles as text, slowest first (real poles without an imaginary part).

    Parameters
    ----------
    poles : array_like of complex

    Returns
    -------
    str
        The poles separated by commas; a real pole without an imaginary part.
    """
    out = []
    poles = np.asarray(poles, dtype=complex)
    poles = poles[np.lexsort((poles.imag, -poles.real))]
    for p in poles:
        p = complex(p)
        out.append(fmt(p.real) if abs(p.imag) < 1e-9 else fmt(p))
    return ", ".join(out)


def render(template: str, context: Mapping[str, Any]) -> str:
    """Render ``templates/<template>`` (autoescaped, undefined names are errors).

    Parameters
    ----------
    template : str
        File name in ``dmeda_ctrl/analysis/templates``.
    context : mapping

    Returns
    -------
    str
        The rendered HTML.
    """
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("dmeda_ctrl.analysis", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
    )
    return env.get_template(template).render(**context)


def write_html_report(
    out_dir: str | os.PathLike[str],
    build: Callable[[], tuple[dict[str, Any], Mapping[str, Figure], dict[str, Any]]],
    template: str,
    *,
    quick: bool = False,
    png: bool = False,
    svg: bool = False,
    force: bool = False,
) -> ReportResult:
    """Write ``report.html`` (self-contained) and ``summary.json`` into the folder *out_dir*.

    Parameters
    ----------
    out_dir : path
        Output folder: new or empty, or earlier dmeda output (replaced only with *force*).
    build : callable
        ``build() -> (context, figures, summary)``: run after the folder is checked.
    template : str
        The template (:func:`render`); it gets *context* plus ``images`` (data URIs by
        figure name), ``generated`` and ``quick``.
    quick : bool
        Smaller PNGs (80 dpi instead of 110).
    png, svg : bool
        Also write each figure as a PNG / SVG file.
    force : bool
        Replace *out_dir* if it holds earlier dmeda output.

    Returns
    -------
    ReportResult
        Paths of ``report.html`` and every file written, the summary and the wall time [s].

    Raises
    ------
    OutputPathError
        *out_dir* may not be written (checked before any work).
    """
    t0 = time.perf_counter()
    final = check_output_directory(out_dir, force)
    with output_directory(out_dir, "dmeda report", force=force) as out:  # fails fast if unwritable
        context, figures, summary = build()
        dpi = 80 if quick else 110
        pngs = {name: fq.figure_png(fig, dpi=dpi) for name, fig in figures.items()}
        images = {
            name: "data:image/png;base64," + base64.b64encode(b).decode("ascii") for name, b in pngs.items()
        }
        ctx = dict(
            context,
            images=images,
            generated=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
            quick=quick,
        )
        html = render(template, ctx)
        files = [atomic_write_text(out / "report.html", html)]
        files.append(atomic_write_text(out / "summary.json", dumps_json(summary, indent=1)))
        if png:
            for name, b in pngs.items():
                files.append(atomic_write_bytes(out / f"{name}.png", b))
        if svg:
            for name, fig in figures.items():
                files.append(atomic_write_bytes(out / f"{name}.svg", fq.figure_svg(fig)))
    files = [final / f.name for f in files]
    return ReportResult(html=files[0], files=tuple(files), summary=summary, seconds=time.perf_counter() - t0)
