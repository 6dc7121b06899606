"""bench/tuning.py: the gain-tuning script never replaces a file it did not write."""

from __future__ import annotations


def test_tuning_script_never_replaces_a_foreign_file(tmp_path, capsys):
    """``--out`` naming a file the script did not write: exit 2, one line, file untouched."""
    from dmeda_ctrl.bench.tuning import main

    foreign = tmp_path / "notes.json"
    foreign.write_text('{"mine": true}\n')
    assert main(["--out", str(foreign), "--budget", "1", "--controller", "ga-smc"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is not a dmeda-tuned-gains file" in err
    assert foreign.read_text() == '{"mine": true}\n'
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json")
    assert main(["--out", str(garbage), "--budget", "1"]) == 2
    assert "exists and is not a tuned-gains file" in capsys.readouterr().err
    assert garbage.read_text() == "{not json"
