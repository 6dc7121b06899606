"""Reduced dynamics of the differential-drive robot as a named CasADi Function (:ref:`model-robot`).

States ``x = (x, y, theta, v, omega)``, inputs ``u = (tau_r, tau_l)`` [N·m], parameters
``p`` in the order of :data:`PARAMETER_NAMES` (``RobotParameters.as_vector()``), and
exogenous disturbance inputs ``w`` (:data:`DISTURBANCE_INPUT_NAMES`, all 0 by default):
an extra generalised force ``(f_x, f_y, f_theta)`` added to the parameter disturbance
ε_d and an added acceleration ``(a_v, a_omega)`` on each velocity channel.

Which point the pose denotes
----------------------------
``(x, y)`` is the **axle midpoint** P_0 for every centre-of-mass offset ``d =
com_offset`` (the CoM lies ``d`` ahead of P_0 on the body axis). With that choice the
kinematics stay the unicycle's, ``q̇ = (v cos θ, v sin θ, ω)`` (no lateral slip of P_0),
which is what the Kanayama kinematic law assumes; friction ``F`` and ε act as
generalised forces on this q. (The derivation, :func:`~.derivation.derive_robot`, also
supports q at the centre of mass, ``reference_offset=None``.)

Equations (the Lagrange-reduced model ``M̄ V̇ + V̄_m V + F̄ + ε̄ = B̄ τ`` of
:mod:`.derivation` with ``M̄ = diag(m, I_c + m d²)``, ``V̄_m = m d ω [[0, −1], [1, 0]]``)::

    q̇ = (v cos θ, v sin θ, ω)
    F = F_c ⊙ tanh(q̇ / v_s),   g = F + ε_d + (f_x, f_y, f_θ)
    v̇ = (τ_r + τ_l)/(r m) − (cos θ g_x + sin θ g_y)/m + d ω² + a_v
    ω̇ = R (τ_r − τ_l)/(r I_d) − (g_θ + m d ω v)/I_d + a_ω,   I_d = I_c + m d²

``inertia`` is I_c, the yaw inertia about the centre of mass. For ``d = 0`` every extra
term is an exact floating-point zero (``I_c + m·0·0 = I_c``, ``x + 0 = x``): the
Function returns bit-for-bit the d = 0 closed form ``M̄ V̇ + Sᵀ(F + ε_d) = B̄ τ``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import ROBOT_PARAMETER_LAYOUT, RobotParameters
from dmeda_ctrl.layouts import Layout, layout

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
    "reduced_yaw_inertia",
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


def _split_parameters(p: Any) -> tuple[Any, ...]:
    q = PLANT_PARAMETERS.split(p)
    fc = ca.vertcat(q["friction_x"], q["friction_y"], q["friction_theta"])
    eps = ca.vertcat(q["disturbance_x"], q["disturbance_y"], q["disturbance_theta"])
    return q["mass"], q["inertia"], q["wheel_radius"], q["track_width"], fc, eps, q["friction_smoothing"]


def reduced_yaw_inertia(p: Any) -> Any:
    """Yaw inertia about the axle midpoint, ``I_d = I_c + m d²`` (the reduced ``M̄[1, 1]``).

    Parameters
    ----------
    p : casadi SX/MX/DM or array_like
        Plant parameters (:data:`PARAMETER_NAMES`).

    Returns
    -------
    casadi expression or float
        ``inertia + mass · com_offset²`` (exactly ``inertia`` for ``com_offset = 0``).
    """
    q = PLANT_PARAMETERS.split(p)
    return q["inertia"] + q["mass"] * q["com_offset"] * q["com_offset"]


def lumped_disturbance(x: Any, p: Any, w: Any) -> Any:
    """Total disturbance x_t = −M̄⁻¹ (V̄_m V + Sᵀ(F + ε)) + a on the (v, ω) channels (:ref:`model-eso`).

    Parameters
    ----------
    x : casadi SX/MX
        State (5, :data:`STATE_NAMES`).
    p : casadi SX/MX
        Parameters (12, :data:`PARAMETER_NAMES`).
    w : casadi SX/MX
        Exogenous inputs (5, :data:`DISTURBANCE_INPUT_NAMES`).

    Returns
    -------
    casadi expression (2,)
        The accelerations the ESO must estimate (with ``d ≠ 0`` they include the
        Coriolis terms ``d ω²`` and ``−m d ω v / I_d``).
    """
    m, _inertia, _r, _b, fc, eps, vs = _split_parameters(p)
    d = PLANT_PARAMETERS.split(p)["com_offset"]
    i_d = reduced_yaw_inertia(p)
    xs, ws = PLANT_STATES.split(x), PLANT_DISTURBANCES.split(w)
    theta, v, omega = xs["theta"], xs["v"], xs["omega"]
    c, s = ca.cos(theta), ca.sin(theta)
    qdot = ca.vertcat(v * c, v * s, omega)
    friction = fc * ca.tanh(qdot / vs)
    gen = friction + eps + ca.vertcat(ws["force_x"], ws["force_y"], ws["force_theta"])
    xt_v = -(c * gen[0] + s * gen[1]) / m + d * omega * omega + ws["accel_v"]
    xt_w = -(gen[2] + m * d * omega * v) / i_d + ws["accel_omega"]
    return ca.vertcat(xt_v, xt_w)


def control_acceleration(u: Any, p: Any) -> Any:
    """Known control acceleration M̄⁻¹ B̄ τ on (v, ω).

    Parameters
    ----------
    u : casadi SX/MX/DM
        Wheel torques (2, :data:`INPUT_NAMES`).
    p : casadi SX/MX/DM
        Parameters (12, :data:`PARAMETER_NAMES`).

    Returns
    -------
    casadi expression (2,)
        ``((τ_r + τ_l)/(r m), R (τ_r − τ_l)/(r I_d))``.
    """
    m, _inertia, r, b, *_ = _split_parameters(p)
    us = PLANT_INPUTS.split(u)
    half = 0.5 * b
    return ca.vertcat(
        (us["tau_r"] + us["tau_l"]) / (r * m),
        half * (us["tau_r"] - us["tau_l"]) / (r * reduced_yaw_inertia(p)),
    )


def plant_rhs(x: Any, u: Any, p: Any, w: Any) -> Any:
    """Right-hand side ẋ of the reduced plant as a CasADi expression (5,).

    Parameters
    ----------
    x, u, p, w : casadi SX/MX
        State (5), wheel torques (2), parameters (12) and exogenous inputs (5).

    Returns
    -------
    casadi expression (5,)
        ``(v cos θ, v sin θ, ω, v̇, ω̇)``.
    """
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
        ``plant(x[5], u[2], p[12], w[5]) -> xdot[5]``.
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

    def rhs(self, x: Any, u: Any, w: Any = None, p: Any = None) -> np.ndarray:
        """Evaluate ẋ numerically (NumPy in, NumPy out).

        Parameters
        ----------
        x, u : array_like
            State (5) and wheel torques (2).
        w : array_like, optional
            Exogenous inputs (default 0).
        p : array_like, optional
            Parameters (default :attr:`p0`).

        Returns
        -------
        ndarray (5,)
            ``(ẋ, ẏ, θ̇, v̇, ω̇)``.
        """
        w = np.zeros(self.disturbances.size) if w is None else w
        p = self.p0 if p is None else p
        return np.asarray(self.f(x, u, p, w), dtype=float).ravel()


def plant_model(params: RobotParameters | None = None) -> PlantModel:
    """Build the reduced plant (d = 0 closed form) as named CasADi Functions.

    Parameters
    ----------
    params : RobotParameters, optional
        Numerical defaults; the Functions keep ``p`` symbolic so they stay tunable
        (``com_offset`` included).

    Returns
    -------
    PlantModel
        The robot's ODE ``f(x, u, p)`` (states x, y, θ, v, ω; wheel torques in), its
        disturbance Functions, layouts and parameter defaults.

    See Also
    --------
    dmeda_ctrl.models.tracking_loop.closed_loop : The plant with the tracking controller.
    dmeda_ctrl.fmu.export.export_plant_fmu : The plant as an FMU.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> plant = dc.plant_model()
    >>> plant.states.names
    ('x', 'y', 'theta', 'v', 'omega')
    >>> plant.f
    Function(...)
    """
    params = params or RobotParameters()
    x, u, p, w = PLANT_STATES.sym(), PLANT_INPUTS.sym(), PLANT_PARAMETERS.sym(), PLANT_DISTURBANCES.sym()
    f = ca.Function("plant", [x, u, p, w], [plant_rhs(x, u, p, w)], ["x", "u", "p", "w"], ["xdot"])
    dist = ca.Function(
        "lumped_disturbance", [x, p, w], [lumped_disturbance(x, p, w)], ["x", "p", "w"], ["xt"]
    )
    acc = ca.Function("control_acceleration", [u, p], [control_acceleration(u, p)], ["u", "p"], ["acc"])
    return PlantModel(f=f, disturbance=dist, control_acc=acc, params=params, parameters=params.layout())
