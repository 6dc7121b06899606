"""The nested systems of an SSP import, checked against the system for a nested export.

An SSD with nested ``ssd:System``\\ s is flattened when it is read (:mod:`.ssp`); the
systems as written are kept in the ``structure`` of the
:class:`~dmeda_ctrl.fmu.systemspec.SystemSpec` (:class:`SspSystem`: the
systems, their connectors, elements, connections and the values bound to their connectors).
:func:`~dmeda_ctrl.fmu.ssp_export.write_ssp` writes them back when the system still is what
was read: :func:`check_structure` compares its FMUs and connections with the import's
(refused, naming the first difference, when they were changed since), and
:func:`connector_values` decides the values bound to system connectors. Every other value is
written on its component (a value bound on an enclosing system as ``element.variable`` too).
Values are written inline: ``.ssv`` parameter sets and ``.ssm`` mappings of the import are
written as the values they gave.

A binding on a system connector (a parameter connector of a sub-system feeding a component's
parameter) is written on that connector again: with the value it was bound to when the
values it set are unchanged; with the current value when it was changed, the connector
passes no linear transformation and all the variables it feeds hold that value; otherwise
the export is refused (it cannot be written on the connector, and the connector must stay
bound for the re-import).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from dmeda_ctrl.errors import FMUInputError

__all__ = [
    "SspConnector",
    "SspSystem",
    "check_structure",
    "connector_values",
    "components",
    "covered",
    "extra_connectors",
]


@dataclass
class SspConnector:
    """A connector of an SSP system as the SSD declares it.

    Attributes
    ----------
    name : str
    kind : str or None
        ``input``, ``output``, ``parameter``, ``calculatedParameter``, ``inout`` (as written).
    type : str or None
        The ``ssc:`` type element (``Real``, ``Integer``, ``Boolean``, ``String``, ...); None: none.
    attributes : dict
        The type element's attributes (``unit`` of an ``ssc:Real``, ``name`` of an ``ssc:Enumeration``).
    """

    name: str
    kind: str | None = None
    type: str | None = None
    attributes: dict[str, str] = field(default_factory=dict)

    @property
    def unit(self) -> str | None:
        """The unit of an ``ssc:Real`` connector (None: none declared)."""
        return self.attributes.get("unit") if self.type == "Real" else None


@dataclass
class SspSystem:
    """An ``ssd:System`` as written, kept through the flattening for a nested export.

    Attributes
    ----------
    name : str
    connectors : list of SspConnector
    elements : list of (str, str or SspSystem)
        Element name -> the flat instance name of a component, or a nested system.
    connections : list of tuple
        ``(startElement, startConnector, endElement, endConnector, linear)``: element names as
        in the SSD (``""``: the system's own connector), *linear* the ``(factor, offset)`` of
        the connection's ``ssc:LinearTransformation`` or None.
    bound : dict
        Connector -> ``(value, delivered, transformed)``: the value bound to the connector (by
        this system or an enclosing one, the outermost binding), the ``instance.variable``
        values it set, and whether a linear transformation lay on the way.
    """

    name: str
    connectors: list[SspConnector] = field(default_factory=list)
    elements: list[tuple[str, str | SspSystem]] = field(default_factory=list)
    connections: list[tuple[str, str, str, str, tuple[float, float] | None]] = field(default_factory=list)
    bound: dict[str, tuple[Any, dict[str, Any], bool]] = field(default_factory=dict)

    @property
    def hierarchical(self) -> bool:
        """Whether the system has a nested system or connectors of its own (a flat list of
        components does not need the nested export)."""
        return bool(self.connectors) or any(isinstance(e, SspSystem) for _, e in self.elements)


#: Systems by their path of element names from the top (``()``: the top system).
_Path = tuple[str, ...]


def components(node: SspSystem, path: _Path = ()) -> Iterator[tuple[_Path, str, str]]:
    """Every component of *node* and below: ``(path of its system, element name, instance)``.

    Parameters
    ----------
    node : SspSystem
        A system of the structure.
    path : tuple of str
        Its path (element names from the top system).

    Yields
    ------
    tuple
        ``(path, element name, flat instance name)``, in document order.
    """
    for name, el in node.elements:
        if isinstance(el, SspSystem):
            yield from components(el, path + (name,))
        else:
            yield path, name, el


def _label(node: SspSystem, path: _Path) -> str:
    return ".".join((node.name, *path)) if path else node.name


def check_structure(
    spec: Any, instances: Mapping[str, Any], connections: Mapping[tuple[str, str], Any]
) -> None:
    """Refuse a nested export of a system changed since it was read.

    Parameters
    ----------
    spec : SystemSpec
        The import (:class:`~dmeda_ctrl.fmu.systemspec.SystemSpec`), with its ``structure``,
        flat ``connections`` and ``transformations``.
    instances : mapping
        The system's FMU instances (conversion blocks left out).
    connections : mapping
        ``(source, target) -> (factor, offset)`` of its ``ssc:LinearTransformation`` (None:
        none or a unit conversion): the system's connections with the conversion blocks taken
        out.

    Raises
    ------
    FMUInputError
        The first FMU or connection added or removed, or a transformation changed, named.
    """
    where = f"SSP export: the system differs from the nested systems of {spec.source.name}"
    hint = "; write it flat (nested=False, dmeda fmu cosim --export-ssp-flat)"
    read = {inst for _, _, inst in components(spec.structure)} if spec.structure is not None else set()
    added = [i for i in instances if i not in read]
    if added:
        raise FMUInputError(f"{where} (the FMU {added[0]} was added){hint}")
    gone = sorted(read - set(instances))
    if gone:
        raise FMUInputError(f"{where} (the FMU {gone[0]} is gone){hint}")
    expected = set(spec.connections)
    for pair in list(connections) + sorted(expected - set(connections)):
        src, dst = pair
        if pair not in expected:
            raise FMUInputError(f"{where} (the connection {src} -> {dst} was added){hint}")
        if pair not in connections:
            raise FMUInputError(f"{where} (the connection {src} -> {dst} is gone){hint}")
        if connections[pair] != spec.transformations.get(pair):
            raise FMUInputError(f"{where} (the transformation of {src} -> {dst} changed){hint}")


def _same(a: Any, b: Any) -> bool:
    return type(a) is type(b) and a == b


def connector_values(structure: SspSystem, values: Mapping[str, Any]) -> dict[_Path, dict[str, Any]]:
    """The values to bind to the system connectors of *structure* (see the module docstring).

    Parameters
    ----------
    structure : SspSystem
        The top system.
    values : mapping
        The system's parameter and start values, ``"instance.variable" -> value``.

    Returns
    -------
    dict
        System path -> ``{connector: value}`` (systems without bound connectors left out).

    Raises
    ------
    FMUInputError
        A bound connector whose variables now hold values one binding cannot give.
    """
    out: dict[_Path, dict[str, Any]] = {}

    def visit(node: SspSystem, path: _Path) -> None:
        for connector, (value, delivered, transformed) in node.bound.items():
            now = {key: values.get(key) for key in delivered}
            if all(key in values and _same(now[key], v) for key, v in delivered.items()):
                out.setdefault(path, {})[connector] = value
                continue
            first = next(iter(now.values()))
            if (
                not transformed
                and all(k in values for k in now)
                and all(_same(v, first) for v in now.values())
            ):
                out.setdefault(path, {})[connector] = first
                continue
            raise FMUInputError(
                f"SSP export: connector {connector!r} of system {_label(structure, path)!r} is bound "
                f"and sets {', '.join(delivered)}, whose values ({', '.join(repr(v) for v in now.values())}) "
                "one value on that connector cannot give; write the system flat (nested=False, "
                "dmeda fmu cosim --export-ssp-flat) to bind each variable"
            )
        for name, el in node.elements:
            if isinstance(el, SspSystem):
                visit(el, path + (name,))

    visit(structure, ())
    return out


def covered(structure: SspSystem, bound: Mapping[_Path, Mapping[str, Any]]) -> set[str]:
    """The ``instance.variable`` names the bound connectors set (left out of the components' bindings).

    Parameters
    ----------
    structure : SspSystem
        The top system.
    bound : mapping
        :func:`connector_values`.

    Returns
    -------
    set of str
        The ``instance.variable`` names the connectors bound in *bound* set on re-import.
    """
    out: set[str] = set()

    def visit(node: SspSystem, path: _Path) -> None:
        for connector in bound.get(path, {}):
            out.update(node.bound[connector][1])
        for name, el in node.elements:
            if isinstance(el, SspSystem):
                visit(el, path + (name,))

    visit(structure, ())
    return out


def extra_connectors(structure: SspSystem) -> dict[str, set[str]]:
    """Instance -> the variables the structure's connections name on that component.

    Parameters
    ----------
    structure : SspSystem
        The top system.

    Returns
    -------
    dict
        For each component, the connector names its connections use (a parameter fed by a
        system connector is one: the export gives it a connector of kind ``parameter``).
    """
    out: dict[str, set[str]] = {}

    def visit(node: SspSystem) -> None:
        inst = {name: el for name, el in node.elements if not isinstance(el, SspSystem)}
        for a, ca, b, cb, _ in node.connections:
            for element, connector in ((a, ca), (b, cb)):
                if element in inst:
                    out.setdefault(inst[element], set()).add(connector)
        for _, el in node.elements:
            if isinstance(el, SspSystem):
                visit(el)

    visit(structure)
    return out
