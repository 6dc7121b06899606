"""System files: a co-simulation :class:`~dmeda_ctrl.fmu.system.System` described in TOML.

::

    [fmus]                        # instance = path relative to this file
    plant = "robot.fmu"
    other = { path = "x.fmu", interface = "ME" }

    [blocks]                      # native toolbox blocks
    ctrl = { kind = "dmeda-controller", reference = "circle" }

    [[connections]]
    from = "plant.x"              # an output
    to   = "ctrl.x"               # an input

    [parameters]                  # set before initialisation
    "plant.mass" = 25.0

    [start]                       # start values of states/inputs
    "plant.y" = -2.0

    [simulation]                  # defaults of --step / --duration and master options
    step = 1e-3
    duration = 10.0
    order = "jacobi"              # or "gauss-seidel" (with sequence = ["plant", "ctrl"])
    solver = "rk4"                # ME FMUs: "rk4" (me_step) or "cvode" (tolerance)
    algebraic_loops = "solve"     # or "refuse" (loop_tolerance, loop_iterations)
    threads = 1                   # CS FMUs of a step on N threads

An SSP System Structure Description (``.ssd``, or an ``.ssp`` archive) is read by
:mod:`.ssp` into the same description: its ``ParameterBindings`` become parameter values
on parameters and start values on inputs, outputs and states (as the TOML ``[start]``
table), its ``ssd:DefaultExperiment`` the defaults of ``start_time`` and ``duration``;
nested systems are flattened (instance ``robot__plant`` for the component ``plant`` of the
sub-system ``robot``; the systems as written stay in :attr:`SystemSpec.structure`, and the
built system keeps its spec in ``System.spec`` for a nested export). The units of every connection are checked when the FMUs are open
(:func:`~dmeda_ctrl.fmu.ssp_units.check_units`: the SSD's connector units against the FMUs',
the two ends of a connection alike or, in an SSP system, convertible: a conversion block
``unit_<k>`` then sits in the connection).
Every key is checked (unknown keys with "did you mean"), paths are resolved relative to
the file, and problems are one-line
:class:`~dmeda_ctrl.errors.FMUInputError`\\ s naming the file.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dmeda_ctrl.errors import ConfigError, FMUInputError
from dmeda_ctrl.io import read_toml_file
from dmeda_ctrl.options import check_unknown

from .block_base import Block
from .blocks import FMUBlock
from .master import controller_block
from .ssp import read_ssp
from .ssp_units import check_units, conversion_blocks
from .system import System, SystemOptions
from .systemspec import SystemSpec

__all__ = ["SystemSpec", "load_system", "read_system_file", "build_system", "load_path", "BLOCK_KINDS"]

_TOP = ("fmus", "blocks", "connections", "parameters", "start", "simulation")
_SIMULATION: tuple[str, ...] = ("step", "duration", "start_time", "order", "coupling", "solver", "me_step")
_SIMULATION += ("tolerance", "event_tolerance", "fmu_tolerance", "timeout", "sequence")
_SIMULATION += ("algebraic_loops", "loop_tolerance", "loop_iterations", "threads")
#: Native block kinds a system file can name.
BLOCK_KINDS = ("dmeda-controller",)


def _table(data: Mapping[str, Any], key: str, name: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise FMUInputError(f"{name}: [{key}] must be a table")
    return dict(value)


def load_path(base: Path, value: Any, what: str) -> Path:
    """Resolve a path of a system file relative to the file's folder.

    Parameters
    ----------
    base : Path
        Folder of the system file.
    value : object
        The path as written.
    what : str
        For messages.

    Returns
    -------
    Path
        *value* as a path, joined to *base* unless it is absolute.
    """
    if not isinstance(value, str) or not value.strip():
        raise FMUInputError(f"{what}: expected a path string, got {value!r}")
    p = Path(value).expanduser()
    return p if p.is_absolute() else base / p


def _fmus(data: Mapping[str, Any], base: Path, name: str) -> dict[str, dict[str, Any]]:
    out = {}
    for inst, value in _table(data, "fmus", name).items():
        if isinstance(value, str):
            value = {"path": value}
        if not isinstance(value, dict):
            raise FMUInputError(f"{name}: [fmus] {inst} must be a path or a table with 'path'")
        try:
            check_unknown(value, ("path", "interface"), f"[fmus] {inst} of {name}")
        except ConfigError as exc:
            raise FMUInputError(str(exc)) from None
        interface = str(value.get("interface", "auto"))
        if interface.upper() not in ("AUTO", "ME", "CS"):
            raise FMUInputError(f"{name}: [fmus] {inst}: interface must be auto, ME or CS, got {interface!r}")
        out[inst] = {
            "path": load_path(base, value.get("path"), f"{name}: [fmus] {inst}"),
            "interface": interface.upper() if interface.upper() != "AUTO" else "auto",
        }
    return out


def _connections(data: Mapping[str, Any], name: str) -> list[tuple[str, str]]:
    items = data.get("connections", [])
    if not isinstance(items, list):
        raise FMUInputError(f"{name}: connections must be an array of tables ([[connections]])")
    out = []
    for i, c in enumerate(items, 1):
        if not isinstance(c, dict) or set(c) != {"from", "to"}:
            raise FMUInputError(f"{name}: connection {i} needs exactly 'from' and 'to', got {c!r}")
        out.append((str(c["from"]), str(c["to"])))
    return out


def read_system_file(path: str | os.PathLike[str]) -> SystemSpec:
    """Parse a TOML system file (or an SSP ``.ssd``/``.ssp``) into a :class:`SystemSpec`.

    Parameters
    ----------
    path : path
        The file.

    Returns
    -------
    SystemSpec
        Components with their paths resolved, connections, values and the experiment.
    """
    path = Path(path)
    if path.suffix.lower() in (".ssd", ".ssp"):
        return read_ssp(path)
    data = read_toml_file(path, "system file", error=FMUInputError, label=path.name)
    name, base = path.name, path.resolve().parent
    try:
        check_unknown(data, _TOP, name)
        check_unknown(_table(data, "simulation", name), _SIMULATION, f"[simulation] of {name}")
    except ConfigError as exc:
        raise FMUInputError(str(exc)) from None
    spec = SystemSpec(source=path)
    spec.fmus = _fmus(data, base, name)
    spec.blocks = {
        k: dict(v) if isinstance(v, dict) else {"kind": v} for k, v in _table(data, "blocks", name).items()
    }
    for k in spec.blocks:
        spec.blocks[k]["_base"] = base
    spec.connections = _connections(data, name)
    spec.parameters = _table(data, "parameters", name)
    spec.start = _table(data, "start", name)
    spec.simulation = _table(data, "simulation", name)
    clash = sorted(set(spec.fmus) & set(spec.blocks))
    if clash:
        raise FMUInputError(f"{name}: instance {clash[0]!r} is both an FMU and a block")
    return spec


def _native_block(inst: str, desc: Mapping[str, Any], config: Any, where: str) -> Block:
    from .export import build_closed_loop

    kind = desc.get("kind")
    if kind not in BLOCK_KINDS:
        raise FMUInputError(
            f"{where}: [blocks] {inst}: kind must be one of {', '.join(BLOCK_KINDS)}, got {kind!r}"
        )
    try:
        check_unknown([k for k in desc if k != "_base"], ("kind", "reference"), f"[blocks] {inst} of {where}")
    except ConfigError as exc:
        raise FMUInputError(str(exc)) from None
    reference = desc.get("reference", "circle")
    if isinstance(reference, str) and reference not in ("line", "circle"):
        reference = str(Path(desc["_base"]) / reference)
    return controller_block(build_closed_loop(reference, config), inst)


_PARAMETER_CAUSALITIES = ("parameter", "calculatedParameter", "structuralParameter")


def _split_bindings(blocks: list[Block], spec: SystemSpec) -> tuple[dict[str, Any], dict[str, Any]]:
    """SSP bindings: parameter values on parameters, start values on inputs/outputs/states.

    A name that is not a variable of an FMU stays a parameter, so that :meth:`System.check`
    names it (with "did you mean").
    """
    parameters, start = dict(spec.parameters), dict(spec.start)
    by_name = {b.name: b for b in blocks}
    for name, value in spec.bindings.items():
        inst, _, var = name.partition(".")
        block = by_name.get(inst)
        port = block.variables.get(var) if isinstance(block, FMUBlock) else None
        if port is None or port.causality in _PARAMETER_CAUSALITIES:
            parameters[name] = value
        else:
            start[name] = value
    return parameters, start


def build_system(spec: SystemSpec, config: Any = None, **overrides: Any) -> System:
    """Open the FMUs, build the native blocks and return the (unchecked) :class:`System`.

    Parameters
    ----------
    spec : SystemSpec
        A parsed description.
    config : Config, optional
        Configuration of native toolbox blocks.
    **overrides
        Master options replacing ``[simulation]`` entries (``order``, ``solver``, ...).

    Returns
    -------
    System
        Close it (or use it as a context manager) to free the FMUs.
    """
    where = spec.source.name
    sim = {k: v for k, v in spec.simulation.items() if k not in ("step", "duration", "start_time")}
    sim.update({k: v for k, v in overrides.items() if v is not None})
    if "sequence" in sim:
        sim["sequence"] = tuple(sim["sequence"])
    try:
        options = SystemOptions(**sim)
    except TypeError as exc:
        raise FMUInputError(f"{where}: [simulation]: {exc}") from None
    blocks: list[Block] = []
    try:
        for inst, desc in spec.fmus.items():
            blocks.append(FMUBlock(inst, desc["path"], interface=desc["interface"]))
        for inst, desc in spec.blocks.items():
            blocks.append(_native_block(inst, desc, config, where))
        parameters, start = _split_bindings(blocks, spec)
        by_name = {b.name: b for b in blocks}
        conversions = check_units(by_name, spec, convert=spec.source.suffix.lower() in (".ssd", ".ssp"))
        try:
            converters, connections = conversion_blocks(
                conversions, spec.connections, set(by_name), spec.transformations, by_name
            )
        except FMUInputError as exc:
            raise FMUInputError(f"{where}: {exc}") from None
        blocks += converters
        system = System(blocks, connections, parameters, start, options)
    except BaseException:
        for b in blocks:
            b.close()
        for c in spec.cleanup:
            c()
        raise
    system.cleanup.extend(spec.cleanup)
    system.spec = spec
    return system


def load_system(
    path: str | os.PathLike[str], config: Any = None, **overrides: Any
) -> tuple[System, dict[str, Any]]:
    """Read a system file and build its :class:`System`.

    Parameters
    ----------
    path : path
        TOML system file, ``.ssd`` or ``.ssp``.
    config : Config, optional
        Configuration of native toolbox blocks.
    **overrides
        Master options (see :func:`build_system`).

    Returns
    -------
    tuple
        ``(system, simulation defaults)`` — the ``[simulation]`` table (step, duration, ...);
        for SSP the ``start_time`` and ``duration`` of ``ssd:DefaultExperiment``.

    See Also
    --------
    dmeda_ctrl.fmu.system.System : What is built.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import dmeda_ctrl as dc
    >>> lines = ["[blocks]", 'ctrl = { kind = "dmeda-controller", reference = "line" }',
    ...          "[simulation]", "step = 0.01", "duration = 1.0"]
    >>> text = "\\n".join(lines)
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = pathlib.Path(folder) / "system.toml"
    ...     _ = path.write_text(text)
    ...     system, defaults = dc.load_system(path)
    >>> list(system.blocks), defaults
    (['ctrl'], {'step': 0.01, 'duration': 1.0})
    """
    spec = read_system_file(path)
    return build_system(spec, config, **overrides), dict(spec.simulation)
