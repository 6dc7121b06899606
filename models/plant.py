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

from dmeda_ctrl.config import ROBOT_PARAMETER_LAYOUT, RobotParameters
from dmeda_ctrl.layout import Layout, layout

__all__ = [
    "PLANT_STATES",
    "PLANT_INPUTS",
    "PLANT_PARAMETERS",
    "PLANT_DISTURBANCES",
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

#: Plant states: pose of the axle midpoint (group ``pose``) and the velocities (``velocity``).
PLANT_STATES = Layout.concat(
    "x",
    pose=layout(
        "pose",
        [
            ("x", "m", "position x of the axle midpoint"),
            ("y", "m", "position y of the axle midpoint"),
            ("theta", "rad", "heading"),
        ],
    ),
    velocity=layout(
        "velocity",
        [
            ("v", "m/s", "forward velocity"),
            ("omega", "rad/s", "yaw rate"),
        ],
    ),
)
#: Plant control inputs: the wheel torques.
PLANT_INPUTS = layout(
    "u",
    [
        ("tau_r", "N.m", "right wheel torque"),
        ("tau_l", "N.m", "left wheel torque"),
    ],
)
#: Plant parameters (the :class:`~dmeda_ctrl.config.RobotParameters` vector).
PLANT_PARAMETERS = ROBOT_PARAMETER_LAYOUT
#: Exogenous disturbance inputs (all 0 by default).
PLANT_DISTURBANCES = layout(
    "w",
    [
        ("force_x", "N", "extra generalised disturbance force along x (added to disturbance_x)"),
        ("force_y", "N", "extra generalised disturbance force along y (added to disturbance_y)"),
        ("force_theta", "N.m", "extra disturbance torque (added to disturbance_theta)"),
        ("accel_v", "m/s2", "extra acceleration disturbance on v"),
        ("accel_omega", "rad/s2", "extra acceleration disturbance on omega"),
    ],
)

STATE_NAMES = PLANT_STATES.names
INPUT_NAMES = PLANT_INPUTS.names
PARAMETER_NAMES = PLANT_PARAMETERS.names
DISTURBANCE_INPUT_NAMES = PLANT_DISTURBANCES.names


def _split_parameters(p):
    q = PLANT_PARAMETERS.split(p)
    fc = ca.vertcat(q["friction_x"], q["friction_y"], q["friction_theta"])
    eps = ca.vertcat(q["disturbance_x"], q["disturbance_y"], q["disturbance_theta"])
    return q["mass"], q["inertia"], q["wheel_radius"], q["track_width"], fc, eps, q["friction_smoothing"]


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
    xs, ws = PLANT_STATES.split(x), PLANT_DISTURBANCES.split(w)
    theta, v, omega = xs["theta"], xs["v"], xs["omega"]
    c, s = ca.cos(theta), ca.sin(theta)
    qdot = ca.vertcat(v * c, v * s, omega)
    friction = fc * ca.tanh(qdot / vs)
    gen = friction + eps + ca.vertcat(ws["force_x"], ws["force_y"], ws["force_theta"])
    xt_v = -(c * gen[0] + s * gen[1]) / m + ws["accel_v"]
    xt_w = -gen[2] / inertia + ws["accel_omega"]
    return ca.vertcat(xt_v, xt_w)


def control_acceleration(u, p):
    """Known control acceleration M̄⁻¹ B̄ τ on (v, ω)."""
    m, inertia, r, b, *_ = _split_parameters(p)
    us = PLANT_INPUTS.split(u)
    half = 0.5 * b
    return ca.vertcat(
        (us["tau_r"] + us["tau_l"]) / (r * m), half * (us["tau_r"] - us["tau_l"]) / (r * inertia)
    )


def plant_rhs(x, u, p, w):
    """Right-hand side ẋ of the reduced plant as a CasADi expression (5,)."""
    xs = PLANT_STATES.split(x)
    theta, v, omega = xs["theta"], xs["v"], xs["omega"]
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
    states, inputs, parameters, disturbances : Layout
        Named layouts of ``x``, ``u``, ``p`` (defaults from *params*) and ``w``.
    """

    f: ca.Function
    disturbance: ca.Function
    control_acc: ca.Function
    params: RobotParameters
    states: Layout = PLANT_STATES
    inputs: Layout = PLANT_INPUTS
    parameters: Layout = PLANT_PARAMETERS
    disturbances: Layout = PLANT_DISTURBANCES

    @property
    def p0(self) -> np.ndarray:
        """Default numeric parameter vector."""
        return np.asarray(self.params.as_vector(), dtype=float)

    def rhs(self, x, u, w=None, p=None) -> np.ndarray:
        """Evaluate ẋ numerically (NumPy in, NumPy out)."""
        w = np.zeros(self.disturbances.size) if w is None else w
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
    x, u, p, w = PLANT_STATES.sym(), PLANT_INPUTS.sym(), PLANT_PARAMETERS.sym(), PLANT_DISTURBANCES.sym()
    f = ca.Function("plant", [x, u, p, w], [plant_rhs(x, u, p, w)], ["x", "u", "p", "w"], ["xdot"])
    dist = ca.Function(
        "lumped_disturbance", [x, p, w], [lumped_disturbance(x, p, w)], ["x", "p", "w"], ["xt"]
    )
    acc = ca.Function("control_acceleration", [u, p], [control_acceleration(u, p)], ["u", "p"], ["acc"])
    return PlantModel(f=f, disturbance=dist, control_acc=acc, params=params, parameters=params.layout())
