"""Baseline velocity controllers (PSO-GA-PID, ACO-NN, GA-SMC) and their tuning."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmeda_ctrl.bench.tuning import TuningProblem, TuningScenario
from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.models.baselines import (
    BASELINE_NAMES,
    TUNED_GAINS_PATH,
    UNTUNED_GAINS,
    baseline_controller,
    baseline_gains,
    delay_aware_gains,
    disturbance_estimate_function,
    high_frequency_gain,
)
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop
from dmeda_ctrl.models.velocity import available_velocity_controllers, get_velocity_controller

#: Steady position error bound (t >= 5 s) of every tuned baseline under the paper's constant
#: disturbance: line from a 0.5 m lateral offset and the R = 2 m circle, 12 s at 2 ms.
STEADY_BOUND = 5e-3


def test_registered_in_velocity_controller_registry():
    names = available_velocity_controllers()
    for n in BASELINE_NAMES:
        assert n in names
        model = get_velocity_controller(n)
        assert model.name == n and not model.uses_eso
        assert model.p0 == tuple(baseline_gains(n)[k] for k in model.param_names)


@pytest.mark.parametrize("name", BASELINE_NAMES)
def test_tracks_line_and_circle(name):
    for ref, offset in (("line", 0.5), ("circle", 0.0)):
        loop = closed_loop(reference=ref, velocity_controller=name)
        res = simulate(loop, 12.0, dt=2e-3, initial_offset=offset)
        m = res.metrics
        assert m.steady_position_error_max < STEADY_BOUND, (name, ref, m.steady_position_error_max)
        if ref == "line":  # it really closed a 0.5 m gap
            assert m.position_error_max == pytest.approx(0.5, abs=1e-6)


def test_tuned_gains_file_records_improvement():
    data = json.loads(TUNED_GAINS_PATH.read_text())
    assert data["format"] == "dmeda-tuned-gains"
    for n in BASELINE_NAMES:
        rec = data["controllers"][n]
        assert rec["cost_tuned"] < rec["cost_untuned"]
        assert set(rec) >= {"untuned", "tuned", "seed", "budget", "date", "algorithm", "scenario"}
        assert rec["untuned"] == [UNTUNED_GAINS[n][k] for k in rec["param_names"]]


@pytest.mark.parametrize("name", BASELINE_NAMES)
def test_tuned_beats_untuned_on_recomputed_short_cost(name):
    """Recompute the documented ITAE cost on a shorter scenario (step at 2 s, 4 s runs)."""
    prob = TuningProblem(name, TuningScenario(duration=4.0, step_time=2.0))
    tuned = np.array([baseline_gains(name)[k] for k in prob.param_names])
    untuned = np.array([UNTUNED_GAINS[name][k] for k in prob.param_names])
    c_tuned, c_untuned = prob.cost(tuned), prob.cost(untuned)
    assert c_tuned < 0.5 * c_untuned, (c_tuned, c_untuned)
    # the loop-gain budget holds for the stored gains
    assert max(high_frequency_gain(name, baseline_gains(name)).values()) <= 100.0 + 1e-6


def test_pid_disturbance_estimate_matches_true_disturbance():
    """−K_i ξ converges to the plant's lumped disturbance x_t (independent path: plant model)."""
    from dmeda_ctrl.bench.control import control_run

    r = control_run("fig10_square", "pso-ga-pid", seed=0, quick=True)
    assert not r["diverged"]
    assert r["estimate_error_max"] < 0.05  # m/s², outside the 2 s edge windows of a ±10 m/s² wave


def test_disturbance_estimate_function_formulas():
    k = np.array(
        [
            baseline_gains("ga-smc")[n]
            for n in (
                "smc_lambda_v",
                "smc_k_v",
                "smc_phi_v",
                "smc_eta_v",
                "smc_lambda_omega",
                "smc_k_omega",
                "smc_phi_omega",
                "smc_eta_omega",
            )
        ]
    )
    f = disturbance_estimate_function("ga-smc")
    xc, y, vc = np.array([0.01, -0.02]), np.array([0.5, 0.1]), np.array([0.5001, 0.1])
    e = vc - y
    s = e + k[[0, 4]] * xc
    expect = -(k[[3, 7]] * s + k[[1, 5]] * np.clip(s / k[[2, 6]], -1, 1))
    np.testing.assert_allclose(np.asarray(f(xc, y, vc, k)).ravel(), expect, rtol=1e-12)
    kp = np.array([UNTUNED_GAINS["pso-ga-pid"][n] for n in UNTUNED_GAINS["pso-ga-pid"]])
    fp = disturbance_estimate_function("pso-ga-pid")
    xcp = np.array([0.2, -0.1, 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(fp(xcp, y, vc, kp)).ravel(), -kp[[1, 4]] * xcp[:2], rtol=1e-12)


@pytest.mark.parametrize("name", BASELINE_NAMES)
def test_delay_aware_gains_respect_kt_rule(name):
    g = delay_aware_gains(name, baseline_gains(name), 0.1)
    hf = high_frequency_gain(name, g)
    assert max(hf.values()) * 0.1 <= 0.5 + 1e-9
    assert delay_aware_gains(name, baseline_gains(name), 0.0) == baseline_gains(name)


def test_bad_inputs():
    with pytest.raises(ModelError, match="unknown baseline 'pid'"):
        baseline_controller("pid")
    with pytest.raises(ModelError, match="unknown pso-ga-pid gain"):
        baseline_controller("pso-ga-pid", gains={"kp": 1.0})
    with pytest.raises(ModelError, match="must be finite"):
        baseline_controller("ga-smc", gains={"smc_k_v": float("nan")})
    with pytest.raises(ConfigError, match="unknown baseline"):
        TuningProblem("dme-da")
    with pytest.raises(ConfigError, match="references"):
        TuningScenario(references=("square",))


@pytest.mark.parametrize("name", ["pso-ga-pid", "aco-nn", "ga-smc"])
def test_implied_disturbance_estimate_converges_to_truth(name):
    """Each baseline's implied estimate d̂ tracks the true lumped disturbance on the v channel."""
    from dmeda_ctrl.models.baselines import controller_disturbance_estimate
    from dmeda_ctrl.models.simulation import simulate
    from dmeda_ctrl.models.tracking_loop import closed_loop

    loop = closed_loop(reference="line", disturbance_spec="constant", velocity_controller=name)
    result = simulate(loop, duration=15.0, dt=2e-3)
    est = controller_disturbance_estimate(loop, result)
    assert est.shape == result.z2.shape and est is not result.z2
    tail = result.t > 10.0
    assert np.max(np.abs(est[tail, 0] - result.xt[tail, 0])) < 0.05  # m/s², after settling


def test_track_cli_scores_the_baselines_own_estimate(cli):
    proc = cli("track", "--reference", "line", "--controller", "pso-ga-pid", "--duration", "8", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert {"eso_disturbance_estimate_error_max", "disturbance_estimate_error_max"} <= set(data)
    assert data["eso_disturbance_estimate_error_max"] != data["disturbance_estimate_error_max"]


def test_baseline_layouts_name_every_gain_and_state():
    """The gain layouts name the models' parameters, their defaults are the untuned points,
    and bad gain overrides are refused."""
    from dmeda_ctrl.models.baselines import NN_PARAMETERS, PID_PARAMETERS, SMC_PARAMETERS

    for name, lay in zip(BASELINE_NAMES, (PID_PARAMETERS, NN_PARAMETERS, SMC_PARAMETERS)):
        assert dict(zip(lay.names, lay.defaults)) == UNTUNED_GAINS[name]
        model = baseline_controller(name, gains=UNTUNED_GAINS[name])
        assert model.param_names == lay.names
        assert model.p0 == tuple(lay.defaults)
    with pytest.raises(ModelError, match="unknown ga-smc gain"):
        baseline_controller("ga-smc", gains={"smc_lambda": 1.0})
    with pytest.raises(ModelError, match="gains must be finite"):
        baseline_controller("pso-ga-pid", gains={"pid_kp_v": float("nan")})
