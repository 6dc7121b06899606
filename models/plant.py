"""Reduced dynamics of the differential-drive robot as a named CasADi Function (DESIGN.md §3).

States ``x = (x, y, theta, v, omega)``, inputs ``u = (tau_r, tau_l)`` [N·m], parameters
``p`` in the order of :data:`PARAMETER_NAMES` (``RobotParameters.as_vector()``), and
exogenous disturbance inputs ``w`` (:data:`DISTURBANCE_INPUT_NAMES`, all 0 by default):
an extra generalised force ``(f_x, f_y, f_theta)`` added to the parameter disturbance
ε_d and an added acceleration ``(a_v, a_omega)`` on each velocity channel.

For d = 0::

    q̇ = (v cos θ, v sin θ, ω)
    F = F_c ⊙ tanh(q̇ / v_s)
    m v̇ = (τ_r + τ_l)/r − cos θ (F_x + ε_x) − sin θ (F_y + ε_y) + m a_v
    I ω̇ = R (τ_r − τ_l)/r − (F_θ + ε_θ) + I a_ω
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from dmeda_ctrl.config import RobotParameters

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "PARAMETER_NAMES",
    "DISTURBANCE_INPUT_NAMES",
    "PlantModel",
    "plant_model",
    "plant_rhs",
    "lumped_disturbance",
    "control_acceleration",
]

STATE_NAMES = ("x", "y", "theta", "v", "omega")
INPUT_NAMES = ("tau_r", "tau_l")
PARAMETER_NAMES = RobotParameters.PARAMETER_NAMES
DISTURBANCE_INPUT_NAMES = ("force_x", "force_y", "force_theta", "accel_v", "accel_omega")


def _split_parameters(p):
    m, inertia, r, b = p[0], p[1], p[2], p[3]
    fc = ca.vertcat(p[4], p[5], p[6])
    eps = ca.vertcat(p[7], p[8], p[9])
    vs = p[10]
    return m, inertia, r, b, fc, eps, vs


def lumped_disturbance(x, p, w):
    """Total disturbance x_t = −M̄⁻¹ Sᵀ(F + ε) + a on the (v, ω) channels (§4).

    Parameters
    ----------
    x, p, w : casadi SX/MX
        State (5), parameters (11) and exogenous inputs (5).

    Returns
    -------
    casadi expression (2,)
        The accelerations the ESO must estimate.
    """
    m, inertia, _r, _b, fc, eps, vs = _split_parameters(p)
    theta, v, omega = x[2], x[3], x[4]
    c, s = ca.cos(theta), ca.sin(theta)
    qdot = ca.vertcat(v * c, v * s, omega)
    friction = fc * ca.tanh(qdot / vs)
    gen = friction + eps + w[0:3]
    xt_v = -(c * gen[0] + s * gen[1]) / m + w[3]
    xt_w = -gen[2] / inertia + w[4]
    return ca.vertcat(xt_v, xt_w)


def control_acceleration(u, p):
    """Known control acceleration M̄⁻¹ B̄ τ on (v, ω)."""
    m, inertia, r, b, *_ = _split_parameters(p)
    half = 0.5 * b
    return ca.vertcat((u[0] + u[1]) / (r * m), half * (u[0] - u[1]) / (r * inertia))


def plant_rhs(x, u, p, w):
    """Right-hand side ẋ of the reduced plant as a CasADi expression (5,)."""
    theta, v, omega = x[2], x[3], x[4]
    acc = control_acceleration(u, p) + lumped_disturbance(x, p, w)
    return ca.vertcat(v * ca.cos(theta), v * ca.sin(theta), omega, acc[0], acc[1])


@dataclass(frozen=True)
class PlantModel:
    """The frozen plant: named CasADi Functions built once.

    Attributes
    ----------
    f : casadi.Function
        ``plant(x[5], u[2], p[11], w[5]) -> xdot[5]``.
    disturbance : casadi.Function
        ``lumped_disturbance(x, p, w) -> xt[2]``: the true total disturbance on (v, ω).
    control_acc : casadi.Function
        ``control_acceleration(u, p) -> acc[2]``.
    params : RobotParameters
        Numerical defaults for ``p`` (``params.as_vector()``).
    """

    f: ca.Function
    disturbance: ca.Function
    control_acc: ca.Function
    params: RobotParameters

    @property
    def p0(self) -> np.ndarray:
        """Default numeric parameter vector."""
        return np.asarray(self.params.as_vector(), dtype=float)

    def rhs(self, x, u, w=None, p=None) -> np.ndarray:
        """Evaluate ẋ numerically (NumPy in, NumPy out)."""
        w = np.zeros(len(DISTURBANCE_INPUT_NAMES)) if w is None else w
        p = self.p0 if p is None else p
        return np.asarray(self.f(x, u, p, w), dtype=float).ravel()


def plant_model(params: RobotParameters | None = None) -> PlantModel:
    """Build the reduced plant (d = 0 closed form) as named CasADi Functions.

    Parameters
    ----------
    params : RobotParameters, optional
        Numerical defaults; the Functions keep ``p`` symbolic so they stay tunable.
    """
    params = params or RobotParameters()
    x = ca.SX.sym("x", len(STATE_NAMES))
    u = ca.SX.sym("u", len(INPUT_NAMES))
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    w = ca.SX.sym("w", len(DISTURBANCE_INPUT_NAMES))
    f = ca.Function("plant", [x, u, p, w], [plant_rhs(x, u, p, w)],
                    ["x", "u", "p", "w"], ["xdot"])
    dist = ca.Function("lumped_disturbance", [x, p, w], [lumped_disturbance(x, p, w)],
                       ["x", "p", "w"], ["xt"])
    acc = ca.Function("control_acceleration", [u, p], [control_acceleration(u, p)],
                      ["u", "p"], ["acc"])
    return PlantModel(f=f, disturbance=dist, control_acc=acc, params=params)
