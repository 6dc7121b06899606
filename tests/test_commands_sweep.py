"""``dmeda sweep``: output folder, JSON, one-line errors with "did you mean", the folder rule."""

from __future__ import annotations

import json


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


def test_sweep_bad_input_exits_2_with_one_line(cli, tmp_path):
    cases = [
        (["mass=nromal(20,2)"], "did you mean 'normal'"),
        (["mas=normal(20,2)"], "unknown parameter 'mas'; did you mean 'mass'"),
        (["mass=uniform(3,1)"], "low must be < high"),
        (["mass=normal(20,2)", "--metric", "position_eror_max"], "did you mean 'position_error_max'"),
        (["mass=normal(20,2)", "--runs", "0"], "--runs must be >= 1"),
        (["mass=normal(20,2)", "--dt", "5"], "must be smaller than the duration"),
        (["mass=normal(20,2)", "--executor", "dask"], "needs --scheduler"),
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
