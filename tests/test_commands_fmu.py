"""``dmeda fmu`` CLI and the demo stage."""

from __future__ import annotations

import json

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest


def test_export_validate_simulate_roundtrip(cli, tmp_path):
    out = tmp_path / "cl.fmu"
    proc = cli(
        "fmu",
        "export",
        "--kind",
        "closed-loop",
        "--fmi",
        "2",
        "--reference",
        "line",
        "--out",
        str(out),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["interface"] == "CoSimulation" and info["problems"] == [] and out.is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["cl.fmu"]  # atomic: no temp files left
    proc = cli("fmu", "validate", str(out), "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["valid"] is True
    csv = tmp_path / "res.csv"
    proc = cli("fmu", "simulate", str(out), "--duration", "2", "--step", "0.001", "--csv", str(csv), "--json")
    assert proc.returncode == 0, proc.stderr
    sim = json.loads(proc.stdout)
    assert sim["t_end"] == pytest.approx(2.0) and sim["final"]["x"] == pytest.approx(1.0, abs=1e-3)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape[0] == sim["samples"]


def test_cosim_timeout_stops_the_run_with_exit_1_and_writes_nothing(cli, tmp_path):
    csv = tmp_path / "run.csv"
    proc = cli(
        "fmu", "cosim", str(cache.plant_fmu(3)), "--duration", "5", "--timeout", "1e-6", "--csv", str(csv)
    )
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert (
        len(lines) == 1
        and "exceeded its wall-time limit of 1e-06 s" in lines[0]
        and "(--timeout)" in lines[0]
    )
    assert not csv.exists() and proc.stdout == ""


def test_cosim_tolerance_reaches_cvode(cli):
    """--tolerance was dropped in plant mode (0.5 and 1e-12 gave the same numbers): a loose
    tolerance now moves the result, a tight one agrees with RK4 at h = 1 ms (to 1e-3
    relative; they differ by about 1e-5 relative)."""
    plant = str(cache.plant_fmu(3))

    def error_max(*extra):
        proc = cli("fmu", "cosim", plant, "--duration", "1", *extra, "--json")
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)["position_error_max"]

    rk4 = error_max()
    tight = error_max("--solver", "cvode", "--tolerance", "1e-10")
    loose = error_max("--solver", "cvode", "--tolerance", "0.5")
    assert tight == pytest.approx(rk4, rel=1e-3)
    assert abs(loose - tight) > 1e-3 * tight


def test_cosim_with_name_mapping(cli):
    args = [a for k, v in cache.PYTHONFMU_MAPPING.items() for a in ("--map", f"{k}={v}")]
    proc = cli("fmu", "cosim", str(cache.pythonfmu_plant()), "--duration", "0.5", *args, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["meta"]["interface"] == "CS"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["fmu", "validate", "missing.fmu"], "FMU file not found"),
        (["fmu", "export", "--kind", "plant", "--out", "x.zip"], "must end in .fmu"),
        (
            ["fmu", "export", "--kind", "closed-loop", "--reference", "spiral", "--out", "x.fmu"],
            "unknown reference",
        ),
        (["fmu", "cosim", "PLANT", "--map", "thetta=theta"], "did you mean 'theta'"),
        (["fmu", "cosim", "PLANT", "--map", "novalue"], "--map must be NAME=VALUE"),
        (["fmu", "simulate", "PLANT", "--set", "speed=1"], "no variable named 'speed'"),
        (["fmu", "simulate", "PLANT", "--step", "-1"], "step must be a positive"),
        (["fmu", "export", "--kind", "gizmo", "--out", "x.fmu"], "invalid choice"),
        # validate and simulate read no configuration, so they do not offer --config
        (["fmu", "validate", "PLANT", "--config", "c.toml"], "unrecognized arguments: --config"),
        (["fmu", "simulate", "PLANT", "--config", "c.toml"], "unrecognized arguments: --config"),
        # plant-mode co-simulation options are applied, or refused when the run would ignore them
        (
            ["fmu", "cosim", "PLANT", "--me-step", "0"],
            "argument --me-step: expected finite number > 0, got '0'",
        ),
        (["fmu", "cosim", "PLANT", "--tolerance", "0"], "argument --tolerance: expected finite number > 0"),
        (["fmu", "cosim", "PLANT", "--timeout", "-1"], "argument --timeout: expected finite number >= 0"),
        (
            ["fmu", "simulate", "PLANT", "--tolerance", "0"],
            "argument --tolerance: expected finite number > 0",
        ),
        (["fmu", "cosim", "PLANT", "--tolerance", "1e-3"], "relative tolerance: it goes with --solver cvode"),
        (
            ["fmu", "cosim", "PLANT", "--me-step", "0.01"],
            "--me-step 0.01 s must not exceed the communication",
        ),
        (
            ["fmu", "cosim", "PLANT", "--solver", "cvode", "--coupling", "stage"],
            "--solver applies to --coupling zoh",
        ),
        (
            ["fmu", "cosim", "PLANT_CS", "--solver", "cvode", "--tolerance", "1e-8"],
            "--solver, --tolerance apply to a Model Exchange plant; ",
        ),
    ],
)
def test_bad_input_is_one_line_exit_2(cli, tmp_path, argv, message):
    argv = [str(cache.plant_fmu(3)) if a == "PLANT" else a for a in argv]
    argv = [str(cache.plant_fmu(2)) if a == "PLANT_CS" else a for a in argv]
    argv = [str(tmp_path / a) if a.endswith((".fmu", ".zip")) and "/" not in a else a for a in argv]
    proc = cli(*argv)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert proc.stdout == ""


def test_export_help_describes_the_action_and_out(cli):
    proc = cli("fmu", "export", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "Export the robot's plant, its closed loop" in text
    assert "--out FILE.fmu the FMU file to write" in text


def test_validate_reports_problems_with_exit_1(cli, tmp_path):
    import zipfile

    bad = tmp_path / "units.fmu"
    with zipfile.ZipFile(cache.plant_fmu(2)) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                # an undeclared unit (the exported FMU declares every unit it uses)
                assert data.count(b'<Real unit="kg" ') == 1, "the rewrite must hit the mass"
                data = data.replace(b'<Real unit="kg" ', b'<Real unit="lb" ')
            zout.writestr(info.filename, data)
    proc = cli("fmu", "validate", str(bad), "--json")
    assert proc.returncode == 1
    info = json.loads(proc.stdout)
    assert not info["valid"] and any('"lb"' in p for p in info["problems"])


def test_demo_stage_quick(tmp_path):
    from dmeda_ctrl.config import default_config
    from dmeda_ctrl.demo import DemoContext
    from dmeda_ctrl.demo.fmu import fmu_stage

    ctx = DemoContext(out=tmp_path, config=default_config(), seed=0, rng=np.random.default_rng(0), quick=True)
    res = fmu_stage(ctx)
    for name in res["files"]:
        assert (tmp_path / name).is_file()
    assert all(p == [] for p in res["validation_problems"].values())
    assert res["plant_fmpy_cvode_vs_casadi_cvodes_max_relative_difference"] < 1e-6
    assert res["closed_loop_cs_vs_native_rk4_max_state_difference"] < 1e-9
    assert res["cosim_master_vs_native_max_position_difference_m"] < 1e-4
    summary = json.loads((tmp_path / "fmu" / "fmu_summary.json").read_text())
    assert summary["reference"] == "circle"


def _md_rewrite(src, dst, old: bytes, new: bytes):
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                assert old in data
                data = data.replace(old, new)
            zout.writestr(info.filename, data)
    return dst


def test_simulate_csv_is_checked_before_the_run(cli, tmp_path):
    """--csv naming a folder: exit 2 naming --csv before simulating (the run would time out, exit 1)."""
    folder = tmp_path / "taken.csv"
    folder.mkdir()
    fmu = cache.reference_fmu("StateSpace", 3)
    proc = cli("fmu", "simulate", str(fmu), "--duration", "1", "--timeout", "1e-6", "--csv", str(folder))
    assert proc.returncode == 2 and "--csv" in proc.stderr and "is a folder" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and list(folder.iterdir()) == []


def test_simulate_arrays_to_csv_and_json(cli, tmp_path):
    fmu = cache.reference_fmu("StateSpace", 3)
    csv = tmp_path / "ss.csv"
    proc = cli("fmu", "simulate", str(fmu), "--duration", "1", "--step", "0.1", "--csv", str(csv), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["columns"] == ["time", "y[1]", "y[2]", "y[3]"] and len(out["final"]["y"]) == 3
    header = csv.read_text().splitlines()[0]
    assert header == "time,y[1],y[2],y[3]"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (11, 4) and np.allclose(data[-1, 1:], out["final"]["y"])


@pytest.mark.parametrize(
    "name, argv, code, message",
    [
        ("Feedthrough", ["--set", "Int8_input=1000"], 2, "1000 is outside the Int8 range [-128, 127]"),
        ("Feedthrough", ["--set", "Boolean_input=2"], 2, "expected a Boolean"),
        ("Feedthrough", ["--set", "Float64_continuous_output=1"], 2, "cannot be set"),
        ("BouncingBall", ["--solver", "Euler"], 2, "--solver applies to Model Exchange only"),
        ("BouncingBall", ["--set", "e=3"], 2, "above the declared maximum 1"),
        ("Roberts", ["--timeout", "1"], 1, "exceeded the wall-time limit of 1 s"),
        (
            "Dahlquist",
            ["--interface", "cs", "--set", "k=-1e300", "--duration", "1"],
            1,
            "diverged at t = 0.2 s",
        ),
        ("Clocks", [], 2, "Scheduled Execution is not supported"),
        ("Dahlquist", ["--duration", "1e9", "--step", "1e-3"], 2, "DMEDA_MAX_SAMPLES"),
    ],
)
def test_simulate_any_fmu_errors(cli, tmp_path, name, argv, code, message):
    csv = tmp_path / "out.csv"
    proc = cli("fmu", "simulate", str(cache.reference_fmu(name, 3)), *argv, "--csv", str(csv))
    assert proc.returncode == code, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert not csv.exists() and proc.stdout == ""


def test_simulate_interface_and_tolerance(cli):
    fmu = str(cache.reference_fmu("VanDerPol", 3))
    me = cli("fmu", "simulate", fmu, "--interface", "me", "--tolerance", "1e-10", "--duration", "2", "--json")
    cs = cli("fmu", "simulate", fmu, "--interface", "CS", "--duration", "2", "--step", "1e-3", "--json")
    assert me.returncode == 0 and cs.returncode == 0, me.stderr + cs.stderr
    a, b = json.loads(me.stdout)["final"], json.loads(cs.stdout)["final"]
    assert a["x0"] == pytest.approx(b["x0"], abs=2e-2)  # CS: the FMU's own fixed-step forward Euler


def test_simulate_refuses_values_beyond_a_declared_max(cli, tmp_path):
    """A declared max (injected into the plant's modelDescription) is range-checked too."""
    bad = _md_rewrite(
        cache.plant_fmu(2),
        tmp_path / "plant.fmu",
        b'<Real unit="kg" min="1e-09" start="20.0"/>',
        b'<Real unit="kg" min="1e-09" max="50.0" start="20.0"/>',
    )
    proc = cli("fmu", "simulate", str(bad), "--set", "mass=60", "--duration", "0.1")
    assert (
        proc.returncode == 2 and "start value of 'mass': 60 is above the declared maximum 50" in proc.stderr
    )


@pytest.mark.parametrize("fmi", [2, 3])
def test_exported_plant_declares_physical_bounds(cli, fmi):
    """Strictly positive parameters declare a tiny positive min, friction levels min = 0."""
    from dmeda_ctrl.fmu.adapter import describe_variables
    from dmeda_ctrl.fmu.reader import open_fmu

    with open_fmu(cache.plant_fmu(fmi)) as h:
        variables = describe_variables(h.model_description)
    assert 0.0 < variables["mass"].min <= 1e-9 and variables["friction_x"].min == 0.0
    assert variables["disturbance_x"].min is None and variables["com_offset"].min is None
    proc = cli("fmu", "simulate", str(cache.plant_fmu(fmi)), "--set", "mass=-20")
    assert proc.returncode == 2 and "start value of 'mass': -20 is below the declared minimum" in proc.stderr


def test_cosim_diverged_run_exits_1_without_output(cli, tmp_path):
    csv = tmp_path / "c.csv"
    proc = cli("fmu", "cosim", str(cache.plant_fmu(2)), "--duration", "2", "--step", "0.5", "--csv", str(csv))
    assert proc.returncode == 1 and "diverged at t =" in proc.stderr and not csv.exists()


def test_validate_reports_crc_damage_as_bad_fmu(cli, tmp_path):
    import zipfile

    src = cache.plant_fmu(2)
    dst = tmp_path / "crc.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info.filename))
    raw = bytearray(dst.read_bytes())
    pos = raw.find(b"\x7fELF")
    raw[pos + 1000] ^= 0x01  # the stored binary: reads fine, CRC differs
    dst.write_bytes(bytes(raw))
    proc = cli("fmu", "validate", str(dst))
    assert proc.returncode == 2 and "corrupt FMU archive (CRC mismatch in member 'binaries/" in proc.stderr


def _plants():
    from conftest import FIXTURES

    return FIXTURES / "models" / "plants.py"


MSD_ADRC = ("--output", "pos", "--b0", "1", "--controller-bandwidth", "2", "--observer-bandwidth", "10")


def test_export_model_controller_runs_against_the_toolbox_loop(cli, tmp_path):
    """The ADRC controller alone (inputs pos, pos_ref; output F) of a user's mass-spring-damper.

    FMPy feeds it the output of the toolbox's closed-loop run (simulate_loop, RK4 1 ms) and
    its command must equal the loop's to 1e-2 N (peak 4 N). The difference comes from FMPy
    holding an input constant between communication points (Model Exchange: CVode between
    them); measured 2.2e-2 / 1.0e-2 / 5.6e-3 N at intervals of 2 / 1 / 0.5 ms (0.5 ms here).
    """
    import fmpy
    from fmpy.validation import validate_fmu

    from dmeda_ctrl.models.entry import resolve_model
    from dmeda_ctrl.models.loop_run import simulate_loop
    from dmeda_ctrl.models.user_model import ControllerSpec

    out = tmp_path / "ctrl.fmu"
    model = f"{_plants()}:msd"
    proc = cli(
        "fmu", "export", "--model", model, *MSD_ADRC, "--kind", "controller", "--out", str(out), "--json"
    )
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["kind"] == "controller" and info["problems"] == [] and validate_fmu(str(out)) == []
    assert info["variables"] == ["eso_z1", "eso_z2", "eso_z3", "pos", "pos_ref", "F"]
    spec = ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0, observer_bandwidth=10.0)
    ours = simulate_loop(resolve_model(model, controller=spec), 2.0, 1e-3, setpoint=1.0)
    signal = np.zeros(ours.t.size, dtype=[("time", float), ("pos", float), ("pos_ref", float)])
    signal["time"], signal["pos"], signal["pos_ref"] = ours.t, ours.states[:, 0], 1.0
    res = fmpy.simulate_fmu(
        str(out), stop_time=2.0, output_interval=5e-4, input=signal, relative_tolerance=1e-8
    )
    assert np.abs(ours.command).max() == pytest.approx(4.0)  # k1 r / b0 = w_c² at t = 0
    diff = np.abs(res["F"] - np.interp(res["time"], ours.t, ours.command)).max()
    assert diff < 1e-2, diff


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["--model", "cartpole", "--kind", "closed-loop", "--reference", "line"],
            "--reference is an option of the robot",
        ),
        (
            ["--model", "cartpole", "--kind", "plant", "--b0", "2"],
            "--kind plant exports the model without a controller",
        ),
        (["--model", "{plants}:msd", "--kind", "closed-loop"], "close it with ADRC by giving --output, --b0"),
        (
            ["--model", "{plants}:p_controlled_msd", "--kind", "controller"],
            "the controller alone exists for an ADRC loop",
        ),
        (
            ["--model", "{plants}:p_controlled_msd", "--kind", "plant"],
            "not an ADRC loop: it has no separate plant",
        ),
        (
            ["--model", "cartpole", "--kind", "model"],
            "--kind model exports what --model FILE.py:FUNC returns, as it is; the built-in 'cartpole' is "
            "exported with --kind plant, closed-loop or controller",
        ),
        (["--model", "{plants}:msd", "--set", "k=3"], "--kind model exports what FUNC returns as it is"),
        (["--model", "cartpole", "--kind", "plant", "--set", "M=x"], "--set M=x: not a number"),
        (["--model", "cartpole", "--set", "M=-1"], "M"),
        (["--model", "cartpole", "--kind", "controller", "--output", "thetaa"], "did you mean 'theta'"),
        (
            ["--model", "cartpole", "--kind", "plant", "--period", "0.01"],
            "--period applies to --kind controller (the discrete controller), not plant",
        ),
        (
            ["--model", "cartpole", "--kind", "closed-loop", "--period", "0.01"],
            "--period applies to --kind controller (the discrete controller), not closed-loop",
        ),
        (["--kind", "plant", "--period", "0.01"], "--period applies to --kind controller"),
        (["--kind", "controller", "--period", "0.01", "--interface", "me"], "drop --interface me"),
        (
            ["--kind", "controller", "--period", "0.06", "--method", "euler"],
            "the euler observer is unstable at --period 0.06 (pole modulus 1.4)",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--period", "0.3", "--method", "euler"],
            "the euler observer is unstable at --period 0.3",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--period", "0.01", "--interface", "me"],
            "--period exports a Co-Simulation FMU (its communication step is T): drop --interface me",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--period", "0.01", "--fixed-step", "1e-3"],
            "--fixed-step does not apply with --period",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--period", "0"],
            "argument --period: expected finite number > 0",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--period", "nan"],
            "argument --period: expected finite number > 0",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--form", "current"],
            "--form is an option of the discrete controller: it needs --period T",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--method", "tustin"],
            "--method tustin discretises the controller: it needs --period T",
        ),
        (
            ["--model", "cartpole", "--kind", "controller", "--period", "0.01", "--method", "rk4"],
            "invalid choice",
        ),
        (
            ["--model", "{plants}:p_controlled_msd", "--kind", "controller", "--period", "0.01"],
            "--period discretises an ADRC loop's controller; this loop is not one",
        ),
    ],
)
def test_export_model_kind_bad_input_one_line_exit_2(cli, tmp_path, argv, message):
    out = tmp_path / "x.fmu"
    argv = [a.format(plants=_plants()) for a in argv]
    proc = cli("fmu", "export", *argv, "--out", str(out))
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and message in err[0], proc.stderr
    assert not out.exists() and proc.stdout == ""


def test_export_discrete_controller_cosimulated_with_the_plant_fmu_equals_track_period(cli, tmp_path):
    """``fmu export --model cartpole --kind controller --period 0.01`` (Tustin, current form, one
    sample of delay) and the plant FMU (``--kind plant --fmi 2``: CS, internal RK4 at 1 ms),
    connected x -> controller, controller F -> plant in a System at the communication step T,
    from rest to a 0.5 m set-point: the plant states, the controller states and the command at
    the 301 communication points equal simulate_sampled_loop (what ``track --model cartpole
    --period 0.01 --dt 1e-3`` runs: the same RK4 steps, the same discrete step) to 1e-9 of
    their peak (measured: bitwise equal)."""
    from dmeda_ctrl.fmu.blocks import FMUBlock
    from dmeda_ctrl.fmu.system import System
    from dmeda_ctrl.models.entry import resolve_model
    from dmeda_ctrl.models.sampled_loop import simulate_sampled_loop

    T, options = 0.01, ("--method", "tustin", "--form", "current", "--delay-samples", "1")
    ctrl, plant = tmp_path / "ctrl.fmu", tmp_path / "plant.fmu"
    proc = cli(
        "fmu", "export", "--model", "cartpole", "--kind", "controller", "--period", str(T), *options,
        "--fmi", "2", "--out", str(ctrl), "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["interface"] == "CoSimulation" and info["fixed_step"] == T and info["problems"] == []
    assert info["variables"] == ["eso_z1", "eso_z2", "eso_z3", "u_hist0", "x", "x_ref", "F"]
    proc = cli("fmu", "export", "--model", "cartpole", "--kind", "plant", "--fmi", "2", "--out", str(plant))
    assert proc.returncode == 0, proc.stderr
    blocks = [FMUBlock("plant", plant), FMUBlock("ctrl", ctrl)]
    with System(blocks, [("plant.x", "ctrl.x"), ("ctrl.F", "plant.F")], start={"ctrl.x_ref": 0.5}) as s:
        res = s.run(3.0, T)
    sim = simulate_sampled_loop(
        resolve_model("cartpole"),
        3.0,
        1e-3,
        T,
        method="tustin",
        form="current",
        delay_samples=1,
        setpoint=0.5,
    )
    at = np.arange(0, sim.t.size, 10)  # the samples: T = 10 dt
    assert res.complete and res.time.size == 301 and np.abs(res.time - sim.t[at]).max() <= 1e-12
    names = ["plant.x", "plant.theta", "plant.dx", "plant.dtheta", "ctrl.eso_z1", "ctrl.eso_z2"]
    names += ["ctrl.eso_z3", "ctrl.u_hist0"]
    for j, name in enumerate(names):
        want = sim.states[at, j]
        assert np.abs(res.outputs[name] - want).max() <= 1e-9 * max(1.0, np.abs(want).max()), name
    assert np.abs(res.outputs["ctrl.F"] - sim.command[at]).max() <= 1e-9 * np.abs(sim.command).max()
    assert abs(res.outputs["plant.x"][-1] - 0.5) < 0.05  # tracking: not a trivial run


def test_export_robot_discrete_controller_cosimulated_with_the_plant_fmu_equals_track_period(cli, tmp_path):
    """``fmu export --kind controller --period 0.01`` (the robot's discrete DME-DA, zoh, the
    circle) and the robot plant FMU (``--kind plant --fmi 2 --fixed-step 2.5e-3``: CS, RK4 at
    T/4), connected pose and velocities -> controller, torques -> plant, the circle reference
    from a signal block, in a System at the communication step T for 1.5 s: the plant states,
    the ESO and the torques at the 151 communication points equal simulate_sampled_robot (what
    ``track --period 0.01 --dt 2.5e-3`` runs) to 1e-9 of their peak."""
    from dmeda_ctrl.fmu.blocks import FMUBlock
    from dmeda_ctrl.fmu.native import SignalBlock
    from dmeda_ctrl.fmu.system import System
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da
    from dmeda_ctrl.models.plant import PLANT_STATES
    from dmeda_ctrl.models.sampled_robot import simulate_sampled_robot
    from dmeda_ctrl.models.tracking_loop import closed_loop
    from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

    T = 0.01
    ctrl, plant = tmp_path / "ctrl.fmu", tmp_path / "plant.fmu"
    proc = cli(
        "fmu",
        "export",
        "--kind",
        "controller",
        "--period",
        str(T),
        "--fmi",
        "2",
        "--out",
        str(ctrl),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["interface"] == "CoSimulation" and info["fixed_step"] == T and info["problems"] == []
    assert info["variables"][:4] == ["z1_v", "z1_omega", "z2_v", "z2_omega"]
    proc = cli(
        "fmu", "export", "--kind", "plant", "--fmi", "2", "--fixed-step", str(T / 4), "--out", str(plant)
    )
    assert proc.returncode == 0, proc.stderr
    loop = closed_loop(reference="circle")
    x0 = loop.x0()
    refs = list(REFERENCE_LAYOUT.names)
    signal = SignalBlock("ref", refs, lambda t: np.array([loop.reference.evaluate(ti) for ti in t]))
    links = [(f"plant.{n}", f"ctrl.{n}") for n in PLANT_STATES.names]
    links += [(f"ref.{n}", f"ctrl.{n}") for n in refs] + [
        (f"ctrl.{n}", f"plant.{n}") for n in ("tau_r", "tau_l")
    ]
    start = {f"plant.{n}": float(v) for n, v in zip(PLANT_STATES.names, x0[:5])}
    blocks = [FMUBlock("plant", plant), FMUBlock("ctrl", ctrl), signal]
    with System(blocks, links, start=start) as s:
        res = s.run(1.5, T)
    sim = simulate_sampled_robot(loop, discretise_dme_da(T), 1.5, substeps=4, x0=x0)
    assert res.complete and res.time.size == 151 and np.abs(res.time - sim.t).max() <= 1e-12
    for j, name in enumerate(PLANT_STATES.names):
        want = sim.plant_states[:, j]
        assert np.abs(res.outputs[f"plant.{name}"] - want).max() <= 1e-9 * max(1.0, np.abs(want).max()), name
    for j, name in enumerate(("z1_v", "z1_omega", "z2_v", "z2_omega")):
        want = sim.controller_states[:, j]
        assert np.abs(res.outputs[f"ctrl.{name}"] - want).max() <= 1e-9 * max(1.0, np.abs(want).max()), name
    for j, name in enumerate(("tau_r", "tau_l")):
        got, want = res.outputs[f"ctrl.{name}"][:-1], sim.u[:, j]
        assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max(), name
    assert np.hypot(*(sim.plant_states[-1, :2] - sim.plant_states[0, :2])) > 0.5  # it drives


def test_cosim_plant_compare_uses_the_points_both_runs_have(cli):
    """The co-simulation ends at 0.01 s (shortened last step), the native RK4 run at 0.012 s:
    the difference is taken over 0, 3, 6, 9 ms only — the value of the 9 ms run."""
    out = {}
    for duration in ("0.01", "0.009"):
        proc = cli(
            "fmu",
            "cosim",
            str(cache.plant_fmu(2)),
            "--duration",
            duration,
            "--step",
            "0.003",
            "--compare",
            "--json",
        )
        assert proc.returncode == 0, proc.stderr
        out[duration] = json.loads(proc.stdout)["native_max_position_difference"]
    assert 0 < out["0.01"] == out["0.009"] < 1e-5
