"""Safe FMU reading: typed one-line errors, nothing left half-extracted."""

from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from fmpy import read_model_description
from test_fmu_description import VR, _spec

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.description import model_description_xml
from dmeda_ctrl.fmu.reader import check_members, inspect_fmu, open_fmu, require_variables


def _rewrite(src: Path, dst: Path, rename=None, drop=(), extra=()) -> Path:
    """Copy FMU *src* to *dst*, renaming/dropping members and adding (name, bytes) pairs."""
    rename = rename or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            name = rename.get(info.filename, info.filename)
            zout.writestr(name, zin.read(info.filename))
        for name, data in extra:
            zout.writestr(name, data)
    return dst


def test_open_fmu_extracts_and_cleans_up(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    with open_fmu(cache.plant_fmu(2), required=["x", "tau_r"], workdir=work) as h:
        assert h.interface == "CS" and h.fmi_version == "2.0"
        assert (h.directory / "modelDescription.xml").is_file()
        assert h.vr("x") == 1
        assert not any(p.name == "partial" for p in work.rglob("*"))
        folder = h.directory
    assert not folder.exists() and not list(work.iterdir())


def test_missing_file(tmp_path):
    with pytest.raises(FMUInputError, match=r"FMU file not found: .*nope\.fmu"):
        open_fmu(tmp_path / "nope.fmu")
    with pytest.raises(FMUInputError, match="FMU file not found"):
        inspect_fmu(tmp_path / "nope.fmu")


def test_directory_is_not_an_fmu(tmp_path):
    with pytest.raises(FMUInputError, match="FMU path is not a regular file"):
        open_fmu(tmp_path)


def test_corrupt_archive(tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"this is not a zip archive at all" * 10)
    with pytest.raises(FMUInputError, match="bad.fmu: not a valid FMU archive"):
        open_fmu(bad)
    truncated = tmp_path / "truncated.fmu"
    data = cache.plant_fmu(3).read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(FMUInputError, match="truncated.fmu: not a valid FMU archive"):
        inspect_fmu(truncated)


def test_corrupt_member_leaves_nothing_extracted(tmp_path):
    src = cache.plant_fmu(2)
    dst = tmp_path / "crc.fmu"
    dst.write_bytes(src.read_bytes())
    with zipfile.ZipFile(dst) as zf:
        info = next(i for i in zf.infolist() if i.filename.endswith(".so"))
        offset = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    raw = bytearray(dst.read_bytes())
    for k in range(64):  # damage the compressed data of the binary
        raw[offset + info.compress_size // 2 + k] ^= 0xFF
    dst.write_bytes(bytes(raw))
    work = tmp_path / "work"
    work.mkdir()
    with pytest.raises(FMUInputError, match="crc.fmu: corrupt FMU archive"):
        open_fmu(dst, workdir=work)
    assert not list(work.iterdir())


@pytest.mark.parametrize(
    "member", ["../evil.txt", "/tmp/evil.txt", "resources/../../evil.txt", "C:/evil.txt"]
)
def test_zip_slip_members_are_refused(tmp_path, member):
    dst = _rewrite(cache.plant_fmu(2), tmp_path / "slip.fmu", extra=[(member, b"x")])
    work = tmp_path / "work"
    work.mkdir()
    with pytest.raises(FMUInputError, match="slip.fmu: unsafe archive member"):
        open_fmu(dst, workdir=work)
    with pytest.raises(FMUInputError, match="unsafe archive member"):
        inspect_fmu(dst)
    assert not list(work.iterdir())
    assert not (tmp_path / "evil.txt").exists()


def test_check_members_accepts_normal_names():
    check_members(["modelDescription.xml", "binaries/linux64/a.so", "resources/x/y.txt", "sources/"])
    with pytest.raises(FMUInputError, match="unsafe archive member"):
        check_members(["a/../../b"])


def test_no_binary_for_this_platform(tmp_path):
    import fmpy

    src = cache.plant_fmu(2)
    with zipfile.ZipFile(src) as zf:
        so = next(n for n in zf.namelist() if n.startswith(f"binaries/{fmpy.platform}/"))
    dst = _rewrite(src, tmp_path / "win.fmu", rename={so: "binaries/win64/dmeda_robot.dll"})
    with pytest.raises(FMUInputError, match=r"win.fmu: no binary for this platform \(binaries/linux64/"):
        open_fmu(dst)
    info = inspect_fmu(dst)
    assert info["platforms"] == ["win64"] and not info["runs_here"]


def test_missing_model_description(tmp_path):
    dst = _rewrite(cache.plant_fmu(3), tmp_path / "nomd.fmu", drop=("modelDescription.xml",))
    with pytest.raises(FMUInputError, match="nomd.fmu: modelDescription.xml is missing"):
        open_fmu(dst)


def test_unreadable_model_description(tmp_path):
    dst = _rewrite(
        cache.plant_fmu(3),
        tmp_path / "badmd.fmu",
        drop=("modelDescription.xml",),
        extra=[("modelDescription.xml", b"<fmiModelDescription fmiVersion='2.0'><oops")],
    )
    with pytest.raises(FMUInputError, match="badmd.fmu: modelDescription.xml cannot be read"):
        open_fmu(dst)


def test_missing_expected_variables():
    with pytest.raises(FMUInputError, match=r"missing expected variable\(s\) speed, torque"):
        open_fmu(cache.plant_fmu(3), required=["x", "speed", "torque"])
    with open_fmu(cache.plant_fmu(3)) as h:
        with pytest.raises(FMUInputError, match=r"missing expected variable\(s\) nothing_here"):
            require_variables(h, ["x", "nothing_here"])
        with pytest.raises(FMUInputError, match="no variable named 'zz'"):
            h.vr("zz")


def test_interface_selection():
    with pytest.raises(FMUInputError, match="has no CS interface \\(it has ME\\)"):
        open_fmu(cache.plant_fmu(3), interface="CS")
    with pytest.raises(FMUInputError, match="interface must be one of"):
        open_fmu(cache.plant_fmu(3), interface="XX")
    with open_fmu(cache.plant_fmu(3)) as h:
        assert h.interface == "ME" and h.model_identifier == "dmeda_robot"


def test_inspect_reports_structure():
    info = inspect_fmu(cache.closed_loop_fmu("line", 3))
    assert info["valid"] and info["problems"] == []
    assert info["interfaces"] == ["ModelExchange"] and info["runs_here"]
    assert "z2_v" in info["variables"]["output"] and "position_error" in info["variables"]["output"]
    assert "kv" in info["variables"]["parameter"] and info["n_states"] == 9


def _binary_offsets(path: Path) -> tuple[int, int]:
    """Start offset and size of the compressed data of the FMU's shared library."""
    with zipfile.ZipFile(path) as zf:
        info = next(i for i in zf.infolist() if i.filename.endswith(".so"))
    raw = path.read_bytes()
    name_len = int.from_bytes(raw[info.header_offset + 26 : info.header_offset + 28], "little")
    extra_len = int.from_bytes(raw[info.header_offset + 28 : info.header_offset + 30], "little")
    return info.header_offset + 30 + name_len + extra_len, info.compress_size


def test_corruption_at_many_offsets_is_a_bad_fmu(tmp_path):
    """Damage the deflated binary at 40 offsets: always FMUInputError (never zlib.error), nothing left."""
    src = cache.plant_fmu(2)
    start, size = _binary_offsets(src)
    data = src.read_bytes()
    work = tmp_path / "work"
    work.mkdir()
    kinds = set()
    for k, offset in enumerate(range(start, start + size, max(size // 40, 1))):
        raw = bytearray(data)
        raw[offset] ^= 0x5A if k % 2 else 0xFF
        dst = tmp_path / f"c{k}.fmu"
        dst.write_bytes(bytes(raw))
        with pytest.raises(FMUInputError, match=rf"c{k}.fmu: corrupt FMU archive \(") as err:
            open_fmu(dst, workdir=work)
        kinds.add(str(err.value).split("(")[1].split(" in member ")[0].split(":")[0])
        with pytest.raises(FMUInputError, match="corrupt FMU archive"):
            inspect_fmu(dst)
    assert k >= 39
    assert not list(work.iterdir())
    assert kinds == {"damaged data", "CRC mismatch"}  # inflate errors and CRC mismatches, in words


def test_validate_checks_crcs(tmp_path):
    """A member whose data and CRC disagree (stored, so it inflates fine) is not 'valid'."""
    src = cache.plant_fmu(2)
    dst = tmp_path / "crc.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info.filename))
        zout.writestr("resources/data.txt", b"A" * 4096)
    raw = bytearray(dst.read_bytes())
    pos = raw.rfind(b"A" * 4096)
    raw[pos + 100] = ord("B")
    dst.write_bytes(bytes(raw))
    with pytest.raises(
        FMUInputError, match=r"crc.fmu: corrupt FMU archive \(CRC mismatch in member 'resources/data.txt'\)"
    ):
        inspect_fmu(dst)
    # the same words when extracting: not "zipfile.BadZipFile: Bad CRC-32 for file ..."
    with pytest.raises(
        FMUInputError, match=r"^crc.fmu: corrupt FMU archive \(CRC mismatch in member 'resources/data.txt'\)$"
    ):
        open_fmu(dst, workdir=tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["crc.fmu"]


def test_zip_bomb_is_refused_before_extraction(tmp_path, monkeypatch):
    """A small archive that inflates far beyond its size: LimitError naming the limit, nothing extracted."""
    from dmeda_ctrl.errors import LimitError

    bomb = _rewrite(
        cache.plant_fmu(2), tmp_path / "bomb.fmu", extra=[("resources/zeros.bin", bytes(8 << 20))]
    )
    assert bomb.stat().st_size < 1 << 20
    work = tmp_path / "work"
    work.mkdir()
    with pytest.raises(
        LimitError, match=r"bomb.fmu: member 'resources/zeros.bin' \(compression ratio\).*DMEDA_MAX_FMU_RATIO"
    ):
        open_fmu(bomb, workdir=work)
    with pytest.raises(LimitError, match="DMEDA_MAX_FMU_RATIO"):
        inspect_fmu(bomb)
    monkeypatch.setenv("DMEDA_MAX_FMU_RATIO", "1e6")
    monkeypatch.setenv("DMEDA_MAX_FMU_BYTES", str(4 << 20))
    with pytest.raises(
        LimitError, match=r"bomb.fmu: extracting .* more than the limit of .*DMEDA_MAX_FMU_BYTES"
    ):
        open_fmu(bomb, workdir=work)
    assert not list(work.iterdir())
    monkeypatch.setenv("DMEDA_MAX_FMU_BYTES", str(64 << 20))
    with open_fmu(bomb, workdir=work) as h:  # within raised limits it opens
        assert (h.directory / "resources" / "zeros.bin").stat().st_size == 8 << 20


def test_extraction_folder_names_the_process(tmp_path):
    import os

    from dmeda_ctrl.fmu.reader import TEMP_PREFIX

    with open_fmu(cache.plant_fmu(2), workdir=tmp_path) as h:
        assert h.directory.parent.name.startswith(f"{TEMP_PREFIX}{os.getpid()}_")
        assert TEMP_PREFIX == "dmeda_fmu_"


# -- From the mutation run of dmeda_ctrl/fmu/reader.py ---------------------------------------------
# Tests written from mutation testing of the FMU package (``.ci/mutation dmeda_ctrl/fmu/...``).
#
# Each test checks behaviour a mutant changed while every existing test still passed.  The
# modelDescription tests build a small spec whose value references, dependencies and
# attributes are counted by hand below, write the XML without compiling anything and read
# it back twice: with FMPy (schema-validated, an independent parser that resolves FMI 2
# indices to variables) and with ElementTree for the exact attribute text.


# ------------------------------------------------------------------ reader: open_fmu, inspect_fmu
# The reader only checks that the platform's binary is present (it never loads it), so an
# archive with the modelDescription above and a placeholder binary exercises it without a
# compiler; names and sizes below are counted by hand.
def _fake_fmu(path, fmi=3, interfaces=("me",), binaries=None, extra=()):
    """An FMU archive of the oscillator spec: *interfaces* become the interface elements
    (``modelIdentifier`` ``osc`` for ME, ``osc_cs`` for CS when both exist)."""
    import fmpy

    text = model_description_xml(_spec(), fmi, interfaces[0] or "me", "{token}", 0.01)
    lines = text.split("\n")
    if len(interfaces) == 2:
        at = next(i for i, s in enumerate(lines) if s.startswith("  <ModelExchange"))
        lines.insert(at + 1, '  <CoSimulation modelIdentifier="osc_cs"/>')
    if not interfaces[0]:  # neither interface, maybe an element of the given name instead
        lines = [s for s in lines if not s.startswith(("  <ModelExchange", "  <CoSimulation"))]
    folder = fmpy.platform_tuple if fmi == 3 else fmpy.platform
    if binaries is None:
        binaries = [f"binaries/{folder}/osc.so"]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", "\n".join(lines))
        for name in binaries:
            zf.writestr(name, b"\x7fELF placeholder")
        for name, data in extra:
            zf.writestr(name, data)
    return path


def test_auto_interface_prefers_co_simulation_and_names_its_binary(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    both = ("me", "cs")
    fmu = _fake_fmu(tmp_path / "both.fmu", interfaces=both, binaries=["binaries/x86_64-linux/osc_cs.so"])
    with open_fmu(fmu, workdir=tmp_path) as h:
        assert h.interface == "CS" and h.model_identifier == "osc_cs" and h.fmi_version == "3.0"
        assert h.vr("force") == 5 and sorted(h.variables) == sorted(VR)
    with pytest.raises(
        FMUInputError, match=r"both.fmu: no binary for this platform \(binaries/x86_64-linux/osc.so "
    ):
        open_fmu(fmu, interface="ME", workdir=tmp_path)
    me_only = _fake_fmu(tmp_path / "me.fmu", interfaces=both)  # only the ME binary
    with pytest.raises(
        FMUInputError, match=r"no binary for this platform \(binaries/x86_64-linux/osc_cs.so "
    ):
        open_fmu(me_only, workdir=tmp_path)
    with open_fmu(me_only, interface="ME", workdir=tmp_path) as h:
        assert h.interface == "ME" and h.model_identifier == "osc"
    # FMI 3 binaries live under the platform tuple, FMI 2 ones under the FMI 2 platform name
    wrong = _fake_fmu(tmp_path / "wrong.fmu", binaries=["binaries/linux64/osc.so"])
    with pytest.raises(FMUInputError, match=r"\(binaries/x86_64-linux/osc.so not in the archive\)"):
        open_fmu(wrong, workdir=tmp_path)
    with open_fmu(_fake_fmu(tmp_path / "two.fmu", fmi=2), workdir=tmp_path) as h:
        assert h.fmi_version == "2.0" and h.interface == "ME"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["both.fmu", "me.fmu", "two.fmu", "wrong.fmu"]


def test_an_fmu_without_me_or_cs(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    plain = _fake_fmu(tmp_path / "none.fmu", interfaces=("",))
    with pytest.raises(
        FMUInputError, match="^none.fmu: the FMU declares neither Model Exchange nor Co-Simulation$"
    ):
        open_fmu(plain)
    se = _fake_fmu(tmp_path / "se.fmu", interfaces=("",))
    with zipfile.ZipFile(plain) as zin, zipfile.ZipFile(se, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.replace(
                    b"  <UnitDefinitions>",
                    b'  <ScheduledExecution modelIdentifier="osc"/>\n  <UnitDefinitions>',
                )
            zout.writestr(info.filename, data)
    with pytest.raises(FMUInputError, match="se.fmu: Scheduled Execution is not supported"):
        open_fmu(se)


def test_check_members_normalises_backslashes_and_refuses_nul():
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    check_members(["a", "b/c", "ab:c.txt", "sources/fmi3.c"])  # one character; a colon not at [1]
    for bad in ["..\\evil.txt", "resources\\..\\..\\evil", "C:\\evil.txt", "d:evil", "c:", "\\abs", "a\x00b"]:
        with pytest.raises(FMUInputError, match=r"^arc: unsafe archive member"):
            check_members(["ok.txt", bad], "arc")


def test_archive_sizes_total_and_the_ratio_threshold(tmp_path, monkeypatch):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    from dmeda_ctrl.errors import LimitError
    from dmeda_ctrl.fmu.reader import RATIO_MIN_BYTES, check_archive_sizes

    assert RATIO_MIN_BYTES == 1 << 20
    path = tmp_path / "z.zip"
    sizes = {"empty": 0, "below": RATIO_MIN_BYTES - 1, "text": 10}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, n in sizes.items():
            zf.writestr(name, bytes(n))  # zeros: ratio ~1000, but below the threshold
    with zipfile.ZipFile(path) as zf:
        assert check_archive_sizes(zf) == sum(sizes.values())
    with zipfile.ZipFile(path, "a", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("at", bytes(RATIO_MIN_BYTES))  # exactly the threshold: checked
    with zipfile.ZipFile(path) as zf:
        with pytest.raises(LimitError, match=r"z: member 'at' \(compression ratio\)"):
            check_archive_sizes(zf, "z")
        monkeypatch.setenv("DMEDA_MAX_FMU_RATIO", "1e9")
        assert check_archive_sizes(zf) == sum(sizes.values()) + RATIO_MIN_BYTES
        monkeypatch.setenv("DMEDA_MAX_FMU_BYTES", str(sum(sizes.values()) + RATIO_MIN_BYTES - 1))
        with pytest.raises(LimitError, match="z: extracting 4 archive members"):
            check_archive_sizes(zf, "z")


def test_decode_error_messages_and_failed_extraction_leave_nothing(tmp_path, monkeypatch):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    from dmeda_ctrl.fmu import reader

    fmu = _fake_fmu(tmp_path / "f.fmu")
    work = tmp_path / "work"
    work.mkdir()

    def truncated(self, *args, **kwargs):
        raise EOFError("stream ended early")

    with monkeypatch.context() as m:  # a builtin error type is named without a module
        m.setattr(zipfile.ZipFile, "extractall", truncated)
        with pytest.raises(
            FMUInputError, match=r"^f.fmu: corrupt FMU archive \(EOFError: stream ended early\)$"
        ):
            open_fmu(fmu, workdir=work)
    assert not list(work.iterdir())

    def stuck_rmtree(path, ignore_errors=False, onerror=None):  # a folder that cannot be removed
        if not ignore_errors:
            raise PermissionError(f"cannot remove {path}")

    with monkeypatch.context() as m:  # a failing clean-up must not hide the archive's error
        m.setattr(zipfile.ZipFile, "extractall", truncated)
        m.setattr(reader.shutil, "rmtree", stuck_rmtree)
        with pytest.raises(FMUInputError, match=r"\(EOFError: stream ended early\)$"):
            open_fmu(fmu, workdir=work)
    for left in work.iterdir():
        shutil.rmtree(left)

    def no_rename(src, dst):
        raise PermissionError("rename refused")

    with monkeypatch.context() as m:  # the complete extraction cannot be renamed into place
        m.setattr(reader.os, "replace", no_rename)
        with pytest.raises(FMUInputError, match=r"\(PermissionError: rename refused\)"):
            open_fmu(fmu, workdir=work)
    assert not list(work.iterdir())


def test_handle_close_is_idempotent_and_garbage_collection_cleans_up(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    import gc

    fmu = _fake_fmu(tmp_path / "f.fmu")
    work = tmp_path / "work"
    work.mkdir()
    h = open_fmu(fmu, workdir=work)
    assert (h.directory / "binaries" / "x86_64-linux" / "osc.so").read_bytes() == b"\x7fELF placeholder"
    assert h.directory.name == "fmu" and h.directory.parent.parent == work
    h.close()
    assert not list(work.iterdir())
    (work / "later").mkdir()  # a second close must not touch anything else
    h.close()
    assert [p.name for p in work.iterdir()] == ["later"]
    h = open_fmu(fmu, workdir=work)
    root = h.directory.parent
    del h
    gc.collect()
    assert not root.exists()


def test_inspect_fake_fmu_structure(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    fmu = _fake_fmu(
        tmp_path / "f.fmu",
        interfaces=("me", "cs"),
        binaries=["binaries/x86_64-linux/osc.so", "binaries/aarch64-darwin/osc.dylib"],
        extra=[("binaries/README.txt", b"not a platform"), ("documentation/index.html", b"")],
    )
    info = inspect_fmu(fmu, validate=False)
    assert info["path"] == str(fmu) and info["fmi_version"] == "3.0" and info["model_name"] == "osc"
    assert info["interfaces"] == ["ModelExchange", "CoSimulation"]
    assert info["platforms"] == ["aarch64-darwin", "x86_64-linux"] and info["runs_here"]
    assert info["variables"] == {
        "independent": ["time"],
        "output": ["pos", "vel", "y1", "y2"],
        "local": ["der(pos)", "der(vel)"],
        "input": ["force", "drag"],
        "parameter": ["k", "c"],
    }
    assert info["n_variables"] == 11 and info["n_states"] == 2
    assert info["problems"] == [] and info["valid"]
    elsewhere = _fake_fmu(tmp_path / "g.fmu", fmi=2, interfaces=("cs",), binaries=["binaries/win64/osc.dll"])
    info = inspect_fmu(elsewhere, validate=False)
    assert info["platforms"] == ["win64"] and not info["runs_here"] and info["n_states"] == 0


def test_inspect_checks_crcs_only_when_validating(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    fmu = tmp_path / "crc.fmu"
    with zipfile.ZipFile(_fake_fmu(tmp_path / "f.fmu")) as zin, zipfile.ZipFile(fmu, "w") as zout:
        for info in zin.infolist():  # stored, so the damaged member still "inflates"
            zout.writestr(info.filename, zin.read(info.filename))
        zout.writestr("resources/data.txt", b"A" * 512)
    raw = bytearray(fmu.read_bytes())
    raw[raw.rfind(b"A" * 512) + 7] = ord("B")
    fmu.write_bytes(bytes(raw))
    assert inspect_fmu(fmu, validate=False)["fmi_version"] == "3.0"
    with pytest.raises(FMUInputError, match=r"CRC mismatch in member 'resources/data.txt'"):
        inspect_fmu(fmu, validate=True)


def test_ratio_is_uncompressed_over_compressed_size(tmp_path, monkeypatch):
    """The limit compares file_size / compress_size of the member itself: a limit just below
    the member's ratio refuses it, one just above accepts it.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py.
    """
    from dmeda_ctrl.errors import LimitError
    from dmeda_ctrl.fmu.reader import RATIO_MIN_BYTES, check_archive_sizes

    path = tmp_path / "r.zip"
    data = np.random.default_rng(0).integers(0, 2, RATIO_MIN_BYTES + 5, dtype=np.uint8).tobytes()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("m", data)  # one bit of entropy a byte: a ratio of about 6
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("m")
        ratio = info.file_size / info.compress_size
        below = math.floor(0.75 * ratio)  # the limit is a whole number
        assert ratio / 2 < below < ratio
        monkeypatch.setenv("DMEDA_MAX_FMU_RATIO", str(below))
        with pytest.raises(LimitError, match=r"member 'm' \(compression ratio\)"):
            check_archive_sizes(zf)
        monkeypatch.setenv("DMEDA_MAX_FMU_RATIO", str(math.ceil(ratio)))
        assert check_archive_sizes(zf) == RATIO_MIN_BYTES + 5


def test_handle_repr_close_after_external_removal_and_no_second_delete(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py."""
    fmu = _fake_fmu(tmp_path / "f.fmu")
    work = tmp_path / "work"
    work.mkdir()
    h = open_fmu(fmu, workdir=work)
    text = repr(h)
    assert "f.fmu" in text and "variables" not in text and "_root" not in text  # short repr
    root = h.directory.parent
    shutil.rmtree(root)  # someone else removed it: close() is still quiet
    h.close()
    root.mkdir()  # a new folder at the same place is not the handle's to delete
    h.close()
    assert root.is_dir()


def test_open_is_lenient_about_the_schema_and_inspect_validates_by_default(tmp_path):
    """open_fmu reads a modelDescription that breaks the XSD (an unknown attribute) as long as it
    parses; inspect_fmu checks CRCs unless told not to.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py.
    """
    fmu = _fake_fmu(tmp_path / "f.fmu")
    loose = tmp_path / "loose.fmu"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(loose, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.replace(b"<fmiModelDescription ", b'<fmiModelDescription vendorFlag="1" ', 1)
            zout.writestr(info.filename, data)
    with pytest.raises(Exception):
        read_model_description(str(loose), validate=True)
    with open_fmu(loose, workdir=tmp_path) as h:
        assert h.model_identifier == "osc"
    checked = inspect_fmu(loose)  # FMPy's validation reports the schema problem
    assert not checked["valid"] and any("vendorFlag" in p for p in checked["problems"])
    assert inspect_fmu(loose, validate=False)["problems"] == []
    crc = tmp_path / "crc.fmu"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(crc, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info.filename))
        zout.writestr("resources/data.txt", b"A" * 512)
    raw = bytearray(crc.read_bytes())
    raw[raw.rfind(b"A" * 512) + 7] = ord("B")
    crc.write_bytes(bytes(raw))
    with pytest.raises(FMUInputError, match="CRC mismatch"):
        inspect_fmu(crc)


def test_forged_zero_compressed_size_is_a_ratio_of_the_whole_size(monkeypatch):
    """A forged central directory may declare 0 compressed bytes: no ZeroDivisionError, the
    ratio is taken over one byte (2**20 for a 1 MiB member).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/reader.py.
    """
    from dmeda_ctrl.errors import LimitError
    from dmeda_ctrl.fmu.reader import check_archive_sizes

    class Forged:
        def __init__(self, compress_size):
            info = zipfile.ZipInfo("forged.bin")
            info.file_size, info.compress_size = 1 << 20, compress_size
            self.infos = [info]

        def infolist(self):
            return self.infos

    for declared in (0, 1):
        monkeypatch.setenv("DMEDA_MAX_FMU_RATIO", str((1 << 20) - 1))
        with pytest.raises(LimitError, match=r"forged.bin. \(compression ratio\) needs 1.05e\+06 times"):
            check_archive_sizes(Forged(declared))
        monkeypatch.setenv("DMEDA_MAX_FMU_RATIO", str(1 << 20))
        assert check_archive_sizes(Forged(declared)) == 1 << 20
