"""models/sampled_loop.py: a loop's step with its discrete ADRC controller, against the continuous run
and the independent per-sample path of models/sampled.py."""

from __future__ import annotations

import numpy as np
import pytest
from test_models_loop_run import _msd

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.models.discrete import discretise_eso
from dmeda_ctrl.models.discrete_control import discretise
from dmeda_ctrl.models.entry import ModelLoop
from dmeda_ctrl.models.eso import design_eso
from dmeda_ctrl.models.loop_run import InputDisturbance, PreparedRun, simulate_loop
from dmeda_ctrl.models.sampled import simulate_sampled
from dmeda_ctrl.models.sampled_loop import (
    PreparedSampledRun,
    _explained,
    prepare_loop_or_sampled_run,
    samples_per_period,
    simulate_sampled_loop,
)

DT = 1e-3


@pytest.fixture(scope="module")
def msd() -> ModelLoop:
    return _msd()


@pytest.mark.parametrize(
    "spec",
    # the control input (an actuator disturbance), a plant input the controller does not drive,
    # the reference (sampled by the controller)
    ["F:step:0.5", "F:square:0.3:0.5", "load:sine:0.5:1", "pos_ref:square:0.2:1"],
)
def test_small_period_converges_to_the_continuous_run_first_order(msd, spec):
    d = InputDisturbance.parse(spec)
    cont = simulate_loop(msd, 3.0, DT, setpoint=1.0, disturbance=d)
    errors = []
    for period in (0.008, 0.004, 0.002):
        run = simulate_sampled_loop(msd, 3.0, DT, period, setpoint=1.0, disturbance=d)
        assert run.t.shape == cont.t.shape and np.array_equal(run.t, cont.t)
        errors.append(float(np.max(np.abs(run.outputs[:, 0] - cont.outputs[:, 0]))))
        # tolerance: the ZOH's half-sample delay, first order in T (measured 0.55–0.64 T, unit step)
        assert errors[-1] <= 1.0 * period
        assert run.metrics.iae == pytest.approx(cont.metrics.iae, abs=1.0 * period)
    # halving T halves the error (first order): ratios measured 2.01–2.02
    for big, small in zip(errors, errors[1:]):
        assert 1.8 <= big / small <= 2.2


def test_plant_equals_the_per_sample_path_of_simulate_sampled(msd):
    period = 0.01
    run = simulate_sampled_loop(msd, 1.0, DT, period, method="tustin", form="current", setpoint=1.0)
    ctrl = discretise(msd.loop, period, "tustin", "current")
    ref = simulate_sampled(msd.loop, ctrl, 1.0, substeps=10, plant_x0=msd.x0[:2], u=[1.0, 0.0])
    M = 10
    # the same RK4 steps in another CasADi graph: equal to rounding (1e-12)
    np.testing.assert_allclose(run.states[::M, :2], ref.plant_states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.states[::M, 2:], ref.controller_states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.command[:-1:M], ref.u, rtol=0, atol=1e-12)


def test_command_and_controller_state_are_held_between_samples(msd, tmp_path):
    run = simulate_sampled_loop(msd, 0.5, DT, 0.005, delay_samples=2, setpoint=1.0)
    held = run.command[:-1].reshape(-1, 5)
    assert np.all(held == held[:, :1]) and held[0, 0] == 0.0 and held[1, 0] == 0.0 and held[2, 0] != 0.0
    assert run.meta["period"] == 0.005 and run.meta["delay_samples"] == 2
    assert {"eso_z1", "eso_z3", "u_hist0", "u_hist1"} <= set(run.columns_names)
    table = np.genfromtxt(run.save_csv(tmp_path / "s.csv"), delimiter=",", names=True)
    for name, column in run.columns().items():
        np.testing.assert_allclose(table[name], column, rtol=1e-11, atol=1e-300)


def test_unstable_euler_observer_diverges(msd):
    # ω_o = 15: forward Euler's error poles 1 − ω_o T = −2 at T = 0.2 s
    with pytest.raises(
        DivergenceError, match=r"discrete observer is unstable \(a pole on or outside .* \|pole\| 2,"
    ):
        simulate_sampled_loop(msd, 4.0, DT, 0.2, method="euler", setpoint=1.0)
    simulate_sampled_loop(msd, 4.0, DT, 0.2, method="zoh", setpoint=1.0)  # the ZOH observer is stable


def _euler_eso(period: float, slow: float):
    """An order-2 Euler ESO with error poles 1 + p T: exactly −1 (p₁ = −2/T) and *slow*."""
    p1, p2 = -2.0 / period, (slow - 1.0) / period
    return discretise_eso(design_eso(2, 1.0, beta=(-(p1 + p2), p1 * p2)), period, "euler")


@pytest.mark.parametrize(
    "period, slow, stable",
    [
        # T = 1/8: every number dyadic, the float matrix's pole is −1 exactly (on the circle):
        # not stable, though its eigenvalue modulus rounds to 0.9999999999999996 < 1
        (0.125, 0.25, False),
        # T = 0.1: the float matrix's pole lies just inside −1 (stable by the exact test),
        # its eigenvalue modulus rounds to 1.0 >= 1
        (0.1, 0.5, True),
    ],
)
def test_divergence_hint_follows_the_exact_observer_verdict_at_the_unit_circle(period, slow, stable):
    obs = _euler_eso(period, slow)
    # the boundary case: the eigenvalue modulus is 1 to rounding (1e-12), the verdict is exact
    assert obs.spectral_radius == pytest.approx(1.0, abs=1e-12)
    assert obs.is_stable is stable
    exc = DivergenceError(
        "diverged at t = 1 s: x left its bound; try a smaller --dt", t=1.0, reason="x left its bound"
    )
    message = str(_explained(exc, obs))
    assert message.startswith("diverged at t = 1 s: x left its bound; ")
    if stable:  # the observer converges: the hint names the loop, not the observer
        assert "observer is unstable" not in message
        assert message.endswith(
            "try a smaller --dt; or the sampled loop is unstable at --period 0.1 s (try a shorter one)"
        )
    else:
        assert "the discrete observer is unstable (a pole on or outside the unit circle" in message
        assert "euler at --period 0.125 s" in message


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"period": 0.0025}, r"--dt 0.001 s must divide --period 0.0025 s"),
        ({"period": -1.0}, "--period must be > 0"),
        ({"period": 2.0}, "shorter than one sample"),
        ({"period": 0.01, "method": "rk4"}, "method"),
        ({"period": 0.01, "delay_samples": -1}, "delay_samples"),
    ],
)
def test_bad_input_raises_model_error(msd, kwargs, message):
    with pytest.raises(ModelError, match=message):
        simulate_sampled_loop(msd, 1.0, DT, **kwargs)


def test_a_loop_that_is_not_adrc_is_refused(msd):
    other = ModelLoop(name="plain", loop=_NotADRC(msd.loop), x0=msd.x0, u0=msd.u0, p0=msd.p0)
    with pytest.raises(ModelError, match="not one"):
        simulate_sampled_loop(other, 1.0, DT, 0.01)


class _NotADRC:
    """A loop protocol object (not an ADRCLoop)."""

    def __init__(self, loop):
        self.states, self.inputs, self.parameters, self.outputs = (
            loop.states,
            loop.inputs,
            loop.parameters,
            loop.outputs,
        )


def test_samples_per_period():
    assert samples_per_period(0.01, 1e-3) == 10 and samples_per_period(0.003, 1e-3) == 3
    with pytest.raises(ModelError, match="T / dt = 0.5"):
        samples_per_period(5e-4, 1e-3)


def test_the_sample_limit_counts_the_controller_state(msd, monkeypatch):
    """64 samples of delay: 77 columns a row against the continuous run's 13 (limit 5000, 101 rows)."""
    from dmeda_ctrl.errors import LimitError

    monkeypatch.setenv("DMEDA_MAX_SAMPLES", "5000")
    simulate_loop(msd, 0.1, DT, setpoint=1.0)  # 1313 values
    with pytest.raises(LimitError, match="the sampled simulation of 100 samples of 1 steps"):
        simulate_sampled_loop(msd, 0.1, DT, DT, delay_samples=64, setpoint=1.0)


def test_prepare_loop_or_sampled_run_is_the_continuous_run_without_a_period_else_the_sampled(msd):
    d = InputDisturbance.parse("F:step:0.5")
    cont = prepare_loop_or_sampled_run(msd, 0.2, DT, setpoint=1.0, disturbance=d, method="bogus")
    assert isinstance(cont, PreparedRun)  # without a period the discrete settings are unused
    expected = simulate_loop(msd, 0.2, DT, setpoint=1.0, disturbance=d)
    assert np.array_equal(cont.simulate(np.asarray(msd.p0)).states, expected.states)
    kw = dict(method="tustin", form="current", delay_samples=1, setpoint=1.0, disturbance=d)
    sampled = prepare_loop_or_sampled_run(msd, 0.2, DT, 0.01, **kw)
    assert isinstance(sampled, PreparedSampledRun)
    expected = simulate_sampled_loop(msd, 0.2, DT, 0.01, **kw)
    assert np.array_equal(sampled.simulate(np.asarray(msd.p0)).states, expected.states)
    assert sampled.simulate(np.asarray(msd.p0)).meta == expected.meta
