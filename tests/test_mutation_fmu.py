"""Tests written from mutation testing of the FMU package (``.ci/mutation dmeda_ctrl/fmu/...``).

Each test checks behaviour a mutant changed while every existing test still passed.  The
modelDescription tests build a small spec whose value references, dependencies and
attributes are counted by hand below, write the XML without compiling anything and read
it back twice: with FMPy (schema-validated, an independent parser that resolves FMI 2
indices to variables) and with ElementTree for the exact attribute text.
"""

from __future__ import annotations

import datetime as dt
import math
import re
import shutil
import xml.etree.ElementTree as ET
import zipfile

import casadi as ca
import numpy as np
import pytest
from fmpy import read_model_description

from dmeda_ctrl._version import __version__
from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.description import (
    build_description_xml,
    instantiation_token,
    interface_name,
    model_description_xml,
)
from dmeda_ctrl.fmu.reader import check_members, inspect_fmu, open_fmu
from dmeda_ctrl.fmu.spec import FMUVariable, ModelSpec

# ------------------------------------------------------------------ modelDescription.xml
#: value references by hand: time 0, states 1-2, derivatives 3-4, inputs 5-6, parameters 7-8,
#: outputs 9-10 (spec.vr_* mirror c/dmeda_core.h).
VR = {
    "time": 0, "pos": 1, "vel": 2, "der(pos)": 3, "der(vel)": 4, "force": 5, "drag": 6, "k": 7, "c": 8,
    "y1": 9, "y2": 10,
}  # fmt: skip


def _spec(k: float = 3.0, unit: str = "m", scale: float = 1.0) -> ModelSpec:
    """A damped oscillator: der(pos) = vel, der(vel) = force - k pos - c vel - drag vel;
    y1 = pos + force, y2 = k vel + drag (so der(pos) <- vel, der(vel) <- pos, vel, force,
    drag; y1 <- pos, force; y2 <- vel, drag)."""
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    xdot = ca.vertcat(x[1], scale * u[0] - p[0] * x[0] - p[1] * x[1] - u[1] * x[1])
    y = ca.vertcat(x[0] + u[0], p[0] * x[1] + u[1])
    return ModelSpec(
        identifier="osc",
        description="a damped oscillator",
        states=(
            FMUVariable("pos", 0.5, "position", unit, minimum=-1.0, maximum=2.0),
            FMUVariable("vel", 0.0, "velocity", "m/s"),
        ),
        inputs=(
            FMUVariable("force", 0.25, "force per mass", "m/s2"),
            FMUVariable("drag", -0.5, "drag", "1/s"),
        ),
        parameters=(
            FMUVariable("k", k, "stiffness", "1/s2"),
            FMUVariable("c", 0.5, "damping", "1/s", minimum=0.0),
        ),
        outputs=(FMUVariable("y1", 0.0, "pos + force"), FMUVariable("y2", 0.0, "k vel", "m/s3")),
        function=ca.Function("f", [t, x, u, p], [xdot, y]),
        stop_time=4.0,
        start_time=1.0,
    )


def _write(tmp_path, fmi: int, interface: str):
    text = model_description_xml(_spec(), fmi, interface, "{token}", 0.01)
    path = tmp_path / f"md{fmi}{interface}.xml"
    path.write_text(text)
    md = read_model_description(
        str(path), validate=True, validate_variable_names=True, validate_model_structure=True
    )
    return md, ET.fromstring(text.encode())


def _names(unknowns) -> list[tuple[str, list[str] | None]]:
    return [
        (u.variable.name, None if u.dependencies is None else [d.name for d in u.dependencies])
        for u in unknowns
    ]


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("interface", ["me", "cs"])
def test_model_structure_by_hand(tmp_path, fmi, interface):
    md, root = _write(tmp_path, fmi, interface)
    me = interface == "me"
    own = ["pos"] if me else []  # a CS FMU's outputs do not depend on its (hidden) states
    assert _names(md.outputs) == [
        ("pos", []),
        ("vel", []),
        ("y1", [*own, "force"]),
        ("y2", ["vel", "drag"] if me else ["drag"]),
    ]
    if me:
        assert _names(md.derivatives) == [
            ("der(pos)", ["vel"]),
            ("der(vel)", ["pos", "vel", "force", "drag"]),
        ]
        initial = ["der(pos)", "der(vel)", "y1", "y2"]
    else:
        assert md.derivatives == []
        tag = "ModelStructure/Derivatives" if fmi == 2 else "ModelStructure/ContinuousStateDerivative"
        assert root.find(tag) is None  # no empty element either
        initial = ["y1", "y2"]
    assert [u.variable.name for u in md.initialUnknowns] == initial
    assert all(u.dependencies is None for u in md.initialUnknowns)  # None = depends on everything


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("interface", ["me", "cs"])
def test_variables_by_hand(tmp_path, fmi, interface):
    md, root = _write(tmp_path, fmi, interface)
    var = {v.name: v for v in md.modelVariables}
    names = [n for n in VR if interface == "me" or not n.startswith("der(")]
    assert [v.name for v in md.modelVariables] == names  # value-reference order
    assert {n: var[n].valueReference for n in names} == {n: VR[n] for n in names}
    want = {  # causality, variability, start, unit, description
        "time": ("independent", "continuous", None, "s", "simulation time"),
        "pos": ("output", "continuous", "0.5", "m", "position"),
        "vel": ("output", "continuous", "0.0", "m/s", "velocity"),
        "force": ("input", "continuous", "0.25", "m/s2", "force per mass"),
        "drag": ("input", "continuous", "-0.5", "1/s", "drag"),
        "k": ("parameter", "tunable", "3.0", "1/s2", "stiffness"),
        "c": ("parameter", "tunable", "0.5", "1/s", "damping"),
        "y1": ("output", "continuous", None, None, "pos + force"),
        "y2": ("output", "continuous", None, "m/s3", "k vel"),
        "der(pos)": ("local", "continuous", None, "m/s", "time derivative of pos"),
        "der(vel)": ("local", "continuous", None, "m/s2", "time derivative of vel"),
    }
    for n in names:
        v = var[n]
        assert (v.causality, v.variability, v.start, v.unit, v.description) == want[n], n
    assert (var["pos"].min, var["pos"].max) == ("-1.0", "2.0")
    assert (var["c"].min, var["c"].max) == ("0.0", None)
    assert var["vel"].min is None and var["vel"].max is None
    # the written attribute (FMPy fills in the standard's defaults)
    initial = {
        e.get("name"): e.get("initial") for e in root.iter("Float64" if fmi == 3 else "ScalarVariable")
    }
    assert initial["pos"] == initial["vel"] == initial["k"] == initial["c"] == "exact"
    assert initial["force"] is None and initial["time"] is None
    calculated = None if fmi == 3 else "calculated"  # FMI 3 leaves the default out
    assert [initial[n] for n in names if n in ("y1", "y2") or n.startswith("der(")] == [calculated] * (
        4 if interface == "me" else 2
    )
    if interface == "me":
        assert var["der(pos)"].derivative is var["pos"] and var["der(vel)"].derivative is var["vel"]
    assert all(var[n].derivative is None for n in names if not n.startswith("der("))
    units = {u.name for u in md.unitDefinitions}
    assert units >= {"s", "m", "m/s", "m/s2", "1/s2", "1/s", "m/s3"}


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("interface", ["me", "cs"])
def test_header_and_experiment(tmp_path, fmi, interface):
    before = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
    md, root = _write(tmp_path, fmi, interface)
    after = dt.datetime.now(dt.timezone.utc)
    assert md.fmiVersion == f"{fmi}.0" and md.modelName == "osc" and md.description == "a damped oscillator"
    assert md.guid == "{token}" and md.generationTool == f"dmeda_ctrl {__version__}"
    assert md.variableNamingConvention == "structured"
    stamp = root.get("generationDateAndTime")
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", stamp)
    when = dt.datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=dt.timezone.utc)
    assert before <= when <= after  # UTC, now
    ex = md.defaultExperiment
    assert (ex.startTime, ex.stopTime, ex.tolerance, ex.stepSize) == ("1.0", "4.0", "1e-06", "0.01")
    element = root.find(interface_name(interface))
    assert element is not None and element.get("modelIdentifier") == "osc"
    other = root.find(interface_name("cs" if interface == "me" else "me"))
    assert other is None
    flag = "State" if fmi == 3 else "state"
    caps = {f"canGetAndSetFMU{flag}": "true", f"canSerializeFMU{flag}": "true"}
    caps["providesDirectionalDerivatives" if fmi == 3 else "providesDirectionalDerivative"] = "true"
    if interface == "cs":
        caps["canHandleVariableCommunicationStepSize"] = "true"
    elif fmi == 3:
        caps["needsCompletedIntegratorStep"] = "false"
    else:
        caps["completedIntegratorStepNotNeeded"] = "true"
    assert {k: element.get(k) for k in caps} == caps
    if fmi == 2:
        assert root.get("numberOfEventIndicators") == "0"
        assert [f.get("name") for f in element.iter("File")] == ["fmi2.c"]


def test_fmi2_indices_and_fmi3_value_references_in_the_text(tmp_path):
    """The raw numbers FMPy resolves: FMI 2 uses 1-based indices of ScalarVariable, FMI 3 VRs."""
    _, root = _write(tmp_path, 2, "me")
    index = {v.get("name"): k for k, v in enumerate(root.iter("ScalarVariable"), start=1)}
    assert index == {n: VR[n] + 1 for n in VR}  # ME rows are in value-reference order
    real = {v.get("name"): v.find("Real") for v in root.iter("ScalarVariable")}
    assert real["der(vel)"].get("derivative") == str(index["vel"])
    assert real["y1"].attrib == {}  # no unit, no start: a bare <Real/>
    outputs = root.find("ModelStructure/Outputs")
    deps = [(u.get("index"), u.get("dependencies")) for u in outputs]
    assert deps == [("2", ""), ("3", ""), ("10", "2 6"), ("11", "3 7")]
    causal = {v.get("name"): v.get("initial") for v in root.iter("ScalarVariable")}
    assert causal["y1"] == causal["der(pos)"] == "calculated" and causal["force"] is None
    _, root = _write(tmp_path, 3, "me")
    ders = [(e.get("valueReference"), e.get("dependencies")) for e in root.iter("ContinuousStateDerivative")]
    assert ders == [("3", "2"), ("4", "1 2 5 6")]
    assert [e.get("valueReference") for e in root.iter("InitialUnknown")] == ["3", "4", "9", "10"]
    assert all("dependencies" not in e.attrib for e in root.iter("InitialUnknown"))
    floats = {e.get("name"): e for e in root.iter("Float64")}
    assert floats["der(vel)"].get("derivative") == "2" and "initial" not in floats["y1"].attrib


def test_model_description_bad_interface_or_version():
    with pytest.raises(ValueError, match="interface must be 'me' or 'cs', got 'xx'"):
        model_description_xml(_spec(), 3, "xx", "{t}", 0.01)
    with pytest.raises(ValueError, match="fmi must be 2 or 3, got 1"):
        model_description_xml(_spec(), 1, "me", "{t}", 0.01)


def test_build_description_names_the_fmi3_source():
    root = ET.fromstring(build_description_xml(_spec()).encode())
    assert root.tag == "fmiBuildDescription" and root.get("fmiVersion") == "3.0"
    config = root.find("BuildConfiguration")
    assert config is not None and config.get("modelIdentifier") == "osc"
    assert [(s.get("language"), [f.get("name") for f in s]) for s in config] == [("C99", ["fmi3.c"])]


def test_instantiation_token_depends_on_everything_it_hashes():
    base = instantiation_token(_spec(), 3, "me", 0.01)
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}", base)
    assert instantiation_token(_spec(), 3, "me", 0.01) == base  # deterministic
    others = [
        instantiation_token(_spec(), 2, "me", 0.01),  # version
        instantiation_token(_spec(), 3, "cs", 0.01),  # interface
        instantiation_token(_spec(), 3, "me", 0.02),  # step
        instantiation_token(_spec(k=4.0), 3, "me", 0.01),  # a start value
        instantiation_token(_spec(unit="cm"), 3, "me", 0.01),  # a unit
        instantiation_token(_spec(scale=2.0), 3, "me", 0.01),  # only the function differs
    ]
    assert len({base, *others}) == len(others) + 1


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
    check_members(["a", "b/c", "ab:c.txt", "sources/fmi3.c"])  # one character; a colon not at [1]
    for bad in ["..\\evil.txt", "resources\\..\\..\\evil", "C:\\evil.txt", "d:evil", "c:", "\\abs", "a\x00b"]:
        with pytest.raises(FMUInputError, match=r"^arc: unsafe archive member"):
            check_members(["ok.txt", bad], "arc")


def test_archive_sizes_total_and_the_ratio_threshold(tmp_path, monkeypatch):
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
    the member's ratio refuses it, one just above accepts it."""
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
    parses; inspect_fmu checks CRCs unless told not to."""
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
    ratio is taken over one byte (2**20 for a 1 MiB member)."""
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
