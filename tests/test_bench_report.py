"""bench/report.py: the bench's CSV (exact floats, empty NaN/None, JSON lists), Markdown
tables, and the report folder it writes."""

from __future__ import annotations

import csv
import io
import json
import math

from dmeda_ctrl.bench.report import csv_text, markdown_table, write_report
from dmeda_ctrl.bench.results import ExperimentResult, Table


def test_csv_cells_are_exact_and_read_back():
    rows = [
        {"a": 0.1 + 0.2, "b": None, "c": True},
        {"a": math.nan, "d": [1, 2], "c": False, "b": {"k": 1}},
    ]
    text = csv_text(rows)
    back = list(csv.DictReader(io.StringIO(text)))
    assert text.splitlines()[0] == "a,b,c,d"  # the union of the keys in first-seen order
    assert float(back[0]["a"]) == 0.1 + 0.2  # repr: the exact float
    assert back[0]["b"] == "" and back[1]["a"] == "" and back[0]["d"] == ""
    assert (back[0]["c"], back[1]["c"]) == ("true", "false")
    assert json.loads(back[1]["d"]) == [1, 2] and json.loads(back[1]["b"]) == {"k": 1}
    assert csv_text(rows, columns=["c"]) == "c\ntrue\nfalse\n"


def test_markdown_table_formats_numbers_and_escapes_pipes():
    t = Table("t", "T", [{"name": "a|b", "x": 1234.5678, "ok": True, "none": None}])
    assert markdown_table(t).splitlines() == [
        "| name | x | ok | none |",
        "|---|---|---|---|",
        "| a\\|b | 1.23e+03 | yes | n/a |",
    ]


def test_write_report_writes_every_table_and_the_summary(tmp_path):
    result = ExperimentResult(
        "exp",
        "An experiment",
        tables=[Table("numbers", "Numbers", [{"x": 1.5}]), Table("more", "More", [{"y": 2}])],
        raw=[{"run": 0, "x": 1.5}],
        notes=["a note"],
    )
    write_report(tmp_path, [result], {"quick": True}, 1.25)
    assert (tmp_path / "tables" / "numbers.csv").read_text() == "x\n1.5\n"
    assert (tmp_path / "tables" / "more.csv").read_text() == "y\n2\n"
    assert (tmp_path / "raw" / "exp_runs.csv").read_text() == "run,x\n0,1.5\n"
    meta = json.loads((tmp_path / "results.json").read_text())
    assert meta["settings"] == {"quick": True} and meta["seconds"] == 1.25
    assert meta["experiments"]["exp"]["tables"] == ["numbers", "more"]
    summary = (tmp_path / "summary.md").read_text()
    assert "An experiment" in summary and "a note" in summary and "| x |" in summary
    assert "An experiment" in (tmp_path / "index.html").read_text()
