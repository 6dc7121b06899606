"""``dmeda track``: JSON report, plot/CSV files, one-line errors with exit status 2."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dmeda_ctrl.cli import main
from dmeda_ctrl.models.reference import circle_reference, save_reference

KEYS = (
    "position_error_max",
    "position_error_rms",
    "steady_position_error_max",
    "disturbance_estimate_error_max",
    "overshoot_percent",
)


def test_track_json_report(cli):
    proc = cli(
        "track",
        "--reference",
        "line",
        "--controller",
        "dme-da",
        "--duration",
        "8",
        "--initial-offset",
        "0.3",
        "--eso-beta1",
        "160",
        "--eso-beta2",
        "110",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    data = json.loads(lines[0])
    for key in KEYS:
        assert isinstance(data[key], float)
    assert data["diverged"] is False
    assert data["position_error_max"] == pytest.approx(0.3, abs=1e-9)
    assert data["steady_position_error_max"] < 0.10
    assert data["eso_beta1"] == 160.0 and data["eso_beta2"] == 110.0 and data["controller"] == "dme-da"


def test_track_reference_file_plot_csv_and_bandwidth(cli, tmp_path):
    ref = tmp_path / "plan.json"
    save_reference(circle_reference(), ref, times=np.linspace(0.0, 6.0, 61))
    png, csv = tmp_path / "t.png", tmp_path / "t.csv"
    proc = cli(
        "track",
        "--reference",
        str(ref),
        "--eso-bandwidth",
        "10",
        "--plot",
        str(png),
        "--csv",
        str(csv),
        "--disturbance",
        "square",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["duration"] == pytest.approx(6.0)  # a file reference's own duration
    assert data["eso_beta1"] == 20.0 and data["eso_beta2"] == 100.0
    assert png.stat().st_size > 10_000 and csv.read_text().startswith("t,x,y")


def test_track_text_output_with_noise_and_delay(cli):
    proc = cli(
        "track", "--reference", "line", "--duration", "3", "--noise", "0.2", "--seed", "3", "--delay", "0.01"
    )
    assert proc.returncode == 0, proc.stderr
    assert "position error max" in proc.stdout and "overshoot" in proc.stdout
    proc = cli(
        "track",
        "--reference",
        "line",
        "--duration",
        "10",
        "--delay",
        "0.1",
        "--delay-signal",
        "command",
        "--initial-offset",
        "0.5",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["delay"] == pytest.approx(0.1) and data["delay_signal"] == "command"
    assert 0.0 < data["overshoot_percent"] < 100.0


def test_track_unstable_delay_fails_with_exit_1(cli):
    proc = cli("track", "--reference", "line", "--duration", "5", "--delay", "0.1")
    assert proc.returncode == 1 and "diverged" in proc.stderr


LINE = re.compile(
    r"^dmeda track: error: diverged at t = [0-9.e+-]+ s: .+; try --dt [0-9.e+-]+ / --method cvodes$"
)


@pytest.mark.parametrize(
    "args",
    [
        ["--duration", "1.2", "--delay", "0.1"],
        ["--duration", "3", "--dt", "1"],
        ["--controller", "ga-smc", "--delay", "0.1", "--duration", "1.5"],
        ["--duration", "3", "--torque-limit", "5000", "--config", "HIGH_GAINS"],
    ],
)
def test_track_divergence_exits_1_with_json_and_no_files(cli, tmp_path, args):
    """Runs that exited 0 with garbage (9e8 m, 6e151 m, ...) before the divergence monitor."""
    high = tmp_path / "high.toml"
    high.write_text("[dynamic]\nkv = 10000.0\nkomega = 10000.0\n")
    args = [str(high) if a == "HIGH_GAINS" else a for a in args]
    png, csv = tmp_path / "t.png", tmp_path / "t.csv"
    proc = cli("track", *args, "--plot", str(png), "--csv", str(csv), "--json")
    assert proc.returncode == 1
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and LINE.match(err[0]), proc.stderr
    data = json.loads(proc.stdout)
    assert data["diverged"] is True and data["reason"] and data["diverged_at_s"] >= 0.0
    assert data["error"] in err[0]
    assert not png.exists() and not csv.exists()
    text = cli("track", *args)
    assert text.returncode == 1 and text.stdout == "" and LINE.match(text.stderr.strip())


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--duration", "2", "--delay", "3"],
            "--delay 3 s must be smaller than the simulated time (--duration 2 s)",
        ),
        (
            ["--duration", "2", "--dt", "2"],
            "--dt 2 s must be smaller than the simulated time (--duration 2 s)",
        ),
        (["--duration", "2", "--dt", "0"], "--dt must be > 0"),
        (["--duration", "1e7"], "DMEDA_MAX_SAMPLES"),
    ],
)
def test_track_bad_time_settings_exit_2_before_any_work(cli, args, message):
    proc = cli("track", *args, "--json")
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and message in err[0], proc.stderr
    assert proc.stdout == ""


def _bad_file(tmp_path, name, **changes):
    table = circle_reference().to_table(np.linspace(0, 2, 5)).to_mapping()
    table.update(changes)
    path = tmp_path / name
    path.write_text(json.dumps(table))
    return path


@pytest.mark.parametrize(
    "args, message",
    [
        (["--duration", "-1"], "--duration must be > 0"),
        (["--duration", "nan"], "--duration must be finite"),
        (["--noise", "-0.1"], "--noise must be >= 0"),
        (["--delay", "-0.5"], "--delay must be >= 0"),
        (["--eso-beta1", "160"], "--eso-beta1 and --eso-beta2 must be given together"),
        (["--eso-beta1", "1", "--eso-beta2", "2", "--eso-bandwidth", "3"], "either --eso-beta1"),
        (["--eso-bandwidth", "inf"], "--eso-bandwidth must be finite"),
        (["--controller", "nope"], "unknown controller 'nope'; valid controllers: dme-da"),
        (["--reference", "triangle"], "unknown reference 'triangle'"),
        (["--noise", "0.1", "--method", "cvodes"], "--noise needs --method rk4"),
    ],
)
def test_track_bad_input_exits_2_with_one_line(cli, args, message):
    proc = cli("track", "--duration", "1", *args) if "--duration" not in args else cli("track", *args)
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and message in err[0], proc.stderr
    assert proc.stdout == ""


def test_track_bad_reference_files_exit_2(cli, tmp_path):
    unknown = _bad_file(tmp_path, "unknown.json", omgea=[0, 0, 0, 0, 0])
    proc = cli("track", "--reference", str(unknown), "--json")
    assert proc.returncode == 2 and "unknown field 'omgea'" in proc.stderr
    t = [0.0, 0.5, 0.4, 1.5, 2.0]
    backwards = _bad_file(tmp_path, "backwards.json", t=t)
    proc = cli("track", "--reference", str(backwards))
    assert proc.returncode == 2 and "strictly increasing" in proc.stderr
    nan = _bad_file(tmp_path, "nan.json", v=[0.5, float("nan"), 0.5, 0.5, 0.5])
    proc = cli("track", "--reference", str(nan))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "'v'[1] is not finite" in proc.stderr


def test_track_bad_config_file_exits_2(cli, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[robot]\nmass = -20.0\n")
    proc = cli("track", "--config", str(cfg), "--duration", "1")
    assert proc.returncode == 2 and "mass must be > 0" in proc.stderr
    cfg.write_text("[eso]\nbeta1 = nan\nbeta2 = 1.0\n")
    proc = cli("track", "--config", str(cfg), "--duration", "1")
    assert proc.returncode == 2 and "beta1 must be finite" in proc.stderr


def test_a_huge_gain_fails_in_one_line_without_numpy_warnings(tmp_path, capsys):
    """kv = 1e300: the divergence line only, no 'overflow encountered' before it (exit 1)."""
    config = tmp_path / "kv.toml"
    config.write_text("[dynamic]\nkv = 1e300\n")
    assert main(["track", "--config", str(config), "--duration", "1"]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert "fixed-step RK4 is unstable" in err and "|R(dt·λ)| = inf > 1" in err


def test_track_model_robot_is_the_default_model_bitwise(cli):
    """``--model robot`` (the default) gives the same JSON as the dedicated robot path."""
    args = ("track", "--reference", "line", "--duration", "2", "--initial-offset", "0.2", "--json")
    plain, robot = cli(*args), cli(*args, "--model", "robot")
    assert plain.returncode == 0 and robot.returncode == 0, plain.stderr + robot.stderr
    a, b = json.loads(plain.stdout), json.loads(robot.stdout)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b and a["disturbance"] == "constant" and a["controller"] == "dme-da"


def test_a_short_run_on_a_long_reference_file_tracks_its_window(cli, tmp_path):
    """``--duration 2`` on a 20 s file of 2e4 samples (the whole file was interpolated and
    compiled before: seconds per 1e4 samples) gives, bitwise, the metrics of the same run on
    a file of the run's window only (same samples, accelerations included)."""
    from dmeda_ctrl.reference_table import ReferenceTable

    t = np.arange(20_001) * 1e-3
    table = ReferenceTable(t, 0.5 * t, 0.2 * np.sin(t), 0.2 * np.cos(t), 0.5 + 0.0 * t, -0.2 * np.sin(t))
    table.save(tmp_path / "long.json")
    table.window(0.0, 3.2).save(tmp_path / "window.json")  # models.reference.needed_window(0, 2)
    runs = [
        cli("track", "--reference", str(tmp_path / name), "--duration", "2", "--dt", "2e-3", "--json")
        for name in ("long.json", "window.json")
    ]
    for proc in runs:
        assert proc.returncode == 0, proc.stderr
    long, window = (json.loads(p.stdout) for p in runs)
    for key in KEYS:
        assert long[key] == window[key], key


@pytest.mark.parametrize(
    "args, message",
    [
        (["--model", "cartpole", "--period", "0.0025"], "--dt 0.001 s must divide --period 0.0025 s"),
        (["--model", "cartpole", "--period", "-1"], "argument --period: expected finite number > 0"),
        (["--model", "cartpole", "--period", "2"], "shorter than one sample"),
        (["--model", "cartpole", "--period", "0.01", "--method", "cvodes"], "--method cvodes with --period"),
        (["--model", "cartpole", "--method", "euler"], "--method euler discretises the controller"),
        (["--model", "cartpole", "--form", "current"], "--form is an option of the discrete controller"),
        (["--model", "cartpole", "--delay-samples", "1"], "--delay-samples is an option of the discrete"),
        (["--model", "cartpole", "--period", "0.01", "--delay-samples", "65"], "delay_samples"),
        (["--method", "zoh"], "--method zoh discretises the controller: it needs --period T"),
        (["--form", "current"], "--form is an option of the discrete controller: it needs --period"),
        (["--period", "0.01", "--dt", "3e-3"], "--dt 0.003 s must divide --period 0.01 s"),
        (["--period", "0.01", "--method", "rk4"], "--method rk4 with --period"),
        (["--period", "0.01", "--controller", "pso-ga-pid"], "--controller pso-ga-pid is not an option of"),
        (["--period", "0.01", "--noise", "0.1"], "--noise is not an option of --period"),
        (
            ["--period", "0.01", "--delay", "0.1"],
            "--delay is not an option of --period (use --delay-samples N)",
        ),
        (["--period", "0.01", "--no-eso"], "--no-eso is not an option of --period"),
        (["--period", "0"], "argument --period: expected finite number > 0"),
        (
            ["--period", "0.5", "--dt", "1e-5"],
            "is 50000 steps of --dt 1e-05 s; the robot's sampled run takes at most",
        ),
    ],
)
def test_track_period_bad_input_exits_2_one_line_nothing_written(cli, tmp_path, args, message):
    csv = tmp_path / "m.csv"
    proc = cli("track", "--duration", "1", *args, "--csv", str(csv))
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and message in err[0], proc.stderr
    assert proc.stdout == "" and not csv.exists()


def test_track_robot_period_converges_to_the_continuous_track_and_csv_equals_the_library(cli, tmp_path):
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da
    from dmeda_ctrl.models.sampled_robot import sampled_robot_result, simulate_sampled_robot
    from dmeda_ctrl.models.tracking_loop import closed_loop

    runs = {}
    for name, extra in (("c", []), ("s", ["--period", "2e-3"])):
        csv = tmp_path / f"{name}.csv"
        proc = cli("track", "--duration", "3", "--dt", "2e-3", "--csv", str(csv), "--json", *extra)
        assert proc.returncode == 0, proc.stderr
        runs[name] = (json.loads(proc.stdout), np.genfromtxt(csv, delimiter=",", names=True))
    (dc, tc), (ds, ts) = runs["c"], runs["s"]
    assert ds["period"] == 2e-3 and ds["discretisation"] == "zoh" and ds["observer_stable"] is True
    assert set(KEYS) <= set(ds) and tc.dtype.names == ts.dtype.names and tc.size == ts.size == 1501
    # first order in T: positions measured 1.3e-5 m apart at T = 2 ms (6.5e-6 at 1 ms)
    assert np.max(np.hypot(ts["x"] - tc["x"], ts["y"] - tc["y"])) <= 3e-5
    assert ds["position_error_max"] == pytest.approx(dc["position_error_max"], rel=0.1)
    loop = closed_loop(reference="circle")
    ctrl = discretise_dme_da(2e-3, config=loop.config)
    lib = sampled_robot_result(loop, ctrl, simulate_sampled_robot(loop, ctrl, 3.0, substeps=1), {})
    for name, column in lib.columns().items():
        np.testing.assert_allclose(ts[name], column, rtol=1e-9, atol=1e-300)  # %.10g in the CSV
    assert np.all(ts["tau_r"][:-1] == ts["tau_r_cmd"][:-1])  # the held torque is the applied one


def test_track_robot_period_unstable_euler_eso_exits_1_without_files(cli, tmp_path):
    csv = tmp_path / "r.csv"
    args = ["--reference", "line", "--eso-bandwidth", "40", "--period", "0.06", "--method", "euler"]
    proc = cli("track", *args, "--dt", "0.01", "--duration", "30", "--csv", str(csv), "--json")
    assert proc.returncode == 1 and json.loads(proc.stdout)["diverged"] is True
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "the discrete ESO is unstable (euler at --period 0.06 s)" in err[0]
    assert not csv.exists()


def _library_run(case: str, tmp_path):
    """The run of *case* by the library functions ``track`` comes from, and its CSV written by them."""
    from dmeda_ctrl.config import default_config
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da
    from dmeda_ctrl.models.entry import resolve_model
    from dmeda_ctrl.models.loop_run import InputDisturbance, simulate_loop
    from dmeda_ctrl.models.sampled_loop import simulate_sampled_loop
    from dmeda_ctrl.models.sampled_robot import sampled_robot_result, simulate_sampled_robot
    from dmeda_ctrl.models.simulation import simulate
    from dmeda_ctrl.models.tracking_loop import closed_loop

    if case.startswith("robot"):
        loop = closed_loop(default_config(), "line", "square", "dme-da")
        if case == "robot":
            res = simulate(loop, 2.0, dt=2e-3, method="rk4", seed=0, initial_offset=0.2)
        else:
            ctrl = discretise_dme_da(4e-3, "tustin", config=loop.config)
            run = simulate_sampled_robot(loop, ctrl, 2.0, substeps=2, x0=loop.x0(0.2))
            res = sampled_robot_result(loop, ctrl, run, {})
        metrics = res.metrics.to_dict()
    else:
        ml, dist = resolve_model("dcmotor"), InputDisturbance.parse("V:square:0.5:0.4")
        if case == "model":
            res = simulate_loop(ml, 1.0, 1e-3, setpoint=1.0, disturbance=dist)
        else:
            res = simulate_sampled_loop(ml, 1.0, 1e-3, 5e-3, method="tustin", setpoint=1.0, disturbance=dist)
        metrics = res.to_dict()
    res.save_csv(tmp_path / "library.csv")
    return metrics, (tmp_path / "library.csv").read_bytes()


@pytest.mark.parametrize("case", ["robot", "robot-period", "model", "model-period"])
def test_track_outputs_are_the_library_functions_outputs_byte_for_byte(cli, tmp_path, case):
    """The command adds nothing to the numbers: its CSV is byte for byte the CSV of the library's
    result (simulate / simulate_sampled_robot / simulate_loop / simulate_sampled_loop, written by
    their own save_csv) and its JSON holds the library's metrics exactly (JSON floats round-trip)."""
    from dmeda_ctrl.io import dumps_json

    given = {
        "robot": ["--reference", "line", "--disturbance", "square", "--duration", "2", "--dt", "2e-3"],
        "model": ["--model", "dcmotor", "--setpoint", "1", "--disturbance", "V:square:0.5:0.4"],
    }
    args = given[case.split("-")[0]]
    if case == "robot-period":
        args = [*args, "--period", "4e-3", "--method", "tustin"]
    if case == "model-period":
        args = [*args, "--period", "5e-3", "--method", "tustin"]
    if case.startswith("robot"):
        args = [*args, "--initial-offset", "0.2"]
    else:
        args = [*args, "--duration", "1"]
    csv = tmp_path / "track.csv"
    proc = cli("track", *args, "--csv", str(csv), "--json")
    assert proc.returncode == 0, proc.stderr
    metrics, library_csv = _library_run(case, tmp_path)
    assert csv.read_bytes() == library_csv
    data = json.loads(proc.stdout)
    assert {k: data[k] for k in metrics} == json.loads(dumps_json(metrics))
    assert data["diverged"] is False and data["csv"] == str(csv)
