"""``dmeda track --model`` (commands/track_model.py): a loop's step response with a set-point and
a disturbance, its CSV and plot, divergence, bad input, --period."""

from __future__ import annotations

import json

import numpy as np
import pytest


def _track_period_args(csv, *extra):
    base = ["track", "--model", "cartpole", "--setpoint", "0.5", "--disturbance", "F:step:0.2"]
    return [*base, "--duration", "3", "--dt", "2e-3", "--csv", str(csv), "--json", *extra]


def test_track_model_cartpole_setpoint_disturbance_csv_plot(cli, tmp_path):
    png, csv = tmp_path / "m.png", tmp_path / "m.csv"
    proc = cli(
        "track",
        "--model",
        "cartpole",
        "--setpoint",
        "0.5",
        "--disturbance",
        "F:step:0.2",
        "--duration",
        "6",
        "--dt",
        "2e-3",
        "--csv",
        str(csv),
        "--plot",
        str(png),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["diverged"] is False and data["model"] == "cartpole" and data["setpoint"] == 0.5
    assert data["disturbance"] == "F:step:0.2" and data["control_input"] == "F"
    for key in ("rise_time_s", "settling_time_s", "overshoot_percent", "iae", "itae", "control_effort"):
        assert isinstance(data[key], float) and data[key] >= 0.0
    # the step on F enters the plant: the ESO's error starts at b·d = 0.2 / M
    assert data["estimation_error_max"] == pytest.approx(0.2, rel=1e-6)
    assert abs(data["final_error"]) < 0.02 and set(data["final_state"]) >= {"x", "theta", "eso_z3"}
    table = np.genfromtxt(csv, delimiter=",", names=True)
    assert table.dtype.names[:3] == ("time", "x", "theta") and "F_disturbance" in table.dtype.names
    assert table.size == 3001 and table["time"][-1] == pytest.approx(6.0)
    assert table["x"][-1] == pytest.approx(data["final_state"]["x"], abs=1e-9)
    assert np.all(table["F_disturbance"] == 0.2) and png.stat().st_size > 10_000


def test_track_model_diverged_exits_1_without_files(cli, tmp_path):
    png, csv = tmp_path / "m.png", tmp_path / "m.csv"
    proc = cli(
        "track",
        "--model",
        "cartpole",
        "--setpoint",
        "1",
        "--dt",
        "0.5",
        "--plot",
        str(png),
        "--csv",
        str(csv),
        "--json",
    )
    assert proc.returncode == 1
    data = json.loads(proc.stdout)
    assert data["diverged"] is True and "RK4 is unstable" in data["reason"] and data["diverged_at_s"] == 0.0
    err = proc.stderr.strip().splitlines()
    assert (
        len(err) == 1
        and err[0].startswith("dmeda track: error: diverged at t = 0 s")
        and "try --dt" in err[0]
    )
    assert not png.exists() and not csv.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--model", "cartpole", "--disturbance", "Fx:step:1"], "no input 'Fx'; did you mean 'F'?"),
        (["--model", "cartpole", "--disturbance", "F:ramp:1"], "unknown kind 'ramp'"),
        (["--model", "cartpole", "--disturbance", "F:square:1"], "a square needs a period"),
        (["--model", "cartpole", "--disturbance", "F:sine:1:-1"], "period must be > 0"),
        (
            ["--model", "cartpole", "--reference", "line"],
            "--reference is an option of the robot model (--model robot), not of cartpole",
        ),
        (["--model", "cartpole", "--no-eso"], "--no-eso is an option of the robot model"),
        (["--model", "cartpole", "--eso-bandwidth", "5"], "--eso-bandwidth is an option of the robot model"),
        (["--model", "cartpole", "--method", "cvodes"], "--method cvodes is an option of the robot model"),
        (["--model", "cartpole", "--setpoint", "nan"], "--setpoint must be finite"),
        (["--setpoint", "1"], "--setpoint is an option of a --model loop"),
        (["--disturbance", "F:step:1"], "is for a --model loop; the robot's are none, constant, square"),
        (["--disturbance", "sqaure"], "unknown disturbance 'sqaure'; did you mean 'square'?"),
    ],
)
def test_track_model_bad_input_exits_2_one_line_nothing_written(cli, tmp_path, args, message):
    csv = tmp_path / "m.csv"
    proc = cli("track", "--duration", "1", *args, "--csv", str(csv))
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and message in err[0], proc.stderr
    assert proc.stdout == "" and not csv.exists()


def test_track_model_period_converges_to_the_continuous_run_and_csv_equals_the_library(cli, tmp_path):
    from dmeda_ctrl.models.entry import resolve_model
    from dmeda_ctrl.models.loop_run import InputDisturbance
    from dmeda_ctrl.models.sampled_loop import simulate_sampled_loop

    cont, samp = tmp_path / "c.csv", tmp_path / "s.csv"
    proc_c = cli(*_track_period_args(cont))
    png = tmp_path / "s.png"
    proc_s = cli(*_track_period_args(samp, "--period", "0.004", "--method", "tustin", "--plot", str(png)))
    assert proc_c.returncode == 0 and proc_s.returncode == 0, proc_s.stderr
    dc, ds = json.loads(proc_c.stdout), json.loads(proc_s.stdout)
    assert ds["period"] == 0.004 and ds["discretisation"] == "tustin" and ds["form"] == "predictive"
    assert ds["delay_samples"] == 0 and ds["diverged"] is False and 0 < ds["observer_poles_max"] < 1
    assert png.stat().st_size > 10_000
    assert set(dc) - {"plot", "csv"} <= set(ds)  # the same report, plus the sampling's keys
    tc = np.genfromtxt(cont, delimiter=",", names=True)
    ts = np.genfromtxt(samp, delimiter=",", names=True)
    assert tc.size == ts.size == 1501 and np.array_equal(tc["time"], ts["time"])
    # first order in T: max |x_sampled − x_continuous| measured 0.18·T (zoh and tustin alike)
    assert np.max(np.abs(ts["x"] - tc["x"])) <= 0.5 * 0.004
    assert ds["iae"] == pytest.approx(dc["iae"], abs=1.0 * 0.004)
    lib = simulate_sampled_loop(
        resolve_model("cartpole"),
        3.0,
        2e-3,
        0.004,
        method="tustin",
        setpoint=0.5,
        disturbance=InputDisturbance.parse("F:step:0.2"),
    )
    assert ts.dtype.names == ("time", *lib.columns_names)
    for name, column in lib.columns().items():
        np.testing.assert_allclose(ts[name], column, rtol=1e-11, atol=1e-300)  # %.12g in the CSV


def test_track_model_period_unstable_euler_observer_exits_1_without_files(cli, tmp_path):
    csv, png = tmp_path / "s.csv", tmp_path / "s.png"
    # the cart-pole's ω_o = 8 rad/s: forward Euler's poles 1 − ω_o T = −1.4 at T = 0.3 s
    proc = cli(*_track_period_args(csv, "--period", "0.3", "--method", "euler", "--plot", str(png)))
    assert proc.returncode == 1
    data = json.loads(proc.stdout)
    assert data["diverged"] is True and data["period"] == 0.3 and data["discretisation"] == "euler"
    err = proc.stderr.strip().splitlines()
    assert (
        len(err) == 1
        and "the discrete observer is unstable (a pole on or outside the unit circle, largest |pole| 1.4,"
        in err[0]
    )
    assert not csv.exists() and not png.exists()
