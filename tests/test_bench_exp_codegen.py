"""``dmeda bench codegen --quick``: the experiment's tables, notes and verdicts."""

from __future__ import annotations

import csv
import json
import shutil

import pytest

pytestmark = pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler"
)


def test_bench_codegen_quick(cli, tmp_path):
    out = tmp_path / "bench"
    proc = cli("bench", "codegen", "--quick", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout)
    assert list(payload["experiments"]) == ["codegen"]
    with open(out / "tables" / "codegen_poles.csv", newline="") as fh:
        poles = list(csv.DictReader(fh))
    assert [r["eso_order"] for r in poles] == ["2", "3", "4"]
    assert all(float(r["max_coefficient_error"]) <= 1e-9 for r in poles)
    with open(out / "tables" / "codegen_timing.csv", newline="") as fh:
        timing = {r["case"]: r for r in csv.DictReader(fh)}
    assert set(timing) == {"double", "float", "dme-da double"}
    assert (
        float(timing["double"]["max_ulp_vs_toolbox"])
        == 0.0
        == float(timing["dme-da double"]["max_ulp_vs_toolbox"])
    )
    notes = payload["experiments"]["codegen"]["notes"]
    assert notes[0].startswith("Pole placement: worst coefficient error") and "met" in notes[0]
    assert "ns per call (target 100 ns)" in notes[1]
    data = json.loads((out / "results.json").read_text())
    assert "codegen" in json.dumps(data)
