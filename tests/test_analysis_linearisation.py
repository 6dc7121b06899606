"""Exact linearisation: known-answer poles, finite-difference cross-checks, linear vs nonlinear."""

from __future__ import annotations

import casadi as ca
import control
import numpy as np
import pytest
from conftest import sorted_poles

from dmeda_ctrl.analysis.error_models import tracking_error_loop, tracking_error_model
from dmeda_ctrl.analysis.linearisation import (
    LinearisationResult,
    TimeVaryingLinearisation,
    finite_difference_jacobians,
    function_jacobians,
    linearise,
    linearise_along,
    linearise_function,
)
from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.eso import eso_model
from dmeda_ctrl.models.plant import plant_model


def _eso_point():
    return {"z": np.zeros(4), "y": np.zeros(2), "u": np.zeros(2)}


@pytest.mark.parametrize("beta1,beta2", [(160.0, 110.0), (10.0, 5.0), (3.0, 40.0), (1e3, 2e4)])
def test_linearised_eso_poles_are_roots_of_characteristic_polynomial(beta1, beta2):
    lin = linearise_function(eso_model(ESOGains(beta1, beta2)).f, _eso_point(), states="z", inputs=("y", "u"))
    assert lin.A.shape == (4, 4) and lin.B.shape == (4, 4)
    expected = sorted_poles(np.roots([1.0, beta1, beta2]))
    for ch in (0, 1):  # per channel: states (z1_i, z2_i) = (ch, ch + 2)
        idx = [ch, ch + 2]
        got = sorted_poles(np.linalg.eigvals(lin.A[np.ix_(idx, idx)]))
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=0)
    # the two channels do not couple
    assert lin.A[0, 1] == 0 and lin.A[2, 1] == 0 and lin.A[1, 0] == 0


@pytest.mark.parametrize("w", [0.5, 20.0, 40.0, 300.0])
def test_bandwidth_parameterisation_gives_double_pole(w):
    lin = linearise_function(
        eso_model(ESOGains.from_bandwidth(w)).f, _eso_point(), states="z", inputs=("y", "u")
    )
    sub = lin.A[np.ix_([0, 2], [0, 2])]
    # characteristic polynomial (s + w)^2 exactly; eigenvalues of a double pole are only
    # accurate to ~sqrt(eps), so they are compared with a looser tolerance
    np.testing.assert_allclose(np.poly(sub), [1.0, 2 * w, w * w], rtol=1e-12)
    np.testing.assert_allclose(np.linalg.eigvals(sub), [-w, -w], rtol=1e-6)


def test_statespace_has_named_signals():
    lin = linearise_function(
        eso_model().f,
        _eso_point(),
        states="z",
        inputs=("y", "u"),
        state_names=("z1_v", "z1_omega", "z2_v", "z2_omega"),
    )
    sys = lin.to_statespace()
    assert sys.state_labels == ["z1_v", "z1_omega", "z2_v", "z2_omega"]
    assert sys.input_labels == ["y[0]", "y[1]", "u[0]", "u[1]"]
    assert sys.nstates == 4


def test_plant_jacobians_match_finite_differences():
    plant = plant_model()
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = np.array(
            [*rng.normal(size=2), rng.uniform(-3, 3), rng.uniform(0.05, 1.0), rng.uniform(0.05, 0.5)]
        )
        point = {"x": x, "u": rng.normal(size=2), "p": plant.p0, "w": rng.normal(size=5)}
        lin = linearise_function(plant.f, point, states="x", inputs=("u", "w"))
        A, B = finite_difference_jacobians(plant.f, point, states="x", inputs=("u", "w"), step=1e-7)
        np.testing.assert_allclose(lin.A, A, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(lin.B, B, rtol=1e-6, atol=1e-6)


def test_fal_eso_and_tracking_loop_jacobians_match_finite_differences():
    eso = eso_model(ESOGains(40.0, 400.0, alpha=0.5, delta=0.01))
    point = {"z": np.array([0.6, 0.1, -0.3, 0.2]), "y": np.array([0.5, 0.0]), "u": np.array([0.2, -0.1])}
    lin = linearise_function(eso.f, point, states="z", inputs=("y", "u"))  # |e| = 0.1 > delta: power branch
    A, B = finite_difference_jacobians(eso.f, point, states="z", inputs=("y", "u"), step=1e-7)
    np.testing.assert_allclose(lin.A, A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(lin.B, B, rtol=1e-6, atol=1e-6)
    loop = tracking_error_loop()
    x = loop.x0 + np.array([0.01, -0.02, 0.03, 0.05, 0.1, 0.0, 0.0, 0.1, -0.1])
    point = {"x": x, "w": np.zeros(5)}
    lin = linearise_function(loop.f, point, states="x", inputs=("w",))
    A, B = finite_difference_jacobians(loop.f, point, states="x", inputs=("w",), step=1e-7)
    np.testing.assert_allclose(lin.A, A, rtol=1e-5, atol=1e-5 * np.abs(lin.A).max())


def test_fal_eso_linear_zone_poles():
    g = ESOGains(160.0, 110.0, alpha=0.5, delta=0.01)
    lin = linearise_function(eso_model(g).f, _eso_point(), states="z", inputs=("y", "u"))
    got = sorted_poles(np.linalg.eigvals(lin.A[np.ix_([0, 2], [0, 2])]))
    np.testing.assert_allclose(got, sorted_poles(np.roots([1.0, 160.0, g.linear_zone_beta2])), rtol=1e-9)


def test_world_frame_closed_loop_linearisation_is_time_invariant_and_agrees():
    from dmeda_ctrl.models.tracking_loop import closed_loop

    config = default_config()
    loop = closed_loop(config, reference="line")
    steady = tracking_error_loop(config).x0

    def point(t):
        x = np.array([0.5 * t, 0.0, 0.0, 0.5, 0.0, 0.5, 0.0, steady[7], steady[8]])
        return {"x": x, "t": t, "p": loop.p0}

    tv = linearise_along(loop.f, [1.0, 3.0, 7.5], point, states="x", inputs=())
    assert tv.is_time_invariant(1e-9)
    ev_world = sorted_poles(tv.models[0].eigenvalues)
    ev_error = sorted_poles(tracking_error_model(config).eigenvalues)
    np.testing.assert_allclose(ev_world, ev_error, rtol=1e-7, atol=1e-7)


def test_linearise_rejects_bad_requests():
    f = eso_model().f
    with pytest.raises(AnalysisError, match="misses input"):
        linearise_function(f, {"z": np.zeros(4), "y": np.zeros(2)}, states="z", inputs=("y",))
    with pytest.raises(AnalysisError, match="unknown input"):
        linearise_function(f, {**_eso_point(), "q": 1.0}, states="z", inputs=("y",))
    with pytest.raises(AnalysisError, match="not finite"):
        linearise_function(f, {**_eso_point(), "y": [np.nan, 0.0]}, states="z", inputs=("y",))
    with pytest.raises(AnalysisError, match="needs 2 values"):
        linearise_function(f, {**_eso_point(), "y": [0.0]}, states="z", inputs=("y",))
    with pytest.raises(AnalysisError, match="no input 'x'"):
        linearise_function(f, _eso_point(), states="x", inputs=("y",))
    with pytest.raises(AnalysisError, match="casadi.Function"):
        linearise_function(lambda x: x, {}, states="x")
    with pytest.raises(AnalysisError, match="at least one"):
        linearise_along(f, [], lambda t: _eso_point(), states="z")
    with pytest.raises(AnalysisError, match="not the size"):
        xs = ca.SX.sym("x", 2)
        g = ca.Function("g", [xs], [xs[0]], ["x"], ["y"])
        linearise_function(g, {"x": [0, 0]}, states="x", inputs=())


# --------------------------------------------------------------------------- linearise(ode, x0, u0, p0)
def test_linearise_any_model_names_its_signals():
    from dmeda_ctrl.analysis import linearise
    from examples.cartpole import cartpole_system, plant_polynomials

    model = cartpole_system().derive()
    sys = linearise(model)  # hanging equilibrium at the defaults
    assert isinstance(sys, control.StateSpace)
    assert sys.state_labels == ["x", "theta", "dx", "dtheta"] and sys.input_labels == ["F"]
    assert sys.output_labels == sys.state_labels
    _q, d = plant_polynomials(model.p0)
    np.testing.assert_allclose(
        sorted_poles(np.linalg.eigvals(sys.A)), sorted_poles(np.roots(d[::-1])), atol=1e-12
    )
    part = linearise(model, outputs=["x"])
    assert part.output_labels == ["x"] and part.C.shape == (1, 4)
    with pytest.raises(AnalysisError, match="unknown output 'y'"):
        linearise(model, outputs=["y"])
    with pytest.raises(AnalysisError, match="not an equilibrium"):
        linearise(model, x0=[0.0, 0.3, 0.0, 0.0])
    tilted = linearise(model, x0=[0.0, 0.3, 0.0, 0.0], equilibrium=False)
    assert not np.allclose(tilted.A, sys.A)
    # a bare Function: default names, parameters needed
    with pytest.raises(AnalysisError, match="p0 is needed"):
        linearise(model.ode(), x0=np.zeros(4))
    bare = linearise(model.ode(), np.zeros(4), [0.0], model.p0, states=["a", "b", "c", "d"])
    assert bare.state_labels == ["a", "b", "c", "d"] and bare.input_labels == ["u"]
    with pytest.raises(AnalysisError, match="inputs x, u, p"):
        linearise(eso_model().f)


def test_closed_loop_statespace_uses_layout_names():
    from dmeda_ctrl.models.tracking_loop import closed_loop

    loop = closed_loop(reference="line")
    x0 = loop.x0()
    lin = linearise_function(loop, {"x": x0, "t": 0.0, "p": loop.p0}, states="x", inputs=())
    assert lin.to_statespace().state_labels == list(loop.states.names)
    plant = plant_model()
    point = {"x": [0, 0, 0, 0.5, 0], "u": [0, 0], "p": plant.p0, "w": np.zeros(5)}
    sys = linearise_function(plant, point, inputs=("u", "w")).to_statespace()
    assert sys.input_labels == [
        "tau_r",
        "tau_l",
        "force_x",
        "force_y",
        "force_theta",
        "accel_v",
        "accel_omega",
    ]


def test_moved_names_are_still_importable_from_linearisation():
    """The result classes (``linearisation_result``) and the Jacobians (``linearisation_jacobians``)
    moved to modules of their own; the imports from ``linearisation`` give the same objects, and
    the API documents them once, where they are defined (not in ``linearisation.__all__``)."""
    from dmeda_ctrl.analysis import linearisation, linearisation_jacobians, linearisation_result

    assert LinearisationResult is linearisation_result.LinearisationResult
    assert TimeVaryingLinearisation is linearisation_result.TimeVaryingLinearisation
    assert finite_difference_jacobians is linearisation_jacobians.finite_difference_jacobians
    assert function_jacobians is linearisation_jacobians.function_jacobians
    for module in (linearisation_result, linearisation_jacobians):
        for name in module.__all__:
            assert getattr(linearisation, name) is getattr(module, name), name
            assert name not in linearisation.__all__, name


# -- From the mutation run of analysis/linearisation.py --------------------------------------------
# Tests written against mutants of ``analysis/linearisation.py`` that survived (docs/testing.rst).
#
# The model is a damped oscillator with a known linearisation::
#
#     ẋ0 = x1,   ẋ1 = −p x0 − 0.5 x1 + 2 u − x1³      →   A = [[0, 1], [−p, −0.5 − 3 x1²]],  B = [[0], [2]]
#
# so every matrix is checked against a closed form (to 1e-12).


P = 4.0


def _toy() -> ca.Function:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p")
    xdot = ca.vertcat(x[1], -p * x[0] - 0.5 * x[1] + 2 * u - x[1] ** 3)
    return ca.Function("toy", [x, u, p], [xdot, 3 * x], ["x", "u", "p"], ["xdot", "y2"])


def _point(x1: float = 0.0) -> dict[str, object]:
    return {"x": [0.3, x1], "u": 0.1, "p": P}


def test_toy_matches_its_closed_form():
    """Written against a mutation-run survivor of analysis/linearisation.py."""
    lin = linearise_function(_toy(), _point(0.2), states="x", inputs=("u",))
    np.testing.assert_allclose(lin.A, [[0.0, 1.0], [-P, -0.5 - 3 * 0.04]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.B, [[0.0], [2.0]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.residual, [0.2, -P * 0.3 - 0.1 + 0.2 - 0.008], rtol=1e-12)
    assert lin.n_states == 2


def test_result_arrays_are_read_only():
    """Kills ``a.setflags(write=False)`` removed / ``write=True`` in ``_freeze``.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    lin = linearise_function(_toy(), _point(), states="x", inputs=("u",))
    for arr in (lin.A, lin.B, lin.C, lin.D, lin.residual, *lin.point.values()):
        assert not arr.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        lin.A[0, 0] = 1.0


def test_statespace_is_named_after_the_function_and_to_dict_holds_the_model():
    """Kills ``function_name or None`` -> ``and`` and ``to_dict`` returning None.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    lin = linearise_function(_toy(), _point(), states="x", inputs=("u",))
    assert lin.to_statespace().name == "toy"
    d = lin.to_dict()
    assert d["function"] == "toy"
    assert d["states"] == ["x[0]", "x[1]"] and d["inputs"] == ["u"] and d["outputs"] == ["x[0]", "x[1]"]
    for key in "ABCD":
        np.testing.assert_array_equal(d[key], getattr(lin, key))
    roots = np.roots([1.0, 0.5, P])
    np.testing.assert_allclose(np.sort_complex(d["eigenvalues"]), np.sort_complex(roots), rtol=1e-12)
    assert set(d["point"]) == {"x", "u", "p"}


def test_default_signal_names():
    """Kills the default names ``base[i]`` lost (``return None``) and the scalar rule
    ``n > 1`` -> ``>=`` / ``> 2``: a 2-vector is ``x[0], x[1]``, a scalar is ``x``.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    lin = linearise_function(_toy(), _point(), states="x", inputs=("u", "p"), outputs="y2")
    assert lin.state_names == ("x[0]", "x[1]")
    assert lin.input_names == ("u", "p")
    assert lin.output_names == ("y[0]", "y[1]")
    np.testing.assert_array_equal(lin.C, 3 * np.eye(2))
    s = ca.SX.sym("s")
    g = ca.Function("g", [s], [-2 * s, s], ["x"], ["xdot", "y"])
    one = linearise_function(g, {"x": 1.0}, states="x", inputs=(), outputs="y")
    assert one.state_names == ("x",) and one.output_names == ("y",)
    assert one.B.shape == (1, 0) and one.D.shape == (1, 0)
    np.testing.assert_array_equal(one.A, [[-2.0]])


def test_wrong_number_of_names_is_an_error():
    """Kills the length check of given names removed.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    with pytest.raises(AnalysisError, match="state has 2 entries but 3 names were given"):
        linearise_function(_toy(), _point(), states="x", inputs=("u",), state_names=("a", "b", "c"))
    with pytest.raises(AnalysisError, match="input has 1 entries but 2 names were given"):
        linearise_function(_toy(), _point(), states="x", inputs=("u",), input_names=("a", "b"))


def test_output_function_gives_c_and_d():
    """Kills the ``isinstance(outputs, ca.Function)`` branch removed: ``y = x0 + 3u`` has
    C = [[1, 0]], D = [[3]] (exact).

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    h = ca.Function("h", [x, u], [x[0] + 3 * u], ["x", "u"], ["y"])
    lin = linearise_function(_toy(), _point(), states="x", inputs=("u",), outputs=h)
    np.testing.assert_array_equal(lin.C, [[1.0, 0.0]])
    np.testing.assert_array_equal(lin.D, [[3.0]])
    assert lin.output_names == ("y",)


def test_output_function_with_unknown_inputs_is_an_error():
    """Written against a mutation-run survivor of analysis/linearisation.py."""
    q = ca.SX.sym("q")
    h = ca.Function("h", [q], [q], ["q"], ["y"])
    with pytest.raises(
        AnalysisError, match=r"output Function 'h' needs inputs \['q'\] that 'toy' does not have"
    ):
        linearise_function(_toy(), _point(), states="x", inputs=("u",), outputs=h)


def test_unknown_derivative_and_state_as_input_are_errors():
    """Kills the ``derivative not in outs`` and the ``states in inputs`` checks removed.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    with pytest.raises(AnalysisError, match="toy: no output 'nope'; outputs are"):
        linearise_function(_toy(), _point(), states="x", inputs=("u",), derivative="nope")
    with pytest.raises(AnalysisError, match="'x' cannot be both the state and an input"):
        linearise_function(_toy(), _point(), states="x", inputs=("x", "u"))


def _ode() -> ca.Function:
    """The toy as ``ode(x, u, p) -> xdot`` (no layouts: every default comes from the rules)."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p")
    xdot = ca.vertcat(x[1], -p * x[0] - 0.5 * x[1] + 2 * u - x[1] ** 3)
    return ca.Function("ode", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


def test_linearise_defaults_u0_to_zero_and_needs_p0_without_layouts():
    """Kills ``return np.zeros(size)`` -> None and ``size == 0`` -> ``size == 1`` in
    ``_default_vector``: u0 defaults to 0, a missing x0 or p0 (no layout) is an error, an
    empty p needs no value.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    sys = linearise(_ode(), x0=[0.0, 0.0], p0=[P])
    np.testing.assert_allclose(sys.A, [[0.0, 1.0], [-P, -0.5]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sys.B, [[0.0], [2.0]], rtol=1e-12, atol=1e-12)
    with pytest.raises(AnalysisError, match="p0 is needed: the model has no p layout with defaults"):
        linearise(_ode(), x0=[0.0, 0.0])
    with pytest.raises(AnalysisError, match="x0 is needed: the model has no x layout with defaults"):
        linearise(_ode(), p0=[P])
    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p", 0)
    free = ca.Function("free", [x, u, p], [-x + u], ["x", "u", "p"], ["xdot"])
    np.testing.assert_array_equal(linearise(free, x0=[0.0]).A, [[-1.0]])


def test_linearise_equilibrium_tolerance_is_tol_times_the_point_size():
    """Kills the default ``tol=1e-8`` changed, ``max(1.0, ...)`` -> ``max(2.0, ...)``,
    ``drift <= tol * scale`` -> ``<`` and ``tol * scale`` -> ``tol / scale``.

    At ``x = (0, δ)``, ``u = 0`` the drift max|ẋ| is exactly δ (ẋ0 = x1; |ẋ1| ≈ δ/2) and the
    scale is 1.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    with pytest.raises(
        AnalysisError, match=r"ode: the point is not an equilibrium \(max \|xdot\| = 1.5e-08\)"
    ):
        linearise(_ode(), x0=[0.0, 1.5e-8], p0=[P])
    linearise(_ode(), x0=[0.0, 0.5e-8], p0=[P])
    linearise(_ode(), x0=[0.0, 1.5e-8], p0=[P], equilibrium=False)
    linearise(_ode(), x0=[0.0, 0.0], p0=[P], tol=0.0)  # exact equilibrium: drift 0 <= 0
    # scale = max(1, |x0|, |u0|) = 20: a drift of 5e-8 is within 1e-8 x 20
    linearise(_ode(), x0=[10.0, 5e-8], u0=[P * 10.0 / 2.0], p0=[P], tol=1e-8)
    with pytest.raises(AnalysisError, match="not an equilibrium"):
        linearise(_ode(), x0=[10.0, 5e-6], u0=[P * 10.0 / 2.0], p0=[P], tol=1e-8)


def test_linearise_along_rejects_non_finite_times():
    """Kills the finiteness check of the sample times removed.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    with pytest.raises(AnalysisError, match="linearise_along: sample times must be finite"):
        linearise_along(_toy(), [0.0, np.nan], lambda t: _point(), states="x", inputs=("u",))
    tv = linearise_along(_toy(), [0.0, 1.0], lambda t: _point(0.1 * t), states="x", inputs=("u",))
    np.testing.assert_allclose(tv.A[1, 1, 1], -0.5 - 3 * 0.01, rtol=1e-12)
    assert not tv.is_time_invariant()
