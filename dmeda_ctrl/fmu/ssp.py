"""The connection part of SSP (System Structure and Parameterization) files.

Reads an SSP System Structure Description — a ``.ssd`` file, or the ``SystemStructure.ssd``
of an ``.ssp`` archive with its FMUs under ``resources/`` — into a
:class:`~dmeda_ctrl.fmu.systemspec.SystemSpec`: the FMU components (``ssd:Component`` with
an FMU ``source``) of the system and of the systems nested in it (``ssd:System`` inside
``ssd:Elements``), the connections between their connectors (``ssd:Connection``), the
values bound to them (``ssd:ParameterBindings``: inline ``ssv:ParameterSet``\\ s or ``.ssv``
files, renamed by ``ssm:ParameterMapping``\\ s; :mod:`.ssp_values`), the units of the
connectors and the ``ssd:Units`` definitions (checked against the FMUs' own units when the
FMUs are opened, :mod:`.ssp_units`), and the start/stop time of ``ssd:DefaultExperiment``.

Nested systems are flattened as the standard describes them:
a component ``plant`` of the sub-system ``robot`` is the instance ``robot__plant`` (the
names joined by :data:`SEPARATOR`: an instance name of :class:`~dmeda_ctrl.fmu.system.System`
is an identifier, and ``.`` separates it from the variable); its SSP name ``robot.plant``
is kept in :attr:`SystemSpec.qualified`, and the systems as written (their connectors,
elements, connections, the values bound to their connectors) in :attr:`SystemSpec.structure`
(:class:`~dmeda_ctrl.fmu.ssp_nested.SspSystem`), which the export writes back nested.
A connection through the connectors of systems
(``ctrl.u -> robot.tau`` outside, ``robot.tau -> plant.tau_r`` inside, where an empty
``startElement``/``endElement`` is the system's own connector) becomes the connection
between the component connectors at its ends. A connector of a system that no component
output drives must be bound (its value then goes to the component connectors it feeds).

Bindings: as in the standard (and OMSimulator), a bound value is the start value of the
variable it names — a parameter stays a parameter, a binding on an input, output or state
sets its start value (decided by the variable's causality when the FMUs are opened,
:func:`dmeda_ctrl.fmu.systemfile.build_system`). A binding on a system names a connector of
that system or, dot-separated, a variable of one of its elements (``plant.mass``,
``robot.plant.mass``); a binding on an enclosing system overrides one on the element (the
composing system has the last word).

A connection's ``ssc:LinearTransformation`` (``end = factor·start + offset``; composed along
a chain through system connectors) goes to :attr:`SystemSpec.transformations`; the system
gets a conversion block for it (:func:`dmeda_ctrl.fmu.ssp_units.conversion_blocks`).

Not read (refused with a message where it changes the meaning): map transformations on
connections, mapping transformations other than ``ssc:LinearTransformation``, signal
dictionaries; elements other than FMU components and systems are ignored.

Archives are checked like FMUs (member names, size and compression-ratio limits) before
they are extracted into a ``dmeda_fmu_<pid>_*`` temp folder removed with the system. XML
with a document type declaration (entity expansion) is refused.
"""

from __future__ import annotations

import difflib
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dmeda_ctrl.errors import FMUInputError, LimitError
from dmeda_ctrl.io import fmu_temp_prefix

from .reader import _DECODE_ERRORS, check_archive_sizes, check_members
from .ssp_export import MASTER_ANNOTATION
from .ssp_nested import SspConnector, SspSystem
from .ssp_units import read_unit_definitions
from .ssp_values import binding_values, child, children, factor_offset, local, parse_xml, resolve_source
from .systemspec import SystemSpec

__all__ = ["read_ssp", "read_ssd", "SEPARATOR"]

_FMU_TYPES = ("application/x-fmu-sharedlibrary", None, "")
#: Joins the names of nested systems and of the component into the instance name.
SEPARATOR = "__"
#: Deepest nesting of systems read (a guard against a runaway file, far beyond real systems).
MAX_DEPTH = 64

#: A connection end: ``("c", instance, connector)`` of a component, ``("s", path, connector)``
#: of a system (*path*: the names of the systems from the top one down).
_Node = tuple[str, Any, str]
#: ``ssc:LinearTransformation`` of a connection: ``(factor, offset)``, end = factor·start + offset.
_Linear = tuple[float, float]


@dataclass
class _Tree:
    """What the walk over the (nested) systems collects before it is resolved."""

    where: str
    base: Path
    spec: SystemSpec
    elements: dict[tuple[str, ...], dict[str, str | None]] = field(default_factory=dict)
    connectors: dict[tuple[str, ...], dict[str, str | None]] = field(default_factory=dict)
    edges: dict[_Node, list[_Node]] = field(default_factory=dict)
    starts: list[_Node] = field(default_factory=list)
    bound: set[_Node] = field(default_factory=set)
    layered: list[tuple[int, str, Any]] = field(default_factory=list)
    pending: list[tuple[tuple[str, ...], str, Any]] = field(default_factory=list)
    transforms: dict[tuple[_Node, _Node], _Linear] = field(default_factory=dict)
    nodes: dict[tuple[str, ...], SspSystem] = field(default_factory=dict)


def _label(path: tuple[str, ...]) -> str:
    return ".".join(path)


_CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def _connector_list(el: ET.Element) -> list[SspConnector]:
    """The ``ssd:Connector``\\ s of *el*: name, kind, ``ssc:`` type and the unit of an ``ssc:Real``."""
    out = []
    holder = child(el, "Connectors")
    for c in children(holder, "Connector") if holder is not None else []:
        typed = next((t for t in c if local(t.tag) in _CONNECTOR_TYPES), None)
        kind, attrs = (local(typed.tag), dict(typed.attrib)) if typed is not None else (None, {})
        out.append(SspConnector(c.get("name", ""), c.get("kind"), kind, attrs))
    return out


def _connector_units(el: ET.Element) -> dict[str, str | None]:
    """Connector name -> the unit of its ``ssc:Real`` (None: none declared)."""
    return {c.name: c.unit for c in _connector_list(el)}


def _component(tree: _Tree, el: ET.Element, path: tuple[str, ...], name: str) -> str:
    """Add an FMU component of the system at *path*; its instance name."""
    where, spec = tree.where, tree.spec
    qualified = ".".join(path[1:] + (name,))
    if el.get("type") not in _FMU_TYPES or not el.get("source"):
        raise FMUInputError(f"{where}: component {qualified!r} is not an FMU (type {el.get('type')!r})")
    inst = SEPARATOR.join(path[1:] + (name,))
    if inst in spec.fmus:
        raise FMUInputError(
            f"{where}: components {spec.qualified.get(inst, inst)!r} and {qualified!r} both flatten to "
            f"the instance name {inst!r}; rename one"
        )
    spec.fmus[inst] = {"path": resolve_source(tree.base, el.get("source", ""), where), "interface": "auto"}
    if qualified != inst:
        spec.qualified[inst] = qualified
    for connector, unit in _connector_units(el).items():
        if unit:
            spec.units[f"{inst}.{connector}"] = unit
    values = binding_values(child(el, "ParameterBindings"), tree.base, f"component {qualified}", where)
    tree.layered.extend((len(path) + 1, f"{inst}.{k}", v) for k, v in values.items())
    return inst


def _walk(tree: _Tree, system: ET.Element, path: tuple[str, ...]) -> SspSystem:
    """Collect the components, connectors, connections and bindings of *system* and below."""
    if len(path) > MAX_DEPTH:
        raise FMUInputError(
            f"{tree.where}: system {_label(path[:3])}... is nested more than {MAX_DEPTH} systems deep"
        )
    node = SspSystem(path[-1], _connector_list(system))
    tree.nodes[path] = node
    tree.connectors[path] = {c.name: c.unit for c in node.connectors}
    elements: dict[str, str | None] = {}
    tree.elements[path] = elements
    holder = child(system, "Elements")
    for el in list(holder) if holder is not None else []:
        kind, name = local(el.tag), el.get("name", "")
        if kind not in ("Component", "System"):
            continue
        if not name or name in elements:
            problem = "has no name" if not name else f"named {name!r} twice"
            raise FMUInputError(f"{tree.where}: an element of system {_label(path)!r} {problem}")
        if kind == "System":
            elements[name] = None
            node.elements.append((name, _walk(tree, el, path + (name,))))
        else:
            inst = _component(tree, el, path, name)
            elements[name] = inst
            node.elements.append((name, inst))
    values = binding_values(
        child(system, "ParameterBindings"), tree.base, f"system {_label(path)}", tree.where
    )
    tree.pending.extend((path, k, v) for k, v in values.items())
    _connections(tree, system, path)
    return node


def _endpoint(
    tree: _Tree, path: tuple[str, ...], element: str | None, connector: str | None, what: str
) -> _Node:
    if not connector:
        raise FMUInputError(f"{tree.where}: {what}: a connection end without a connector")
    if not element:  # the system's own connector
        if connector not in tree.connectors[path]:
            raise FMUInputError(
                f"{tree.where}: {what}: system {_label(path)!r} has no connector {connector!r}"
            )
        return ("s", path, connector)
    elements = tree.elements[path]
    if element not in elements:
        close = difflib.get_close_matches(element, list(elements), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise FMUInputError(f"{tree.where}: {what}: system {_label(path)!r} has no element {element!r}{hint}")
    inst = elements[element]
    if inst is not None:
        return ("c", inst, connector)
    sub = path + (element,)
    if connector not in tree.connectors[sub]:
        raise FMUInputError(f"{tree.where}: {what}: system {_label(sub)!r} has no connector {connector!r}")
    return ("s", sub, connector)


def _connections(tree: _Tree, system: ET.Element, path: tuple[str, ...]) -> None:
    holder = child(system, "Connections")
    for c in children(holder, "Connection") if holder is not None else []:
        a = (c.get("startElement") or "", c.get("startConnector") or "")
        b = (c.get("endElement") or "", c.get("endConnector") or "")
        what = f"connection {'.'.join(filter(None, a))} -> {'.'.join(filter(None, b))} in system {_label(path)!r}"
        if any(child(c, k) is not None for k in ("MapTransformation", "BooleanMappingTransformation")):
            raise FMUInputError(
                f"{tree.where}: {what}: only ssc:LinearTransformation is supported on connections"
            )
        start = _endpoint(tree, path, *a, what)
        end = _endpoint(tree, path, *b, what)
        linear = child(c, "LinearTransformation")
        if linear is not None:
            tree.transforms[(start, end)] = factor_offset(
                linear, f"{tree.where}: {what}: ssc:LinearTransformation factor and offset"
            )
        tree.nodes[path].connections.append((*a, *b, tree.transforms.get((start, end))))
        if start not in tree.edges:
            tree.starts.append(start)
        tree.edges.setdefault(start, []).append(end)


def _then(first: _Linear | None, second: _Linear | None) -> _Linear | None:
    """*first*, then *second* (None: the identity)."""
    if first is None or second is None:
        return first or second
    return second[0] * first[0], second[0] * first[1] + second[1]


#: What a connector feeds: (component connector, system connectors passed, transformation).
_Reached = tuple[_Node, tuple[_Node, ...], "_Linear | None"]


def _reach(tree: _Tree, node: _Node, seen: set[_Node] | None = None) -> list[_Reached]:
    """The component connectors *node* feeds, each with the system connectors on the way and
    the connections' linear transformations composed."""
    seen = seen if seen is not None else {node}
    out: list[_Reached] = []
    for nxt in tree.edges.get(node, []):
        here = tree.transforms.get((node, nxt))
        if nxt[0] == "c":
            out.append((nxt, (), here))
        elif nxt not in seen:
            seen.add(nxt)
            out.extend((end, (nxt, *via), _then(here, t)) for end, via, t in _reach(tree, nxt, seen))
    return out


def _name(node: _Node) -> str:
    return f"{node[1]}.{node[2]}" if node[0] == "c" else f"{_label(node[1])}.{node[2]}"


def _resolve_connections(tree: _Tree) -> None:
    """Connections between component connectors; a system connector feeding components must be driven or bound."""
    spec = tree.spec
    fed: set[_Node] = set()
    for start in tree.starts:
        if start[0] != "c":
            continue
        for end, via, linear in _reach(tree, start):
            pair = (_name(start), _name(end))
            fed.update(via)
            if pair in spec.connection_units:
                continue
            spec.connections.append(pair)
            if linear is not None:
                spec.transformations[pair] = linear
            spec.connection_units[pair] = [
                (f"connector {n[2]} of system {_label(n[1])}", u)
                for n in via
                if (u := tree.connectors[n[1]].get(n[2]))
            ]
    driven = {end for ends in tree.edges.values() for end in ends}
    for start in tree.starts:  # the first system connector of a chain nothing drives nor binds
        if start[0] == "s" and start not in fed | tree.bound | driven:
            ends = _reach(tree, start)
            if ends:
                raise FMUInputError(
                    f"{tree.where}: {_name(ends[0][0])} is connected to the connector {start[2]!r} of system "
                    f"{_label(start[1])!r}, which no component output drives; connect or bind that connector"
                )


#: What a binding sets: ``instance.variable`` names with the transformations on the way, and
#: the system connector bound (None: a variable of a component).
_Targets = tuple[list[tuple[str, "_Linear | None"]], "_Node | None"]


def _bound(tree: _Tree, path: tuple[str, ...], name: str) -> _Targets:
    """The ``instance.variable`` names a binding *name* of the system at *path* sets (with the
    transformation of the connections the value passes), and the connector it binds."""
    if name in tree.connectors[path]:
        node = ("s", path, name)
        reached = _reach(tree, node)
        tree.bound.add(node)
        tree.bound.update(n for _, via, _ in reached for n in via)  # the connectors it passes are fed
        targets = [(_name(end), linear) for end, _, linear in reached]
        if not targets:
            raise FMUInputError(
                f"{tree.where}: binding {name!r} of system {_label(path)!r}: the connector feeds no component"
            )
        return targets, node
    first, dot, rest = name.partition(".")
    elements = tree.elements[path]
    if dot and first in elements:
        inst = elements[first]
        return ([(f"{inst}.{rest}", None)], None) if inst is not None else _bound(tree, path + (first,), rest)
    choices = list(tree.connectors[path]) + [f"{e}." for e in elements]
    close = difflib.get_close_matches(name, choices, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise FMUInputError(
        f"{tree.where}: binding {name!r} of system {_label(path)!r}: no connector or element of that name{hint}"
    )


def _experiment(root: ET.Element, where: str) -> dict[str, float]:
    """``ssd:DefaultExperiment`` as ``start_time``/``duration`` defaults."""
    exp = child(root, "DefaultExperiment")
    if exp is None:
        return {}
    times = {}
    for key in ("startTime", "stopTime"):
        raw = exp.get(key)
        if raw is None:
            continue
        try:
            times[key] = float(raw)
        except ValueError:
            raise FMUInputError(f"{where}: ssd:DefaultExperiment {key} {raw!r} is not a number") from None
        if not math.isfinite(times[key]):
            raise FMUInputError(f"{where}: ssd:DefaultExperiment {key} must be finite, got {raw!r}")
    start = times.get("startTime", 0.0)
    out = {"start_time": start} if "startTime" in times else {}
    if "stopTime" in times:
        if times["stopTime"] <= start:
            raise FMUInputError(
                f"{where}: ssd:DefaultExperiment stopTime ({times['stopTime']:g}) must be after "
                f"startTime ({start:g})"
            )
        out["duration"] = times["stopTime"] - start
    out.update(_annotations(exp, where))
    return out


_TEXT_OPTIONS = ("order", "coupling", "solver", "algebraic_loops")
_LIST_OPTIONS = ("sequence", "record")
_NUMBER_OPTIONS = ("me_step", "tolerance", "event_tolerance", "fmu_tolerance", "timeout", "loop_tolerance")
_INTEGER_OPTIONS = ("loop_iterations", "threads")


def _annotations(exp: ET.Element, where: str) -> dict[str, Any]:
    """The step of the OSP fixed-step annotation and the master options of dmeda_ctrl's."""
    out: dict[str, Any] = {}
    holder = child(exp, "Annotations")
    for ann in children(holder, "Annotation") if holder is not None else []:
        kind = ann.get("type")
        if kind == "com.opensimulationplatform":
            algorithm = child(ann, "Algorithm")
            fixed = child(algorithm, "FixedStepAlgorithm") if algorithm is not None else None
            if fixed is not None and fixed.get("baseStepSize") is not None:
                out["step"] = _number(
                    fixed.get("baseStepSize", ""), "osp:FixedStepAlgorithm baseStepSize", where
                )
        elif kind == MASTER_ANNOTATION:
            master = child(ann, "Master")
            for key, raw in (master.attrib if master is not None else {}).items():
                if key in _TEXT_OPTIONS:
                    out[key] = raw
                elif key in _LIST_OPTIONS:
                    out[key] = tuple(raw.split())
                elif key in _NUMBER_OPTIONS:
                    out[key] = _number(raw, f"master option {key}", where)
                elif key in _INTEGER_OPTIONS:
                    out[key] = _integer(raw, f"master option {key}", where)
                else:
                    known = _TEXT_OPTIONS + _LIST_OPTIONS + _NUMBER_OPTIONS + _INTEGER_OPTIONS
                    close = difflib.get_close_matches(key, known, n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    raise FMUInputError(
                        f"{where}: {MASTER_ANNOTATION} annotation: unknown option {key!r}{hint}"
                    )
    return out


def _integer(raw: str, what: str, where: str) -> int:
    try:
        return int(raw.strip())
    except ValueError:
        raise FMUInputError(f"{where}: {what} must be an integer, got {raw!r}") from None


def _number(raw: str, what: str, where: str) -> float:
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise FMUInputError(f"{where}: {what} must be a positive number, got {raw!r}")
    return value


def _transformed(value: Any, linear: _Linear | None, what: str) -> Any:
    if linear is None:
        return value
    if not isinstance(value, float):
        raise FMUInputError(f"{what}: a linear transformation applies to Real values, got {value!r}")
    return linear[0] * value + linear[1]


def read_ssd(path: str | os.PathLike[str], base: Path | None = None) -> SystemSpec:
    """Read the components, connections, bound values, units and default experiment of a ``.ssd``.

    Parameters
    ----------
    path : path
        The System Structure Description.
    base : Path, optional
        Folder component sources are relative to (default: the file's folder).

    Returns
    -------
    SystemSpec
        Components with paths resolved against *base*, connections, parameter and start
        values and the default experiment; nested systems flattened (see the module docstring).
    """
    path = Path(path)
    where = path.name
    root = parse_xml(path)
    if local(root.tag) != "SystemStructureDescription":
        raise FMUInputError(f"{where}: not an SSP System Structure Description (root {local(root.tag)})")
    system = child(root, "System")
    if system is None:
        raise FMUInputError(f"{where}: no ssd:System")
    spec = SystemSpec(source=path, simulation=_experiment(root, where))
    spec.unit_definitions = read_unit_definitions(child(root, "Units"), where)
    tree = _Tree(where, base or path.resolve().parent, spec)
    _walk(tree, system, (system.get("name") or "root",))
    for path_, name, value in tree.pending:  # inner systems first: the outer binding of a connector wins
        targets, node = _bound(tree, path_, name)
        delivered = {}
        for key, linear in targets:
            delivered[key] = _transformed(value, linear, f"{where}: binding {name!r}")
            tree.layered.append((len(path_), key, delivered[key]))
        if node is not None:
            transformed = any(linear is not None for _, linear in targets)
            tree.nodes[node[1]].bound[node[2]] = (value, delivered, transformed)
    _resolve_connections(tree)
    spec.structure = tree.nodes[next(iter(tree.nodes))]
    for _, key, value in sorted(tree.layered, key=lambda t: -t[0]):  # inner first: the outer overrides
        spec.bindings[key] = value
    return spec


def read_ssp(path: str | os.PathLike[str]) -> SystemSpec:
    """Read an ``.ssd`` file or an ``.ssp`` archive.

    Parameters
    ----------
    path : path
        ``.ssd`` or ``.ssp``.

    Returns
    -------
    SystemSpec
        For an archive, ``cleanup`` removes its extraction folder.
    """
    path = Path(path)
    if path.suffix.lower() == ".ssd":
        if not path.is_file():
            raise FMUInputError(f"SSP file not found: {path}")
        return read_ssd(path)
    if not path.is_file():
        raise FMUInputError(f"SSP file not found: {path}")
    root = Path(tempfile.mkdtemp(prefix=fmu_temp_prefix("ssp_")))
    try:
        try:
            with zipfile.ZipFile(path) as zf:
                check_members(zf.namelist(), path.name)
                check_archive_sizes(zf, path.name)
                if "SystemStructure.ssd" not in zf.namelist():
                    raise FMUInputError(f"{path.name}: SystemStructure.ssd is missing from the archive")
                zf.extractall(root)
        except (FMUInputError, LimitError):
            raise
        except _DECODE_ERRORS as exc:
            raise FMUInputError(f"{path.name}: not a valid SSP archive ({exc})") from None
        spec = read_ssd(root / "SystemStructure.ssd", base=root)
    except BaseException:
        shutil.rmtree(root, ignore_errors=True)
        raise
    spec.source = path
    spec.cleanup.append(lambda: shutil.rmtree(root, ignore_errors=True))
    return spec
