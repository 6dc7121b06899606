"""The mutation runner (``.ci/mutation``): its ``--changed`` selection (the habit on a branch) and
the rule that finds a module's test files by name."""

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


def _touch(root: Path, *names: str) -> None:
    for name in names:
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text("")


def test_a_module_s_tests_are_found_by_its_name(tmp_path):
    """``P/M.py`` -> ``tests/test_P_M.py`` and its topic files ``test_P_M_TOPIC.py``, but not
    the test file of a sibling module ``M_TOPIC.py``; ``dmeda_ctrl/M.py`` -> ``test_core_M.py``
    (a leading underscore dropped); the extra files come after the module's own."""
    runner = _runner()
    _touch(
        tmp_path,
        "analysis/observer.py",
        "analysis/observer_sim.py",
        "dmeda_ctrl/_lazy.py",
        "dmeda_ctrl/io/files.py",
        "tests/test_analysis_observer.py",
        "tests/test_analysis_observer_grid.py",
        "tests/test_analysis_observer_sim.py",
        "tests/test_analysis_observer_sim_edges.py",
        "tests/test_core_lazy.py",
        "tests/test_io_files.py",
    )
    assert runner.own_tests("analysis/observer.py", tmp_path) == [
        "tests/test_analysis_observer.py",
        "tests/test_analysis_observer_grid.py",
    ]
    assert runner.own_tests("analysis/observer_sim.py", tmp_path) == [
        "tests/test_analysis_observer_sim.py",
        "tests/test_analysis_observer_sim_edges.py",
    ]
    assert runner.own_tests("dmeda_ctrl/_lazy.py", tmp_path) == ["tests/test_core_lazy.py"]
    assert runner.own_tests("dmeda_ctrl/io/files.py", tmp_path) == ["tests/test_io_files.py"]
    assert runner.own_tests("dmeda_ctrl/io/folders.py", tmp_path) == []
    assert runner.own_name("dmeda_ctrl/io/folders.py") == "tests/test_io_folders.py"
    assert runner.test_files("models/eso.py", tmp_path) == ["tests/test_models_adrc.py"]


def test_every_covered_module_has_its_own_test_file_and_every_extra_exists():
    """A renamed module or test file that breaks the naming rule fails here, not in a mutation run."""
    runner = _runner()
    root = runner.ROOT
    for module in runner.MODULES:
        assert (root / module).is_file(), module
        assert (root / runner.own_name(module)).is_file(), module
    for module, extra in runner.EXTRA_TESTS.items():
        assert module in runner.MODULES, module
        for name in extra:
            assert (root / name).is_file(), (module, name)
            assert name not in runner.own_tests(module), (module, name)
