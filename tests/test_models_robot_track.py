"""models/robot_track.py: the robot's track recipe against simulate / the sampled robot run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import ConfigError, DivergenceError, ModelError
from dmeda_ctrl.models.robot_track import RobotTrack, robot_track
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.track_recipe import ROBOT_DURATION, TrackResult
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop


def _same_columns(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_robot_track_runs_simulate_and_reports_metrics_then_settings():
    recipe = robot_track(
        default_config(), "line", "dme-da", "constant", duration=1.0, dt=2e-3, initial_offset=0.1
    )
    assert isinstance(recipe, RobotTrack) and recipe.discrete is None
    result = recipe.run()
    assert isinstance(result, TrackResult) and not result.diverged and result.error is None
    loop = closed_loop(default_config(), "line", "constant", "dme-da")
    direct = simulate(loop, 1.0, dt=2e-3, method="rk4", seed=0, initial_offset=0.1)
    _same_columns(result.columns(), direct.columns())
    report = result.to_dict()
    metrics = direct.metrics.to_dict()
    assert list(report)[: len(metrics)] == list(metrics)
    assert {k: report[k] for k in metrics} == metrics == result.metrics.to_dict()
    assert report["reference"] == "line" and report["duration"] == 1.0 and report["diverged"] is False
    assert report["eso_beta1"] == default_config().eso.beta1 and report["compiled"] is True
    assert result.text().startswith("tracking line with dme-da for 1 s (disturbance constant")


def test_a_baseline_reports_its_own_estimate_and_the_eso_alongside():
    """ga-smc does not compensate with the ESO: disturbance_estimate_error_* score its own
    estimate, the ESO's become eso_disturbance_estimate_error_* (the metrics of simulate)."""
    result = robot_track(default_config(), "line", "ga-smc", "constant", duration=3.0, dt=2e-3).run()
    report = result.to_dict()
    loop = closed_loop(default_config(), "line", "constant", "ga-smc")
    direct = simulate(loop, 3.0, dt=2e-3, method="rk4", seed=0).metrics.to_dict()
    assert report["eso_disturbance_estimate_error_max"] == direct["disturbance_estimate_error_max"]
    assert report["disturbance_estimate_error_max"] != direct["disturbance_estimate_error_max"]
    assert report["use_eso"] is True and report["controller"] == "ga-smc"


def test_a_diverged_run_is_a_result_with_its_failure_and_no_files(tmp_path):
    opts = ClosedLoopOptions(delay=0.1)
    result = robot_track(default_config(), "line", duration=1.2, options=opts).run()
    assert result.diverged and isinstance(result.error, DivergenceError) and result.run is None
    report = result.to_dict()
    assert report["diverged"] is True and report["reason"] == result.error.reason
    assert report["diverged_at_s"] == result.error.t > 0 and report["error"] == str(result.error)
    assert "position_error_max" not in report and report["duration"] == 1.2
    csv, png = tmp_path / "r.csv", tmp_path / "r.png"
    with pytest.raises(DivergenceError, match="no signals of a diverged run: diverged at t ="):
        result.write(plot=png, csv=csv)
    with pytest.raises(DivergenceError, match="no signals of a diverged run"):
        result.columns()
    assert not csv.exists() and not png.exists()


def test_robot_sampled_run_and_its_unstable_eso_hint():
    recipe = robot_track(
        default_config(), "line", duration=0.4, dt=2e-3, period=4e-3, discretisation="tustin"
    )
    assert recipe.substeps == 2 and recipe.discrete is not None
    report = recipe.run().to_dict()
    assert (
        report["period"] == 4e-3
        and report["discretisation"] == "tustin"
        and report["observer_stable"] is True
    )
    assert report["torque_limit"] is None and report["method"] == "rk4"
    cfg = dataclasses.replace(default_config(), eso=ESOGains.from_bandwidth(40.0))
    failed = robot_track(cfg, "line", duration=30.0, dt=0.01, period=0.06, discretisation="euler").run()
    assert failed.diverged
    assert (
        "; the discrete ESO is unstable (euler at --period 0.06 s): try --method zoh"
        in failed.to_dict()["error"]
    )


def test_robot_track_refuses_before_any_work():
    with pytest.raises(
        ConfigError, match="is 50000 steps of --dt 1e-05 s; the robot's sampled run takes at most 10000"
    ):
        robot_track(default_config(), duration=1.0, dt=1e-5, period=0.5)
    with pytest.raises(ConfigError, match="unknown disturbance .sqaure.; did you mean .square."):
        robot_track(default_config(), disturbance="sqaure", duration=1.0)
    assert robot_track(default_config(), "circle").duration == ROBOT_DURATION


def test_a_sampled_run_refuses_what_the_discrete_dme_da_does_not_model():
    """With a period, noise, a continuous delay, no ESO or another controller would be dropped
    silently by the discrete run: the library refuses them, naming the option and why."""
    cfg = default_config()
    for kw, options, message in [
        (
            {"controller": "ga-smc"},
            None,
            r"controller 'ga-smc' is not an option of a sampled run \(period 0.01 s\)",
        ),
        ({}, ClosedLoopOptions(noise=0.05), "noise is not an option of a sampled run.*no measurement noise"),
        ({}, ClosedLoopOptions(delay=0.01), "delay is not an option of a sampled run.*delay_samples"),
        ({}, ClosedLoopOptions(use_eso=False), r"use_eso=False is not an option of a sampled run"),
    ]:
        with pytest.raises(ModelError, match=message):
            robot_track(cfg, "line", duration=0.1, dt=2.5e-3, period=0.01, options=options, **kw)
    assert robot_track(cfg, "line", duration=0.1, dt=2.5e-3, period=0.01).settings["period"] == 0.01
