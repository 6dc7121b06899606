"""The robot's discrete DME-DA controller as a native block of a co-simulation (``cosim --period``).

:func:`sampled_controller_block` wraps the ``ctrl_step(state, y, r) -> (τ, state_next)`` of a
:class:`~dmeda_ctrl.models.discrete_robot.DiscreteDmeDa` (period T) as a discrete
:class:`~.native.NativeBlock` for a communication step h that divides T (M = T / h)::

    block state  (s, τ_held, phase)        controller state, the held torques, k mod M
    at t_j       phase = 0:  τ, s' = ctrl_step(s, y(t_j), r(t_j));  output τ, hold τ, s <- s'
                 phase > 0:  output τ_held, s unchanged
                 phase <- (phase + 1) mod M

so the controller samples the plant's measured state every M-th communication point
``t0 + kT`` and holds its torques in between (zero-order hold), as
:func:`~dmeda_ctrl.models.sampled_robot.simulate_sampled_robot` runs it against the
toolbox's own plant.  The reference sample ``r(t_j)`` is the closed loop's
(:attr:`~dmeda_ctrl.models.tracking_loop.ClosedLoop.reference`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.models.plant import PLANT_INPUTS, PLANT_STATES

from .native import NativeBlock

__all__ = ["SAMPLE_TOLERANCE", "sampled_controller_block", "steps_per_sample"]

#: Relative tolerance of ``T / h`` being a whole number.
SAMPLE_TOLERANCE = 1e-9


def steps_per_sample(period: float, step: float) -> int:
    """M = T / h, refused unless the communication step *step* divides the period.

    Parameters
    ----------
    period, step : float
        Sample period T and communication step h [s] (both > 0).

    Returns
    -------
    int
        Communication steps per sample (≥ 1).

    Raises
    ------
    FMUInputError
        ``T / h`` not a whole number ≥ 1.
    """
    m = round(period / step)
    if m < 1 or abs(m * step - period) > SAMPLE_TOLERANCE * period:
        raise FMUInputError(
            f"the communication step {step:g} s must divide --period {period:g} s (T / step = "
            f"{period / step:.6g}): the controller samples at communication points"
        )
    return int(m)


def sampled_controller_block(
    loop: Any, controller: Any, step: float, name: str = "ctrl", x0: Any = None
) -> NativeBlock:
    """The discrete DME-DA *controller* as a block sampling every ``T / step`` communication points.

    Parameters
    ----------
    loop : ClosedLoop
        The DME-DA closed loop (plant, ESO, torque actuation; no delay states): its reference
        and its initial ESO state.
    controller : DiscreteDmeDa
        From :func:`~dmeda_ctrl.models.discrete_robot.discretise_dme_da`.
    step : float
        The communication step h [s] (it must divide the controller's period).
    name : str
        Instance name.
    x0 : array-like, optional
        Closed-loop initial state (default ``loop.x0()``): the ESO part starts the discrete
        observer (``z1_v, z1_ω, z2_v, z2_ω``), the torque history starts at zero.

    Returns
    -------
    NativeBlock
        Inputs the measured plant states ``x, y, theta, v, omega``, outputs the torques
        ``tau_r, tau_l``, states the controller's, then ``tau_r_held, tau_l_held, phase``;
        ``discretization="discrete"``.

    Raises
    ------
    FMUInputError
        Not the DME-DA loop, or a step that does not divide the period.
    """
    from dmeda_ctrl.models.discrete_robot import DiscreteDmeDa

    if not isinstance(controller, DiscreteDmeDa):
        raise FMUInputError(f"controller must be a DiscreteDmeDa, got {type(controller).__name__}")
    if loop.n_core != 9 or loop.states.size != 9 or loop.options.delay_signal != "torque":
        raise FMUInputError(
            "the discrete controller replaces the DME-DA loop's controller (plant, ESO, torque "
            f"actuation, no delay states); this loop has {loop.states.size} states ({loop.controller.name})"
        )
    m = steps_per_sample(controller.period, step)
    n = controller.n_state
    x_full = loop.x0() if x0 is None else np.asarray(x0, dtype=float).ravel()
    start = np.concatenate([controller.start_state(loop.states.part(x_full, "eso")), np.zeros(3)])
    x, meas = ca.SX.sym("x", n + 3), ca.SX.sym("meas", PLANT_STATES.size)
    t, p = ca.SX.sym("t"), ca.SX.sym("p", 0)
    s, held, phase = x[:n], x[n : n + 2], x[n + 2]
    tau, s_next = controller.ctrl_step(s, meas, loop.reference.function(t))
    sample = phase < 0.5  # phase is a whole number kept as a float: 0 … M-1
    y = ca.if_else(sample, tau, held)
    nxt = ca.if_else(phase + 1.5 > m, 0.0, phase + 1.0)
    fun = ca.Function(
        "sampled_controller",
        [x, meas, t, p],
        [y, ca.vertcat(ca.if_else(sample, s_next, s), y, nxt)],
        ["x", "u", "t", "p"],
        ["y", "x_next"],
    )
    return NativeBlock(
        name,
        fun,
        inputs=PLANT_STATES.names,
        outputs=PLANT_INPUTS.names,
        states=[*controller.states.names, "tau_r_held", "tau_l_held", "phase"],
        x0=start,
        discretization="discrete",
    )
