"""``dmeda sweep``: output folder, JSON, one-line errors with "did you mean", the folder rule."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest


def test_sweep_writes_its_folder_and_one_json_object(cli, tmp_path):
    out = tmp_path / "sweep"
    args = ["sweep", "mass=normal(20,2)", "disturbance_x=scale(0.8,1.2)", "--runs", "4", "--duration", "2"]
    proc = cli(*args, "--worst-case", "6", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    data = json.loads(lines[0])
    assert data["summary"]["runs"] == 4 and data["summary"]["worst_case"]["metric"] == "position_error_max"
    for name in (
        "runs.csv",
        "summary.json",
        "histograms.png",
        "scatter.png",
        "index.html",
        ".dmeda-output.json",
    ):
        assert (out / name).is_file(), name
    again = cli(*args, "--out", str(out))
    assert again.returncode == 2 and "--force" in again.stderr
    forced = cli(*args, "--out", str(out), "--force")
    assert forced.returncode == 0, forced.stderr
    assert "4 runs, 0 diverged" in forced.stdout


def test_a_truncated_distribution_is_reported(cli, tmp_path):
    out = tmp_path / "sweep"
    proc = cli("sweep", "mass=truncnormal(20,100)", "--runs", "2", "--duration", "1", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert (
        "mass: truncnormal(20, 100, 1e-09, inf), truncated to [1e-09, inf] (keeps 57.9 % of the normal)"
        in proc.stdout
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["truncated"]["mass"]["low"] == 1e-9 and summary["parameter_bounds"]["mass"] == [1e-9, None]


def test_sweep_bad_input_exits_2_with_one_line(cli, tmp_path):
    cases = [
        (["mass=nromal(20,2)"], "did you mean 'normal'"),
        (["mas=normal(20,2)"], "unknown parameter 'mas'; did you mean 'mass'"),
        (["mass=uniform(3,1)"], "low must be < high"),
        (["mass=normal(20,2)", "--metric", "position_eror_max"], "did you mean 'position_error_max'"),
        (["mass=normal(20,2)", "--runs", "0"], "--runs must be >= 1"),
        (["mass=normal(20,2)", "--dt", "5"], "must be smaller than the duration"),
        (["mass=normal(20,2)", "--executor", "dask"], "needs --scheduler"),
        (["mass=uniform(-30,-10)"], "outside the physical range of mass"),
        (["mass=normal(20,100)"], "use truncnormal(20,100)"),
    ]
    for args, message in cases:
        proc = cli("sweep", *args, "--duration", "1", "--out", str(tmp_path / "x"))
        err = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(err) == 1 and message in err[0], (args, proc.stderr)
        assert not (tmp_path / "x").exists()
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep me")
    proc = cli("sweep", "mass=normal(20,2)", "--runs", "2", "--duration", "1", "--out", str(user), "--force")
    assert proc.returncode == 2 and (user / "notes.txt").read_text() == "keep me"


# --------------------------------------------------------------------------- stopping a sweep
#: A study far longer than the test (minutes when every queued run is waited for).
_LONG = ["mass=normal(20,2)", "--runs", "20000", "--duration", "60"]


def _interruptible():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _sweep_process(tmp_path, *extra):
    """Start a long sweep in its own process group; return it once its study has started."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dmeda_ctrl", "sweep", *_LONG, "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, MPLBACKEND="Agg"),
        start_new_session=True,
        # a suite started in the background (``cmd &``, nohup) ignores SIGINT, and so would the
        # sweep it starts: the default action is restored (Python then raises KeyboardInterrupt)
        preexec_fn=_interruptible,
    )
    deadline = time.monotonic() + 120
    while not any(".dmeda-tmp-" in p.name for p in tmp_path.iterdir()):  # the study's staging folder
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"the sweep did not start: {proc.communicate()}")
        time.sleep(0.05)
    time.sleep(1.0)  # the runs are under way
    return proc, out


def _stop(proc, sig, group):
    start = time.monotonic()
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError("the sweep did not stop within 60 s") from None
    return time.monotonic() - start, out, err


@pytest.mark.parametrize(
    "executor, sig, group",
    [
        ("process", signal.SIGTERM, True),  # the case: SIGTERM to the process group
        ("process", signal.SIGINT, False),
        ("thread", signal.SIGINT, True),  # Ctrl-C in a terminal reaches the whole group
    ],
)
def test_a_sweep_stops_on_a_signal_at_once(tmp_path, executor, sig, group):
    """Ctrl-C or SIGTERM stops a pooled sweep within a second (5 s here, for a loaded
    machine) instead of running every queued run; exit 130/143, one line, nothing written."""
    proc, out = _sweep_process(tmp_path, "--executor", executor, "--workers", "2")
    took, stdout, err = _stop(proc, sig, group)
    code, word = (130, "interrupted") if sig == signal.SIGINT else (143, "terminated")
    assert proc.returncode == code, err
    assert err.strip() == f"dmeda sweep: {word}" and stdout == ""
    assert took < 5.0, f"{took:.1f} s to stop"
    assert list(tmp_path.iterdir()) == [], "a stopped sweep left files"


def test_a_dask_sweep_stops_on_a_signal_and_cancels_its_tasks(tmp_path):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        proc, out = _sweep_process(tmp_path, "--executor", "dask", "--scheduler", cluster.scheduler_address)
        took, stdout, err = _stop(proc, signal.SIGINT, False)
        assert proc.returncode == 130 and err.strip() == "dmeda sweep: interrupted", err
        assert took < 5.0, f"{took:.1f} s to stop"
        assert list(tmp_path.iterdir()) == []
        deadline = time.monotonic() + 10
        while any(client.processing().values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(client.processing().values()), "the cluster still runs the sweep's tasks"


# --------------------------------------------------------------------------- sweep --model
PLANTS = os.path.join(os.path.dirname(__file__), "fixtures", "models", "plants.py")
_CARTPOLE = ["sweep", "--model", "cartpole", "M=uniform(0.8,1.2)", "b_x=scale(0.5,2)", "--dt", "0.01"]


def test_sweep_of_a_model_writes_its_folder(cli, tmp_path):
    out = tmp_path / "cp"
    args = [
        *_CARTPOLE,
        "--setpoint",
        "0.5",
        "--disturbance",
        "F:step:0.2",
        "--runs",
        "4",
        "--duration",
        "1.5",
    ]
    proc = cli(*args, "--worst-case", "4", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    s = data["summary"]
    assert data["metric"] == "iae" and s["runs"] == 4 and s["diverged"] == 0
    assert s["worst_case"]["metric"] == "iae" and set(s["worst_case"]["parameters"]) == {"M", "b_x"}
    assert s["meta"]["model"] == "cartpole" and s["meta"]["disturbance"] == "F:step:0.2"
    for name in ("runs.csv", "summary.json", "histograms.png", "scatter.png", "worst.png", "index.html"):
        assert (out / name).is_file(), name
    assert json.loads((out / "summary.json").read_text())["metrics"] == s["metrics"]
    text = cli(*args, "--out", str(out), "--force", "--metric", "control_effort")
    assert text.returncode == 0 and "4 runs, 0 diverged" in text.stdout and "control_effort" in text.stdout


def test_sweep_of_a_model_file_in_processes_equals_serial(cli, tmp_path):
    """A FILE.py:FUNC loop re-resolved in each worker process: the same runs.csv as serial."""
    args = [
        "sweep",
        "--model",
        f"{PLANTS}:msd",
        "--output",
        "pos",
        "--b0",
        "1",
        "--controller-bandwidth",
        "2",
    ]
    args += ["k=uniform(1,3)", "--set", "c=0.5", "--setpoint", "0.5", "--runs", "4", "--duration", "1"]
    args += ["--dt", "0.01"]
    serial = cli(*args, "--out", str(tmp_path / "s"))
    pooled = cli(*args, "--out", str(tmp_path / "p"), "--executor", "process", "--workers", "2")
    assert serial.returncode == 0 and pooled.returncode == 0, (serial.stderr, pooled.stderr)
    assert (tmp_path / "s" / "runs.csv").read_bytes() == (tmp_path / "p" / "runs.csv").read_bytes()


def test_diverged_model_runs_are_results_listed_with_their_parameters(cli, tmp_path):
    """m around 1e-4 puts the damping pole c/m beyond RK4's region at dt = 0.01 s: every run
    diverges, exit 0 with one stderr line, summary.json lists each run's m and reason."""
    args = [
        "sweep",
        "--model",
        f"{PLANTS}:msd",
        "--output",
        "pos",
        "--b0",
        "1",
        "--controller-bandwidth",
        "2",
    ]
    proc = cli(
        *args,
        "m=uniform(1e-4,2e-4)",
        "--runs",
        "2",
        "--duration",
        "1",
        "--dt",
        "0.01",
        "--out",
        str(tmp_path / "d"),
    )
    assert (
        proc.returncode == 0
        and proc.stderr.strip() == "dmeda sweep: 2 run(s) diverged (listed in summary.json)"
    )
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert s["diverged_share"] == 1.0 and s["metrics"]["iae"] == {
        "mean": None,
        "p50": None,
        "p95": None,
        "max": None,
        "n": 0,
    }
    runs = s["diverged_runs"]
    assert [r["run"] for r in runs] == [0, 1] and all(1e-4 <= r["parameters"]["m"] <= 2e-4 for r in runs)
    assert all("RK4 is unstable" in r["reason"] for r in runs)


def test_sweep_of_a_model_bad_input_exits_2_with_one_line(cli, tmp_path):
    cases = [
        (["b_xx=uniform(1,2)"], "unknown parameter 'b_xx'; did you mean 'b_x'"),
        (["M=uniform(-1,1)"], "outside the physical range of M"),
        (["M=uniform(0.8,1.2)", "--reference", "line"], "--reference is an option of the robot model"),
        (["M=uniform(0.8,1.2)", "--noise", "0.1"], "--noise is an option of the robot model"),
        (["M=uniform(0.8,1.2)", "--threads", "2"], "--threads is an option of the robot model"),
        (["M=uniform(0.8,1.2)", "--disturbance", "G:step:1"], "the loop has no input 'G'"),
        (["M=uniform(0.8,1.2)", "--disturbance", "F:pulse:1"], "unknown kind 'pulse'"),
        (["M=uniform(0.8,1.2)", "--metric", "iea"], "did you mean 'iae'"),
        (["M=uniform(0.8,1.2)", "--set", "MM=2"], "MM"),
    ]
    for extra, message in cases:
        proc = cli("sweep", "--model", "cartpole", *extra, "--duration", "1", "--out", str(tmp_path / "x"))
        err = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(err) == 1 and message in err[0], (extra, proc.stderr)
        assert not (tmp_path / "x").exists()
    robot = cli("sweep", "mass=normal(20,2)", "--disturbance", "F:step:1", "--out", str(tmp_path / "x"))
    assert robot.returncode == 2 and "the robot's are none, constant, square" in robot.stderr
    assert not (tmp_path / "x").exists()


def test_sweep_model_robot_is_the_robot_sweep(cli, tmp_path):
    """``--model robot`` is the default path: summary.json bitwise the same but for the wall
    time (and runs per second) of the study, runs.csv bitwise the same."""
    args = ["sweep", "mass=normal(20,2)", "--runs", "2", "--duration", "1"]
    a = cli(*args, "--out", str(tmp_path / "a"))
    b = cli(*args, "--model", "robot", "--out", str(tmp_path / "b"))
    assert a.returncode == 0 and b.returncode == 0, (a.stderr, b.stderr)

    def untimed(folder):
        text = (tmp_path / folder / "summary.json").read_text()
        return [
            line
            for line in text.splitlines()
            if '"wall_time_s"' not in line and '"runs_per_second"' not in line
        ]

    assert untimed("a") == untimed("b") and len(untimed("a")) > 20
    assert (tmp_path / "a" / "runs.csv").read_bytes() == (tmp_path / "b" / "runs.csv").read_bytes()


# --------------------------------------------------------------------------- sweep --model --period
_MSD = ["--model", f"{PLANTS}:msd", "--output", "pos", "--b0", "1", "--controller-bandwidth", "2"]


def test_a_sampled_sweep_run_is_the_track_period_run_exactly(cli, tmp_path):
    """Every run of ``sweep --period`` is ``track --period`` with the run's parameters: the
    metrics in runs.csv (written with repr) equal the track's JSON bitwise (tolerance 0)."""
    common = [*_MSD, "--set", "c=0.5", "--setpoint", "0.5", "--duration", "1", "--dt", "0.01"]
    sampled = ["--period", "0.02", "--method", "tustin", "--form", "current", "--delay-samples", "1"]
    proc = cli("sweep", "k=uniform(1,3)", *common, *sampled, "--runs", "2", "--out", str(tmp_path / "s"))
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((tmp_path / "s" / "summary.json").read_text())["meta"]
    assert (meta["period"], meta["discretisation"], meta["form"], meta["delay_samples"]) == (
        0.02,
        "tustin",
        "current",
        1,
    )
    lines = (tmp_path / "s" / "runs.csv").read_text().splitlines()
    head = lines[0].split(",")
    metrics = ("iae", "itae", "final_error", "control_effort", "estimation_error_max")
    for line in lines[1:]:
        row = dict(zip(head, line.split(",")))
        track = cli("track", *common, *sampled, "--set", f"k={row['k']}", "--json")
        assert track.returncode == 0, track.stderr
        data = json.loads(track.stdout)
        for name in metrics:
            assert float(row[name]) == data[name], name
    # and the continuous sweep differs (the sampled path was taken)
    cont = cli("sweep", "k=uniform(1,3)", *common, "--runs", "2", "--out", str(tmp_path / "c"))
    assert cont.returncode == 0, cont.stderr
    assert (tmp_path / "c" / "runs.csv").read_text() != (tmp_path / "s" / "runs.csv").read_text()


def test_a_period_the_sampled_loop_diverges_at_is_reported_as_diverged(cli, tmp_path):
    """A forward-Euler ESO at w_o T = 3 (|pole| 2): every run diverges, exit 0 with the
    sweep's one stderr line, summary.json lists each run with the observer's hint."""
    proc = cli(
        "sweep", "k=uniform(1,3)", *_MSD, "--setpoint", "0.5", "--duration", "6", "--dt", "0.01",
        "--period", "0.3", "--method", "euler", "--runs", "2", "--out", str(tmp_path / "d"),
    )  # fmt: skip
    assert proc.returncode == 0
    assert proc.stderr.strip() == "dmeda sweep: 2 run(s) diverged (listed in summary.json)"
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert s["diverged"] == 2 and s["metrics"]["iae"]["n"] == 0
    assert all("the discrete observer is unstable" in r["reason"] for r in s["diverged_runs"])


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--period", "-1"], "argument --period: expected finite number > 0"),
        (["--period", "nan"], "argument --period: expected finite number > 0"),
        (["--period", "0.015"], "--dt 0.01 s must divide --period 0.015 s"),
        (["--period", "0.02", "--delay-samples", "99"], "delay_samples"),
        (["--form", "current"], "--form is an option of the discrete controller: it needs --period T"),
        (["--method", "euler"], "--method euler discretises the controller: it needs --period T"),
    ],
)
def test_sweep_period_bad_values_exit_2_with_one_line(cli, tmp_path, extra, message):
    args = ["sweep", "k=uniform(1,3)", *_MSD, "--duration", "1", "--dt", "0.01", "--runs", "2"]
    proc = cli(*args, *extra, "--out", str(tmp_path / "x"))
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and message in err[0], proc.stderr
    assert not (tmp_path / "x").exists()


def test_the_robots_sampled_sweep_writes_its_folder_and_reports_divergence(cli, tmp_path):
    """The robot's ``sweep --period``: the discrete DME-DA in every run (its metrics are
    ``track --period``'s: tests/test_analysis_robustness.py), the worst runs re-simulated
    sampled; a forward-Euler ESO at T = 0.1 s makes every run diverge, exit 0, listed."""
    args = ["sweep", "mass=uniform(18,22)", "--reference", "line", "--runs", "2"]
    ok = cli(*args, "--duration", "1", "--period", "0.004", "--out", str(tmp_path / "ok"), "--json")
    assert ok.returncode == 0, ok.stderr
    s = json.loads(ok.stdout)["summary"]
    assert s["diverged"] == 0 and s["meta"]["period"] == 0.004 and s["meta"]["discretisation"] == "zoh"
    assert (tmp_path / "ok" / "worst.png").is_file()
    bad = cli(*args, "--duration", "3", "--dt", "0.01", "--period", "0.1", "--method", "euler",
              "--out", str(tmp_path / "d"))  # fmt: skip
    assert bad.returncode == 0
    assert bad.stderr.strip() == "dmeda sweep: 2 run(s) diverged (listed in summary.json)"
    runs = json.loads((tmp_path / "d" / "summary.json").read_text())["diverged_runs"]
    assert len(runs) == 2 and all("the discrete ESO is unstable" in r["reason"] for r in runs)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["kv=uniform(80,120)", "--period", "0.004"], "kv: the discrete controller keeps the design"),
        (
            ["mass=uniform(18,22)", "--period", "0.004", "--noise", "0.1"],
            "--noise is not an option of --period",
        ),
        (
            ["mass=uniform(18,22)", "--period", "0.004", "--delay", "0.01"],
            "--delay is not an option of --period",
        ),
        (["mass=uniform(18,22)", "--period", "0.0045"], "--dt 0.001 s must divide --period 0.0045 s"),
        (
            ["mass=uniform(18,22)", "--period", "0.004", "--controller", "ga-smc"],
            "--controller ga-smc is not",
        ),
        (["mass=uniform(18,22)", "--form", "current"], "--form is an option of the discrete controller"),
    ],
)
def test_the_robots_sampled_sweep_bad_input_exits_2(cli, tmp_path, extra, message):
    proc = cli("sweep", *extra, "--reference", "line", "--duration", "1", "--out", str(tmp_path / "x"))
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and message in err[0], proc.stderr
    assert not (tmp_path / "x").exists()


def test_sweep_checks_the_scenario_as_track_does(cli, tmp_path):
    """The robot's and a loop's --setpoint/--disturbance checks are track's (one shared check)."""
    out = tmp_path / "x"
    cases = [
        (
            ["mass=normal(20,2)", "--disturbance", "sqaure"],
            "unknown disturbance 'sqaure'; did you mean 'square'?",
        ),
        (["mass=normal(20,2)", "--setpoint", "1"], "--setpoint is an option of a --model loop"),
        (["--model", "cartpole", "M=uniform(0.8,1.2)", "--setpoint", "inf"], "--setpoint must be finite"),
        (
            ["--model", "cartpole", "M=uniform(0.8,1.2)", "--disturbance", "F:square:1"],
            "a square needs a period",
        ),
    ]
    for extra, message in cases:
        for command in ("sweep", "track"):
            args = [a for a in extra if "=" not in a] if command == "track" else [*extra, "--out", str(out)]
            proc = cli(command, *args, "--duration", "1")
            err = proc.stderr.strip().splitlines()
            assert proc.returncode == 2 and len(err) == 1 and message in err[0], (command, extra, proc.stderr)
        assert not out.exists()
