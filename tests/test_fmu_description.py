"""The modelDescription of an exported FMU (``dmeda_ctrl/fmu/description.py``).

Each test checks behaviour a mutant changed while every existing test still passed.  The
tests build a small spec whose value references, dependencies and
attributes are counted by hand below, write the XML without compiling anything and read
it back twice: with FMPy (schema-validated, an independent parser that resolves FMI 2
indices to variables) and with ElementTree for the exact attribute text.
"""

from __future__ import annotations

import datetime as dt
import re
import xml.etree.ElementTree as ET

import casadi as ca
import pytest
from fmpy import read_model_description

from dmeda_ctrl._version import __version__
from dmeda_ctrl.fmu.description import (
    build_description_xml,
    instantiation_token,
    interface_name,
    model_description_xml,
)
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
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/description.py."""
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
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/description.py."""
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
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/description.py."""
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
    """The raw numbers FMPy resolves: FMI 2 uses 1-based indices of ScalarVariable, FMI 3 VRs.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/description.py.
    """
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
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/description.py."""
    with pytest.raises(ValueError, match="interface must be 'me' or 'cs', got 'xx'"):
        model_description_xml(_spec(), 3, "xx", "{t}", 0.01)
    with pytest.raises(ValueError, match="fmi must be 2 or 3, got 1"):
        model_description_xml(_spec(), 1, "me", "{t}", 0.01)


def test_build_description_names_the_fmi3_source():
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/description.py."""
    root = ET.fromstring(build_description_xml(_spec()).encode())
    assert root.tag == "fmiBuildDescription" and root.get("fmiVersion") == "3.0"
    config = root.find("BuildConfiguration")
    assert config is not None and config.get("modelIdentifier") == "osc"
    assert [(s.get("language"), [f.get("name") for f in s]) for s in config] == [("C99", ["fmi3.c"])]


def test_instantiation_token_depends_on_everything_it_hashes():
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/description.py."""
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
