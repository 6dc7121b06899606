"""SSP export: a :class:`~dmeda_ctrl.fmu.system.System` of FMUs as an ``.ssp`` archive.

:func:`write_ssp` (``System.to_ssp``, ``dmeda fmu cosim --system x.toml --export-ssp
out.ssp``) writes ``SystemStructure.ssd`` and the FMUs under ``resources/``:

- one ``ssd:Component`` per FMU block, with an ``ssd:Connector`` (kind, ``ssc:Real unit=``
  from the FMU, ``ssc:Integer``/``ssc:Boolean``/``ssc:String``) for each input and output,
  and the units used defined in ``ssd:Units`` (SI base units from the FMUs' definitions);
- the connections (``ssd:Connection`` between component connectors);
- the parameter and start values as the component's inline ``ssd:ParameterBindings``
  (in SSP a bound value is the variable's start value, whatever its causality);
- ``ssd:DefaultExperiment`` with the start and stop time of the run and its step as the
  Open Simulation Platform's fixed-step annotation (``osp:FixedStepAlgorithm baseStepSize``,
  which libcosim reads); master options that differ from the defaults (order, solver, ...)
  in an annotation of type ``dmeda-ctrl.master``, which :mod:`.ssp` reads back (other tools
  ignore annotations they do not know).

The prefixes are the standard's (``ssd``, ``ssc``, ``ssv``): libcosim matches them
literally. The archive is written to a temporary file beside the target and renamed
(:func:`dmeda_ctrl.io.atomic_path`); the target is checked first
(:func:`dmeda_ctrl.io.check_output_file`: not a folder, not one of the FMUs).

The conversion blocks an SSP import put in a connection (:mod:`.ssp_units`) are written as
that connection: a unit conversion plainly (the FMUs' units give it again on re-import), a
linear transformation with its ``ssc:LinearTransformation``.
Refused (one-line :class:`~dmeda_ctrl.errors.FMUInputError`): native and signal blocks (no
FMU to put in the archive: export them as FMUs first), array values (SSP 1.0 has none), and
an FMU run through the interface a re-import would not choose (SSP does not name it).
"""

from __future__ import annotations

import math
import numbers
import os
import zipfile
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.io import atomic_path, check_output_file

from .blocks import Block, FMUBlock
from .reader import _select_interface
from .ssp_values import NAMESPACES
from .units import parse_unit

__all__ = ["write_ssp", "ssd_text", "MASTER_ANNOTATION", "OSP_NAMESPACE", "DMEDA_NAMESPACE"]

#: Namespace of the Open Simulation Platform's SSP annotations (libcosim's fixed step).
OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: Namespace and annotation type of the master options of dmeda_ctrl.
DMEDA_NAMESPACE = "urn:dmeda-ctrl:ssp:1"
MASTER_ANNOTATION = "dmeda-ctrl.master"

_SSC_TYPES = {"Float64": "Real", "Float32": "Real", "Boolean": "Boolean", "String": "String"}


def _attrs(**kw: Any) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _typed(value: Any, what: str) -> str:
    """An ``ssv:`` typed value element."""
    if isinstance(value, (bool, np.bool_)):
        return f'<ssv:Boolean value="{str(bool(value)).lower()}"/>'
    if isinstance(value, numbers.Integral):
        return f'<ssv:Integer value="{int(value)}"/>'
    if isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise FMUInputError(f"SSP export: {what}: the value {value!r} is not finite")
        return f'<ssv:Real value="{float(value)!r}"/>'
    if isinstance(value, str):
        return f"<ssv:String{_attrs(value=value)}/>"
    raise FMUInputError(f"SSP export: {what}: {value!r} has no SSP 1.0 form (scalars only, no arrays)")


def _connector_names(block: FMUBlock) -> dict[str, str]:
    """Input/output name -> its ``ssc:`` type, for the scalars SSP 1.0 can type."""
    out = {}
    for name, port in block.variables.items():
        if port.causality not in ("input", "output") or port.shape:
            continue
        kind = _SSC_TYPES.get(port.type, "Integer" if port.type.startswith(("Int", "UInt")) else None)
        if kind is not None:
            out[name] = kind
    return out


def _unit(block: FMUBlock, name: str) -> str | None:
    v = block.handle.variables[name]
    return v.unit or getattr(v.declaredType, "unit", None) or None


def _connectors(block: FMUBlock) -> list[str]:
    out = []
    for name, kind in _connector_names(block).items():
        port = block.variables[name]
        unit = _unit(block, name) if kind == "Real" else None
        out.append(
            f"<ssd:Connector{_attrs(name=name, kind=port.causality)}><ssc:{kind}{_attrs(unit=unit)}/></ssd:Connector>"
        )
    return out


_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _units(blocks: Mapping[str, FMUBlock]) -> list[str]:
    """``ssd:Units``: the connectors' units with their SI base units, from the FMUs' definitions
    (else the toolbox's notation, :func:`~dmeda_ctrl.fmu.units.parse_unit`)."""
    used = sorted(
        {
            u
            for b in blocks.values()
            for n, k in _connector_names(b).items()
            if k == "Real" and (u := _unit(b, n))
        }
    )
    lines = []
    for name in used:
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
        attrs: dict[str, Any] = {k: e for k, e in zip(_BASE, exps) if e}
        attrs.update({"factor": repr(factor)} if factor != 1.0 else {})
        attrs.update({"offset": repr(offset)} if offset != 0.0 else {})
        lines.append(f"<ssc:Unit{_attrs(name=name)}><ssc:BaseUnit{_attrs(**attrs)}/></ssc:Unit>")
    return ["<ssd:Units>", *lines, "</ssd:Units>"] if lines else []


def _bindings(inst: str, values: Mapping[str, Any]) -> list[str]:
    if not values:
        return []
    items = [
        f"<ssv:Parameter{_attrs(name=k)}>{_typed(v, f'{inst}.{k}')}</ssv:Parameter>"
        for k, v in values.items()
    ]
    return [
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>",
        f'<ssv:ParameterSet version="1.0"{_attrs(name=f"{inst}_values")}><ssv:Parameters>',
        *items,
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>",
    ]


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
        f"<ssd:DefaultExperiment{_attrs(startTime=repr(float(start_time)), stopTime=None if stop is None else repr(stop))}>"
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
            f'<ssc:Annotation type="{MASTER_ANNOTATION}"><dmeda:Master{_attrs(**master)}/></ssc:Annotation>'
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


def _connections(system: Any) -> list[tuple[str, str, str]]:
    """``(source, target, transformation XML)``: a conversion block as the connection it
    converts (a unit conversion comes back from the units, a linear transformation is written)."""
    converted = {n: b.unit_conversion for n, b in system.blocks.items() if hasattr(b, "unit_conversion")}
    out = []
    for c in system.connections:
        inst = c.target.partition(".")[0]
        if inst in converted:
            src, dst, factor, offset, kind = converted[inst]
            linear = (
                f'<ssc:LinearTransformation factor="{factor!r}" offset="{offset!r}"/>'
                if kind == "linear"
                else ""
            )
            out.append((src, dst, linear))
        elif c.source.partition(".")[0] not in converted:
            out.append((c.source, c.target, ""))
    return out


def ssd_text(
    system: Any,
    resources: Mapping[str, str],
    duration: float | None = None,
    step: float | None = None,
    start_time: float = 0.0,
    name: str = "system",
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
        Name of the description and of its system.

    Returns
    -------
    str
        The XML text.
    """
    blocks = _fmu_blocks(system)
    values: dict[str, dict[str, Any]] = {inst: {} for inst in blocks}
    for key, value in {**system.parameters, **system.start}.items():
        inst, _, var = key.partition(".")
        values.setdefault(inst, {})[var] = value
    ns = "".join(f' xmlns:{p}="{uri}"' for p, uri in NAMESPACES.items() if p != "ssm")
    ns += f' xmlns:osp="{OSP_NAMESPACE}" xmlns:dmeda="{DMEDA_NAMESPACE}"'
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    lines.append(
        f'<ssd:SystemStructureDescription{ns}{_attrs(version="1.0", name=name)} generationTool="dmeda_ctrl">'
    )
    lines.append(f"<ssd:System{_attrs(name=name)}><ssd:Elements>")
    for inst, b in blocks.items():
        lines.append(
            f'<ssd:Component{_attrs(name=inst)} type="application/x-fmu-sharedlibrary"{_attrs(source=resources[inst])}>'
        )
        lines += ["<ssd:Connectors>", *_connectors(b), "</ssd:Connectors>", *_bindings(inst, values[inst])]
        lines.append("</ssd:Component>")
    lines.append("</ssd:Elements><ssd:Connections>")
    declared = {f"{inst}.{n}" for inst, b in blocks.items() for n in _connector_names(b)}
    for source, target, linear in _connections(system):
        for end in (source, target):
            if end not in declared:
                raise FMUInputError(
                    f"SSP export: connection {source} -> {target}: {end} has no SSP 1.0 connector "
                    "(arrays, Binary and Clock variables have none)"
                )
        (si, _, sv), (ti, _, tv) = source.partition("."), target.partition(".")
        attrs = _attrs(startElement=si, startConnector=sv, endElement=ti, endConnector=tv)
        lines.append(
            f"<ssd:Connection{attrs}>{linear}</ssd:Connection>" if linear else f"<ssd:Connection{attrs}/>"
        )
    lines.append("</ssd:Connections></ssd:System>")
    lines += _units(blocks)
    lines += _experiment(start_time, duration, step, system.options)
    lines.append("</ssd:SystemStructureDescription>")
    return "\n".join(lines) + "\n"


def write_ssp(
    system: Any,
    path: str | os.PathLike[str],
    duration: float | None = None,
    step: float | None = None,
    start_time: float = 0.0,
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

    Returns
    -------
    Path
        *path*.

    Raises
    ------
    FMUInputError
        A block that is not an FMU, a value SSP cannot hold, or an interface an importer
        would not choose.
    """
    blocks = _fmu_blocks(system)
    resources = _resources(blocks)
    target = check_output_file(
        path, "SSP archive", inputs={f"FMU {inst}": src for inst, (_, src) in resources.items()}
    )
    text = ssd_text(
        system, {k: m for k, (m, _) in resources.items()}, duration, step, start_time, target.stem or "system"
    )
    with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", text)
        for member, src in sorted(set(resources.values())):
            zf.write(src, member)
    return target
