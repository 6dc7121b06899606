"""The XML pieces of an exported SSD (:mod:`.ssp_export`): text and attributes XML 1.0 can
hold, ``ssv:`` typed values, component and system connectors (their ``ssc:`` types and units),
``ssd:Units``, inline ``ssd:ParameterBindings`` and connections.

Each piece is a string, or a list of lines, checked as it is written: a character XML 1.0
cannot hold (a control character), an integer beyond SSP 1.0's 32-bit ``ssv:Integer``, a
non-finite number or an array is refused with a one-line
:class:`~dmeda_ctrl.errors.FMUInputError` that names the variable.  The prefixes are the
standard's (``ssd``, ``ssc``, ``ssv``): libcosim matches them literally.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Collection, Mapping
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from dmeda_ctrl.errors import FMUInputError

from .blocks import FMUBlock
from .ssp_nested import SspConnector
from .units import parse_unit

__all__ = [
    "xml_text",
    "xml_attributes",
    "typed_value",
    "connector_names",
    "connector_unit",
    "connector_elements",
    "units_element",
    "parameter_bindings",
    "linear_transformation",
    "connection_element",
    "system_connector",
]

#: The ``ssc:`` type of an FMU variable's type (integers of any width: ``Integer``).
_SSC_TYPES = {"Float64": "Real", "Float32": "Real", "Boolean": "Boolean", "String": "String"}


#: A character XML 1.0 cannot hold, escaped or not (the control characters but tab, LF, CR).
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def xml_text(text: str, what: str) -> str:
    """*text*, refused when it holds a character XML 1.0 cannot hold (the SSD would not parse).

    Parameters
    ----------
    text : str
        The text of an attribute or value.
    what : str
        What it is, for the message (``name``, ``plant.label: the string``).

    Returns
    -------
    str
        *text*, unchanged.

    Raises
    ------
    FMUInputError
        A control character other than tab, LF and CR (escaped or not, XML 1.0 has none).
    """
    bad = _NOT_XML.search(text)
    if bad is not None:
        raise FMUInputError(
            f"SSP export: {what} {text!r} holds the character {bad.group()!r}, which XML 1.0 cannot hold"
        )
    return text


def xml_attributes(**kw: Any) -> str:
    """Attributes ``name="value"`` (quoted and escaped, each with a space before it).

    Parameters
    ----------
    **kw
        Attribute name -> value (written as ``str(value)``; None: left out).

    Returns
    -------
    str
        The attributes, in the order given (empty when none is given).

    Raises
    ------
    FMUInputError
        A value with a character XML 1.0 cannot hold (:func:`xml_text`).
    """
    return "".join(f" {k}={quoteattr(xml_text(str(v), k))}" for k, v in kw.items() if v is not None)


#: The values of an ``ssv:Integer`` (``xs:int``).
_INT_RANGE = (-(2**31), 2**31 - 1)


def typed_value(value: Any, what: str) -> str:
    """An ``ssv:`` typed value element (``ssv:Real``, ``ssv:Integer``, ``ssv:Boolean``,
    ``ssv:String``) holding *value*.

    Parameters
    ----------
    value : bool, int, float or str
        The value (NumPy scalars too); a float is written with its shortest exact digits.
    what : str
        The variable, for messages (``plant.y``).

    Returns
    -------
    str
        The element.

    Raises
    ------
    FMUInputError
        A value SSP 1.0 cannot hold: an integer beyond 32 bits, a non-finite number, an array
        or another type, text with a character XML 1.0 cannot hold.
    """
    if isinstance(value, (bool, np.bool_)):
        return f'<ssv:Boolean value="{str(bool(value)).lower()}"/>'
    if isinstance(value, numbers.Integral):
        if not _INT_RANGE[0] <= int(value) <= _INT_RANGE[1]:
            raise FMUInputError(
                f"SSP export: {what}: the integer {int(value)} is outside the range of SSP 1.0's "
                f"ssv:Integer (32 bits, {_INT_RANGE[0]} to {_INT_RANGE[1]})"
            )
        return f'<ssv:Integer value="{int(value)}"/>'
    if isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise FMUInputError(f"SSP export: {what}: the value {value!r} is not finite")
        return f'<ssv:Real value="{float(value)!r}"/>'
    if isinstance(value, str):
        return f"<ssv:String value={quoteattr(xml_text(value, f'{what}: the string'))}/>"
    raise FMUInputError(f"SSP export: {what}: {value!r} has no SSP 1.0 form (scalars only, no arrays)")


#: Connector kinds of SSP 1.0 a variable's causality gives.
_KINDS = ("input", "output", "parameter", "calculatedParameter")


def connector_names(block: FMUBlock, extra: Collection[str] = ()) -> dict[str, str]:
    """The variables of *block* that get a connector, with their ``ssc:`` types.

    Parameters
    ----------
    block : FMUBlock
        The FMU block.
    extra : collection of str
        Variables a connection of a nested system names beside the inputs and outputs
        (parameters, calculated parameters).

    Returns
    -------
    dict
        Name -> ``"Real"``, ``"Integer"``, ``"Boolean"`` or ``"String"``, for the inputs,
        outputs and *extra* variables that are scalars of a type SSP 1.0 has (arrays, Binary
        and Clock variables are left out).
    """
    out = {}
    for name, port in block.variables.items():
        wanted = port.causality in ("input", "output") or (name in extra and port.causality in _KINDS)
        if not wanted or port.shape:
            continue
        kind = _SSC_TYPES.get(port.type, "Integer" if port.type.startswith(("Int", "UInt")) else None)
        if kind is not None:
            out[name] = kind
    return out


def connector_unit(block: FMUBlock, name: str, declared: Mapping[str, str] | None = None) -> str | None:
    """The unit of a connector: the FMU's, else the one the SSD the system came from gave it.

    Parameters
    ----------
    block : FMUBlock
        The FMU block.
    name : str
        Its variable.
    declared : mapping, optional
        ``instance.variable`` -> unit, as the SSD gave them.

    Returns
    -------
    str or None
        The unit, or None when neither has one.
    """
    v = block.handle.variables[name]
    own = v.unit or getattr(v.declaredType, "unit", None)
    return own or (declared or {}).get(f"{block.name}.{name}") or None


def connector_elements(
    block: FMUBlock, declared: Mapping[str, str], extra: Collection[str] = ()
) -> list[str]:
    """The ``ssd:Connector`` elements of a component (kind, ``ssc:`` type, unit of a Real).

    Parameters
    ----------
    block : FMUBlock
        The FMU block.
    declared : mapping
        ``instance.variable`` -> unit the SSD gave (:func:`connector_unit`).
    extra : collection of str
        Variables connections name beside the inputs and outputs (:func:`connector_names`).

    Returns
    -------
    list of str
        One element per connector.

    Raises
    ------
    FMUInputError
        An *extra* variable without an SSP 1.0 connector (an array, a Binary or Clock
        variable, a local).
    """
    names = connector_names(block, extra)
    missing = sorted(set(extra) - set(names))
    if missing:
        raise FMUInputError(
            f"SSP export: {block.name}.{missing[0]} is connected but has no SSP 1.0 connector "
            "(arrays, Binary and Clock variables, locals have none)"
        )
    out = []
    for name, kind in names.items():
        port = block.variables[name]
        unit = connector_unit(block, name, declared) if kind == "Real" else None
        out.append(
            f"<ssd:Connector{xml_attributes(name=name, kind=port.causality)}><ssc:{kind}{xml_attributes(unit=unit)}/></ssd:Connector>"
        )
    return out


#: The SI base units of ``ssc:BaseUnit``, in the order of an exponent list.
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def units_element(blocks: Mapping[str, FMUBlock], used: Collection[str], ssd: Mapping[str, Any]) -> list[str]:
    """``ssd:Units``: the units used, each with its SI base units.

    Parameters
    ----------
    blocks : mapping
        Instance -> FMU block, whose model descriptions' unit definitions are the second source.
    used : collection of str
        The units the connectors written have.
    ssd : mapping
        Unit -> (exponents of kg, m, s, A, K, mol, cd, rad; factor; offset): the definitions of
        the SSD the system came from, the first source.  A unit in neither is read in the
        toolbox's notation (:func:`~dmeda_ctrl.fmu.units.parse_unit`), and left undefined when
        that fails (the name alone, as the FMU has it).

    Returns
    -------
    list of str
        The element's lines; empty when no unit is defined.
    """
    lines = []
    for name in sorted(used):
        if name in ssd:
            exps, factor, offset = list(ssd[name][0]), ssd[name][1], ssd[name][2]
            lines.append(_unit_xml(name, exps, factor, offset))
            continue
        base = next(
            (
                u.baseUnit
                for b in blocks.values()
                for u in b.handle.model_description.unitDefinitions or []
                if u.name == name and u.baseUnit is not None
            ),
            None,
        )
        if base is not None:
            exps = [int(getattr(base, k, 0) or 0) for k in _BASE]
            factor, offset = float(base.factor or 1.0), float(base.offset or 0.0)
        else:
            try:
                parsed = parse_unit(name)
            except FMUInputError:
                continue  # defined nowhere: the name alone, as the FMU has it
            exps, factor, offset = list(parsed.exponents), parsed.factor, 0.0
        lines.append(_unit_xml(name, exps, factor, offset))
    return ["<ssd:Units>", *lines, "</ssd:Units>"] if lines else []


def _unit_xml(name: str, exps: list[int], factor: float, offset: float) -> str:
    attrs: dict[str, Any] = {k: e for k, e in zip(_BASE, exps) if e}
    attrs.update({"factor": repr(factor)} if factor != 1.0 else {})
    attrs.update({"offset": repr(offset)} if offset != 0.0 else {})
    return f"<ssc:Unit{xml_attributes(name=name)}><ssc:BaseUnit{xml_attributes(**attrs)}/></ssc:Unit>"


def parameter_bindings(label: str, values: Mapping[str, Any], name: str | None = None) -> list[str]:
    """Inline ``ssd:ParameterBindings`` of *values*: in SSP, a bound value is the variable's
    start value, whatever its causality.

    Parameters
    ----------
    label : str
        The element, for messages (``plant``, ``robot.drive``).
    values : mapping
        Variable -> value (:func:`typed_value`).
    name : str, optional
        The element's name, for the parameter set's (``{name}_values``; default *label*).

    Returns
    -------
    list of str
        The element's lines; empty when there are no values.

    Raises
    ------
    FMUInputError
        A value SSP 1.0 cannot hold (:func:`typed_value`).
    """
    if not values:
        return []
    items = [
        f"<ssv:Parameter{xml_attributes(name=k)}>{typed_value(v, f'{label}.{k}')}</ssv:Parameter>"
        for k, v in values.items()
    ]
    return [
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>",
        f'<ssv:ParameterSet version="1.0"{xml_attributes(name=f"{name or label}_values")}><ssv:Parameters>',
        *items,
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>",
    ]


def linear_transformation(linear: tuple[float, float] | None) -> str:
    """A connection's ``ssc:LinearTransformation`` (target = factor * source + offset).

    Parameters
    ----------
    linear : (float, float) or None
        The factor and offset, or None for none.

    Returns
    -------
    str
        The element, or an empty string.
    """
    if linear is None:
        return ""
    return f'<ssc:LinearTransformation factor="{float(linear[0])!r}" offset="{float(linear[1])!r}"/>'


def connection_element(a: str | None, ca: str, b: str | None, cb: str, linear: str) -> str:
    """An ``ssd:Connection`` from connector *ca* of element *a* to *cb* of *b*.

    Parameters
    ----------
    a, b : str or None
        The start and end elements (None or empty: the enclosing system's own connector).
    ca, cb : str
        The start and end connectors.
    linear : str
        The transformation inside (:func:`linear_transformation`), or an empty string.

    Returns
    -------
    str
        The element.
    """
    attrs = xml_attributes(startElement=a or None, startConnector=ca, endElement=b or None, endConnector=cb)
    return f"<ssd:Connection{attrs}>{linear}</ssd:Connection>" if linear else f"<ssd:Connection{attrs}/>"


def system_connector(c: SspConnector) -> str:
    """The ``ssd:Connector`` of a system, as it was read (kind, type and its attributes).

    Parameters
    ----------
    c : SspConnector
        The connector.

    Returns
    -------
    str
        The element.
    """
    typed = f"<ssc:{c.type}{xml_attributes(**c.attributes)}/>" if c.type else ""
    return f"<ssd:Connector{xml_attributes(name=c.name, kind=c.kind)}>{typed}</ssd:Connector>"
