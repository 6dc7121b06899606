"""``dmeda bench sampling --quick``: the table, the verdicts and the note."""

from __future__ import annotations

import csv
import json


def test_bench_sampling_quick(cli, tmp_path):
    out = tmp_path / "bench"
    proc = cli("bench", "sampling", "--quick", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout)
    assert list(payload["experiments"]) == ["sampling"]
    with open(out / "tables" / "sampling.csv", newline="") as fh:
        rows = {r["case"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {"cartpole", "dc motor (angle)"}
    for r in rows.values():
        assert float(r["|PM(1e-5 s) - PM| [deg]"]) <= 0.05
        assert float(r["python-control vs unit circle"]) <= 1e-9
        assert float(r["first-order residual"]) <= 1e-2 and float(r["residual ratio 1e-3/1e-4 s"]) >= 50
        assert r["targets"] == "met"
    assert payload["experiments"]["sampling"]["notes"] == ["sampled-data targets: all met."]
