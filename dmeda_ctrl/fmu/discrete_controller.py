"""A discrete controller as a Co-Simulation FMU (communication step = the sample period).

:func:`discrete_controller_spec` wraps the ``ctrl_step(state, y, r) -> (u, state_next)`` of a
:class:`~dmeda_ctrl.models.discrete_control.DiscreteController` (an ADRC loop's) or of the
robot's :class:`~dmeda_ctrl.models.discrete_robot.DiscreteDmeDa` as a discrete-time
:class:`~.spec.ModelSpec`: inputs the measurement y and the set-point r, output the command u,
states the controller state (``eso_z1`` …, the command history).  An ADRC loop's signals are
named after its output, reference and control input; the robot's are the plant states
``x, y, theta, v, omega``, the reference ``x_r … domega_r`` (``REFERENCE_LAYOUT``) and the
torques ``tau_r, tau_l`` (the names of the robot's plant FMU, so the two connect by name but
for the pose: connect the plant's outputs to the controller's inputs).  At a communication point the master
sets y[k] and r[k] and reads u[k] (the step's command, a direct feed-through); ``doStep(T)``
then applies the state update once with those inputs.  A communication step of m·T applies it
m times with the inputs held; any other step is an error of the FMU.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.layouts import Layout, layout

from .build import ExportResult, export_spec
from .ode import model_spec
from .spec import ModelSpec

__all__ = [
    "discrete_controller_spec",
    "export_discrete_controller_fmu",
    "loop_discrete_controller",
    "robot_discrete_controller",
]


def _signals(controller: Any) -> tuple[Layout, Layout]:
    """The FMU's inputs ``(y, r)`` and output ``u`` of *controller*; :class:`FMUInputError` otherwise."""
    from dmeda_ctrl.models.discrete_control import DiscreteController
    from dmeda_ctrl.models.discrete_robot import DiscreteDmeDa

    if isinstance(controller, DiscreteController):
        c = controller
        inputs = layout(
            "u", [(c.output, "", "measurement y[k]", 0.0), (c.reference, "", "set-point r[k]", 0.0)]
        )
        return inputs, layout("y", [(c.control_input, "", "command u[k]")])
    if isinstance(controller, DiscreteDmeDa):
        from dmeda_ctrl.models.plant import PLANT_INPUTS, PLANT_STATES
        from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

        measured = [(s.name, s.unit, f"measured {s.description} y[k]", 0.0) for s in PLANT_STATES.signals]
        ref = [(s.name, s.unit, f"{s.description} r[k]", 0.0) for s in REFERENCE_LAYOUT.signals]
        outs = [(s.name, s.unit, f"{s.description} command u[k]") for s in PLANT_INPUTS.signals]
        return layout("u", [*measured, *ref]), layout("y", outs)
    raise FMUInputError(
        f"controller must be a DiscreteController or DiscreteDmeDa, got {type(controller).__name__}"
    )


def robot_discrete_controller(
    period: float,
    method: str = "zoh",
    form: str = "predictive",
    *,
    reference: Any = "circle",
    config: Any = None,
    delay_samples: int = 0,
) -> Any:
    """The robot's discrete DME-DA started as ``dmeda track --period T`` starts it.

    :func:`~dmeda_ctrl.models.discrete_robot.discretise_dme_da` with the initial state of
    :func:`~dmeda_ctrl.models.sampled_robot.simulate_sampled_robot`: the ESO at the closed
    loop's start (``z1`` = the reference velocities at t0, ``z2 = 0``), an empty torque history.

    Parameters
    ----------
    period : float
        Sample period T [s].
    method, form : str
        ESO discretisation.
    reference : str or Reference
        ``"line"``, ``"circle"`` (default) or a reference file: its start sets the ESO's.
    config : Config, optional
        Gains and nominal parameters (default configuration).
    delay_samples : int
        Computation delay N [samples].

    Returns
    -------
    DiscreteDmeDa
        The controller at period T (step function, observers, limits) whose ``initial_state`` is
        the closed loop's ESO start followed by a zero torque history of *delay_samples* steps.

    Raises
    ------
    ModelError
        A ``fal`` ESO, bad period, method, form or delay; a bad reference.
    """
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da
    from dmeda_ctrl.models.tracking_loop import closed_loop

    ctrl = discretise_dme_da(period, method, form, config=config, delay_samples=delay_samples)
    loop = closed_loop(config, reference)
    start = ctrl.start_state(loop.states.part(loop.x0(), "eso"))
    return dataclasses.replace(ctrl, initial_state=start)


def loop_discrete_controller(
    ml: Any, period: float, method: str = "zoh", form: str = "predictive", *, delay_samples: int = 0
) -> Any:
    """The discrete controller of a resolved ``--model`` started as ``dmeda track --model … --period T`` starts it.

    :func:`~dmeda_ctrl.models.discrete_control.discretise` of the ADRC loop, its state
    started at the loop's operating point (the ESO's part of ``ml.x0``), as
    :func:`~dmeda_ctrl.models.sampled_loop.simulate_sampled_loop` starts it.

    Parameters
    ----------
    ml : ModelLoop
        From :func:`~dmeda_ctrl.models.entry.resolve_model` (an ADRC loop; not the robot:
        :func:`robot_discrete_controller`).
    period : float
        Sample period T [s].
    method, form : str
        ESO discretisation.
    delay_samples : int
        Computation delay N [samples].

    Returns
    -------
    DiscreteController
        The controller at period T with the operating point's observer state.

    Raises
    ------
    FMUInputError
        The loop is not an ADRC loop.
    ModelError
        A bad period, method, form or delay.
    """
    from dmeda_ctrl.models.adrc import ADRCLoop
    from dmeda_ctrl.models.discrete_control import discretise

    if not isinstance(ml.loop, ADRCLoop):
        raise FMUInputError(
            f"{ml.name}: --period discretises an ADRC loop's controller; this loop is not one"
        )
    ctrl = discretise(ml.loop, period, method, form, delay_samples=delay_samples)
    n_plant = ml.loop.states.group("plant").size
    x0 = np.asarray(ml.x0, dtype=float)  # a loop closed here always has its operating point
    return dataclasses.replace(ctrl, initial_state=ctrl.state_from_observer(x0[n_plant:]))


def discrete_controller_spec(controller: Any, identifier: str = "dmeda_discrete_controller") -> ModelSpec:
    """The discrete-time spec of *controller* (see the module text).

    Parameters
    ----------
    controller : DiscreteController or DiscreteDmeDa
        From :func:`~dmeda_ctrl.models.discrete_control.discretise` or
        :func:`~dmeda_ctrl.models.discrete_robot.discretise_dme_da`.
    identifier : str
        FMI model identifier.

    Returns
    -------
    ModelSpec
        With ``discrete_step``; its default experiment step is the period.

    Raises
    ------
    FMUInputError
        Not a discrete controller, or colliding names.
    """
    inputs, outs = _signals(controller)
    c = controller
    states = c.states.with_defaults(c.initial_state)
    params = layout("p", [])
    ny = c.ctrl_step.numel_in(1)
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", states.size), ca.SX.sym("p", 0)
    u = ca.SX.sym("u", inputs.size)
    cmd, nxt = c.ctrl_step(x, u[:ny], u[ny:])
    ode = ca.Function(
        "controller_hold", [t, x, u, p], [ca.SX.zeros(states.size)], ["t", "x", "u", "p"], ["xdot"]
    )
    out = ca.Function("controller_u", [t, x, u, p], [cmd], ["t", "x", "u", "p"], ["y"])
    step = ca.Function("controller_step", [x, u, p], [nxt], ["x", "u", "p"], ["x_next"])
    spec = model_spec(
        ode,
        states=states,
        inputs=inputs,
        parameters=params,
        outputs=(out, outs),
        identifier=identifier,
        description=f"discrete controller, period {c.period!r} s (dmeda_ctrl); " + " ".join(c.describe()),
    )
    return dataclasses.replace(spec, discrete_step=step)


def export_discrete_controller_fmu(
    controller: Any,
    path: str | os.PathLike[str],
    fmi: Any = 2,
    identifier: str = "dmeda_discrete_controller",
    validate: bool = True,
) -> ExportResult:
    """Export *controller* as a Co-Simulation FMU whose period is the communication step.

    Parameters
    ----------
    controller : DiscreteController or DiscreteDmeDa
        The discrete controller.
    path : path
        Target ``.fmu`` file (written atomically).
    fmi : {2, 3}
        FMI version.
    identifier : str
        FMI model identifier.
    validate : bool
        Run FMPy's validation.

    Returns
    -------
    ExportResult
        The FMU's path, FMI version, variables, fixed step (the period) and the
        validation's problems (none when it passed).

    Raises
    ------
    FMUInputError
        Bad controller, FMI version or path.
    FMUError
        Generation, compilation or validation failed.
    """
    spec = discrete_controller_spec(controller, identifier)
    return export_spec(
        spec,
        path,
        fmi=fmi,
        kind="controller",
        fixed_step=controller.period,
        validate=validate,
        interface="cs",
    )
