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


def test_cosim_json_and_compare(cli):
    proc = cli(
        "fmu",
        "cosim",
        str(cache.plant_fmu(3)),
        "--duration",
        "2",
        "--step",
        "0.001",
        "--reference",
        "line",
        "--coupling",
        "stage",
        "--compare",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert res["native_max_position_difference"] < 1e-9
    assert res["meta"]["coupling"] == "stage" and res["position_error_max"] >= 0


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
    ],
)
def test_bad_input_is_one_line_exit_2(cli, tmp_path, argv, message):
    argv = [str(cache.plant_fmu(3)) if a == "PLANT" else a for a in argv]
    argv = [str(tmp_path / a) if a.endswith((".fmu", ".zip")) and "/" not in a else a for a in argv]
    proc = cli(*argv)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert proc.stdout == ""


def test_validate_reports_problems_with_exit_1(cli, tmp_path):
    import zipfile

    bad = tmp_path / "units.fmu"
    with zipfile.ZipFile(cache.plant_fmu(2)) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                # an undeclared unit (the exported FMU declares every unit it uses)
                data = data.replace(b'<Real unit="kg" start="20.0"/>', b'<Real unit="lb" start="20.0"/>')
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
