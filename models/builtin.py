"""Built-in example models of the ``--model NAME`` option (besides the paper's ``robot``).

``cartpole`` — the underactuated cart-pole (cart position ``x``, pendulum angle ``theta``
from the hanging position, force ``F`` on the cart, viscous friction on both joints) as a
:class:`~dmeda_ctrl.models.lagrange.LagrangianSystem`; its default controller is the ADRC
loop of ``examples/cartpole.py``: the cart position through the force, ``b0 = 1/M``
(``∂ẍ/∂F`` at the hanging equilibrium), ω_c = 1.5 rad/s, ω_o = 8 rad/s.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca

from dmeda_ctrl.layouts import layout

from .lagrange import LagrangianSystem
from .user_model import ControllerSpec

__all__ = ["BuiltinModel", "BUILTIN_MODELS", "CARTPOLE_PARAMETERS", "cartpole_system", "dc_motor_model"]

#: Cart-pole parameters (names, units, defaults; masses and lengths > 0).
CARTPOLE_PARAMETERS = layout(
    "p",
    [
        ("M", "kg", "cart mass", 1.0, 1e-9),
        ("m", "kg", "pendulum mass (a point mass at the rod's end)", 0.25, 0.0),
        ("l", "m", "pendulum length", 0.5, 1e-9),
        ("g", "m/s2", "gravitational acceleration", 9.81),
        ("b_x", "N.s/m", "viscous friction of the cart", 0.5, 0.0),
        ("b_theta", "N.m.s/rad", "viscous friction of the pivot", 0.05, 0.0),
    ],
)


def cartpole_system() -> LagrangianSystem:
    """The cart-pole as a :class:`~dmeda_ctrl.models.lagrange.LagrangianSystem`.

    Returns
    -------
    LagrangianSystem
        States ``x, theta, dx, dtheta``, input ``F``, parameters :data:`CARTPOLE_PARAMETERS`.
    """
    x, th, dx, dth, force = (ca.SX.sym(n) for n in ("x", "theta", "dx", "dtheta", "F"))
    M, m, l, g, bx, bt = (ca.SX.sym(n) for n in CARTPOLE_PARAMETERS.names)
    bob = ca.vertcat(x + l * ca.sin(th), -l * ca.cos(th))
    q, dq = ca.vertcat(x, th), ca.vertcat(dx, dth)
    bob_vel = ca.jtimes(bob, q, dq)
    return LagrangianSystem(
        q,
        dq,
        kinetic=0.5 * M * dx**2 + 0.5 * m * ca.dot(bob_vel, bob_vel),
        potential=m * g * bob[1],
        dissipation=0.5 * bx * dx**2 + 0.5 * bt * dth**2,
        inputs=force,
        input_map=ca.vertcat(1, 0),
        parameters=CARTPOLE_PARAMETERS,
        units={"x": "m", "theta": "rad", "dx": "m/s", "dtheta": "rad/s", "F": "N"},
    )


@dataclass(frozen=True)
class BuiltinModel:
    """A ``--model NAME`` entry.

    Attributes
    ----------
    name, description : str
        The name and one line about the model.
    build : callable
        ``build() -> model`` (what a model file's function may return).
    controller : callable
        ``controller(parameters) -> ControllerSpec``: the default ADRC settings for the
        parameter values by name.
    """

    name: str
    description: str
    build: Callable[[], Any]
    controller: Callable[[Mapping[str, float]], ControllerSpec]


def _cartpole_controller(p: Mapping[str, float]) -> ControllerSpec:
    return ControllerSpec(
        output="x",
        control_input="F",
        b0=1.0 / float(p["M"]),
        controller_bandwidth=1.5,
        observer_bandwidth=8.0,
    )


def dc_motor_model() -> dict[str, Any]:
    """The DC motor as ``export_model`` arguments (ode Function + named signals).

    ``θ' = ω``, ``J ω' = K i − b ω``, ``L i' = V − R i − K ω``: angle, speed and armature
    current driven by the armature voltage V.

    Returns
    -------
    dict
        ``ode``, ``states``, ``inputs``, ``parameters`` (``(name, unit, description,
        default, minimum)`` tuples) and ``description``.

    Examples
    --------
    >>> import numpy as np
    >>> m = dc_motor_model()
    >>> xdot = m["ode"]([0.0, 1.0, 0.0], [0.0], [0.01, 0.1, 0.01, 1.0, 0.5])
    >>> np.asarray(xdot).ravel().tolist()  # the speed decays through b, back-emf drives i
    [1.0, -10.0, -0.02]
    """
    x, u, p = ca.SX.sym("x", 3), ca.SX.sym("u", 1), ca.SX.sym("p", 5)
    J, b, K, R, L = (p[i] for i in range(5))
    omega, current = x[1], x[2]
    xdot = ca.vertcat(omega, (K * current - b * omega) / J, (u[0] - R * current - K * omega) / L)
    return {
        "ode": ca.Function("dc_motor", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"]),
        "states": [("theta", "rad"), ("omega", "rad/s"), ("current", "A")],
        "inputs": [("V", "V", "armature voltage")],
        "parameters": [
            ("J", "kg.m2", "rotor inertia", 0.01, 1e-9),
            ("b", "N.m.s", "viscous friction", 0.1, 0.0),
            ("K", "N.m/A", "torque and back-emf constant", 0.01, 1e-9),
            ("R", "Ohm", "armature resistance", 1.0, 1e-9),
            ("L", "H", "armature inductance", 0.5, 1e-9),
        ],
        "description": "DC motor (angle, speed, current; armature voltage)",
    }


def _dc_motor_controller(p: Mapping[str, float]) -> ControllerSpec:
    # the angle through the voltage: relative degree 3, b0 = K / (J L) = 2 at the defaults
    return ControllerSpec(
        output="theta",
        control_input="V",
        b0=float(p["K"]) / (float(p["J"]) * float(p["L"])),
        controller_bandwidth=5.0,
    )


#: The built-in models by name (``robot`` is handled by :mod:`.entry`).
BUILTIN_MODELS: dict[str, BuiltinModel] = {
    "cartpole": BuiltinModel(
        "cartpole",
        "cart-pole (cart position x through the force F; pendulum hanging)",
        lambda: cartpole_system().derive(),
        _cartpole_controller,
    ),
    "dcmotor": BuiltinModel(
        "dcmotor",
        "DC motor (angle theta through the armature voltage V)",
        dc_motor_model,
        _dc_motor_controller,
    ),
}
