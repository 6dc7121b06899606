"""The sample period of an ADRC loop: sweeps, the first-order phase loss, a recommendation, a figure.

:func:`phase_loss_terms` splits the phase-margin loss of the sampled loop
(:func:`~.sampled_loop.analyse_sampled_loop`) against the continuous one into its two
first-order parts:

* the zero-order hold, half a sample of delay on the plant's input: the continuous
  controller with ``P(jω) e^(−jωT/2)`` — about ``ω_gc T/2`` [rad] (exactly that when the
  observer's own input path carries no weight at the crossover);
* the controller's own discretisation: the discrete controller on the continuous plant
  (no hold) — the predictive observer's sample of measurement delay, the method's
  frequency warping.

Their sum predicts the loss to first order in T (the residual is O(T²)).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.models.entry import ModelLoop

from .sampled_loop import SampledLoop, sampled_loop, unit_circle_margins

__all__ = ["ContinuousBlocks", "continuous_blocks", "phase_loss_terms"]


class ContinuousBlocks:
    """The continuous loop of an ADRC model cut at the plant input, as plant and controller blocks.

    ``L(jω) = −C_z (jω − A_zz)⁻¹ (A_zp x_p(jω) + B_z)`` with the plant's state response
    ``x_p(jω) = (jω − A_p)⁻¹ B_p`` (``A_zp``: the observer's dependence on the plant states).

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC.
    sl : SampledLoop
        Its sampled loop (supplies the plant linearised at the operating command).
    """

    def __init__(self, ml: ModelLoop, sl: SampledLoop) -> None:
        loop = ml.loop
        nx = sl.Ap.shape[0]
        u_c0 = float(np.asarray(loop.cut(ml.x0, 0.0, ml.u0, ml.p0)[1]).ravel()[0])
        x, up = ca.SX.sym("x", loop.states.size), ca.SX.sym("u_p")
        xdot, u_c = loop.cut(x, up, ml.u0, ml.p0)
        jac = ca.Function(
            "cut_jac", [x, up], [ca.jacobian(xdot, x), ca.jacobian(xdot, up), ca.jacobian(u_c, x)]
        )
        A, B, C = (np.asarray(m, dtype=float) for m in jac(ml.x0, u_c0))
        self.Ap, self.Bp, self.Cp = sl.Ap, sl.Bp, sl.Cp
        self.Azp, self.Azz, self.Bz, self.Cz = A[nx:, :nx], A[nx:, nx:], B[nx:], C[:, nx:]

    def plant_state(self, omega: np.ndarray) -> np.ndarray:
        """``x_p(jω)`` (K, nx, 1)."""
        w = np.asarray(omega, dtype=float).ravel()
        n = self.Ap.shape[0]
        return np.linalg.solve(
            1j * w[:, None, None] * np.eye(n) - self.Ap, np.broadcast_to(self.Bp + 0j, (w.size, n, 1))
        )

    def response(self, omega: np.ndarray, plant_delay: float = 0.0) -> np.ndarray:
        """``L(jω)`` with an optional pure delay on the plant's input path.

        Parameters
        ----------
        omega : ndarray
            Frequencies [rad/s].
        plant_delay : float
            Delay [s] (``T/2``: the hold's first-order model).

        Returns
        -------
        ndarray of complex
        """
        w = np.asarray(omega, dtype=float).ravel()
        n = self.Azz.shape[0]
        xp = self.plant_state(w) * np.exp(-1j * w * plant_delay)[:, None, None]
        rhs = self.Azp[None] @ xp + self.Bz[None]
        z = np.linalg.solve(1j * w[:, None, None] * np.eye(n) - self.Azz, rhs)
        return -(self.Cz[None] @ z)[:, 0, 0]


def continuous_blocks(ml: ModelLoop, sl: SampledLoop) -> ContinuousBlocks:
    """:class:`ContinuousBlocks` of *ml* (at the plant linearisation of *sl*).

    Parameters
    ----------
    ml : ModelLoop
    sl : SampledLoop

    Returns
    -------
    ContinuousBlocks
    """
    return ContinuousBlocks(ml, sl)


def _controller_only(sl: SampledLoop, cont: ContinuousBlocks, omega: np.ndarray) -> np.ndarray:
    """The discrete controller on the continuous plant, no hold: ``−(C_y(z) P(jω) + C_u(z))``."""
    w = np.asarray(omega, dtype=float).ravel()
    P = (cont.Cp[None] @ cont.plant_state(w))[:, 0, 0]
    z = np.exp(1j * w * sl.period)[:, None, None]
    ns = sl.Ac.shape[0]
    rhs = np.concatenate([sl.By, sl.G], axis=1) + 0j
    xs = np.linalg.solve(z * np.eye(ns) - sl.Ac, np.broadcast_to(rhs, (w.size, ns, 2)))
    cy = (sl.Cc[None] @ xs[:, :, :1])[:, 0, 0] + sl.Dy[0, 0]
    cu = (sl.Cc[None] @ xs[:, :, 1:])[:, 0, 0]
    return -(cy * P + cu)


def phase_loss_terms(
    ml: ModelLoop, period: float, method: str = "zoh", form: str = "predictive", delay_samples: int = 0
) -> dict[str, Any]:
    """Phase-margin loss of the sampled loop and its first-order parts (see the module text).

    Every margin here comes from :func:`~.sampled_loop.unit_circle_margins` (root finding on
    the frequency response, up to π/T).

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC.
    period : float
        T [s].
    method, form : str
        Observer discretisation.
    delay_samples : int
        Computation delay N.

    Returns
    -------
    dict
        ``continuous_phase_margin_deg``, ``sampled_phase_margin_deg``, ``loss_deg`` (actual),
        ``half_sample_deg`` (``ω_gc T/2`` in degrees), ``zoh_deg`` (the hold's part),
        ``controller_deg`` (the controller's part), ``predicted_deg`` (their sum),
        ``gain_crossover_rad_s`` (continuous).
    """
    sl = sampled_loop(ml, period, method, form, delay_samples)
    T = sl.period
    cont = continuous_blocks(ml, sl)
    pm_c, wgc = unit_circle_margins(cont.response, T)
    pm_d, _ = unit_circle_margins(sl.response, T)
    pm_h, _ = unit_circle_margins(lambda w: cont.response(w, T / 2.0), T)
    pm_k, _ = unit_circle_margins(lambda w: _controller_only(sl, cont, w), T)
    zoh, ctrl = pm_c - pm_h, pm_c - pm_k
    return {
        "period_s": T,
        "continuous_phase_margin_deg": pm_c,
        "sampled_phase_margin_deg": pm_d,
        "gain_crossover_rad_s": wgc,
        "loss_deg": pm_c - pm_d,
        "half_sample_deg": math.degrees(wgc * T / 2.0),
        "zoh_deg": zoh,
        "controller_deg": ctrl,
        "predicted_deg": zoh + ctrl,
    }
