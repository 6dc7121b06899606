"""The user cache (dmeda_ctrl.cache): location rules, size cap with LRU eviction, clearing only
what the toolbox wrote, numba's cache folder, the casadi compile cache and ``dmeda cache``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import CACHE_KEY
from conftest import cache_library as _lib
from conftest import env_without_cache as _env

from dmeda_ctrl import cache
from dmeda_ctrl.errors import ConfigError


@pytest.fixture
def root(cache_root: Path) -> Path:
    """conftest's private cache root (``DMEDA_CACHE_DIR``)."""
    return cache_root


def test_root_resolution_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DMEDA_CACHE_DIR", str(tmp_path / "explicit"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == tmp_path / "explicit"
    monkeypatch.delenv("DMEDA_CACHE_DIR")
    assert cache.cache_root() == tmp_path / "xdg" / "dmeda_ctrl"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG spec ignores relative paths
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_root() == tmp_path / "home" / ".cache" / "dmeda_ctrl"


def test_root_falls_back_to_temp_when_home_is_not_writable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if os.geteuid() == 0:
        # root may write anywhere; emulate a read-only home through os.access
        real_access = os.access
        home = tmp_path / "home"
        home.mkdir()

        def access(path, mode, **kw):
            if Path(path) == home:
                return False
            return real_access(path, mode, **kw)

        monkeypatch.setattr(cache.os, "access", access)
    else:
        home = tmp_path / "home"
        home.mkdir(mode=0o500)
    monkeypatch.delenv("DMEDA_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(home))
    with pytest.warns(RuntimeWarning, match="caching in .*dmeda_ctrl-cache-"):
        got = cache.cache_root()
    assert got.parent == Path(__import__("tempfile").gettempdir())
    assert got.name.startswith("dmeda_ctrl-cache-")


def test_cache_dir_creates_tagged_folders(root: Path) -> None:
    folder = cache.cache_dir("reference-fmus")
    assert folder == root / "reference-fmus" and folder.is_dir()
    for tag in (root / "CACHEDIR.TAG", folder / "CACHEDIR.TAG"):
        assert tag.read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")
    with pytest.raises(ConfigError, match="cache kind must be one of .*did you mean 'casadi'"):
        cache.cache_dir("casadl")


def test_explicit_root_that_cannot_be_created_is_a_config_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("DMEDA_CACHE_DIR", str(blocker / "sub"))
    with pytest.raises(ConfigError, match="cannot create the cache folder .*DMEDA_CACHE_DIR"):
        cache.cache_dir("casadi")


@pytest.mark.parametrize(("value", "message"), [("lots", "integer number of bytes"), ("-1", ">= 0")])
def test_bad_max_bytes(monkeypatch: pytest.MonkeyPatch, value: str, message: str) -> None:
    monkeypatch.setenv("DMEDA_CACHE_MAX_BYTES", value)
    with pytest.raises(ConfigError, match=f"DMEDA_CACHE_MAX_BYTES must be .*{message}"):
        cache.cache_max_bytes()


def test_size_cap_evicts_least_recently_used_first(root: Path) -> None:
    folder = cache.cache_dir("casadi")
    libs = {n: _lib(folder, n, 1000, age) for n, age in (("a", 50), ("b", 40), ("c", 30), ("d", 20))}
    foreign = folder / "notes.txt"  # not the toolbox's: never counted, never removed
    foreign.write_bytes(b"x" * 5000)
    cache.touch(libs["a"])  # a cache hit makes "a" the most recently used
    removed = cache.enforce_size_limit("casadi", max_bytes=2500)
    assert removed == [libs["b"], libs["c"]]  # oldest first, until 2000 <= 2500
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["CACHEDIR.TAG", "notes.txt", libs["a"].name, libs["d"].name]
    )
    # the entry in use is kept even when it alone exceeds the cap
    removed = cache.enforce_size_limit("casadi", max_bytes=0, keep=[libs["d"]])
    assert removed == [libs["a"]] and libs["d"].exists() and foreign.exists()
    with pytest.raises(ConfigError, match="has no size cap"):
        cache.enforce_size_limit("numba")


def test_size_cap_from_environment(root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = cache.cache_dir("casadi")
    old, new = _lib(folder, "old", 600, 10), _lib(folder, "new", 600, 1)
    monkeypatch.setenv("DMEDA_CACHE_MAX_BYTES", "1000")
    assert cache.enforce_size_limit("casadi") == [old] and new.exists()


def test_clear_removes_only_what_the_toolbox_wrote(root: Path) -> None:
    casadi = cache.cache_dir("casadi")
    lib = _lib(casadi, "f", 100, 0)
    mine = casadi / "my-notes.so"  # name not of the toolbox's form
    mine.write_text("keep")
    numba = root / "numba" / cache.numba_subfolders()[0]  # created by numba itself (untagged)
    numba.mkdir(parents=True)
    (numba / "astar.octile-28.py311.nbi").write_bytes(b"i" * 10)
    (numba / "astar.octile-28.py311.1.nbc").write_bytes(b"c" * 20)
    (numba / "readme.txt").write_text("keep")
    other = root / "numba" / ("otherproject_" + "0" * 40)  # another project's kernels, same folder
    other.mkdir()
    (other / "kernel.f-3.py311.nbi").write_bytes(b"o" * 7)
    (other / "kernel.f-3.py311.1.nbc").write_bytes(b"o" * 9)
    fmus = cache.cache_dir("reference-fmus")  # tagged: all of it is the toolbox's
    (fmus / "build").mkdir()
    (fmus / "build" / "BouncingBall.fmu").write_bytes(b"f" * 30)

    info = cache.cache_info().to_dict()
    by = {e["kind"]: e for e in info["entries"]}
    assert (by["casadi"]["files"], by["casadi"]["bytes"]) == (1, 100)
    assert (by["numba"]["files"], by["numba"]["bytes"]) == (2, 30)
    assert (by["reference-fmus"]["files"], by["reference-fmus"]["bytes"]) == (1, 30)
    assert info["bytes"] == 160 and by["casadi"]["max_bytes"] == cache.DEFAULT_MAX_BYTES

    res = cache.clear_cache(["numba"])
    assert (res.files, res.bytes, res.kinds) == (2, 30, ("numba",))
    assert lib.exists() and (numba / "readme.txt").exists()
    assert sorted(p.name for p in other.iterdir()) == ["kernel.f-3.py311.1.nbc", "kernel.f-3.py311.nbi"]
    res = cache.clear_cache()
    assert (res.files, res.bytes) == (2, 130)
    assert not lib.exists() and mine.read_text() == "keep"
    assert (fmus / "CACHEDIR.TAG").exists() and not (fmus / "build").exists()
    assert cache.clear_cache().files == 0  # idempotent
    assert len(list(other.iterdir())) == 2


def test_numba_subfolder_is_the_one_numba_names_for_the_planners() -> None:
    """Cross-check of the toolbox's rule against numba's own locator, for every kernel module."""
    caching = pytest.importorskip("numba.core.caching")
    import dmeda_ctrl.planners.antwalk as antwalk
    import dmeda_ctrl.planners.astar as astar

    for module in (astar, antwalk):
        assert caching._CacheLocator.get_suitable_cache_subpath(module.__file__) in cache.numba_subfolders()


def test_every_library_name_of_the_compile_cache_is_owned(root: Path) -> None:
    """The names models.compiled gives ("", "r" recipe, "c" C source) are counted, capped and
    cleared; a same-looking name with another mark is not the toolbox's."""
    from dmeda_ctrl.models import compiled

    folder = cache.cache_dir("casadi")
    libs = [compiled._library_path("f", mark, "src", "gcc", (), folder) for mark in ("", "r", "c")]
    for i, lib in enumerate(libs):
        lib.write_bytes(b"\0" * 10)
        os.utime(lib, (time.time() - 100 + i, time.time() - 100 + i))
    foreign = folder / f"f_x{CACHE_KEY}.so"
    foreign.write_bytes(b"\0" * 10)
    assert cache.cache_info().entries[0].files == 3
    assert cache.enforce_size_limit("casadi", max_bytes=10) == libs[:2]
    assert cache.clear_cache(["casadi"]).files == 1 and foreign.exists()


def test_an_existing_folder_is_never_tagged(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """DMEDA_CACHE_DIR=~/mydocs: the kind folder dmeda creates is tagged, the user's is not
    (backup tools honouring CACHEDIR.TAG would skip all of it)."""
    docs = tmp_path / "mydocs"
    docs.mkdir()
    (docs / "thesis.tex").write_text("precious")
    (docs / "reference-fmus").mkdir()  # the user's, named like a kind
    monkeypatch.setenv("DMEDA_CACHE_DIR", str(docs))
    assert cache.cache_dir("casadi") == docs / "casadi"
    assert cache.cache_dir("reference-fmus") == docs / "reference-fmus"
    assert (docs / "casadi" / "CACHEDIR.TAG").is_file()
    assert not (docs / "CACHEDIR.TAG").exists() and not (docs / "reference-fmus" / "CACHEDIR.TAG").exists()
    (docs / "reference-fmus" / "mine.fmu").write_text("keep")
    assert cache.clear_cache().files == 0 and (docs / "reference-fmus" / "mine.fmu").exists()


def test_cache_dir_that_is_a_file_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("DMEDA_CACHE_DIR", str(blocker))
    for call in (cache.cache_root, cache.cache_info, lambda: cache.cache_dir("numba", create=False)):
        with pytest.raises(ConfigError, match="DMEDA_CACHE_DIR '.*file' is not a folder"):
            call()
    assert blocker.read_text() == "not a folder"


def test_invalid_max_bytes_is_refused_with_a_warm_cache(root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Not only when an entry is added: every use of the capped folder checks the variable."""
    cache.cache_dir("casadi")
    monkeypatch.setenv("DMEDA_CACHE_MAX_BYTES", "lots")
    with pytest.raises(ConfigError, match="DMEDA_CACHE_MAX_BYTES must be an integer"):
        cache.cache_dir("casadi")


def test_unreadable_home_falls_back_to_temp_with_one_warning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """docker --user with HOME=/root: looking into the home raises PermissionError."""
    home = tmp_path / "home"
    real_exists = Path.exists

    def exists(self: Path, *args, **kwargs) -> bool:
        if self == home or home in self.parents:
            raise PermissionError(13, "Permission denied", str(self))
        return real_exists(self, *args, **kwargs)

    monkeypatch.setattr(Path, "exists", exists)
    monkeypatch.delenv("DMEDA_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(home))
    with pytest.warns(RuntimeWarning, match=r"user cache folder .*home/\.cache/dmeda_ctrl cannot be used"):
        got = cache.cache_root()
    assert got == cache._temp_root()


def test_import_and_help_touch_no_cache_folder(tmp_path: Path) -> None:
    """A home that cannot even be looked at (here: a name too long for the file system, which
    stat refuses as PermissionError would): 'dmeda --help' works, nothing is created; 'dmeda
    cache info' says once that it falls back to the temp folder."""
    env = _env(HOME=str(tmp_path / ("h" * 300)))
    env.pop("XDG_CACHE_HOME", None)
    helped = subprocess.run(
        [sys.executable, "-m", "dmeda_ctrl", "--help"], env=env, capture_output=True, text=True
    )
    assert helped.returncode == 0 and helped.stderr == "" and "usage: dmeda" in helped.stdout
    code = "import os, dmeda_ctrl, dmeda_ctrl.cli; print(os.environ.get('NUMBA_CACHE_DIR'))"
    imported = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert imported.stdout.strip() == "None" and imported.stderr == ""
    info = subprocess.run(
        [sys.executable, "-m", "dmeda_ctrl", "cache", "info", "--json"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert info.returncode == 0, info.stderr
    assert json.loads(info.stdout)["root"] == str(cache._temp_root())
    assert len(info.stderr.splitlines()) == 1 and "warning: the user cache folder" in info.stderr


def test_compile_cache_lives_in_the_root_and_is_capped(root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import casadi as ca

    from dmeda_ctrl.models import compiled

    assert compiled.cache_dir() == root / "casadi"
    x = ca.SX.sym("x")
    first = compiled.compile_function(ca.Function("cap_test_a", [x], [x * 2]))
    if not first.compiled:
        pytest.skip("no C compiler")
    assert first.path is not None and first.path.parent == root / "casadi"
    monkeypatch.setenv("DMEDA_CACHE_MAX_BYTES", "1")  # room for the entry in use only
    second = compiled.compile_function(ca.Function("cap_test_b", [x], [x * 3]))
    assert second.path is not None and second.path.exists() and not first.path.exists()
    assert float(second.function(2.0)) == 6.0
    again = compiled.compile_function(ca.Function("cap_test_b", [x], [x * 3]))
    assert again.cached and again.path == second.path


def test_the_fmu_helpers_are_counted_and_cleared_by_their_names(root: Path) -> None:
    """fmu.helper_cache's entries (and its stale private build folders) are the toolbox's; a
    user's file in the same folder is not."""
    from dmeda_ctrl.fmu import helper_cache

    folder = cache.cache_dir("fmu-helpers")
    names = [
        helper_cache.entry_name("gcc", "cloop.c"),
        helper_cache.entry_name("gcc", "cloop.c", {"a.h": "x"}),
    ]
    for name in names:
        (folder / name).write_bytes(b"\0" * 10)
    mine = folder / "my_helper.so"
    mine.write_text("keep")
    stale, fresh = folder / ".build_stale", folder / ".build_fresh"  # interrupted builds
    for build in (stale, fresh):
        build.mkdir()
        (build / names[0]).write_bytes(b"\0")
    old = time.time() - 2 * 3600
    os.utime(stale, (old, old))
    by = {e.kind: e for e in cache.cache_info().entries}
    assert (by["fmu-helpers"].files, by["fmu-helpers"].bytes) == (2, 20)
    res = cache.clear_cache(["fmu-helpers"])
    assert (res.files, res.bytes) == (2, 20) and mine.read_text() == "keep"
    assert not stale.exists() and fresh.is_dir()  # a build under way is not removed
    just_made = folder / ".build_justmade"  # mkdtemp'd, the headers not yet written: empty
    just_made.mkdir()
    cache.clear_cache(["fmu-helpers"])
    assert just_made.is_dir()  # it was removed as an empty folder: the build's compilation failed
