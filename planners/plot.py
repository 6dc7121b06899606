"""Figures of maps and paths (matplotlib, Agg-safe: builds a Figure without pyplot state)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dmeda_ctrl.io import atomic_path

from .grid import GridMap

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_paths", "save_figure"]


def _cells(path: Any) -> list:
    cells = getattr(path, "path", path)
    return [tuple(c) for c in cells]


def plot_paths(
    grid: GridMap,
    paths: Mapping[str, Any] | None = None,
    start: Sequence[int] | None = None,
    goal: Sequence[int] | None = None,
    title: str | None = None,
    smoothed: bool = False,
) -> Figure:
    """Map with paths drawn on top.

    Parameters
    ----------
    grid : GridMap
        2-D map (drawn as image, row 0 at the top like the map files) or 3-D map (drawn as
        the fraction of blocked layers per column, paths projected onto x–y and coloured
        by the label; z is written at the path's ends).
    paths : mapping label -> PlanResult or cell list
        Paths to draw.
    start, goal : cells, optional
        Marked with a circle and a star.
    title : str, optional
        Axes title.
    smoothed : bool
        Also draw each result's shortcut waypoints (dashed).

    Returns
    -------
    matplotlib.figure.Figure
        A figure not attached to pyplot (no global state; save it with
        :func:`save_figure`).
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 6.0), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    if grid.ndim == 2:
        ax.imshow(grid.blocked, cmap="Greys", origin="upper", interpolation="nearest", vmin=0, vmax=1)
    else:
        image = ax.imshow(
            grid.blocked.mean(axis=0), cmap="Greys", origin="upper", interpolation="nearest", vmin=0, vmax=1
        )
        fig.colorbar(image, ax=ax, label="blocked fraction over z", shrink=0.8)
    colours = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:cyan"]
    for k, (label, item) in enumerate((paths or {}).items()):
        cells = _cells(item)
        if not cells:
            continue
        arr = np.asarray(cells, dtype=float)
        length = getattr(item, "length", None)
        text = f"{label} (L={length:.2f})" if isinstance(length, float) else label
        colour = colours[k % len(colours)]
        ax.plot(arr[:, 0], arr[:, 1], "-", color=colour, lw=1.6, label=text)
        if smoothed and getattr(item, "smoothed_path", None):
            sp = np.asarray(item.smoothed_path, dtype=float)
            ax.plot(sp[:, 0], sp[:, 1], "--", color=colour, lw=1.0, alpha=0.8)
    if start is not None:
        ax.plot(start[0], start[1], "o", color="tab:green", ms=9, mec="k", label="start")
    if goal is not None:
        ax.plot(goal[0], goal[1], "*", color="gold", ms=14, mec="k", label="goal")
    ax.set_xlabel("x (column)")
    ax.set_ylabel("y (row)")
    ax.set_title(title or grid.name)
    if paths or start is not None:
        ax.legend(loc="best", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Save a Figure atomically (format from the suffix).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Matplotlib figure.
    path : str | os.PathLike[str]
        PNG/SVG/PDF file.

    Returns
    -------
    Path
        *path*, written atomically (complete or not at all).
    """
    p = Path(path)
    with atomic_path(p) as tmp:
        fig.savefig(tmp, format=p.suffix.lstrip(".") or "png")
    return p
