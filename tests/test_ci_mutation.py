"""The mutation runner's ``--changed`` selection (``.ci/mutation``, the habit on a branch)."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

#: The runner is in the source checkout: beside these tests, or (``.ci/test`` runs a copy of
#: the tests outside the checkout) in ``$DMEDA_SOURCE_ROOT``.
RUNNER = Path(os.environ.get("DMEDA_SOURCE_ROOT") or Path(__file__).resolve().parents[1]) / ".ci" / "mutation"

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _runner():
    if not RUNNER.is_file():  # an installed wheel's tests without the checkout
        if os.environ.get("CI"):
            pytest.fail(f"{RUNNER} not found (set DMEDA_SOURCE_ROOT to the checkout)")
        pytest.skip(f"needs the source checkout's .ci/mutation ({RUNNER} not found)")
    loader = importlib.machinery.SourceFileLoader("ci_mutation", str(RUNNER))
    spec = importlib.util.spec_from_loader("ci_mutation", loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules["ci_mutation"] = module  # its dataclasses look their module up
    loader.exec_module(module)
    return module


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_changed_lines_are_the_added_and_modified_lines_of_the_work_tree(tmp_path, monkeypatch):
    """A 10-line file; after the commit, line 3 changed, lines 6-7 removed, two lines added
    after line 8 (uncommitted): the new file's lines 3 and 7-8 are the changed ones."""
    runner = _runner()
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "config", "user.email", "t@example.org")
    _git(tmp_path, "config", "user.name", "t")
    module = tmp_path / "m.py"
    module.write_text("".join(f"x{i} = {i}\n" for i in range(1, 11)))
    _git(tmp_path, "add", "m.py")
    _git(tmp_path, "commit", "-q", "-m", "one")
    lines = module.read_text().splitlines()
    lines[2] = "x3 = 33"
    new = lines[:5] + lines[7:8] + ["y = 1", "z = 2"] + lines[8:]
    module.write_text("\n".join(new) + "\n")
    monkeypatch.setattr(runner, "ROOT", tmp_path)
    assert runner.changed_lines("HEAD", "m.py") == {3, 7, 8}
    assert runner.changed_lines("HEAD", "other.py") == set()
    with pytest.raises(SystemExit, match="git diff no-such-rev failed"):
        runner.changed_lines("no-such-rev", "m.py")
