"""What goes into an FMU: the variables and the CasADi model function.

A :class:`ModelSpec` is the FMI-independent description of an exported model:
continuous states (exported as outputs with ``initial="exact"``, so their start values are
settable), inputs, tunable parameters, calculated outputs and one CasADi Function

``eval(t, x, u, p) -> (xdot, y)``

from which both the FMI 3.0 Model Exchange and the FMI 2.0 Co-Simulation binaries are
generated. Value references are fixed by the layout (see ``c/dmeda_core.h``): 0 = time,
then states, state derivatives, inputs, parameters, calculated outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ModelError

__all__ = [
    "FMUVariable",
    "ModelSpec",
    "model_spec",
    "plant_spec",
    "closed_loop_spec",
    "PLANT_INPUT_NAMES",
    "CLOSED_LOOP_OUTPUT_NAMES",
]

#: Inputs of the plant FMU: the wheel torques, then the exogenous disturbances (default 0).
PLANT_INPUT_NAMES = ("tau_r", "tau_l", "force_x", "force_y", "force_theta", "accel_v", "accel_omega")

_PLANT_DESCRIPTIONS = {
    "x": "position x of the axle midpoint [m]",
    "y": "position y of the axle midpoint [m]",
    "theta": "heading [rad]",
    "v": "forward velocity [m/s]",
    "omega": "yaw rate [rad/s]",
    "tau_r": "right wheel torque [N.m]",
    "tau_l": "left wheel torque [N.m]",
    "force_x": "extra generalised disturbance force along x [N] (added to disturbance_x)",
    "force_y": "extra generalised disturbance force along y [N] (added to disturbance_y)",
    "force_theta": "extra disturbance torque [N.m] (added to disturbance_theta)",
    "accel_v": "extra acceleration disturbance on v [m/s2]",
    "accel_omega": "extra acceleration disturbance on omega [rad/s2]",
    "mass": "robot mass m [kg]",
    "inertia": "yaw inertia I [kg.m2]",
    "wheel_radius": "wheel radius r [m]",
    "track_width": "distance b between the wheels [m]",
    "friction_x": "Coulomb friction level along x [N]",
    "friction_y": "Coulomb friction level along y [N]",
    "friction_theta": "Coulomb friction level in yaw [N.m]",
    "disturbance_x": "constant external disturbance along x [N]",
    "disturbance_y": "constant external disturbance along y [N]",
    "disturbance_theta": "constant external disturbance torque [N.m]",
    "friction_smoothing": "velocity scale v_s of the tanh friction law [m/s]",
}


@dataclass(frozen=True)
class FMUVariable:
    """One scalar Float64 variable of an exported FMU."""

    name: str
    start: float = 0.0
    description: str = ""


@dataclass(frozen=True)
class ModelSpec:
    """FMI-independent description of a model to export.

    Attributes
    ----------
    identifier : str
        Model identifier (C identifier; also the shared-library name).
    description : str
        One-line description written into ``modelDescription.xml``.
    states, inputs, parameters, outputs : tuple of FMUVariable
        Continuous states (with start values), inputs, tunable parameters, calculated outputs.
    function : casadi.Function
        ``eval(t, x, u, p) -> (xdot, y)``.
    stop_time, start_time : float
        Default experiment stop and start time [s].
    """

    identifier: str
    description: str
    states: tuple[FMUVariable, ...]
    inputs: tuple[FMUVariable, ...]
    parameters: tuple[FMUVariable, ...]
    outputs: tuple[FMUVariable, ...]
    function: ca.Function
    stop_time: float = 10.0
    start_time: float = 0.0

    def __post_init__(self) -> None:
        if not self.identifier.isidentifier():
            raise ModelError(f"FMU model identifier must be a C identifier, got {self.identifier!r}")
        names = [v.name for v in self.variables()]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ModelError(f"duplicate FMU variable names: {', '.join(dupes)}")
        for v in self.variables():
            if not math.isfinite(v.start):
                raise ModelError(f"start value of FMU variable {v.name!r} is not finite")
        f = self.function
        sizes = [f.size1_in(i) * f.size2_in(i) for i in range(f.n_in())]
        want = [1, len(self.states), len(self.inputs), len(self.parameters)]
        if f.n_in() != 4 or sizes != want:
            raise ModelError(
                f"model function must take (t[1], x[{want[1]}], u[{want[2]}], p[{want[3]}]), "
                f"got inputs of sizes {sizes}"
            )
        if f.n_out() != 2 or f.numel_out(0) != len(self.states) or f.numel_out(1) != len(self.outputs):
            raise ModelError(f"model function must return (xdot[{len(self.states)}], y[{len(self.outputs)}])")

    def variables(self) -> tuple[FMUVariable, ...]:
        """States, inputs, parameters and outputs (derivatives and time excluded)."""
        return self.states + self.inputs + self.parameters + self.outputs

    # value-reference layout (mirrors c/dmeda_core.h)
    @property
    def vr_states(self) -> int:
        """Value reference of the first state."""
        return 1

    @property
    def vr_derivatives(self) -> int:
        """Value reference of the first state derivative."""
        return 1 + len(self.states)

    @property
    def vr_inputs(self) -> int:
        """Value reference of the first input."""
        return 1 + 2 * len(self.states)

    @property
    def vr_parameters(self) -> int:
        """Value reference of the first parameter."""
        return self.vr_inputs + len(self.inputs)

    @property
    def vr_outputs(self) -> int:
        """Value reference of the first calculated output."""
        return self.vr_parameters + len(self.parameters)

    @property
    def n_values(self) -> int:
        """Length of the value array (time included)."""
        return self.vr_outputs + len(self.outputs)

    def start_vector(self) -> list[float]:
        """Start values of the whole value array, indexed by value reference."""
        values = [0.0] * self.n_values
        for base, group in (
            (self.vr_states, self.states),
            (self.vr_inputs, self.inputs),
            (self.vr_parameters, self.parameters),
        ):
            for i, v in enumerate(group):
                values[base + i] = float(v.start)
        return values


def model_spec(
    identifier: str,
    description: str,
    states,
    inputs,
    parameters,
    outputs,
    function: ca.Function,
    stop_time: float = 10.0,
    start_time: float = 0.0,
) -> ModelSpec:
    """Build a :class:`ModelSpec` from ``(name, start, description)`` tuples or FMUVariables."""

    def conv(items):
        return tuple(v if isinstance(v, FMUVariable) else FMUVariable(*v) for v in items)

    return ModelSpec(
        identifier,
        description,
        conv(states),
        conv(inputs),
        conv(parameters),
        conv(outputs),
        function,
        stop_time,
        start_time,
    )


def plant_spec(params: RobotParameters | None = None, initial_state=(0.0, 0.0, 0.0, 0.0, 0.0)) -> ModelSpec:
    """The plant of DESIGN.md §3/§9 as a :class:`ModelSpec`.

    Inputs ``tau_r``, ``tau_l`` and the exogenous disturbances of
    :data:`PLANT_INPUT_NAMES` (all default 0); states ``x, y, theta, v, omega``;
    tunable parameters ``RobotParameters.PARAMETER_NAMES`` with the defaults of *params*.
    """
    from dmeda_ctrl.models.plant import STATE_NAMES, plant_model

    params = params or RobotParameters()
    plant = plant_model(params)
    if len(initial_state) != len(STATE_NAMES):
        raise ModelError(f"initial_state needs {len(STATE_NAMES)} values, got {len(initial_state)}")
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", len(STATE_NAMES))
    u = ca.SX.sym("u", len(PLANT_INPUT_NAMES))
    p = ca.SX.sym("p", len(RobotParameters.PARAMETER_NAMES))
    xdot = plant.f(x, u[0:2], p, u[2:7])
    f = ca.Function("dmeda_eval", [t, x, u, p], [xdot, ca.SX(0, 1)], ["t", "x", "u", "p"], ["xdot", "y"])
    d = _PLANT_DESCRIPTIONS
    return model_spec(
        "dmeda_robot",
        "Differential-drive inspection robot plant (dmeda_ctrl, DESIGN.md section 3)",
        [(n, float(s), d[n]) for n, s in zip(STATE_NAMES, initial_state)],
        [(n, 0.0, d[n]) for n in PLANT_INPUT_NAMES],
        [(n, float(v), d[n]) for n, v in zip(RobotParameters.PARAMETER_NAMES, params.as_vector())],
        [],
        f,
    )


#: Calculated outputs of the closed-loop FMU (the states, incl. z2_v/z2_omega, are outputs too).
CLOSED_LOOP_OUTPUT_NAMES = (
    "x_r",
    "y_r",
    "theta_r",
    "v_r",
    "omega_r",
    "position_error",
    "e_x",
    "e_y",
    "e_theta",
    "v_c",
    "omega_c",
    "tau_r",
    "tau_l",
    "xt_v",
    "xt_omega",
    "disturbance_estimate_error_v",
    "disturbance_estimate_error_omega",
)

_CL_DESCRIPTIONS = {
    "z1_v": "ESO estimate of v [m/s]",
    "z1_omega": "ESO estimate of omega [rad/s]",
    "z2_v": "ESO estimate of the lumped disturbance on v [m/s2]",
    "z2_omega": "ESO estimate of the lumped disturbance on omega [rad/s2]",
    "x_r": "reference x [m]",
    "y_r": "reference y [m]",
    "theta_r": "reference heading [rad]",
    "v_r": "reference forward velocity [m/s]",
    "omega_r": "reference yaw rate [rad/s]",
    "position_error": "distance between robot and reference position [m]",
    "e_x": "longitudinal tracking error in the robot frame [m]",
    "e_y": "lateral tracking error in the robot frame [m]",
    "e_theta": "heading error [rad]",
    "v_c": "kinematic velocity command [m/s]",
    "omega_c": "kinematic yaw-rate command [rad/s]",
    "xt_v": "true lumped disturbance on v [m/s2]",
    "xt_omega": "true lumped disturbance on omega [rad/s2]",
    "disturbance_estimate_error_v": "z2_v - xt_v [m/s2]",
    "disturbance_estimate_error_omega": "z2_omega - xt_omega [rad/s2]",
    "kx": "kinematic gain k_x [1/s]",
    "ky": "kinematic gain k_y [1/m2]",
    "ktheta": "kinematic gain k_theta [1/m]",
    "eso_beta1": "ESO gain beta1 [1/s]",
    "eso_beta2": "ESO gain beta2 [1/s2]",
    "kv": "velocity-loop gain k_v [1/s]",
    "komega": "yaw-rate-loop gain k_omega [1/s]",
    "tau_r": "commanded right wheel torque [N.m]",
    "tau_l": "commanded left wheel torque [N.m]",
}


def closed_loop_spec(
    loop, identifier: str = "dmeda_closed_loop", x0=None, stop_time: float | None = None
) -> ModelSpec:
    """The DME-DA closed loop (plant + ESO + controllers + reference) as a :class:`ModelSpec`.

    Parameters
    ----------
    loop : dmeda_ctrl.models.closed_loop.ClosedLoop
        The symbolic closed loop (its reference, a table for planned trajectories, is
        compiled into the FMU).
    x0 : array-like, optional
        Start values of the states (default ``loop.x0()``).
    stop_time : float, optional
        Default experiment stop time (default: end of a table reference, else 20 s).

    The FMU has no inputs; every closed-loop parameter (plant parameters and the
    controller/observer gains, :attr:`ClosedLoop.parameter_names`) is tunable.
    """
    x0 = loop.x0() if x0 is None else x0
    if len(x0) != loop.n_states:
        raise ModelError(f"x0 needs {loop.n_states} values, got {len(x0)}")
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", loop.n_states)
    u = ca.SX.sym("u", 0)
    p = ca.SX.sym("p", len(loop.parameter_names))
    xdot = loop.f(x, t, p)
    ref, vc, _dvc, tau, _tau_applied, z2, xt, e = loop.outputs(x, t, p, ca.SX.zeros(2))
    pos_err = ca.sqrt((ref[0] - x[0]) ** 2 + (ref[1] - x[1]) ** 2)
    y = ca.vertcat(ref[0:5], pos_err, e, vc, tau, xt, z2 - xt)
    f = ca.Function("dmeda_eval", [t, x, u, p], [xdot, y], ["t", "x", "u", "p"], ["xdot", "y"])
    d = {**_PLANT_DESCRIPTIONS, **_CL_DESCRIPTIONS}
    t0 = float(loop.t0)
    t_end = loop.reference.t_end
    stop = float(stop_time) if stop_time is not None else (float(t_end) if t_end is not None else t0 + 20.0)
    states = [(n, float(v), d.get(n, "")) for n, v in zip(loop.state_names, x0)]
    params = [(n, float(v), d.get(n, "")) for n, v in zip(loop.parameter_names, loop.p0)]
    outputs = [(n, 0.0, d.get(n, "")) for n in CLOSED_LOOP_OUTPUT_NAMES]
    desc = (
        f"DME-DA closed loop (plant + ESO + kinematic and dynamic controllers) tracking the "
        f"'{loop.reference.name}' reference (dmeda_ctrl)"
    )
    return model_spec(identifier, desc, states, [], params, outputs, f, stop_time=stop, start_time=t0)
