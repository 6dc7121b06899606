"""One model entry point for every command: a built-in name or ``FILE.py:FUNC`` -> a closed loop.

:func:`resolve_model` turns what ``--model`` names into a :class:`ModelLoop`: the closed
loop and its operating point.

* ``"robot"`` (the default) is the paper's robot: its loop is a
  :class:`~.robot_loops.RobotLoop` (the same protocol as every other loop) about the
  straight line v_r = 0.5 m/s with the pose frozen (:func:`robot_model_loop` for another
  reference, the outer loop, other ESO gains); the :class:`ModelLoop` also carries the
  robot's :class:`~dmeda_ctrl.config.Config` (``--set`` changes the robot parameters by
  name, :data:`~dmeda_ctrl.config.ROBOT_PARAMETER_LAYOUT`) for the robot's additions.
* Another built-in (:data:`~.builtin.BUILTIN_MODELS`) or ``FILE.py:FUNC`` whose function
  returns

  - a **closed loop** (an :class:`~.adrc.ADRCLoop` or any object with the same protocol:
    ``f(x, u, p)``, ``cut(x, u_p, u, p) -> (xdot, u_c)``, ``outputs`` Functions and
    ``states``/``inputs``/``parameters`` Layouts; optionally ``control_inputs``, the names
    of the cut channels, and ``references``, the inputs that are set-points — the first
    input when absent, as for an ADRC loop; ``()`` for a loop whose inputs are all
    disturbances, as the robot's) — used as it is; or
  - a **model** (:func:`~.model_file.model_arguments`) — closed by linear ADRC from a
    :class:`~.user_model.ControllerSpec`.

The operating point of an ADRC loop comes from the plant's: plant state ``x0`` and inputs
``u0`` (layout defaults, overridden by name); the set-point is the output's value and the
ESO starts on the true output with the disturbance estimate ``−b0·u_c0`` — the closed
loop's equilibrium when the plant is at one. ``trim=True`` solves for the constant control
input instead (Gauss-Newton on the disturbance estimate). A point that is not an
equilibrium raises :class:`~dmeda_ctrl.errors.ModelError` naming the state that moves.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, ESOGains, RobotParameters, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout

from .adrc import adrc_controller
from .builtin import BUILTIN_MODELS, BuiltinModel
from .model_file import model_arguments, run_model_file
from .operating_point import EQUILIBRIUM_TOL, operating_point
from .robot_loops import robot_loop
from .user_model import ControllerSpec, NamedModel, named_model, set_parameters

__all__ = [
    "ModelLoop",
    "resolve_model",
    "model_names",
    "LOOP_PROTOCOL",
    "EQUILIBRIUM_TOL",
    "is_loop",
    "with_observer_bandwidth",
    "robot_model_loop",
]

#: Attributes a closed loop returned by a model file must have.
LOOP_PROTOCOL = ("f", "cut", "outputs", "states", "inputs", "parameters")


def model_names() -> tuple[str, ...]:
    """Names accepted by ``--model NAME``.

    Returns
    -------
    tuple of str
        ``"robot"`` first, then the built-in models.
    """
    return ("robot", *BUILTIN_MODELS)


@dataclass(frozen=True, eq=False)
class ModelLoop:
    """A resolved ``--model``: the closed loop and its operating point.

    Attributes
    ----------
    name : str
        ``"robot"``, a built-in name or ``"FILE.py:FUNC"``.
    loop : object or None
        The closed loop (:data:`LOOP_PROTOCOL`; an ADRCLoop when closed here, a
        :class:`~.robot_loops.RobotLoop` for the robot).
    model : NamedModel or None
        The open-loop plant when the loop was closed here.
    controller : ControllerSpec or None
        The settings it was closed with.
    x0, u0, p0 : numpy.ndarray or None
        Operating point of the closed loop (state, loop inputs, parameters).
    config : Config or None
        The robot's configuration (robot only: its parameters and gains, which the robot's
        additions to the common path and its own commands read).
    trimmed : bool
        Whether the control input was solved for (``trim=True``).
    residual : float
        ``max |f(x0, u0, p0)|`` at the operating point.
    """

    name: str
    loop: Any = None
    model: NamedModel | None = None
    controller: ControllerSpec | None = None
    x0: np.ndarray | None = None
    u0: np.ndarray | None = None
    p0: np.ndarray | None = None
    config: Config | None = None
    trimmed: bool = False
    residual: float = 0.0

    @property
    def is_robot(self) -> bool:
        """True for the paper's robot."""
        return self.name == "robot"

    @property
    def control_inputs(self) -> tuple[str, ...]:
        """Names of the inputs the loop is cut at (one per entry of ``u_p``; none without a loop)."""
        if self.loop is None:
            return ()
        names = getattr(self.loop, "control_inputs", None)
        if names is None:
            single = getattr(self.loop, "control_input", None)
            names = (single,) if single is not None else None
        n = self.loop.cut.numel_in(1)
        if names is None or len(names) != n:
            return tuple(f"u_p{i}" for i in range(n)) if n > 1 else ("u_p",)
        return tuple(str(s) for s in names)

    def point(self) -> dict[str, np.ndarray]:
        """The operating point ``{"x": x0, "u": u0, "p": p0}``.

        Returns
        -------
        dict
            The operating point as :func:`~dmeda_ctrl.analysis.linearisation.linearise`
            takes it.
        """
        if self.x0 is None or self.u0 is None or self.p0 is None:
            raise ModelError(f"{self.name}: the model has no loop, hence no operating point")
        return {"x": self.x0, "u": self.u0, "p": self.p0}


def is_loop(value: Any) -> bool:
    """True if *value* has every attribute of :data:`LOOP_PROTOCOL`.

    Parameters
    ----------
    value : object

    Returns
    -------
    bool
        Whether the analysis commands can take *value* as a closed loop.
    """
    return all(hasattr(value, a) for a in LOOP_PROTOCOL)


def _check_loop(value: Any, where: str) -> None:
    for attr in ("f", "cut", "outputs"):
        if not isinstance(getattr(value, attr), ca.Function):
            raise ModelError(f"{where}: the loop's {attr!r} must be a casadi.Function")
    for attr in ("states", "inputs", "parameters"):
        if not isinstance(getattr(value, attr), Layout):
            raise ModelError(f"{where}: the loop's {attr!r} must be a Layout")
    f, cut = value.f, value.cut
    if list(f.name_in()) != ["x", "u", "p"]:
        raise ModelError(f"{where}: the loop's f must take (x, u, p), takes {list(f.name_in())}")
    if cut.n_in() != 4 or cut.n_out() != 2:
        raise ModelError(f"{where}: the loop's cut must be cut(x, u_p, u, p) -> (xdot, u_c)")
    sizes = (value.states.size, value.inputs.size, value.parameters.size)
    if (f.numel_in(0), f.numel_in(1), f.numel_in(2)) != sizes:
        raise ModelError(f"{where}: the loop's layouts do not match the sizes of f's x, u, p {sizes}")


def _robot(parameters: Mapping[str, Any], config: Config | None, where: str) -> ModelLoop:
    cfg = config or default_config()
    if parameters:
        lay = set_parameters(cfg.robot.layout(), parameters, where)
        cfg = dataclasses.replace(cfg, robot=RobotParameters.from_vector(lay.defaults))
    return robot_model_loop(cfg)


def robot_model_loop(
    config: Config | None = None,
    *,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    heading: float = 0.0,
    eso: ESOGains | None = None,
    outer_loop: bool = False,
    controller: str = "dme-da",
) -> ModelLoop:
    """The robot as a :class:`ModelLoop`: its :class:`~.robot_loops.RobotLoop` at the steady state.

    Parameters
    ----------
    config : Config, optional
        The robot's configuration (default :func:`~dmeda_ctrl.config.default_config`).
    v_ref, omega_ref, heading : float
        The reference the loop runs about (a straight line at 0.5 m/s by default).
    eso : ESOGains, optional
        Observer gains (default ``config.eso``).
    outer_loop : bool
        Close the kinematic loop (else the velocity loops alone, the pose frozen).
    controller : str
        A static velocity controller (``"dme-da"``).

    Returns
    -------
    ModelLoop
        ``name="robot"``, the loop, its steady state (``x0``, zero disturbance inputs
        ``u0``, the configuration's parameters ``p0``), ``config`` and the residual
        ``max |f(x0, u0, p0)|``.

    Raises
    ------
    ModelError
        A non-finite reference or a controller with internal states.

    Examples
    --------
    >>> from dmeda_ctrl.models.entry import robot_model_loop
    >>> ml = robot_model_loop(v_ref=0.5)
    >>> ml.control_inputs, ml.loop.states.names[:2], ml.residual < 1e-12
    (('tau_r', 'tau_l'), ('v', 'omega'), True)
    """
    cfg = config or default_config()
    loop = robot_loop(cfg, v_ref, omega_ref, heading, eso, outer_loop=outer_loop, controller=controller)
    residual = float(np.abs(np.asarray(loop.f(loop.x0, loop.u0, loop.p0), dtype=float)).max())
    return ModelLoop(
        name="robot", loop=loop, x0=loop.x0, u0=loop.u0, p0=loop.p0, config=cfg, residual=residual
    )


def _source(model: str) -> tuple[Any, str, BuiltinModel | None]:
    """What ``--model`` names: (value, where, the built-in or None)."""
    if model in BUILTIN_MODELS:
        b = BUILTIN_MODELS[model]
        return b.build(), f"--model {model}", b
    if ":" not in model:
        close = difflib.get_close_matches(model, model_names(), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ModelError(
            f"--model {model!r} is neither a built-in ({', '.join(model_names())}) nor FILE.py:FUNC{hint}"
        )
    value, where = run_model_file(model, ModelError)
    return value, where, None


def _close(named: NamedModel, spec: ControllerSpec, where: str) -> Any:
    output, b0, w_c = spec.output, spec.b0, spec.controller_bandwidth
    if output is None or b0 is None or w_c is None:
        missing = [
            o for o, v in (("--output", output), ("--b0", b0), ("--controller-bandwidth", w_c)) if v is None
        ]
        raise ModelError(
            f"{where} returned a model, not a closed loop: close it with ADRC by giving "
            f"{', '.join(missing)} (or a [controller] table in --config)"
        )
    for name, lay, opt in (
        (spec.output, named.states, "--output"),
        (spec.control_input, named.inputs, "--control-input"),
    ):
        if name is not None and name not in lay.names:
            close = difflib.get_close_matches(name, lay.names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; valid: {', '.join(lay.names)}"
            raise ModelError(f"{opt} {name!r}: the model has no {lay.title} {name!r}{hint}")
    return adrc_controller(named, output, b0, w_c, spec.observer_bandwidth, control_input=spec.control_input)


def _loop_of(
    value: Any,
    where: str,
    controller: ControllerSpec | None,
    parameters: Mapping[str, Any],
    builtin: BuiltinModel | None,
) -> tuple[Any, NamedModel | None, ControllerSpec | None, np.ndarray]:
    """(loop, plant or None, controller settings or None, parameter vector)."""
    if is_loop(value):
        if controller is not None and controller.given:
            raise ModelError(f"{where} returned a closed loop: --output/--b0/... apply to models only")
        _check_loop(value, where)
        lay = set_parameters(value.parameters, parameters, "--set")
        loop = value
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            loop = dataclasses.replace(value, parameters=lay)
        return loop, None, None, lay.defaults
    named = named_model(model_arguments(value, where), where).with_parameters(parameters)
    named.require_defined(where)
    spec = controller or ControllerSpec()
    if builtin is not None:
        spec = builtin.controller(dict(zip(named.parameters.names, named.p0))).merged(spec)
    return _close(named, spec, where), named, spec, named.p0


def resolve_model(
    model: str = "robot",
    *,
    controller: ControllerSpec | None = None,
    parameters: Mapping[str, Any] | None = None,
    x0: Mapping[str, Any] | None = None,
    u0: Mapping[str, Any] | None = None,
    trim: bool = False,
    config: Config | None = None,
) -> ModelLoop:
    """Resolve ``--model`` into a closed loop at its operating point.

    Parameters
    ----------
    model : str
        ``"robot"``, a built-in name (:func:`model_names`) or ``"FILE.py:FUNC"``.
    controller : ControllerSpec, optional
        ADRC settings for a model (given entries override a built-in's defaults); an error
        for a function that returns a closed loop.
    parameters : mapping, optional
        Parameter values by name (``--set``).
    x0, u0 : mapping, optional
        Plant states / inputs of the operating point by name (a loop that is not an ADRC
        loop: its own states / inputs).
    trim : bool
        Solve the control input that makes *x0* an equilibrium.
    config : Config, optional
        The robot's configuration (robot only).

    Returns
    -------
    ModelLoop
        The closed loop and the operating point (state, loop inputs, parameters) it is
        analysed at; for the robot also its configuration.

    Raises
    ------
    ModelError
        Unknown name, a failing or wrong model file, unknown channels or parameters,
        parameters without values, a point that is not an equilibrium (without *trim*) or
        that no constant control input holds (with *trim*).

    See Also
    --------
    model_names : The built-in model names.
    dmeda_ctrl.models.adrc.adrc_controller : How a model's loop is closed.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> from dmeda_ctrl.models.entry import resolve_model
    >>> resolved = resolve_model("cartpole")
    >>> resolved.loop.states.names[:4], resolved.trimmed
    (('x', 'theta', 'dx', 'dtheta'), False)
    >>> dc.stability(dc.linearise(resolved.loop, resolved.x0, resolved.u0, resolved.p0)).verdict
    'stable'
    """
    parameters = dict(parameters or {})
    if model == "robot":
        if controller is not None and controller.given:
            raise ModelError(
                "--output/--control-input/--b0/--controller-bandwidth are for a user model, not the robot"
            )
        if x0 or u0 or trim:
            raise ModelError("--x0/--u0/--trim are for a user model; the robot's operating point is --v-ref")
        return _robot(parameters, config, "--set")
    value, where, builtin = _source(model)
    loop, named, spec, p = _loop_of(value, where, controller, parameters, builtin)
    xv, uv, pv, residual = operating_point(loop, named, x0 or {}, u0 or {}, trim, where, p=p)
    return ModelLoop(
        name=model,
        loop=loop,
        model=named,
        controller=spec,
        x0=xv,
        u0=uv,
        p0=pv,
        trimmed=bool(trim),
        residual=residual,
    )


def with_observer_bandwidth(ml: ModelLoop, bandwidth: float) -> ModelLoop:
    """*ml* re-closed with another observer bandwidth ω_o, at the same plant point.

    Parameters
    ----------
    ml : ModelLoop
        A loop closed here from a model (``ml.model`` and ``ml.controller`` set).
    bandwidth : float
        The new ω_o [rad/s].

    Returns
    -------
    ModelLoop
        Same plant state and control input ``u_c0``; the ESO of the new bandwidth.

    Raises
    ------
    ModelError
        *ml* is the robot or a loop returned by a model file (nothing to re-close).
    """
    if ml.model is None or ml.controller is None:
        raise ModelError(f"{ml.name}: only a model closed by ADRC here can change its observer bandwidth")
    spec = dataclasses.replace(ml.controller, observer_bandwidth=float(bandwidth))
    loop = _close(ml.model, spec, f"--model {ml.name}")
    point = ml.point()
    plant = ml.loop.states.group("plant")
    xp = dict(zip(plant.names, point["x"][: plant.size]))
    uc0 = 0.0 - float(point["x"][-1]) / ml.loop.b0
    others = dict(zip(ml.loop.inputs.names[1:], point["u"][1:]))
    x, u, p, residual = operating_point(
        loop, ml.model, xp, {**others, ml.loop.control_input: uc0}, False, f"--model {ml.name}", p=point["p"]
    )
    return dataclasses.replace(ml, loop=loop, controller=spec, x0=x, u0=u, p0=p, residual=residual)
