"""The hostile table's outputs: what a command writes, and where it refuses to write.

Output folders (``--out`` of ``demo``, ``report`` and ``bench``: a user's folder, earlier
dmeda output edited or not, names too long, a file, a symbolic link, the current folder,
``/``, home), output files (an input named as an output, a folder, a special file, two
outputs naming one file, an unwritable place; a command failing after its outputs were
checked writes none of them) and the compile cache (``DMEDA_CACHE_DIR``,
``DMEDA_CACHE_MAX_BYTES``, another project's kernels left alone).  The cases, the hostile
files and the runners are in tests/fixtures/hostile.py (``dmeda_hostile``); the inputs' and
the options' tables are tests/test_hostile_inputs.py and tests/test_hostile_options.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from dmeda_hostile import SETUPS, ApiCase, C, Case, case_counts, cli_ids, run_api_case, run_cli_case

from dmeda_ctrl.cli import main
from dmeda_ctrl.io import OUTPUT_MARKER

_FOLDER_CMDS = {
    "demo": "demo --stages config --out {out}",
    "report": "report --quick --no-simulation --out {out}",
    "bench": "bench table1 --quick --out {out}",
}
_FOLDER_CASES = [
    # (setup, out, extra, fragment)
    ("user", "out", "", "not written by dmeda"),
    ("user", "out", "--force", "not written by dmeda"),
    ("dmeda", "out", "", "pass --force"),
    ("dmeda+user", "out", "--force", "files dmeda did not write (notes.txt)"),
    ("dmeda edited", "out", "--force", "'summary.json' was changed since dmeda wrote it"),
    ("copied marker", "out", "--force", "'summary.json' was changed since dmeda wrote it"),
    ("legacy", "out", "--force", "earlier dmeda version that did not record what it wrote"),
    (None, "a" * 300, "", "File name too long"),
    (None, "/".join(["b" * 200] * 30), "--force", "File name too long"),
    ("file", "out", "", "exists and is not a folder"),
    ("file", "out/sub", "--force", "is not a folder"),
    ("symlink", "out", "--force", "symbolic link"),
    (None, ".", "--force", "current folder"),
    ("sub", "..", "--force", "current folder or one of its parents"),
    (None, "/", "--force", "root or home"),
    (None, "~", "--force", "root or home"),
    (None, "/proc/dmeda-out", "", "cannot write '/proc/dmeda-out'"),
]
OUTPUT_FOLDERS = [
    Case(
        "output folder",
        tuple((_FOLDER_CMDS[cmd].format(out=out) + (" " + extra if extra else "")).split()),
        2,
        fragment,
        setup=setup,
        cwd="sub" if out == ".." else ".",
    )
    for cmd in _FOLDER_CMDS
    for setup, out, extra, fragment in _FOLDER_CASES
]

OUTPUT_FILES = [
    C("output file", "track --reference {h}/ref.json --csv {h}/ref.json", 2, "is the input --reference"),
    C("output file", "track --config {h}/unknown.toml --plot {h}/unknown.toml", 2, "is the input --config"),
    C(
        "output file",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --plot {h}/lak105d.map",
        2,
        "is the input MAP",
    ),
    C(
        "output file",
        "plan {h}/lak105d.map --scen {h}/empty.scen --plot {h}/empty.scen",
        2,
        "is the input --scen",
    ),
    C("output file", "plan {h}/lak105d.map --start 1,1 --goal 2,2 --trajectory {h}/folder", 2, "is a folder"),
    C("output file", "track --csv /dev/null", 2, "not a regular file"),
    C("output file", "track --csv {h}/fifo", 2, "not a regular file"),
    C("output file", "track --plot x/", 2, "names a folder"),
    C("output file", "track --plot {h}/big.txt/p.png", 2, "is not a folder"),
    C("output file", "track --plot same.png --csv same.png", 2, "name the same file"),
    C("output file", "track --plot p.png --csv /proc/dmeda-x.csv", 2, "cannot write '/proc/dmeda-x.csv'"),
    C(
        "output file",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --plot p.png --trajectory /proc/x.json",
        2,
        "/proc/x.json",
    ),
    # the computation fails after the outputs were checked: nothing is written, p.png is kept
    C("output file", "plan {h}/lak105d.map --start 1,1 --goal 900,900 --plot p.png", 2, "goal", setup="plot"),
    C("output file", "track --duration 1e7 --plot p.png", 2, "DMEDA_MAX_SAMPLES", setup="plot"),
]

CACHE = [
    C("cache", "cache info", 2, "DMEDA_CACHE_DIR '", env={"DMEDA_CACHE_DIR": "{h}/big.txt"}),
    C("cache", "track --duration 0.5", 2, "big.txt' is not a folder", env={"DMEDA_CACHE_DIR": "{h}/big.txt"}),
    # the compile cache is warm (or not): an invalid cap is refused either way
    C(
        "cache",
        "track --duration 0.5",
        2,
        "DMEDA_CACHE_MAX_BYTES must be an integer",
        env={"DMEDA_CACHE_MAX_BYTES": "lots"},
    ),
    C("cache", "cache info", 2, "DMEDA_CACHE_MAX_BYTES must be >= 0", env={"DMEDA_CACHE_MAX_BYTES": "-1"}),
    # exit 0, and another project's kernels in the shared folder are all still there
    C("cache", "cache clear", 0, "removed 0 files", setup="foreign cache", env={"DMEDA_CACHE_DIR": "cache"}),
]

CLI_CASES: list[Case] = OUTPUT_FOLDERS + OUTPUT_FILES + CACHE


@pytest.mark.parametrize("case", CLI_CASES, ids=cli_ids(CLI_CASES))
def test_cli_case(case, hostile, tmp_path, monkeypatch, capsys):
    run_cli_case(case, hostile, tmp_path, monkeypatch, capsys)


# --------------------------------------------------------------------------- API cases
def _api_cases() -> list[ApiCase]:
    from dmeda_ctrl.errors import OutputPathError
    from dmeda_ctrl.io import OutputFiles, check_output_directory, check_output_file

    def write_report_into_user_folder(h: Path, t: Path) -> Any:
        from dmeda_ctrl.analysis.report import write_report

        SETUPS["user"](t)
        return write_report(t / "out", quick=True, simulate_square=False, force=True)

    def demo_into_file(h: Path, t: Path) -> Any:
        from dmeda_ctrl.demo import run_demo

        SETUPS["file"](t)
        return run_demo(t / "out", stages=["config"])

    def bench_into_user_folder(h: Path, t: Path) -> Any:
        from dmeda_ctrl.bench.experiments import run_bench

        SETUPS["user"](t)
        return run_bench(["table1"], t / "out", quick=True, force=True)

    return [
        ApiCase(
            "output folder",
            "check_output_directory cwd",
            lambda h, t: check_output_directory(".", force=True),
            OutputPathError,
            "current folder",
        ),
        ApiCase(
            "output folder",
            "write_report user folder",
            write_report_into_user_folder,
            OutputPathError,
            "not written by dmeda",
        ),
        ApiCase("output folder", "run_demo into a file", demo_into_file, OutputPathError, "not a folder"),
        ApiCase(
            "output folder",
            "run_bench user folder",
            bench_into_user_folder,
            OutputPathError,
            "not written by dmeda",
        ),
        ApiCase(
            "output file",
            "check_output_file input",
            lambda h, t: check_output_file(h / "ref.json", "--csv", {"--reference": h / "ref.json"}),
            OutputPathError,
            "is the input --reference",
        ),
        ApiCase(
            "output file",
            "OutputFiles twice",
            lambda h, t: OutputFiles({"--a": t / "x", "--b": t / "x"}),
            OutputPathError,
            "same file",
        ),
    ]


API_CASES = _api_cases()


@pytest.mark.parametrize("case", API_CASES, ids=[c.name for c in API_CASES])
def test_api_case(case, hostile, tmp_path, monkeypatch):
    run_api_case(case, hostile, tmp_path, monkeypatch)


# --------------------------------------------------------------------------- positive controls
def test_output_folder_rule_end_to_end(tmp_path, monkeypatch, capsys):
    """New folder written; earlier output refused without --force, replaced with it."""
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--stages", "config", "--out", "o", "--quiet"]) == 0
    assert (tmp_path / "o" / "config.toml").is_file() and (tmp_path / "o" / OUTPUT_MARKER).is_file()
    assert main(["demo", "--stages", "config", "--out", "o"]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert main(["demo", "--stages", "config", "--out", "o", "--force", "--json"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_table_covers_every_class():
    counts = case_counts(CLI_CASES, API_CASES)
    for cls in ("output folder", "output file", "cache"):
        assert counts.get(cls, 0) >= 5, counts
