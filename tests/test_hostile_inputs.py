"""A table of hostile and bad inputs: each must give its exit status and a one-line message.

Every CLI case runs ``dmeda_ctrl.cli.main`` in-process, in a fresh working folder, and checks
the exit status, a fragment of the message, that stderr (for a failure) is exactly one line
without a traceback, that no temporary (``*.dmeda-tmp-*``, ``*.dmeda-old-*``) is left and
that no file the case did not expect was written.  API cases call the library directly and
expect a typed exception.  Cases are grouped in classes (``Case.cls``); :func:`case_counts`
gives the number per class (the closing note of the trust issue quotes it).

The cases fail before any heavy work (that is the point of checking inputs first), so the
whole table runs in seconds.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import struct
import zlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import FIXTURES

from dmeda_ctrl.cli import main
from dmeda_ctrl.io import OUTPUT_MARKER

LAK = FIXTURES / "maps" / "lak105d.map"
LAK_SCEN = FIXTURES / "maps" / "lak105d.map.scen"


# --------------------------------------------------------------------------- fixture files
def _png(width: int, height: int, idat: bytes | None = None) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)  # 8-bit grey
    body = chunk(b"IDAT", idat) if idat is not None else b""
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + body + chunk(b"IEND", b"")


def _npy_header(shape: tuple[int, ...], descr: str = "|u1") -> bytes:
    header = repr({"descr": descr, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (-(len(header) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header


def _reference(t_end: float) -> str:
    series = {"t": [0, t_end], "x": [0, 1], "y": [0, 0], "theta": [0, 0], "v": [0.5, 0.5], "omega": [0, 0]}
    return json.dumps({"format": "dmeda-reference", "version": 1, **series})


SCEN_HEAD = "version 1\n"
SCEN_OK = "0\tlak105d.map\t31\t25\t1\t1\t20\t20\t30.5\n"


@pytest.fixture(scope="module")
def h(tmp_path_factory) -> Path:
    """Read-only hostile input files shared by the cases."""
    d = tmp_path_factory.mktemp("hostile")
    small = np.full((10, 10), 255, dtype=np.uint8)
    raw = b"".join(b"\x00" + row.tobytes() for row in small)
    files: dict[str, bytes | str] = {
        "lak105d.map": LAK.read_bytes(),
        "small.png": _png(10, 10, zlib.compress(raw)),
        "huge_header.png": _png(20000, 20000),  # 4e8 pixels: pillow's own bomb limit
        "big_header.png": _png(10000, 10000),  # 1e8 pixels: over the cells limit
        "truncated.png": _png(10, 10, b"not zlib data"),
        "huge.map": "type octile\nheight 100000\nwidth 100000\nmap\n....\n",
        "ragged.map": "type octile\nheight 2\nwidth 3\nmap\n...\n..\n",
        "badchar.map": "type octile\nheight 1\nwidth 3\nmap\n.x.\n",
        "noheader.map": "type octile\nheight 1\nmap\n...\n",
        "huge.npy": _npy_header((100000, 100000)),
        "vector.npy": _npy_header((5,)) + b"\x00" * 5,
        "objects.npy": _npy_header((2, 2), "|O") + b"\x00" * 16,
        "garbage.npy": b"not an npy file at all",
        "binary.map": bytes(range(128, 256)) * 4,
        "binary.toml": b"\xff\xfe\x00\x81robot",
        "deep.toml": "a = " + "[" * 50000 + "]" * 50000 + "\n",
        "bad.toml": "[robot\nmass = 1\n",
        "unknown.toml": "[robot]\nmas = 3\n",
        "negative.toml": "[robot]\nmass = -20\n",
        "deep.json": "[" * 100000 + "]" * 100000,
        "broken.json": '{"t": [0, 1], ',
        "latin1.json": b'{"meta": {"name": "\xe9"}}',
        "span.json": _reference(1e8),
        "ref.json": _reference(10.0),
        "other_map.scen": SCEN_HEAD + SCEN_OK + "0\tmaze512-1-0.map\t31\t25\t1\t1\t20\t20\t30.5\n",
        "negative_opt.scen": SCEN_HEAD + SCEN_OK + "0\tlak105d.map\t31\t25\t1\t1\t20\t20\t-5\n",
        "nan_opt.scen": SCEN_HEAD + "0\tlak105d.map\t31\t25\t1\t1\t20\t20\tnan\n",
        "inf_opt.scen": SCEN_HEAD + "0\tlak105d.map\t31\t25\t1\t1\t20\t20\tinf\n",
        "outside.scen": SCEN_HEAD + "0\tlak105d.map\t31\t25\t1\t1\t31\t20\t30.5\n",
        "size.scen": SCEN_HEAD + "0\tlak105d.map\t512\t512\t1\t1\t20\t20\t30.5\n",
        "fields.scen": SCEN_HEAD + "0\tlak105d.map\t31\t25\t1\t1\t20\t20\n",
        "text.scen": SCEN_HEAD + "0\tlak105d.map\t31\t25\ta\t1\t20\t20\t30.5\n",
        "version.scen": "version 2\n" + SCEN_OK,
        "empty.scen": SCEN_HEAD,
        "big.txt": "x" * 5000,
        "bom.map": b"\xef\xbb\xbf" + LAK.read_bytes(),  # a UTF-8 byte-order mark is just read
        "bom.scen": b"\xef\xbb\xbf" + (SCEN_HEAD + SCEN_OK).encode(),
        "exits.py": "import sys\n\nsys.exit(0)\n\ndef f():\n    return None\n",
        "exits_in_func.py": "import sys\n\ndef f():\n    sys.exit(3)\n",
    }
    for name, content in files.items():
        path = d / name
        if isinstance(content, str):
            path.write_text(content)
        else:
            path.write_bytes(content)
    os.mkfifo(d / "fifo")
    (d / "folder").mkdir()
    return d


# --------------------------------------------------------------------------- folder set-ups
def _user_folder(t: Path) -> None:
    (t / "out").mkdir()
    (t / "out" / "thesis.tex").write_text("precious")


def _marker(files: dict[str, str]) -> str:
    """A marker as dmeda writes it, recording *files* (name -> the content dmeda wrote)."""
    recorded = {
        name: {"bytes": len(text.encode()), "sha256": hashlib.sha256(text.encode()).hexdigest()}
        for name, text in files.items()
    }
    return json.dumps({"command": "dmeda demo", "files": recorded, "folders": []})


def _dmeda_folder(t: Path) -> None:
    (t / "out").mkdir()
    (t / "out" / "summary.json").write_text("{}")
    (t / "out" / OUTPUT_MARKER).write_text(_marker({"summary.json": "{}"}))


def _dmeda_folder_edited(t: Path) -> None:
    _dmeda_folder(t)
    (t / "out" / "summary.json").write_text('{"notes": "the user\'s"}')


def _copied_marker(t: Path) -> None:
    """The user's folder with a file named like dmeda's and a marker copied from dmeda output."""
    (t / "out").mkdir()
    (t / "out" / "summary.json").write_text('{"mine": true}')
    (t / "out" / OUTPUT_MARKER).write_text(_marker({"summary.json": "{}"}))


def _legacy_dmeda_folder(t: Path) -> None:
    (t / "out").mkdir()
    (t / "out" / "summary.json").write_text("{}")
    (t / "out" / OUTPUT_MARKER).write_text('{"command": "dmeda demo", "files": ["summary.json"]}')


def _dmeda_folder_with_user_file(t: Path) -> None:
    _dmeda_folder(t)
    (t / "out" / "notes.txt").write_text("mine")


def _existing_file(t: Path) -> None:
    (t / "out").write_text("a file")


def _symlink(t: Path) -> None:
    (t / "real").mkdir()
    (t / "out").symlink_to(t / "real")


def _subfolder(t: Path) -> None:
    (t / "sub").mkdir()


def _existing_plot(t: Path) -> None:
    (t / "p.png").write_text("the user's earlier figure")


def _foreign_cache(t: Path) -> None:
    """A shared cache folder ("cache") holding another project's numba kernels."""
    other = t / "cache" / "numba" / ("otherproject_" + "0" * 40)
    other.mkdir(parents=True)
    (other / "kernel.f-3.py311.nbi").write_bytes(b"index")
    (other / "kernel.f-3.py311.1.nbc").write_bytes(b"data")


SETUPS: dict[str, Callable[[Path], None]] = {
    "user": _user_folder,
    "dmeda": _dmeda_folder,
    "dmeda+user": _dmeda_folder_with_user_file,
    "dmeda edited": _dmeda_folder_edited,
    "copied marker": _copied_marker,
    "legacy": _legacy_dmeda_folder,
    "file": _existing_file,
    "symlink": _symlink,
    "sub": _subfolder,
    "plot": _existing_plot,
    "foreign cache": _foreign_cache,
}


# --------------------------------------------------------------------------- the table
@dataclass(frozen=True)
class Case:
    """One CLI invocation: ``{h}`` is the hostile-file folder, the case runs in a fresh folder."""

    cls: str
    argv: tuple[str, ...]
    code: int
    fragment: str
    setup: str | None = None
    env: dict[str, str] = field(default_factory=dict)
    cwd: str = "."


def C(cls: str, argv: str, code: int, fragment: str, **kw: Any) -> Case:
    return Case(cls, tuple(argv.split()), code, fragment, **kw)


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

LIMITS = [
    C("limit", "track --duration 1e7", 2, "limit of 5e+07 (set DMEDA_MAX_SAMPLES"),
    C("limit", "track --dt 1e-7", 2, "needs 3e+08 samples"),
    C("limit", "track --reference {h}/span.json", 2, "the reference's 1e+08 s"),
    C("limit", "track --duration 100", 2, "DMEDA_MAX_SAMPLES", env={"DMEDA_MAX_SAMPLES": "1000"}),
    C(
        "limit",
        "track --duration 10",
        2,
        "DMEDA_MAX_SAMPLES must be a number",
        env={"DMEDA_MAX_SAMPLES": "lots"},
    ),
    C("limit", "analyse observer --sweep-bandwidth 1:300:100000000", 2, "DMEDA_MAX_BATCH"),
    C("limit", "optimize sphere --ants 100000000", 2, "DMEDA_MAX_POPULATION"),
    C("limit", "optimize sphere --ants 1e8", 2, "DMEDA_MAX_POPULATION"),
    C("limit", "optimize sphere --dim 1e8", 2, "--dim 100000000 needs 1e+08"),
    C("limit", "optimize sphere --dim 100000 --ants 50", 2, "--ants 50 in --dim 100000"),
    C("limit", "optimize sphere --iterations 1e9", 2, "DMEDA_MAX_BATCH"),
    C("limit", "bench table1 --runs 1e9 --out o", 2, "DMEDA_MAX_BATCH"),
    C("limit", "bench table1 --workers 100000 --out o", 2, "DMEDA_MAX_WORKERS"),
    # checked before the closed loop is built and before any worker is forked
    C(
        "limit",
        "sweep mass=normal(20,2) --runs 4 --executor process --workers 100000 --out o",
        2,
        "--workers 100000 needs 1e+05 workers, more than the limit of 64 (set DMEDA_MAX_WORKERS",
    ),
    C("limit", "sweep mass=normal(20,2) --executor thread --workers 65 --out o", 2, "DMEDA_MAX_WORKERS"),
    C("limit", "sweep mass=normal(20,2) --threads 100000 --out o", 2, "--threads 100000 needs"),
]

MAPS = [
    C("map", "plan {h}/huge_header.png --start 1,1 --goal 2,2", 2, "(20000 x 20000 cells) needs 4e+08 cells"),
    C("map", "plan {h}/big_header.png --start 1,1 --goal 2,2", 2, "10000 x 10000 cells) needs 1e+08 cells"),
    C(
        "map",
        "plan {h}/small.png --start 1,1 --goal 2,2",
        2,
        "DMEDA_MAX_CELLS",
        env={"DMEDA_MAX_CELLS": "10"},
    ),
    C("map", "plan {h}/truncated.png --start 1,1 --goal 2,2", 2, "cannot decode the image"),
    C("map", "plan {h}/huge.map --start 1,1 --goal 2,2", 2, "100000 x 100000 cells"),
    C("map", "plan {h}/huge.npy --start 1,1 --goal 2,2", 2, "DMEDA_MAX_CELLS"),
    C("map", "plan {h}/vector.npy --start 1,1 --goal 2,2", 2, "must be 2-D or 3-D"),
    C("map", "plan {h}/objects.npy --start 1,1 --goal 2,2", 2, "numbers or booleans"),
    C("map", "plan {h}/garbage.npy --start 1,1 --goal 2,2", 2, "not a plain .npy array"),
    C("map", "plan {h}/ragged.map --start 1,1 --goal 2,2", 2, "ragged"),
    C("map", "plan {h}/badchar.map --start 1,1 --goal 2,2", 2, "unknown map character"),
    C("map", "plan {h}/noheader.map --start 1,1 --goal 2,2", 2, "header lacks 'width'"),
    C("map", "plan {h}/binary.map --start 1,1 --goal 2,2", 2, "not UTF-8"),
    C("map", "plan {h}/fifo --start 1,1 --goal 2,2", 2, "not a regular file"),
    C("map", "plan /dev/zero --start 1,1 --goal 2,2", 2, "not a regular file"),
    C("map", "plan {h}/folder --start 1,1 --goal 2,2", 2, "directory"),
    C("map", "plan {h}/missing.map --start 1,1 --goal 2,2", 2, "not found"),
    C("map", "plan {h}/bom.map --start 1,1 --goal 20,20", 0, "length"),
    C("map", "plan {h}/lak105d.map --scen {h}/bom.scen --json", 0, '"solved": 1'),
    C("map", "plan {h}/" + "m" * 300 + ".map --start 1,1 --goal 2,2", 2, "File name too long"),
    C(
        "map",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2",
        2,
        "DMEDA_MAX_INPUT_BYTES",
        env={"DMEDA_MAX_INPUT_BYTES": "100"},
    ),
]

FILES = [
    C("input file", "track --reference {h}/deep.json", 2, "is not valid JSON: nested too deeply"),
    C("input file", "track --reference {h}/broken.json", 2, "is not valid JSON"),
    C("input file", "track --reference {h}/latin1.json", 2, "not UTF-8"),
    C("input file", "track --reference {h}/fifo", 2, "not a regular file"),
    C("input file", "track --reference /dev/zero", 2, "not a regular file"),
    C("input file", "track --reference {h}/missing.json", 2, "does not exist"),
    C("input file", "track --reference squre", 2, "unknown reference 'squre'"),
    C("input file", "track --config {h}/binary.toml", 2, "binary.toml' is not UTF-8"),
    C("input file", "track --config {h}/deep.toml", 2, "deep.toml: invalid TOML"),
    C("input file", "track --config {h}/bad.toml", 2, "bad.toml: invalid TOML"),
    C("input file", "track --config {h}/fifo", 2, "not a regular file"),
    C("input file", "track --config {h}/folder", 2, "is a folder"),
    C("input file", "track --config {h}/missing.toml", 2, "not found"),
    C("input file", "analyse loop --config {h}/binary.toml", 2, "binary.toml"),
    C("input file", "demo --config {h}/unknown.toml --stages config --out o", 2, "did you mean 'mass'"),
    C(
        "input file",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 -o n_ants=" + "[" * 5000 + "]" * 5000,
        2,
        "nested too deeply",
    ),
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

MODEL_EXPORT = [
    # sys.exit() in a model file is a failed model file (it ended the run with exit 0, no FMU)
    C(
        "model export",
        "fmu export --model {h}/exits.py:f --out x.fmu",
        2,
        "exits.py: running the file failed: it called sys.exit(0)",
    ),
    C(
        "model export",
        "fmu export --model {h}/exits_in_func.py:f --out x.fmu",
        2,
        "f() failed: it called sys.exit(3)",
    ),
    # options the chosen kind would ignore are refused
    C(
        "model export",
        "fmu export --kind controller --disturbance square --out x.fmu",
        2,
        "--disturbance applies to --kind closed-loop",
    ),
    C(
        "model export",
        "fmu export --kind plant --disturbance none --out x.fmu",
        2,
        "--disturbance applies to --kind closed-loop",
    ),
    C(
        "model export",
        "fmu export --kind plant --reference line --out x.fmu",
        2,
        "--reference applies to --kind closed-loop or controller",
    ),
    C(
        "model export",
        "fmu export --model {h}/exits.py:f --kind plant --out x.fmu",
        2,
        "exits.py: running the file failed: it called sys.exit(0)",
    ),
]

SIGNALS = [
    C("signal", "track --delay-signal command", 2, "--delay-signal needs --delay SECONDS > 0"),
    C("signal", "track --delay-signal torque --delay 0", 2, "--delay-signal needs --delay"),
]

SCENARIOS = [
    C(
        "scenario",
        "plan {h}/lak105d.map --scen {h}/other_map.scen",
        2,
        "line 3: the line is for map 'maze512-1-0.map'",
    ),
    C(
        "scenario",
        "plan {h}/lak105d.map --scen {h}/negative_opt.scen",
        2,
        "line 3: optimal length must be finite and >= 0",
    ),
    C("scenario", "plan {h}/lak105d.map --scen {h}/nan_opt.scen", 2, "line 2: optimal length"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/inf_opt.scen", 2, "line 2: optimal length"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/outside.scen", 2, "goal (31, 20) lies outside"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/size.scen", 2, "for a 512 x 512 map, the map is 31 x 25"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/fields.scen", 2, "expected 9 fields"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/text.scen", 2, "non-numeric field"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/version.scen", 2, "unsupported scenario version"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/empty.scen", 2, "has no problems"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/fifo", 2, "not a regular file"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/lak105d.map", 2, "expected 9 fields"),
]

OPTIONS = [
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --seed -1",
        2,
        "argument --seed: expected non-negative integer, got '-1'",
    ),
    C("option", "track --seed -1", 2, "argument --seed: expected non-negative integer"),
    C("option", "optimize sphere --seed -1", 2, "argument --seed: expected non-negative integer"),
    C("option", "demo --out o --seed -1", 2, "argument --seed: expected non-negative integer"),
    C("option", "bench table1 --out o --seed -2", 2, "argument --seed: expected non-negative integer"),
    C("option", "track --seed abc", 2, "argument --seed: expected non-negative integer, got 'abc'"),
    C("option", "track --seed 1.5", 2, "argument --seed: expected non-negative integer"),
    C("option", "plan {h}/lak105d.map --start -1,0 --goal 2,2", 2, "start"),
    C("option", "plan {h}/lak105d.map --start 1 --goal 2,2", 2, "start must be X,Y or X,Y,Z"),
    C("option", "plan {h}/lak105d.map --start a,b --goal 2,2", 2, "start must be integers"),
    C("option", "plan {h}/lak105d.map --start 1,1,1 --goal 2,2", 2, "different dimensions"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --inflate -2",
        2,
        "argument --inflate: expected finite number >= 0",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 --inflate nan", 2, "argument --inflate"),
    C("option", "plan {h}/lak105d.map --start 0,0 --goal 0,0 --trajectory t.json", 2, "no trajectory"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --cell-size 0",
        2,
        "argument --cell-size: expected finite number > 0",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 --v-max -1", 2, "argument --v-max"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --max-iterations 0",
        2,
        "argument --max-iterations: expected positive integer",
    ),
    C(
        "option",
        "plan {h}/lak105d.map --scen {h}/empty.scen --limit 0",
        2,
        "argument --limit: expected positive integer",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 --limit 3", 2, "--limit applies to --scen"),
    C(
        "option",
        "plan {h}/lak105d.map --scen {h}/empty.scen --start 1,1",
        2,
        "either --scen or --start/--goal",
    ),
    C("option", "plan {h}/lak105d.map --scen {h}/empty.scen --plot p.png", 2, "single query"),
    C("option", "plan {h}/lak105d.map --start 1,1", 2, "--start and --goal are required"),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 -o n_ants", 2, "KEY=VALUE"),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 -o nants=3", 2, "did you mean"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 -a astar --heuristic goal",
        2,
        "--heuristic applies",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 -a dijkstra", 2, "invalid choice"),
    C("option", "track --dt 0", 2, "--dt must be > 0"),
    C("option", "track --dt -1", 2, "--dt must be > 0"),
    C("option", "track --dt nan", 2, "--dt must be finite"),
    C("option", "track --duration inf", 2, "--duration must be finite"),
    C("option", "track --duration -3", 2, "--duration must be > 0"),
    C("option", "track --duration 2 --dt 2", 2, "--dt 2 s must be smaller than the simulated time"),
    C("option", "track --duration 1 --delay 1.5", 2, "--delay 1.5 s must be smaller"),
    C("option", "track --noise -0.1", 2, "--noise must be >= 0"),
    C("option", "track --eso-beta1 10", 2, "must be given together"),
    C("option", "track --eso-bandwidth 10 --eso-beta1 1 --eso-beta2 1", 2, "not both"),
    C("option", "track --noise 0.1 --method cvodes", 2, "--noise needs --method rk4"),
    C("option", "track --torque-limit 0", 2, "--torque-limit must be > 0"),
    C("option", "track --method midpoint", 2, "invalid choice"),
    C("option", "track --method euler", 2, "--method euler discretises the controller: it needs --period T"),
    C("option", "track --period 0.01 --dt 3e-3", 2, "--dt 0.003 s must divide --period 0.01 s"),
    C("option", "analyse loop --v-ref nan", 2, "argument --v-ref: expected finite number"),
    C("option", "analyse observer --beta1 -1 --beta2 1", 2, "argument --beta1: expected finite number > 0"),
    C("option", "analyse observer --sweep-bandwidth 1:300", 2, "LO:HI:N"),
    C("option", "analyse observer --sweep-bandwidth 300:1:5", 2, "LO > HI"),
    C("option", "analyse observer --sweep-bandwidth 1:300:5 --beta1 1", 2, "cannot be combined"),
    C("option", "analyse kinematic --kx 0", 2, "argument --kx: expected finite number > 0"),
    C("option", "optimize sphere --dim 0", 2, "argument --dim: expected positive integer"),
    C("option", "optimize sphere --ants -5", 2, "argument --ants: expected positive integer"),
    C("option", "optimize sphre", 2, "did you mean 'sphere'"),
    C("option", "optimize sphere --algorithm antz --dim 2", 2, "unknown optimizer"),
    C("option", "optimize rosenbrock --dim 1", 2, "rosenbrock needs dim >= 2"),
    C("option", "bench table1 --runs 1 --out o", 2, "--runs must be >= 2"),
    C("option", "sweep mass=uniform(15,25) --sampling sobol --runs 10 --out o", 2, "needs a power of 2 runs"),
    C("option", "bench table1 --workers 0 --out o", 2, "argument --workers: expected positive integer"),
    C("option", "bench table1 --executor dask --out o", 2, "needs --scheduler"),
    C("option", "bench table1 --scheduler tcp://x:1 --out o", 2, "needs --executor dask"),
    C("option", "bench table3 --out o", 2, "invalid choice"),
    C("option", "bench table1", 2, "--out"),
    C("option", "demo --out o --stages confg", 2, "unknown demo stage 'confg'"),
    C("option", "report --out o --eso best", 2, "invalid choice"),
    C("option", "frobnicate", 2, "invalid choice"),
    C("option", "", 2, "required"),
    C("option", "track --unknown-option 1", 2, "unrecognized arguments"),
]

# a parameter distribution must stay within the parameter's physical bounds (no impossible
# sample simulated and counted as "diverged"); a truncation is explicit
SWEEPS = [
    C("sweep", "sweep mass=uniform(-30,-10) --out o", 2, "[-30, -10], outside the physical range of mass"),
    C("sweep", "sweep inertia=uniform(-1,-0.5) --out o", 2, "outside the physical range of inertia, [1e-09"),
    C("sweep", "sweep mass=normal(20,100) --out o", 2, "use truncnormal(20,100) to truncate it there"),
    C("sweep", "sweep mass=normal(20,3) --out o", 2, "reaches [-1.1, 41.1] (mean ± 7.03 std)"),
    C("sweep", "sweep mass=truncnormal(-20,1) --out o", 2, "keeps 2.8e-89 of the normal's probability"),
    C("sweep", "sweep friction_theta=scale(-1,1) --out o", 2, "outside the physical range of friction_theta"),
    C("sweep", "sweep kx=uniform(0,5) --out o", 2, "outside the physical range of kx"),
    C("sweep", "sweep mass=truncnormal(20,2,-5,30) --out o", 2, "the truncation leaves the physical range"),
    C("sweep", "sweep mass=truncnormal(20,2,5) --out o", 2, "truncnormal takes 2 or 4 arguments"),
    C("sweep", "sweep mass=uniform(10,30,40) --out o", 2, "uniform takes 2 arguments"),
    # a --model loop: its own parameter names and bounds, the robot's options refused
    C("sweep", "sweep --model cartpole mass=normal(20,2) --out o", 2, "unknown parameter 'mass'"),
    C("sweep", "sweep --model cartpole b_x=uniform(-1,1) --out o", 2, "outside the physical range of b_x"),
    C("sweep", "sweep --model cartpole M=uniform(1,2) --torque-limit 5 --out o", 2, "an option of the robot"),
    C(
        "sweep",
        "sweep --model cartpole M=uniform(1,2) --setpoint inf --out o",
        2,
        "--setpoint must be finite",
    ),
]

# every numeric option of every command, with values it must refuse (message names the option)
_PLAN = "plan {h}/lak105d.map --start 1,1 --goal 2,2"
_NUMERIC: list[tuple[str, str, tuple[str, ...]]] = [
    ("track", "--duration", ("nan", "inf", "-inf", "0", "-1", "abc")),
    ("track", "--dt", ("nan", "inf", "-inf", "0", "-1e-3", "abc")),
    ("track", "--noise", ("nan", "inf", "-1", "abc")),
    ("track", "--delay", ("nan", "inf", "-0.1", "abc")),
    ("track", "--torque-limit", ("nan", "inf", "0", "-5", "abc")),
    ("track", "--eso-bandwidth", ("nan", "inf", "0", "-5", "abc")),
    ("track", "--initial-offset", ("nan", "inf", "-inf", "abc")),
    ("track", "--seed", ("-1", "1.5", "abc", "nan", "1e400")),
    (_PLAN, "--inflate", ("nan", "inf", "-2", "abc")),
    (_PLAN, "--cell-size", ("nan", "inf", "0", "-1", "abc")),
    (_PLAN, "--v-max", ("nan", "inf", "0", "-1")),
    (_PLAN, "--a-max", ("nan", "inf", "0", "-1")),
    (_PLAN, "--omega-max", ("nan", "inf", "0", "-1")),
    (_PLAN, "--seed", ("-1", "1.5", "abc", "1e400")),
    (_PLAN, "--max-iterations", ("0", "-3", "1.5", "abc")),
    (_PLAN, "--max-walks", ("0", "-3", "1.5", "abc")),  # was "termination max_evaluations must be ..."
    ("analyse observer", "--beta1", ("nan", "inf", "0", "-1", "abc")),
    ("analyse observer", "--bandwidth", ("nan", "inf", "0", "-1", "abc")),
    ("analyse observer", "--alpha", ("nan", "0", "-1", "abc")),
    ("analyse observer", "--delta", ("nan", "0", "-1", "abc")),
    ("analyse observer", "--sample-time", ("nan", "inf", "0", "-1")),
    ("analyse observer", "--duration", ("nan", "inf", "0", "-1")),
    ("analyse loop", "--v-ref", ("nan", "inf", "-inf", "abc")),
    ("analyse loop", "--omega-ref", ("nan", "inf", "abc")),
    ("analyse loop", "--eso-bandwidth", ("nan", "0", "-1", "abc")),
    ("analyse kinematic", "--v-ref", ("nan", "inf", "abc")),
    ("analyse kinematic", "--ky", ("nan", "0", "-1", "abc")),
    ("analyse kinematic", "--ktheta", ("nan", "0", "-1", "abc")),
    ("optimize sphere", "--dim", ("0", "-1", "1.5", "abc", "nan")),
    ("optimize sphere", "--iterations", ("0", "-1", "1.5", "abc")),
    ("optimize sphere", "--ants", ("0", "-1", "1.5", "abc")),
    ("optimize sphere", "--seed", ("-1", "1.5", "abc")),
    ("demo --out o", "--seed", ("-1", "1.5", "abc")),
    ("bench table1 --out o", "--seed", ("-1", "abc")),
    ("bench table1 --out o", "--runs", ("0", "-1", "1.5", "abc")),
    ("bench table1 --out o", "--workers", ("0", "-1", "abc")),
    ("fmu cosim x.fmu", "--me-step", ("0", "-1e-3", "nan", "inf", "abc")),
    ("fmu cosim x.fmu", "--tolerance", ("0", "-1", "nan", "abc")),
    ("fmu cosim x.fmu", "--timeout", ("-1", "nan", "abc")),
    ("fmu simulate x.fmu", "--tolerance", ("0", "-1", "nan")),
]
NUMERIC = [
    Case("numeric option", (*prefix.split(), option, value), 2, option)
    for prefix, option, values in _NUMERIC
    for value in values
]

CLI_CASES: list[Case] = (
    OUTPUT_FOLDERS
    + OUTPUT_FILES
    + LIMITS
    + MAPS
    + FILES
    + CACHE
    + MODEL_EXPORT
    + SIGNALS
    + SCENARIOS
    + OPTIONS
    + NUMERIC
    + SWEEPS
)

_TEMP = re.compile(r"\.dmeda-(tmp|old)-")


def _leftovers(folder: Path) -> list[str]:
    return [str(p) for p in folder.rglob("*") if _TEMP.search(p.name)]


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() and not p.is_symlink() else None)
        for p in folder.rglob("*")
    }


@pytest.mark.parametrize("case", CLI_CASES, ids=[f"{c.cls}:{' '.join(c.argv)[:70]}" for c in CLI_CASES])
def test_cli_case(case, h, tmp_path, monkeypatch, capsys):
    for key in ("DMEDA_MAX_SAMPLES", "DMEDA_MAX_CELLS", "DMEDA_MAX_INPUT_BYTES"):
        monkeypatch.delenv(key, raising=False)
    for key in ("DMEDA_CACHE_MAX_BYTES",):
        monkeypatch.delenv(key, raising=False)
    for key, value in case.env.items():
        monkeypatch.setenv(key, value.replace("{h}", str(h)))
    if case.setup:
        SETUPS[case.setup](tmp_path)
    before = _snapshot(tmp_path)
    hostile_before = _snapshot(h)
    monkeypatch.chdir(tmp_path / case.cwd)
    argv = [a.replace("{h}", str(h)) for a in case.argv]
    code = main(argv)
    out, err = capsys.readouterr()
    message = err if code else out
    assert code == case.code, f"exit {code}, expected {case.code}: {err or out}"
    assert case.fragment in message, f"{case.fragment!r} not in {message!r}"
    if code:
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert "dmeda-tmp" not in err and "dmeda-old" not in err, err
        assert out == "", out
    assert _snapshot(tmp_path) == before, "a failing command wrote or changed files"
    assert _snapshot(h) == hostile_before, "an input was changed"
    assert _leftovers(tmp_path) == [] and _leftovers(h) == []
    print(f"exit {code}: {message.strip()}")  # shown by pytest -rP


# --------------------------------------------------------------------------- API cases
@dataclass(frozen=True)
class ApiCase:
    """One library call that must raise *exc* with a message matching *match*."""

    cls: str
    name: str
    call: Callable[[Path, Path], Any]
    exc: type[BaseException]
    match: str


def _api_cases() -> list[ApiCase]:
    from dmeda_ctrl.analysis.observer import parse_sweep_range
    from dmeda_ctrl.config import load_config
    from dmeda_ctrl.errors import (
        ConfigError,
        LimitError,
        MapError,
        OutputPathError,
        ReferenceFileError,
    )
    from dmeda_ctrl.io import OutputFiles, check_output_directory, check_output_file, read_json_file
    from dmeda_ctrl.limits import check_limit
    from dmeda_ctrl.optim import optimizer, problem
    from dmeda_ctrl.planners.mapio import load_map, read_scenario
    from dmeda_ctrl.reference_table import ReferenceTable

    def minimize_big(h: Path, t: Path) -> Any:
        return optimizer("de-mmaco", {"ants": 10**7, "archive": 10}).minimize(problem("sphere", 10), 100)

    def nested_pso(h: Path, t: Path) -> Any:
        return optimizer("pso-ga", {"pso": {"particles": 10**7}}).minimize(problem("sphere", 10), 100)

    def write_report_into_user_folder(h: Path, t: Path) -> Any:
        from dmeda_ctrl.analysis.report import write_report

        _user_folder(t)
        return write_report(t / "out", quick=True, simulate_square=False, force=True)

    def demo_into_file(h: Path, t: Path) -> Any:
        from dmeda_ctrl.demo import run_demo

        _existing_file(t)
        return run_demo(t / "out", stages=["config"])

    def bench_into_user_folder(h: Path, t: Path) -> Any:
        from dmeda_ctrl.bench.experiments import run_bench

        _user_folder(t)
        return run_bench(["table1"], t / "out", quick=True, force=True)

    return [
        ApiCase(
            "limit",
            "check_limit nan",
            lambda h, t: check_limit("samples", float("nan"), "x"),
            LimitError,
            "DMEDA_MAX_SAMPLES",
        ),
        ApiCase(
            "limit",
            "check_limit inf",
            lambda h, t: check_limit("cells", float("inf"), "x"),
            LimitError,
            "DMEDA_MAX_CELLS",
        ),
        ApiCase(
            "limit",
            "problem dim 1e8",
            lambda h, t: problem("sphere", 10**8),
            LimitError,
            "DMEDA_MAX_POPULATION",
        ),
        ApiCase("limit", "minimize 1e7 ants", minimize_big, LimitError, "de-mmaco with 10000000 individuals"),
        ApiCase("limit", "minimize nested pso", nested_pso, LimitError, "DMEDA_MAX_POPULATION"),
        ApiCase(
            "limit",
            "sweep 1e8",
            lambda h, t: parse_sweep_range("1:300:100000000"),
            LimitError,
            "DMEDA_MAX_BATCH",
        ),
        ApiCase("map", "load_map fifo", lambda h, t: load_map(h / "fifo"), MapError, "not a regular file"),
        ApiCase(
            "map",
            "load_map png bomb",
            lambda h, t: load_map(h / "huge_header.png"),
            LimitError,
            "DMEDA_MAX_CELLS",
        ),
        ApiCase(
            "map", "load_map npy header", lambda h, t: load_map(h / "huge.npy"), LimitError, "DMEDA_MAX_CELLS"
        ),
        ApiCase(
            "scenario",
            "read_scenario other map",
            lambda h, t: read_scenario(h / "other_map.scen", map_name="lak105d.map"),
            MapError,
            "line 3",
        ),
        ApiCase(
            "scenario",
            "read_scenario negative",
            lambda h, t: read_scenario(h / "negative_opt.scen"),
            MapError,
            "line 3: optimal length",
        ),
        ApiCase(
            "scenario",
            "read_scenario shape",
            lambda h, t: read_scenario(h / "size.scen", shape=(25, 31)),
            MapError,
            "512 x 512",
        ),
        ApiCase(
            "input file",
            "reference deep JSON",
            lambda h, t: ReferenceTable.load(h / "deep.json"),
            ReferenceFileError,
            "nested too deeply",
        ),
        ApiCase(
            "input file",
            "read_json_file deep",
            lambda h, t: read_json_file(h / "deep.json"),
            ConfigError,
            "nested too deeply",
        ),
        ApiCase(
            "input file",
            "load_config binary",
            lambda h, t: load_config(h / "binary.toml"),
            ConfigError,
            "binary.toml' is not UTF-8",
        ),
        ApiCase(
            "input file",
            "load_config deep",
            lambda h, t: load_config(h / "deep.toml"),
            ConfigError,
            "invalid TOML",
        ),
        ApiCase(
            "input file",
            "load_config fifo",
            lambda h, t: load_config(h / "fifo"),
            ConfigError,
            "not a regular file",
        ),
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
def test_api_case(case, h, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(case.exc, match=re.escape(case.match)):
        case.call(h, tmp_path)
    assert _leftovers(tmp_path) == []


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


def test_negative_start_is_a_value_not_an_option(tmp_path, capsys):
    code = main(["plan", str(LAK), "--start", "-1,0", "--goal", "2,2"])
    err = capsys.readouterr().err
    assert code == 2 and "expected one argument" not in err and "start (-1,0) is outside" in err


def case_counts() -> dict[str, int]:
    """Number of hostile cases per class (CLI and API tables together).

    Returns
    -------
    dict
        Class name -> number of cases, plus ``"total"``.
    """
    counts = Counter(c.cls for c in CLI_CASES) + Counter(c.cls for c in API_CASES)
    return {**dict(sorted(counts.items())), "total": sum(counts.values())}


def test_table_covers_every_class():
    counts = case_counts()
    for cls in (
        "output folder",
        "output file",
        "limit",
        "map",
        "input file",
        "scenario",
        "option",
        "numeric option",
        "cache",
        "model export",
    ):
        assert counts.get(cls, 0) >= 5, counts
