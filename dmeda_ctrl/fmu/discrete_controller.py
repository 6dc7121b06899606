"""A discrete ADRC controller as a Co-Simulation FMU (communication step = the sample period).

:func:`discrete_controller_spec` wraps the ``ctrl_step(state, y, r) -> (u, state_next)`` of a
:class:`~dmeda_ctrl.models.discrete_control.DiscreteController` as a discrete-time
:class:`~.spec.ModelSpec`: inputs the measurement y and the set-point r (named after the
loop's output and reference), output the command u (the control input's name), states the
controller state (``eso_z1`` …, the command history).  At a communication point the master
sets y[k] and r[k] and reads u[k] (the step's command, a direct feed-through); ``doStep(T)``
then applies the state update once with those inputs.  A communication step of m·T applies it
m times with the inputs held; any other step is an error of the FMU.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import casadi as ca

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.layouts import layout

from .build import ExportResult, export_spec
from .ode import model_spec
from .spec import ModelSpec

__all__ = ["discrete_controller_spec", "export_discrete_controller_fmu"]


def discrete_controller_spec(controller: Any, identifier: str = "dmeda_discrete_controller") -> ModelSpec:
    """The discrete-time spec of *controller* (see the module text).

    Parameters
    ----------
    controller : DiscreteController
        From :func:`~dmeda_ctrl.models.discrete_control.discretise`.
    identifier : str
        FMI model identifier.

    Returns
    -------
    ModelSpec
        With ``discrete_step``; its default experiment step is the period.

    Raises
    ------
    FMUInputError
        Not a DiscreteController, or colliding names.
    """
    from dmeda_ctrl.models.discrete_control import DiscreteController

    if not isinstance(controller, DiscreteController):
        raise FMUInputError(f"controller must be a DiscreteController, got {type(controller).__name__}")
    c = controller
    states = c.states.with_defaults(c.initial_state)
    inputs = layout("u", [(c.output, "", "measurement y[k]", 0.0), (c.reference, "", "set-point r[k]", 0.0)])
    outs = layout("y", [(c.control_input, "", "command u[k]")])
    params = layout("p", [])
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", states.size), ca.SX.sym("u", 2), ca.SX.sym("p", 0)
    cmd, nxt = c.ctrl_step(x, u[0], u[1])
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
        description=f"discrete ADRC controller, period {c.period!r} s (dmeda_ctrl); "
        + " ".join(c.describe()),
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
    controller : DiscreteController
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
