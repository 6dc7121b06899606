"""The square-wave disturbance test of the observer study (Fig. 10, :ref:`model-experiments`).

A square-wave total disturbance (edges of height H every half period) is the hardest
test of an ESO's estimation speed: at an edge the estimation error of the extended state
jumps by −H and then decays with the observer's error poles. For a linear ESO the error
is computed exactly here, segment by segment with matrix exponentials:
:func:`square_wave_error_linear` (order 2, closed-form 2×2 exponential) and
:func:`square_wave_error_eso` (any order). The metric is the largest error outside a
window after each edge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.options import require_positive

__all__ = ["SquareWaveSpec", "SquareWaveError", "square_wave_error_linear", "square_wave_error_eso"]


@dataclass(frozen=True)
class SquareWaveSpec:
    """The square-wave disturbance test of Fig. 10 (:ref:`model-experiments`).

    Attributes
    ----------
    amplitude : float
        Amplitude A [m/s²] of the added acceleration on the v channel (default 10).
    period : float
        Period [s] (default 100).
    duration : float
        Length of the run [s] (default 300).
    edge_window : float
        Seconds after each edge excluded from the maximum (default 2).
    symmetric : bool
        True (default, as ``models.disturbance.square_wave``): the wave switches between
        +A and −A (edge height 2A, the first edge at t = 0 rises from 0 to A); False:
        between A and 0.
    dt : float
        Output sample time of the exact linear solution [s].
    """

    amplitude: float = 10.0
    period: float = 100.0
    duration: float = 300.0
    edge_window: float = 2.0
    symmetric: bool = True
    dt: float = 0.01

    def __post_init__(self) -> None:
        for name in ("amplitude", "period", "duration", "dt"):
            object.__setattr__(self, name, require_positive(name, getattr(self, name)))
        if not (math.isfinite(self.edge_window) and 0 <= self.edge_window < self.period / 2):
            raise AnalysisError(f"edge_window must be in [0, period/2), got {self.edge_window}")

    def value(self, t: np.ndarray) -> np.ndarray:
        """Disturbance x_t(t): high during the first half period, then low.

        Parameters
        ----------
        t : ndarray
            Times [s].

        Returns
        -------
        ndarray
            One value per time.
        """
        phase = np.mod(np.asarray(t, dtype=float), self.period) < self.period / 2
        low = -self.amplitude if self.symmetric else 0.0
        return np.where(phase, self.amplitude, low)

    def edges(self) -> np.ndarray:
        """Edge times in (0, duration) (the start at t = 0 counts as an edge from 0).

        Returns
        -------
        ndarray
            The times where the disturbance jumps.
        """
        half = self.period / 2
        return np.arange(half, self.duration, half)

    def outside_windows(self, t: np.ndarray) -> np.ndarray:
        """Mask of samples farther than ``edge_window`` after every edge (and after t = 0).

        Parameters
        ----------
        t : ndarray
            Times [s].

        Returns
        -------
        ndarray of bool
            True for the samples that count towards the steady error.
        """
        t = np.asarray(t, dtype=float)
        mask = t >= self.edge_window
        for te in self.edges():
            mask &= ~((t >= te) & (t < te + self.edge_window))
        return mask


@dataclass(frozen=True)
class SquareWaveError:
    """Estimation error |z2 − x_t| for the square-wave test.

    Attributes
    ----------
    max_outside_windows : float
        Maximum of |z2 − x_t| outside the edge windows [m/s²].
    rms : float
        RMS of z2 − x_t over the whole run.
    max_error : float
        Maximum including the edge windows (≈ the edge height: z2 cannot jump).
    source : str
        ``"linear (exact)"`` or the simulation it came from.
    """

    max_outside_windows: float
    rms: float
    max_error: float
    source: str = "linear (exact)"

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form.

        Returns
        -------
        dict
            The largest errors (overall and outside the edge windows) and the test's
            settings.
        """
        return {
            "max_outside_windows": self.max_outside_windows,
            "rms": self.rms,
            "max_error": self.max_error,
            "source": self.source,
        }


def _expm2_apply(A: np.ndarray, tau: np.ndarray, x: np.ndarray) -> np.ndarray:
    """exp(A τ) x for a 2×2 A and many τ at once (Cayley–Hamilton; repeated poles included).

    With s = tr A / 2, q = √(s² − det A): exp(Aτ) = f1 I + f2 (A − sI), f1 = (e^{(s+q)τ} +
    e^{(s−q)τ})/2, f2 = (e^{(s+q)τ} − e^{(s−q)τ})/(2q) → τ e^{sτ} as q → 0.
    """
    s = 0.5 * np.trace(A)
    q = np.sqrt(complex(s * s - np.linalg.det(A)))
    ep, em = np.exp((s + q) * tau), np.exp((s - q) * tau)
    f1 = 0.5 * (ep + em)
    # near a repeated pole (ep − em)/q cancels to noise, so its limit τ e^{sτ} is used instead
    f2 = 0.5 * (ep - em) / q if abs(q) > 1e-9 * max(1.0, abs(s)) else tau * np.exp(s * tau)
    Ax = (A - s * np.eye(2)) @ x
    return np.real(f1[:, None] * x[None, :] + f2[:, None] * Ax[None, :])


def square_wave_error_linear(
    beta1: float, beta2: float, spec: SquareWaveSpec | None = None
) -> SquareWaveError:
    """Exact estimation error of the linear ESO for the square-wave disturbance.

    Error states (e1 = z1 − v, e2 = z2 − x_t): ė1 = e2 − β1 e1, ė2 = −β2 e1 − ẋ_t;
    piecewise-constant x_t makes each segment a matrix exponential; the ESO starts on
    the initial disturbance (z2(0) = x_t(0⁻) = 0, so the rise at t = 0 is the first edge).

    Parameters
    ----------
    beta1, beta2 : float
        Observer gains.
    spec : SquareWaveSpec, optional
        The test (default: ``SquareWaveSpec()``, the Fig. 10 test).

    Returns
    -------
    SquareWaveError
        The error's largest values overall and outside the edge windows, from the
        closed-form response.
    """
    spec = spec or SquareWaveSpec()
    A = np.array([[-beta1, 1.0], [-beta2, 0.0]])
    edges = np.concatenate(([0.0], spec.edges(), [spec.duration]))
    state = np.zeros(2)
    prev = 0.0
    ts, es = [], []
    for k in range(len(edges) - 1):
        t0, t1 = edges[k], edges[k + 1]
        level = float(spec.value(np.array([t0]))[0])
        state = state + np.array([0.0, prev - level])  # e2 jumps by −(jump height)
        prev = level
        tau = np.arange(0.0, t1 - t0, spec.dt)
        seg = _expm2_apply(A, tau, state)
        ts.append(t0 + tau)
        es.append(seg[:, 1])
        state = _expm2_apply(A, np.array([t1 - t0]), state)[0]
    t = np.concatenate(ts)
    e = np.concatenate(es)
    mask = spec.outside_windows(t)
    return SquareWaveError(
        max_outside_windows=float(np.abs(e[mask]).max()),
        rms=float(np.sqrt(np.mean(e * e))),
        max_error=float(np.abs(e).max()),
    )


def square_wave_error_eso(beta: Sequence[float], spec: SquareWaveSpec | None = None) -> SquareWaveError:
    """Exact square-wave estimation error ``e_n = z_n − f`` of a linear ESO of any order.

    Parameters
    ----------
    beta : sequence of float
        Gains ``(β_1, …, β_n)``.
    spec : SquareWaveSpec, optional
        The test (default: ``SquareWaveSpec()``, the Fig. 10 test).

    Returns
    -------
    SquareWaveError
        As :func:`square_wave_error_linear` (which it equals for n = 2): piecewise-constant
        f makes ``ė = A_e e`` between edges, ``e_n`` jumps by −H at an edge of height H.
    """
    spec = spec or SquareWaveSpec()
    b = np.asarray(beta, dtype=float)
    n = b.size
    A = np.eye(n, k=1)
    A[:, 0] -= b
    edges = np.concatenate(([0.0], spec.edges(), [spec.duration]))
    longest = int(max(np.arange(0.0, b - a, spec.dt).size for a, b in zip(edges[:-1], edges[1:])))
    step = scipy.linalg.expm(A * spec.dt)
    rows = np.empty((longest, n))  # rows[i] = last row of exp(A i dt): e_n(i dt) = rows[i] @ e(0)
    rows[0] = np.eye(n)[-1]
    for i in range(1, longest):
        rows[i] = rows[i - 1] @ step
    state, prev = np.zeros(n), 0.0
    ts, es = [], []
    for k in range(len(edges) - 1):
        t0, t1 = edges[k], edges[k + 1]
        level = float(spec.value(np.array([t0]))[0])
        state = state.copy()
        state[-1] += prev - level  # e_n = z_n − f jumps by −(jump height)
        prev = level
        tau = np.arange(0.0, t1 - t0, spec.dt)
        ts.append(t0 + tau)
        es.append(rows[: tau.size] @ state)
        state = scipy.linalg.expm(A * (t1 - t0)) @ state
    t, e = np.concatenate(ts), np.concatenate(es)
    mask = spec.outside_windows(t)
    return SquareWaveError(
        max_outside_windows=float(np.abs(e[mask]).max()),
        rms=float(np.sqrt(np.mean(e * e))),
        max_error=float(np.abs(e).max()),
    )
