"""Pluggable velocity (inner-loop) controllers and their registry.

A velocity controller turns the kinematic command into wheel torques.  Every
implementation (DME-DA in :mod:`.dme_da`, the paper's baselines in ``models/baselines.py``)
is one frozen :class:`VelocityControllerModel` holding a CasADi Function with this fixed
signature::

    velocity_controller(xc[n], y[2], vc[2], dvc[2], z[4], k[m]) -> (tau[2], xc_dot[n])

============  ==============================================================================
``xc``        the controller's own continuous states (integrators, adaptive weights...),
              ``n = n_states`` (may be 0)
``y``         measured velocities ``(v, ω)`` (with measurement noise when enabled)
``vc``        kinematic command ``V_c``
``dvc``       its exact time derivative ``V̇_c`` (see :mod:`.kinematic`)
``z``         ESO state ``(z1_v, z1_ω, z2_v, z2_ω)``; the closed loop feeds zeros when the
              ESO compensation is disabled (``ClosedLoopOptions.use_eso = False``)
``k``         the controller's tunable parameters (gains), ``m = len(param_names)``; they
              are closed-loop parameters, so tuners change them without rebuilding or
              recompiling anything
``tau``       commanded wheel torques ``(τ_r, τ_l)`` [N·m] before saturation/delay
``xc_dot``    time derivative of ``xc``
============  ==============================================================================

Nominal robot parameters a controller needs (mass, inertia, wheel radius, track width) are
baked in as constants from the :class:`~dmeda_ctrl.config.Config` given to its factory —
the controller's model knowledge is fixed, the plant's parameters stay free.

Register a new controller with :func:`register_velocity_controller` (or by adding to
:data:`VELOCITY_CONTROLLERS`): ``name -> factory(config) -> VelocityControllerModel``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.registry import Registry

__all__ = [
    "VELOCITY_CONTROLLER_INPUTS",
    "VELOCITY_CONTROLLER_OUTPUTS",
    "VelocityControllerModel",
    "velocity_controller_model",
    "VELOCITY_CONTROLLERS",
    "register_velocity_controller",
    "get_velocity_controller",
    "available_velocity_controllers",
    "nominal_input_matrix",
]

#: Names of the inputs of every velocity-controller Function.
VELOCITY_CONTROLLER_INPUTS = ("xc", "y", "vc", "dvc", "z", "k")
#: Names of the outputs of every velocity-controller Function.
VELOCITY_CONTROLLER_OUTPUTS = ("tau", "xc_dot")


@dataclass(frozen=True)
class VelocityControllerModel:
    """A velocity controller: a CasADi Function plus the description of its states/gains.

    Attributes
    ----------
    name : str
        Registry name (``"dme-da"``, ``"pso-ga-pid"``, ...).
    function : casadi.Function
        ``velocity_controller(xc, y, vc, dvc, z, k) -> (tau, xc_dot)`` (module docstring).
    state_names : tuple of str
        Names of ``xc`` (prefix them, e.g. ``"pid_int_v"``, to keep closed-loop names unique).
    x0 : tuple of float
        Initial ``xc``.
    param_names : tuple of str
        Names of ``k`` (unique among closed-loop parameters, e.g. ``"kv"``, ``"pid_kp_v"``).
    p0 : tuple of float
        Default ``k``.
    uses_eso : bool
        Whether ``tau`` depends on ``z`` (informational; the ESO always runs).
    meta : dict
        Free-form description (tuning source, ...).
    """

    name: str
    function: ca.Function
    state_names: tuple[str, ...] = ()
    x0: tuple[float, ...] = ()
    param_names: tuple[str, ...] = ()
    p0: tuple[float, ...] = ()
    uses_eso: bool = False
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "state_names", tuple(self.state_names))
        object.__setattr__(self, "param_names", tuple(self.param_names))
        object.__setattr__(self, "x0", tuple(float(v) for v in self.x0))
        object.__setattr__(self, "p0", tuple(float(v) for v in self.p0))
        n, m = len(self.state_names), len(self.param_names)
        if len(self.x0) != n:
            raise ModelError(f"{self.name}: x0 has {len(self.x0)} entries for {n} states")
        if len(self.p0) != m:
            raise ModelError(f"{self.name}: p0 has {len(self.p0)} entries for {m} parameters")
        if not all(np.isfinite(self.x0)) or not all(np.isfinite(self.p0)):
            raise ModelError(f"{self.name}: x0 and p0 must be finite")
        f = self.function
        expected_in = (n, 2, 2, 2, 4, m)
        if f.n_in() != 6 or f.n_out() != 2:
            raise ModelError(
                f"{self.name}: velocity controller Function must have 6 inputs and "
                f"2 outputs {VELOCITY_CONTROLLER_INPUTS} -> {VELOCITY_CONTROLLER_OUTPUTS}"
            )
        for i, size in enumerate(expected_in):
            if f.numel_in(i) != size:
                raise ModelError(
                    f"{self.name}: input {VELOCITY_CONTROLLER_INPUTS[i]!r} has "
                    f"{f.numel_in(i)} entries, expected {size}"
                )
        for i, size in enumerate((2, n)):
            if f.numel_out(i) != size:
                raise ModelError(
                    f"{self.name}: output {VELOCITY_CONTROLLER_OUTPUTS[i]!r} has "
                    f"{f.numel_out(i)} entries, expected {size}"
                )

    @property
    def n_states(self) -> int:
        """Number of controller states."""
        return len(self.state_names)

    @property
    def n_params(self) -> int:
        """Number of tunable parameters."""
        return len(self.param_names)


def velocity_controller_model(
    name: str,
    build: Callable[..., tuple[Any, Any]],
    state_names: Sequence[str] = (),
    x0: Sequence[float] | None = None,
    param_names: Sequence[str] = (),
    p0: Sequence[float] = (),
    uses_eso: bool = False,
    meta: dict[str, Any] | None = None,
) -> VelocityControllerModel:
    """Build a :class:`VelocityControllerModel` from an expression builder.

    Parameters
    ----------
    name : str
        Registry name.
    build : callable
        ``build(xc, y, vc, dvc, z, k) -> (tau, xc_dot)`` on CasADi SX symbols
        (``xc_dot`` may be ``None`` when there are no states).
    state_names, x0, param_names, p0, uses_eso, meta
        See :class:`VelocityControllerModel`; *x0* defaults to zeros.

    Returns
    -------
    VelocityControllerModel
        Validated against the fixed signature of the module docstring.
    """
    n, m = len(state_names), len(param_names)
    xc = ca.SX.sym("xc", n)
    y = ca.SX.sym("y", 2)
    vc = ca.SX.sym("vc", 2)
    dvc = ca.SX.sym("dvc", 2)
    z = ca.SX.sym("z", 4)
    k = ca.SX.sym("k", m)
    tau, xc_dot = build(xc, y, vc, dvc, z, k)
    if xc_dot is None:
        xc_dot = ca.SX(n, 1)
    fun = ca.Function(
        "velocity_controller",
        [xc, y, vc, dvc, z, k],
        [ca.vertcat(tau), ca.vertcat(xc_dot)],
        list(VELOCITY_CONTROLLER_INPUTS),
        list(VELOCITY_CONTROLLER_OUTPUTS),
    )
    return VelocityControllerModel(
        name=name,
        function=fun,
        state_names=tuple(state_names),
        x0=tuple(np.zeros(n)) if x0 is None else tuple(x0),
        param_names=tuple(param_names),
        p0=tuple(p0),
        uses_eso=uses_eso,
        meta=dict(meta or {}),
    )


def nominal_input_matrix(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Nominal ``M̄ = diag(m, I_c + m d²)`` and ``B̄ = (1/r)[[1, 1], [R, −R]]`` from *config*.

    Parameters
    ----------
    config : Config
        Robot parameters (mass ``m``, yaw inertia ``I_c`` about the centre of mass,
        centre-of-mass offset ``d``, wheel radius ``r``, half track ``R``).

    Returns
    -------
    mbar, bbar : ndarray (2, 2)
        The reduced inertia and input matrices of ``M̄ V̇ = B̄ τ − (friction, disturbance)``.
    """
    rp = config.robot
    mbar = np.diag([rp.mass, rp.inertia + rp.mass * rp.com_offset * rp.com_offset])
    bbar = np.array([[1.0, 1.0], [rp.half_track, -rp.half_track]]) / rp.wheel_radius
    return mbar, bbar


#: Registry: controller name -> ``factory(config) -> VelocityControllerModel`` (the built-in
#: entries are lazy "module:function" strings, imported on first use).
VELOCITY_CONTROLLERS: Registry[Callable[[Config], VelocityControllerModel]] = Registry(
    "controller", error=ModelError
)
VELOCITY_CONTROLLERS.register(
    "dme-da",
    "dmeda_ctrl.models.dme_da:dme_da_controller",
    aliases=("dmeda",),
    help="DME-DA: Kanayama + dynamic controller + ESO compensation",
)
VELOCITY_CONTROLLERS.register(
    "pso-ga-pid",
    "dmeda_ctrl.models.baselines:pso_ga_pid_controller",
    help="PID velocity loops, gains tuned by PSO-GA",
)
VELOCITY_CONTROLLERS.register(
    "aco-nn",
    "dmeda_ctrl.models.baselines:aco_nn_controller",
    help="RBF neural-network compensator, tuned by continuous ACO",
)
VELOCITY_CONTROLLERS.register(
    "ga-smc",
    "dmeda_ctrl.models.baselines:ga_smc_controller",
    help="sliding-mode velocity controller, tuned by a GA",
)


def register_velocity_controller(
    name: str, factory: Callable[[Config], VelocityControllerModel]
) -> Callable[[Config], VelocityControllerModel]:
    """Register *factory* under *name* (replacing an existing entry).

    Parameters
    ----------
    name : str
        Controller name (as ``dmeda track --controller`` takes it).
    factory : callable
        ``factory(config) -> VelocityControllerModel``.

    Returns
    -------
    callable
        *factory*.
    """
    VELOCITY_CONTROLLERS.register(name, factory, replace=True)
    return factory


def available_velocity_controllers() -> tuple[str, ...]:
    """Names of the registered velocity controllers (registration order, ``"dme-da"`` first).

    Returns
    -------
    tuple of str
        The names :func:`get_velocity_controller` accepts.
    """
    return VELOCITY_CONTROLLERS.names()


def get_velocity_controller(name: str, config: Config | None = None) -> VelocityControllerModel:
    """Build the registered controller *name* for *config*.

    Parameters
    ----------
    name : str
        Registered name (see :func:`available_velocity_controllers`).
    config : Config, optional
        Configuration (default :func:`~dmeda_ctrl.config.default_config`).

    Returns
    -------
    VelocityControllerModel
        The controller, ready for :func:`~.tracking_loop.closed_loop`.

    Raises
    ------
    ModelError
        Unknown name (the message lists the valid ones and the closest match).
    """
    return VELOCITY_CONTROLLERS[name](config or default_config())
