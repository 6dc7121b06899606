"""dmeda_ctrl.commands.fmu_system (``dmeda fmu cosim --system``): the result file (.csv/.npz/.mat), ``--plot`` and ``--out``."""

from __future__ import annotations

import dataclasses
import json

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np


def _robot_system(tmp_path) -> str:
    """The plant FMU (FMI 2 CS) and the DME-DA controller as a native block, 0.2 s at 1 ms."""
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
    lines += ["[simulation]", "step = 1e-3", "duration = 0.2"]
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
