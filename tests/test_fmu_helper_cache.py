"""The on-disk cache of the C helpers (``dmeda_ctrl/fmu/helper_cache.py``).

Tested with a compiler wrapper that logs its compilations: a new process loads the entry
without compiling, two processes building at once both load a valid library, a changed header
(or one a header includes, or the compiler's search paths) is a new entry, a corrupt or
truncated entry is rebuilt, an unusable cache and the switch-off compile into a temporary folder.
"""

from __future__ import annotations

import ctypes
import logging
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from dmeda_ctrl.fmu import build, helper_cache


def _logging_compiler(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """CC = a wrapper of the real compiler that appends a line to the returned log per compilation."""
    real = build.find_compiler()
    log = tmp_path / "compilations.log"
    wrapper = tmp_path / "cc-wrapper"
    wrapper.write_text(
        f'#!/bin/sh\ncase " $* " in *" -shared "*) echo "$$" >> "{log}";; esac\nexec "{real}" "$@"\n'
    )
    wrapper.chmod(0o755)
    monkeypatch.setenv("CC", str(wrapper))
    monkeypatch.delenv(helper_cache.SWITCH, raising=False)
    return log


def _compilations(log: Path) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


def _entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".so")) if folder.is_dir() else []


_LOAD_LOOP = (
    "from dmeda_ctrl.fmu import build; lib = build.helper_library('cloop.c', 'the loop'); "
    "print(lib if isinstance(lib, str) else lib._name); lib.dmeda_cloop_run"
)


def test_helper_cache_a_new_process_loads_the_entry_without_compiling(monkeypatch, tmp_path, cache_root):
    log = _logging_compiler(tmp_path, monkeypatch)
    lib = build.helper_library("cloop.c", "the loop")
    folder = cache_root / helper_cache.CACHE_KIND
    entry = folder / helper_cache.entry_name(os.environ["CC"], "cloop.c")
    assert not isinstance(lib, str) and lib._name == str(entry) and hasattr(lib, "dmeda_cloop_run")
    assert _compilations(log) == 1 and _entries(folder) == [entry.name]
    inode, data = entry.stat().st_ino, entry.read_bytes()
    done = subprocess.run([sys.executable, "-c", _LOAD_LOOP], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(entry)
    assert _compilations(log) == 1 and entry.stat().st_ino == inode  # not compiled, not replaced
    assert entry.read_bytes() == data
    assert not [p for p in folder.iterdir() if p.name.startswith(".build_")]


def test_helper_cache_two_processes_building_at_once_both_load_a_valid_library(
    monkeypatch, tmp_path, cache_root
):
    """As two pytest-xdist workers: each compiles in its own .build_ folder and renames onto the
    entry (whichever lands last is complete); neither loads a half-written file."""
    _logging_compiler(tmp_path, monkeypatch)
    cmd = [sys.executable, "-c", _LOAD_LOOP]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    folder = cache_root / helper_cache.CACHE_KIND
    entry = folder / helper_cache.entry_name(os.environ["CC"], "cloop.c")
    for proc, (out, err) in zip(procs, outs, strict=True):
        assert proc.returncode == 0, err
        assert out.strip() == str(entry)
    assert _entries(folder) == [entry.name]
    assert not [p for p in folder.iterdir() if p.name.startswith(".build_")]
    assert hasattr(ctypes.CDLL(str(entry)), "dmeda_cloop_run")


def test_helper_cache_a_changed_header_is_a_new_entry(monkeypatch, tmp_path, cache_root):
    log = _logging_compiler(tmp_path, monkeypatch)
    folder = cache_root / helper_cache.CACHE_KIND
    libs = [build.helper_library("cloop.c", "the loop", {"extra.h": f"/* {k} */\n"}) for k in ("a", "b", "a")]
    names = [Path(lib._name).name for lib in libs]
    assert names[0] != names[1] and names[2] == names[0] and _entries(folder) == sorted(names[:2])
    assert _compilations(log) == 2  # the third call found the first entry
    cc = os.environ["CC"]
    assert helper_cache.entry_name(cc, "cloop.c", {"extra.h": "/* a */\n"}) == names[0]
    assert helper_cache.entry_name(cc, "cloop.c") not in names  # no header: a third key


@pytest.mark.parametrize(
    "variable", ["CPATH", "C_INCLUDE_PATH", "COMPILER_PATH", "GCC_EXEC_PREFIX", "LIBRARY_PATH"]
)
def test_helper_cache_key_follows_the_compilers_search_paths(monkeypatch, variable):
    """Headers found on another CPATH (say) are other code: the entry is another one."""
    monkeypatch.delenv(variable, raising=False)
    before = helper_cache.entry_name("gcc", "cloop.c")
    monkeypatch.setenv(variable, "/opt/other/include")
    assert helper_cache.entry_name("gcc", "cloop.c") != before
    monkeypatch.delenv(variable)
    assert helper_cache.entry_name("gcc", "cloop.c") == before


def test_helper_cache_rebuilds_a_corrupt_entry(monkeypatch, tmp_path, cache_root):
    log = _logging_compiler(tmp_path, monkeypatch)
    folder = cache_root / helper_cache.CACHE_KIND
    folder.mkdir(parents=True)
    entry = folder / helper_cache.entry_name(os.environ["CC"], "cloop.c")
    entry.write_bytes(b"\x7fELF truncated")  # as a build killed mid-write by a tool outside ours
    mine = folder / "notes.so"  # not a name the toolbox writes
    mine.write_bytes(b"keep")
    lib = build.helper_library("cloop.c", "the loop")
    assert not isinstance(lib, str) and lib._name == str(entry) and hasattr(lib, "dmeda_cloop_run")
    assert _compilations(log) == 1 and entry.read_bytes()[:4] == b"\x7fELF" and entry.stat().st_size > 1000
    assert mine.read_bytes() == b"keep"


def test_helper_cache_unusable_folder_compiles_into_a_temporary_folder(
    monkeypatch, tmp_path, cache_root, caplog
):
    """A cache folder that refuses writes (root ignores chmod, so mkdtemp in it is refused
    here) and a DMEDA_CACHE_DIR naming a file: today's temporary folder, no error."""
    log = _logging_compiler(tmp_path, monkeypatch)
    folder = cache_root / helper_cache.CACHE_KIND
    real_mkdtemp = tempfile.mkdtemp

    def refuse_in_cache(*args, **kwargs):
        if kwargs.get("dir") is not None:
            raise PermissionError(13, "Permission denied", str(kwargs["dir"]))
        return real_mkdtemp(*args, **kwargs)

    monkeypatch.setattr(helper_cache.tempfile, "mkdtemp", refuse_in_cache)
    caplog.set_level(logging.DEBUG, logger=helper_cache.__name__)
    lib = build.helper_library("cloop.c", "the loop")
    assert not isinstance(lib, str) and hasattr(lib, "dmeda_cloop_run")
    assert Path(lib._name).parent.parent == Path(tempfile.gettempdir()) and _entries(folder) == []
    assert "not writable (" in caplog.text and "Permission denied" in caplog.text  # a debug note only
    monkeypatch.undo()
    _logging_compiler(tmp_path, monkeypatch)
    a_file = tmp_path / "a-file"
    a_file.write_text("mine")
    monkeypatch.setenv("DMEDA_CACHE_DIR", str(a_file))
    lib = build.helper_library("cloop.c", "the loop")
    assert not isinstance(lib, str) and hasattr(lib, "dmeda_cloop_run")
    assert Path(lib._name).parent.parent == Path(tempfile.gettempdir()) and a_file.read_text() == "mine"
    assert _compilations(log) == 2


def test_helper_cache_switched_off_compiles_into_a_temporary_folder(monkeypatch, tmp_path, cache_root):
    log = _logging_compiler(tmp_path, monkeypatch)
    monkeypatch.setenv(helper_cache.SWITCH, "0")
    assert not helper_cache.cache_enabled()
    libs = [build.helper_library("cloop.c", "the loop") for _ in range(2)]
    folders = {Path(lib._name).parent for lib in libs}
    assert len(folders) == 2 and all(f.parent == Path(tempfile.gettempdir()) for f in folders)
    assert _compilations(log) == 2 and not cache_root.exists()
    for folder in folders:  # removed at exit (atexit); here by hand
        shutil.rmtree(folder)


def _fake_compiler(tmp_path: Path, name: str, body: str) -> str:
    """A compiler script that answers --version and runs *body* for a compilation."""
    script = tmp_path / name
    script.write_text(
        f'#!/bin/sh\ncase " $* " in *" --version "*) echo "{name} 1.0"; exit 0;; esac\n{body}\n'
    )
    script.chmod(0o755)
    return str(script)


def test_helper_cache_a_failing_compiler_s_reason_is_one_line(tmp_path, cache_root):
    """The reason the callers' Python fallback logs is one line: with no line naming an error the
    first line printed (it was all of stderr, newlines included), and a compiler that printed
    nothing (killed) says so with its exit status (it was an empty reason)."""
    noisy = _fake_compiler(
        tmp_path, "noisycc", "echo 'cc1: fatal: out of memory' >&2\necho 'more' >&2\nexit 1"
    )
    said = helper_cache.load_helper(noisy, "cloop.c", "the loop")
    assert said == "compiling the loop failed: cc1: fatal: out of memory"
    killed = _fake_compiler(tmp_path, "killedcc", "kill -9 $$")
    said = helper_cache.load_helper(killed, "cloop.c", "the loop")
    assert said == "compiling the loop failed: it printed nothing (exit -9)"
    assert _entries(cache_root / helper_cache.CACHE_KIND) == []


def test_helper_cache_a_full_temporary_folder_is_a_reason_not_a_crash(monkeypatch, tmp_path, cache_root):
    """No cache and no room in the temp folder: the reason is returned for the caller's Python
    fallback (the OSError escaped helper_library: the co-simulation crashed instead of stepping
    in Python)."""
    monkeypatch.setenv(helper_cache.SWITCH, "0")

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(helper_cache.tempfile, "mkdtemp", full)
    said = build.helper_library("cloop.c", "the loop")
    assert said == "compiling the loop failed: no temporary folder ([Errno 28] No space left on device)"
    monkeypatch.undo()
    monkeypatch.setenv(helper_cache.SWITCH, "0")
    real_write = Path.write_text

    def refuse(self, *args, **kwargs):
        if self.name == "extra.h":
            raise OSError(28, "No space left on device")
        return real_write(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", refuse)
    said = build.helper_library("cloop.c", "the loop", {"extra.h": "/* x */\n"})
    assert said == "compiling the loop failed: [Errno 28] No space left on device"


def test_helper_cache_a_folder_no_library_loads_from_falls_back_to_a_temporary_folder(
    monkeypatch, tmp_path, cache_root, caplog
):
    """A cache on a noexec mount: every library built there fails to load ("failed to map
    segment"). The helper is compiled into a temporary folder and loaded from there (the load
    error was returned: the callers ran their Python fallback in every process)."""
    log = _logging_compiler(tmp_path, monkeypatch)
    folder = cache_root / helper_cache.CACHE_KIND
    real_cdll = ctypes.CDLL

    def noexec(name, *args, **kwargs):
        if str(name).startswith(str(folder)):
            raise OSError(f"{name}: failed to map segment from shared object")
        return real_cdll(name, *args, **kwargs)

    monkeypatch.setattr(helper_cache.ctypes, "CDLL", noexec)
    caplog.set_level(logging.DEBUG, logger=helper_cache.__name__)
    lib = build.helper_library("cloop.c", "the loop")
    assert not isinstance(lib, str), lib
    assert hasattr(lib, "dmeda_cloop_run") and Path(lib._name).parent.parent == Path(tempfile.gettempdir())
    assert "failed to map segment" in caplog.text and _compilations(log) == 2  # the entry, then the temporary
    shutil.rmtree(Path(lib._name).parent)


def test_helper_cache_key_follows_the_includes_of_included_files(monkeypatch, tmp_path):
    """A change in a c/ header that an included header includes is a new entry (only the
    source's own includes were read: the stale library of the old header was loaded). The
    generated headers are keyed by their text, not looked up beside the source; a cycle ends."""
    c_dir = tmp_path / "c"
    c_dir.mkdir()
    (c_dir / "a.c").write_text('#include "b.h"\n#include "gen.h"\nint a(void) { return B; }\n')
    (c_dir / "b.h").write_text('#include "c.h"\n#include "b.h"\n#define B C\n')
    (c_dir / "c.h").write_text("#define C 1\n")
    (c_dir / "gen.h").write_text("/* not this one: the generated header is */\n")
    monkeypatch.setattr(helper_cache, "_C_DIR", c_dir)
    first = helper_cache.entry_name("gcc", "a.c", {"gen.h": "/* x */"})
    (c_dir / "gen.h").write_text("/* changed, and not the one compiled */\n")
    assert helper_cache.entry_name("gcc", "a.c", {"gen.h": "/* x */"}) == first
    (c_dir / "c.h").write_text("#define C 2\n")
    assert helper_cache.entry_name("gcc", "a.c", {"gen.h": "/* x */"}) != first


@pytest.mark.parametrize("kept", [0.9, 0.5])
def test_helper_cache_rebuilds_a_truncated_entry_instead_of_crashing(monkeypatch, tmp_path, cache_root, kept):
    """An entry cut short (a crash before its blocks reached the disk, a copy that ran out of
    room): the loader maps it and the process died of SIGBUS (or, at 90 %, loaded a library
    without its section headers) in every later run. Its ELF headers say it is short: rebuilt.

    The entry is built and loaded in another process: cut short under this one's mapping of
    it, it would fault this process (the test worker) at its next look at its libraries, at
    the latest at exit."""
    log = _logging_compiler(tmp_path, monkeypatch)
    built = subprocess.run([sys.executable, "-c", _LOAD_LOOP], capture_output=True, text=True, timeout=120)
    assert built.returncode == 0, built.stderr[-500:]
    entry = Path(built.stdout.strip())
    assert entry.is_file() and _compilations(log) == 1 and not helper_cache._truncated(entry)
    data = entry.read_bytes()
    entry.write_bytes(data[: int(len(data) * kept)])
    assert helper_cache._truncated(entry)
    done = subprocess.run([sys.executable, "-c", _LOAD_LOOP], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-500:])
    assert done.stdout.strip() == str(entry) and _compilations(log) == 2
    assert not helper_cache._truncated(entry)
    (tmp_path / "other").write_bytes(b"not an ELF file at all")
    assert not helper_cache._truncated(tmp_path / "other")  # other formats: the loader decides
    bad = bytearray(data)  # one program header of 1 byte at the file's last byte: corrupt, no crash
    struct.pack_into("<Q", bad, 32, len(bad) - 1)
    struct.pack_into("<HH", bad, 54, 1, 1)
    (tmp_path / "bad.so").write_bytes(bytes(bad))
    assert helper_cache._truncated(tmp_path / "bad.so")


def test_helper_cache_is_capped_least_recently_used_first(monkeypatch, tmp_path, cache_root):
    """A new entry evicts the least recently used entries beyond $DMEDA_CACHE_MAX_BYTES (a load
    marks an entry used); a file not named as the toolbox names its entries stays."""
    cc = str(_logging_compiler(tmp_path, monkeypatch).parent / "cc-wrapper")
    folder = cache_root / helper_cache.CACHE_KIND
    folder.mkdir(parents=True)

    def entry(stem: str, digit: str, age: float) -> Path:
        path = folder / f"{stem}_{digit * 24}.so"
        path.write_bytes(b"\0" * 300_000)
        os.utime(path, (time.time() - age, time.time() - age))
        return path

    oldest, used, other = entry("cloop", "a", 7200), entry("csvfmt", "b", 3600), folder / "mine.so"
    other.write_bytes(b"\0" * 300_000)
    os.utime(other, (time.time() - 9999, time.time() - 9999))
    os.utime(used, None)  # as a load does (below, for a real entry)
    monkeypatch.setenv("DMEDA_CACHE_MAX_BYTES", "500000")  # two fakes and the new entry do not fit
    lib = helper_cache.load_helper(cc, "cloop.c", "the loop")
    new = folder / helper_cache.entry_name(cc, "cloop.c")
    assert not isinstance(lib, str) and new.stat().st_size < 200_000
    assert sorted(p.name for p in folder.iterdir() if p.suffix == ".so") == sorted(
        [used.name, new.name, other.name]
    )
    assert not oldest.exists()
    os.utime(new, (time.time() - 86400, time.time() - 86400))
    again = helper_cache.load_helper(cc, "cloop.c", "the loop")  # a hit: marked used
    assert not isinstance(again, str) and time.time() - new.stat().st_mtime < 600


def test_helper_cache_an_invalid_cap_is_an_error_naming_it(monkeypatch, tmp_path, cache_root):
    """Not a reason to compile into a temporary folder: the same error as the CasADi cache's."""
    from dmeda_ctrl.errors import ConfigError

    cc = str(_logging_compiler(tmp_path, monkeypatch).parent / "cc-wrapper")
    monkeypatch.setenv("DMEDA_CACHE_MAX_BYTES", "lots")
    with pytest.raises(ConfigError, match="DMEDA_CACHE_MAX_BYTES must be an integer number of bytes"):
        helper_cache.load_helper(cc, "cloop.c", "the loop")
    assert not (cache_root / helper_cache.CACHE_KIND).exists()


def test_helper_cache_refuses_old_c_a_newer_compiler_would_refuse(monkeypatch, tmp_path, cache_root):
    """A helper calling a function it never declared (``rename`` without ``<stdio.h>``, as the
    CSV writer once did) is refused with the compiler's reason, as GCC 14 and Clang 16 refuse
    it: an older compiler only warned, and the helper built here failed to build there, its
    caller silently on the Python fallback.  Without the strict flags the same source builds."""
    sources = tmp_path / "c"
    sources.mkdir()
    (sources / "old.c").write_text("int dmeda_old(const char *a, const char *b) { return rename(a, b); }\n")
    monkeypatch.setattr(helper_cache, "_C_DIR", sources)
    cc = build.find_compiler()
    said = helper_cache.load_helper(cc, "old.c", "the old helper")
    assert isinstance(said, str) and said.startswith("compiling the old helper failed: ")
    assert re.search(r"implicit declaration of function|undeclared( library)? function", said)  # GCC | Clang
    assert "rename" in said
    lenient = tuple(f for f in helper_cache.FLAGS if f not in helper_cache.STRICT_C)
    monkeypatch.setattr(helper_cache, "FLAGS", lenient)
    lib = helper_cache.load_helper(cc, "old.c", "the old helper")
    assert not isinstance(lib, str) and hasattr(lib, "dmeda_old")
