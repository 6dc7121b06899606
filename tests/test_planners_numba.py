"""numba for the planners (planners/_numba.py): importing it points numba's on-disk cache at the
toolbox's cache root unless the user chose a folder; the planners' kernels are cached there."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import env_without_cache as _env


def test_numba_cache_dir_is_set_by_the_planners_unless_the_user_chose(tmp_path: Path) -> None:
    pytest.importorskip("numba")
    code = "import os, dmeda_ctrl.planners.astar; print(os.environ['NUMBA_CACHE_DIR'])"
    out = subprocess.run(
        [sys.executable, "-c", code], env=_env(DMEDA_CACHE_DIR=str(tmp_path)), capture_output=True, text=True
    )
    assert out.stdout.strip() == str(tmp_path / "numba"), out.stderr
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=_env(DMEDA_CACHE_DIR=str(tmp_path), NUMBA_CACHE_DIR=str(tmp_path / "mine")),
        capture_output=True,
        text=True,
    )
    assert out.stdout.strip() == str(tmp_path / "mine"), out.stderr


def test_numba_writes_its_cache_into_the_cache_root(tmp_path: Path) -> None:
    """A cached njit kernel (as the planners' are) lands in <root>/numba, not beside its source;
    it is not the toolbox's, so 'cache clear' leaves it."""
    pytest.importorskip("numba")
    src = tmp_path / "src"
    src.mkdir()
    (src / "kernel_mod.py").write_text(
        "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    )
    code = "import dmeda_ctrl.planners.astar, kernel_mod; print(kernel_mod.twice(21))"
    root = tmp_path / "root"
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=_env(DMEDA_CACHE_DIR=str(root), PYTHONPATH=str(src)),
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0 and out.stdout.strip() == "42", out.stderr
    assert list((root / "numba").rglob("*.nbi")), "numba wrote no index file into the cache root"
    assert not list(src.rglob("*.nbi")), "numba wrote its cache beside the source"
    cleared = subprocess.run(
        [sys.executable, "-m", "dmeda_ctrl", "cache", "clear", "--kind", "numba", "--json"],
        env=_env(DMEDA_CACHE_DIR=str(root)),
        capture_output=True,
        text=True,
    )
    assert cleared.returncode == 0 and json.loads(cleared.stdout)["files"] == 0, cleared.stderr
    assert list((root / "numba").rglob("*.nbi"))
