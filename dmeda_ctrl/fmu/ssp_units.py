"""Units of an SSP system: the ``ssd:Units`` definitions and the connector units, checked.

An SSD may declare the unit of a connector (``<ssd:Connector name="x" kind="output">
<ssc:Real unit="m"/></ssd:Connector>``) and define units by their SI base units
(``<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>``).
When the FMUs are open (:func:`check_units`, called by
:func:`dmeda_ctrl.fmu.systemfile.build_system`), every connection is checked: the unit the
SSD gives a component connector must be the unit the FMU declares for that variable, and the
units along a connection (its two ends and the system connectors it passes through) must be
of one dimension. Where they differ by a factor or offset (``m`` and ``mm``, ``K`` and
``degC`` as the definitions give them), an SSP system converts, as the standard has it: a
native block ``unit_<k>`` (``y = factor·u + offset``, direct feedthrough, so the value of the
same communication point) is put in the connection (:func:`conversion_blocks`); a TOML
system refuses the connection naming the conversion (its values pass as they are).
The block takes the type of the connection it sits in: between two ``Float32`` variables
(FMI 3) it reads the single-precision value (exactly, as a double), converts it in double
precision and the value is rounded to ``Float32`` when it is set on the target, as FMI
sets a ``Float32``; its own recorded output ``unit_<k>.y`` is that double before the
rounding. A conversion between variables of different types (``Float32`` to ``Float64``)
is refused as any connection between them is, and so is one on a variable that is not a
``Float32``/``Float64`` (units convert real numbers).
Incompatible units (``m`` and ``s``) and units defined nowhere are refused, named.

Definitions are looked up in the SSD's ``ssd:Units``, then in the FMUs' ``UnitDefinitions``,
then parsed by :func:`dmeda_ctrl.fmu.units.parse_unit` (the toolbox's own notation).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca

from dmeda_ctrl.errors import FMUInputError

from .block_base import Block, Port
from .blocks import FMUBlock
from .native import NativeBlock
from .ssp_values import child, children
from .units import BaseUnit, parse_unit

__all__ = [
    "read_unit_definitions",
    "check_units",
    "conversion_blocks",
    "fmu_unit",
]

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
        The unit name as the model description spells it (e.g. ``"m/s"``); None for a block
        that is not an FMU, an unknown variable or one declared without a unit.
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


#: How a value in one unit becomes a value in another: ``(factor, offset)``, ``b = factor·a + offset``.
Conversion = tuple[float, float]


def _relation(
    a: str, b: str, ssd: Mapping[str, UnitDefinition], blocks: Mapping[str, Block]
) -> tuple[Conversion | None, str | None]:
    """``(None, None)``: the same unit; ``(conversion, text)``: convertible; ``(None, why)``: not."""
    if a == b:
        return None, None
    da, db = _lookup(a, ssd, blocks), _lookup(b, ssd, blocks)
    if da is None or db is None:
        missing = a if da is None else b
        return None, f"unit {missing!r} is defined nowhere (ssd:Units, the FMUs' UnitDefinitions)"
    if da[0] != db[0]:
        return None, "incompatible units"
    if math.isclose(da[1], db[1], rel_tol=1e-12) and math.isclose(da[2], db[2], rel_tol=1e-12, abs_tol=1e-12):
        return None, None
    factor, offset = da[1] / db[1], (da[2] - db[2]) / db[1]
    text = f"1 {a} = {factor:.6g} {b}" + (
        f" {'+' if offset >= 0 else '-'} {abs(offset):.6g}" if offset else ""
    )
    return (factor, offset), text


def _end_unit(blocks: Mapping[str, Block], spec: Any, end: str) -> tuple[str, str | None]:
    """The unit of a connection end (the SSD's, checked against the FMU's, else the FMU's)."""
    inst, _, var = end.partition(".")
    block = blocks.get(inst)
    own = fmu_unit(block, var) if block is not None else None
    declared = spec.units.get(end)
    if declared and own:
        conversion, why = _relation(declared, own, spec.unit_definitions, blocks)
        if why is not None:
            raise FMUInputError(
                f"{spec.source.name}: {end}: the SSD gives the connector unit {declared!r}, the FMU "
                f"declares {own!r} ({why}); a connector has the unit of its variable"
            )
    return end, declared or own


def check_units(
    blocks: Mapping[str, Block], spec: Any, convert: bool = False
) -> dict[tuple[str, str], Conversion]:
    """Check the SSD's connector units against the FMUs' and along every connection.

    Parameters
    ----------
    blocks : mapping
        Instance -> opened block.
    spec : SystemSpec
        With ``units``, ``unit_definitions`` and ``connection_units`` (empty for TOML files:
        then the FMUs' own units are compared along each connection).
    convert : bool
        Return the conversions of connections between convertible units (an SSP system:
        the standard converts); False: refuse them (a TOML system passes values as they are).

    Returns
    -------
    dict
        Connection -> ``(factor, offset)`` from the unit of its first end (or connector) that
        declares one to that of its last (empty when every connection is in one unit).

    Raises
    ------
    FMUInputError
        The first connection or connector whose units differ, named.
    """
    where, out = spec.source.name, {}
    for src, dst in spec.connections:
        ends = [_end_unit(blocks, spec, end) for end in (src, dst)]
        chain = ends[:1] + list(spec.connection_units.get((src, dst), [])) + ends[1:]
        known = [(what, unit) for what, unit in chain if unit]
        for (wa, a), (wb, b) in zip(known, known[1:]):
            conversion, why = _relation(a, b, spec.unit_definitions, blocks)
            if why is not None and conversion is None:
                raise FMUInputError(
                    f"{where}: connection {src} -> {dst}: unit mismatch, {wa} is {a!r} and {wb} is {b!r} ({why})"
                )
        if len(known) < 2:
            continue
        (wa, a), (wb, b) = known[0], known[-1]
        conversion, why = _relation(a, b, spec.unit_definitions, blocks)
        if conversion is None:
            continue
        if not convert:
            raise FMUInputError(
                f"{where}: connection {src} -> {dst}: unit mismatch, {wa} is {a!r} and {wb} is {b!r} ({why}); "
                "a system file passes values unconverted: make the units equal (an SSP system converts)"
            )
        out[(src, dst)] = conversion
    return out


def _free_name(taken: set[str]) -> str:
    k = 1
    while f"unit_{k}" in taken:
        k += 1
    taken.add(f"unit_{k}")
    return f"unit_{k}"


_REAL_TYPES = ("Float64", "Float32")


def _real_type(blocks: Mapping[str, Block], src: str, dst: str, kind: str) -> str:
    """The type of the connection *src* -> *dst* a conversion sits in (both ends' type)."""
    types = []
    for end in (src, dst):
        inst, _, var = end.partition(".")
        port = blocks[inst].variables.get(var) if inst in blocks else None
        types.append(port.type if port is not None else "Float64")
    what = "unit conversion" if kind == "unit" else "ssc:LinearTransformation"
    bad = [(e, t) for e, t in zip((src, dst), types) if t not in _REAL_TYPES]
    if bad:
        raise FMUInputError(
            f"connection {src} -> {dst}: a {what} applies to Float64/Float32 (Real) variables, "
            f"{bad[0][0]} is {bad[0][1]}"
        )
    if types[0] != types[1]:
        raise FMUInputError(
            f"connection {src} -> {dst}: type mismatch ({src} is {types[0]}, {dst} is {types[1]}); "
            f"the {what} computes in double precision, but a connection joins variables of one "
            "type (connect Float32 to Float32, Float64 to Float64)"
        )
    return types[0]


def conversion_blocks(
    conversions: Mapping[tuple[str, str], Conversion],
    connections: Sequence[tuple[str, str]],
    taken: set[str],
    linear: Mapping[tuple[str, str], Conversion] | None = None,
    ends: Mapping[str, Block] | None = None,
) -> tuple[list[NativeBlock], list[tuple[str, str]]]:
    """A native block ``y = factor·u + offset`` in each converted or transformed connection.

    Parameters
    ----------
    conversions : mapping
        Unit conversions, from :func:`check_units`.
    connections : sequence of (str, str)
        The system's connections.
    taken : set of str
        Instance names in use (the blocks are named ``unit_1``, ``unit_2``, ... beside them).
    linear : mapping, optional
        The connections' ``ssc:LinearTransformation`` elements (:attr:`SystemSpec.transformations`);
        a connection cannot have both.
    ends : mapping, optional
        Instance -> opened block: the block's ports take the type of the connection's ends
        (``Float32`` between two ``Float32`` variables; default ``Float64``).

    Returns
    -------
    tuple
        ``(blocks, connections)``: the conversion blocks (direct feedthrough: the value of
        the same communication point, converted) and the connections through them.

    Raises
    ------
    FMUInputError
        A connection with both a unit conversion and a linear transformation, or a converted
        connection whose ends are not both ``Float64`` or both ``Float32``.
    """
    linear = linear or {}
    both = [c for c in connections if c in conversions and c in linear]
    if both:
        src, dst = both[0]
        raise FMUInputError(
            f"connection {src} -> {dst}: an ssc:LinearTransformation between different units; make the "
            "units equal, or drop the transformation and let the units convert"
        )
    blocks, out = [], []
    for src, dst in connections:
        kind = "unit" if (src, dst) in conversions else "linear" if (src, dst) in linear else None
        if kind is None:
            out.append((src, dst))
            continue
        factor, offset = conversions.get((src, dst)) or linear[(src, dst)]
        kind_type = _real_type(ends or {}, src, dst, kind)
        name = _free_name(taken)
        x, u, t, p = ca.SX(0, 1), ca.SX.sym("u"), ca.SX.sym("t"), ca.SX(0, 1)
        y = factor * u + offset if offset else factor * u
        function = ca.Function(name, [x, u, t, p], [y, x])
        block = NativeBlock(name, function, inputs=["u"], outputs=["y"])
        block.variables["u"] = Port("u", type=kind_type, causality="input")
        block.variables["y"] = Port("y", type=kind_type, causality="output")
        block.unit_conversion = (src, dst, factor, offset, kind)  # type: ignore[attr-defined]
        blocks.append(block)
        out += [(src, f"{name}.u"), (f"{name}.y", dst)]
    return blocks, out
