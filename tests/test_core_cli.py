"""The ``dmeda`` command line: help, version, errors, JSON helper."""

from __future__ import annotations

import argparse
import io
import json
from contextlib import redirect_stdout

import pytest

from dmeda_ctrl import __version__
from dmeda_ctrl.cli import COMMANDS, emit, main
from dmeda_ctrl.io import JSON_SCHEMA


def test_version(cli):
    proc = cli("--version")
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"dmeda {__version__}"


def test_help_lists_every_command(cli):
    proc = cli("--help")
    assert proc.returncode == 0
    for name in COMMANDS:
        assert name in proc.stdout


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_subcommand_help(cli, name):
    proc = cli(name, "--help")
    assert proc.returncode == 0, proc.stderr
    assert f"usage: dmeda {name}" in proc.stdout


def test_unknown_command_is_one_line_exit_2(cli):
    proc = cli("frobnicate")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "invalid choice" in lines[0]
    assert proc.stdout == ""


def test_no_command_is_usage_error(cli):
    proc = cli()
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1


def test_bad_option_value_exit_2(cli):
    proc = cli("demo", "--out", "x", "--seed", "notanint")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "--seed" in proc.stderr


def test_bad_config_file_exit_2(cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nmas = 3\n")
    proc = cli("demo", "--config", str(bad), "--out", str(tmp_path / "o"), "--stages", "config")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "did you mean 'mass'" in lines[0]
    assert not (tmp_path / "o").exists()


def test_missing_config_file_exit_2(cli, tmp_path):
    proc = cli("demo", "--config", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert "not found" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_emit_json_is_one_object_with_schema_and_versions():
    args = argparse.Namespace(json=True)
    buf = io.StringIO()
    with redirect_stdout(buf):
        emit(args, {"a": 1.5, "nan": float("nan"), "gm": float("inf"), "t": (1, 2)})
    out = buf.getvalue()
    assert out.count("\n") == 1
    data = json.loads(out)
    versions = data.pop("versions")
    assert data == {"schema": JSON_SCHEMA, "a": 1.5, "nan": None, "gm": "inf", "t": [1, 2]}
    assert versions["dmeda_ctrl"] == __version__
    assert set(versions) >= {"casadi", "control", "fmpy", "numpy"}


def test_emit_text_default():
    buf = io.StringIO()
    with redirect_stdout(buf):
        emit(argparse.Namespace(json=False), {"a": 1})
    assert buf.getvalue() == "a: 1\n"


def test_quiet_silences_progress(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "a"), "--stages", "config"]) == 0
    assert "stage config" in capsys.readouterr().err
    assert main(["--quiet", "demo", "--out", str(tmp_path / "b"), "--stages", "config"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["demo", "-q", "--out", str(tmp_path / "c"), "--stages", "config"]) == 0
    assert capsys.readouterr().err == ""


def test_main_returns_status_of_usage_errors_and_help(capsys):
    assert main(["--version"]) == 0
    assert main(["plan"]) == 2
    assert "required" in capsys.readouterr().err


def test_sigterm_is_handled_like_sigint_and_writes_nothing(tmp_path, monkeypatch, capsys):
    """SIGTERM during a run: exit 143, one line, the staged output is not committed."""
    import os
    import signal
    import time

    from dmeda_ctrl.commands import track
    from dmeda_ctrl.io import atomic_write_text

    def run(args):
        atomic_write_text(args.csv, "partial")
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(10)  # interrupted by the handler
        return 0

    monkeypatch.setattr(track, "run", run)
    before = signal.getsignal(signal.SIGTERM)
    code = main(["track", "--csv", str(tmp_path / "x.csv")])
    assert code == 143
    assert capsys.readouterr().err.strip() == "dmeda track: terminated"
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigint_exit_130(tmp_path, monkeypatch, capsys):
    from dmeda_ctrl.commands import track

    def run(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(track, "run", run)
    assert main(["track", "--plot", str(tmp_path / "p.png")]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_failed_status_rolls_back_outputs(tmp_path, monkeypatch):
    from dmeda_ctrl.commands import track
    from dmeda_ctrl.io import atomic_write_text

    def run(args):
        atomic_write_text(args.csv, "garbage")
        return 1

    monkeypatch.setattr(track, "run", run)
    assert main(["track", "--csv", str(tmp_path / "x.csv")]) == 1
    assert list(tmp_path.iterdir()) == []


def test_stale_fmu_extractions_are_cleaned_by_the_next_run(tmp_path, monkeypatch):
    import subprocess
    import sys
    import tempfile

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    (tmp_path / f"dmeda_fmu_{proc.pid}_x").mkdir()
    assert main(["--version"]) == 0  # parsing only: nothing runs, nothing is cleaned
    assert (tmp_path / f"dmeda_fmu_{proc.pid}_x").exists()
    assert main(["demo", "--out", str(tmp_path / "o"), "--stages", "config", "-q"]) == 0
    assert not (tmp_path / f"dmeda_fmu_{proc.pid}_x").exists()


def test_warnings_are_one_plain_line_each_and_a_compiler_failure_is_said_once(monkeypatch, capsys):
    """No file and line of the toolbox's code; the same text once; every CompilerWarning of a
    run (each compiled function falls back) as one line naming the reason."""
    import warnings

    from dmeda_ctrl.commands import track
    from dmeda_ctrl.errors import CompilerWarning

    def run(args):
        for _ in range(2):
            warnings.warn("the reference\nis short", UserWarning, stacklevel=1)
        boom = "compilation failed: boom"
        warnings.warn(CompilerWarning("sim_chunk: compilation failed: boom; VM", boom), stacklevel=1)
        warnings.warn(CompilerWarning("chunk sums: compilation failed: boom; NumPy", boom), stacklevel=1)
        return 0

    monkeypatch.setattr(track, "run", run)
    assert main(["track"]) == 0
    assert capsys.readouterr().err.splitlines() == [
        "dmeda track: warning: the reference is short",
        "dmeda track: warning: compiled code unavailable (compilation failed: boom); "
        "running slower without it (set CC to a working C compiler)",
    ]


def test_a_compiler_that_fails_silently_is_named_not_a_question_mark(tmp_path, monkeypatch, cli):
    """CC=/bin/false (exit 1, no output): one warning naming it, the run completes (exit 0).
    In a subprocess: the fallbacks it causes (NumPy metrics...) are remembered per process."""
    monkeypatch.setenv("DMEDA_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "/bin/false")
    proc = cli("track", "--duration", "0.3", "--dt", "0.0013", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["position_error_max"] >= 0
    assert proc.stderr.splitlines() == [
        "dmeda track: warning: compiled code unavailable (compilation failed: /bin/false exited with "
        "status 1 and printed nothing); running slower without it (set CC to a working C compiler)"
    ]


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        # a prefix is not taken for the one option it begins: track's --output is a state
        (
            ["track", "--model", "dcmotor", "--out", "tr"],
            "dmeda track: error: unrecognized arguments: --out tr; did you mean '--output'?",
        ),
        # the hint comes from the innermost command's options
        (
            ["fmu", "cosim", "--system", "s.toml", "--dur"],
            "dmeda fmu cosim: error: unrecognized arguments: --dur; did you mean '--duration'?",
        ),
        (
            ["track", "--durat=1"],
            "dmeda track: error: unrecognized arguments: --durat=1; did you mean '--duration'?",
        ),
        (["track", "--frobnicate"], "dmeda track: error: unrecognized arguments: --frobnicate"),
        # an unknown option is named before a missing command (argparse checks that first)
        (["--vers"], "dmeda: error: unrecognized arguments: --vers; did you mean '--version'?"),
        (["fmu", "--frob=1"], "dmeda fmu: error: unrecognized arguments: --frob=1"),
        # nothing mistyped: the missing command is the problem
        ([], "dmeda: error: the following arguments are required: COMMAND"),
        (["-v"], "dmeda: error: the following arguments are required: COMMAND"),
    ],
)
def test_an_option_is_its_whole_name_and_an_unknown_one_gets_the_closest(argv, said, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err == said + "\n" and captured.out == ""


def test_combined_short_flags_still_work(capsys):
    """Abbreviations off does not take ``-vq`` apart wrongly: both flags are set."""
    from dmeda_ctrl.cli import build_parser

    args = build_parser().parse_args(["-vq", "track", "--model", "dcmotor"])
    assert args.verbose and args.quiet and args.command == "track"
