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

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout
from dmeda_ctrl.options import require_finite

from .disturbance import DisturbanceProfile, DisturbanceSpec, disturbance_from_spec
from .dme_da import dme_da_controller
from .plant import plant_model
from .reference import Reference, circle_reference, reference_from_spec
from .tracking_loop_graph import _loop_functions, _signal_graph
from .tracking_loop_graph import pade_delay as pade_delay  # importable from here as before
from .tracking_loop_layouts import CLOSED_LOOP_OUTPUTS as CLOSED_LOOP_OUTPUTS
from .tracking_loop_layouts import DELAYED_SIGNALS as DELAYED_SIGNALS
from .tracking_loop_layouts import ESO_PARAM_NAMES as ESO_PARAM_NAMES
from .tracking_loop_layouts import ESO_PARAMETERS as ESO_PARAMETERS
from .tracking_loop_layouts import KINEMATIC_PARAM_NAMES as KINEMATIC_PARAM_NAMES
from .tracking_loop_layouts import KINEMATIC_PARAMETERS as KINEMATIC_PARAMETERS
from .tracking_loop_layouts import OUTPUT_NAMES as OUTPUT_NAMES
from .tracking_loop_layouts import ClosedLoopOptions as ClosedLoopOptions
from .tracking_loop_layouts import _layouts
from .velocity import VelocityControllerModel, get_velocity_controller

# the layouts and options (.tracking_loop_layouts) and pade_delay (.tracking_loop_graph) are
# importable from here as before; the API documents them where they are defined
__all__ = ["ClosedLoop", "closed_loop"]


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


def _as_controller(
    controller: VelocityControllerModel | str | None, config: Config
) -> VelocityControllerModel:
    """The velocity controller: DME-DA by default, a name looked up in the registry."""
    if controller is None:
        return dme_da_controller(config)
    if isinstance(controller, str):
        return get_velocity_controller(controller, config)
    return controller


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
