"""Safe FMU reading: typed one-line errors, nothing left half-extracted."""

from __future__ import annotations

import zipfile
from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import pytest

from dmeda_ctrl.errors import FMUInputError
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
