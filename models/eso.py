"""Extended State Observer (ESO) on the two velocity channels (DESIGN.md §4, paper Eq. 9-11).

Each velocity channel ``i ∈ {v, ω}`` is modelled as ``v̇_i = x_t,i + u_i`` with the known
control acceleration ``u = M̄⁻¹ B̄ τ`` and the unknown lumped disturbance ``x_t``.  The
second-order ESO per channel is::

    e   = z1 − y_i                      (y_i = measured velocity)
    ż1 = z2 − β1 e + u_i
    ż2 = −β2 fal(e, α, δ)

with ``fal(e, α, δ) = |e|^α sign(e)`` for ``|e| > δ`` and ``e / δ^(1−α)`` inside the linear
zone.  ``α = 1`` is the linear ESO, whose estimation error obeys ``s² + β1 s + β2``.

The observer state is ordered ``z = (z1_v, z1_omega, z2_v, z2_omega)``: ``z[0:2]`` estimate
the velocities, ``z[2:4]`` the lumped disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.layout import Layout, layout

__all__ = [
    "ESO_STATES",
    "ESO_STATE_NAMES",
    "ESOModel",
    "eso_model",
    "eso_rhs",
    "fal",
    "eso_error_poles",
]

#: The 4 observer states (estimates of the velocities and of the lumped disturbances).
ESO_STATES = Layout.concat(
    "z",
    z1=layout(
        "z1",
        [
            ("z1_v", "m/s", "ESO estimate of v"),
            ("z1_omega", "rad/s", "ESO estimate of omega"),
        ],
    ),
    z2=layout(
        "z2",
        [
            ("z2_v", "m/s2", "ESO estimate of the lumped disturbance on v"),
            ("z2_omega", "rad/s2", "ESO estimate of the lumped disturbance on omega"),
        ],
    ),
)
#: Names of the 4 observer states.
ESO_STATE_NAMES = ESO_STATES.names


def fal(e, alpha: float, delta: float):
    """Han's nonlinear gain ``fal(e, α, δ)`` as a CasADi expression (or a float).

    Parameters
    ----------
    e : casadi SX/MX/DM or float
        Estimation error.
    alpha : float
        Exponent in (0, 1]; ``alpha == 1`` returns *e* unchanged (linear ESO).
    delta : float
        Half width δ > 0 of the linear zone.

    Returns
    -------
    Same kind as *e*
        ``|e|^α sign(e)`` if ``|e| > δ`` else ``e / δ^(1−α)``.
    """
    if alpha == 1.0:
        return e
    if isinstance(e, (int, float, np.floating)):
        mag = abs(float(e))
        if mag > delta:
            return float(np.sign(e)) * mag**alpha
        return float(e) / delta ** (1.0 - alpha)
    linear = e / delta ** (1.0 - alpha)
    power = ca.power(ca.fabs(e), alpha) * ca.sign(e)
    return ca.if_else(ca.fabs(e) > delta, power, linear)


def eso_rhs(z, y, u, beta1, beta2, alpha: float = 1.0, delta: float = 0.01):
    """Observer dynamics ``ż`` (4,) as a CasADi expression.

    Parameters
    ----------
    z : casadi expression (4,)
        Observer state ``(z1_v, z1_omega, z2_v, z2_omega)``.
    y : casadi expression (2,)
        Measured velocities ``(v, ω)``.
    u : casadi expression (2,)
        Known control acceleration ``M̄⁻¹ B̄ τ``.
    beta1, beta2 : float or casadi scalar
        Observer gains (may be symbolic, e.g. closed-loop parameters).
    alpha, delta : float
        ``fal`` shape (structural, numeric).
    """
    z1, z2 = z[0:2], z[2:4]
    e = z1 - y
    dz1 = z2 - beta1 * e + u
    dz2 = ca.vertcat(*[-beta2 * fal(e[i], alpha, delta) for i in range(2)])
    return ca.vertcat(dz1, dz2)


def eso_error_poles(beta1: float, beta2: float) -> np.ndarray:
    """Poles of the linear ESO error dynamics: roots of ``s² + β1 s + β2`` (sorted)."""
    roots = np.roots([1.0, float(beta1), float(beta2)])
    return roots[np.argsort(roots.real)]


@dataclass(frozen=True)
class ESOModel:
    """The ESO of both velocity channels as a frozen named CasADi Function.

    Attributes
    ----------
    f : casadi.Function
        ``eso(z[4], y[2], u[2]) -> zdot[4]`` with the gains baked in.
    gains : ESOGains
        The gains used.
    state_names : tuple of str
        :data:`ESO_STATE_NAMES`.
    """

    f: ca.Function
    gains: ESOGains
    state_names: tuple[str, ...] = ESO_STATE_NAMES

    @property
    def n_states(self) -> int:
        """Number of observer states (4)."""
        return len(self.state_names)

    def poles(self) -> np.ndarray:
        """Poles of the error dynamics in the linear zone (per channel, both equal).

        For ``α < 1`` the effective ``β2·δ^(α−1)`` of the linear zone is used.
        """
        return eso_error_poles(self.gains.beta1, self.gains.linear_zone_beta2)

    def x0(self, velocity=(0.0, 0.0), disturbance=(0.0, 0.0)) -> np.ndarray:
        """Initial observer state from a velocity and a disturbance guess."""
        return np.array([*velocity, *disturbance], dtype=float)


def eso_model(gains: ESOGains | None = None) -> ESOModel:
    """Build the two-channel ESO (linear if ``gains.alpha == 1``, else ``fal``).

    Parameters
    ----------
    gains : ESOGains, optional
        Observer gains; default :class:`~dmeda_ctrl.config.ESOGains` (recommended
        bandwidth). Use :meth:`ESOGains.paper` or :meth:`ESOGains.from_bandwidth`.

    Returns
    -------
    ESOModel
    """
    gains = gains or ESOGains()
    if not isinstance(gains, ESOGains):
        raise TypeError(f"gains must be ESOGains, got {type(gains).__name__}")
    z = ca.SX.sym("z", 4)
    y = ca.SX.sym("y", 2)
    u = ca.SX.sym("u", 2)
    alpha = 1.0 if gains.is_linear else gains.alpha
    zdot = eso_rhs(z, y, u, gains.beta1, gains.beta2, alpha, gains.delta)
    f = ca.Function("eso", [z, y, u], [zdot], ["z", "y", "u"], ["zdot"])
    return ESOModel(f=f, gains=gains)
