"""The paper's robot as a closed loop of the common loop protocol (``--model robot``).

:func:`robot_loop` assembles plant + Kanayama law + DME-DA velocity controller + ESO in the
robot-frame tracking errors about a constant reference (v_r, ω_r) frozen at one heading —
the time-invariant loop the analysis linearises — and returns it as a :class:`RobotLoop`
with the protocol every command reads (:data:`~.entry.LOOP_PROTOCOL`):

* ``f(x, u, p) -> xdot``: the closed loop; ``u`` are the plant's exogenous disturbance
  inputs ``w`` (:data:`~.plant.PLANT_DISTURBANCES`), ``p`` the plant parameters
  (:data:`~dmeda_ctrl.config.ROBOT_PARAMETER_LAYOUT`, defaults from the configuration);
* ``cut(x, tau_p, u, p) -> (xdot, tau_c)``: the loop broken at the wheel torques — the
  plant is driven by ``tau_p``, the controller computes ``tau_c`` and its ESO sees that
  commanded torque (through the controller's nominal model);
* ``outputs(x, u, p) -> y``: the velocities and the commanded torques.

The controller and its ESO keep the *nominal* parameters of the configuration (they are
designed for them); ``p`` changes the plant only.  With ``outer_loop=False`` (the default)
the kinematic law is replaced by the constant command V_c = (v_r, ω_r) and the pose is
frozen on the reference: the states are the velocities and the ESO (6); with
``outer_loop=True`` the tracking errors (e_x, e_y, e_θ) come first (9 states).  The
operating point is the steady state on the reference: zero error, V = (v_r, ω_r), the ESO
on V with the true lumped disturbance as its estimate.

The error-coordinate construction (the pose expressed through the errors,
q = q_r − R(θ)·(e_x, e_y), θ = θ_r − e_θ, and the error rate by ``casadi.jtimes``) is also
the kinematic error model's; :func:`dmeda_ctrl.analysis.error_models.tracking_error_loop`
is this loop with the plant parameters bound to the configuration's (the one assembly).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, ESOGains, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, layout
from dmeda_ctrl.options import require_finite

from .eso import ESO_STATES, eso_model
from .kinematic import kinematic_model, reference_rate
from .plant import PLANT_DISTURBANCES, PLANT_INPUTS, plant_model
from .velocity import get_velocity_controller

__all__ = [
    "RobotLoop",
    "robot_loop",
    "ROBOT_LOOP_STATES",
    "ROBOT_LOOP_OUTPUTS",
    "reference_vector",
    "pose_from_errors",
    "error_rate_function",
    "static_velocity_controller",
    "steady_state",
]

_ERRORS = layout(
    "errors",
    [
        ("e_x", "m", "along-track error in the robot frame"),
        ("e_y", "m", "cross-track error in the robot frame"),
        ("e_theta", "rad", "heading error"),
    ],
)
_VELOCITY = layout(
    "velocity",
    [("v", "m/s", "forward velocity"), ("omega", "rad/s", "yaw rate")],
)

#: States of the full tracking loop (``outer_loop=True``): groups ``errors``, ``velocity``, ``eso``.
ROBOT_LOOP_STATES = Layout.concat("x", errors=_ERRORS, velocity=_VELOCITY, eso=ESO_STATES)
#: States of the velocity loops alone (pose frozen): groups ``velocity``, ``eso``.
_VELOCITY_LOOP_STATES = Layout.concat("x", velocity=_VELOCITY, eso=ESO_STATES)
#: Outputs of :attr:`RobotLoop.outputs`: the velocities and the commanded wheel torques.
ROBOT_LOOP_OUTPUTS = layout(
    "y",
    [
        ("v", "m/s", "forward velocity"),
        ("omega", "rad/s", "yaw rate"),
        ("tau_r", "N.m", "commanded right wheel torque"),
        ("tau_l", "N.m", "commanded left wheel torque"),
    ],
)


def reference_vector(v_ref: float, omega_ref: float, heading: float) -> ca.DM:
    """The constant reference ``(0, 0, heading, v_r, ω_r, 0, 0)`` (:data:`~.kinematic.REFERENCE_LAYOUT`).

    Parameters
    ----------
    v_ref, omega_ref, heading : float
        Reference velocities and heading.

    Returns
    -------
    casadi.DM
        The 7-vector the kinematic Functions take.
    """
    return ca.DM([0.0, 0.0, heading, v_ref, omega_ref, 0.0, 0.0])


def pose_from_errors(e: Any, ref: Any) -> Any:
    """Pose q whose robot-frame errors w.r.t. *ref* are *e* (inverse of ``tracking_errors``).

    Parameters
    ----------
    e : casadi expression (3,)
        ``(e_x, e_y, e_θ)``.
    ref : casadi expression (7,)
        The reference.

    Returns
    -------
    casadi expression (3,)
        ``(x, y, θ)``.
    """
    theta = ref[2] - e[2]
    c, s = ca.cos(theta), ca.sin(theta)
    dx = c * e[0] - s * e[1]
    dy = s * e[0] + c * e[1]
    return ca.vertcat(ref[0] - dx, ref[1] - dy, theta)


def error_rate_function(errors: ca.Function) -> ca.Function:
    """ė = ∂E/∂q q̇ + ∂E/∂ref ṙef for the error map E = errors(q, ref).

    Parameters
    ----------
    errors : casadi.Function
        ``tracking_errors(q, ref) -> e``.

    Returns
    -------
    casadi.Function
        ``error_rate(q, ref, qdot) -> edot``.
    """
    q = ca.SX.sym("q", 3)
    ref = ca.SX.sym("ref", 7)
    qdot = ca.SX.sym("qdot", 3)
    e = errors(q, ref)
    edot = ca.jtimes(e, q, qdot) + ca.jtimes(e, ref, reference_rate(ref))
    return ca.Function("error_rate", [q, ref, qdot], [edot], ["q", "ref", "qdot"], ["edot"])


def static_velocity_controller(name: str, config: Config, error: type[Exception] = ModelError) -> Any:
    """The velocity controller *name*; the error-coordinate loop needs a static one (no states).

    Parameters
    ----------
    name : str
        A registered velocity controller.
    config : Config
        The configuration it is built for.
    error : type of Exception
        Raised for a controller with internal states.

    Returns
    -------
    VelocityControllerModel
        The controller.
    """
    ctrl = get_velocity_controller(name, config)
    if ctrl.n_states:
        raise error(
            f"controller {name!r} has internal states; the error model supports static velocity controllers (dme-da)"
        )
    return ctrl


def steady_state(
    plant: Any, p: ca.DM, v_ref: float, omega_ref: float, heading: float
) -> tuple[np.ndarray, np.ndarray]:
    """Steady state on the reference and the nominal input matrix ∂(M̄⁻¹B̄τ)/∂τ.

    Parameters
    ----------
    plant : PlantModel
        The plant.
    p : casadi.DM
        Its parameters.
    v_ref, omega_ref, heading : float
        The reference.

    Returns
    -------
    (ndarray, ndarray)
        The 9 states (e = 0, V = V_r, z = (V_r, x_t)) and the 2×2 input matrix.
    """
    tau0 = ca.SX.sym("tau", 2)
    jac = ca.Function("m", [tau0], [ca.jacobian(plant.control_acc(tau0, p), tau0)])
    macc = np.asarray(ca.densify(jac(ca.DM.zeros(2))), dtype=float)
    xt = np.asarray(
        plant.disturbance(ca.vertcat(0.0, 0.0, heading, v_ref, omega_ref), p, ca.DM.zeros(5)), dtype=float
    ).ravel()
    return np.array([0.0, 0.0, 0.0, v_ref, omega_ref, v_ref, omega_ref, xt[0], xt[1]]), macc


@dataclass(frozen=True, eq=False)
class RobotLoop:
    """The robot's tracking loop about a straight line or circle, as a protocol loop.

    Attributes
    ----------
    f : casadi.Function
        ``robot_loop(x, u, p) -> xdot`` (``u``: the disturbance inputs ``w``).
    cut : casadi.Function
        ``robot_loop_cut(x, tau_p, u, p) -> (xdot, tau_c)``: broken at the wheel torques.
    outputs : casadi.Function
        ``robot_loop_outputs(x, u, p) -> y`` (:data:`ROBOT_LOOP_OUTPUTS`).
    states, inputs, parameters, output_layout : Layout
        Names of x (groups ``errors`` with the outer loop, ``velocity``, ``eso``), u, p
        (defaults: the configuration's robot) and y.
    x0, u0 : numpy.ndarray
        The steady state on the reference and zero disturbance inputs.
    input_matrix : numpy.ndarray
        Nominal ∂(M̄⁻¹B̄τ)/∂τ (2×2): the acceleration coordinates a = M τ of the cut.
    config : Config
        The configuration (robot = the controller's nominal parameters, gains).
    eso : ESOGains
        Observer gains.
    v_ref, omega_ref, heading : float
        The reference and the heading the loop is frozen at.
    outer_loop : bool
        Whether the kinematic loop is closed (else the pose is frozen).
    controller : str
        The static velocity controller.
    control_inputs : tuple of str
        The cut channels, ``("tau_r", "tau_l")``.
    references : tuple of str
        The loop inputs that are set-points: none (the reference is the frozen (v_r, ω_r);
        the inputs ``u`` are disturbances), so the common responses have no set-point step.
    """

    f: ca.Function
    cut: ca.Function
    outputs: ca.Function
    states: Layout
    inputs: Layout
    parameters: Layout
    output_layout: Layout
    x0: np.ndarray
    u0: np.ndarray
    input_matrix: np.ndarray
    config: Config
    eso: ESOGains
    v_ref: float
    omega_ref: float
    heading: float
    outer_loop: bool
    controller: str = "dme-da"
    control_inputs: tuple[str, ...] = PLANT_INPUTS.names
    references: tuple[str, ...] = ()

    @property
    def p0(self) -> np.ndarray:
        """The parameter vector of the operating point (the layout's defaults)."""
        return self.parameters.defaults


def _check_reference(v_ref: Any, omega_ref: Any, heading: Any) -> tuple[float, float, float]:
    return (
        require_finite("v_ref", v_ref, ModelError),
        require_finite("omega_ref", omega_ref, ModelError),
        require_finite("heading", heading, ModelError),
    )


def robot_loop(
    config: Config | None = None,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    heading: float = 0.0,
    eso: ESOGains | None = None,
    outer_loop: bool = False,
    controller: str = "dme-da",
) -> RobotLoop:
    """The robot's closed loop about the reference (v_r, ω_r) at *heading*.

    Parameters
    ----------
    config : Config, optional
        Robot (the plant's parameter defaults and the controller's nominal model) and gains
        (default configuration).
    v_ref, omega_ref, heading : float
        Reference velocities (ω_r = 0: a straight line) and the heading the loop is frozen at.
    eso : ESOGains, optional
        Observer gains (default ``config.eso``).
    outer_loop : bool
        Close the kinematic loop (9 states); default: the velocity loops alone, the pose
        frozen on the reference (6 states).
    controller : str
        A static velocity controller of the registry (``"dme-da"``).

    Returns
    -------
    RobotLoop
        The loop, its cut at the wheel torques and its operating point.

    Raises
    ------
    ModelError
        A non-finite reference, or a controller with internal states.

    Examples
    --------
    >>> from dmeda_ctrl.models.robot_loops import robot_loop
    >>> loop = robot_loop(v_ref=0.5)
    >>> loop.states.names
    ('v', 'omega', 'z1_v', 'z1_omega', 'z2_v', 'z2_omega')
    >>> loop.control_inputs, robot_loop(outer_loop=True).states.size
    (('tau_r', 'tau_l'), 9)
    """
    config = config or default_config()
    gains = eso or config.eso
    v_ref, omega_ref, heading = _check_reference(v_ref, omega_ref, heading)
    kin = kinematic_model(config.kinematic)
    ctrl = static_velocity_controller(controller, config)
    obs = eso_model(gains)
    plant = plant_model(config.robot)
    p_nom = ca.DM(plant.p0)
    ref = reference_vector(v_ref, omega_ref, heading)
    states = ROBOT_LOOP_STATES if outer_loop else _VELOCITY_LOOP_STATES
    params = config.robot.layout()
    x, w, p, tau_p = states.sym(), PLANT_DISTURBANCES.sym(ca.SX, "u"), params.sym(), ca.SX.sym("tau_p", 2)
    vel, z = states.part(x, "velocity"), states.part(x, "eso")
    if outer_loop:
        q = pose_from_errors(states.part(x, "errors"), ref)
        vc, dvc = kin.f(q, ref), kin.rate(q, vel, ref)
    else:  # the velocity loops alone: constant command, the pose frozen on the reference
        q = pose_from_errors(ca.DM.zeros(3), ref)
        vc, dvc = ca.vertcat(v_ref, omega_ref), ca.DM.zeros(2)
    tau_c = ctrl.function(ca.SX(0, 1), vel, vc, dvc, z, ca.DM(ctrl.p0))[0]
    zdot = obs.f(z, vel, plant.control_acc(tau_c, p_nom))  # the ESO sees the commanded torque

    def rhs(tau: Any) -> Any:
        xdot_plant = plant.f(ca.vertcat(q, vel), tau, p, w)
        if not outer_loop:
            return ca.vertcat(xdot_plant[3:5], zdot)
        edot = error_rate_function(kin.errors)(q, ref, xdot_plant[0:3])
        return ca.vertcat(edot, xdot_plant[3:5], zdot)

    f = ca.Function("robot_loop", [x, w, p], [rhs(tau_c)], ["x", "u", "p"], ["xdot"])
    cut = ca.Function(
        "robot_loop_cut", [x, tau_p, w, p], [rhs(tau_p), tau_c], ["x", "tau_p", "u", "p"], ["xdot", "tau_c"]
    )
    outputs = ca.Function("robot_loop_outputs", [x, w, p], [ca.vertcat(vel, tau_c)], ["x", "u", "p"], ["y"])
    x9, macc = steady_state(plant, p_nom, v_ref, omega_ref, heading)
    return RobotLoop(
        f=f,
        cut=cut,
        outputs=outputs,
        states=states,
        inputs=PLANT_DISTURBANCES.renamed("u", "disturbance input"),
        parameters=params,
        output_layout=ROBOT_LOOP_OUTPUTS,
        x0=x9[[ROBOT_LOOP_STATES.index(n) for n in states.names]],
        u0=np.zeros(PLANT_DISTURBANCES.size),
        input_matrix=macc,
        config=config,
        eso=gains,
        v_ref=v_ref,
        omega_ref=omega_ref,
        heading=heading,
        outer_loop=bool(outer_loop),
        controller=controller,
    )
