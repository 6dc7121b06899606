"""One loop broken at one of its inputs: L, S, T, margins, peaks and bandwidths.

:func:`channel_loop` takes a loop cut at its inputs, ẋ = A x + B u_p, u_c = C x (it closes
with u_p = u_c), breaks channel i with the other channels closed, u_p = P_i u_c + e_i w
(P_i = I − e_i e_iᵀ), and returns the SISO loop transfer function (negative-feedback
convention)::

    L_i(s) = −e_iᵀ C (sI − A − B P_i C)⁻¹ B e_i

with its gain, phase and delay margins, crossovers, sensitivity peaks Ms, Mt and
bandwidths (:class:`ChannelLoop`); python-control's margins and bandwidth are SISO, hence
one loop at a time.  Every loop analysis uses it: any ``--model`` loop
(:func:`~.model_loop.analyse_model_loop`), the robot's (:func:`~.loops.loop_analysis`)
and the sampled loops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .frequency import evaluate
from .stability_analysis_margins import delay_margin, finite_gain_margin, gain_margin_json

__all__ = ["ChannelLoop", "channel_loop", "peak_gain", "rhp_pole_count"]

#: Frequencies below this [rad/s] count as static gain in the margin computation: the
#: ESO's integral action makes L ~ K/s² at low frequency (phase → −180° as ω → 0), which
#: would otherwise be reported as a spurious phase crossover at ω ≈ 0.
_EPSW = 1e-3


def peak_gain(sys: Any, omega: np.ndarray) -> tuple[float, float]:
    """Peak of |G(jω)| over the grid, refined by a local search.

    Parameters
    ----------
    sys : control.LTI
        A SISO system.
    omega : ndarray
        Frequency grid [rad/s].

    Returns
    -------
    (float, float)
        Peak gain and the frequency [rad/s] where it occurs.
    """
    from scipy.optimize import minimize_scalar

    mag = np.abs(evaluate(sys, omega))
    k = int(np.argmax(mag))
    lo, hi = omega[max(k - 1, 0)], omega[min(k + 1, omega.size - 1)]
    if hi > lo:
        res = minimize_scalar(
            lambda lw: -abs(evaluate(sys, np.array([10**lw]))[0]),
            bounds=(math.log10(lo), math.log10(hi)),
            method="bounded",
            options={"xatol": 1e-10},
        )
        if -res.fun > mag[k]:
            return float(-res.fun), float(10**res.x)
    return float(mag[k]), float(omega[k])


def _reduce(sys, tol: float = 1e-9):
    """Remove uncontrollable/unobservable states (Kalman decomposition by SVD; no slycot).

    The cut loops of decoupled channels carry the other channel's states as hidden modes;
    they do not change L(jω) but would clutter the pole maps and the margin computation.
    """
    import control

    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    if n == 0:
        return sys

    def krylov_basis(A_, B_):
        # orthonormal basis of span[B, AB, A²B, ...] by block Arnoldi with re-orthogonalisation:
        # the raw Krylov matrix spreads over ‖A‖^n (1e20 here) and loses controllable directions
        m = A_.shape[0]
        V = np.zeros((m, 0))
        W, ref = B_, max(float(np.linalg.norm(B_, 2)), np.finfo(float).tiny)
        while V.shape[1] < m and W.size:
            for _ in range(2):
                W = W - V @ (V.T @ W)
            U, s, _ = np.linalg.svd(W, full_matrices=False)
            block = U[:, s > tol * ref]
            if block.shape[1] == 0:
                break
            V = np.hstack([V, block])
            W, ref = A_ @ block, max(float(np.linalg.norm(A_, 2)), np.finfo(float).tiny)
        return V[:, :m]

    Vc = krylov_basis(A, B)  # controllable subspace
    Ac, Bc, Cc = Vc.T @ A @ Vc, Vc.T @ B, C @ Vc
    Vo = krylov_basis(Ac.T, Cc.T)  # observable part of it
    Ar, Br, Cr = Vo.T @ Ac @ Vo, Vo.T @ Bc, Cc @ Vo
    return control.ss(Ar, Br, Cr, D, inputs=sys.input_labels, outputs=sys.output_labels, name=sys.name)


def _crossing_bandwidth(sys, omega: np.ndarray, level: float, rising: bool) -> float:
    mag = np.abs(evaluate(sys, omega))
    idx = np.nonzero(mag >= level)[0] if rising else np.nonzero(mag < level)[0]
    if idx.size == 0 or idx[0] == 0:
        return math.nan
    k = idx[0]
    lm0, lm1 = math.log(mag[k - 1]), math.log(mag[k])
    lw0, lw1 = math.log(omega[k - 1]), math.log(omega[k])
    frac = (math.log(level) - lm0) / (lm1 - lm0) if lm1 != lm0 else 0.0
    return float(math.exp(lw0 + frac * (lw1 - lw0)))


@dataclass(frozen=True)
class ChannelLoop:
    """One broken loop: L, margins, sensitivity peaks and bandwidths.

    Attributes
    ----------
    channel : str
        ``"v"``/``"omega"`` (acceleration cut) or ``"tau_r"``/``"tau_l"`` (torque cut).
    L, S, T : control.StateSpace
        Loop transfer function, sensitivity 1/(1+L), complementary sensitivity L/(1+L).
    gain_margin : float
        Gain margin (factor; inf if the phase never crosses −180° above 1e-3 rad/s or the
        margin exceeds :data:`~.stability.GAIN_MARGIN_INFINITE`; ``null`` in JSON). A
        value below 1 is a gain-*reduction* margin (conditionally stable loop: lowering
        the gain by that factor destabilises it).
    phase_margin_deg : float
        Phase margin [deg].
    stability_margin : float
        Minimum distance of L(jω) to −1, computed as 1/Ms.
    gain_crossover_rad_s, phase_crossover_rad_s : float
        Crossover frequencies (NaN if absent).
    delay_margin_s : float
        Extra pure delay the loop tolerates [s].
    Ms, Mt : float
        Peaks of |S| and |T|; ``Ms_frequency``, ``Mt_frequency`` where they occur.
    sensitivity_bandwidth_rad_s : float
        First frequency where |S| reaches 1/√2 from below (disturbance attenuation band).
    bandwidth_rad_s : float
        −3 dB bandwidth of T (``control.bandwidth``).
    open_loop_rhp_poles : int, default 0
        Poles of L in the open right half plane (:func:`rhp_pole_count`: a multiple pole
        at 0 split by rounding is not counted). When > 0 the closed loop is stable only
        with that many counter-clockwise encirclements of −1, and a negative phase margin
        does not mean instability (read the margins with the Nyquist plot).
    """

    channel: str
    L: Any
    S: Any
    T: Any
    gain_margin: float
    phase_margin_deg: float
    stability_margin: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    delay_margin_s: float
    Ms: float
    Ms_frequency: float
    Mt: float
    Mt_frequency: float
    sensitivity_bandwidth_rad_s: float
    bandwidth_rad_s: float
    open_loop_rhp_poles: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Numbers of this loop (no transfer functions).

        Returns
        -------
        dict
            The margins, peaks and bandwidths (JSON-ready).
        """
        gm = self.gain_margin
        return {
            "channel": self.channel,
            "gain_margin": gain_margin_json(gm),
            "gain_margin_db": 20 * math.log10(gm) if np.isfinite(gm) and gm > 0 else None,
            "phase_margin_deg": self.phase_margin_deg,
            "stability_margin": self.stability_margin,
            "gain_crossover_rad_s": self.gain_crossover_rad_s,
            "phase_crossover_rad_s": self.phase_crossover_rad_s,
            "delay_margin_s": self.delay_margin_s,
            "Ms": self.Ms,
            "Ms_frequency_rad_s": self.Ms_frequency,
            "Mt": self.Mt,
            "Mt_frequency_rad_s": self.Mt_frequency,
            "sensitivity_bandwidth_rad_s": self.sensitivity_bandwidth_rad_s,
            "bandwidth_rad_s": self.bandwidth_rad_s,
            "open_loop_rhp_poles": self.open_loop_rhp_poles,
        }


def rhp_pole_count(A: Any, axis_tol: float = 1e-6) -> int:
    """Number of eigenvalues of *A* in the open right half plane, robust to rounding.

    Two rules decide what lies *on* the imaginary axis (marginal, not RHP):

    * A k-fold eigenvalue at 0 (the double integrator of the ESO loop, a triple one when
      the kinematic loop is closed) is computed as k values of modulus ≈ ε^(1/k)·‖A‖ around
      0 — one of them may land at +1e-6 — while their mean stays at the rounding level.
      The largest group of the k eigenvalues nearest 0 whose modulus is within
      10·ε^(1/k)·‖A‖ and whose mean is within 100·n·ε·‖A‖ of 0 is on the axis.
    * Any eigenvalue with |Re λ| <= max(*axis_tol* · max|λ|, 100·n·ε·‖A‖) is on the axis:
      relative to the fastest mode its growth or decay is below what the linearisation can
      resolve (with the default 1e-6 and poles up to 300 rad/s: time constants beyond an
      hour), and the second term is the rounding level of the eigensolver.

    Parameters
    ----------
    A : array_like
        Square state matrix (of the loop transfer function L).
    axis_tol : float
        Relative real-part tolerance of the second rule.

    Returns
    -------
    int
        The unstable open-loop poles (the Nyquist criterion's P).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    if A.size == 0:
        return 0
    eps = float(np.finfo(float).eps)
    scale = max(float(np.linalg.norm(A, 2)), float(np.finfo(float).tiny))
    ev = np.linalg.eigvals(A)
    order = np.argsort(np.abs(ev))
    on_axis = np.abs(ev.real) <= max(100.0 * n * eps * scale, axis_tol * float(np.abs(ev).max()))
    for k in range(n, 0, -1):
        group = ev[order[:k]]
        if (
            np.abs(group).max() <= 10.0 * eps ** (1.0 / k) * scale
            and abs(group.mean()) <= 100.0 * n * eps * scale
        ):
            on_axis[order[:k]] = True
            break
    return int(np.sum((ev.real > 0) & ~on_axis))


def channel_loop(name: str, A: Any, B: Any, C: Any, i: int, omega: np.ndarray) -> ChannelLoop:
    """Break channel *i* of the loop ``ẋ = A x + B u_p``, ``u_c = C x`` (the others closed).

    Parameters
    ----------
    name : str
        Name of the channel.
    A, B, C : array_like
        The loop cut at its inputs: the loop closes with ``u_p = u_c``.
    i : int
        The channel broken.
    omega : ndarray
        Frequency grid of the peaks [rad/s].

    Returns
    -------
    ChannelLoop
        ``L_i = −e_iᵀ C (sI − A − B P_i C)⁻¹ B e_i`` (minimal realisation) and its numbers.
    """
    import control

    n = B.shape[1]
    e = np.zeros((n, 1))
    e[i, 0] = 1.0
    P = np.eye(n) - e @ e.T
    L = control.ss(
        A + B @ P @ C,
        B @ e,
        -(e.T @ C),
        np.zeros((1, 1)),
        inputs=[f"w_{name}"],
        outputs=[f"L_{name}"],
        name=f"L_{name}",
    )
    L = _reduce(L)
    S = control.feedback(control.ss([], [], [], [[1.0]]), L)
    T = control.feedback(L, 1)
    gm, pm, _sm, wpc, wgc, _ = control.stability_margins(L, epsw=_EPSW)
    if math.isinf(finite_gain_margin(gm)):
        wpc = math.nan  # no genuine phase crossover
    ms, wms = peak_gain(S, omega)
    mt, wmt = peak_gain(T, omega)
    try:
        bw = float(control.bandwidth(T))
    except (ValueError, control.ControlMIMONotImplemented):  # pragma: no cover - defensive
        bw = math.nan
    return ChannelLoop(
        channel=name,
        L=L,
        S=S,
        T=T,
        gain_margin=finite_gain_margin(gm),
        phase_margin_deg=float(pm),
        stability_margin=1.0 / ms,
        gain_crossover_rad_s=float(wgc),
        phase_crossover_rad_s=float(wpc),
        delay_margin_s=delay_margin(L),
        Ms=ms,
        Ms_frequency=wms,
        Mt=mt,
        Mt_frequency=wmt,
        sensitivity_bandwidth_rad_s=_crossing_bandwidth(S, omega, 1 / math.sqrt(2), True),
        bandwidth_rad_s=bw,
        open_loop_rhp_poles=rhp_pole_count(L.A),
    )
