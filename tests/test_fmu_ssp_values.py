"""Values of an SSP system (dmeda_ctrl/fmu/ssp_values.py): parameter bindings inline and from
``.ssv`` files, their prefix and linear mappings, the namespace-free lookups, and the refusals
(document type declarations, sources outside the SSP folder, bad typed values)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.ssp_values import (
    NAMESPACES,
    binding_values,
    child,
    children,
    factor_offset,
    local,
    parse_xml,
    resolve_source,
)

SSD, SSC, SSV, SSM = (NAMESPACES[k] for k in ("ssd", "ssc", "ssv", "ssm"))


def _bindings(inner: str) -> ET.Element:
    return ET.fromstring(
        f'<ssd:ParameterBindings xmlns:ssd="{SSD}" xmlns:ssv="{SSV}" xmlns:ssm="{SSM}" xmlns:ssc="{SSC}">'
        f"{inner}</ssd:ParameterBindings>"
    )


def _set(params: str) -> str:
    return f"<ssv:ParameterSet><ssv:Parameters>{params}</ssv:Parameters></ssv:ParameterSet>"


def test_inline_bindings_take_their_typed_values_and_drop_the_prefix(tmp_path):
    holder = _bindings(
        '<ssd:ParameterBinding prefix="plant."><ssd:ParameterValues>'
        + _set(
            '<ssv:Parameter name="plant.m"><ssv:Real value="2.5"/></ssv:Parameter>'
            '<ssv:Parameter name="plant.n"><ssv:Integer value="3"/></ssv:Parameter>'
            '<ssv:Parameter name="plant.on"><ssv:Boolean value="true"/></ssv:Parameter>'
            '<ssv:Parameter name="other"><ssv:String value="x"/></ssv:Parameter>'
        )
        + "</ssd:ParameterValues></ssd:ParameterBinding>"
    )
    values = binding_values(holder, tmp_path, "component plant", "sys.ssd")
    assert values == {"m": 2.5, "n": 3, "on": True, "other": "x"}
    assert type(values["n"]) is int and type(values["m"]) is float
    assert binding_values(None, tmp_path, "component plant", "sys.ssd") == {}


def test_a_mapping_renames_and_transforms_a_value_file(tmp_path):
    """``mass_g`` in grams mapped to ``m`` in kg: 1500 g · 0.001 = 1.5 kg; ``k`` passes as it is."""
    (tmp_path / "values.ssv").write_text(
        f'<ssv:ParameterSet xmlns:ssv="{SSV}" name="p">'
        '<ssv:Parameters><ssv:Parameter name="mass_g"><ssv:Real value="1500"/></ssv:Parameter>'
        '<ssv:Parameter name="k"><ssv:Real value="4"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
    )
    holder = _bindings(
        '<ssd:ParameterBinding source="values.ssv"><ssd:ParameterMapping><ssm:ParameterMapping>'
        '<ssm:MappingEntry source="mass_g" target="m"><ssc:LinearTransformation factor="0.001"/></ssm:MappingEntry>'
        "</ssm:ParameterMapping></ssd:ParameterMapping></ssd:ParameterBinding>"
    )
    assert binding_values(holder, tmp_path, "component plant", "sys.ssd") == {
        "m": pytest.approx(1.5),
        "k": 4.0,
    }


@pytest.mark.parametrize(
    ("params", "match"),
    [
        (
            '<ssv:Parameter name="m"><ssv:Real value="heavy"/></ssv:Parameter>',
            r"parameter m: bad Real value 'heavy'",
        ),
        (
            '<ssv:Parameter name="m"><ssv:Foo value="1"/></ssv:Parameter>',
            "parameter m: parameter without a supported typed value",
        ),
        ('<ssv:Parameter><ssv:Real value="1"/></ssv:Parameter>', "ssv:Parameter without a name"),
    ],
)
def test_bad_parameter_values_are_refused_naming_the_parameter(tmp_path, params, match):
    holder = _bindings(
        f"<ssd:ParameterBinding><ssd:ParameterValues>{_set(params)}</ssd:ParameterValues></ssd:ParameterBinding>"
    )
    with pytest.raises(FMUInputError, match=rf"^sys.ssd: component plant: {match}"):
        binding_values(holder, tmp_path, "component plant", "sys.ssd")


def test_sources_stay_inside_the_ssp_folder(tmp_path):
    assert resolve_source(tmp_path, "resources/a.ssv", "s") == (tmp_path / "resources" / "a.ssv").resolve()
    assert resolve_source(tmp_path, "file:a.ssv", "s") == (tmp_path / "a.ssv").resolve()
    with pytest.raises(FMUInputError, match=r"^s: source '../a.ssv' leaves the SSP folder"):
        resolve_source(tmp_path / "sub", "../a.ssv", "s")
    with pytest.raises(FMUInputError, match="only relative sources are supported, got 'http://x/a.ssv'"):
        resolve_source(tmp_path, "http://x/a.ssv", "s")


def test_parse_xml_refuses_doctypes_and_names_bad_xml(tmp_path):
    bomb = tmp_path / "bomb.ssd"
    bomb.write_text('<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaa">]><x>&a;</x>')
    with pytest.raises(FMUInputError, match="^bomb.ssd: XML document type declarations are not accepted"):
        parse_xml(bomb)
    broken = tmp_path / "broken.ssd"
    broken.write_text("<x><y></x>")
    with pytest.raises(FMUInputError, match=r"^broken.ssd: not valid XML \(mismatched tag"):
        parse_xml(broken)
    good = tmp_path / "good.ssd"
    good.write_text(f'<ssd:System xmlns:ssd="{SSD}"><ssd:Elements/><ssd:Connections/></ssd:System>')
    root = parse_xml(good)
    assert local(root.tag) == "System" and local("plain") == "plain"
    assert local(child(root, "Connections").tag) == "Connections" and child(root, "Units") is None
    assert [local(e.tag) for e in children(root, "Elements")] == ["Elements"]


def test_factor_offset_defaults_to_the_identity_and_refuses_non_finite_numbers():
    assert factor_offset(ET.Element("LinearTransformation"), "t") == (1.0, 0.0)
    assert factor_offset(ET.Element("LinearTransformation", factor="2.5", offset="-1"), "t") == (2.5, -1.0)
    for bad in ({"factor": "inf"}, {"offset": "nan"}, {"factor": "two"}):
        with pytest.raises(FMUInputError, match=r"^here: factor and offset must be finite numbers, got "):
            factor_offset(ET.Element("LinearTransformation", bad), "here: factor and offset")
