"""ESO design of any order and the ADRC loop: poles vs closed forms (CasADi AD, not the
design's own numbers), separation on a double integrator, RK4 vs solve_ivp, bad input."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.analysis import linearise
from dmeda_ctrl.analysis.linearisation import linearise_function
from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.models.adrc import adrc_controller, controller_gains
from dmeda_ctrl.models.eso import design_eso, eso_model


def _eso_matrix(design):
    """A of the ESO by CasADi AD of its Function (independent of ESODesign.matrices)."""
    lin = linearise_function(
        design.function, {"z": np.zeros(design.order), "y": [0.0], "u": [0.0]}, states="z", inputs=("y", "u")
    )
    return lin.A, lin.B


@pytest.mark.parametrize("order", [2, 3, 4, 5])
@pytest.mark.parametrize("w", [0.7, 10.0, 60.0])
def test_eso_poles_are_minus_bandwidth_repeated(order, w):
    """Characteristic polynomial of the AD-linearised ESO = (s + ω_o)^n to 1e-12 relative;
    eigenvalues within the accuracy of an n-fold root (≈ eps^(1/n): 1e-3·ω_o for n ≤ 5)."""
    design = design_eso(order, 2.5, bandwidth=w)
    A, B = _eso_matrix(design)
    binom = np.array([math.comb(order, i) * w**i for i in range(order + 1)])
    np.testing.assert_allclose(np.poly(A), binom, rtol=1e-12)
    np.testing.assert_allclose(design.characteristic_polynomial(), binom, rtol=1e-15)
    np.testing.assert_allclose(np.linalg.eigvals(A).real, -w, rtol=3e-3)
    np.testing.assert_allclose(design.poles(), -w, rtol=3e-3)
    A_d, B_d, _ = design.matrices()
    np.testing.assert_allclose(A_d, A, rtol=1e-15)
    np.testing.assert_allclose(B_d, B, rtol=1e-15)
    assert B[order - 2, 1] == 2.5 and np.count_nonzero(B[:, 1]) == 1  # b0 u enters ż_ρ
    assert design.states.names == tuple(f"z{i + 1}" for i in range(order))


def test_order_two_design_is_the_robot_eso_channel():
    w = 25.0
    design = design_eso(2, 1.0, bandwidth=w)
    robot = eso_model(ESOGains.from_bandwidth(w)).f
    rng = np.random.default_rng(3)
    for _ in range(10):
        z, y, u = rng.normal(size=4), rng.normal(size=2), rng.normal(size=2)
        both = np.asarray(robot(z, y, u), dtype=float).ravel()
        for ch in (0, 1):
            one = np.asarray(design.function(z[[ch, ch + 2]], y[ch], u[ch]), dtype=float).ravel()
            np.testing.assert_allclose(one, both[[ch, ch + 2]], rtol=1e-14)
    assert design.to_gains() == ESOGains.from_bandwidth(w)
    fal = design_eso(2, 1.0, bandwidth=w, nonlinear={"alpha": 0.5, "delta": 0.02})
    assert fal.to_gains() == ESOGains.from_bandwidth(w, alpha=0.5, delta=0.02)
    np.testing.assert_allclose(fal.linear_zone_beta, [2 * w, w * w * 0.02**-0.5])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"order": 1, "b0": 1.0, "bandwidth": 1.0}, "order must be"),
        ({"order": 3, "b0": 0.0, "bandwidth": 1.0}, "b0 must be nonzero"),
        ({"order": 3, "b0": float("nan"), "bandwidth": 1.0}, "b0 must be finite"),
        ({"order": 3, "b0": 1.0}, "exactly one of bandwidth and beta"),
        ({"order": 3, "b0": 1.0, "bandwidth": 1.0, "beta": [1, 2, 3]}, "exactly one"),
        ({"order": 3, "b0": 1.0, "beta": [1, 2]}, "beta needs 3 gains"),
        ({"order": 3, "b0": 1.0, "beta": [1, -2, 3]}, "beta\\[1\\] must be > 0"),
        ({"order": 3, "b0": 1.0, "bandwidth": -1.0}, "bandwidth must be > 0"),
        ({"order": 2, "b0": 1.0, "bandwidth": 1.0, "nonlinear": {"alpha": 1.5}}, "in \\(0, 1\\]"),
        ({"order": 2, "b0": 1.0, "bandwidth": 1.0, "nonlinear": {"alpha": [0.5]}}, "needs 2 exponents"),
    ],
)
def test_design_eso_rejects_bad_input(kwargs, message):
    with pytest.raises(ModelError, match=message):
        design_eso(**kwargs)


def test_design_eso_unknown_fal_key():
    with pytest.raises(ConfigError, match="did you mean 'alpha'"):
        design_eso(2, 1.0, bandwidth=1.0, nonlinear={"alpah": 0.5})


# --------------------------------------------------------------------------- ADRC
def _double_integrator(b=2.0, damping=0.0):
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 1)
    xdot = ca.vertcat(x[1], b * u - damping * x[1] + 0 * p[0])
    return ca.Function("ode", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


def test_adrc_separates_on_a_double_integrator():
    """Exact b0: closed-loop polynomial = (s + ω_c)^2 (s + ω_o)^3 (1e-12 relative)."""
    wc, wo = 3.0, 12.0
    loop = adrc_controller(
        _double_integrator(), 0, 2.0, wc, wo, states=["pos", "vel"], inputs=["force"], parameters=["k"]
    )
    assert loop.relative_degree == 2 and loop.eso.order == 3
    assert loop.states.names == ("pos", "vel", "eso_z1", "eso_z2", "eso_z3")
    assert loop.inputs.names == ("pos_ref",) and loop.control_input == "force"
    sys = linearise(loop, p0=[0.0])
    expected = np.polymul(np.poly([-wc] * 2), np.poly([-wo] * 3))
    np.testing.assert_allclose(np.poly(sys.A), expected, rtol=1e-12)
    assert list(sys.state_labels) == list(loop.states.names)
    # the DC gain from the set-point to the position is 1 (integral action of the ESO)
    assert float(np.real(sys[0, 0](0j))) == pytest.approx(1.0, rel=1e-9)
    assert controller_gains(2, wc) == (9.0, 6.0) and controller_gains(1, wc) == (3.0,)


def test_adrc_simulation_matches_solve_ivp():
    """Fixed-step RK4 (dt = 1 ms) vs DOP853 (rtol 1e-11): states agree to 1e-9."""
    loop = adrc_controller(_double_integrator(1.5, 0.8), 0, 1.0, 2.0, 10.0)  # b0 ≠ b, damping
    sim = loop.simulate(4.0, 1e-3, u=[1.0], p=[0.0])
    ref = solve_ivp(
        lambda _t, x: np.asarray(loop.f(x, [1.0], [0.0]), dtype=float).ravel(),
        (0.0, 4.0),
        sim.states[0],
        method="DOP853",
        t_eval=sim.t,
        rtol=1e-11,
        atol=1e-12,
    )
    assert np.abs(sim.states - ref.y.T).max() < 1e-9
    assert sim.states[-1, 0] == pytest.approx(1.0, abs=0.02)  # reaches the set-point despite b0 ≠ b
    assert sim.outputs.shape == (sim.t.size, 3)


def test_adrc_relative_degree_one_and_ode_model():
    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("a")
    fn = ca.Function("ode", [x, u, p], [-p * x + 3 * u], ["x", "u", "p"], ["xdot"])
    loop = adrc_controller(fn, 0, 3.0, 4.0, 20.0)
    assert loop.relative_degree == 1 and loop.eso.order == 2
    # a = 0: a pure integrator, the separation (s + ω_c)(s + ω_o)^2 holds exactly
    sys = linearise(loop, p0=[0.0])
    np.testing.assert_allclose(np.poly(sys.A), np.polymul([1, 4.0], np.poly([-20.0, -20.0])), rtol=1e-12)
    # a = 1 is part of the disturbance f = −a x: the loop stays stable, the poles move
    assert np.all(np.linalg.eigvals(linearise(loop, p0=[1.0]).A).real < 0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"output": "nope"}, "unknown x entry 'nope'"),
        ({"output": 5}, "output must be"),
        ({"b0": float("inf")}, "b0 must be finite"),
        ({"controller_bandwidth": 0.0}, "controller_bandwidth must be > 0"),
        ({"eso": design_eso(2, 2.0, bandwidth=5.0)}, "eso must be an ESODesign of order 3"),
    ],
)
def test_adrc_bad_input(kwargs, message):
    args = {"ode": _double_integrator(), "output": 0, "b0": 2.0, "controller_bandwidth": 1.0}
    args.update(kwargs)
    with pytest.raises(ModelError, match=message):
        adrc_controller(**args)


def test_adrc_rejects_uncontrolled_output_and_bad_functions():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 0)
    fn = ca.Function("ode", [x, u, p], [ca.vertcat(u[0], -x[1])], ["x", "u", "p"], ["xdot"])
    with pytest.raises(ModelError, match="name one"):
        adrc_controller(fn, 0, 1.0, 1.0)
    with pytest.raises(ModelError, match="no relative degree"):
        adrc_controller(fn, 1, 1.0, 1.0, control_input=0)
    bad = ca.Function("f", [x, u], [x], ["x", "u"], ["xdot"])
    with pytest.raises(ModelError, match="must be ode\\(x, u, p\\)"):
        adrc_controller(bad, 0, 1.0, 1.0)


def test_cut_is_the_loop_broken_at_the_plant_input_with_the_eso_on_the_controller_side():
    """L = −u_c/u_p of ``cut`` equals the hand-built 2-DOF loop C(s)·P(s) (1e-10 relative).

    Plant y' = b u (b = 3) under first-order ADRC with b0 = 2: the controller is the ESO
    z' = A z + B_0 u + β (y − z1) with u = −(k1 z1 + z2)/b0 (r = 0) — the ESO driven by the
    controller's own u, so C(s) = K (sI − A + B_0 K + β c)^−1 β; the loop is L = C(s) b/s.
    An ESO fed what reaches the plant instead would compensate any gain change at the break:
    an infinite gain margin that the real loop does not have.
    """
    b, b0, wc, wo = 3.0, 2.0, 4.0, 20.0
    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    fn = ca.Function("ode", [x, u, p], [b * u], ["x", "u", "p"], ["xdot"])
    loop = adrc_controller(fn, 0, b0, wc, wo)
    xs, ups = ca.SX.sym("x", loop.states.size), ca.SX.sym("up")
    xdot, u_c = loop.cut(xs, ups, ca.DM.zeros(loop.inputs.size), ca.DM.zeros(1))
    jac = ca.Function("j", [xs, ups], [ca.jacobian(xdot, xs), ca.jacobian(xdot, ups), ca.jacobian(u_c, xs)])
    A, B, C = (np.asarray(m, dtype=float) for m in jac(np.zeros(loop.states.size), 0.0))
    beta = np.array([[2 * wo], [wo**2]])
    Ae, Be, ce = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[b0], [0.0]]), np.array([[1.0, 0.0]])
    K = np.array([[wc, 1.0]]) / b0
    for w in (0.1, 1.0, 4.0, 20.0, 300.0):
        s = 1j * w
        l_cut = -(C @ np.linalg.solve(s * np.eye(3) - A, B))[0, 0]
        c_s = (K @ np.linalg.solve(s * np.eye(2) - Ae + Be @ K + beta @ ce, beta))[0, 0]
        assert l_cut == pytest.approx(c_s * b / s, rel=1e-10), w
