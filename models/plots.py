"""Matplotlib figures of tracking runs, headless and free of pyplot state.

Figures are :class:`matplotlib.figure.Figure` objects built directly (no ``pyplot``,
so nothing leaks into a global figure registry and no GUI backend is needed); write
them with :func:`save_figure`, which goes through :func:`dmeda_ctrl.io.atomic_path`.

Array conventions are those of :mod:`dmeda_ctrl.models.metrics`: ``states`` (N, 5) =
(x, y, θ, v, ω), ``refs`` (N, >= 5) = (x_r, y_r, θ_r, v_r, ω_r, ...), ``commands``
(N, 2) = (v_c, ω_c), ``z2``/``xt`` (N,) or (N, 2) (column 0 = v channel).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.io import atomic_path

from .metrics import _columns, position_error

__all__ = [
    "tracking_figure",
    "comparison_figure",
    "disturbance_figure",
    "save_figure",
]


def _finite(name: str, arr: ArrayLike, n: int, width: int) -> np.ndarray:
    """:func:`_columns` that also refuses non-finite samples: no figure of a diverged run."""
    a = _columns(name, arr, n, width)
    if not np.all(np.isfinite(a)):
        raise AnalysisError(f"cannot plot {name}: it has non-finite samples (a diverged run?)")
    return a


def _times(t: ArrayLike) -> np.ndarray:
    out = np.asarray(t, dtype=float).ravel()
    if not np.all(np.isfinite(out)):
        raise AnalysisError("cannot plot: the sample times are not finite")
    return out


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _plot_path(ax: Axes, states: np.ndarray, refs: np.ndarray, label: str = "robot") -> None:
    ax.plot(refs[:, 0], refs[:, 1], "k--", lw=1.2, label="reference")
    ax.plot(states[:, 0], states[:, 1], lw=1.5, label=label)
    ax.plot(states[0, 0], states[0, 1], "o", ms=4, color="C0")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize="small")
    ax.set_title("path")


def _plot_estimate(
    ax: Axes,
    t: np.ndarray,
    z2: np.ndarray,
    xt: np.ndarray,
    column: int,
    unit: str,
    edges: Iterable[float] = (),
) -> None:
    ax.plot(t, xt[:, column], "k-", lw=1.0, label="true $x_t$")
    ax.plot(t, z2[:, column], "C1--", lw=1.2, label="estimate $z_2$")
    for e in edges:
        ax.axvline(float(e), color="0.8", lw=0.6, zorder=0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"disturbance [{unit}]")
    ax.legend(loc="best", fontsize="small")


def tracking_figure(
    t: ArrayLike,
    states: ArrayLike,
    refs: ArrayLike,
    commands: ArrayLike | None = None,
    z2: ArrayLike | None = None,
    xt: ArrayLike | None = None,
    title: str | None = None,
) -> Figure:
    """One run: path vs reference, position error, v and ω vs commands, disturbance.

    Parameters
    ----------
    t : array_like (N,)
        Sample times [s].
    states : array_like (N, 5)
        Plant states ``(x, y, θ, v, ω)``.
    refs : array_like (N, >= 5)
        References ``(x_r, y_r, θ_r, v_r, ω_r, ...)``.
    commands : array_like (N, 2), optional
        Kinematic commands (v_c, ω_c), drawn beside the reference velocities.
    z2, xt : array_like (N,) or (N, 2), optional
        ESO estimate and true total disturbance; adds a panel per channel given.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown; :func:`save_figure` writes it).

    Raises
    ------
    AnalysisError
        Inconsistent shapes, only one of z2/xt, non-finite samples.
    """
    t = _times(t)
    n = t.size
    st, rf = _finite("states", states, n, 5), _finite("refs", refs, n, 5)
    cm = None if commands is None else _finite("commands", commands, n, 2)
    if (z2 is None) != (xt is None):
        raise AnalysisError("give both z2 and xt to plot the disturbance estimate")
    zz = xx = None
    n_est = 0
    if z2 is not None and xt is not None:
        zz, xx = _finite("z2", z2, n, 1), _finite("xt", xt, n, 1)
        n_est = min(zz.shape[1], xx.shape[1], 2)
    rows = 2 + (1 if n_est else 0)
    fig = _new_figure(11.0, 3.2 * rows)
    grid = fig.add_gridspec(rows, 2)
    _plot_path(fig.add_subplot(grid[0, 0]), st, rf)
    ax = fig.add_subplot(grid[0, 1])
    ax.plot(t, position_error(t, st[:, 0], st[:, 1], rf[:, 0], rf[:, 1]), lw=1.2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title("position error")
    for col, (name, unit) in enumerate((("v", "m/s"), ("ω", "rad/s"))):
        ax = fig.add_subplot(grid[1, col])
        ax.plot(t, rf[:, 3 + col], "k--", lw=1.0, label=f"{name}_r")
        if cm is not None:
            ax.plot(t, cm[:, col], "C2:", lw=1.2, label=f"{name}_c")
        ax.plot(t, st[:, 3 + col], "C0-", lw=1.2, label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [{unit}]")
        ax.legend(loc="best", fontsize="small")
    if zz is not None and xx is not None:
        for col in range(n_est):
            ax = fig.add_subplot(grid[2, :] if n_est == 1 else grid[2, col])
            _plot_estimate(ax, t, zz, xx, col, ("m/s²", "rad/s²")[col])
            ax.set_title(("v", "ω")[col] + " channel")
    if title:
        fig.suptitle(title)
    return fig


def comparison_figure(
    t: ArrayLike, runs: Mapping[str, ArrayLike], refs: ArrayLike, title: str | None = None
) -> Figure:
    """Several controllers on one reference: paths and position errors (Fig. 9 style).

    Parameters
    ----------
    t : array_like (N,)
        Sample times [s] (shared by all runs).
    runs : mapping of str to array_like (N, 5)
        Controller name -> plant states.
    refs : array_like (N, >= 5)
        The reference.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown; :func:`save_figure` writes it).
    """
    t = _times(t)
    rf = _finite("refs", refs, t.size, 5)
    if not runs:
        raise AnalysisError("comparison_figure needs at least one run")
    fig = _new_figure(11.0, 4.0)
    ax_path, ax_err = fig.subplots(1, 2)
    ax_path.plot(rf[:, 0], rf[:, 1], "k--", lw=1.2, label="reference")
    for name, states in runs.items():
        st = _finite(f"runs[{name!r}]", states, t.size, 5)
        ax_path.plot(st[:, 0], st[:, 1], lw=1.2, label=name)
        ax_err.plot(t, position_error(t, st[:, 0], st[:, 1], rf[:, 0], rf[:, 1]), lw=1.2, label=name)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    ax_path.legend(loc="best", fontsize="small")
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("position error [m]")
    ax_err.set_yscale("symlog", linthresh=1e-3)
    ax_err.legend(loc="best", fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def disturbance_figure(
    t: ArrayLike, z2: ArrayLike, xt: ArrayLike, edges: Iterable[float] = (), title: str | None = None
) -> Figure:
    """ESO estimate vs true total disturbance and |error| (Fig. 10 style), v channel.

    Parameters
    ----------
    t : array_like (N,)
        Sample times [s].
    z2, xt : array_like (N,) or (N, 2)
        Estimate and true total disturbance (column 0 = v channel is drawn).
    edges : iterable of float
        Jump times of the disturbance, drawn as vertical lines.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown; :func:`save_figure` writes it).
    """
    t = _times(t)
    zz, xx = _finite("z2", z2, t.size, 1), _finite("xt", xt, t.size, 1)
    fig = _new_figure(10.0, 5.5)
    ax_top, ax_err = fig.subplots(2, 1, sharex=True)
    edges = tuple(edges)
    _plot_estimate(ax_top, t, zz, xx, 0, "m/s²", edges)
    ax_err.semilogy(t, np.maximum(np.abs(zz[:, 0] - xx[:, 0]), 1e-12), lw=1.0)
    for e in edges:
        ax_err.axvline(float(e), color="0.8", lw=0.6, zorder=0)
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("|z2 − x_t| [m/s²]")
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 120) -> Path:
    """Write *fig* to *path* atomically; the format follows the suffix (png, pdf, svg).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : path-like
        Target file (no suffix: PNG).
    dpi : int
        Resolution of raster formats.

    Returns
    -------
    Path
        *path*.

    Raises
    ------
    AnalysisError
        Unsupported format.
    """
    target = Path(path)
    fmt = target.suffix.lstrip(".").lower() or "png"
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise AnalysisError(f"unsupported figure format {fmt!r}; use one of {', '.join(sorted(supported))}")
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return target
