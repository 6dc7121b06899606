"""The toolbox's own models as :class:`~.spec.ModelSpec` objects (users of :func:`.ode.model_spec`).

- :func:`plant_spec`: the differential-drive robot; inputs the wheel torques and the
  exogenous disturbances (``PLANT_INPUTS`` + ``PLANT_DISTURBANCES``), states
  ``PLANT_STATES``, tunable parameters ``PLANT_PARAMETERS`` (whatever that layout holds).
- :func:`closed_loop_spec`: plant + ESO + kinematic and dynamic controllers + reference,
  no inputs, the closed loop's state and parameter layouts, outputs
  ``CLOSED_LOOP_OUTPUTS`` plus :data:`TRACKING_OUTPUTS`.
- :func:`controller_spec`: the DME-DA controller cut out of the closed loop
  (``ClosedLoop.core``): inputs the measured plant state, states the ESO (and controller)
  states, outputs the commanded torques ``tau_r``, ``tau_l``, the position error, the
  reference and the tracking errors; the gains are the tunable parameters.

Names, units and descriptions all come from the models' layouts.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.layouts import Layout, Signal, layout
from dmeda_ctrl.models.plant import plant_model
from dmeda_ctrl.models.tracking_loop import CLOSED_LOOP_OUTPUTS, ClosedLoop

from .ode import model_spec
from .spec import ModelSpec

__all__ = [
    "plant_spec",
    "closed_loop_spec",
    "controller_spec",
    "plant_input_layout",
    "TRACKING_OUTPUTS",
    "CONTROLLER_GAIN_GROUPS",
]

#: Outputs computed for the FMUs beyond the closed loop's own output signals.
TRACKING_OUTPUTS = layout(
    "tracking",
    [
        ("position_error", "m", "distance between the robot and the reference position"),
        ("disturbance_estimate_error_v", "m/s2", "ESO disturbance estimate z2_v minus the true xt_v"),
        (
            "disturbance_estimate_error_omega",
            "rad/s2",
            "ESO disturbance estimate z2_omega minus the true xt_omega",
        ),
    ],
)
#: Parameter groups of the closed loop that the controller FMU exposes (its gains).
CONTROLLER_GAIN_GROUPS = ("kinematic", "eso", "controller")


def plant_input_layout() -> Layout:
    """Inputs of the plant FMU: the wheel torques, then the exogenous disturbances.

    Returns
    -------
    Layout
        Groups ``control`` (``PLANT_INPUTS``) and ``disturbance`` (``PLANT_DISTURBANCES``).
    """
    plant = plant_model()
    return Layout.concat("u", control=plant.inputs, disturbance=plant.disturbances)


def plant_spec(
    params: RobotParameters | None = None,
    initial_state: Any = (0.0, 0.0, 0.0, 0.0, 0.0),
    identifier: str = "dmeda_robot",
) -> ModelSpec:
    """The robot plant as a :class:`ModelSpec`.

    Parameters
    ----------
    params : RobotParameters, optional
        Defaults of the tunable parameters.
    initial_state : array_like
        Start values of the states (``PLANT_STATES`` order).
    identifier : str
        FMI model identifier.

    Returns
    -------
    ModelSpec
        What :func:`~.export.export_plant_fmu` compiles.
    """
    plant = plant_model(params or RobotParameters())
    inputs = plant_input_layout()
    x, u, p = plant.states.sym(), inputs.sym(), plant.parameters.sym()
    xdot = plant.f(x, inputs.part(u, "control"), p, inputs.part(u, "disturbance"))
    ode = ca.Function("plant_ode", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])
    return model_spec(
        ode,
        states=plant.states.with_defaults(np.asarray(initial_state, dtype=float)),
        inputs=inputs,
        parameters=plant.parameters,
        identifier=identifier,
        description="Differential-drive inspection robot plant (dmeda_ctrl)",
    )


def _stop_time(loop: ClosedLoop, stop_time: float | None) -> float:
    if stop_time is not None:
        return float(stop_time)
    t_end = loop.reference.t_end
    return float(t_end) if t_end is not None else loop.t0 + 20.0


def _position_error(ref: Any, pose: Any) -> Any:
    return ca.sqrt((ref[0] - pose[0]) ** 2 + (ref[1] - pose[1]) ** 2)


def closed_loop_spec(
    loop: ClosedLoop,
    identifier: str = "dmeda_closed_loop",
    x0: Any = None,
    stop_time: float | None = None,
) -> ModelSpec:
    """The DME-DA closed loop (plant + ESO + controllers + reference) as a :class:`ModelSpec`.

    Parameters
    ----------
    loop : ClosedLoop
        The symbolic closed loop (a table reference is compiled into the FMU).
    identifier : str
        FMI model identifier.
    x0 : array_like, optional
        Start values of the states (default ``loop.x0()``).
    stop_time : float, optional
        Default experiment stop time (default: end of a table reference, else t0 + 20 s).

    Returns
    -------
    ModelSpec
        No inputs; every closed-loop parameter (plant parameters and gains) is tunable.
    """
    t, x, u, p = ca.SX.sym("t"), loop.states.sym(), ca.SX.sym("u", 0), loop.parameters.sym()
    ode = ca.Function("closed_loop_ode", [t, x, u, p], [loop.f(x, t, p)], ["t", "x", "u", "p"], ["xdot"])
    outs = dict(zip(loop.outputs.name_out(), loop.outputs(x, t, p, ca.SX.zeros(2))))
    pose = loop.states.part(x, "plant")[0:2]
    y = ca.vertcat(
        *[outs[g] for g in CLOSED_LOOP_OUTPUTS.groups],
        _position_error(outs["ref"], pose),
        outs["z2"] - outs["xt"],
    )
    names = Layout.concat("y", CLOSED_LOOP_OUTPUTS, TRACKING_OUTPUTS)
    out_fn = ca.Function("closed_loop_y", [t, x, u, p], [y], ["t", "x", "u", "p"], ["y"])
    desc = (
        f"DME-DA closed loop (plant + ESO + kinematic and dynamic controllers) tracking the "
        f"'{loop.reference.name}' reference (dmeda_ctrl)"
    )
    return model_spec(
        ode,
        states=loop.states.with_defaults(loop.x0() if x0 is None else np.asarray(x0, dtype=float)),
        inputs=[],
        parameters=loop.parameters,
        outputs=(out_fn, names),
        identifier=identifier,
        description=desc,
        start_time=loop.t0,
        stop_time=_stop_time(loop, stop_time),
    )


def _controller_layouts(loop: ClosedLoop) -> tuple[Layout, Layout, Layout, Layout]:
    """(measurement inputs, controller states, gains, outputs) of the controller FMU."""
    meas = loop.states.group("plant").renamed("u")
    states = Layout.concat("x", **{g: loop.states.group(g) for g in ("eso", "controller")})
    gains = Layout.concat("p", **{g: loop.parameters.group(g) for g in CONTROLLER_GAIN_GROUPS})
    tau = [Signal(s.name, s.unit, f"commanded {s.description}") for s in plant_model().inputs]
    outputs = Layout.concat(
        "y",
        tau=layout("tau", tau),
        tracking=layout("tracking", [TRACKING_OUTPUTS.signal("position_error")]),
        ref=CLOSED_LOOP_OUTPUTS.group("ref"),
        vc=CLOSED_LOOP_OUTPUTS.group("vc"),
        e=CLOSED_LOOP_OUTPUTS.group("e"),
    )
    return meas, states, gains, outputs


def controller_spec(
    loop: ClosedLoop,
    identifier: str = "dmeda_controller",
    stop_time: float | None = None,
) -> ModelSpec:
    """The DME-DA controller (Kanayama law + dynamic controller + ESO + reference) as a spec.

    Cut out of ``loop.core`` (the measured plant state replaces the plant's states; without
    delay the signal received equals the signal sent).

    Parameters
    ----------
    loop : ClosedLoop
        A closed loop without actuation delay; its reference is compiled into the FMU.
    identifier : str
        FMI model identifier.
    stop_time : float, optional
        Default experiment stop time (default as :func:`closed_loop_spec`).

    Returns
    -------
    ModelSpec
        Inputs ``x, y, theta, v, omega`` (measured), states the ESO (and controller)
        states, outputs ``tau_r, tau_l`` (commanded, saturated), ``position_error``, the
        reference and the tracking errors; parameters the kinematic, ESO and controller gains.

    Raises
    ------
    FMUInputError
        The loop models an actuation delay, or its controller reads plant parameters.
    """
    if loop.n_states != loop.n_core:
        raise FMUInputError(
            "loop: the controller FMU has no actuation-delay model; build the closed loop with delay = 0"
        )
    meas, states, gains, outputs = _controller_layouts(loop)
    t, xc, m, k = ca.SX.sym("t"), states.sym(), meas.sym(), gains.sym()
    plant_p = ca.SX.sym("p_plant", loop.parameters.group("plant").size)
    parts = {"plant": plant_p, **{g: gains.part(k, g) for g in CONTROLLER_GAIN_GROUPS}}
    p = ca.vertcat(*[parts[g] for g in loop.parameters.groups])
    xk, noise = ca.vertcat(m, xc), ca.SX.zeros(2)
    _, sent = loop.core(xk, t, p, noise, ca.SX.zeros(loop.delay_width))
    xdot, _ = loop.core(xk, t, p, noise, sent)
    outs = dict(zip(loop.core_outputs.name_out(), loop.core_outputs(xk, t, p, noise, sent)))
    xc_dot = xdot[meas.size :]
    y = ca.vertcat(outs["tau"], _position_error(outs["ref"], m), outs["ref"], outs["vc"], outs["e"])
    if ca.depends_on(ca.vertcat(xc_dot, y), plant_p):
        raise FMUInputError(f"loop: controller {loop.controller.name!r} reads the plant parameters")
    ode = ca.Function("controller_ode", [t, xc, m, k], [xc_dot], ["t", "x", "u", "p"], ["xdot"])
    out_fn = ca.Function("controller_y", [t, xc, m, k], [y], ["t", "x", "u", "p"], ["y"])
    x0 = loop.x0()[meas.size : loop.n_core]
    return model_spec(
        ode,
        states=states.with_defaults(x0),
        inputs=meas.with_defaults(loop.x0()[: meas.size]),
        parameters=gains,
        outputs=(out_fn, outputs),
        identifier=identifier,
        description=(
            f"DME-DA tracking controller (Kanayama law + dynamic controller + ESO) with the "
            f"'{loop.reference.name}' reference (dmeda_ctrl)"
        ),
        start_time=loop.t0,
        stop_time=_stop_time(loop, stop_time),
    )
