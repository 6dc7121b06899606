"""Frequency responses and the report's figures (matplotlib, Agg; no pyplot state).

Every plotting helper returns a :class:`matplotlib.figure.Figure` built with the
object-oriented API (no global pyplot figures), so it is safe in threads, tests and
headless runs; :func:`figure_png` turns one into PNG bytes (for files or the embedded
base64 images of the HTML report).
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.backends.backend_svg import FigureCanvasSVG
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter
from numpy.typing import ArrayLike

from dmeda_ctrl.errors import AnalysisError

__all__ = [
    "FrequencyResponse",
    "frequency_response",
    "evaluate",
    "default_grid",
    "bode_figure",
    "nyquist_figure",
    "pole_map_figure",
    "sensitivity_figure",
    "sweep_figure",
    "figure_png",
    "figure_base64",
    "figure_svg",
]


def default_grid(lo: float = 1e-2, hi: float = 1e4, n: int = 1000) -> np.ndarray:
    """Log-spaced frequency grid [rad/s].

    Parameters
    ----------
    lo, hi : float
        First and last frequency [rad/s], ``0 < lo < hi``.
    n : int
        Number of points (>= 2).

    Returns
    -------
    ndarray (n,)
        The frequencies [rad/s], ascending.
    """
    if not (0 < lo < hi) or n < 2:
        raise AnalysisError(f"invalid frequency grid lo={lo}, hi={hi}, n={n}")
    return np.logspace(math.log10(lo), math.log10(hi), int(n))


@dataclass(frozen=True)
class FrequencyResponse:
    """G(jω) of a SISO system on a grid.

    Attributes
    ----------
    omega : numpy.ndarray
        Frequencies [rad/s].
    response : numpy.ndarray
        Complex G(jω).
    """

    omega: np.ndarray
    response: np.ndarray

    @property
    def magnitude(self) -> np.ndarray:
        """|G(jω)|."""
        return np.abs(self.response)

    @property
    def magnitude_db(self) -> np.ndarray:
        """20 log10 |G(jω)| [dB]."""
        return 20.0 * np.log10(np.maximum(self.magnitude, 1e-300))

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase [deg]."""
        return np.degrees(np.unwrap(np.angle(self.response)))

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form.

        Returns
        -------
        dict
            ``omega``, ``magnitude_db``, ``phase_deg`` (arrays).
        """
        return {"omega": self.omega, "magnitude_db": self.magnitude_db, "phase_deg": self.phase_deg}


def evaluate(sys: Any, omega: np.ndarray) -> np.ndarray:
    """G(jω) of a SISO system on *omega*, vectorised (batched solves for state-space models).

    Parameters
    ----------
    sys : control.StateSpace, control.TransferFunction or callable
        A SISO system (state-space: ``C (jωI − A)⁻¹ B + D``; otherwise ``sys(jω)``).
    omega : ndarray
        Frequencies [rad/s].

    Returns
    -------
    ndarray of complex
        ``G(jω)``, one value per frequency.
    """
    w = np.asarray(omega, dtype=float).ravel()
    if hasattr(sys, "A") and hasattr(sys, "B"):
        A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        if A.size == 0:
            return np.full(w.shape, complex(D.ravel()[0]))
        M = 1j * w[:, None, None] * np.eye(A.shape[0])[None] - A[None]
        x = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (w.size,) + B.shape))
        return (C[None] @ x)[:, 0, 0] + D.ravel()[0]
    return np.asarray(sys(1j * w), dtype=complex).ravel()


def frequency_response(sys: Any, omega: ArrayLike | None = None) -> FrequencyResponse:
    """Evaluate a SISO python-control system on *omega*.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        A SISO system.
    omega : sequence of float, optional
        Frequencies [rad/s], finite and > 0 (default :func:`default_grid`).

    Returns
    -------
    FrequencyResponse
        The grid and the complex values ``G(jω)`` (magnitude and unwrapped phase [deg] as properties).

    Raises
    ------
    AnalysisError
        Bad frequencies or a MIMO system.

    See Also
    --------
    evaluate : The complex values alone.
    bode_figure : Plot them.
    """
    w = default_grid() if omega is None else np.asarray(omega, dtype=float).ravel()
    if w.size == 0 or np.any(w <= 0) or not np.all(np.isfinite(w)):
        raise AnalysisError("frequencies must be finite and > 0")
    if getattr(sys, "ninputs", 1) != 1 or getattr(sys, "noutputs", 1) != 1:
        raise AnalysisError("frequency_response is SISO; select one input/output first")
    return FrequencyResponse(omega=w, response=evaluate(sys, w))


def _new(
    figsize: tuple[float, float] = (8.0, 5.0), rows: int = 1, cols: int = 1, **kw: Any
) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=figsize, dpi=100, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def bode_figure(
    systems: Mapping[str, Any],
    omega: ArrayLike | None = None,
    title: str = "Bode diagram",
    margins: Mapping[str, Any] | None = None,
) -> Figure:
    """Bode magnitude/phase of several SISO systems.

    Parameters
    ----------
    systems : mapping of str to system
        ``label -> SISO system``.
    omega : sequence of float, optional
        Frequencies [rad/s] (default :func:`default_grid`).
    title : str
        Figure title.
    margins : mapping, optional
        ``label -> {"gain_crossover_rad_s", "phase_margin_deg"}`` or ``label ->``
        :class:`~.stability_analysis_margins.MarginResult` (what :func:`~.stability_analysis.stability_margins`
        returns) or :class:`~.loops.ChannelLoop`: marks the gain crossover and the phase margin.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).

    See Also
    --------
    nyquist_figure, sensitivity_figure, pole_map_figure : The other views.
    """
    fig, ax = _new((8.0, 6.0), 2, 1, sharex=True)
    for k, (label, sys) in enumerate(systems.items()):
        fr = frequency_response(sys, omega)
        (line,) = ax[0, 0].semilogx(fr.omega, fr.magnitude_db, label=label)
        phase = fr.phase_deg
        phase = phase - 360.0 * np.floor(phase[-1] / 360.0 + 1.0)  # high-frequency phase in [−360, 0)
        ax[1, 0].semilogx(fr.omega, phase, color=line.get_color())
        m = (margins or {}).get(label)
        if m is not None and not isinstance(m, Mapping):
            m = m.to_dict()  # a MarginResult / ChannelLoop
        if m and np.isfinite(m.get("gain_crossover_rad_s", np.nan)):
            wc = m["gain_crossover_rad_s"]
            ax[0, 0].axvline(wc, color=line.get_color(), ls=":", lw=1)
            ax[1, 0].axvline(wc, color=line.get_color(), ls=":", lw=1)
            ax[1, 0].annotate(
                f"PM {m['phase_margin_deg']:.1f}° @ {wc:.3g} rad/s",
                (wc, -180 + m["phase_margin_deg"]),
                textcoords="offset points",
                xytext=(5, 5 + 11 * k),
                fontsize=8,
                color=line.get_color(),
            )
    ax[0, 0].axhline(0.0, color="k", lw=0.6)
    ax[1, 0].axhline(-180.0, color="k", lw=0.6)
    ax[0, 0].set_ylabel("magnitude [dB]")
    ax[1, 0].set_ylabel("phase [deg]")
    ax[1, 0].set_xlabel("frequency [rad/s]")
    ax[0, 0].legend(fontsize=8)
    for a in ax[:, 0]:
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle(title)
    return fig


def nyquist_figure(
    systems: Mapping[str, Any],
    omega: ArrayLike | None = None,
    title: str = "Nyquist diagram",
    radius: float = 4.0,
) -> Figure:
    """Nyquist curves L(jω), ω ∈ ±grid, zoomed to |L| ≤ *radius* around the critical point −1.

    Loops with integrators leave the window at low frequency (|L| → ∞); the part that
    decides the margins (near −1) is what is shown.  The unit circle and the circle of
    radius 1/Ms around −1 are the usual guides.

    Parameters
    ----------
    systems : mapping of str to system
        ``label -> SISO loop transfer L``.
    omega : sequence of float, optional
        Frequencies [rad/s] (default: 1e-3 … 1e5, 4000 points).
    title : str
        Figure title.
    radius : float
        Half-width of the square window around the origin.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).

    See Also
    --------
    bode_figure : The same loop as magnitude and phase.
    dmeda_ctrl.analysis.stability_analysis.stability_margins : The margins read off this plot.
    """
    fig, axes = _new((6.5, 6.0))
    ax = axes[0, 0]
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.7", lw=0.8, label="unit circle")
    for label, sys in systems.items():
        fr = frequency_response(sys, omega if omega is not None else default_grid(1e-3, 1e5, 4000))
        g = fr.response.copy()
        g[np.abs(g) > radius] = np.nan
        (line,) = ax.plot(g.real, g.imag, label=label)
        ax.plot(g.real, -g.imag, color=line.get_color(), ls="--", lw=0.8)
        dist = np.nanmin(np.abs(fr.response + 1.0))
        ax.plot(-1 + dist * np.cos(th), dist * np.sin(th), color=line.get_color(), ls=":", lw=0.8)
    ax.plot([-1], [0], "r+", ms=12, mew=2, label="−1")
    ax.set_xlim(-radius, radius)
    ax.set_ylim(-radius, radius)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L(jω)")
    ax.set_ylabel("Im L(jω)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title)
    return fig


def pole_map_figure(
    groups: Mapping[str, ArrayLike],
    title: str = "Pole map",
    zeros: Mapping[str, ArrayLike] | None = None,
) -> Figure:
    """Poles (×) and zeros (○) in the complex plane, real axis symmetric-log scaled.

    The closed loop spans −0.2 … −400 rad/s, so a linear axis would hide the slow poles
    that matter; the symlog axis is linear in [−1, 1].

    Parameters
    ----------
    groups : mapping of str to sequence of complex
        ``label -> poles``.
    title : str
        Figure title.
    zeros : mapping of str to sequence of complex, optional
        ``label -> zeros``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig, axes = _new((8.0, 4.8))
    ax = axes[0, 0]
    markers = ["x", "+", "1", "2", "3", "4"]
    for k, (label, poles) in enumerate(groups.items()):
        p = np.asarray(poles, dtype=complex)
        ax.scatter(p.real, p.imag, marker=markers[k % len(markers)], s=70, label=label, linewidths=1.5)
    for label, zs in (zeros or {}).items():
        z = np.asarray(zs, dtype=complex)
        ax.scatter(z.real, z.imag, marker="o", facecolors="none", edgecolors="k", s=50, label=label)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xscale("symlog", linthresh=1.0)
    reals = np.concatenate([np.asarray(p, dtype=complex).real for p in groups.values()] or [np.zeros(1)])
    ax.set_xlim(min(-2.0, 1.5 * reals.min()), max(1.0, 2.0 * reals.max()))
    ax.set_xlabel("Re s [rad/s] (symlog)")
    ax.set_ylabel("Im s [rad/s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return fig


def sensitivity_figure(
    loops: Mapping[str, tuple[Any, Any]],
    omega: ArrayLike | None = None,
    title: str = "Sensitivity S and complementary sensitivity T",
) -> Figure:
    """|S(jω)| and |T(jω)| for each channel, with the −3 dB and 0 dB guides.

    Parameters
    ----------
    loops : mapping of str to (system, system)
        ``label -> (S, T)``.
    omega : sequence of float, optional
        Frequencies [rad/s] (default :func:`default_grid`).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig, axes = _new((8.0, 4.8))
    ax = axes[0, 0]
    for label, (S, T) in loops.items():
        fs = frequency_response(S, omega)
        ft = frequency_response(T, omega)
        (line,) = ax.semilogx(fs.omega, fs.magnitude_db, label=f"|S| {label}")
        ax.semilogx(ft.omega, ft.magnitude_db, color=line.get_color(), ls="--", label=f"|T| {label}")
    ax.axhline(-3.0, color="0.5", lw=0.8, ls=":")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(bottom=-60)
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("magnitude [dB]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title(title)
    return fig


def sweep_figure(
    x: ArrayLike,
    curves: Mapping[str, Mapping[str, ArrayLike]],
    marks: Mapping[str, Mapping[str, float]] | None = None,
    xlabel: str = "ESO bandwidth ω_o [rad/s]",
    title: str = "Observer gain study",
    linear_panels: Sequence[str] = (),
    floor: Mapping[str, float] | None = None,
) -> Figure:
    """Grid of panels: ``curves = {panel title: {label: y values}}`` over *x* (log x).

    Panels are log-log except those in ``linear_panels`` (linear y, e.g. damping ratios
    that may be negative).

    Parameters
    ----------
    x : sequence of float
        Abscissa (> 0, log axis).
    curves : mapping
        ``{panel title: {label: y values}}``.
    marks : mapping, optional
        ``{label: {panel title: y, "x": x}}``: single points (e.g. the paper's gains).
    xlabel : str
        Abscissa label.
    title : str
        Figure title.
    linear_panels : sequence of str
        Panels with a linear y axis.
    floor : mapping of str to float, optional
        ``{panel: y_min}``: lower y limits.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    n = len(curves)
    cols = 2 if n > 1 else 1
    rows = int(math.ceil(n / cols))
    fig, axes = _new((9.0, 3.2 * rows), rows, cols)
    xs = np.asarray(x, dtype=float)
    n_lines = max((len(lines) for lines in curves.values()), default=0)
    for k, (panel, lines) in enumerate(curves.items()):
        ax = axes[k // cols, k % cols]
        lin = panel in linear_panels
        for label, ys in lines.items():
            y = np.asarray(ys, dtype=float)
            ok = np.isfinite(y) & (lin | (y > 0))
            ax.plot(xs[ok], y[ok], marker=".", label=label)
        for j, (label, m) in enumerate((marks or {}).items()):
            if panel in m and np.isfinite(m[panel]) and (lin or m[panel] > 0):
                color = f"C{(n_lines + j) % 10}"  # one colour per mark on every panel
                ax.plot([m["x"]], [m[panel]], marker="*", ms=14, ls="none", label=label, color=color)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())  # no crowded labels on a short range
        if lin:
            ax.axhline(0.0, color="r", lw=0.8, ls="--")
        else:
            ax.set_yscale("log")
        if floor and panel in floor:
            ax.set_ylim(bottom=floor[panel])
        ax.set_title(panel, fontsize=10)
        ax.set_xlabel(xlabel, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    for k in range(n, rows * cols):
        axes[k // cols, k % cols].set_visible(False)
    fig.suptitle(title)
    return fig


def figure_png(fig: Figure, dpi: int = 110) -> bytes:
    """PNG bytes of *fig* (Agg canvas).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : int
        Resolution.

    Returns
    -------
    bytes
        The encoded image.
    """
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def figure_base64(fig: Figure, dpi: int = 110) -> str:
    """``data:image/png;base64,...`` URI of *fig* for self-contained HTML.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : int
        Resolution.

    Returns
    -------
    str
        The image as a ``data:`` URI for an ``<img src=…>``.
    """
    return "data:image/png;base64," + base64.b64encode(figure_png(fig, dpi)).decode("ascii")


def figure_svg(fig: Figure) -> bytes:
    """SVG bytes of *fig* (vector output for publications).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.

    Returns
    -------
    bytes
        The encoded image.
    """
    FigureCanvasSVG(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="svg")
    return buf.getvalue()
