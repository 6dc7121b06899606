"""Kanayama kinematic tracking controller (the paper's Eq. 12, with the "+" sign).

The paper prints the heading term as ``− k_θ v_r sin e_θ``; with positive gains that sign is
unstable (linearised about the reference, the lateral error obeys
``ë_y + v_r k_θ ė_y + v_r² k_y e_y = 0`` only with "+"), so the law below uses "+", as
Kanayama et al. (1990) do.  The paper's gain names are ``k_0 = k_x``, ``k_t = k_y``,
``k_th = k_θ``.

Tracking errors in the robot frame::

    e_x =  cos θ (x_r − x) + sin θ (y_r − y)
    e_y = −sin θ (x_r − x) + cos θ (y_r − y)
    e_θ = wrap(θ_r − θ)                       wrap to (−π, π] (a floor, no trigonometry)

Velocity command::

    v_c = v_r cos e_θ + k_x e_x
    ω_c = ω_r + v_r (k_y e_y + k_θ sin e_θ)

The time derivative ``V̇_c`` used as feed-forward by the dynamic controller is the exact
symbolic derivative of this law along the motion::

    V̇_c = ∂V_c/∂q · S(q) V + ∂V_c/∂ref · ṙef,
    ṙef = (v_r cos θ_r, v_r sin θ_r, ω_r, v̇_r, ω̇_r)

with the velocities ``V`` as measured.  What is neglected: the reference pose derivative
is taken from the reference's own ``(v_r, ω_r, θ_r)`` (exact for kinematically consistent
references such as lines, circles and the planner's trajectories; for a table that is not
consistent the pose-rate mismatch is ignored), ``v̇_r, ω̇_r`` are the reference's own
entries (no higher derivatives of the reference are needed or used), and the angle wrap is
differentiated as the identity (it is, except at the measure-zero cut).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, overload

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from dmeda_ctrl.config import KinematicGains
from dmeda_ctrl.layouts import SymT
from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

__all__ = [
    "KinematicModel",
    "kinematic_model",
    "kinematic_law",
    "kinematic_rate",
    "tracking_errors",
    "wrap_angle",
    "reference_rate",
]


@overload
def wrap_angle(a: ca.SX) -> ca.SX: ...
@overload
def wrap_angle(a: ca.MX) -> ca.MX: ...
@overload
def wrap_angle(a: ca.DM) -> ca.DM: ...
@overload
def wrap_angle(a: ArrayLike) -> np.ndarray: ...
def wrap_angle(a: Any) -> Any:
    """Wrap angles onto (−π, π].

    Parameters
    ----------
    a : casadi expression, float or array_like
        Angles [rad].

    Returns
    -------
    casadi expression or ndarray
        CasADi input: ``a + 2π·floor((π − a)/(2π))`` (derivative 1 away from the jumps, as
        ``atan2(sin a, cos a)``, but a floor instead of three transcendental calls in every
        recorded step of the compiled simulator); numeric input: ``mod(a + π, 2π) − π`` with −π
        mapped to π (exact on the interval's ends).
    """
    if isinstance(a, (ca.SX, ca.MX, ca.DM)):
        sym: Any = a  # one of the three: CasADi's stubs do not type the union
        return sym + 2.0 * np.pi * ca.floor((np.pi - sym) / (2.0 * np.pi))
    arr = np.asarray(a, dtype=float)
    wrapped = np.mod(arr + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def tracking_errors(q: SymT, ref: SymT) -> SymT:
    """Robot-frame tracking errors ``(e_x, e_y, e_θ)`` as a CasADi expression (3,).

    Parameters
    ----------
    q : casadi expression (3,)
        Pose ``(x, y, θ)``.
    ref : casadi expression (7,)
        Reference vector ``(x_r, y_r, θ_r, v_r, ω_r, v̇_r, ω̇_r)`` (:data:`REFERENCE_LAYOUT`).

    Returns
    -------
    casadi expression (3,)
        ``(e_x, e_y, e_θ)`` with ``e_θ`` wrapped onto (−π, π].
    """
    r = REFERENCE_LAYOUT.split(ref)
    c, s = ca.cos(q[2]), ca.sin(q[2])
    dx, dy = r["x_r"] - q[0], r["y_r"] - q[1]
    return ca.vertcat(c * dx + s * dy, -s * dx + c * dy, wrap_angle(r["theta_r"] - q[2]))


def kinematic_law(q: SymT, ref: SymT, kx: float | SymT, ky: float | SymT, ktheta: float | SymT) -> SymT:
    """Kanayama command ``V_c = (v_c, ω_c)`` as a CasADi expression (2,).

    Parameters
    ----------
    q : casadi expression (3,)
        Pose ``(x, y, θ)``.
    ref : casadi expression (7,)
        Reference vector (:data:`REFERENCE_LAYOUT`).
    kx, ky, ktheta : float or casadi scalar
        Gains ``k_x`` [1/s], ``k_y`` [1/m²], ``k_θ`` [1/m]; numbers or symbols
        (closed-loop parameters).

    Returns
    -------
    casadi expression (2,)
        ``(v_c, ω_c)``.
    """
    e = tracking_errors(q, ref)
    r = REFERENCE_LAYOUT.split(ref)
    vr, wr = r["v_r"], r["omega_r"]
    dth = r["theta_r"] - q[2]  # cos/sin of the unwrapped difference equal those of e_θ
    vc = vr * ca.cos(dth) + kx * e[0]
    wc = wr + vr * (ky * e[1] + ktheta * ca.sin(dth))
    return ca.vertcat(vc, wc)


def reference_rate(ref: Any) -> Any:
    """``ṙef`` (7,) of a kinematically consistent reference (see the module notes).

    Parameters
    ----------
    ref : casadi.SX, casadi.MX or casadi.DM (7,)
        Reference vector (:data:`REFERENCE_LAYOUT`).

    Returns
    -------
    casadi expression (7,)
        Of the same kind as *ref*: ``(v_r cos θ_r, v_r sin θ_r, ω_r, v̇_r, ω̇_r, 0, 0)``.
    """
    r = REFERENCE_LAYOUT.split(ref)
    th, vr, wr = r["theta_r"], r["v_r"], r["omega_r"]
    zero = ca.DM.zeros(1) if isinstance(ref, ca.DM) else 0.0 * r["dv_r"]
    return ca.vertcat(vr * ca.cos(th), vr * ca.sin(th), wr, r["dv_r"], r["domega_r"], zero, zero)


def kinematic_rate(
    q: SymT,
    velocity: SymT,
    ref: SymT,
    kx: float | SymT,
    ky: float | SymT,
    ktheta: float | SymT,
) -> SymT:
    """Exact time derivative ``V̇_c`` (2,) of :func:`kinematic_law` along the motion.

    Parameters
    ----------
    q : casadi symbol (3,)
        Pose; must be a purely symbolic vector (the Jacobian is taken with respect to it).
    velocity : casadi expression (2,)
        Measured ``(v, ω)`` giving ``q̇ = S(q) V``.
    ref : casadi symbol (7,)
        Reference vector (purely symbolic, see *q*).
    kx, ky, ktheta : float or casadi scalar
        Gains.

    Returns
    -------
    casadi expression (2,)
        ``(v̇_c, ω̇_c)``.
    """
    vc = kinematic_law(q, ref, kx, ky, ktheta)
    qdot = ca.vertcat(velocity[0] * ca.cos(q[2]), velocity[0] * ca.sin(q[2]), velocity[1])
    return ca.jtimes(vc, q, qdot) + ca.jtimes(vc, ref, reference_rate(ref))


@dataclass(frozen=True)
class KinematicModel:
    """The kinematic controller as frozen named CasADi Functions.

    Attributes
    ----------
    f : casadi.Function
        ``kinematic(q[3], ref[7]) -> vc[2]``.
    rate : casadi.Function
        ``kinematic_rate(q[3], V[2], ref[7]) -> dvc[2]`` (exact ``V̇_c``).
    errors : casadi.Function
        ``tracking_errors(q[3], ref[7]) -> e[3]`` (``e_x, e_y, e_θ``).
    gains : KinematicGains
        The gains baked into the Functions.
    """

    f: ca.Function
    rate: ca.Function
    errors: ca.Function
    gains: KinematicGains

    def command(self, q: Sequence[float] | np.ndarray, ref: Sequence[float] | np.ndarray) -> np.ndarray:
        """Numeric command ``V_c``.

        Parameters
        ----------
        q : array_like (3,)
            Pose ``(x, y, θ)``.
        ref : array_like (7,)
            Reference vector (:data:`REFERENCE_LAYOUT`).

        Returns
        -------
        ndarray (2,)
            ``(v_c, ω_c)``.
        """
        out = self.f(np.asarray(q, dtype=float), np.asarray(ref, dtype=float))
        return np.asarray(out, dtype=np.float64).ravel()


def kinematic_model(gains: KinematicGains | None = None) -> KinematicModel:
    """Build the Kanayama controller with the gains baked in.

    Parameters
    ----------
    gains : KinematicGains, optional
        Default: the paper's ``k_x = 2.8``, ``k_y = 50``, ``k_θ = 6.5``.

    Returns
    -------
    KinematicModel
        The control law ``vc = f(q, ref)``, its exact time derivative and the tracking
        errors, as CasADi Functions.
    """
    gains = gains or KinematicGains()
    if not isinstance(gains, KinematicGains):
        raise TypeError(f"gains must be KinematicGains, got {type(gains).__name__}")
    q = ca.SX.sym("q", 3)
    ref = ca.SX.sym("ref", 7)
    vel = ca.SX.sym("V", 2)
    k = (gains.kx, gains.ky, gains.ktheta)
    f = ca.Function("kinematic", [q, ref], [kinematic_law(q, ref, *k)], ["q", "ref"], ["vc"])
    rate = ca.Function(
        "kinematic_rate", [q, vel, ref], [kinematic_rate(q, vel, ref, *k)], ["q", "V", "ref"], ["dvc"]
    )
    err = ca.Function("tracking_errors", [q, ref], [tracking_errors(q, ref)], ["q", "ref"], ["e"])
    return KinematicModel(f=f, rate=rate, errors=err, gains=gains)
