"""Figures of ``dmeda bench``, named after the paper's (pyplot-free, written atomically)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from dmeda_ctrl.models.plots import save_figure

__all__ = ["fig8_figure", "fig8_convergence", "fig9_figure", "fig10_figure", "fig11_figure"]

_COLOURS = {"dme-da": "C0", "dme-da-paper-eso": "C5", "pso-ga-pid": "C1", "aco-nn": "C2", "ga-smc": "C3"}


def _figure(width: float, height: float, ncols: int = 1, nrows: int = 1) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(width, height))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig: Figure, path: Path) -> None:
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def _style(controller: str, labels: dict[str, str]) -> dict[str, Any]:
    """Line style of a controller: its colour and legend label."""
    return {"color": _COLOURS.get(controller), "lw": 1, "label": labels.get(controller, controller)}


def _series(runs: list[dict[str, Any]], scenario: str) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for r in runs:
        if r["scenario"] == scenario and "series" in r:
            out[r["controller"]] = {k: np.asarray(v, dtype=float) for k, v in r["series"].items()}
    return out


def fig9_figure(runs: list[dict[str, Any]], path: Path, labels: dict[str, str]) -> None:
    """Fig. 9: paths on the line and the circle, and the position error over time.

    Parameters
    ----------
    runs : list of dict
        Control runs (``scenario``, ``controller`` and the sampled ``series``).
    path : Path
        Target PNG file.
    labels : dict of str to str
        Controller name -> legend label.
    """
    fig, ax = _figure(13, 4.2, 3)
    for col, scenario in enumerate(("fig9_line", "fig9_circle")):
        data = _series(runs, scenario)
        a = ax[0, col]
        first = next(iter(data.values()), None)
        if first is not None:
            a.plot(first["x_r"], first["y_r"], "k--", lw=1.2, label="reference")
        for c, s in data.items():
            a.plot(s["x"], s["y"], **_style(c, labels))
            if scenario == "fig9_circle":
                ax[0, 2].semilogy(s["t"], np.maximum(s["position_error"], 1e-6), **_style(c, labels))
        a.set_title("(a) straight line, 0.5 m offset" if col == 0 else "(b) circle R = 2 m")
        a.set_xlabel("x [m]")
        a.set_ylabel("y [m]")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=7)
    ax[0, 2].set_title("circle: position error")
    ax[0, 2].set_xlabel("t [s]")
    ax[0, 2].set_ylabel("|p − p_r| [m]")
    ax[0, 2].grid(alpha=0.3, which="both")
    _save(fig, path)


def fig10_figure(runs: list[dict[str, Any]], path: Path, labels: dict[str, str]) -> None:
    """Fig. 10: disturbance estimates against the true x_t (v channel), and the estimation error.

    Parameters
    ----------
    runs : list of dict
        Control runs (``scenario``, ``controller`` and the sampled ``series``).
    path : Path
        Target PNG file.
    labels : dict of str to str
        Controller name -> legend label.
    """
    fig, ax = _figure(12, 6.5, 1, 2)
    data = _series(runs, "fig10_square")
    first = next(iter(data.values()), None)
    if first is not None:
        ax[0, 0].plot(first["t"], first["xt_v"], "k", lw=2, alpha=0.5, label="true x_t (v)")
    for c, s in data.items():
        if "d_hat_v" not in s:
            continue
        ax[0, 0].plot(s["t"], s["d_hat_v"], **_style(c, labels))
        ax[1, 0].semilogy(s["t"], np.maximum(np.abs(s["d_hat_v"] - s["xt_v"]), 1e-6), **_style(c, labels))
    ax[1, 0].axhline(0.5, color="k", ls=":", lw=1, label="paper DME-DA bound 0.5")
    ax[0, 0].set_ylabel("disturbance on v [m/s²]")
    ax[0, 0].set_title("Fig. 10: square-wave disturbance estimation")
    ax[1, 0].set_ylabel("|d̂ − x_t| [m/s²]")
    ax[1, 0].set_xlabel("t [s]")
    for a in ax[:, 0]:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    _save(fig, path)


def fig11_figure(runs: list[dict[str, Any]], path: Path, labels: dict[str, str]) -> None:
    """Fig. 11: linear and angular velocity against the reference.

    Parameters
    ----------
    runs : list of dict
        Control runs (``scenario``, ``controller`` and the sampled ``series``).
    path : Path
        Target PNG file.
    labels : dict of str to str
        Controller name -> legend label.
    """
    fig, ax = _figure(12, 4.2, 2)
    data = _series(runs, "fig11_velocity")
    first = next(iter(data.values()), None)
    if first is not None:
        ax[0, 0].plot(first["t"], first["v_r"], "k--", lw=1.2, label="reference")
        ax[0, 1].plot(first["t"], first["omega_r"], "k--", lw=1.2, label="reference")
    for c, s in data.items():
        ax[0, 0].plot(s["t"], s["v"], **_style(c, labels))
        ax[0, 1].plot(s["t"], s["omega"], **_style(c, labels))
    ax[0, 0].set_title("(a) linear velocity")
    ax[0, 0].set_ylabel("v [m/s]")
    ax[0, 1].set_title("(b) angular velocity")
    ax[0, 1].set_ylabel("ω [rad/s]")
    for a in ax[0]:
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    _save(fig, path)


def fig8_figure(run: dict[str, Any], path: Path) -> None:
    """Paths of the equal-walk configurations (and A*) on the first Fig. 8 map.

    Parameters
    ----------
    run : dict
        One :func:`dmeda_ctrl.bench.planning.fig8_run` result (with paths).
    path : Path
        PNG file.
    """
    from dmeda_ctrl.planners.benchmark import random_connected_grid

    size, density = run["size"], run["density"]
    grid, _ = random_connected_grid((size, size), density, np.random.default_rng(run["map_seed"]))
    names = list(run["results"])
    ncols = min(4, len(names))
    nrows = -(-len(names) // ncols)
    fig, ax = _figure(3.6 * ncols, 3.9 * nrows, ncols, nrows)
    for k, a in enumerate(ax.ravel()):
        a.set_xticks([])
        a.set_yticks([])
        if k >= len(names):
            a.set_axis_off()
            continue
        n = names[k]
        r = run["results"][n]
        a.imshow(grid.blocked, cmap="Greys", origin="upper", interpolation="nearest")
        if r.get("path"):
            p = np.asarray(r["path"], dtype=float)
            a.plot(p[:, 0], p[:, 1], "r-", lw=1.5)
        a.plot([0], [0], "go")
        a.plot([size - 1], [size - 1], "b*", ms=10)
        ratio = r["ratio_to_astar"]
        title = f"L = {r['length']:.2f} ({ratio:.3f}× A*)" if r["found"] else "not found"
        a.set_title(f"{_wrap(n)}\n{title}", fontsize=7)
    _save(fig, path)


def _wrap(label: str, width: int = 38) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(label, width))


def fig8_convergence(walks: list[int], curves: dict[str, dict[str, list]], path: Path) -> None:
    """Length ratio to A* vs ant walks for every configuration in one figure (median, IQR band).

    Parameters
    ----------
    walks : list of int
        Checkpoints (x axis).
    curves : dict
        label -> ``{"q25", "median", "q75"}`` lists (None where no path yet).
    path : Path
        PNG file.
    """
    fig, ax = _figure(14, 5.2, 2)
    x = np.asarray(walks, dtype=float)
    for a, zoom in ((ax[0, 0], False), (ax[0, 1], True)):
        for k, (label, c) in enumerate(curves.items()):
            med = np.array([np.nan if v is None else v for v in c["median"]], dtype=float)
            lo = np.array([np.nan if v is None else v for v in c["q25"]], dtype=float)
            hi = np.array([np.nan if v is None else v for v in c["q75"]], dtype=float)
            style = "--" if "whole-map" in label else (":" if "paper" in label else "-")
            line = a.plot(
                x, med, style, marker="o", ms=3, lw=1.3, color=f"C{k % 10}", label=_wrap(label, 60)
            )[0]
            a.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
        a.axhline(1.0, color="k", lw=0.8)
        a.set_xscale("log")
        a.set_xlabel("ant walks (PSO-RRT: path constructions)")
        a.set_ylabel("length / A* (median, IQR band)")
        if zoom:
            a.set_ylim(0.995, 1.10)
            a.set_title("zoom: 1.0–1.1", fontsize=9)
        else:
            a.set_title("Convergence at equal walks", fontsize=9)
            a.legend(fontsize=6, loc="upper right")
    _save(fig, path)
