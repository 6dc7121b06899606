"""Tracking-error models: the closed loop written in robot-frame error coordinates.

In world coordinates the tracking loop is time-varying (the reference moves).  In the
robot-frame errors e = (e_x, e_y, e_θ) (:ref:`model-controllers`) it is time-invariant whenever the
reference velocities are constant (v_r constant; ω_r = 0 for a straight line, ω_r ≠ 0
for a circle — then the error frame rotates with the robot): the unicycle error
dynamics are::

    ė_x = ω e_y − v + v_r cos e_θ,   ė_y = −ω e_x + v_r sin e_θ,   ė_θ = ω_r − ω

Here they are not typed in: they are built from the toolbox's own CasADi Functions (the
Kanayama law ``kinematic(q, ref)``, its exact rate, the ``tracking_errors`` map, the
DME-DA velocity controller, the ESO and the plant) by expressing the pose through the
errors, q = q_r − R(θ)·(e_x, e_y), θ = θ_r − e_θ, and differentiating the error map
along the motion with ``casadi.jtimes``.  Linearising at e = 0 gives

* :func:`kinematic_error_model` — kinematic loop only (V = V_c + δV, inputs δV):
  for a line, poles −k_x and the roots of s² + v_r k_θ s + v_r² k_y;
* :func:`tracking_error_model` — the full loop with velocity dynamics and ESO
  (9 states: errors, (v, ω), ESO state), inputs the exogenous disturbances ``w``.

On a circle the plant's world-frame disturbance ε_d rotates in the robot frame, so the
full loop is periodic (use ``heading`` to freeze it at one point of the circle); the
kinematic model stays exactly time-invariant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, ESOGains, KinematicGains
from dmeda_ctrl.errors import AnalysisError, ModelError
from dmeda_ctrl.layouts import Layout
from dmeda_ctrl.models.kinematic import kinematic_model
from dmeda_ctrl.models.plant import DISTURBANCE_INPUT_NAMES
from dmeda_ctrl.models.robot_loops import (
    ROBOT_LOOP_STATES,
    error_rate_function,
    pose_from_errors,
    reference_vector,
    robot_loop,
)
from dmeda_ctrl.options import require_finite

from .linearisation import LinearisationResult, linearise_function

__all__ = [
    "ERROR_STATE_NAMES",
    "TRACKING_STATE_NAMES",
    "ErrorLoop",
    "kinematic_error_function",
    "kinematic_error_model",
    "straight_line_kinematic_poles",
    "tracking_error_loop",
    "tracking_error_model",
]

ERROR_STATE_NAMES = ROBOT_LOOP_STATES.group("errors").names
TRACKING_STATE_NAMES = ROBOT_LOOP_STATES.names


def _finite(name: str, value: Any) -> float:
    return require_finite(name, value, AnalysisError)


def kinematic_error_function(
    gains: KinematicGains | None = None, v_ref: float = 0.5, omega_ref: float = 0.0, heading: float = 0.0
) -> ca.Function:
    """Nonlinear kinematic-loop error dynamics ``kinematic_error(e[3], dV[2]) -> edot[3]``.

    The robot moves with V = V_c(q, ref) + dV, V_c the Kanayama law of
    :func:`dmeda_ctrl.models.kinematic.kinematic_model`.

    Parameters
    ----------
    gains : KinematicGains, optional
        Kanayama gains (default :class:`~dmeda_ctrl.config.KinematicGains`).
    v_ref, omega_ref : float
        Constant reference velocities.
    heading : float
        Reference heading θ_r.

    Returns
    -------
    casadi.Function
        ``kinematic_error(e, dV) -> edot``.
    """
    kin = kinematic_model(gains or KinematicGains())
    ref = reference_vector(
        _finite("v_ref", v_ref), _finite("omega_ref", omega_ref), _finite("heading", heading)
    )
    e = ca.SX.sym("e", 3)
    dv = ca.SX.sym("dV", 2)
    q = pose_from_errors(e, ref)
    vel = kin.f(q, ref) + dv
    qdot = ca.vertcat(vel[0] * ca.cos(q[2]), vel[0] * ca.sin(q[2]), vel[1])
    edot = error_rate_function(kin.errors)(q, ref, qdot)
    return ca.Function("kinematic_error", [e, dv], [edot], ["e", "dV"], ["edot"])


def kinematic_error_model(
    gains: KinematicGains | None = None, v_ref: float = 0.5, omega_ref: float = 0.0, heading: float = 0.0
) -> LinearisationResult:
    """LTI kinematic-loop error model at e = 0 (inputs: velocity-tracking errors dV).

    Parameters
    ----------
    gains : KinematicGains, optional
        Kanayama gains (default: the paper's k_x = 2.8, k_y = 50, k_θ = 6.5).
    v_ref, omega_ref : float
        Constant reference velocities (ω_r = 0: straight line; ≠ 0: circle of radius v_r/ω_r).
    heading : float
        Reference heading θ_r (the model does not depend on it; kept for checks).

    Returns
    -------
    LinearisationResult
        States :data:`ERROR_STATE_NAMES`, inputs ``dv, domega``.
    """
    f = kinematic_error_function(gains, v_ref, omega_ref, heading)
    return linearise_function(
        f,
        {"e": np.zeros(3), "dV": np.zeros(2)},
        states="e",
        inputs=("dV",),
        state_names=ERROR_STATE_NAMES,
        input_names=("dv", "domega"),
    )


def straight_line_kinematic_poles(gains: KinematicGains, v_ref: float) -> np.ndarray:
    """Closed form: −k_x and the roots of s² + v_r k_θ s + v_r² k_y (sorted by real part).

    Parameters
    ----------
    gains : KinematicGains
        Kanayama gains.
    v_ref : float
        Reference speed on the line.

    Returns
    -------
    ndarray of complex
        The kinematic loop's poles on a straight line: the cross-check of the linearised
        model.
    """
    v = _finite("v_ref", v_ref)
    poles = np.concatenate(([-gains.kx + 0j], np.roots([1.0, v * gains.ktheta, v * v * gains.ky])))
    return poles[np.lexsort((poles.imag, poles.real))]


@dataclass(frozen=True)
class ErrorLoop:
    """The robot's tracking loop in error coordinates, the plant parameters bound.

    Attributes
    ----------
    f : casadi.Function
        ``tracking_error(x, w[5]) -> xdot``, x = :attr:`states`.
    x0 : numpy.ndarray
        Steady state on the reference: e = 0, V = (v_r, ω_r), z = (V, x_t).
    config : Config
        Configuration used (robot parameters are also the controller's nominal ones).
    v_ref, omega_ref, heading : float
        Reference velocities and the heading at which the loop is frozen.
    open_f : casadi.Function
        ``tracking_error_open(x, tau_p, w) -> (xdot, tau_c)``: the loop broken at the wheel
        torques.
    input_matrix : numpy.ndarray
        Nominal ∂(M̄⁻¹B̄τ)/∂τ (2×2).
    outer_loop : bool
        Whether the kinematic loop is closed.
    state_names : tuple of str
        The names of x (:attr:`states`).
    states : Layout
        The state layout (groups ``errors`` with the outer loop, ``velocity``, ``eso``).
    """

    f: ca.Function
    x0: np.ndarray
    config: Config
    v_ref: float
    omega_ref: float
    heading: float
    open_f: ca.Function | None = None
    input_matrix: np.ndarray | None = None
    outer_loop: bool = True
    state_names: tuple[str, ...] = TRACKING_STATE_NAMES
    states: Layout = ROBOT_LOOP_STATES


def tracking_error_loop(
    config: Config | None = None,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    heading: float = 0.0,
    eso: ESOGains | None = None,
    controller: str = "dme-da",
    outer_loop: bool = True,
) -> ErrorLoop:
    """The robot's loop of :func:`~dmeda_ctrl.models.robot_loops.robot_loop`, the plant parameters bound.

    Plant + Kanayama law + velocity controller + ESO in error coordinates, assembled by
    :func:`~dmeda_ctrl.models.robot_loops.robot_loop` (which see); here the plant
    parameters are bound to the configuration's robot (the controller's nominal model),
    so the Functions take ``(x, w)`` and CasADi folds the parameters into constants. The
    ESO is fed the nominal control acceleration M̄⁻¹B̄τ of the commanded torque and the
    measured velocities; the velocity controller gets V̇_c from the exact kinematic rate. With
    ``outer_loop=False`` the kinematic law is replaced by the constant command
    V_c = (v_r, ω_r) and the pose is frozen on the reference (the velocity loops alone, 6
    states). Actuator delay, saturation and measurement noise are off (they are not
    smooth/LTI).

    Parameters
    ----------
    config : Config, optional
        Robot (incl. ``com_offset``) and gains (default configuration).
    v_ref, omega_ref, heading : float
        Reference velocities and the heading at which the loop is frozen.
    eso : ESOGains, optional
        Observer gains (default ``config.eso``).
    controller : str
        A static velocity controller of the registry (``"dme-da"``).
    outer_loop : bool
        Keep the kinematic law closed (9 states; else the 6 of the velocity loops).

    Returns
    -------
    ErrorLoop
        The loop in error coordinates, whose equilibrium is zero error.

    Raises
    ------
    AnalysisError
        A non-finite reference, or a controller with internal states.
    """
    try:
        loop = robot_loop(
            config, v_ref, omega_ref, heading, eso, outer_loop=outer_loop, controller=controller
        )
    except ModelError as exc:
        raise AnalysisError(str(exc)) from exc
    p = ca.DM(loop.p0)
    x, w, tau_p = loop.states.sym(), ca.SX.sym("w", loop.inputs.size), ca.SX.sym("tau_p", 2)
    f = ca.Function("tracking_error", [x, w], [loop.f(x, w, p)], ["x", "w"], ["xdot"])
    xdot, tau_c = loop.cut(x, tau_p, w, p)
    open_f = ca.Function(
        "tracking_error_open", [x, tau_p, w], [xdot, tau_c], ["x", "tau_p", "w"], ["xdot", "tau_c"]
    )
    return ErrorLoop(
        f=f,
        x0=loop.x0,
        config=loop.config,
        v_ref=loop.v_ref,
        omega_ref=loop.omega_ref,
        heading=loop.heading,
        open_f=open_f,
        input_matrix=loop.input_matrix,
        outer_loop=loop.outer_loop,
        state_names=loop.states.names,
        states=loop.states,
    )


def tracking_error_model(
    config: Config | None = None,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    heading: float = 0.0,
    eso: ESOGains | None = None,
    controller: str = "dme-da",
    check_equilibrium: bool = True,
) -> LinearisationResult:
    """LTI model of the full tracking loop (errors, velocities, ESO) at its steady state.

    Inputs are the exogenous disturbance inputs ``w`` of the plant (generalised forces
    and added accelerations); outputs are the 9 states.

    Parameters
    ----------
    config : Config, optional
        Robot and gains (default configuration).
    v_ref, omega_ref, heading : float
        Operating point (as :func:`tracking_error_loop`).
    eso : ESOGains, optional
        Observer gains (default ``config.eso``).
    controller : str
        Static velocity controller name.
    check_equilibrium : bool
        Raise when the assembled steady state is not an equilibrium.

    Returns
    -------
    LinearisationResult
        A, B, C, D with the state names, at zero error.

    Raises
    ------
    AnalysisError
        The assembled steady state is not an equilibrium (|ẋ| > 1e-8), which would mean
        the models are inconsistent (only checked when ``check_equilibrium``).
    """
    loop = tracking_error_loop(config, v_ref, omega_ref, heading, eso, controller)
    lin = linearise_function(
        loop.f,
        {"x": loop.x0, "w": np.zeros(5)},
        states="x",
        inputs=("w",),
        state_names=TRACKING_STATE_NAMES,
        input_names=DISTURBANCE_INPUT_NAMES,
    )
    if check_equilibrium and np.abs(lin.residual).max() > 1e-8:
        raise AnalysisError(
            f"the steady state of the tracking loop is not an equilibrium "
            f"(max |xdot| = {np.abs(lin.residual).max():.3g})"
        )
    return lin


def describe(model: LinearisationResult) -> dict[str, Any]:
    """Short summary (eigenvalues) of an error model, for reports."""
    return {"states": list(model.state_names), "eigenvalues": model.eigenvalues}
