"""Nonlinear responses of any loop against the linear prediction (analysis/loop_response.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.analysis.loop_response import loop_responses, reference_input, response_grid
from dmeda_ctrl.analysis.model_loop import loop_linearisation
from dmeda_ctrl.analysis.stability_analysis import stability
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.user_model import ControllerSpec

PLANTS = Path(__file__).parent / "fixtures" / "models" / "plants.py"


def _msd(b0: float = 1.0):
    spec = ControllerSpec(output="pos", b0=b0, controller_bandwidth=2.0)
    return resolve_model(f"{PLANTS}:msd", controller=spec)


def _run(ml, **kw):
    lin = loop_linearisation(ml)
    return loop_responses(ml, lin, stability(lin, lyapunov=False).verdict, quick=True, **kw)


def test_linear_plant_nonlinear_run_equals_the_exact_linear_prediction():
    """The mass-spring-damper and linear ADRC are linear: RK4 (dt = 0.1/max|λ|, local error
    ~(dt λ)^5/120) against the matrix exponential agree to 1e-6 of the step."""
    step, dist = _run(_msd(), step=0.1, disturbance=0.5)
    for r in (step, dist):
        assert r.status == "ok" and r.t.size > 100
        for name in r.output_names:
            assert r.max_difference[name] <= 1e-6 * max(r.peak_deviation[name], 0.1), name
    k = step.output_names.index("pos")
    assert step.nonlinear[-1, k] == pytest.approx(0.1, abs=1e-3)  # tracks the set-point
    assert abs(dist.nonlinear[-1, k]) < 1e-3 < np.abs(dist.nonlinear[:, k]).max()  # load rejected
    assert dist.amplitude == 0.5 and dist.title.endswith("on F")


def test_disturbance_is_unknown_to_the_observer():
    """A load step of k1·Δr/b0 is not the reference step of Δr (which the ESO knows about)."""
    ml = _msd()
    step, dist = _run(ml, step=0.1, disturbance=0.1 * ml.loop.gains[0] / ml.loop.b0)
    k = step.output_names.index("pos")
    assert abs(dist.nonlinear[-1, k]) < 1e-3 and step.nonlinear[-1, k] > 0.09


def test_cartpole_step_against_solve_ivp():
    """Independent path: scipy's adaptive RK45 on the loop's f (rtol 1e-10) vs the fixed-step RK4."""
    ml = resolve_model("cartpole")
    step = _run(ml, step=0.05)[0]
    f = ml.loop.f
    u = ml.u0 + np.array([0.05])
    sol = solve_ivp(
        lambda t, x: np.asarray(f(x, u, ml.p0)).ravel(), (0.0, step.t[-1]), ml.x0, rtol=1e-10, atol=1e-12
    )
    y_end = np.asarray(ml.loop.outputs(sol.y[:, -1], u, ml.p0)).ravel()
    assert step.output_names == ("x", "F", "disturbance_estimate", "theta", "dx", "dtheta")
    states = [ml.loop.states.index(n) for n in step.output_names[3:]]  # plant states not outputs
    expected = np.concatenate([y_end, sol.y[states, -1]])
    assert np.allclose(step.nonlinear[-1], expected, rtol=1e-6, atol=1e-8)
    # the pendulum makes it nonlinear, but a 5 cm step stays close to the linear prediction
    assert step.max_difference["x"] < 0.05 * step.peak_deviation["x"]


def test_unstable_loop_is_not_simulated_and_marked_diverged():
    res = _run(_msd(b0=-1.0), step=0.1)
    assert [r.status for r in res] == ["diverged", "diverged"]
    assert all(r.t.size == 0 and r.nonlinear.size == 0 for r in res)
    assert "unstable" in res[0].reason and res[0].to_dict()["samples"] == 0


def test_bad_amplitudes_raise():
    ml = _msd()
    with pytest.raises(AnalysisError, match="step amplitude"):
        _run(ml, step=0.0)
    with pytest.raises(AnalysisError, match="disturbance amplitude"):
        _run(ml, disturbance=float("nan"))
    with pytest.raises(AnalysisError, match="no closed loop"):
        loop_responses(dataclasses.replace(ml, loop=None), None, "stable")


def test_reference_input_by_the_loop_s_own_rule():
    ml = _msd()
    assert reference_input(ml.loop).name == ml.loop.inputs.names[0]  # an ADRC loop: its first input
    assert reference_input(resolve_model("robot").loop) is None  # references = (): all disturbances
    with pytest.raises(AnalysisError, match="not one of its inputs"):
        reference_input(SimpleNamespace(references=("nope",), inputs=ml.loop.inputs))


def test_the_robot_has_disturbance_steps_only_and_they_match_solve_ivp():
    """The robot's loop (friction, ESO: nonlinear) with 0.1 N.m on each wheel: no set-point step; the
    RK4 run against an independent solve_ivp (LSODA, rtol 1e-10) of its cut Function to 1e-6 of the peak."""
    ml = resolve_model("robot")
    res = _run(ml, disturbance=0.1)
    assert [r.name for r in res] == ["disturbance tau_r", "disturbance tau_l"]
    loop, r = ml.loop, res[0]
    assert r.status == "ok" and r.output_names == ("v", "omega", "tau_r", "tau_l")
    d = np.array([0.1, 0.0])

    def rhs(t, x):
        tau_c = np.asarray(loop.cut(x, np.zeros(2), ml.u0, ml.p0)[1]).ravel()
        return np.asarray(loop.cut(x, tau_c + d, ml.u0, ml.p0)[0]).ravel()

    idx = np.arange(0, r.t.size, 250)
    sol = solve_ivp(rhs, (0.0, r.t[-1]), ml.x0, method="LSODA", t_eval=r.t[idx], rtol=1e-10, atol=1e-12)
    y = np.array([np.asarray(loop.outputs(x, ml.u0, ml.p0)).ravel() for x in sol.y.T])
    for k, name in enumerate(r.output_names):
        assert np.abs(y[:, k] - r.nonlinear[idx, k]).max() <= 1e-6 * r.peak_deviation[name] + 1e-12, name
    assert r.max_difference["v"] < 1e-2 * r.peak_deviation["v"]  # 0.1 N.m: the linear prediction holds


def test_response_grid_from_the_poles():
    duration, dt = response_grid(np.array([-1.0, -10.0 + 5j, -10.0 - 5j]), quick=False)
    assert duration == pytest.approx(8.0) and dt == pytest.approx(0.1 / abs(-10 + 5j))
    duration, dt = response_grid(np.array([-1e-2, -1e3]), quick=True)  # capped at 4000 samples
    assert dt == pytest.approx(1e-4) and duration == pytest.approx(0.4)
    duration, _ = response_grid(np.array([0.0, -2.0]), quick=True)  # the pole at 0 is ignored
    assert duration == pytest.approx(4.0)


def _cubic_loop():
    """ẋ = x³ + u_p under u_c = −2 (x − r): stable at 0 (pole −2), but a unit set-point step
    escapes in finite time (x³ − 2x + 2 > 0 for every x above its only root −1.77)."""
    import casadi as ca

    from dmeda_ctrl.layouts import layout
    from dmeda_ctrl.models.entry import ModelLoop

    x, r, p, up = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p"), ca.SX.sym("u_p")
    uc = -2.0 * (x - r)
    names = ["x", "u", "p"]

    class Loop:
        f = ca.Function("f", [x, r, p], [x**3 + uc], names, ["xdot"])
        cut = ca.Function("cut", [x, up, r, p], [x**3 + up, uc], ["x", "u_p", "u", "p"], ["xdot", "u_c"])
        outputs = ca.Function("y", [x, r, p], [x], names, ["y"])
        states = layout("x", [("x", "m")])
        inputs = layout("u", [("r", "m")])
        parameters = layout("p", [("unused", "")])

    z = np.zeros(1)
    return ModelLoop(name="cubic", loop=Loop(), x0=z, u0=z, p0=z)


def test_a_nonlinear_run_that_escapes_is_diverged_and_not_shown():
    ml = _cubic_loop()
    res = _run(ml, step=1.0, disturbance=0.1)
    step, dist = res
    assert step.status == "diverged" and step.t.size == 0 and step.nonlinear.size == 0
    assert "non-finite" in step.reason or "left the operating point" in step.reason
    assert dist.status == "ok"  # a small load step stays near the equilibrium
    assert dist.max_difference["x"] < 0.05 * dist.peak_deviation["x"]
