"""dmeda_ctrl.commands.fmu_system (``dmeda fmu cosim --system``): TOML, SSD and SSP systems
(start values in bindings, the default experiment), the exact stop time, the options refused
there, ``--record``, the result file (.csv/.npz/.mat), ``--plot`` and ``--out``, SSP export,
algebraic loops and ``--threads``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from test_fmu_system import _fixed_step_fmu


def _robot_system(tmp_path, duration: float = 0.2) -> str:
    """The plant FMU (FMI 2 CS) and the DME-DA controller as a native block, *duration* at 1 ms."""
    (tmp_path / "robot.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    lines = [
        "[fmus]",
        'plant = "robot.fmu"',
        "[blocks]",
        'ctrl = { kind = "dmeda-controller", reference = "line" }',
    ]
    for n in ("x", "y", "theta", "v", "omega"):
        lines += ["[[connections]]", f'from = "plant.{n}"', f'to = "ctrl.{n}"']
    for n in ("tau_r", "tau_l"):
        lines += ["[[connections]]", f'from = "ctrl.{n}"', f'to = "plant.{n}"']
    lines += ["[simulation]", "step = 1e-3", f"duration = {duration}"]
    toml = tmp_path / "sys.toml"
    toml.write_text("\n".join(lines) + "\n")
    return str(toml)


def test_csv_mat_plot_and_summary_folder_hold_the_same_numbers(cli, tmp_path):
    """The CSV reads back bit for bit what the .mat holds; the plot and the folder are written."""
    from scipy.io import loadmat

    toml = _robot_system(tmp_path)
    csv, mat, svg, out = tmp_path / "r.csv", tmp_path / "r.mat", tmp_path / "p.svg", tmp_path / "run"
    proc = cli(
        "fmu", "cosim", "--system", toml, "--csv", str(csv), "--plot", str(svg), "--out", str(out), "--json"
    )
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout)
    assert payload["plot"] == str(svg) and payload["out"] == str(out) and payload["samples"] == 201
    proc = cli("fmu", "cosim", "--system", toml, "--csv", str(mat))
    assert proc.returncode == 0, proc.stderr
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    assert header == [
        "time",
        "plant.x",
        "plant.y",
        "plant.theta",
        "plant.v",
        "plant.omega",
        "ctrl.tau_r",
        "ctrl.tau_l",
    ]
    m = loadmat(mat)
    assert [str(c[0]) for c in m["column_names"].ravel()] == header
    table = [line.split(",") for line in lines[1:]]
    for j, name in enumerate(header):
        back = np.array([float(r[j]) for r in table])
        assert back.tobytes() == m[name.replace(".", "_")].ravel().tobytes(), name  # the same run twice
    assert np.ptp(m["ctrl_tau_r"]) > 0 and svg.read_bytes().startswith(b"<?xml")
    assert sorted(p.name for p in out.iterdir()) == [
        ".dmeda-output.json", "index.html", "result.csv", "signals.png", "summary.json",
    ]  # fmt: skip
    assert (out / "result.csv").read_text() == csv.read_text()
    units = json.loads((out / "summary.json").read_text())["units"]
    assert units["plant.x"] == "m" and units["ctrl.tau_r"] == "N.m"  # the controller's: its FMU target's
    proc = cli("fmu", "cosim", "--system", toml, "--out", str(out))
    assert proc.returncode == 2 and "pass --force" in proc.stderr  # before running: nothing changed
    assert (out / "result.csv").read_text() == csv.read_text()


def test_unknown_formats_and_misplaced_options_exit_2_before_running(cli, tmp_path):
    toml = _robot_system(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv, message in [
        (
            ["--system", toml, "--csv", str(tmp_path / "r.txt")],
            "unknown result format '.txt'; the suffix chooses it: .csv, .npz, .mat",
        ),
        (
            ["--system", toml, "--plot", str(tmp_path / "p.pdf")],
            "unknown figure format '.pdf'; the suffix chooses it: .png, .svg",
        ),
        ([str(tmp_path / "robot.fmu"), "--plot", str(tmp_path / "p.png")], "--plot applies to --system"),
        ([str(tmp_path / "robot.fmu"), "--export-ssp-flat"], "--export-ssp-flat applies to --system"),
        (
            ["--system", toml, "--out", str(tmp_path / "o"), "--csv", str(tmp_path / "o" / "r.csv")],
            "is inside --out",
        ),
        # the plant mode's discrete controller: refused, not ignored, with --system
        (["--system", toml, "--period", "0.01"], "--period applies to the plant mode"),
        (["--system", toml, "--method", "tustin"], "--method applies to the plant mode"),
        (["--system", toml, "--form", "current"], "--form applies to the plant mode"),
        (["--system", toml, "--delay-samples", "0"], "--delay-samples applies to the plant mode"),
    ]:
        proc = cli("fmu", "cosim", *argv)
        assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_csv_is_written_while_stepping_and_equals_the_after_run_writer(cli, tmp_path):
    """600 steps (chunks of 256 streamed): the .csv is csv_bytes of the same run's .npz columns."""
    from dmeda_ctrl.fmu.csvwrite import csv_bytes

    toml = _robot_system(tmp_path)
    csv, npz = tmp_path / "r.csv", tmp_path / "r.npz"
    proc = cli("fmu", "cosim", "--system", toml, "--duration", "0.6", "--csv", str(csv), "--json")
    assert proc.returncode == 0, proc.stderr
    facts = json.loads(proc.stdout)["meta"]["csv"]
    assert facts["streamed"] and facts["written"] and facts["rows"] == 601 and facts["path"] == str(csv)
    proc = cli("fmu", "cosim", "--system", toml, "--duration", "0.6", "--csv", str(npz), "--json")
    assert proc.returncode == 0, proc.stderr
    assert "csv" not in json.loads(proc.stdout)["meta"]  # .npz: written after the run
    with np.load(npz) as data:
        columns = {k: data[k] for k in data.files}
    assert list(columns)[:2] == ["time", "plant.x"] and columns["time"].size == 601
    assert csv.read_bytes() == csv_bytes(columns)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.npz", "robot.fmu", "sys.toml"]


def test_a_discarded_step_names_no_file_in_the_json_and_writes_none(tmp_path, monkeypatch, capsys):
    """An FMU that discards a step: exit 1, no file, and the JSON says so (null, not the paths)."""
    from dmeda_ctrl.cli import main
    from dmeda_ctrl.fmu.system import System

    real_run = System.run

    def run_then_discard(self, duration, step, start_time=0.0, csv=None):
        res = real_run(self, duration, step, start_time=start_time)  # nothing streamed
        stop = {"kind": "discard", "instance": "plant", "t": 0.1, "message": "plant discarded"}
        return dataclasses.replace(res, stopped=stop)

    monkeypatch.setattr(System, "run", run_then_discard)
    (tmp_path / "robot.fmu").write_bytes(cache.plant_fmu(2).read_bytes())  # FMUs only: --export-ssp applies
    toml = tmp_path / "plant.toml"
    toml.write_text('[fmus]\nplant = "robot.fmu"\n[simulation]\nstep = 1e-3\nduration = 0.05\n')
    outs = {"--csv": tmp_path / "r.npz", "--plot": tmp_path / "p.svg", "--out": tmp_path / "o"}
    outs["--export-ssp"] = tmp_path / "s.ssp"
    args = ["fmu", "cosim", "--system", str(toml), "--json"] + [str(x) for kv in outs.items() for x in kv]
    before = sorted(p.name for p in tmp_path.iterdir())
    code, seen = main(args), capsys.readouterr()
    assert code == 1, seen.err
    payload = json.loads(seen.out)
    assert [payload[k] for k in ("csv", "plot", "out", "ssp")] == [None] * 4
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_an_export_the_system_cannot_make_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    """--export-ssp of a system with a native block: exit 2 before any step (it was refused after
    the whole run), and nothing written."""
    from dmeda_ctrl.cli import main
    from dmeda_ctrl.fmu.system import System

    runs = []
    monkeypatch.setattr(System, "run", lambda self, *a, **k: runs.append(a))
    toml = _robot_system(tmp_path)  # the controller is a native block: not in an SSP archive
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main(["fmu", "cosim", "--system", toml, "--export-ssp", str(tmp_path / "s.ssp")])
    assert code == 2 and runs == []
    assert "ctrl" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_cosim_system_file_cli(cli, tmp_path):
    toml = _robot_system(tmp_path, duration=0.3)
    csv = tmp_path / "out.csv"
    proc = cli("fmu", "cosim", "--system", str(toml), "--csv", str(csv), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["samples"] == 301 and out["complete"] and out["meta"]["order"] == "jacobi"
    header = csv.read_text().splitlines()[0].split(",")
    assert header[0] == "time" and {"plant.x", "plant.omega", "ctrl.tau_r", "ctrl.tau_l"} <= set(header)
    proc = cli(
        "fmu",
        "cosim",
        "--system",
        str(toml),
        "--step",
        "0.001",
        "--duration",
        "0.1",
        "--order",
        "gauss-seidel",
    )
    assert proc.returncode == 0 and "gauss-seidel" in proc.stdout


def test_cosim_system_terminate_request_is_a_clean_stop(cli, tmp_path):
    """Stair asks to terminate at t = 9 s: exit 0, a note on stderr, the CSV up to 9 s."""
    (tmp_path / "stair.fmu").write_bytes(cache.reference_fmu("Stair", 2).read_bytes())
    toml = tmp_path / "s.toml"
    toml.write_text(
        '[fmus]\nstair = { path = "stair.fmu", interface = "CS" }\n[simulation]\nstep = 0.5\nduration = 20\n'
    )
    csv = tmp_path / "s.csv"
    proc = cli("fmu", "cosim", "--system", str(toml), "--csv", str(csv), "--json", "--record", "stair.*")
    assert proc.returncode == 0, proc.stderr
    assert "stopped early: stair requested termination at t = 9 s" in proc.stderr
    out = json.loads(proc.stdout)
    assert out["complete"] is False and out["stopped"]["kind"] == "terminate" and out["t_end"] == 9.0
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data[-1, 0] == 9.0 and data[-1, 1] == 10 and data[10, 1] == 6  # counter 6 at 5 s


def _robot_ssd(tmp_path, experiment: str = "") -> str:
    """The plant FMU with its initial state and mass bound in SSP ParameterBindings."""
    (tmp_path / "robot.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    values = {"mass": 20.0, "y": -2.0, "v": 0.5, "omega": 0.25}
    items = "".join(
        f'<ssv:Parameter name="{k}"><ssv:Real value="{v}"/></ssv:Parameter>' for k, v in values.items()
    )
    ssd = tmp_path / "robot.ssd"
    ssd.write_text(
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="r">'
        '<ssd:System name="root"><ssd:Elements>'
        '<ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="robot.fmu">'
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>{items}</ssv:Parameters></ssv:ParameterSet>'
        "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
        f"</ssd:Component></ssd:Elements></ssd:System>{experiment}</ssd:SystemStructureDescription>"
    )
    return str(ssd)


def test_cosim_ssd_with_the_initial_state_in_bindings_and_its_default_experiment(cli, tmp_path):
    """State bindings are start values (exit 0, y(0) = -2); stopTime is the default, --duration wins."""
    ssd = _robot_ssd(tmp_path, '<ssd:DefaultExperiment startTime="0" stopTime="0.2"/>')
    csv = tmp_path / "r.csv"
    proc = cli("fmu", "cosim", "--system", ssd, "--step", "0.05", "--csv", str(csv), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["t_end"] == 0.2 and out["samples"] == 5
    header, first = (line.split(",") for line in csv.read_text().splitlines()[:2])
    assert float(first[header.index("plant.y")]) == -2.0 and float(first[header.index("plant.v")]) == 0.5
    proc = cli("fmu", "cosim", "--system", ssd, "--step", "0.05", "--duration", "0.1", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["t_end"] == 0.1


def test_cosim_system_ends_at_the_duration_and_refuses_plant_mode_options(cli, tmp_path):
    ssd = _robot_ssd(tmp_path)
    proc = cli("fmu", "cosim", "--system", ssd, "--duration", "1", "--step", "0.3", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["t_end"] == 1.0 and out["samples"] == 5 and out["meta"]["last_step"] == pytest.approx(0.1)
    fixed = tmp_path / "fixed.toml"
    fixed.write_text(f'[fmus]\nplant = "{_fixed_step_fmu(tmp_path).name}"\n')
    csv = tmp_path / "fixed.csv"
    proc = cli("fmu", "cosim", "--system", str(fixed), "--duration", "1", "--step", "0.3", "--csv", str(csv))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and not csv.exists()
    assert "plant cannot take the shortened last step of 0.1 s" in proc.stderr
    for option in (["--interface", "ME"], ["--reference", "line"], ["--disturbance", "none"]):
        proc = cli("fmu", "cosim", "--system", ssd, "--duration", "0.1", *option)
        assert proc.returncode == 2 and proc.stdout == "", option
        assert proc.stderr.count("\n") == 1 and f"{option[0]} applies to the plant mode" in proc.stderr


def test_cosim_record_selects_outputs_and_is_refused_where_it_does_not_apply(cli, tmp_path):
    """--record adds Int outputs to the CSV; a pattern matching nothing and the plant mode exit 2."""
    (tmp_path / "stair.fmu").write_bytes(cache.reference_fmu("Stair", 2).read_bytes())
    toml = tmp_path / "s.toml"
    toml.write_text(
        '[fmus]\nstair = { path = "stair.fmu", interface = "CS" }\n[simulation]\nstep = 0.5\nduration = 2\n'
    )
    csv, npz = tmp_path / "s.csv", tmp_path / "s.npz"
    proc = cli("fmu", "cosim", "--system", str(toml), "--csv", str(csv))
    assert proc.returncode == 0, proc.stderr
    assert csv.read_text().splitlines()[0] == "time"  # the counter is Int32 and unconnected
    proc = cli("fmu", "cosim", "--system", str(toml), "--csv", str(npz), "--record", "stair.count*")
    assert proc.returncode == 0, proc.stderr
    with np.load(npz) as z:
        assert list(z.files) == ["time", "stair.counter"] and z["stair.counter"].tolist() == [
            1,
            1,
            2,
            2,
            3,
        ]  # floor(t) + 1
    proc = cli(
        "fmu", "cosim", "--system", str(toml), "--record", "stair.x*", "--csv", str(tmp_path / "n.csv")
    )
    assert proc.returncode == 2 and "record pattern 'stair.x*' matches no FMU output" in proc.stderr
    assert not (tmp_path / "n.csv").exists()
    proc = cli("fmu", "cosim", str(tmp_path / "stair.fmu"), "--record", "plant.*")
    assert proc.returncode == 2 and "--record applies to --system" in proc.stderr


def test_cosim_system_export_ssp_reimports_to_the_same_csv(cli, tmp_path):
    """--export-ssp writes the archive of the run (step, duration); --system on it gives the same CSV."""
    (tmp_path / "plant.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    (tmp_path / "ctrl.fmu").write_bytes(cache.controller_fmu("circle", 2, "cs").read_bytes())
    lines = ["[fmus]", 'plant = "plant.fmu"', 'ctrl = "ctrl.fmu"', "[start]", '"plant.y" = -2.0']
    for n in ("x", "y", "theta", "v", "omega"):
        lines += ["[[connections]]", f'from = "plant.{n}"', f'to = "ctrl.{n}"']
    for n in ("tau_r", "tau_l"):
        lines += ["[[connections]]", f'from = "ctrl.{n}"', f'to = "plant.{n}"']
    toml = tmp_path / "sys.toml"
    toml.write_text("\n".join(lines) + "\n")
    ssp, first, second = tmp_path / "sys.ssp", tmp_path / "a.csv", tmp_path / "b.csv"
    args = ("--duration", "0.05", "--step", "0.001")
    proc = cli(
        "fmu", "cosim", "--system", str(toml), *args, "--csv", str(first), "--export-ssp", str(ssp), "--json"
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["ssp"] == str(ssp)
    proc = cli(
        "fmu", "cosim", "--system", str(ssp), "--csv", str(second)
    )  # step and duration from the archive
    assert proc.returncode == 0, proc.stderr
    assert first.read_text() == second.read_text()
    proc = cli("fmu", "cosim", "--system", str(toml), *args, "--export-ssp", str(tmp_path / "plant.fmu"))
    assert proc.returncode == 2 and "plant.fmu" in proc.stderr
    proc = cli("fmu", "cosim", str(tmp_path / "plant.fmu"), "--export-ssp", str(tmp_path / "x.ssp"))
    assert proc.returncode == 2 and "--export-ssp applies to --system" in proc.stderr
    assert not (tmp_path / "x.ssp").exists()


def test_cosim_system_export_ssp_keeps_nested_systems_or_writes_them_flat(cli, tmp_path):
    """--export-ssp of a nested SSD writes its systems again; --export-ssp-flat one flat system
    (as libcosim reads SSP); both re-import to the same CSV; the flag alone is refused."""
    import zipfile

    from test_fmu_ssp import nested_robot_ssd

    (tmp_path / "plant.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    (tmp_path / "ctrl.fmu").write_bytes(cache.controller_fmu("circle", 2, "cs").read_bytes())
    ssd = nested_robot_ssd(tmp_path)
    args = ("--duration", "0.02", "--step", "0.001")
    csvs = {}
    for name, extra in (("nested", ()), ("flat", ("--export-ssp-flat",))):
        out = tmp_path / f"{name}.ssp"
        proc = cli("fmu", "cosim", "--system", str(ssd), *args, "--export-ssp", str(out), *extra)
        assert proc.returncode == 0, proc.stderr
        with zipfile.ZipFile(out) as zf:
            text = zf.read("SystemStructure.ssd").decode()
        assert text.count("<ssd:System ") == (3 if name == "nested" else 1)
        csvs[name] = tmp_path / f"{name}.csv"
        proc = cli("fmu", "cosim", "--system", str(out), *args, "--csv", str(csvs[name]))
        assert proc.returncode == 0, proc.stderr
    assert csvs["nested"].read_text() == csvs["flat"].read_text()
    proc = cli("fmu", "cosim", "--system", str(ssd), *args, "--export-ssp-flat")
    assert proc.returncode == 2 and "--export-ssp-flat applies with --export-ssp" in proc.stderr


def test_cosim_system_refuses_period(cli, tmp_path):
    proc = cli("fmu", "cosim", "--system", str(tmp_path / "none.toml"), "--period", "0.01")
    assert proc.returncode == 2 and "--period applies to the plant mode" in proc.stderr


def _loop_toml(tmp_path, ka: float, kb: float) -> Path:
    """Two gain FMUs of tests/test_fmu_algebraic.py in a ring: an algebraic loop."""
    from test_fmu_algebraic import gain_fmu

    (tmp_path / "gain.fmu").write_bytes(gain_fmu().read_bytes())
    lines = ["[fmus]", 'a = "gain.fmu"', 'b = "gain.fmu"']
    lines += [
        "[[connections]]",
        'from = "a.y"',
        'to = "b.u"',
        "[[connections]]",
        'from = "b.y"',
        'to = "a.u"',
    ]
    lines += ["[parameters]", f'"a.k" = {ka}', '"a.c" = 1.0', f'"b.k" = {kb}', '"b.c" = 3.0']
    lines += ["[simulation]", "step = 0.1", "duration = 0.5"]
    toml = tmp_path / "loop.toml"
    toml.write_text("\n".join(lines) + "\n")
    return toml


def test_cosim_system_algebraic_loops_solved_refused_and_failing(cli, tmp_path):
    """Solved: b.y = a.u = (3 - 2 (1 + t) + t) / 2 in the CSV (1e-10); refused: exit 2 with the
    cycle; singular (k_a k_b = 1): exit 1 naming the loop, no CSV; loop options in plant mode: 2."""
    toml, csv = _loop_toml(tmp_path, 0.5, -2.0), tmp_path / "loop.csv"
    proc = cli(
        "fmu", "cosim", "--system", str(toml), "--csv", str(csv), "--json", "--loop-tolerance", "1e-12"
    )
    assert proc.returncode == 0, proc.stderr
    loops = json.loads(proc.stdout)["meta"]["algebraic_loops"]
    assert loops[0]["tearing"] == ["a.u"] and loops[0]["max_iterations"] == 1
    table = np.genfromtxt(csv, delimiter=",", names=True)
    t = table["time"]
    np.testing.assert_allclose(table["by"], (3.0 - 2.0 * (1.0 + t) + t) / 2.0, rtol=0, atol=1e-10)
    proc = cli("fmu", "cosim", "--system", str(toml), "--algebraic-loops", "refuse")
    assert proc.returncode == 2 and "algebraic loop: a.y -> b.u -> b.y -> a.u -> a.y" in proc.stderr
    bad, out = _loop_toml(tmp_path, 2.0, 0.5), tmp_path / "bad.csv"
    proc = cli("fmu", "cosim", "--system", str(bad), "--csv", str(out), "--loop-iterations", "5")
    assert proc.returncode == 1 and not out.exists()
    assert (
        "algebraic loop a.y -> b.u -> b.y -> a.u -> a.y (blocks a, b; tearing a.u): singular" in proc.stderr
    )
    proc = cli("fmu", "cosim", str(tmp_path / "gain.fmu"), "--threads", "2")
    assert proc.returncode == 2 and "--threads applies to --system" in proc.stderr


def test_cosim_system_threads_same_csv_and_limit(cli, tmp_path):
    """--threads 2 on the loop system writes the same CSV as one thread; 65 > the workers limit: exit 2."""
    toml = _loop_toml(tmp_path, 0.5, -2.0)
    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    assert cli("fmu", "cosim", "--system", str(toml), "--csv", str(one)).returncode == 0
    proc = cli("fmu", "cosim", "--system", str(toml), "--csv", str(two), "--threads", "2", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["meta"]["threads"] == 2
    assert one.read_bytes() == two.read_bytes()
    proc = cli("fmu", "cosim", "--system", str(toml), "--threads", "65")
    assert proc.returncode == 2 and "set DMEDA_MAX_WORKERS to raise it" in proc.stderr


def test_cosim_export_ssp_needs_an_ssp_name_and_never_overwrites_the_system_file(cli, tmp_path):
    """--export-ssp robot.toml wrote the zip archive over the system file the user wrote (and
    x.ssd an archive the toolbox then read as XML and refused), exit 0; refused before the run:
    exit 2, the file as it was, no CSV."""
    (tmp_path / "vdp.fmu").write_bytes(cache.reference_fmu("VanDerPol", 2).read_bytes())
    toml = tmp_path / "vdp.toml"
    toml.write_text('[fmus]\nvdp = "vdp.fmu"\n')
    for target in (toml, tmp_path / "vdp.ssd"):
        args = ("--duration", "0.02", "--step", "0.01", "--csv", str(tmp_path / "o.csv"))
        proc = cli("fmu", "cosim", "--system", str(toml), *args, "--export-ssp", str(target))
        assert proc.returncode == 2, proc.stderr
        assert f"SSP archive name must end in .ssp, got '{target.name}'" in proc.stderr
        assert toml.read_text() == '[fmus]\nvdp = "vdp.fmu"\n' and not (tmp_path / "o.csv").exists()
    assert not (tmp_path / "vdp.ssd").exists()
