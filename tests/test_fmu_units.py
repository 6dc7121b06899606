"""SI units of exported FMU variables (dmeda_ctrl/fmu/units.py): parsing to base units, the
derivative's unit, the ``UnitDefinitions`` block; bad unit strings refused in one line."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.units import BaseUnit, derivative_unit, parse_unit, unit_definitions_xml

#: exponents in the order kg, m, s, A, K, mol, cd, rad
_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _exps(**powers: int) -> tuple[int, ...]:
    return tuple(powers.get(b, 0) for b in _ORDER)


@pytest.mark.parametrize(
    ("unit", "factor", "exponents"),
    [
        ("N.m", 1.0, _exps(kg=1, m=2, s=-2)),  # a torque: kg m^2 s^-2
        ("m/s2", 1.0, _exps(m=1, s=-2)),
        ("1/s", 1.0, _exps(s=-1)),
        ("kg.m2", 1.0, _exps(kg=1, m=2)),
        ("km/h", 1000.0 / 3600.0, _exps(m=1, s=-1)),
        ("rpm", 2.0 * math.pi / 60.0, _exps(s=-1, rad=1)),
        ("deg/s", math.pi / 180.0, _exps(s=-1, rad=1)),
        ("mm2", 1e-6, _exps(m=2)),
        ("V.A", 1.0, _exps(kg=1, m=2, s=-3)),  # volt times ampere is a watt
        ("m-1", 1.0, _exps(m=-1)),
    ],
)
def test_a_unit_parses_to_its_si_base_units(unit, factor, exponents):
    """Factors and exponents against the SI definitions written out by hand (rel 1e-15)."""
    parsed = parse_unit(unit)
    assert parsed.exponents == exponents
    assert parsed.factor == pytest.approx(factor, rel=1e-15)


def test_equal_quantities_written_differently_agree():
    assert parse_unit("W") == parse_unit("J/s") == parse_unit("N.m/s") == parse_unit("V.A")
    assert parse_unit("Hz").exponents == parse_unit("1/s").exponents


@pytest.mark.parametrize(
    ("unit", "reason"),
    [
        ("furlong", "unknown unit symbol 'furlong'"),
        ("m/s/s", "use one '/' with a denominator after it"),
        ("m/", "use one '/' with a denominator after it"),
        ("", "empty or padded unit"),
        (" m", "empty or padded unit"),
        ("m.2", "unknown unit symbol '2'"),
    ],
)
def test_a_bad_unit_is_one_line_naming_what_carries_it(unit, reason):
    with pytest.raises(
        FMUInputError, match=rf"^states entry 'q': bad unit .*\({reason}\); write factors"
    ) as info:
        parse_unit(unit, "states entry 'q'")
    assert "\n" not in str(info.value) and "known symbols: kg, g, m" in str(info.value)


@pytest.mark.parametrize(
    ("unit", "derivative"),
    [("", "1/s"), ("m", "m/s"), ("m/s", "m/s2"), ("m/s2", "m/s3"), ("rad", "rad/s"), ("1/m", "1/m.s")],
)
def test_the_derivative_unit_divides_by_a_second(unit, derivative):
    assert derivative_unit(unit) == derivative
    # the same base units as the state's divided by s
    state, rate = parse_unit(unit or "1"), parse_unit(derivative)
    assert rate.exponents == tuple(e - (b == "s") for e, b in zip(state.exponents, _ORDER))


def test_the_unit_definitions_block_declares_each_unit_once():
    lines = unit_definitions_xml(["m/s", "", "N.m", "m/s", "deg"], indent="")
    root = ET.fromstring("\n".join(lines))
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.findall("Unit")}
    assert list(units) == ["N.m", "deg", "m/s"]  # sorted, the duplicate and "" dropped
    assert units["N.m"] == {"kg": "1", "m": "2", "s": "-2"}
    assert units["m/s"] == {"m": "1", "s": "-1"}
    assert float(units["deg"]["factor"]) == math.pi / 180.0 and units["deg"]["rad"] == "1"
    assert unit_definitions_xml(["", ""]) == []
    assert BaseUnit(1.0, _exps()).xml() == "<BaseUnit/>"
    with pytest.raises(FMUInputError, match="bad unit 'parsec'"):
        unit_definitions_xml(["m", "parsec"])
