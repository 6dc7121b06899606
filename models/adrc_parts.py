"""The parts of an ADRC loop on their own: the plant's input layout and the controller alone.

An :class:`~.adrc.ADRCLoop` is one ``f(x, u, p)`` over ``x = (plant states, ESO states)``
and ``u = (r, other plant inputs)``.  For export and co-simulation the pieces are needed
separately:

* :func:`plant_inputs` — the plant's own input layout (the loop inputs after the
  reference, with the control input back at its place), found from the loop's
  ``control`` Function (the one entry that depends on the state);
* :func:`controller_alone` — the ADRC controller as an ``ode``: states the ESO's, inputs
  ``(y, r)`` (the measured output and the set-point), output the command ``u``; built from
  the loop's own Functions (not a second copy of the control law), after checking that
  the ESO and the command see the plant only through ``y``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, layout

from .adrc import ADRCLoop

__all__ = ["plant_inputs", "control_index", "ControllerAlone", "controller_alone"]


def control_index(loop: ADRCLoop) -> int:
    """Index of the control input in the plant's input vector.

    Parameters
    ----------
    loop : ADRCLoop

    Returns
    -------
    int
        The entry of ``loop.control(x, u, p)`` that depends on the state.

    Raises
    ------
    ModelError
        No entry depends on the state.
    """
    x, u, p = loop.states.sym(), loop.inputs.sym(), loop.parameters.sym()
    uplant = loop.control(x, u, p)
    for k in range(uplant.numel()):
        if ca.depends_on(uplant[k], x):
            return k
    raise ModelError("the loop's control input does not depend on its state")


def plant_inputs(loop: ADRCLoop) -> Layout:
    """The plant's input layout of an ADRC loop.

    Parameters
    ----------
    loop : ADRCLoop

    Returns
    -------
    Layout
        ``u``: the loop's inputs after the reference with the control input (named and
        with the unit of :attr:`~.adrc.ADRCLoop.output_layout`'s entry) at its index.
    """
    c = control_index(loop)
    others = list(loop.inputs.signals[1:])
    return layout("u", [*others[:c], loop.output_layout.signals[1], *others[c:]])


@dataclass(frozen=True, eq=False)
class ControllerAlone:
    """The ADRC controller of a loop as an ``ode`` with named signals.

    Attributes
    ----------
    ode : casadi.Function
        ``adrc_controller(x, u, p) -> zdot``: x the ESO states, ``u = (y, r)``, p empty.
    outputs : casadi.Function
        ``adrc_command(x, u, p) -> u_c`` (one scalar).
    states, inputs, parameters, output_layout : Layout
        Names: the ESO states, ``(<output>, <output>_ref)``, none, ``(<control input>,)``.
    x0, u0 : ndarray
        Start values at the loop's operating point (when given to :func:`controller_alone`).
    """

    ode: ca.Function
    outputs: ca.Function
    states: Layout
    inputs: Layout
    parameters: Layout
    output_layout: Layout
    x0: np.ndarray
    u0: np.ndarray


def controller_alone(
    loop: ADRCLoop, x0: np.ndarray | None = None, u0: np.ndarray | None = None
) -> ControllerAlone:
    """Cut the ADRC controller out of its loop.

    Parameters
    ----------
    loop : ADRCLoop
        The closed loop.
    x0, u0 : ndarray, optional
        The loop's operating point (state, inputs); default :meth:`~.adrc.ADRCLoop.x0` and
        the input layout's defaults.

    Returns
    -------
    ControllerAlone
        The controller as an ``ode`` with named states, inputs (the measured output
        first) and outputs.

    Raises
    ------
    ModelError
        The ESO or the command depends on plant states other than the output, on inputs
        other than the reference, or on parameters.
    """
    if not isinstance(loop, ADRCLoop):
        raise ModelError("the controller alone exists for an ADRC loop (a model closed by --output/--b0/...)")
    a, b = loop.states.groups["eso"]
    j = loop.states.index(loop.output)
    x, u, p = loop.states.sym(), loop.inputs.sym(), loop.parameters.sym()
    xdot, command = loop.f(x, u, p), loop.outputs(x, u, p)[1]
    z, y, r = ca.SX.sym("z", b - a), ca.SX.sym("y"), ca.SX.sym("r")
    seen = ca.vertcat(xdot[a:b], command)
    others = [x[i] for i in range(loop.states.size) if i != j and not a <= i < b]
    checks = (
        ("plant states other than the output", others),
        ("inputs other than the reference", [u[i] for i in range(1, u.numel())]),
        ("parameters", [p] if p.numel() else []),
    )
    for what, sym in checks:
        if sym and ca.depends_on(seen, ca.vertcat(*sym)):
            raise ModelError(f"the controller of this loop depends on {what}: it cannot run alone")
    full = ca.vertcat(*[y if i == j else (z[i - a] if a <= i < b else 0) for i in range(loop.states.size)])
    uin = ca.vertcat(r, ca.SX.zeros(u.numel() - 1))
    subs = ca.substitute([seen], [x, u, p], [full, uin, ca.DM.zeros(p.numel())])[0]
    xs, us, ps = ca.SX.sym("x", b - a), ca.SX.sym("u", 2), ca.SX.sym("p", 0)
    rates, cmd = ca.substitute([subs[: b - a], subs[b - a]], [z, y, r], [xs, us[0], us[1]])
    names = ["x", "u", "p"]
    ode = ca.Function("adrc_controller", [xs, us, ps], [rates], names, ["xdot"])
    outputs = ca.Function("adrc_command", [xs, us, ps], [cmd], names, ["y"])
    out = loop.states.signals[j]
    x_start = loop.x0() if x0 is None else np.asarray(x0, dtype=float)
    u_start = loop.inputs.defaults if u0 is None else np.asarray(u0, dtype=float)
    return ControllerAlone(
        ode=ode,
        outputs=outputs,
        states=layout("x", loop.states.signals[a:b]),
        inputs=layout("u", [(out.name, out.unit, "measured output"), loop.inputs.signals[0]]),
        parameters=layout("p", []),
        output_layout=layout("y", [loop.output_layout.signals[1]]),
        x0=np.asarray(x_start[a:b], dtype=float),
        u0=np.array([x_start[j], u_start[0]], dtype=float),
    )
