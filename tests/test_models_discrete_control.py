"""The discrete ADRC controller: ctrl_step against an independent NumPy recursion, limits, rate
limit, computation delay as an exact shift, anti-windup under saturation, bad input."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.discrete_control import MAX_DELAY_SAMPLES, discretise
from dmeda_ctrl.models.sampled import simulate_sampled

MODEL = Path(__file__).resolve().parent / "fixtures" / "codegen" / "msd_model.py"


def _loop(**kw):
    return runpy.run_path(str(MODEL))["msd_loop"](**kw)


def _signals(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0, 0.02, n)), np.where(np.arange(n) % 400 < 200, 1.0, -1.0)


@pytest.mark.parametrize("form", ["predictive", "current"])
def test_step_is_the_control_law_and_the_observer(form):
    """u = (k1 (r − ẑ1) − k2 ẑ2 − ẑ3)/b0 and the observer recursion, in NumPy (matrix form), to 1e-12."""
    loop = _loop()
    c = discretise(loop, 2e-3, "zoh", form)
    o, (k1, k2) = c.observer, loop.gains
    y, r = _signals(500)
    u, states = c.run(y, r)
    z = np.zeros(3)
    for i in range(500):
        zhat = z + o.L * (y[i] - z[0]) if form == "current" else z
        ui = (k1 * (r[i] - zhat[0]) - k2 * zhat[1] - zhat[2]) / loop.b0
        assert u[i] == pytest.approx(ui, rel=1e-12, abs=1e-12)
        z = (
            o.Phi @ zhat + o.Gamma * ui
            if form == "current"
            else o.Phi @ z + o.Gamma * ui + o.L * (y[i] - z[0])
        )
        np.testing.assert_allclose(states[i + 1], z, rtol=1e-10, atol=1e-12)
    assert c.states.names == ("eso_z1", "eso_z2", "eso_z3") and c.n_state == 3
    assert (c.output, c.control_input, c.reference) == ("pos", "force", "pos_ref")


def test_saturation_and_rate_limit():
    c = discretise(_loop(), 1e-3, u_min=-2.0, u_max=3.0, rate_limit=500.0)
    y, r = _signals(2000, 1)
    u, states = c.run(y, r)
    assert u.min() >= -2.0 and u.max() <= 3.0
    assert u.min() == -2.0 and u.max() == 3.0  # both limits reached by this excitation
    du = np.diff(np.concatenate([[0.0], u]))
    assert np.max(np.abs(du)) <= 500.0 * 1e-3 * (1 + 1e-12)
    np.testing.assert_array_equal(states[1:, -1], u)  # the history holds the last command
    assert c.states.group("history").names == ("u_hist0",)


@pytest.mark.parametrize("n", [1, 3])
def test_delay_is_an_exact_shift_when_the_observer_sees_the_command(n):
    """With anti_windup=False the observer sees the raw command, so the delayed controller's output
    is the undelayed one shifted by N samples, bit for bit (zeros first)."""
    loop = _loop()
    y, r = _signals(300, 2)
    u0, _ = discretise(loop, 1e-3, anti_windup=False).run(y, r)
    un, _ = discretise(loop, 1e-3, anti_windup=False, delay_samples=n).run(y, r)
    np.testing.assert_array_equal(un[:n], 0.0)
    np.testing.assert_array_equal(un[n:], u0[:-n])
    aware, _ = discretise(loop, 1e-3, delay_samples=n).run(y, r)
    assert not np.array_equal(aware, un)  # the delay-aware observer is a different controller


def test_anti_windup_keeps_the_estimate_sane_under_saturation():
    """Step to r = 1 with |u| ≤ 3: with anti-windup the disturbance estimate stays near the true
    total disturbance and the overshoot is smaller than without."""
    loop = _loop()
    T, kw = 1e-3, dict(u_min=-3.0, u_max=3.0)
    runs = {}
    for aw in (True, False):
        c = discretise(loop, T, anti_windup=aw, **kw)
        runs[aw] = simulate_sampled(loop, c, 6.0, u=[1.0])
    over = {aw: s.plant_states[:, 0].max() - 1.0 for aw, s in runs.items()}
    assert over[True] < over[False]
    assert abs(runs[True].plant_states[-1, 0] - 1.0) < 1e-3
    f_est = runs[True].controller_states[:, 2]
    x, v = runs[True].plant_states[:-1, 0], runs[True].plant_states[:-1, 1]
    f_true = -4.0 * x - 0.8 * v  # ẍ = f + 2u
    assert np.max(np.abs(f_est[-1000:] - f_true[-1000:])) < 0.05


@pytest.mark.parametrize("kw", [{}, {"form": "current", "delay_samples": 2}])
def test_state_space_reproduces_the_step(kw):
    """(A, B, C, D) by AD: the linear recursion equals ctrl_step's run to 1e-11."""
    c = discretise(_loop(), 2e-3, **kw)
    A, B, C, D = c.state_space()
    y, r = _signals(300, 3)
    u_ref, states = c.run(y, r)
    s = c.initial_state.copy()
    for k in range(300):
        w = np.array([y[k], r[k]])
        assert (C @ s + D @ w).item() == pytest.approx(u_ref[k], rel=1e-11, abs=1e-11)
        s = A @ s + B @ w
        np.testing.assert_allclose(s, states[k + 1], rtol=1e-11, atol=1e-11)
    with pytest.raises(ModelError, match="without saturation or rate limit"):
        discretise(_loop(), 2e-3, u_max=1.0).state_space()


def test_initial_state_and_observer_state():
    c = discretise(_loop(), 1e-3, rate_limit=10.0, initial_state=[0.1, 0.0, 0.0, 0.5])
    np.testing.assert_array_equal(c.initial_state, [0.1, 0.0, 0.0, 0.5])
    np.testing.assert_array_equal(c.state_from_observer([1, 2, 3]), [1, 2, 3, 0])
    with pytest.raises(ModelError, match="observer state needs 3"):
        c.state_from_observer([1, 2])


def test_bad_input():
    loop = _loop()
    with pytest.raises(ModelError, match="needs an ADRCLoop"):
        discretise(object(), 1e-3)
    with pytest.raises(ModelError, match="u_min = 2 must be below u_max = 1"):
        discretise(loop, 1e-3, u_min=2.0, u_max=1.0)
    with pytest.raises(ModelError, match="rate_limit"):
        discretise(loop, 1e-3, rate_limit=0.0)
    with pytest.raises(ModelError, match="delay_samples"):
        discretise(loop, 1e-3, delay_samples=MAX_DELAY_SAMPLES + 1)
    with pytest.raises(ModelError, match="anti_windup"):
        discretise(loop, 1e-3, anti_windup="yes")
    with pytest.raises(ModelError, match="needs a linear ESO"):
        discretise(_loop(nonlinear={"alpha": 0.5, "delta": 0.01}), 1e-3)
    with pytest.raises(ModelError, match="same nonzero length"):
        discretise(loop, 1e-3).run([1.0, 2.0], [1.0])
