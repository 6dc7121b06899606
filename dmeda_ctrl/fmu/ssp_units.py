"""Units of an SSP system: the ``ssd:Units`` definitions and the connector units, checked.

An SSD may declare the unit of a connector (``<ssd:Connector name="x" kind="output">
<ssc:Real unit="m"/></ssd:Connector>``) and define units by their SI base units
(``<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>``).
When the FMUs are open (:func:`check_units`, called by
:func:`dmeda_ctrl.fmu.systemfile.build_system`), every connection is checked: the unit the
SSD gives a component connector must be the unit the FMU declares for that variable, and the
units along a connection (its two ends and the system connectors it passes through) must be
the same unit — by name, or by definition (same base-unit exponents, factor and offset). A
connection between different units is refused naming it, with the conversion the
definitions give (``1 mm = 0.001 m``) or "incompatible": the master does not convert values
on connections, and a value passed unconverted would be wrong by that factor.

Definitions are looked up in the SSD's ``ssd:Units``, then in the FMUs' ``UnitDefinitions``,
then parsed by :func:`dmeda_ctrl.fmu.units.parse_unit` (the toolbox's own notation).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any

from dmeda_ctrl.errors import FMUInputError

from .blocks import Block, FMUBlock
from .ssp_values import child, children
from .units import BaseUnit, parse_unit

__all__ = ["UnitDefinition", "read_unit_definitions", "check_units", "fmu_unit"]

_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: A unit by its SI base units: (exponents of kg, m, s, A, K, mol, cd, rad; factor; offset),
#: ``value_SI = factor * value + offset``.
UnitDefinition = tuple[tuple[int, ...], float, float]


def _definition(base: Any, what: str) -> UnitDefinition:
    """A ``BaseUnit`` (XML element or FMPy object) as a :data:`UnitDefinition`."""
    get = base.get if isinstance(base, ET.Element) else lambda k, d: getattr(base, k, d)
    try:
        exps = tuple(int(get(k, 0) or 0) for k in _BASE)
        factor, offset = float(get("factor", 1.0) or 1.0), float(get("offset", 0.0) or 0.0)
    except (TypeError, ValueError):
        raise FMUInputError(
            f"{what}: BaseUnit exponents must be integers, factor and offset numbers"
        ) from None
    if not (math.isfinite(factor) and math.isfinite(offset)) or factor == 0.0:
        raise FMUInputError(f"{what}: BaseUnit factor must be finite and non-zero, offset finite")
    return exps, factor, offset


def read_unit_definitions(units: ET.Element | None, where: str) -> dict[str, UnitDefinition]:
    """The ``ssc:Unit`` definitions of an ``ssd:Units`` element.

    Parameters
    ----------
    units : Element or None
        The ``ssd:Units`` element of the SSD.
    where : str
        The file, for messages.

    Returns
    -------
    dict
        Unit name -> :data:`UnitDefinition` (a unit without ``ssc:BaseUnit`` is dimensionless).
    """
    out: dict[str, UnitDefinition] = {}
    for unit in children(units, "Unit") if units is not None else []:
        name = unit.get("name")
        if not name:
            raise FMUInputError(f"{where}: ssc:Unit without a name")
        base = child(unit, "BaseUnit")
        what = f"{where}: unit {name!r}"
        out[name] = _definition(base, what) if base is not None else ((0,) * len(_BASE), 1.0, 0.0)
    return out


def fmu_unit(block: Block, var: str) -> str | None:
    """The unit an FMU declares for *var* (its own or its declared type's), or None.

    Parameters
    ----------
    block : Block
        Any block (only FMU blocks have declared units).
    var : str
        Variable name.

    Returns
    -------
    str or None
    """
    if not isinstance(block, FMUBlock):
        return None
    for v in block.handle.model_description.modelVariables:
        if v.name == var:
            unit = v.unit or getattr(v.declaredType, "unit", None)
            return unit or None
    return None


def _lookup(
    unit: str, ssd: Mapping[str, UnitDefinition], blocks: Mapping[str, Block]
) -> UnitDefinition | None:
    if unit in ssd:
        return ssd[unit]
    for b in blocks.values():
        if isinstance(b, FMUBlock):
            for u in b.handle.model_description.unitDefinitions or []:
                if u.name == unit and u.baseUnit is not None:
                    return _definition(u.baseUnit, f"unit {unit!r} of {b.name}")
    try:
        parsed: BaseUnit = parse_unit(unit)
    except FMUInputError:
        return None
    return parsed.exponents, parsed.factor, 0.0


def _same(a: str, b: str, ssd: Mapping[str, UnitDefinition], blocks: Mapping[str, Block]) -> str | None:
    """None when *a* and *b* are the same unit, else why not."""
    if a == b:
        return None
    da, db = _lookup(a, ssd, blocks), _lookup(b, ssd, blocks)
    if da is None or db is None:
        return f"unit {a if da is None else b!r} is defined nowhere (ssd:Units, the FMUs' UnitDefinitions)"
    if da[0] != db[0]:
        return "incompatible units"
    if math.isclose(da[1], db[1], rel_tol=1e-12) and math.isclose(da[2], db[2], rel_tol=1e-12, abs_tol=1e-12):
        return None
    scale = da[1] / db[1]
    shift = (da[2] - db[2]) / db[1]
    conversion = f"1 {a} = {scale:.6g} {b}" + (
        f" {'+' if shift >= 0 else '-'} {abs(shift):.6g}" if shift else ""
    )
    return f"{conversion}; the master passes values unconverted: make the units equal"


def _end_unit(blocks: Mapping[str, Block], spec: Any, end: str) -> tuple[str, str | None]:
    """The unit of a connection end (the SSD's, checked against the FMU's, else the FMU's)."""
    inst, _, var = end.partition(".")
    block = blocks.get(inst)
    own = fmu_unit(block, var) if block is not None else None
    declared = spec.units.get(end)
    if declared and own:
        why = _same(declared, own, spec.unit_definitions, blocks)
        if why is not None:
            raise FMUInputError(
                f"{spec.source.name}: {end}: the SSD gives the connector unit {declared!r}, the FMU "
                f"declares {own!r} ({why})"
            )
    return end, declared or own


def check_units(blocks: Mapping[str, Block], spec: Any) -> None:
    """Check the SSD's connector units against the FMUs' and along every connection.

    Parameters
    ----------
    blocks : mapping
        Instance -> opened block.
    spec : SystemSpec
        With ``units``, ``unit_definitions`` and ``connection_units`` (empty for TOML files:
        then the FMUs' own units are compared along each connection).

    Raises
    ------
    FMUInputError
        The first connection or connector whose units differ, named.
    """
    where = spec.source.name
    for src, dst in spec.connections:
        ends = [_end_unit(blocks, spec, end) for end in (src, dst)]
        chain = ends[:1] + list(spec.connection_units.get((src, dst), [])) + ends[1:]
        chain = [(what, unit) for what, unit in chain if unit]
        for (wa, a), (wb, b) in zip(chain, chain[1:]):
            why = _same(a, b, spec.unit_definitions, blocks)
            if why is not None:
                raise FMUInputError(
                    f"{where}: connection {src} -> {dst}: unit mismatch, {wa} is {a!r} and {wb} is {b!r} ({why})"
                )
