"""A DC motor as a user model for ``dmeda ... --model examples/dc_motor.py:motor``.

States: shaft angle ``theta`` [rad], speed ``omega`` [rad/s], armature current ``current``
[A]; input: the armature voltage ``V``; parameters with units, defaults and bounds::

    J θ̈ = K i − b ω,     L di/dt = V − R i − K ω

Nothing in the motor depends on ``theta``: closed on ``omega`` the angle is an uncontrolled
integrator (a pole at 0); closed on ``theta`` (relative degree 3 through V) it is held.
The input gain of ``omega`` (and ``theta``) through V is ``b0 = K/(J L)`` = 2 with the
defaults. See ``docs/your_system.rst``.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

__all__ = ["motor"]


def motor() -> dict[str, Any]:
    """The DC motor as ``export_model`` arguments (ode Function + named signals).

    Returns
    -------
    dict
        ``ode``, ``states``, ``inputs``, ``parameters`` (``(name, unit, description,
        default, minimum)`` tuples).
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
