"""The closed loop's signal flow as CasADi expressions, and the Padé model of a delay.

:func:`pade_delay` is the continuous model of a pure delay on a vector signal; the private
builders below turn a configuration, reference, disturbance, velocity controller and
:class:`~.tracking_loop_layouts.ClosedLoopOptions` into the named Functions of
:class:`~.tracking_loop.ClosedLoop` (``f``, ``f_noisy``, ``outputs``, ``core``,
``core_outputs``): ``_signal_graph`` wires every closed-loop signal over the core states
(the module docstring of :mod:`.tracking_loop` shows the flow), ``_loop_functions`` closes it
with the Padé states or cuts the delayed signal open.  :func:`~.tracking_loop.closed_loop`
calls them; :func:`pade_delay` is also importable from :mod:`.tracking_loop`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from dmeda_ctrl.config import Config
from dmeda_ctrl.layouts import Layout

from .disturbance import DisturbanceSpec
from .eso import ESO_STATES, eso_rhs
from .kinematic import kinematic_law, kinematic_rate, tracking_errors
from .plant import PLANT_STATES, PlantModel, control_acceleration
from .reference import Reference
from .tracking_loop_layouts import ESO_PARAMETERS, OUTPUT_NAMES, ClosedLoopOptions
from .velocity import VelocityControllerModel

__all__ = ["pade_delay"]


def pade_delay(signal: Any, xd: Any, delay: float, order: int = 2) -> tuple[Any, Any]:
    """Padé approximant of a pure delay on each entry of a vector signal.

    Parameters
    ----------
    signal : casadi expression (n,)
        Delay input (e.g. the commanded torque).
    xd : casadi expression (n·order,)
        Delay states, per channel ``order`` consecutive entries.
    delay : float
        T > 0 [s].
    order : int
        1: ``G = (1 − sT/2)/(1 + sT/2)``; 2: ``(1 − sT/2 + s²T²/12)/(1 + sT/2 + s²T²/12)``.

    Returns
    -------
    (delayed, xd_dot) : casadi expressions (n,), (n·order,)
        The delayed signal and the derivatives of the delay states, in terms of the signal
        and those states.
    """
    outs, rates = [], []
    for i in range(signal.numel()):
        u = signal[i]
        if order == 1:
            xi = xd[i]
            outs.append(2.0 * xi - u)
            rates.append(2.0 / delay * (u - xi))
        else:
            a, b = 0.5 * delay, delay * delay / 12.0
            x1, x2 = xd[2 * i], xd[2 * i + 1]
            outs.append(u - 2.0 * a * x2)
            rates += [x2, (u - x1 - a * x2) / b]
    return ca.vertcat(*outs), ca.vertcat(*rates)


def _kinematic_functions() -> tuple[ca.Function, ca.Function]:
    q, ref, vel, k = ca.SX.sym("q", 3), ca.SX.sym("ref", 7), ca.SX.sym("V", 2), ca.SX.sym("k", 3)
    law = ca.Function("kinematic_p", [q, ref, k], [kinematic_law(q, ref, k[0], k[1], k[2])])
    rate = ca.Function("kinematic_rate_p", [q, vel, ref, k], [kinematic_rate(q, vel, ref, k[0], k[1], k[2])])
    return law, rate


#: ``signals(x_core, delayed_in=None) -> (ẋ_core, delayed signal, outputs)`` (see :func:`_signal_graph`).
_Signals = Callable[..., tuple[Any, Any, list[Any]]]


def _signal_graph(
    config: Config,
    reference: Reference,
    dist: DisturbanceSpec,
    ctrl: VelocityControllerModel,
    options: ClosedLoopOptions,
    plant: PlantModel,
    core_states: Layout,
    parameters: Layout,
    symbols: tuple[Any, Any, Any],
) -> _Signals:
    """The closed-loop signal flow over the symbols ``(t, p, noise)``, as a function of the core states."""
    t, p, noise = symbols
    law, rate = _kinematic_functions()
    ref = reference.function(t)
    w = dist.profile.function(t)
    p_nominal = ca.DM(config.robot.as_vector())
    alpha = 1.0 if config.eso.is_linear else config.eso.alpha
    pp, kin, kc = (parameters.part(p, g) for g in ("plant", "kinematic", "controller"))
    beta = ESO_PARAMETERS.split(parameters.part(p, "eso"))
    lim = options.torque_limit
    on_command = options.delay_signal == "command"

    def signals(xk: Any, delayed_in: Any = None) -> tuple[Any, Any, list[Any]]:
        """Every closed-loop signal for core states *xk* and the delayed signal's output."""
        xp, z, xc = (core_states.part(xk, g) for g in ("plant", "eso", "controller"))
        q, vel = PLANT_STATES.part(xp, "pose"), PLANT_STATES.part(xp, "velocity")
        y = vel * (1 + noise)
        vc = law(q, ref, kin)
        dvc = rate(q, y, ref, kin)
        vc_u, dvc_u = (
            (delayed_in[0:2], delayed_in[2:4]) if on_command and delayed_in is not None else (vc, dvc)
        )
        z_ctrl = z if options.use_eso else ca.SX.zeros(4)
        tau_raw, xc_dot = ctrl.function(xc, y, vc_u, dvc_u, z_ctrl, kc)
        tau = tau_raw if lim is None else ca.fmin(ca.fmax(tau_raw, -lim), lim)
        tau_applied = delayed_in if (delayed_in is not None and not on_command) else tau
        tau_eso = tau if options.eso_input == "commanded" else tau_applied
        zdot = eso_rhs(
            z,
            y,
            control_acceleration(tau_eso, p_nominal),
            beta["eso_beta1"],
            beta["eso_beta2"],
            alpha,
            config.eso.delta,
        )
        xdot = ca.vertcat(plant.f(xp, tau_applied, pp, w), zdot, xc_dot)
        out = [
            ref,
            vc,
            dvc,
            tau,
            tau_applied,
            ESO_STATES.part(z, "z2"),
            plant.disturbance(xp, pp, w),
            tracking_errors(q, ref),
        ]
        return xdot, ca.vertcat(vc, dvc) if on_command else tau, out

    return signals


def _loop_functions(
    signals: _Signals,
    x: Any,
    symbols: tuple[Any, Any, Any],
    n_core: int,
    width: int,
    options: ClosedLoopOptions,
) -> dict[str, ca.Function]:
    """The named Functions of :class:`~.tracking_loop.ClosedLoop` (``f``, ``f_noisy``, ``outputs``, ``core``, ``core_outputs``)."""
    t, p, noise = symbols
    xk = x[:n_core]
    if x.numel() > n_core:
        _, d_out, _ = signals(xk)  # the delayed signal never depends on its own delayed copy
        d_in, xd_dot = pade_delay(d_out, x[n_core:], options.delay, options.pade_order)
        xdot_core, _, outs = signals(xk, d_in)
        xdot = ca.vertcat(xdot_core, xd_dot)
    else:
        xdot, _, outs = signals(xk)

    f_noisy = ca.Function("closed_loop_noisy", [x, t, p, noise], [xdot], ["x", "t", "p", "noise"], ["xdot"])
    f = ca.Function(
        "closed_loop", [x, t, p], [ca.substitute(xdot, noise, ca.SX.zeros(2))], ["x", "t", "p"], ["xdot"]
    )
    outputs = ca.Function(
        "closed_loop_outputs", [x, t, p, noise], outs, ["x", "t", "p", "noise"], list(OUTPUT_NAMES)
    )
    x_core, d_sym = ca.SX.sym("x_core", n_core), ca.SX.sym("delayed_in", width)
    core_xdot, core_d, core_outs = signals(x_core, d_sym)
    core_names = ["x_core", "t", "p", "noise", "delayed_in"]
    core = ca.Function(
        "closed_loop_core",
        [x_core, t, p, noise, d_sym],
        [core_xdot, core_d],
        core_names,
        ["xdot", "delayed_out"],
    )
    core_outputs = ca.Function(
        "closed_loop_core_outputs", [x_core, t, p, noise, d_sym], core_outs, core_names, list(OUTPUT_NAMES)
    )
    return dict(f=f, f_noisy=f_noisy, core=core, core_outputs=core_outputs, outputs=outputs)
