"""SSP export: a :class:`~dmeda_ctrl.fmu.system.System` of FMUs as an ``.ssp`` archive.

:func:`write_ssp` (``System.to_ssp``, ``dmeda fmu cosim --system x.toml --export-ssp
out.ssp``) writes ``SystemStructure.ssd`` and the FMUs under ``resources/``:

- one ``ssd:Component`` per FMU block, with an ``ssd:Connector`` (kind, ``ssc:Real unit=``
  from the FMU or else the SSD the system was read from, ``ssc:Integer``/``ssc:Boolean``/
  ``ssc:String``) for each input and output, and the units used defined in ``ssd:Units``
  (SI base units from the SSD's definitions, else the FMUs');
- the connections (``ssd:Connection`` between component connectors);
- for a system read from an SSD with nested systems (``nested=None``, the default, or
  ``True``): those systems as read instead of one flat system - their connectors, the
  values bound to system connectors, the components under their own names, the connections
  across the hierarchy with their linear transformations (:mod:`.ssp_nested` checks that
  the system was not changed since); ``nested=False`` writes it flat (instances
  ``robot__plant``), as libcosim, which reads no nested systems, needs;
- the parameter and start values as the component's inline ``ssd:ParameterBindings``
  (in SSP a bound value is the variable's start value, whatever its causality);
- ``ssd:DefaultExperiment`` with the start and stop time of the run and its step as the
  Open Simulation Platform's fixed-step annotation (``osp:FixedStepAlgorithm baseStepSize``,
  which libcosim reads); master options that differ from the defaults (order, solver, ...)
  in an annotation of type ``dmeda-ctrl.master``, which :mod:`.ssp` reads back (other tools
  ignore annotations they do not know).

The elements are written by :mod:`.ssp_xml`, with the prefixes of the standard (``ssd``,
``ssc``, ``ssv``): libcosim matches them literally. The archive is written to a temporary file beside the target and renamed
(:func:`dmeda_ctrl.io.atomic_path`); the target is checked first (:func:`check_ssp_name`:
it ends in ``.ssp``; :func:`dmeda_ctrl.io.check_output_file`: not a folder, not one of the
FMUs).

The conversion blocks an SSP import put in a connection (:mod:`.ssp_units`) are written as
that connection: a unit conversion plainly (the connectors' units give it again on
re-import; flat, where only a system connector had the unit, as the connection's
``ssc:LinearTransformation``), a linear transformation with its ``ssc:LinearTransformation``.
Refused (one-line :class:`~dmeda_ctrl.errors.FMUInputError`): native and signal blocks (no
FMU to put in the archive: export them as FMUs first), array values (SSP 1.0 has none),
integers beyond 32 bits (its ``ssv:Integer``), text with a character XML 1.0 cannot hold
(a control character), and an FMU run through the interface a
re-import would not choose (SSP does not name it).
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.io import atomic_path, check_output_file

from .block_base import Block
from .blocks import FMUBlock
from .reader import _select_interface
from .ssp_nested import SspSystem, check_structure, connector_values, covered, extra_connectors
from .ssp_values import NAMESPACES
from .ssp_xml import (
    connection_element,
    connector_elements,
    connector_names,
    connector_unit,
    linear_transformation,
    parameter_bindings,
    system_connector,
    units_element,
    xml_attributes,
)

__all__ = [
    "write_ssp",
    "check_ssp_export",
    "ssd_text",
    "check_ssp_name",
    "MASTER_ANNOTATION",
    "OSP_NAMESPACE",
    "DMEDA_NAMESPACE",
]

#: Namespace of the Open Simulation Platform's SSP annotations (libcosim's fixed step).
OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: Namespace and annotation type of the master options of dmeda_ctrl.
DMEDA_NAMESPACE = "urn:dmeda-ctrl:ssp:1"
MASTER_ANNOTATION = "dmeda-ctrl.master"


@dataclass
class _Parts:
    """What the writers of one SSD share: the FMU blocks, their archive members, the units
    the SSD gave their connectors, the values per instance, the bound system connectors."""

    blocks: Mapping[str, FMUBlock]
    resources: Mapping[str, str]
    declared: Mapping[str, str]
    values: dict[str, dict[str, Any]] = field(default_factory=dict)
    bound: dict[tuple[str, ...], dict[str, Any]] = field(default_factory=dict)
    covered: set[str] = field(default_factory=set)
    extra: dict[str, set[str]] = field(default_factory=dict)

    def used_units(self, structure: SspSystem | None) -> set[str]:
        """The units of the connectors written (components and, nested, systems)."""
        used = {
            u
            for b in self.blocks.values()
            for n, k in connector_names(b, self.extra.get(b.name, ())).items()
            if k == "Real" and (u := connector_unit(b, n, self.declared))
        }

        def visit(node: SspSystem) -> None:
            used.update(c.unit for c in node.connectors if c.unit)
            for _, el in node.elements:
                if isinstance(el, SspSystem):
                    visit(el)

        if structure is not None:
            visit(structure)
        return used


def _master_options(options: Any) -> dict[str, str]:
    """The options that differ from :class:`SystemOptions`' defaults, as attribute strings."""
    out = {}
    for f in fields(options):
        value, default = getattr(options, f.name), f.default
        if value == default:
            continue
        out[f.name] = (
            " ".join(value)
            if isinstance(value, tuple)
            else repr(value)
            if isinstance(value, float)
            else str(value)
        )
    return out


def _experiment(start_time: float, duration: float | None, step: float | None, options: Any) -> list[str]:
    stop = start_time + duration if duration is not None else None
    lines = [
        f"<ssd:DefaultExperiment{xml_attributes(startTime=repr(float(start_time)), stopTime=None if stop is None else repr(stop))}>"
    ]
    lines.append("<ssd:Annotations>")
    if step is not None:
        lines.append(
            f'<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
            f'<osp:FixedStepAlgorithm baseStepSize="{float(step)!r}"/></osp:Algorithm></ssc:Annotation>'
        )
    master = _master_options(options)
    if master:
        lines.append(
            f'<ssc:Annotation type="{MASTER_ANNOTATION}"><dmeda:Master{xml_attributes(**master)}/></ssc:Annotation>'
        )
    lines.append("</ssd:Annotations></ssd:DefaultExperiment>")
    return lines if len(lines) > 3 else [lines[0][:-1] + "/>"]


def _fmu_blocks(system: Any) -> dict[str, FMUBlock]:
    blocks: dict[str, Block] = system.blocks
    out = {}
    for name, b in blocks.items():
        if hasattr(b, "unit_conversion"):  # put in by the SSP import: the FMUs' units say it again
            continue
        if not isinstance(b, FMUBlock):
            raise FMUInputError(
                f"SSP export: {name} is a {b.kind} block, not an FMU; an SSP archive holds FMUs "
                "(export it first, e.g. dmeda fmu export --kind controller, and name the FMU in the system)"
            )
        auto = _select_interface(b.handle.model_description, "auto", name)
        if b.interface != auto:
            raise FMUInputError(
                f"SSP export: {name} runs as {b.interface}, but SSP does not name the interface and an "
                f"importer takes {auto}; run the system with interface auto to export it"
            )
        out[name] = b
    return out


def _resources(blocks: Mapping[str, FMUBlock]) -> dict[str, tuple[str, Path]]:
    """Instance -> (archive member, source file): one member per distinct FMU file."""
    members: dict[Path, str] = {}
    out = {}
    for name, b in blocks.items():
        src = Path(b.handle.path).resolve()
        if src not in members:
            member, i = f"resources/{src.stem}.fmu", 1
            while member in members.values():
                member, i = f"resources/{src.stem}_{i}.fmu", i + 1
            members[src] = member
        out[name] = (members[src], src)
    return out


#: A connection of the system as SSP writes it: source, target, the conversion block's
#: ``(factor, offset)`` (None: none) and its kind (``"unit"``, ``"linear"``, None).
_Plain = tuple[str, str, "tuple[float, float] | None", "str | None"]


def _connections(system: Any) -> list[_Plain]:
    """The connections with each conversion block as the connection it converts."""
    converted = {n: b.unit_conversion for n, b in system.blocks.items() if hasattr(b, "unit_conversion")}
    out: list[_Plain] = []
    for c in system.connections:
        inst = c.target.partition(".")[0]
        if inst in converted:
            src, dst, factor, offset, kind = converted[inst]
            out.append((src, dst, (factor, offset), kind))
        elif c.source.partition(".")[0] not in converted:
            out.append((c.source, c.target, None, None))
    return out


def _component(
    name: str, block: FMUBlock, source: str, values: Mapping[str, Any], parts: _Parts
) -> list[str]:
    """An ``ssd:Component`` *name*: its connectors (SSP 1.0 typed, with units) and values."""
    head = f'<ssd:Component{xml_attributes(name=name)} type="application/x-fmu-sharedlibrary"{xml_attributes(source=source)}>'
    connectors = connector_elements(block, parts.declared, parts.extra.get(block.name, ()))
    bindings = parameter_bindings(block.name, values, name)
    if connectors:  # the schema wants an ssd:Connectors to hold one at least
        connectors = ["<ssd:Connectors>", *connectors, "</ssd:Connectors>"]
    return [head, *connectors, *bindings, "</ssd:Component>"]


def _nested_system(node: SspSystem, path: tuple[str, ...], parts: _Parts) -> list[str]:
    """The ``ssd:System`` *node* as it was read: its connectors, the values bound to them, its
    components and systems, its connections (with their linear transformations)."""
    label = ".".join(path) or node.name
    lines = [f"<ssd:System{xml_attributes(name=node.name)}>"]
    if node.connectors:
        lines += ["<ssd:Connectors>", *(system_connector(c) for c in node.connectors), "</ssd:Connectors>"]
    lines += parameter_bindings(label, parts.bound.get(path, {}), node.name)
    lines.append("<ssd:Elements>")
    for name, el in node.elements:
        if isinstance(el, SspSystem):
            lines += _nested_system(el, path + (name,), parts)
        else:
            lines += _component(name, parts.blocks[el], parts.resources[el], parts.values[el], parts)
    lines.append("</ssd:Elements>")
    if node.connections:
        lines.append("<ssd:Connections>")
        lines += [
            connection_element(a, ca, b, cb, linear_transformation(t)) for a, ca, b, cb, t in node.connections
        ]
        lines.append("</ssd:Connections>")
    lines.append("</ssd:System>")
    return lines


def _structure(spec: Any, nested: bool | None) -> SspSystem | None:
    """The nested systems to write (None: write one flat system)."""
    structure = getattr(spec, "structure", None)
    if nested is False:
        return None
    if structure is None or not structure.hierarchical:
        if nested:
            raise FMUInputError(
                "SSP export: nested=True, but the system was not read from an SSD with nested systems "
                "(or connectors of its systems); there is no hierarchy to write"
            )
        return None
    return structure


def _check_structure(system: Any, spec: Any, blocks: Mapping[str, FMUBlock]) -> None:
    conns = {}
    for src, dst, linear, kind in _connections(system):
        conns[(src, dst)] = linear if kind == "linear" else None
    check_structure(spec, blocks, conns)


def _flat_system(system: Any, name: str, parts: _Parts) -> list[str]:
    """One ``ssd:System`` of every FMU block, the connections between component connectors."""
    blocks = parts.blocks
    lines = [f"<ssd:System{xml_attributes(name=name)}><ssd:Elements>"]
    for inst, b in blocks.items():
        lines += _component(inst, b, parts.resources[inst], parts.values[inst], parts)
    lines.append("</ssd:Elements>")
    conns: list[str] = []
    kinds = {f"{inst}.{n}": k for inst, b in blocks.items() for n, k in connector_names(b).items()}
    united = {
        e
        for e, k in kinds.items()
        if k == "Real" and connector_unit(blocks[e.partition(".")[0]], e.partition(".")[2], parts.declared)
    }
    for source, target, linear, kind in _connections(system):
        for end in (source, target):
            if end not in kinds:
                raise FMUInputError(
                    f"SSP export: connection {source} -> {target}: {end} has no SSP 1.0 connector "
                    "(arrays, Binary and Clock variables have none)"
                )
        if kind == "unit" and {source, target} <= united:
            linear = None  # the units written give the conversion again
        (si, _, sv), (ti, _, tv) = source.partition("."), target.partition(".")
        conns.append(connection_element(si, sv, ti, tv, linear_transformation(linear)))
    if conns:  # the schema wants an ssd:Connections to hold one at least
        lines += ["<ssd:Connections>", *conns, "</ssd:Connections>"]
    lines.append("</ssd:System>")
    return lines


def ssd_text(
    system: Any,
    resources: Mapping[str, str],
    duration: float | None = None,
    step: float | None = None,
    start_time: float = 0.0,
    name: str = "system",
    nested: bool | None = None,
) -> str:
    """The ``SystemStructure.ssd`` of *system* (FMU blocks only).

    Parameters
    ----------
    system : System
        The system (its blocks, connections, parameters, start values and options).
    resources : mapping
        Instance -> the component's ``source`` (``resources/plant.fmu``).
    duration, step : float, optional
        Simulated time and communication step [s] of the default experiment.
    start_time : float
        Start time [s].
    name : str
        Name of the description and of its (flat) system.
    nested : bool or None
        Write the nested systems of the SSD the system was read from (None: when it had any;
        True: refuse without; False: one flat system).

    Returns
    -------
    str
        The XML text.
    """
    blocks = _fmu_blocks(system)
    spec = getattr(system, "spec", None)
    structure = _structure(spec, nested)
    merged = {**system.parameters, **system.start}
    parts = _Parts(blocks, resources, getattr(spec, "units", None) or {})
    if structure is not None:
        _check_structure(system, spec, blocks)
        parts.bound = connector_values(structure, merged)
        parts.covered = covered(structure, parts.bound)
        parts.extra = extra_connectors(structure)
    values: dict[str, dict[str, Any]] = {inst: {} for inst in blocks}
    for key, value in merged.items():
        inst, _, var = key.partition(".")
        if key not in parts.covered:
            values.setdefault(inst, {})[var] = value
    parts.values = values
    ns = "".join(f' xmlns:{p}="{uri}"' for p, uri in NAMESPACES.items() if p != "ssm")
    ns += f' xmlns:osp="{OSP_NAMESPACE}" xmlns:dmeda="{DMEDA_NAMESPACE}"'
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    lines.append(
        f'<ssd:SystemStructureDescription{ns}{xml_attributes(version="1.0", name=name)} generationTool="dmeda_ctrl">'
    )
    lines += (
        _nested_system(structure, (), parts) if structure is not None else _flat_system(system, name, parts)
    )
    lines += units_element(blocks, parts.used_units(structure), getattr(spec, "unit_definitions", None) or {})
    lines += _experiment(start_time, duration, step, system.options)
    lines.append("</ssd:SystemStructureDescription>")
    return "\n".join(lines) + "\n"


def check_ssp_name(path: str | os.PathLike[str]) -> Path:
    """Refuse an archive name that does not end in ``.ssp``.

    Parameters
    ----------
    path : path
        The archive to write.

    Returns
    -------
    Path
        *path*.

    Raises
    ------
    FMUInputError
        Another suffix: an importer takes a ``.ssd`` for the XML file itself (and a ``.toml``
        for a system file), so the archive would not be read again, and the name may be the
        system file the user wrote.
    """
    target = Path(path)
    if target.suffix.lower() != ".ssp":
        raise FMUInputError(f"SSP archive name must end in .ssp, got {target.name!r}")
    return target


def write_ssp(
    system: Any,
    path: str | os.PathLike[str],
    duration: float | None = None,
    step: float | None = None,
    start_time: float = 0.0,
    nested: bool | None = None,
) -> Path:
    """Write *system* as an ``.ssp`` archive (``SystemStructure.ssd`` + ``resources/*.fmu``).

    Parameters
    ----------
    system : System
        A system of FMU blocks.
    path : path
        The archive to write (replaced atomically; not a folder, not one of the FMUs).
    duration, step : float, optional
        The default experiment's length and communication step [s].
    start_time : float
        Its start time [s].
    nested : bool or None
        None (default): a system read from an SSD with nested systems is written nested
        again, as it was read (its systems, their connectors and bound values, the
        connections across them); any other flat. False: flat (instances ``robot__plant``),
        as libcosim reads SSP (it takes every element of the top system for an FMU). True:
        nested, refused for a system without nested systems.

    Returns
    -------
    Path
        *path*.

    Raises
    ------
    FMUInputError
        A name not ending in ``.ssp``, a block that is not an FMU, a value SSP cannot hold, an interface an importer
        would not choose; nested: a system changed since it was read (an FMU or connection
        added or removed), or a bound system connector whose variables were given values one
        binding cannot give.
    """
    target, text, resources = _prepared(system, path, duration, step, start_time, nested)
    with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", text)
        for member, src in sorted(set(resources.values())):
            zf.write(src, member)
    return target


def check_ssp_export(
    system: Any,
    path: str | os.PathLike[str],
    duration: float | None = None,
    step: float | None = None,
    start_time: float = 0.0,
    nested: bool | None = None,
) -> Path:
    """Everything :func:`write_ssp` refuses, checked without writing (before a run, say).

    Parameters
    ----------
    system, path, duration, step, start_time, nested
        As for :func:`write_ssp`.

    Returns
    -------
    Path
        The archive's path, as :func:`write_ssp` would write it.

    Raises
    ------
    FMUInputError
        What :func:`write_ssp` would raise before writing.
    """
    return _prepared(system, path, duration, step, start_time, nested)[0]


def _prepared(
    system: Any,
    path: str | os.PathLike[str],
    duration: float | None,
    step: float | None,
    start_time: float,
    nested: bool | None,
) -> tuple[Path, str, dict[str, tuple[str, Path]]]:
    """The checked target, the SSD text and the resources of :func:`write_ssp`."""
    check_ssp_name(path)
    resources = _resources(_fmu_blocks(system))
    target = check_output_file(
        path, "SSP archive", inputs={f"FMU {inst}": src for inst, (_, src) in resources.items()}
    )
    members = {k: m for k, (m, _) in resources.items()}
    text = ssd_text(system, members, duration, step, start_time, target.stem or "system", nested)
    return target, text, resources
