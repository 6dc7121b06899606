"""models/builtin.py: the built-in ``--model`` entries — the cart-pole's derived equations and the
DC motor's against their hand-written equations of motion, and their default b0 against the
model's own input gain (finite differences)."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.models.builtin import BUILTIN_MODELS, CARTPOLE_PARAMETERS, cartpole_system, dc_motor_model


def _cartpole_by_hand(x, force, p):
    """(M + m) ẍ + m l cos θ θ̈ − m l sin θ θ̇² = F − b_x ẋ;  m l cos θ ẍ + m l² θ̈ + m g l sin θ = −b_θ θ̇."""
    M, m, l, g, bx, bt = p
    _, th, dx, dth = x
    lhs = np.array([[M + m, m * l * np.cos(th)], [m * l * np.cos(th), m * l**2]])
    rhs = np.array([force - bx * dx + m * l * np.sin(th) * dth**2, -bt * dth - m * g * l * np.sin(th)])
    return np.concatenate([[dx, dth], np.linalg.solve(lhs, rhs)])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cartpole_equations_are_the_hand_derived_ones(seed):
    rng = np.random.default_rng(seed)
    ode = cartpole_system().derive().ode()
    p = np.array(CARTPOLE_PARAMETERS.defaults) * rng.uniform(0.5, 2.0, 6)
    x = rng.uniform(-2.0, 2.0, 4)
    force = rng.uniform(-5.0, 5.0)
    np.testing.assert_allclose(
        np.asarray(ode(x, force, p)).ravel(), _cartpole_by_hand(x, force, p), rtol=1e-12, atol=1e-12
    )


def test_dc_motor_equations():
    """θ' = ω, J ω' = K i − b ω, L i' = V − R i − K ω at random values."""
    model = dc_motor_model()
    rng = np.random.default_rng(3)
    J, b, K, R, L = rng.uniform(0.1, 2.0, 5)
    th, om, i = rng.uniform(-1.0, 1.0, 3)
    V = 12.0
    got = np.asarray(model["ode"]([th, om, i], [V], [J, b, K, R, L])).ravel()
    np.testing.assert_allclose(got, [om, (K * i - b * om) / J, (V - R * i - K * om) / L], rtol=1e-14)
    assert [s[0] for s in model["states"]] == ["theta", "omega", "current"]
    assert [s[0] for s in model["parameters"]] == ["J", "b", "K", "R", "L"]


def test_the_default_b0_is_the_models_input_gain():
    """Cart-pole: ∂ẍ/∂F at the hanging equilibrium is 1/M; DC motor: θ''' = (K/(J L)) V + …
    (relative degree 3): the cart-pole's by central differences (step 1e-3; the model is affine
    in F), the motor's from its linear A and B (C A² B with C B = C A B = 0)."""
    assert sorted(BUILTIN_MODELS) == ["cartpole", "dcmotor"]
    p = dict(zip(CARTPOLE_PARAMETERS.names, CARTPOLE_PARAMETERS.defaults))
    p["M"] = 2.0
    ode = BUILTIN_MODELS["cartpole"].build().ode()
    pv = [p[n] for n in CARTPOLE_PARAMETERS.names]
    h = 1e-3
    gain = (float(ode([0, 0, 0, 0], h, pv)[2]) - float(ode([0, 0, 0, 0], -h, pv)[2])) / (2 * h)
    spec = BUILTIN_MODELS["cartpole"].controller(p)
    assert spec.b0 == 0.5 and gain == pytest.approx(spec.b0, rel=1e-9)
    assert (spec.output, spec.control_input) == ("x", "F")

    motor = dc_motor_model()
    J, b, K, R, L = 0.02, 0.1, 0.05, 1.0, 0.4
    f = motor["ode"]
    A = np.column_stack([np.asarray(f(e, [0.0], [J, b, K, R, L])).ravel() for e in np.eye(3)])
    B = np.asarray(f([0, 0, 0], [1.0], [J, b, K, R, L])).ravel()
    third = (A @ A @ B)[0]  # the input's first appearance in θ''' (C B = C A B = 0)
    assert (A @ B)[0] == 0.0 and B[0] == 0.0
    spec = BUILTIN_MODELS["dcmotor"].controller({"J": J, "b": b, "K": K, "R": R, "L": L})
    assert spec.b0 == pytest.approx(third, rel=1e-12) and spec.b0 == pytest.approx(K / (J * L), rel=1e-15)
