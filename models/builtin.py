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

from dmeda_ctrl.layout import layout

from .lagrange import LagrangianSystem
from .user_model import ControllerSpec

__all__ = ["BuiltinModel", "BUILTIN_MODELS", "CARTPOLE_PARAMETERS", "cartpole_system"]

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


#: The built-in models by name (``robot`` is handled by :mod:`.entry`).
BUILTIN_MODELS: dict[str, BuiltinModel] = {
    "cartpole": BuiltinModel(
        "cartpole",
        "cart-pole (cart position x through the force F; pendulum hanging)",
        lambda: cartpole_system().derive(),
        _cartpole_controller,
    ),
}
