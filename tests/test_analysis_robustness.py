"""Robustness study: distributions by name, reproducible designs, identical results across
executors (serial, thread, process, dask LocalCluster), bounded memory, worst-case search."""

from __future__ import annotations

import json
import math
import time
import tracemalloc
import warnings

import numpy as np
import pytest

from dmeda_ctrl.analysis.robustness import (
    Distribution,
    LoopSpec,
    parse_distribution,
    parse_distributions,
    robustness_study,
    sample_parameters,
    worst_case_search,
)
from dmeda_ctrl.analysis.robustness_tasks import check_executor
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.models.tracking_loop import closed_loop

SPECS = ["mass=normal(20,2)", "friction_theta=uniform(1.5,2.5)", "disturbance_x=scale(0.8,1.2)"]


@pytest.mark.parametrize(
    "text, match",
    [
        ("mass=nromal(20,2)", "unknown distribution 'nromal'; did you mean 'normal'"),
        ("mass=normal(20)", "normal takes 2 arguments"),
        ("mass=uniform(3,1)", "low must be < high"),
        ("mass=normal(20,-1)", "std must be > 0"),
        ("mass=loguniform(0,1)", "low must be > 0"),
        ("mass=normal(20,abc)", "must be numbers"),
        ("mass", "must look like NAME=KIND"),
        ("mass=normal(20,inf)", "std must be finite"),
        ("mass=truncnormal(20,2,5)", "truncnormal takes 2 or 4 arguments"),
        ("mass=truncnormal(20,2,5,1)", r"truncnormal: low must be < high, got \(5, 1\)"),
        ("mass=truncnormal(20,2,nan,1)", "truncnormal: low must be < high"),
        ("mass=truncnormal(20,0)", "truncnormal: std must be > 0"),
        ("mass=uniform(1,2,3)", "uniform takes 2 arguments"),
    ],
)
def test_bad_distributions_are_one_line_errors(text, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_distribution(text)
    assert "\n" not in str(info.value)


def test_parameter_names_are_checked_with_did_you_mean():
    loop = closed_loop()
    with pytest.raises(ConfigError, match="unknown parameter 'mas'; did you mean 'mass'"):
        parse_distributions(["mas=normal(20,2)"], loop)
    with pytest.raises(ConfigError, match="given twice"):
        parse_distributions(["mass=normal(20,2)", "mass=uniform(1,2)"], loop)
    with pytest.raises(ConfigError, match="unknown sampling 'lhd'; did you mean 'lhs'"):
        sample_parameters(loop, parse_distributions(SPECS), 4, "lhd", 0)


def test_a_scale_of_a_zero_nominal_value_is_refused_everywhere():
    """With ``--disturbance none`` the nominal disturbance amplitudes are 0: a scale would
    give every run 0 (a study that varies nothing); a uniform on the same parameter works."""
    loop = LoopSpec(disturbance="none").build()
    match = r"^disturbance_x=scale\(0.8, 1.2\): the nominal disturbance_x of this loop is 0, so a scale varies nothing"
    scale = {"disturbance_x": Distribution("scale", 0.8, 1.2)}
    with pytest.raises(ConfigError, match=match):
        parse_distributions(["disturbance_x=scale(0.8,1.2)"], loop)
    with pytest.raises(ConfigError, match=match):
        sample_parameters(loop, scale, 4, "lhs", 0)
    with pytest.raises(ConfigError, match=match):
        worst_case_search(LoopSpec(disturbance="none"), scale, evaluations=4, duration=0.1)
    p = sample_parameters(loop, {"disturbance_x": Distribution("uniform", 1.0, 5.0)}, 4, "lhs", 0)
    assert np.all(
        (p[:, loop.parameters.index("disturbance_x")] > 1.0)
        & (p[:, loop.parameters.index("disturbance_x")] < 5.0)
    )


def test_designs_follow_their_distributions():
    loop = closed_loop()
    dists = parse_distributions(SPECS, loop)
    for sampling in ("lhs", "sobol", "random"):
        p = sample_parameters(loop, dists, 512, sampling, 7)
        mass = p[:, loop.parameters.index("mass")]
        fr = p[:, loop.parameters.index("friction_theta")]
        dx = p[:, loop.parameters.index("disturbance_x")] / loop.p0[loop.parameters.index("disturbance_x")]
        assert abs(mass.mean() - 20) < 0.3 and abs(mass.std() - 2) < 0.3  # 512 samples: a few σ/√n
        assert fr.min() >= 1.5 and fr.max() <= 2.5 and dx.min() >= 0.8 and dx.max() <= 1.2
        others = np.delete(p, [loop.parameters.index(n) for n in dists], axis=1)
        np.testing.assert_array_equal(
            others, np.delete(np.tile(loop.p0, (512, 1)), [loop.parameters.index(n) for n in dists], axis=1)
        )
    lhs = sample_parameters(loop, {"friction_theta": Distribution("uniform", 0.0, 1.0)}, 10, "lhs", 3)
    u = np.sort(lhs[:, loop.parameters.index("friction_theta")])
    assert np.all(np.floor(u * 10) == np.arange(10))  # one sample per stratum
    np.testing.assert_array_equal(
        sample_parameters(loop, dists, 8, "lhs", 5), sample_parameters(loop, dists, 8, "lhs", 5)
    )
    assert not np.array_equal(
        sample_parameters(loop, dists, 8, "lhs", 5), sample_parameters(loop, dists, 8, "lhs", 6)
    )


def _study(executor, **kwargs):
    return robustness_study(
        LoopSpec(), SPECS, runs=6, duration=1.0, seed=11, executor=executor, task_runs=2, **kwargs
    )


def test_results_identical_across_executors():
    base = _study("serial")
    assert not base.batch.diverged.any()
    for executor in ("thread", "process"):
        other = _study(executor, workers=2)
        np.testing.assert_array_equal(other.batch.parameters, base.batch.parameters)
        for name, values in base.batch.metrics.items():
            np.testing.assert_array_equal(other.batch.metrics[name], values, err_msg=f"{executor} {name}")
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        dask = _study("dask", scheduler=client)
    for name, values in base.batch.metrics.items():
        np.testing.assert_array_equal(dask.batch.metrics[name], values, err_msg=f"dask {name}")


def test_a_1000_run_sweep_keeps_memory_bounded():
    spec = LoopSpec(reference="line")
    spec.build()
    robustness_study(spec, SPECS[:1], runs=2, duration=0.5, seed=0)  # compile outside the measurement
    tracemalloc.start()
    res = robustness_study(spec, SPECS[:1], runs=1000, duration=0.5, seed=0, task_runs=100)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    every_sample = 1000 * 501 * (9 + 7 + 2 + 2 + 2 + 3) * 8  # all samples of all runs: 100 MB
    assert len(res.batch) == 1000 and not res.batch.diverged.any()
    assert peak < 30e6 < every_sample  # buffers of one group of runs, metrics per run
    assert res.batch.traces == {}  # no traces unless asked
    summary = res.summary()
    json.dumps(summary)
    assert summary["runs"] == 1000 and summary["metrics"]["position_error_max"]["n"] == 1000


def test_summary_lists_diverged_runs_with_their_parameters():
    res = robustness_study(
        LoopSpec(reference="line"), ["kv=loguniform(10,10000)"], runs=16, duration=1.0, seed=2
    )
    s = res.summary()
    kv = res.batch.parameters[:, res.batch.parameter_names.index("kv")]
    # the velocity-loop pole −kv leaves the RK4 region (−2.785/dt) near kv = 2785 at dt = 1 ms
    assert res.batch.diverged[kv > 3000].all() and not res.batch.diverged[kv < 2500].any()
    assert s["diverged"] == int(res.batch.diverged.sum()) > 0
    for d in s["diverged_runs"]:
        assert d["parameters"]["kv"] > 2500 and "diverged at t =" in d["reason"]
    m = s["metrics"]["position_error_max"]
    assert m["n"] == 16 - s["diverged"] and m["p50"] <= m["p95"] <= m["max"]
    assert s["diverged_share"] == pytest.approx(s["diverged"] / 16)


def test_worst_case_search_finds_the_largest_disturbance():
    """The position error grows with the disturbance: the worst case sits at the box's top."""
    spec = LoopSpec(reference="line")
    dists = parse_distributions(["disturbance_x=scale(0.2,3.0)"])
    worst = worst_case_search(spec, dists, "position_error_max", evaluations=24, duration=2.0, seed=1)
    nominal = spec.build().p0[spec.build().parameters.index("disturbance_x")]
    sweep = robustness_study(spec, ["disturbance_x=scale(0.2,3.0)"], runs=8, duration=2.0, seed=3)
    assert not worst.diverged and math.isfinite(worst.value)
    assert worst.value >= sweep.batch.metric("position_error_max").max() * 0.98
    assert worst.parameters["disturbance_x"] > 0.8 * 3.0 * nominal
    with pytest.raises(ConfigError, match="unknown metric 'position_eror_max'; did you mean"):
        worst_case_search(spec, dists, "position_eror_max", evaluations=2, duration=1.0)


def test_study_output_folder(tmp_path):
    from dmeda_ctrl.analysis.robustness_report import write_study

    spec = LoopSpec()
    res = robustness_study(spec, SPECS, runs=5, duration=2.0, seed=4)
    files = write_study(tmp_path, spec, res, worst=2)
    assert set(files) == {
        "runs.csv",
        "summary.json",
        "histograms.png",
        "scatter.png",
        "worst.png",
        "index.html",
    }
    rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(rows) == 6 and rows[0].startswith("run,mass,friction_theta,disturbance_x,position_error_max")
    html = (tmp_path / "index.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html.split("<body>")[1]
    assert json.loads((tmp_path / "summary.json").read_text())["runs"] == 5


def test_sobol_needs_a_power_of_two_runs():
    """Instead of scipy's UserWarning ("balance properties of Sobol' points require n to be a
    power of 2") and an unbalanced design: refused, naming the nearest valid counts."""
    loop = closed_loop()
    dists = parse_distributions(SPECS, loop)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(
            ConfigError, match=r"sampling 'sobol' needs a power of 2 runs .* got 10: use 8 or 16"
        ):
            sample_parameters(loop, dists, 10, "sobol", 0)
        for runs in (1, 2, 16):
            assert sample_parameters(loop, dists, runs, "sobol", 0).shape == (runs, len(loop.p0))


def test_pools_have_at_most_one_worker_per_task_and_at_most_the_limit(monkeypatch):
    """``--workers 100000 --runs 4`` forked 100000 processes up front: the pool is capped at
    the tasks, and a count over DMEDA_MAX_WORKERS is refused before any pool is made."""
    from dmeda_ctrl.analysis import robustness_tasks
    from dmeda_ctrl.errors import LimitError

    assert check_executor("process", 8, 32, runs=4) == (1, 32)
    assert check_executor("thread", 8, 2, runs=5) == (3, 2)
    assert check_executor("process", 2, 2, runs=100) == (2, 2)
    made: list[int] = []
    real = robustness_tasks.process_pool
    monkeypatch.setattr(robustness_tasks, "process_pool", lambda n: made.append(n) or real(n))
    res = _study("process", workers=8)
    assert made == [3] and res.meta["workers"] == 3  # 6 runs in tasks of 2
    for executor in ("process", "thread"):
        with pytest.raises(
            LimitError,
            match=r"--workers 65 needs 65 workers, more than the limit of 64 \(set DMEDA_MAX_WORKERS",
        ):
            _study(executor, workers=65)
    with pytest.raises(LimitError, match="1000 threads per task.*DMEDA_MAX_WORKERS"):
        _study("serial", threads=1000)
    assert made == [3]
    monkeypatch.setenv("DMEDA_MAX_WORKERS", "100")
    assert check_executor("process", 65, 1, runs=100) == (65, 1)


def test_a_thread_study_stops_its_running_tasks_when_one_fails(monkeypatch):
    """A failed task (or Ctrl-C) stops the map: the other running task ends within a chunk
    (its stop event) instead of finishing its runs of seconds."""
    from dmeda_ctrl.analysis import robustness_tasks

    real = robustness_tasks.batch_task

    def task(spec, params, seeds, settings, stop=None):
        if params.shape[0] == 1:
            time.sleep(0.2)
            raise MemoryError("task failed")
        return real(spec, params, seeds, settings, stop=stop)

    monkeypatch.setattr(robustness_tasks, "batch_task", task)
    start = time.monotonic()
    with pytest.raises(MemoryError, match="task failed"):
        robustness_study(
            LoopSpec(reference="line"), SPECS[:1], runs=3, duration=20000.0, executor="thread",
            workers=2, task_runs=2,
        )  # fmt: skip
    assert time.monotonic() - start < 3.0


@pytest.mark.parametrize(
    "spec, match",
    [
        (
            "mass=uniform(-30,-10)",
            r"mass=uniform\(-30, -10\) gives values in \[-30, -10\], outside the physical range of mass, \[1e-09, inf\) kg$",
        ),
        ("inertia=uniform(-1,-0.5)", "outside the physical range of inertia"),
        ("mass=uniform(0,1)", r"\[0, 1\], outside"),  # the bound is > 0
        ("mass=scale(-1,2)", r"gives values in \[-20, 40\]"),  # nominal 20
        ("friction_x=uniform(-1,1)", r"friction_x, \[0, inf\) N$"),
        ("ky=loguniform(1e-12,1)", "outside the physical range of ky"),
        ("eso_beta1=uniform(-5,5)", "outside the physical range of eso_beta1"),
        (
            "mass=normal(20,100)",
            r"reaches \[-683, 723\] \(mean ± 7.03 std\), outside the physical range of mass, "
            r"\[1e-09, inf\) kg; use truncnormal\(20,100\)",
        ),
        ("mass=normal(20,3)", r"reaches \[-1.1, 41.1\]"),  # 7.03 std below 20 is < 0
        ("mass=truncnormal(20,2,-5,30)", "the truncation leaves the physical range of mass"),
        ("mass=truncnormal(-20,1)", r"keeps 2.8e-89 of the normal's probability \(less than 0.01\)"),
    ],
)
def test_a_distribution_leaving_the_physical_bounds_is_refused(spec, match):
    """The bounds are the parameter layout's (those a configuration is checked against); an
    impossible sample is never simulated and counted as "diverged"."""
    spec_loop = LoopSpec(reference="line")
    with pytest.raises(ConfigError, match=match):
        parse_distributions([spec], spec_loop.build())
    dists = parse_distributions([spec]) if "truncnormal(20,2,-5" not in spec else None
    if dists is not None:  # the library entries check them too
        with pytest.raises(ConfigError, match="physical range|probability"):
            sample_parameters(spec_loop.build(), dists, 4, "lhs", 0)
        with pytest.raises(ConfigError, match="physical range|probability"):
            robustness_study(spec_loop, dists, runs=2, duration=0.1)
        with pytest.raises(ConfigError, match="physical range|probability"):
            worst_case_search(spec_loop, dists, evaluations=2, duration=0.1)


def test_a_normal_within_the_bounds_at_its_reach_is_taken():
    """mass=normal(20,2) reaches 20 ± 7.03·2 = [5.93, 34.07] kg: within mass > 0, so taken; its
    reach is exactly that of its quantiles (the design points stop 1e-12 from 0 and 1)."""
    from scipy.special import ndtri

    from dmeda_ctrl.analysis.distributions import NORMAL_REACH, U_MARGIN

    assert NORMAL_REACH == float(ndtri(1.0 - U_MARGIN)) >= float(-ndtri(U_MARGIN))
    d = Distribution("normal", 20.0, 2.0)
    lo, hi = d.support(20.0)
    ends = d.values(np.array([0.0, 1.0]), 20.0)
    assert lo <= ends[0] < lo + 1e-4 and ends[1] == pytest.approx(hi, abs=1e-12)
    loop = LoopSpec(reference="line").build()
    assert parse_distributions(["mass=normal(20,2)"], loop)["mass"] == d


def test_unbounded_parameters_take_any_distribution():
    loop = LoopSpec(reference="line").build()
    dists = parse_distributions(["disturbance_x=normal(5,100)", "com_offset=uniform(-0.1,0.1)"], loop)
    assert dists["disturbance_x"] == Distribution("normal", 5.0, 100.0)
    assert loop.parameters.signal("disturbance_x").minimum is None


def test_truncnormal_is_truncated_to_the_bounds_and_reported():
    """truncnormal(20,100) on mass is the normal conditioned on mass > 1e-9: every sample is
    positive, the kept probability is Φ(0.2) and the sample mean is the closed form
    μ + σ φ(α)/(1 − Φ(α)), α = (1e-9 − μ)/σ (2048 LHS samples: σ_trunc/√n ≈ 1.4, tolerance 5)."""
    from scipy.stats import norm

    loop = LoopSpec(reference="line").build()
    d = parse_distributions(["mass=truncnormal(20,100)"], loop)["mass"]
    assert (d.low, d.high) == (1e-9, math.inf) and str(d) == "truncnormal(20, 100, 1e-09, inf)"
    assert d.kept_probability() == pytest.approx(norm.cdf(0.2), rel=1e-9)
    mass = sample_parameters(loop, {"mass": d}, 2048, "lhs", 1)[:, loop.parameters.index("mass")]
    alpha = (1e-9 - 20.0) / 100.0
    mean = 20.0 + 100.0 * norm.pdf(alpha) / (1.0 - norm.cdf(alpha))
    assert mass.min() >= 1e-9 and abs(mass.mean() - mean) < 5.0
    explicit = parse_distributions(["mass=truncnormal(20,2,18,21)"], loop)["mass"]
    m = sample_parameters(loop, {"mass": explicit}, 256, "lhs", 1)[:, loop.parameters.index("mass")]
    assert m.min() >= 18.0 and m.max() <= 21.0 and explicit.bounds(20.0) == (18.0, 21.0)
    res = robustness_study(LoopSpec(reference="line"), ["mass=truncnormal(20,10)"], runs=4, duration=0.5)
    s = res.summary()
    assert s["distributions"]["mass"] == "truncnormal(20, 10, 1e-09, inf)"
    assert s["parameter_bounds"] == {"mass": [1e-9, None]}
    assert s["truncated"]["mass"]["kept_probability"] == pytest.approx(norm.cdf(2.0), rel=1e-9)
    assert not res.batch.diverged.any()
    json.dumps(s, default=str)


def test_a_sweep_on_a_long_reference_file_builds_only_its_window(tmp_path):
    """The sweep's spec carries the runs' span: a 1 s study on a 100 s file interpolates the
    window of 1 s plus the margin (2.1 s: 211 samples at 10 ms), and refuses longer runs."""
    from dmeda_ctrl.reference_table import ReferenceTable

    t = np.arange(10_001) * 1e-2
    ReferenceTable(t, 0.5 * t, 0 * t, 0 * t, 0.5 + 0 * t, 0 * t).save(tmp_path / "line.json")
    spec = LoopSpec(reference=str(tmp_path / "line.json"), reference_span=1.0)
    assert spec.build().reference.table.t.size == 211
    assert LoopSpec(reference=str(tmp_path / "line.json")).build().reference.table.t.size == 10_001
    res = robustness_study(spec, ["mass=uniform(18,22)"], runs=2, duration=1.0)
    assert not res.batch.diverged.any()
    with pytest.raises(ConfigError, match="runs of 2 s exceed the loop's reference_span of 1 s"):
        robustness_study(spec, ["mass=uniform(18,22)"], runs=2, duration=2.0)


# --------------------------------------------------------------------------- the robot at --period
def test_a_sampled_robot_run_at_the_nominal_parameters_is_track_period_bitwise(cli):
    """``LoopSpec(period=…)``: run 0 (the nominal parameter vector) equals ``dmeda track
    --period`` (its own loop, controller and run, built by the command) in every metric, bit for
    bit; run 1 (another mass) differs, and equals the sampled run of the loop with that vector
    (:func:`simulate_sampled_robot` with ``p``) bitwise."""
    from dmeda_ctrl.models.batch import METRIC_NAMES
    from dmeda_ctrl.models.sampled_robot import sampled_robot_result, simulate_sampled_robot

    spec = LoopSpec(reference="line", period=4e-3, method="tustin", form="current", delay_samples=1)
    loop = spec.build()
    p = np.tile(loop.p0, (2, 1))
    p[1, loop.parameters.index("mass")] = 17.5
    settings = {"duration": 1.0, "dt": 1e-3, "initial_offset": 0.0, "threads": 1}
    b = spec.run_batch(p, settings)
    assert not b.diverged.any() and b.meta["period"] == 4e-3
    sampled = ["--period", "0.004", "--method", "tustin", "--form", "current", "--delay-samples", "1"]
    proc = cli("track", "--reference", "line", "--duration", "1", "--dt", "0.001", *sampled, "--json")
    assert proc.returncode == 0, proc.stderr
    track = json.loads(proc.stdout)
    for name in METRIC_NAMES:
        if track.get(name) is None:
            assert math.isnan(b.metrics[name][0]), name
        else:
            assert b.metrics[name][0] == track[name], name
    ctrl = spec.discrete_controller()
    run = simulate_sampled_robot(loop, ctrl, 1.0, substeps=4, x0=loop.x0(), p=p[1])
    alone = sampled_robot_result(loop, ctrl, run, {}, p=p[1]).metrics.to_dict()
    assert b.metrics["position_error_rms"][1] == alone["position_error_rms"]
    assert b.metrics["position_error_rms"][1] != b.metrics["position_error_rms"][0]


def test_a_sampled_robot_study_refuses_what_the_discrete_controller_does_not_model():
    from dmeda_ctrl.errors import ModelError
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions

    spec = LoopSpec(reference="line", period=4e-3)
    with pytest.raises(ModelError, match="kv: the discrete controller keeps the design"):
        spec.check_runs(1.0, 1e-3, ["mass", "kv"])
    with pytest.raises(ModelError, match="must divide --period"):
        spec.check_runs(1.0, 3e-3)
    loop = spec.build()
    p = np.tile(loop.p0, (1, 1))
    p[0, loop.parameters.index("kv")] *= 2
    with pytest.raises(ModelError, match="only the plant's parameters can vary"):
        spec.run_batch(p, {"duration": 0.1, "dt": 1e-3, "initial_offset": 0.0, "threads": 1})
    noisy = LoopSpec(reference="line", period=4e-3, options=ClosedLoopOptions(noise=0.1))
    with pytest.raises(ModelError, match="--noise is not an option of --period"):
        noisy.check_runs(1.0, 1e-3)
    with pytest.raises(ModelError, match="--controller aco-nn is not an option of --period"):
        LoopSpec(reference="line", controller="aco-nn", period=4e-3).check_runs(1.0, 1e-3)


def test_the_split_modules_names_are_re_exported_by_robustness():
    """analysis/robustness.py was split (design, result, the robot's recipe): every old import
    name is the same object."""
    from dmeda_ctrl.analysis import robot_sweep, robustness, robustness_design, robustness_result

    for module, names in (
        (
            robustness_design,
            ("SAMPLINGS", "check_metric", "parameter_bounds", "parse_distributions", "sample_parameters"),
        ),
        (robustness_result, ("RobustnessResult", "WorstCase")),
        (robot_sweep, ("LoopSpec",)),
    ):
        for name in names:
            assert getattr(robustness, name) is getattr(module, name), name
            assert name in robustness.__all__, name
