"""The DME-DA closed loop assembled symbolically: plant + ESO + kinematic + velocity controller.

State ``x`` (see :attr:`ClosedLoop.state_names`)::

    x = (x, y, theta, v, omega,                 plant (5)
         z1_v, z1_omega, z2_v, z2_omega,        ESO (4)
         <controller states>,                   VelocityControllerModel.state_names
         <delay states>)                        Padé states, only when options.delay > 0

Parameters ``p`` (see :attr:`ClosedLoop.parameter_names`)::

    p = (mass, ..., com_offset,                 plant (12, RobotParameters order)
         kx, ky, ktheta,                        kinematic gains
         eso_beta1, eso_beta2,                  ESO gains (both channels)
         <controller parameters>)               e.g. kv, komega for DME-DA

Signal flow inside ``f(x, t, p)``::

    ref = reference(t);  w = disturbance(t);  y = V ⊙ (1 + noise)
    V_c = kinematic(q, ref);  V̇_c = kinematic_rate(q, y, ref)
    τ   = sat(velocity_controller(xc, y, V_c, V̇_c, z or 0, k))
    ż   = eso(z, y, M̄_nom⁻¹ B̄_nom τ)           (commanded τ, or the applied one: eso_input)
    ẋ_plant = plant(x_plant, τ_applied, p_plant, w)

``τ_applied = τ`` without delay; with ``options.delay = T > 0`` (on the torque, or on the
kinematic command with ``delay_signal="command"``) the continuous model uses a
Padé approximant of ``e^{−sT}`` per delayed channel (order ``options.pade_order``; order 2:
``ξ̈ b + ξ̇ a + ξ = τ``, ``τ_applied = τ − 2a ξ̇``, ``a = T/2``, ``b = T²/12``), while the
fixed-step simulator can instead apply the exact delay with a shift register on
:attr:`ClosedLoop.core` (see :mod:`.simulation`).  Measurement noise enters through the extra
``noise`` input (2, multiplicative factors) of :attr:`ClosedLoop.f_noisy`; ``f`` has it at 0.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import POSITIVE_MINIMUM, Config, ESOGains, KinematicGains, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, layout
from dmeda_ctrl.options import require_finite, require_nonnegative, require_positive
from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

from .disturbance import DisturbanceProfile, DisturbanceSpec, disturbance_from_spec
from .dme_da import dme_da_controller
from .eso import ESO_STATES, eso_rhs
from .kinematic import kinematic_law, kinematic_rate, tracking_errors
from .plant import PLANT_STATES, PlantModel, control_acceleration, plant_model
from .reference import Reference, circle_reference, reference_from_spec
from .velocity import VelocityControllerModel, get_velocity_controller

__all__ = [
    "ClosedLoopOptions",
    "ClosedLoop",
    "closed_loop",
    "KINEMATIC_PARAM_NAMES",
    "ESO_PARAM_NAMES",
    "KINEMATIC_PARAMETERS",
    "ESO_PARAMETERS",
    "CLOSED_LOOP_OUTPUTS",
    "OUTPUT_NAMES",
    "DELAYED_SIGNALS",
    "pade_delay",
]

#: Gains of the kinematic law (closed-loop parameters; positive, as a configuration's).
KINEMATIC_PARAMETERS = layout(
    "kinematic",
    [
        ("kx", "1/s", "kinematic gain k_x", KinematicGains().kx, POSITIVE_MINIMUM),
        ("ky", "1/m2", "kinematic gain k_y", KinematicGains().ky, POSITIVE_MINIMUM),
        ("ktheta", "1/m", "kinematic gain k_theta", KinematicGains().ktheta, POSITIVE_MINIMUM),
    ],
)
#: Gains of the ESO (both channels; closed-loop parameters; positive, as a configuration's).
ESO_PARAMETERS = layout(
    "eso",
    [
        ("eso_beta1", "1/s", "ESO gain beta1", ESOGains().beta1, POSITIVE_MINIMUM),
        ("eso_beta2", "1/s2", "ESO gain beta2", ESOGains().beta2, POSITIVE_MINIMUM),
    ],
)
KINEMATIC_PARAM_NAMES = KINEMATIC_PARAMETERS.names
ESO_PARAM_NAMES = ESO_PARAMETERS.names
#: Channels of the signal an actuation delay acts on (ClosedLoopOptions.delay_signal).
DELAYED_SIGNALS = {"torque": ("tau_r", "tau_l"), "command": ("vc_v", "vc_omega", "dvc_v", "dvc_omega")}
#: The signals of :attr:`ClosedLoop.outputs`: one group per output of the Function.
CLOSED_LOOP_OUTPUTS = Layout.concat(
    "y",
    ref=REFERENCE_LAYOUT,
    vc=layout(
        "vc",
        [("v_c", "m/s", "kinematic velocity command"), ("omega_c", "rad/s", "kinematic yaw-rate command")],
    ),
    dvc=layout(
        "dvc",
        [
            ("dv_c", "m/s2", "rate of the velocity command"),
            ("domega_c", "rad/s2", "rate of the yaw-rate command"),
        ],
    ),
    tau=layout(
        "tau",
        [
            ("tau_r_cmd", "N.m", "commanded right wheel torque"),
            ("tau_l_cmd", "N.m", "commanded left wheel torque"),
        ],
    ),
    tau_applied=layout(
        "tau_applied",
        [("tau_r", "N.m", "applied right wheel torque"), ("tau_l", "N.m", "applied left wheel torque")],
    ),
    z2=layout(
        "z2",
        [
            ("z2_v_est", "m/s2", "ESO estimate of the lumped disturbance on v"),
            ("z2_omega_est", "rad/s2", "ESO estimate of the lumped disturbance on omega"),
        ],
    ),
    xt=layout(
        "xt",
        [
            ("xt_v", "m/s2", "true lumped disturbance on v"),
            ("xt_omega", "rad/s2", "true lumped disturbance on omega"),
        ],
    ),
    e=layout(
        "e",
        [
            ("e_x", "m", "longitudinal tracking error in the robot frame"),
            ("e_y", "m", "lateral tracking error in the robot frame"),
            ("e_theta", "rad", "heading error"),
        ],
    ),
)
#: Outputs of :attr:`ClosedLoop.outputs` (in order).
OUTPUT_NAMES = tuple(CLOSED_LOOP_OUTPUTS.groups)


@dataclass(frozen=True)
class ClosedLoopOptions:
    """Options of the closed loop (all off by default).

    Parameters
    ----------
    torque_limit : float or None
        Symmetric wheel-torque saturation |τ_i| ≤ limit [N·m] (applied to the command,
        before the delay; the ESO sees the saturated torque). ``None``: no limit.
    delay : float
        Actuation delay T ≥ 0 [s] between the commanded and the applied torque.
    pade_order : int
        Order (1 or 2) of the Padé approximant representing the delay in the continuous
        model :attr:`ClosedLoop.f`.
    noise : float
        Multiplicative uniform measurement noise on (v, ω): ``y = V ⊙ (1 + n)``,
        ``n ~ U(−noise, noise)`` per channel, drawn once per fixed step (fixed-step only).
    use_eso : bool
        Feed the ESO state to the velocity controller (True) or zeros (no compensation;
        the observer still runs so its estimate can be inspected).
    eso_input : {"commanded", "applied"}
        Torque the ESO's known-input term ``M̄⁻¹B̄τ`` uses: the commanded one (default;
        the controller ignores the delay) or the applied, delayed one (the controller
        knows its actuator delay and replays its own past commands — a delayed-input ESO).
        Identical without delay.
    delay_signal : {"torque", "command"}
        What the delay acts on: the wheel torques (actuation delay, default) or the
        kinematic command ``(V_c, V̇_c)`` on its way to the velocity controller (a drive
        that receives velocity set-points late).

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> options = dc.ClosedLoopOptions(torque_limit=5.0, delay=0.01, pade_order=1)
    >>> loop = dc.closed_loop(options=options)
    >>> loop.states.names[-2:]                    # one Padé state per delayed torque
    ('delay_tau_r_1', 'delay_tau_l_1')
    """

    torque_limit: float | None = None
    delay: float = 0.0
    pade_order: int = 2
    noise: float = 0.0
    use_eso: bool = True
    eso_input: str = "commanded"
    delay_signal: str = "torque"

    def __post_init__(self) -> None:
        if self.torque_limit is not None:
            object.__setattr__(self, "torque_limit", require_positive("torque_limit", self.torque_limit))
        object.__setattr__(self, "delay", require_nonnegative("delay", self.delay))
        object.__setattr__(self, "noise", require_nonnegative("noise", self.noise))
        if self.pade_order not in (1, 2):
            raise ModelError(f"pade_order must be 1 or 2, got {self.pade_order!r}")
        if self.delay_signal not in DELAYED_SIGNALS:
            raise ModelError(f"delay_signal must be 'torque' or 'command', got {self.delay_signal!r}")
        if self.eso_input not in ("commanded", "applied"):
            raise ModelError(f"eso_input must be 'commanded' or 'applied', got {self.eso_input!r}")
        if not isinstance(self.use_eso, bool):
            raise ModelError(f"use_eso must be True or False, got {self.use_eso!r}")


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


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A frozen closed loop: named CasADi Functions plus its layout and defaults.

    Attributes
    ----------
    f : casadi.Function
        ``closed_loop(x, t, p) -> xdot`` (noise-free continuous model, Padé delay states).
    f_noisy : casadi.Function
        ``closed_loop_noisy(x, t, p, noise[2]) -> xdot``.
    core : casadi.Function
        ``closed_loop_core(x_core, t, p, noise, delayed_in) -> (xdot_core, delayed_out)`` on
        the states without delay states, with the delayed signal cut open (sampled delays,
        co-simulation): for ``delay_signal="torque"`` ``delayed_out`` is the commanded torque
        (2) and ``delayed_in`` the torque applied to the plant; for ``"command"`` they are
        ``(v_c, ω_c, v̇_c, ω̇_c)`` (4) from the kinematic controller and as received by the
        velocity controller.
    core_outputs : casadi.Function
        ``closed_loop_core_outputs(x_core, t, p, noise, delayed_in) -> outputs`` (as
        :attr:`outputs`).
    outputs : casadi.Function
        ``closed_loop_outputs(x, t, p, noise) -> (ref[7], vc[2], dvc[2], tau[2],
        tau_applied[2], z2[2], xt[2], e[3])`` — reference, kinematic command and its
        derivative, commanded (saturated) torque, applied torque, ESO disturbance
        estimate, true lumped disturbance ``plant.disturbance``, frame errors (e_x, e_y, e_θ).
    states : Layout
        State layout, groups ``plant``, ``eso``, ``controller``, ``delay``.
    parameters : Layout
        Parameter layout (defaults = :attr:`p0`), groups ``plant``, ``kinematic``, ``eso``,
        ``controller``.
    reference : Reference
    disturbance : DisturbanceSpec
    controller : VelocityControllerModel
    options : ClosedLoopOptions
    config : Config

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> loop = dc.closed_loop(reference=dc.line_reference(speed=0.5))
    >>> x0 = loop.x0(0.1)                         # 0.1 m beside the line
    >>> x0[:3].tolist()
    [0.0, 0.1, 0.0]
    >>> p = loop.parameter_vector(mass=12.0)      # the defaults with one value changed
    >>> loop.f(x0, loop.t0, p).shape              # the state derivative
    (9, 1)
    """

    f: ca.Function
    f_noisy: ca.Function
    core: ca.Function
    core_outputs: ca.Function
    outputs: ca.Function
    states: Layout
    parameters: Layout = field(repr=False)
    reference: Reference = field(repr=False)
    disturbance: DisturbanceSpec = field(repr=False)
    controller: VelocityControllerModel = field(repr=False)
    options: ClosedLoopOptions = field(default_factory=ClosedLoopOptions)
    config: Config = field(default_factory=default_config, repr=False)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the states of ``f`` (:attr:`states`)."""
        return self.states.names

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameters (:attr:`parameters`)."""
        return self.parameters.names

    @property
    def p0(self) -> np.ndarray:
        """Default parameter vector."""
        return self.parameters.defaults

    @property
    def n_core(self) -> int:
        """Number of states without the delay states (plant + ESO + controller)."""
        return self.states.groups["delay"][0]

    @property
    def n_states(self) -> int:
        """Number of states of ``f``."""
        return self.states.size

    @property
    def output_layout(self) -> Layout:
        """The signals of :attr:`outputs` (:data:`CLOSED_LOOP_OUTPUTS`)."""
        return CLOSED_LOOP_OUTPUTS

    @property
    def t0(self) -> float:
        """Start time of the reference [s]."""
        return float(self.reference.t0)

    def state_index(self, name: str) -> int:
        """Index of state *name* (raises ModelError naming the valid ones).

        Parameters
        ----------
        name : str
            State name.

        Returns
        -------
        int
            The position of *name* in the state vector.
        """
        return self.states.index(name)

    def parameter_vector(self, values: Mapping[str, float] | None = None, **named: float) -> np.ndarray:
        """A copy of :attr:`p0` with named entries replaced (``kv=80, eso_beta1=40``).

        Parameters
        ----------
        values : mapping, optional
            ``name -> value``.
        **named : float
            More ``name=value`` pairs.

        Returns
        -------
        ndarray
            The parameter vector to pass as ``p`` (``loop.p0`` itself is unchanged).
        """
        return self.parameters.vector({**dict(values or {}), **named})

    def x0(
        self, initial_offset: float = 0.0, heading_offset: float = 0.0, at_rest: bool = False
    ) -> np.ndarray:
        """Initial state at the reference's start pose.

        Parameters
        ----------
        initial_offset : float
            Lateral offset [m], positive to the left of the reference heading.
        heading_offset : float
            Heading offset [rad] added to θ_r(t0).
        at_rest : bool
            Start with V = 0 instead of the reference velocities (v_r, ω_r)(t0).

        Returns
        -------
        ndarray
            The ESO starts at ``z1 = V(0)``, ``z2 = 0``; controller states at their ``x0``;
            Padé delay states at the steady state of the delayed signal's initial value (a
            constant history before ``t0``).
        """
        off = require_finite("initial_offset", initial_offset)
        dth = require_finite("heading_offset", heading_offset)
        r = self.reference.evaluate(self.t0)
        th = r[2]
        pose = [r[0] - off * np.sin(th), r[1] + off * np.cos(th), th + dth]
        vel = [0.0, 0.0] if at_rest else [r[3], r[4]]
        core = np.array([*pose, *vel, *vel, 0.0, 0.0, *self.controller.x0])
        if self.n_states == self.n_core:
            return core
        d0 = self.delayed_output(core)
        order = self.options.pade_order
        pade = np.zeros((d0.size, order))
        pade[:, 0] = d0  # order 2: (ξ, ξ̇) = (u, 0); order 1: ξ = u
        return np.concatenate([core, pade.ravel()])

    @property
    def delay_width(self) -> int:
        """Number of channels of the delayed signal (2 torques or 4 command entries)."""
        return self.core.numel_in(4)

    def delayed_output(self, x_core: Any, t: float | None = None, p: Any = None) -> np.ndarray:
        """Value of the signal entering the delay (commanded torque or ``(V_c, V̇_c)``).

        Parameters
        ----------
        x_core : array_like
            Core states (extra delay states are ignored).
        t : float, optional
            Time (default :attr:`t0`).
        p : array_like, optional
            Parameters (default :attr:`p0`).

        Returns
        -------
        ndarray
            What enters the delay at this state and time, before it is delayed.
        """
        t = self.t0 if t is None else t
        p = self.p0 if p is None else p
        x_core = np.asarray(x_core, dtype=float)[: self.n_core]
        return np.asarray(
            self.core(x_core, t, p, np.zeros(2), np.zeros(self.delay_width))[1], dtype=float
        ).ravel()

    def rhs(self, x: Any, t: float, p: Any = None) -> np.ndarray:
        """Numeric ``ẋ`` (NumPy in/out).

        Parameters
        ----------
        x : array_like
            State.
        t : float
            Time [s].
        p : array_like, optional
            Parameters (default :attr:`p0`).

        Returns
        -------
        ndarray
            The state derivative at *x*, *t*, *p*.
        """
        p = self.p0 if p is None else p
        return np.asarray(self.f(x, t, p), dtype=float).ravel()


def _as_disturbance(spec: Any) -> DisturbanceSpec:
    if spec is None:
        return disturbance_from_spec("constant")
    if isinstance(spec, DisturbanceSpec):
        return spec
    if isinstance(spec, DisturbanceProfile):
        return DisturbanceSpec(spec.name, spec, True)
    if isinstance(spec, str):
        return disturbance_from_spec(spec)
    raise ModelError(
        f"disturbance must be a DisturbanceSpec, DisturbanceProfile or one of "
        f"'none', 'constant', 'square'; got {type(spec).__name__}"
    )


def _as_reference(reference: Any) -> Reference:
    if reference is None:
        return circle_reference()
    if isinstance(reference, Reference):
        return reference
    if isinstance(reference, str):
        return reference_from_spec(reference)
    raise ModelError(
        f"reference must be a Reference or 'line'/'circle'/PATH.json, got {type(reference).__name__}"
    )


def _layouts(
    config: Config,
    dist: DisturbanceSpec,
    ctrl: VelocityControllerModel,
    options: ClosedLoopOptions,
    plant: PlantModel,
) -> tuple[Layout, Layout]:
    """State and parameter layouts of the closed loop (defaults of the parameters = p0)."""
    channels = DELAYED_SIGNALS[options.delay_signal]
    order = options.pade_order if options.delay > 0 else 0
    delay = layout("delay", [f"delay_{ch}_{k + 1}" for ch in channels for k in range(order)])
    try:
        states = Layout.concat(
            "x",
            plant=plant.states,
            eso=ESO_STATES,
            controller=layout("controller", ctrl.state_names),
            delay=delay,
        ).titled("closed-loop state")
        parameters = Layout.concat(
            "p",
            plant=plant.parameters.with_defaults(dist.parameter_vector(config.robot)),
            kinematic=KINEMATIC_PARAMETERS.with_defaults(
                [config.kinematic.kx, config.kinematic.ky, config.kinematic.ktheta]
            ),
            eso=ESO_PARAMETERS.with_defaults([config.eso.beta1, config.eso.beta2]),
            controller=layout("controller", ctrl.param_names).with_defaults(np.asarray(ctrl.p0, dtype=float)),
        ).titled("closed-loop parameter")
    except ModelError as exc:
        raise ModelError(
            f"controller {ctrl.name!r}: its state or parameter names clash with the closed loop's ({exc})"
        ) from exc
    return states, parameters


def _kinematic_functions() -> tuple[ca.Function, ca.Function]:
    q, ref, vel, k = ca.SX.sym("q", 3), ca.SX.sym("ref", 7), ca.SX.sym("V", 2), ca.SX.sym("k", 3)
    law = ca.Function("kinematic_p", [q, ref, k], [kinematic_law(q, ref, k[0], k[1], k[2])])
    rate = ca.Function("kinematic_rate_p", [q, vel, ref, k], [kinematic_rate(q, vel, ref, k[0], k[1], k[2])])
    return law, rate


def _as_controller(
    controller: VelocityControllerModel | str | None, config: Config
) -> VelocityControllerModel:
    """The velocity controller: DME-DA by default, a name looked up in the registry."""
    if controller is None:
        return dme_da_controller(config)
    if isinstance(controller, str):
        return get_velocity_controller(controller, config)
    return controller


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
    """The named Functions of :class:`ClosedLoop` (``f``, ``f_noisy``, ``outputs``, ``core``, ``core_outputs``)."""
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


def closed_loop(
    config: Config | None = None,
    reference: Reference | str | None = None,
    disturbance_spec: DisturbanceSpec | DisturbanceProfile | str | None = None,
    velocity_controller: VelocityControllerModel | str | None = None,
    options: ClosedLoopOptions | None = None,
) -> ClosedLoop:
    """Assemble the closed loop symbolically (SX) and freeze it into named Functions.

    Parameters
    ----------
    config : Config, optional
        Robot parameters (plant defaults and the controllers' nominal model), kinematic,
        dynamic and ESO gains. Default :func:`~dmeda_ctrl.config.default_config`.
    reference : Reference or str, optional
        Reference trajectory (default: the circle) or ``"line"``/``"circle"``/path.
    disturbance_spec : DisturbanceSpec, DisturbanceProfile or str, optional
        Default ``"constant"`` (the paper's ε_d); a bare profile is added on top of ε_d.
    velocity_controller : VelocityControllerModel or str, optional
        Default DME-DA (:func:`~.dme_da.dme_da_controller`); a name is looked up in
        :data:`~.velocity.VELOCITY_CONTROLLERS`.
    options : ClosedLoopOptions, optional

    Returns
    -------
    ClosedLoop
        The loop's Functions (``f(x, t, p)``, outputs, the cut-open core), its state and
        parameter layouts with defaults, and the parts it was built from.

    See Also
    --------
    dmeda_ctrl.models.simulation.simulate : Simulate the loop.
    dmeda_ctrl.models.batch.simulate_batch : Many parameter sets at once.
    dmeda_ctrl.fmu.export.export_closed_loop_fmu : The loop as one FMU.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> loop = dc.closed_loop(reference="line")
    >>> loop.states.names
    ('x', 'y', 'theta', 'v', 'omega', 'z1_v', 'z1_omega', 'z2_v', 'z2_omega')
    >>> loop.parameters.names[:3]
    ('mass', 'inertia', 'wheel_radius')
    """
    config = config or default_config()
    reference = _as_reference(reference)
    dist = _as_disturbance(disturbance_spec)
    ctrl = _as_controller(velocity_controller, config)
    options = options or ClosedLoopOptions()
    if not isinstance(options, ClosedLoopOptions):
        raise ModelError(f"options must be ClosedLoopOptions, got {type(options).__name__}")

    plant = plant_model(config.robot)
    states, parameters = _layouts(config, dist, ctrl, options, plant)
    core_states = Layout.concat("x_core", **{g: states.group(g) for g in ("plant", "eso", "controller")})
    width = len(DELAYED_SIGNALS[options.delay_signal])

    x = states.sym()
    symbols = (ca.SX.sym("t"), parameters.sym(), ca.SX.sym("noise", 2))
    signals = _signal_graph(config, reference, dist, ctrl, options, plant, core_states, parameters, symbols)
    return ClosedLoop(
        **_loop_functions(signals, x, symbols, core_states.size, width, options),
        states=states,
        parameters=parameters,
        reference=reference,
        disturbance=dist,
        controller=ctrl,
        options=options,
        config=config,
    )
