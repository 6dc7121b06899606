"""``dmeda cache info|clear`` (commands/cache.py)."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import cache_library as _lib

from dmeda_ctrl import cache


def test_cache_command(cache_root: Path, cli) -> None:
    lib = _lib(cache.cache_dir("casadi"), "f", 64, 0)
    env_root = str(cache_root)
    info = cli("cache", "info", "--json", check=True)
    data = json.loads(info.stdout)
    assert data["root"] == env_root and data["entries"][0]["files"] == 1
    assert "casadi" in cli("cache", "info", check=True).stdout
    cleared = json.loads(cli("cache", "clear", "--kind", "casadi", "--json", check=True).stdout)
    assert (cleared["files"], cleared["bytes"], cleared["kinds"]) == (1, 64, ["casadi"])
    assert not lib.exists()
    bad = cli("cache", "clear", "--kind", "nope")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    bad = cli("cache", "info", "--kind", "casadi")
    assert bad.returncode == 2 and "--kind is an option of 'dmeda cache clear'" in bad.stderr
