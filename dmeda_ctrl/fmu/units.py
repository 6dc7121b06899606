"""SI units of exported FMU variables: parsing, derivative units and ``UnitDefinitions``.

Unit strings use the FMI/Modelica notation of the toolbox's layouts: factors joined by
``.``, one optional ``/`` before the denominator, integer exponents written after the
symbol (``m``, ``rad/s``, ``m/s2``, ``N.m``, ``kg.m2``, ``1/s``, ``1/m2``).  Every unit
used by a variable is declared in the modelDescription's ``UnitDefinitions`` with its
SI base-unit exponents (``<BaseUnit kg="1" m="2" s="-2"/>`` for ``N.m``), so
``fmpy.validation.validate_fmu`` finds each one defined and importers can convert.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass

from dmeda_ctrl.errors import FMUInputError

__all__ = ["BaseUnit", "parse_unit", "derivative_unit", "unit_definitions_xml", "KNOWN_SYMBOLS"]

_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: symbol -> (factor to SI, exponents of kg, m, s, A, K, mol, cd, rad)
_SYMBOLS: dict[str, tuple[float, tuple[int, ...]]] = {
    "kg": (1.0, (1, 0, 0, 0, 0, 0, 0, 0)),
    "g": (1e-3, (1, 0, 0, 0, 0, 0, 0, 0)),
    "m": (1.0, (0, 1, 0, 0, 0, 0, 0, 0)),
    "km": (1e3, (0, 1, 0, 0, 0, 0, 0, 0)),
    "cm": (1e-2, (0, 1, 0, 0, 0, 0, 0, 0)),
    "mm": (1e-3, (0, 1, 0, 0, 0, 0, 0, 0)),
    "s": (1.0, (0, 0, 1, 0, 0, 0, 0, 0)),
    "ms": (1e-3, (0, 0, 1, 0, 0, 0, 0, 0)),
    "min": (60.0, (0, 0, 1, 0, 0, 0, 0, 0)),
    "h": (3600.0, (0, 0, 1, 0, 0, 0, 0, 0)),
    "A": (1.0, (0, 0, 0, 1, 0, 0, 0, 0)),
    "K": (1.0, (0, 0, 0, 0, 1, 0, 0, 0)),
    "mol": (1.0, (0, 0, 0, 0, 0, 1, 0, 0)),
    "cd": (1.0, (0, 0, 0, 0, 0, 0, 1, 0)),
    "rad": (1.0, (0, 0, 0, 0, 0, 0, 0, 1)),
    "deg": (math.pi / 180.0, (0, 0, 0, 0, 0, 0, 0, 1)),
    "rev": (2.0 * math.pi, (0, 0, 0, 0, 0, 0, 0, 1)),
    "rpm": (2.0 * math.pi / 60.0, (0, 0, -1, 0, 0, 0, 0, 1)),
    "Hz": (1.0, (0, 0, -1, 0, 0, 0, 0, 0)),
    "N": (1.0, (1, 1, -2, 0, 0, 0, 0, 0)),
    "J": (1.0, (1, 2, -2, 0, 0, 0, 0, 0)),
    "W": (1.0, (1, 2, -3, 0, 0, 0, 0, 0)),
    "Pa": (1.0, (1, -1, -2, 0, 0, 0, 0, 0)),
    "bar": (1e5, (1, -1, -2, 0, 0, 0, 0, 0)),
    "C": (1.0, (0, 0, 1, 1, 0, 0, 0, 0)),
    "V": (1.0, (1, 2, -3, -1, 0, 0, 0, 0)),
    "Ohm": (1.0, (1, 2, -3, -2, 0, 0, 0, 0)),
    "F": (1.0, (-1, -2, 4, 2, 0, 0, 0, 0)),
    "H": (1.0, (1, 2, -2, -2, 0, 0, 0, 0)),
    "Wb": (1.0, (1, 2, -2, -1, 0, 0, 0, 0)),
    "T": (1.0, (1, 0, -2, -1, 0, 0, 0, 0)),
}
#: Unit symbols :func:`parse_unit` understands.
KNOWN_SYMBOLS = tuple(_SYMBOLS)

_FACTOR = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


@dataclass(frozen=True)
class BaseUnit:
    """A unit in SI base units: ``value_SI = factor * value``.

    Parameters
    ----------
    factor : float
        Conversion factor to the SI base units.
    exponents : tuple of int
        Exponents of kg, m, s, A, K, mol, cd, rad.
    """

    factor: float
    exponents: tuple[int, ...]

    def xml(self) -> str:
        """The ``<BaseUnit .../>`` element.

        Returns
        -------
        str
            The element as modelDescription text.
        """
        attrs = [f'{b}="{e}"' for b, e in zip(_BASE, self.exponents) if e]
        if self.factor != 1.0:
            attrs.append(f'factor="{self.factor!r}"')
        return "<BaseUnit" + "".join(" " + a for a in attrs) + "/>"


def _split(unit: str) -> tuple[list[str], list[str]]:
    num, sep, den = unit.partition("/")
    if sep and (not den or "/" in den):
        raise ValueError("use one '/' with a denominator after it")
    numerator = [] if num == "1" else num.split(".")
    denominator = den.split(".") if sep else []
    return numerator, denominator


def parse_unit(unit: str, what: str = "unit") -> BaseUnit:
    """Parse an FMI unit string into its SI base units.

    Parameters
    ----------
    unit : str
        E.g. ``"N.m"``, ``"m/s2"``, ``"1/s"``, ``"kg.m2"``.
    what : str
        What carries the unit, for the error message (``"states entry 'q'"``).

    Returns
    -------
    BaseUnit
        The exponents of the SI base units, factor and offset of the unit.

    Raises
    ------
    FMUInputError
        Unknown symbol or malformed string (one line naming *what*).
    """
    factor, exps = 1.0, [0] * len(_BASE)
    try:
        if not isinstance(unit, str) or not unit.strip() or unit != unit.strip():
            raise ValueError("empty or padded unit")
        numerator, denominator = _split(unit)
        for sign, items in ((1, numerator), (-1, denominator)):
            for item in items:
                match = _FACTOR.match(item)
                if match is None or match.group(1) not in _SYMBOLS:
                    raise ValueError(f"unknown unit symbol {item!r}")
                power = sign * int(match.group(2) or 1)
                f, base = _SYMBOLS[match.group(1)]
                factor *= f**power
                exps = [e + power * b for e, b in zip(exps, base)]
    except ValueError as exc:
        raise FMUInputError(
            f"{what}: bad unit {unit!r} ({exc}); write factors joined by '.', one '/', exponents "
            f"after the symbol (m/s2, N.m, kg.m2); known symbols: {', '.join(KNOWN_SYMBOLS)}"
        ) from None
    return BaseUnit(float(factor), tuple(exps))


def derivative_unit(unit: str) -> str:
    """Unit of the time derivative of a quantity in *unit* (``"m"`` -> ``"m/s"``).

    Parameters
    ----------
    unit : str
        Unit of the state (``""`` for none).

    Returns
    -------
    str
        ``"1/s"`` for a dimensionless state; the exponent of ``s`` in the denominator is
        raised by one (``"m/s"`` -> ``"m/s2"``).
    """
    if not unit:
        return "1/s"
    numerator, denominator = _split(unit)
    for i, item in enumerate(denominator):
        match = _FACTOR.match(item)
        if match is not None and match.group(1) == "s":
            power = int(match.group(2) or 1) + 1
            denominator[i] = "s" if power == 1 else f"s{power}"
            break
    else:
        denominator.append("s")
    return f"{'.'.join(numerator) or '1'}/{'.'.join(denominator)}"


def unit_definitions_xml(units: Iterable[str], indent: str = "  ") -> list[str]:
    """The ``<UnitDefinitions>`` block declaring *units* (empty list when there are none).

    Parameters
    ----------
    units : iterable of str
        Units used by the variables (``""`` entries are skipped; duplicates merged).
    indent : str
        Indentation of the block.

    Returns
    -------
    list of str
        XML lines.
    """
    names = sorted({u for u in units if u})
    if not names:
        return []
    lines = [f"{indent}<UnitDefinitions>"]
    for name in names:
        base = parse_unit(name).xml()
        lines.append(f'{indent}  <Unit name="{name}">{base}</Unit>')
    lines.append(f"{indent}</UnitDefinitions>")
    return lines
