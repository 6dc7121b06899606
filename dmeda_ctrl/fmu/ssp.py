"""The connection part of SSP (System Structure and Parameterization) files.

Reads an SSP System Structure Description — a ``.ssd`` file, or the ``SystemStructure.ssd``
of an ``.ssp`` archive with its FMUs under ``resources/`` — into a
:class:`~dmeda_ctrl.fmu.systemspec.SystemSpec`: the FMU components of the top-level system
(``ssd:Component`` with an FMU ``source``), the connections between their connectors
(``ssd:Connection``), the values bound to the components' connectors inline
(``ssd:ParameterBindings`` → ``ssv:ParameterSet``) or from a referenced ``.ssv`` file, with
the names of the set translated by a parameter mapping (``ssm:ParameterMapping``, inline or
a referenced ``.ssm`` file), and the start/stop time of ``ssd:DefaultExperiment``.

As in the standard (and OMSimulator), a bound value is the start value of the variable it
names: a parameter stays a parameter, and a binding on an input, output or state sets its
start value — the robot's initial state can be written in ``ParameterBindings``. The values
go to :attr:`SystemSpec.bindings`; which of the two they are is decided by the variable's
causality when the FMUs are opened (:func:`dmeda_ctrl.fmu.systemfile.build_system`).

A mapping entry ``source → target`` gives the value of parameter *source* of the set to
connector *target* (one source may feed several targets, as in OMSimulator), optionally
through ``ssc:LinearTransformation`` (``factor·value + offset``, Real values); parameters of
the set that the mapping does not name keep their names, and a connector that would receive
two values is refused.

Not read (refused with a message where it changes the meaning): nested systems,
connections to the system's own connectors, bindings of the system itself, other mapping
transformations, signal dictionaries, units/linear transformations on connections.

Archives are checked like FMUs (member names, size and compression-ratio limits) before
they are extracted into a ``dmeda_fmu_<pid>_*`` temp folder removed with the system. XML
with a document type declaration (entity expansion) is refused.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

from dmeda_ctrl.errors import FMUInputError, LimitError
from dmeda_ctrl.io import fmu_temp_prefix, read_bytes_file

from .reader import _DECODE_ERRORS, check_archive_sizes, check_members
from .systemspec import SystemSpec

__all__ = ["read_ssp", "read_ssd"]

_FMU_TYPES = ("application/x-fmu-sharedlibrary", None, "")


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c.tag) == name]


def _child(el: ET.Element, name: str) -> ET.Element | None:
    found = _children(el, name)
    return found[0] if found else None


def _parse(path: Path) -> ET.Element:
    data = read_bytes_file(path, "SSP file", error=FMUInputError)
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise FMUInputError(f"{path.name}: XML document type declarations are not accepted")
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise FMUInputError(f"{path.name}: not valid XML ({exc})") from None


def _value(el: ET.Element, where: str) -> Any:
    for typed in el:
        kind, raw = _local(typed.tag), typed.get("value")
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
    pset = root if _local(root.tag) == "ParameterSet" else _child(root, "ParameterSet")
    if pset is None:
        raise FMUInputError(f"{where}: no ssv:ParameterSet")
    params = _child(pset, "Parameters")
    out = {}
    for p in _children(params, "Parameter") if params is not None else []:
        name = p.get("name")
        if not name:
            raise FMUInputError(f"{where}: ssv:Parameter without a name")
        out[name] = _value(p, f"{where}: parameter {name}")
    return out


def _bindings(comp: ET.Element, base: Path, inst: str, where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    holder = _child(comp, "ParameterBindings")
    for binding in _children(holder, "ParameterBinding") if holder is not None else []:
        prefix = binding.get("prefix", "")
        source = binding.get("source")
        if source:
            values = _parameter_set(_parse(_resolve(base, source, where)), f"{where}: {source}")
        else:
            inline = _child(binding, "ParameterValues")
            if inline is None:
                continue
            values = _parameter_set(inline, f"{where}: component {inst}")
        mapping = _child(binding, "ParameterMapping")
        if mapping is not None:
            what = f"{where}: component {inst}"
            values = _apply_mapping(values, _mapping(mapping, base, what), what)
        for name, value in values.items():
            name = name[len(prefix) :] if prefix and name.startswith(prefix) else name
            out[f"{inst}.{name}"] = value
    return out


#: A mapping entry: (target name, factor, offset) (factor None: no transformation).
_Entry = tuple[str, float | None, float]


def _mapping(el: ET.Element, base: Path, where: str) -> dict[str, list[_Entry]]:
    """The entries of an ``ssd:ParameterMapping`` (inline ``ssm:ParameterMapping`` or ``.ssm``)."""
    source = el.get("source")
    if source:
        root = _parse(_resolve(base, source, where))
        where = f"{where}: {source}"
        pmap = root if _local(root.tag) == "ParameterMapping" else None
    else:
        pmap = _child(el, "ParameterMapping")
    if pmap is None:
        raise FMUInputError(f"{where}: parameter mapping without an ssm:ParameterMapping")
    out: dict[str, list[_Entry]] = {}
    for entry in _children(pmap, "MappingEntry"):
        src, dst = entry.get("source"), entry.get("target")
        if not src or not dst:
            raise FMUInputError(f"{where}: ssm:MappingEntry needs 'source' and 'target'")
        factor, offset = None, 0.0
        for t in entry:
            kind = _local(t.tag)
            if kind == "Annotations":
                continue
            if kind != "LinearTransformation":
                raise FMUInputError(f"{where}: mapping of {src}: {kind} is not supported")
            try:
                factor, offset = float(t.get("factor", "1")), float(t.get("offset", "0"))
            except ValueError:
                factor = offset = math.nan
            if not (math.isfinite(factor) and math.isfinite(offset)):
                raise FMUInputError(
                    f"{where}: mapping of {src}: factor and offset must be finite numbers, "
                    f"got {t.get('factor')!r} and {t.get('offset')!r}"
                )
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


def _experiment(root: ET.Element, where: str) -> dict[str, float]:
    """``ssd:DefaultExperiment`` as ``start_time``/``duration`` defaults."""
    exp = _child(root, "DefaultExperiment")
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
    return out


def _resolve(base: Path, source: str, where: str) -> Path:
    if "://" in source and not source.startswith("file:"):
        raise FMUInputError(f"{where}: only relative sources are supported, got {source!r}")
    source = source.removeprefix("file:")
    path = (base / source).resolve()
    if base.resolve() not in path.parents and path != base.resolve():
        raise FMUInputError(f"{where}: source {source!r} leaves the SSP folder")
    return path


def read_ssd(path: str | os.PathLike[str], base: Path | None = None) -> SystemSpec:
    """Read the components, connections, bound values and default experiment of a ``.ssd`` file.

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
        values and the default experiment.
    """
    path = Path(path)
    where = path.name
    root = _parse(path)
    if _local(root.tag) != "SystemStructureDescription":
        raise FMUInputError(f"{where}: not an SSP System Structure Description (root {_local(root.tag)})")
    system = _child(root, "System")
    if system is None:
        raise FMUInputError(f"{where}: no ssd:System")
    base = base or path.resolve().parent
    spec = SystemSpec(source=path, simulation=_experiment(root, where))
    own = _child(system, "ParameterBindings")
    if own is not None and len(own):
        raise FMUInputError(
            f"{where}: ParameterBindings of the system {system.get('name', '')!r} itself are not "
            "supported; bind the values on the components"
        )
    elements = _child(system, "Elements")
    for comp in list(elements) if elements is not None else []:
        kind, inst = _local(comp.tag), comp.get("name", "")
        if kind == "System":
            raise FMUInputError(f"{where}: nested system {inst!r} is not supported")
        if kind != "Component":
            continue
        if comp.get("type") not in _FMU_TYPES or not comp.get("source"):
            raise FMUInputError(f"{where}: component {inst!r} is not an FMU (type {comp.get('type')!r})")
        spec.fmus[inst] = {"path": _resolve(base, comp.get("source", ""), where), "interface": "auto"}
        spec.bindings.update(_bindings(comp, base, inst, where))
    connections = _child(system, "Connections")
    for c in _children(connections, "Connection") if connections is not None else []:
        a, b = c.get("startElement"), c.get("endElement")
        if not a or not b:
            raise FMUInputError(
                f"{where}: connection {c.get('startConnector')} -> {c.get('endConnector')} uses a connector "
                "of the system itself; only connections between components are supported"
            )
        if _child(c, "LinearTransformation") is not None or _child(c, "MapTransformation") is not None:
            raise FMUInputError(
                f"{where}: connection {a}.{c.get('startConnector')}: transformations are not supported"
            )
        spec.connections.append((f"{a}.{c.get('startConnector')}", f"{b}.{c.get('endConnector')}"))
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
