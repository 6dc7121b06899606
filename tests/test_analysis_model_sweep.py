"""A robustness study of a ``--model`` loop (``ModelLoopSpec``): executors, worst case, report."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from dmeda_ctrl.analysis.model_sweep import ModelLoopSpec
from dmeda_ctrl.analysis.robustness import parse_distributions, robustness_study, worst_case_search
from dmeda_ctrl.analysis.robustness_report import write_study
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.models.user_model import ControllerSpec

PLANTS = str(Path(__file__).parent / "fixtures" / "models" / "plants.py")
SPEC = ModelLoopSpec(
    f"{PLANTS}:msd",
    ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0),
    parameters=(("c", 0.5),),
    setpoint=0.5,
    disturbance="F:step:0.2",
)
DISTS = ["m=uniform(0.8,1.2)", "k=scale(0.5,1.5)"]


def _same(a, b):
    assert np.array_equal(a.batch.parameters, b.batch.parameters)
    assert a.batch.diverged.tolist() == b.batch.diverged.tolist()
    for name, v in a.batch.metrics.items():
        assert np.array_equal(v, b.batch.metrics[name], equal_nan=True), name


def test_a_model_study_is_identical_serial_and_in_processes():
    """4 runs in tasks of 2: serial and a 2-process pool (each worker re-resolves the model
    file from the pickled recipe) give bitwise the same runs; the --set value is the nominal."""
    assert pickle.loads(pickle.dumps(SPEC)) == SPEC
    serial = robustness_study(SPEC, DISTS, 4, 1.0, 0.01, seed=3, task_runs=2)
    pooled = robustness_study(SPEC, DISTS, 4, 1.0, 0.01, seed=3, executor="process", workers=2, task_runs=2)
    _same(serial, pooled)
    b = serial.batch
    assert b.parameters[:, b.parameter_names.index("c")].tolist() == [0.5] * 4
    assert len(set(b.parameters[:, 0])) == 4 and not b.diverged.any()
    s = serial.summary()
    assert set(s["metrics"]) >= {"iae", "overshoot_percent", "control_effort", "estimation_error_max"}
    assert s["meta"]["model"].endswith("plants.py:msd") and s["meta"]["setpoint"] == 0.5
    assert s["parameter_bounds"] == {"m": [1e-9, None], "k": [0.0, None]}


def test_a_model_study_on_dask():
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as c,
        distributed.Client(c) as client,
    ):
        dask = robustness_study(
            SPEC, DISTS, 4, 1.0, 0.01, seed=3, executor="dask", scheduler=client, task_runs=2
        )
    _same(robustness_study(SPEC, DISTS, 4, 1.0, 0.01, seed=3, task_runs=2), dask)


def test_names_bounds_and_metrics_are_checked_against_the_model():
    loop = SPEC.build()
    with pytest.raises(ConfigError, match="unknown parameter 'kk'; did you mean 'k'"):
        parse_distributions(["kk=uniform(1,2)"], loop)
    with pytest.raises(ConfigError, match="outside the physical range of m"):
        parse_distributions(["m=uniform(-1,1)"], loop)
    with pytest.raises(ConfigError, match="unknown metric 'iea'; did you mean 'iae'"):
        worst_case_search(SPEC, parse_distributions(DISTS, loop), "iea", 4, 1.0, 0.01)


def test_worst_case_and_report_of_a_model_study(tmp_path):
    """The worst case's value is that of a run at its parameters (re-simulated here); the
    folder has every file, with the model loop's metrics and its worst runs drawn."""
    loop = SPEC.build()
    dists = parse_distributions(DISTS, loop)
    res = robustness_study(SPEC, dists, 4, 1.0, 0.01, seed=1)
    worst = worst_case_search(SPEC, dists, "iae", 8, 1.0, 0.01, seed=1)
    p = loop.p0.copy()
    p[[0, 2]] = [worst.parameters["m"], worst.parameters["k"]]
    again = SPEC.run_batch(p[None, :], {"duration": 1.0, "dt": 0.01})
    assert worst.value == again.metric("iae")[0] and not worst.diverged
    res = type(res)(res.batch, res.distributions, res.sampling, res.seed, worst, res.meta, res.bounds)
    files = write_study(tmp_path, SPEC, res)
    assert files == ["runs.csv", "summary.json", "histograms.png", "scatter.png", "worst.png", "index.html"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["worst_case"]["metric"] == "iae" and summary["metrics"]["iae"]["n"] == 4
    header = (tmp_path / "runs.csv").read_text().splitlines()[0]
    assert header.startswith("run,m,k,rise_time_s,") and "position_error" not in header
    assert "plants.py:msd: set-point 0.5" in (tmp_path / "index.html").read_text()


def test_a_sampled_model_study_runs_and_redraws_its_runs_sampled(tmp_path):
    """``ModelLoopSpec(period=…)``: serial and process executors give the same runs, the worst
    runs are re-simulated with the discrete controller (their IAE is the study's, bitwise), and
    the summary records the sampling; the sampled runs differ from the continuous ones."""
    import dataclasses

    spec = dataclasses.replace(SPEC, period=0.02, method="tustin", form="current", delay_samples=1)
    dists = parse_distributions(DISTS, spec.build())
    kw = {"duration": 1.0, "dt": 0.01, "seed": 3}
    serial = robustness_study(spec, dists, 4, **kw)
    pooled = robustness_study(spec, dists, 4, executor="process", workers=2, task_runs=2, **kw)
    _same(serial, pooled)
    meta = serial.summary()["meta"]
    assert (meta["period"], meta["discretisation"], meta["form"], meta["delay_samples"]) == (
        0.02,
        "tustin",
        "current",
        1,
    )
    cont = robustness_study(SPEC, dists, 4, **kw)
    assert not np.array_equal(cont.batch.metric("iae"), serial.batch.metric("iae"))
    runs = spec.worst_runs(serial.batch, [0, 2], 1.0, 0.01)
    assert [i for i, _ in runs] == [0, 2]
    for i, res in runs:
        assert res.meta["period"] == 0.02 and res.metrics.iae == serial.batch.metric("iae")[i]
    assert spec.build() is spec.build()  # the recipe's loop is resolved once per process
    assert pickle.loads(pickle.dumps(spec)) == spec
