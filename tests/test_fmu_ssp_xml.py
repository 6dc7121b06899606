"""The XML pieces of an exported SSD (dmeda_ctrl.fmu.ssp_xml), each parsed back with the
standard library's XML reader where it is an element."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from types import SimpleNamespace

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu import ssp_xml as X
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.ssp_nested import SspConnector
from dmeda_ctrl.fmu.ssp_values import NAMESPACES

_NS = " ".join(f'xmlns:{p}="{uri}"' for p, uri in NAMESPACES.items())


def _parse(element: str) -> ET.Element:
    """*element* parsed inside a root that declares the SSP prefixes."""
    return ET.fromstring(f"<root {_NS}>{element}</root>")[0]


@pytest.fixture(scope="module")
def plant():
    block = FMUBlock("plant", cache.plant_fmu(2))
    yield block
    block.close()


def test_text_xml_cannot_hold_is_refused_naming_what_it_is() -> None:
    assert X.xml_text("tab\tand newline\n", "name") == "tab\tand newline\n"
    with pytest.raises(FMUInputError, match=r"SSP export: label 'a\\x01b' holds the character '\\x01'"):
        X.xml_text("a\x01b", "label")


def test_attributes_are_escaped_in_order_and_none_is_left_out() -> None:
    text = X.xml_attributes(name='a "quoted" <b> & c', unit=None, kind="output")
    assert text == ' name=\'a "quoted" &lt;b&gt; &amp; c\' kind="output"'
    assert X.xml_attributes() == ""
    with pytest.raises(FMUInputError, match="SSP export: kind 'x\\\\x07' holds"):
        X.xml_attributes(kind="x\x07")


@pytest.mark.parametrize(
    ("value", "tag", "text"),
    [
        (True, "Boolean", "true"),
        (np.bool_(False), "Boolean", "false"),
        (3, "Integer", "3"),
        (np.int64(-(2**31)), "Integer", str(-(2**31))),
        (0.1, "Real", "0.1"),
        (np.float64(1e-300), "Real", "1e-300"),
        ("a <b>", "String", "a <b>"),
    ],
)
def test_typed_values_read_back_as_given(value, tag: str, text: str) -> None:
    el = _parse(X.typed_value(value, "plant.v"))
    assert el.tag == f"{{{NAMESPACES['ssv']}}}{tag}"
    assert el.get("value") == text
    if tag == "Real":  # shortest exact digits: the same double back (tolerance 0)
        assert float(el.get("value")) == float(value)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (2**31, r"plant\.n: the integer 2147483648 is outside the range of SSP 1\.0's ssv:Integer \(32 bits"),
        (float("nan"), r"plant\.v: the value nan is not finite"),
        (float("-inf"), r"plant\.v: the value -inf is not finite"),
        (np.zeros(2), r"has no SSP 1\.0 form \(scalars only, no arrays\)"),
        ("bell\x07", r"the string 'bell\\x07' holds the character"),
    ],
)
def test_values_ssp_cannot_hold_are_refused(value, message: str) -> None:
    what = "plant.n" if isinstance(value, int) else "plant.v"
    with pytest.raises(FMUInputError, match=message):
        X.typed_value(value, what)


def test_connectors_are_the_scalar_inputs_and_outputs_with_their_units(plant) -> None:
    names = X.connector_names(plant)
    assert names["x"] == names["tau_r"] == "Real"
    assert "mass" not in names and "time" not in names  # a parameter, the independent variable
    assert X.connector_names(plant, extra=("mass",))["mass"] == "Real"
    assert X.connector_unit(plant, "v") == "m/s"
    # the FMU's unit first, the SSD's only where the FMU has none
    assert X.connector_unit(plant, "v", {"plant.v": "km/h"}) == "m/s"
    # a variable the FMU gives no unit (a stand-in: the plant's all have one) takes the SSD's
    bare = SimpleNamespace(
        name="b", handle=SimpleNamespace(variables={"u": SimpleNamespace(unit=None, declaredType=None)})
    )
    assert X.connector_unit(bare, "u", {"b.u": "km/h"}) == "km/h"
    assert X.connector_unit(bare, "u") is None
    els = [_parse(e) for e in X.connector_elements(plant, {})]
    x = next(e for e in els if e.get("name") == "x")
    assert x.get("kind") == "output"
    assert x[0].tag == f"{{{NAMESPACES['ssc']}}}Real" and x[0].get("unit") == "m"
    assert len(els) == len(names)


def test_a_connected_variable_without_a_connector_is_refused(plant) -> None:
    with pytest.raises(FMUInputError, match=r"plant\.time is connected but has no SSP 1\.0 connector"):
        X.connector_elements(plant, {}, extra=("time",))


def test_units_come_from_the_ssd_then_the_fmus_then_the_notation(plant) -> None:
    ssd = {"m": ([0, 1, 0, 0, 0, 0, 0, 0], 1000.0, 0.0)}  # the SSD's definition wins
    lines = X.units_element({"plant": plant}, {"m", "rad/s", "furlong"}, ssd)
    assert lines[0] == "<ssd:Units>" and lines[-1] == "</ssd:Units>"
    units = {u.get("name"): u[0].attrib for u in _parse("".join(lines))}
    assert units["m"] == {"m": "1", "factor": "1000.0"}
    assert units["rad/s"] == {"s": "-1", "rad": "1"}
    assert "furlong" not in units  # defined nowhere: left as the name alone
    assert X.units_element({}, {"furlong"}, {}) == []


def test_bindings_hold_every_value_and_none_without_values() -> None:
    assert X.parameter_bindings("plant", {}) == []
    el = _parse("".join(X.parameter_bindings("plant", {"mass": 20.0, "n": 2, "on": True})))
    params = el.findall(".//ssv:Parameter", {"ssv": NAMESPACES["ssv"]})
    assert [(p.get("name"), p[0].get("value")) for p in params] == [
        ("mass", "20.0"),
        ("n", "2"),
        ("on", "true"),
    ]
    sets = el.findall(".//ssv:ParameterSet", {"ssv": NAMESPACES["ssv"]})
    assert sets[0].get("name") == "plant_values"
    with pytest.raises(FMUInputError, match=r"robot\.drive\.gain: the value inf is not finite"):
        X.parameter_bindings("robot.drive", {"gain": float("inf")}, "drive")


def test_connections_with_and_without_a_transformation() -> None:
    assert X.linear_transformation(None) == ""
    plain = _parse(X.connection_element("plant", "x", "ctrl", "x", ""))
    assert plain.attrib == {
        "startElement": "plant",
        "startConnector": "x",
        "endElement": "ctrl",
        "endConnector": "x",
    }
    assert len(plain) == 0
    # a system's own connector: no element named
    scaled = _parse(X.connection_element(None, "in", "ctrl", "x", X.linear_transformation((0.001, 2.5))))
    assert "startElement" not in scaled.attrib
    assert scaled[0].attrib == {"factor": "0.001", "offset": "2.5"}


def test_a_system_connector_keeps_its_type_and_attributes() -> None:
    typed = _parse(X.system_connector(SspConnector("speed", "input", "Real", {"unit": "m/s"})))
    assert typed.attrib == {"name": "speed", "kind": "input"}
    assert typed[0].tag == f"{{{NAMESPACES['ssc']}}}Real" and typed[0].get("unit") == "m/s"
    untyped = _parse(X.system_connector(SspConnector("flag", "output", None, {})))
    assert len(untyped) == 0
