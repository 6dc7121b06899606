"""ESO (``models/eso.py``): dynamics, poles, Jacobians, the fal gain and the design."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from conftest import fd_jacobian

from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.models.eso import (
    MAX_ESO_ORDER,
    ESOGains,
    design_eso,
    eso_error_poles,
    eso_model,
    eso_rhs,
    fal,
)


def test_fal_branches_and_linear_case():
    assert fal(0.3, 1.0, 0.01) == 0.3
    assert fal(0.25, 0.5, 0.01) == pytest.approx(0.5)  # |e|^α outside the zone
    assert fal(-0.25, 0.5, 0.01) == pytest.approx(-0.5)
    assert fal(0.005, 0.5, 0.01) == pytest.approx(0.005 / 0.1)  # e / δ^(1-α) inside
    e = ca.SX.sym("e")
    f = ca.Function("f", [e], [fal(e, 0.5, 0.01)])
    for v in (-0.3, -0.004, 0.002, 0.7):
        assert float(f(v)) == pytest.approx(fal(v, 0.5, 0.01), rel=1e-14)
    # continuity at |e| = δ
    assert fal(0.01 + 1e-12, 0.5, 0.01) == pytest.approx(fal(0.01, 0.5, 0.01), abs=1e-9)


def test_linear_eso_error_poles_are_roots_of_characteristic_polynomial():
    for gains in (ESOGains.paper(), ESOGains.from_bandwidth(20.0), ESOGains(beta1=30.0, beta2=50.0)):
        model = eso_model(gains)
        z, y, u = ca.SX.sym("z", 4), ca.SX.sym("y", 2), ca.SX.sym("u", 2)
        a = ca.Function("A", [z, y, u], [ca.jacobian(model.f(z, y, u), z)])
        eig = np.sort_complex(np.linalg.eigvals(np.asarray(a(np.zeros(4), np.zeros(2), np.zeros(2)))))
        roots = np.roots([1.0, gains.beta1, gains.beta2])
        expected = np.sort_complex(np.concatenate([roots, roots]))  # two identical channels
        np.testing.assert_allclose(eig, expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.sort_complex(model.poles()), np.sort_complex(roots), rtol=1e-12)
    paper = np.sort(eso_error_poles(160.0, 110.0).real)
    np.testing.assert_allclose(paper, [-159.3, -0.69], atol=0.01)  # the paper's gains: s² + 160 s + 110


def _eso_tracking(gains, d, duration):
    """Integrate v̇ = d + u(t) with the ESO alongside (cvodes, tight tolerances)."""
    model = eso_model(gains)
    s, t = ca.SX.sym("s", 6), ca.SX.sym("t")
    v, z = s[0:2], s[2:6]
    u = ca.vertcat(0.5 * ca.sin(2 * t), -0.3 * ca.cos(t))
    ode = ca.vertcat(d + u, model.f(z, v, u))
    integ = ca.integrator(
        "eso_test",
        "cvodes",
        {"x": s, "t": t, "ode": ode},
        0.0,
        [duration],
        {"reltol": 1e-10, "abstol": 1e-12},
    )
    return np.asarray(integ(x0=[0.2, -0.1, 0, 0, 0, 0])["xf"]).ravel()


def test_linear_eso_converges_to_constant_disturbance():
    d = np.array([-0.7, 2.5])
    final = _eso_tracking(ESOGains.from_bandwidth(20.0), d, 3.0)
    np.testing.assert_allclose(final[4:6], d, atol=1e-8)  # z2 -> x_t
    np.testing.assert_allclose(final[2:4], final[0:2], atol=1e-8)  # z1 -> v
    slow = _eso_tracking(ESOGains.paper(), d, 3.0)  # pole -0.69: still far after 3 s
    assert np.max(np.abs(slow[4:6] - d)) > 0.05 * np.max(np.abs(d))


def test_fal_eso_converges_near_disturbance():
    d = np.array([1.5, -1.0])
    gains = ESOGains(beta1=40.0, beta2=400.0 * 0.01**0.5, alpha=0.5, delta=0.01)
    final = _eso_tracking(gains, d, 6.0)
    np.testing.assert_allclose(final[4:6], d, atol=1e-4)


def test_eso_jacobian_matches_finite_differences():
    model = eso_model(ESOGains(beta1=40, beta2=400, alpha=0.5, delta=0.01))
    rng = np.random.default_rng(0)
    z0, y0, u0 = rng.normal(size=4), rng.normal(size=2), rng.normal(size=2)
    z = ca.SX.sym("z", 4)
    jac = ca.Function("J", [z], [ca.jacobian(model.f(z, y0, u0), z)])
    num = fd_jacobian(lambda zz: np.asarray(model.f(zz, y0, u0)).ravel(), z0)
    np.testing.assert_allclose(np.asarray(jac(z0)), num, rtol=1e-6, atol=1e-6)


def test_bad_eso_gains_raise():
    with pytest.raises(ConfigError, match="beta1"):
        ESOGains(beta1=float("nan"), beta2=1.0)
    with pytest.raises(ConfigError, match="beta2 must be > 0"):
        ESOGains(beta1=1.0, beta2=-3.0)
    with pytest.raises(ConfigError, match="eso bandwidth"):
        ESOGains.from_bandwidth(-1.0)


# -- Written against the survivors of the mutation run of models/eso.py ----------------------------


# --------------------------------------------------------------------------- ESO
def test_fal_on_numbers_is_a_float_with_both_zones():
    """fal(e) = |e|^α sign(e) outside the linear zone, e/δ^(1−α) inside, as Python floats.

    Written against a mutation-run survivor of models/eso.py.
    """
    for e in (0.5, -0.5, 0.004, -0.004, 0.0):
        got = fal(e, 0.5, 0.01)
        assert type(got) is float
        expected = math.copysign(abs(e) ** 0.5, e) if abs(e) > 0.01 else e / 0.01**0.5
        assert got == pytest.approx(expected, rel=1e-15, abs=0.0)
    assert fal(-0.3, 1.0, 0.01) == -0.3


def test_eso_rhs_defaults_to_the_linear_observer_and_its_delta_is_0_01():
    """ż against the two-channel formulas written out by hand (to 1e-12): linear by default,
    and fal with δ = 0.01 when only α is given.

    Written against a mutation-run survivor of models/eso.py.
    """
    z, y, u = [0.4, -0.2, 1.5, 0.3], [0.1, 0.05], [0.7, -0.4]
    b1, b2 = 30.0, 200.0
    e = [z[0] - y[0], z[1] - y[1]]
    lin = [z[2] - b1 * e[0] + u[0], z[3] - b1 * e[1] + u[1], -b2 * e[0], -b2 * e[1]]
    np.testing.assert_allclose(
        np.asarray(ca.DM(eso_rhs(*map(ca.DM, (z, y, u)), b1, b2))).ravel(), lin, atol=1e-12
    )
    nl = lin[:2] + [-b2 * fal(e[0], 0.5, 0.01), -b2 * fal(e[1], 0.5, 0.01)]
    got = eso_rhs(*map(ca.DM, (z, y, u)), b1, b2, alpha=0.5)
    np.testing.assert_allclose(np.asarray(ca.DM(got)).ravel(), nl, atol=1e-12)


def test_eso_model_initial_state_and_argument_checks():
    """Written against a mutation-run survivor of models/eso.py."""
    model = eso_model()
    assert model.n_states == 4
    np.testing.assert_array_equal(model.x0(), np.zeros(4))
    np.testing.assert_array_equal(model.x0((0.5, 0.1), (2.0, -1.0)), [0.5, 0.1, 2.0, -1.0])
    with pytest.raises(TypeError, match="gains must be ESOGains, got tuple"):
        eso_model((80.0, 1600.0))  # type: ignore[arg-type]
    assert design_eso(MAX_ESO_ORDER, 1.0, bandwidth=2.0).order == MAX_ESO_ORDER == 8
    with pytest.raises(ModelError, match="order"):
        design_eso(MAX_ESO_ORDER + 1, 1.0, bandwidth=2.0)


def test_eso_design_initial_state_gains_and_conversion():
    """x0 places y, its derivatives and f in their states; the order-2 design converts to
    ESOGains (with the fal exponent of the last state) and nothing else does.

    Written against a mutation-run survivor of models/eso.py.
    """
    d4 = design_eso(4, 2.0, bandwidth=3.0)
    np.testing.assert_array_equal(d4.x0(), np.zeros(4))
    extra = [0.1, 0.2, 9.9, 9.9, 9.9]  # only ẏ, ÿ have a state; the rest is ignored
    np.testing.assert_array_equal(d4.x0(0.5, extra, disturbance=-1.5), [0.5, 0.1, 0.2, -1.5])
    np.testing.assert_array_equal(d4.x0(0.5, [0.1]), [0.5, 0.1, 0.0, 0.0])
    assert d4.gains == d4.beta == (12.0, 54.0, 108.0, 81.0)  # binomial: C(4, i) 3^i
    with pytest.raises(ModelError, match="only an order-2 ESO"):
        d4.to_gains()
    d2 = design_eso(2, 1.0, bandwidth=10.0, nonlinear={"alpha": 0.7})
    assert d2.to_gains() == ESOGains(beta1=20.0, beta2=100.0, alpha=0.7, delta=0.01)
    with pytest.raises(ModelError, match="only an order-2 ESO"):
        design_eso(2, 1.0, bandwidth=10.0, nonlinear={"alpha": [0.5, 0.5]}).to_gains()


def test_nonlinear_eso_defaults_and_checks():
    """nonlinear={} means α = 0.5 on the last state, δ = 0.01; α = 1 is allowed, 0 is not;
    a non-mapping is refused.

    Written against a mutation-run survivor of models/eso.py.
    """
    d = design_eso(3, 1.0, bandwidth=5.0, nonlinear={})
    assert d.alpha == (1.0, 1.0, 0.5) and d.delta == 0.01
    assert design_eso(3, 1.0, bandwidth=5.0, nonlinear={"alpha": 1.0}).alpha == (1.0, 1.0, 1.0)
    with pytest.raises(ModelError, match=r"in \(0, 1\], got 0.0"):
        design_eso(3, 1.0, bandwidth=5.0, nonlinear={"alpha": 0.0})
    with pytest.raises(ModelError, match="nonlinear must be a mapping with 'alpha' and 'delta', got float"):
        design_eso(3, 1.0, bandwidth=5.0, nonlinear=0.5)  # type: ignore[arg-type]
