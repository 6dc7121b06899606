"""``analysis/model_loop.py``: any closed loop at its operating point, cross-checked.

Independent paths: python-control on the same linearisation (poles, margins; 1e-9
relative), central finite differences of the loop Function (1e-7), closed forms of the
mass-spring-damper.
"""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest
from conftest import FIXTURES

from dmeda_ctrl.analysis.linearisation import finite_difference_jacobians, linearise_function
from dmeda_ctrl.analysis.model_loop import LoopCut, analyse_model_loop
from dmeda_ctrl.analysis.stability_analysis_margins import GAIN_MARGIN_INFINITE, MARGIN_EPSW
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.io import dumps_json
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.user_model import ControllerSpec

PLANTS = FIXTURES / "models" / "plants.py"
MSD = ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0)
MOTOR_SPEED = ControllerSpec(output="omega", b0=2.0, controller_bandwidth=5.0)
MOTOR_ANGLE = ControllerSpec(output="theta", b0=2.0, controller_bandwidth=5.0)


def _loop(func: str, spec: ControllerSpec | None, **kw):
    return resolve_model(f"{PLANTS}:{func}", controller=spec, **kw)


@pytest.fixture(scope="module", params=["msd", "motor_angle", "msd_trimmed"])
def case(request):
    """A resolved loop and its analysis."""
    ml = {
        "msd": lambda: _loop("msd", MSD),
        "motor_angle": lambda: _loop("motor", MOTOR_ANGLE),
        "msd_trimmed": lambda: _loop("msd", MSD, x0={"pos": 0.5}, trim=True, parameters={"c": 1.0}),
    }[request.param]()
    return ml, analyse_model_loop(ml)


def _rel(a, b):
    a, b = np.asarray(a, dtype=complex), np.asarray(b, dtype=complex)
    return float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))


def test_linearisation_equals_central_differences(case):
    ml, res = case
    A_fd, B_fd = finite_difference_jacobians(ml.loop.f, ml.point(), step=1e-6)
    scale = max(1.0, np.abs(res.linear.A).max())
    assert np.abs(res.linear.A - A_fd).max() <= 1e-7 * scale
    assert np.abs(res.linear.B - B_fd).max() <= 1e-7 * max(1.0, np.abs(res.linear.B).max())


def test_poles_equal_python_control_on_the_same_linearisation(case):
    _, res = case
    sys = control.ss(res.linear.A, res.linear.B, res.linear.C, res.linear.D)
    ref = np.asarray(control.poles(sys))
    ours = res.closed_loop.eigenvalues
    assert _rel(np.sort_complex(ours), np.sort_complex(ref)) <= 1e-9


def test_margins_equal_python_control_on_the_full_cut_loop(case):
    """python-control on L = −C(sI − A)⁻¹B of the linearised cut, without our minimal realisation."""
    ml, res = case
    lin = linearise_function(
        ml.loop.cut,
        {"x": ml.x0, "u_p": [0.0], "u": ml.u0, "p": ml.p0},
        states="x",
        inputs=("u_p",),
        outputs="u_c",
        derivative="xdot",
    )
    L = control.ss(lin.A, lin.B, -lin.C, -lin.D)
    gm, pm, _sm, _wpc, wgc, _ = control.stability_margins(L, epsw=MARGIN_EPSW)
    (c,) = res.channels
    assert c.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert c.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-9)
    _, pms, _, _, wgcs, _ = control.stability_margins(L, epsw=MARGIN_EPSW, returnall=True)
    delay = min(math.radians(p % 360.0) / w for p, w in zip(pms, wgcs))  # over every gain crossover
    assert c.delay_margin_s == pytest.approx(delay, rel=1e-9)
    if math.isinf(c.gain_margin):
        assert not gm <= GAIN_MARGIN_INFINITE
    else:
        assert c.gain_margin == pytest.approx(gm, rel=1e-9)
    # Ms: the refined peak against a grid 7x denser than the default (it can only find less;
    # a quadratic peak sampled at 1/2500 of a decade is within 1e-5)
    w = np.logspace(-3, 5, 20_001)
    s_dense = np.abs(1.0 / (1.0 + control.frequency_response(L, w).complex.ravel())).max()
    assert s_dense <= c.Ms * (1 + 1e-12) and c.Ms == pytest.approx(s_dense, rel=1e-5)


def test_product_of_the_msd_loop_poles_is_wc2_wo3():
    """ADRC on m ẍ = F − c ẋ − k x closed on pos: the constant term of the characteristic
    polynomial (the product of the negated poles) is ω_c² ω_o³ b0/b with b = 1/m = b0 — the
    plant terms c, k enter the other coefficients only (checked at two parameter sets)."""
    for params in ({}, {"c": 1.3, "k": 0.7}):
        ml = _loop("msd", MSD, parameters=params)
        res = analyse_model_loop(ml)
        assert res.stable and res.reason.startswith("stable: slowest pole")
        wc, wo = ml.loop.controller_bandwidth, ml.loop.eso.bandwidth
        assert np.prod(-res.closed_loop.eigenvalues).real == pytest.approx(wc**2 * wo**3, rel=1e-9)


def test_an_uncontrolled_integrator_is_named():
    res = analyse_model_loop(_loop("motor", MOTOR_SPEED))
    assert res.closed_loop.verdict == "marginal" and not res.stable
    assert res.reason == "marginally stable: pole 0 from theta (not fed back)"
    assert res.to_dict()["reason"] == res.reason


def test_p_controlled_msd_has_an_infinite_gain_margin_and_null_in_json():
    ml = resolve_model(f"{PLANTS}:p_controlled_msd")
    res = analyse_model_loop(ml)
    (c,) = res.channels
    L = control.ss(*(np.asarray(m) for m in (c.L.A, c.L.B, c.L.C, c.L.D)))
    raw_gm = control.stability_margins(L, epsw=MARGIN_EPSW)[0]
    assert math.isinf(c.gain_margin) and math.isnan(c.phase_crossover_rad_s)
    assert raw_gm > GAIN_MARGIN_INFINITE or math.isinf(raw_gm)  # python-control: ~1e15 or inf
    d = json.loads(dumps_json(res.to_dict()))
    assert d["channels"]["F"]["gain_margin"] is None and d["channels"]["F"]["phase_crossover_rad_s"] is None
    # the closed loop: m s² + c s + (k + kp) — poles by the quadratic formula
    m, cc, k, kp = 1.0, 0.4, 2.0, 5.0
    ref = np.roots([m, cc, k + kp])
    assert _rel(np.sort_complex(res.closed_loop.eigenvalues), np.sort_complex(ref)) <= 1e-12
    # --set reaches a loop returned by the model file
    stiff = analyse_model_loop(resolve_model(f"{PLANTS}:p_controlled_msd", parameters={"k": 4.0}))
    ref = np.roots([m, cc, 4.0 + kp])
    assert _rel(np.sort_complex(stiff.closed_loop.eigenvalues), np.sort_complex(ref)) <= 1e-12


def test_json_form_has_the_robot_keys_and_named_matrices():
    res = analyse_model_loop(_loop("msd", MSD))
    d = json.loads(dumps_json(res.to_dict()))
    assert d["stable"] is True and d["states"] == ["pos", "vel", "eso_z1", "eso_z2", "eso_z3"]
    assert all(len(p) == 2 for p in d["closed_loop_poles"])
    assert d["inputs"] == ["pos_ref"] and d["outputs"] == ["pos", "F", "disturbance_estimate"]
    assert np.asarray(d["A"]).shape == (5, 5) and np.asarray(d["C"]).shape == (3, 5)
    ch = d["channels"]["F"]
    for key in ("phase_margin_deg", "gain_margin", "delay_margin_s", "gain_crossover_rad_s", "Ms", "Mt"):
        assert key in ch
    assert ch["gain_margin"] is None or isinstance(ch["gain_margin"], float)
    assert d["operating_point"]["p"] == {"m": 1.0, "c": 0.4, "k": 2.0}


def test_the_robot_goes_through_the_same_path():
    """resolve_model("robot") has a loop: without the robot's additions it is cut at the wheel
    torques and closed from f; with its LoopCut (torque coordinates) the channel numbers are
    bitwise those of loop_analysis(coordinates="torque")."""
    from dmeda_ctrl.analysis.loops import loop_analysis

    ml = resolve_model("robot")
    res = analyse_model_loop(ml)
    assert [c.channel for c in res.channels] == ["tau_r", "tau_l"] and res.stable
    assert res.point["p"]["mass"] == 20.0 and res.point["x"]["v"] == 0.5
    torque = loop_analysis(coordinates="torque")
    cut = analyse_model_loop(ml, cut=LoopCut(("tau_r", "tau_l")))
    assert [c.to_dict() for c in cut.channels] == [c.to_dict() for c in torque.channels]
    np.testing.assert_array_equal(cut.closed_loop.eigenvalues, torque.closed_loop.eigenvalues)
    assert [c.to_dict() for c in res.channels] == [c.to_dict() for c in cut.channels]


def test_a_loop_cut_must_fit_the_cut():
    ml = resolve_model("robot")
    with pytest.raises(AnalysisError, match="the cut has 2 channel"):
        analyse_model_loop(ml, cut=LoopCut(("v",)))
    with pytest.raises(AnalysisError, match="input matrix must be 2x2"):
        analyse_model_loop(ml, cut=LoopCut(("v", "omega"), np.eye(3)))
    with pytest.raises(AnalysisError, match="input matrix of the cut is singular"):
        analyse_model_loop(ml, cut=LoopCut(("v", "omega"), np.ones((2, 2))))
    with pytest.raises(AnalysisError, match="no closed loop"):
        analyse_model_loop(dataclasses.replace(ml, loop=None))


def test_package_exports_and_bode_takes_a_margin_result():
    from dmeda_ctrl.analysis import MarginResult, stability_margins
    from dmeda_ctrl.analysis.frequency import bode_figure

    L = control.tf([4.0], [1.0, 2.0, 1.0])
    m = stability_margins(L)
    assert isinstance(m, MarginResult) and math.isinf(m.gain_margin)
    fig = bode_figure({"L": L}, margins={"L": m})
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any(t.startswith(f"PM {m.phase_margin_deg:.1f}") for t in texts)


def test_stability_margins_says_why_the_closed_loop_is_not_stable():
    """The DC motor's speed loop cut at V: closed, its angle is an integrator no loop corrects."""
    ml = _loop("motor", MOTOR_SPEED)
    lin = linearise_function(
        ml.loop.cut,
        {"x": ml.x0, "u_p": [0.0], "u": ml.u0, "p": ml.p0},
        states="x",
        inputs=("u_p",),
        outputs="u_c",
        derivative="xdot",
        state_names=ml.loop.states,
    )
    from dmeda_ctrl.analysis import stability_margins

    L = control.ss(lin.A, lin.B, -lin.C, -lin.D, states=list(lin.state_names))
    m = stability_margins(L)
    assert m.closed_loop_stable is False
    assert m.closed_loop_reason == "marginally stable: pole 0 from theta (not fed back)"
    assert m.to_dict()["closed_loop_reason"] == m.closed_loop_reason


def test_the_cut_is_linearised_at_the_operating_command():
    """Closing the cut loop (u_p = u_c) gives the closed loop's own poles (1e-9): the plant at
    the break is linearised at the trimmed command u0 = 0.5, where its input gain is 1 + x0 = 2
    (at u = 0 the state's own rate −a + u would be −1 instead of −0.5)."""
    from dmeda_ctrl.analysis.model_loop import cut_matrices

    spec = ControllerSpec(output="x", b0=1.0, controller_bandwidth=2.0)
    ml = resolve_model(f"{PLANTS}:bilinear", controller=spec, x0={"x": 1.0}, trim=True)
    A, B, C = cut_matrices(ml)
    closed = np.sort_complex(np.linalg.eigvals(A + B @ C))  # u_p = u_c, and L = −u_c/u_p
    poles = np.sort_complex(analyse_model_loop(ml).closed_loop.eigenvalues)
    np.testing.assert_allclose(closed, poles, rtol=1e-9)
