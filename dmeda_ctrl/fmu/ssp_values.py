"""SSP parameter values: XML reading, ``ssv:ParameterSet``\\ s, ``ssm:ParameterMapping``\\ s.

The pieces of :mod:`.ssp` that read values (and that :mod:`.ssp_export` writes back): the
namespaces of SSP 1.0, a safe XML parse (no document type declarations), typed values
(``ssv:Real``, ``ssv:Integer``, ...), parameter sets inline or from an ``.ssv`` file and
parameter mappings inline or from an ``.ssm`` file (``ssc:LinearTransformation``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.io import read_bytes_file

__all__ = [
    "NAMESPACES",
    "binding_values",
    "child",
    "children",
    "factor_offset",
    "local",
    "parse_xml",
    "resolve_source",
]

#: Prefix -> namespace URI of the SSP 1.0 files.
NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
}


def local(tag: str) -> str:
    """The tag without its namespace (``"{...}System"`` -> ``"System"``).

    Parameters
    ----------
    tag : str
        An ElementTree tag.

    Returns
    -------
    str
        The local name: *tag* after its last ``}``, unchanged without a namespace.
    """
    return tag.rsplit("}", 1)[-1]


def children(el: ET.Element, name: str) -> list[ET.Element]:
    """The children of *el* named *name* (any namespace).

    Parameters
    ----------
    el : Element
        The parent element.
    name : str
        Local name.

    Returns
    -------
    list of Element
        The direct children whose local tag is *name*, in document order (empty if none).
    """
    return [c for c in el if local(c.tag) == name]


def child(el: ET.Element, name: str) -> ET.Element | None:
    """The first child of *el* named *name* (any namespace), or None.

    Parameters
    ----------
    el : Element
        The parent element.
    name : str
        Local name.

    Returns
    -------
    Element or None
        The first such direct child in document order; None when *el* has none.
    """
    found = children(el, name)
    return found[0] if found else None


def parse_xml(path: Path) -> ET.Element:
    """Parse an SSP XML file (document type declarations refused: no entity expansion).

    Parameters
    ----------
    path : Path

    Returns
    -------
    Element
        The root element.
    """
    data = read_bytes_file(path, "SSP file", error=FMUInputError)
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise FMUInputError(f"{path.name}: XML document type declarations are not accepted")
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise FMUInputError(f"{path.name}: not valid XML ({exc})") from None


def _value(el: ET.Element, where: str) -> Any:
    for typed in el:
        kind, raw = local(typed.tag), typed.get("value")
        if raw is None:
            continue
        try:
            if kind in ("Real", "Float64", "Float32"):
                return float(raw)
            if kind in ("Integer", "Enumeration") or kind.startswith(("Int", "UInt")):
                return int(raw)
            if kind == "Boolean":
                return raw.strip().lower() in ("true", "1")
            if kind == "String":
                return raw
        except ValueError:
            raise FMUInputError(f"{where}: bad {kind} value {raw!r}") from None
    raise FMUInputError(f"{where}: parameter without a supported typed value")


def _parameter_set(root: ET.Element, where: str) -> dict[str, Any]:
    pset = root if local(root.tag) == "ParameterSet" else child(root, "ParameterSet")
    if pset is None:
        raise FMUInputError(f"{where}: no ssv:ParameterSet")
    params = child(pset, "Parameters")
    out = {}
    for p in children(params, "Parameter") if params is not None else []:
        name = p.get("name")
        if not name:
            raise FMUInputError(f"{where}: ssv:Parameter without a name")
        out[name] = _value(p, f"{where}: parameter {name}")
    return out


def binding_values(holder: ET.Element | None, base: Path, what: str, where: str) -> dict[str, Any]:
    """The values of an ``ssd:ParameterBindings`` element (``prefix`` removed, mappings applied).

    Parameters
    ----------
    holder : Element or None
        The ``ssd:ParameterBindings`` element.
    base : Path
        Folder the ``source`` files are relative to.
    what : str
        The element the bindings belong to, for messages (``"component plant"``).
    where : str
        The file, for messages.

    Returns
    -------
    dict
        Name (relative to the element) -> value, in document order; a later binding
        overrides an earlier one.
    """
    out: dict[str, Any] = {}
    for binding in children(holder, "ParameterBinding") if holder is not None else []:
        prefix = binding.get("prefix", "")
        source = binding.get("source")
        if source:
            values = _parameter_set(parse_xml(resolve_source(base, source, where)), f"{where}: {source}")
        else:
            inline = child(binding, "ParameterValues")
            if inline is None:
                continue
            values = _parameter_set(inline, f"{where}: {what}")
        mapping = child(binding, "ParameterMapping")
        if mapping is not None:
            label = f"{where}: {what}"
            values = _apply_mapping(values, _mapping(mapping, base, label), label)
        for name, value in values.items():
            out[name[len(prefix) :] if prefix and name.startswith(prefix) else name] = value
    return out


#: A mapping entry: (target name, factor, offset) (factor None: no transformation).
_Entry = tuple[str, float | None, float]


def factor_offset(el: ET.Element, what: str) -> tuple[float, float]:
    """The ``factor`` (default 1) and ``offset`` (default 0) of a linear transformation.

    Parameters
    ----------
    el : Element
        An ``ssc:LinearTransformation``.
    what : str
        What they are, for the message (``"...: factor and offset"``).

    Returns
    -------
    tuple of float
        ``(factor, offset)``, both finite.

    Raises
    ------
    FMUInputError
        Either is not a finite number.
    """
    try:
        factor, offset = float(el.get("factor", "1")), float(el.get("offset", "0"))
    except ValueError:
        factor = offset = math.nan
    if not (math.isfinite(factor) and math.isfinite(offset)):
        raise FMUInputError(
            f"{what} must be finite numbers, got {el.get('factor')!r} and {el.get('offset')!r}"
        )
    return factor, offset


def _mapping(el: ET.Element, base: Path, where: str) -> dict[str, list[_Entry]]:
    """The entries of an ``ssd:ParameterMapping`` (inline ``ssm:ParameterMapping`` or ``.ssm``)."""
    source = el.get("source")
    if source:
        root = parse_xml(resolve_source(base, source, where))
        where = f"{where}: {source}"
        pmap = root if local(root.tag) == "ParameterMapping" else None
    else:
        pmap = child(el, "ParameterMapping")
    if pmap is None:
        raise FMUInputError(f"{where}: parameter mapping without an ssm:ParameterMapping")
    out: dict[str, list[_Entry]] = {}
    for entry in children(pmap, "MappingEntry"):
        src, dst = entry.get("source"), entry.get("target")
        if not src or not dst:
            raise FMUInputError(f"{where}: ssm:MappingEntry needs 'source' and 'target'")
        factor, offset = None, 0.0
        for t in entry:
            kind = local(t.tag)
            if kind == "Annotations":
                continue
            if kind != "LinearTransformation":
                raise FMUInputError(f"{where}: mapping of {src}: {kind} is not supported")
            factor, offset = factor_offset(t, f"{where}: mapping of {src}: factor and offset")
        out.setdefault(src, []).append((dst, factor, offset))  # one source may feed several targets
    return out


def _apply_mapping(values: dict[str, Any], mapping: dict[str, list[_Entry]], where: str) -> dict[str, Any]:
    """Rename (and transform) the values of a set; names the mapping does not list stay."""
    out: dict[str, Any] = {}
    origin: dict[str, str] = {}
    for name, value in values.items():
        for target, factor, offset in mapping.get(name, [(name, None, 0.0)]):
            mapped = value
            if factor is not None:
                if not isinstance(value, float):
                    raise FMUInputError(
                        f"{where}: mapping of {name}: a linear transformation applies to Real values, "
                        f"got {value!r}"
                    )
                mapped = factor * value + offset
            if target in out:
                raise FMUInputError(
                    f"{where}: parameter mapping: {target} receives two values (from {origin[target]} "
                    f"and {name})"
                )
            out[target], origin[target] = mapped, name
    return out


def resolve_source(base: Path, source: str, where: str) -> Path:
    """A ``source`` attribute as a path inside *base* (URLs and ``..`` out of it refused).

    Parameters
    ----------
    base : Path
        The SSP folder.
    source : str
        Relative path or ``file:`` URI.
    where : str
        The file, for messages.

    Returns
    -------
    Path
        The absolute, resolved path of *source* (``file:`` prefix removed) below *base*; it is
        not checked to exist.
    """
    if "://" in source and not source.startswith("file:"):
        raise FMUInputError(f"{where}: only relative sources are supported, got {source!r}")
    source = source.removeprefix("file:")
    path = (base / source).resolve()
    if base.resolve() not in path.parents and path != base.resolve():
        raise FMUInputError(f"{where}: source {source!r} leaves the SSP folder")
    return path
