"""Sampled-data simulation: convergence to the continuous ADRC loop (first order in T), the plant
between samples against scipy's solve_ivp, the unstable forward-Euler ESO detected, bad input."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.models.discrete_control import discretise
from dmeda_ctrl.models.sampled import simulate_sampled

MODEL = Path(__file__).resolve().parent / "fixtures" / "codegen" / "msd_model.py"


def _loop():
    return runpy.run_path(str(MODEL))["msd_loop"]()


def _error(loop, T):
    s = simulate_sampled(loop, discretise(loop, T), 2.0, u=[1.0], substeps=1)
    c = loop.simulate(2.0, T, u=[1.0])
    return np.max(np.abs(s.plant_states - c.states[:, :2])), np.max(
        np.abs(s.controller_states - c.states[:, 2:])
    )


def test_converges_to_the_continuous_loop():
    """Plant and observer states of the sampled loop vs the continuous loop (same RK4 step):
    ≤ 5e-3 at T = 1 ms and first order: halving T halves the error (ratio 2 ± 0.2)."""
    loop = _loop()
    e1, z1 = _error(loop, 1e-3)
    e2, z2 = _error(loop, 5e-4)
    assert e1 <= 5e-3 and z1 <= 6e-3
    assert 1.8 <= e1 / e2 <= 2.2 and 1.8 <= z1 / z2 <= 2.2


def test_plant_between_samples_matches_solve_ivp():
    """Replay the recorded zero-order-hold commands into solve_ivp (rtol 1e-10): states agree to 1e-8."""
    loop = _loop()
    T = 5e-3
    s = simulate_sampled(loop, discretise(loop, T), 1.0, u=[1.0], substeps=4)
    x = s.plant_states[0]
    for k, u in enumerate(s.u):
        sol = solve_ivp(
            lambda t, x, u=u: [x[1], -4.0 * x[0] - 0.8 * x[1] + 2.0 * u], (0, T), x, rtol=1e-11, atol=1e-12
        )
        x = sol.y[:, -1]
        np.testing.assert_allclose(s.plant_states[k + 1], x, rtol=1e-8, atol=1e-9)
        x = s.plant_states[k + 1]
    np.testing.assert_array_equal(s.y, s.plant_states[:-1, 0])
    assert s.t[-1] == pytest.approx(1.0)


def test_forward_euler_eso_beyond_its_limit_is_unstable_and_zoh_is_not():
    """ω_o T = 3 (> 2): the Euler observer's poles are at −2, the run diverges; zoh at the same T
    is stable and settles on the set-point."""
    loop = _loop()
    T = 3.0 / 25.0
    euler = discretise(loop, T, "euler")
    assert not euler.observer.is_stable and euler.observer.spectral_radius == pytest.approx(2.0, rel=1e-3)
    with pytest.raises(DivergenceError, match="sampled loop diverged at t = "):
        simulate_sampled(loop, euler, 150.0, u=[1.0])
    zoh = discretise(loop, T, "zoh")
    assert zoh.observer.is_stable
    s = simulate_sampled(loop, zoh, 20.0, u=[1.0])
    assert abs(s.plant_states[-1, 0] - 1.0) < 1e-6


def test_per_sample_inputs_and_bad_input():
    loop = _loop()
    c = discretise(loop, 0.01)
    r = np.where(np.arange(100) < 50, 0.5, 1.0)[:, None]
    s = simulate_sampled(loop, c, 1.0, u=r)
    first = simulate_sampled(loop, c, 0.5, u=[0.5])
    assert s.u.size == 100
    np.testing.assert_allclose(s.plant_states[:51], first.plant_states, rtol=1e-14, atol=1e-15)
    assert not np.allclose(s.plant_states[60:], simulate_sampled(loop, c, 1.0, u=[0.5]).plant_states[60:])
    with pytest.raises(ModelError, match="one finite row of 1 inputs per sample"):
        simulate_sampled(loop, c, 1.0, u=np.ones((99, 1)))
    with pytest.raises(ModelError, match="shorter than one sample"):
        simulate_sampled(loop, c, 0.004)
    with pytest.raises(ModelError, match="substeps"):
        simulate_sampled(loop, c, 1.0, substeps=0)
