"""Units of an SSP system (dmeda_ctrl/fmu/ssp_units.py): the ``ssd:Units`` definitions, the
check along each connection (same unit, converted, refused), the conversion blocks."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.ssp_units import check_units, conversion_blocks, fmu_unit, read_unit_definitions
from dmeda_ctrl.fmu.ssp_values import NAMESPACES
from dmeda_ctrl.fmu.systemspec import SystemSpec

SSD, SSC = NAMESPACES["ssd"], NAMESPACES["ssc"]
#: degC as an SSD defines it: K = 1·degC + 273.15
UNITS = (
    f'<ssd:Units xmlns:ssd="{SSD}" xmlns:ssc="{SSC}">'
    '<ssc:Unit name="degC"><ssc:BaseUnit K="1" offset="273.15"/></ssc:Unit>'
    '<ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>'
    '<ssc:Unit name="one"/>'
    "</ssd:Units>"
)


def test_the_ssd_unit_definitions_are_read_with_factor_and_offset():
    units = read_unit_definitions(ET.fromstring(UNITS), "sys.ssd")
    assert units["degC"] == ((0, 0, 0, 0, 1, 0, 0, 0), 1.0, 273.15)
    assert units["mm"] == ((0, 1, 0, 0, 0, 0, 0, 0), 0.001, 0.0)
    assert units["one"] == ((0,) * 8, 1.0, 0.0)  # no BaseUnit: dimensionless
    assert read_unit_definitions(None, "sys.ssd") == {}


@pytest.mark.parametrize(
    ("unit", "match"),
    [
        ('<ssc:Unit><ssc:BaseUnit m="1"/></ssc:Unit>', "^sys.ssd: ssc:Unit without a name"),
        (
            '<ssc:Unit name="u"><ssc:BaseUnit m="1.5"/></ssc:Unit>',
            "unit 'u': BaseUnit exponents must be integers",
        ),
        (
            '<ssc:Unit name="u"><ssc:BaseUnit m="1" factor="0"/></ssc:Unit>',
            "factor must be finite and non-zero",
        ),
        ('<ssc:Unit name="u"><ssc:BaseUnit m="1" offset="inf"/></ssc:Unit>', "offset finite"),
    ],
)
def test_bad_unit_definitions_are_refused(unit, match):
    units = ET.fromstring(f'<ssd:Units xmlns:ssd="{SSD}" xmlns:ssc="{SSC}">{unit}</ssd:Units>')
    with pytest.raises(FMUInputError, match=match):
        read_unit_definitions(units, "sys.ssd")


def _spec(units: dict[str, str], through: list[tuple[str, str]] | None = None) -> SystemSpec:
    spec = SystemSpec(Path("sys.ssd"), connections=[("a.y", "b.u")], units=units)
    spec.unit_definitions = read_unit_definitions(ET.fromstring(UNITS), "sys.ssd")
    if through:
        spec.connection_units[("a.y", "b.u")] = through
    return spec


def test_connections_in_one_unit_need_no_conversion():
    assert check_units({}, _spec({"a.y": "m", "b.u": "m"})) == {}
    assert check_units({}, _spec({"a.y": "N.m", "b.u": "J"})) == {}  # same base units, factor 1
    assert check_units({}, _spec({"a.y": "m"})) == {}  # one end without a unit


def test_convertible_units_convert_in_an_ssp_system_and_are_refused_in_a_toml_one():
    """m -> mm: b = 1000·a; degC -> K: b = a + 273.15 (the SSD's definition)."""
    assert check_units({}, _spec({"a.y": "m", "b.u": "mm"}), convert=True) == {
        ("a.y", "b.u"): (pytest.approx(1000.0), 0.0)
    }
    assert check_units({}, _spec({"a.y": "degC", "b.u": "K"}), convert=True) == {
        ("a.y", "b.u"): (1.0, 273.15)
    }
    with pytest.raises(FMUInputError, match=r"1 m = 1000 mm\); a system file passes values unconverted"):
        check_units({}, _spec({"a.y": "m", "b.u": "mm"}))


@pytest.mark.parametrize(
    ("units", "through", "match"),
    [
        ({"a.y": "m", "b.u": "s"}, None, r"a.y is 'm' and b.u is 's' \(incompatible units\)"),
        (
            {"a.y": "m", "b.u": "parsec"},
            None,
            r"a.y is 'm' and b.u is 'parsec' \(unit 'parsec' is defined nowhere \(ssd:Units",
        ),
        ({"a.y": "m", "b.u": "m"}, [("connector sys.x", "s")], "a.y is 'm' and connector sys.x is 's'"),
    ],
)
def test_incompatible_or_unknown_units_are_refused_naming_the_connection(units, through, match):
    with pytest.raises(FMUInputError, match=rf"^sys.ssd: connection a.y -> b.u: unit mismatch, {match}"):
        check_units({}, _spec(units, through), convert=True)


def test_a_conversion_block_sits_in_each_converted_connection():
    connections = [("a.y", "b.u"), ("c.y", "d.u")]
    taken = {"a", "b", "c", "d", "unit_1"}
    blocks, wired = conversion_blocks({("a.y", "b.u"): (1.8, 32.0)}, connections, taken)
    assert [b.name for b in blocks] == ["unit_2"] and "unit_2" in taken  # beside the names in use
    assert wired == [("a.y", "unit_2.u"), ("unit_2.y", "b.u"), ("c.y", "d.u")]
    y, _ = blocks[0].function(np.zeros((0, 1)), 100.0, 0.0, np.zeros((0, 1)))
    assert float(y) == pytest.approx(212.0, rel=1e-15)  # 100 degC in degF
    assert fmu_unit(blocks[0], "y") is None  # a native block declares no unit
    lin, wired = conversion_blocks({}, connections, set(), linear={("c.y", "d.u"): (2.0, 0.0)})
    assert wired[-2:] == [("c.y", "unit_1.u"), ("unit_1.y", "d.u")] and lin[0].unit_conversion[-1] == "linear"
    with pytest.raises(
        FMUInputError, match="connection a.y -> b.u: an ssc:LinearTransformation between different"
    ):
        conversion_blocks(
            {("a.y", "b.u"): (2.0, 0.0)}, connections, set(), linear={("a.y", "b.u"): (2.0, 0.0)}
        )


def _feedthrough_ssd(folder: Path, source: str, target: str, units: tuple[str, str] = ("m", "mm")) -> Path:
    """Two FMI 3 Feedthrough FMUs: a.<source> (unit units[0], its input bound to 1.2345678) ->
    b.<target> (unit units[1]), the units given by the SSD (the FMU declares none)."""
    import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py

    (folder / "ft.fmu").write_bytes(cache.reference_fmu("Feedthrough", 3).read_bytes())
    ns = f'xmlns:ssd="{SSD}" xmlns:ssc="{SSC}" xmlns:ssv="{NAMESPACES["ssv"]}"'
    bound = source.replace("output", "input")
    value = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters><ssv:Parameter name="{bound}">'
        '<ssv:Real value="1.2345678"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
        "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )

    def connector(name: str, kind: str, unit: str) -> str:
        return f'<ssd:Connectors><ssd:Connector name="{name}" kind="{kind}"><ssc:Real unit="{unit}"/></ssd:Connector></ssd:Connectors>'

    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {ns} version="1.0" name="f32">
  <ssd:System name="top">
    <ssd:Elements>
      <ssd:Component name="a" source="ft.fmu">{connector(source, "output", units[0])}{value}</ssd:Component>
      <ssd:Component name="b" source="ft.fmu">{connector(target, "input", units[1])}</ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="a" startConnector="{source}" endElement="b" endConnector="{target}"/>
    </ssd:Connections>
  </ssd:System>
  {UNITS.replace(f' xmlns:ssd="{SSD}" xmlns:ssc="{SSC}"', "")}
</ssd:SystemStructureDescription>"""
    path = folder / "f32.ssd"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("units", "conversion"), [(("m", "mm"), (1000.0, 0.0)), (("degC", "K"), (1.0, 273.15))]
)
def test_a_float32_connection_converts_its_units_and_rounds_to_float32(tmp_path, units, conversion):
    """FMI 3 Feedthrough, Float32 m -> Float32 mm (and degC -> K, an offset): the single-precision
    value read exactly, converted in double, rounded to Float32 when set on b (as FMI sets a
    Float32): b's Float32 output is np.float32(factor * float64(a) + offset) bitwise, and that
    rounding is visible (not the double, which the block's own output unit_1.y records)."""
    from dmeda_ctrl.fmu.systemfile import load_system

    path = _feedthrough_ssd(tmp_path, "Float32_continuous_output", "Float32_continuous_input", units)
    system, _ = load_system(path)
    with system:
        block = system.blocks["unit_1"]
        assert block.variables["u"].type == block.variables["y"].type == "Float32"
        factor, offset = block.unit_conversion[2:4]
        assert (factor, offset) == (pytest.approx(conversion[0], rel=1e-15), conversion[1])
        res = system.run(0.03, 0.01)
    a = res.outputs["a.Float32_continuous_output"]
    b = res.outputs["b.Float32_continuous_output"]
    assert a.dtype == b.dtype == np.float32 and np.all(a == np.float32(1.2345678))
    converted = factor * a.astype(np.float64) + offset
    assert np.array_equal(b, np.float32(converted))
    assert np.array_equal(res.outputs["unit_1.y"], converted)  # the double, before the rounding
    assert float(b[0]) != float(converted[0])  # the rounding to Float32 happened


@pytest.mark.parametrize(
    ("source", "target", "match"),
    [
        (
            "Float32_continuous_output",
            "Float64_continuous_input",
            r"type mismatch \(a.Float32_continuous_output is Float32, b.Float64_continuous_input is "
            r"Float64\); the unit conversion computes in double precision, but a connection joins",
        ),
        (
            "Int32_output",
            "Int32_input",
            "a unit conversion applies to Float64/Float32 \\(Real\\) variables, a.Int32_output is Int32",
        ),
    ],
)
def test_a_conversion_between_other_types_is_refused_saying_why(tmp_path, source, target, match):
    from dmeda_ctrl.fmu.systemfile import load_system

    path = _feedthrough_ssd(tmp_path, source, target)
    if source.startswith("Int"):  # an integer binding
        path.write_text(path.read_text().replace('<ssv:Real value="1.2345678"/>', '<ssv:Integer value="3"/>'))
    with pytest.raises(FMUInputError, match=rf"^f32.ssd: connection a.{source} -> b.{target}: {match}"):
        load_system(path)
