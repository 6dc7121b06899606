"""The parsed form of a system file: :class:`SystemSpec` (from TOML or SSP, before any FMU is opened).

:func:`dmeda_ctrl.fmu.systemfile.read_system_file` and :func:`dmeda_ctrl.fmu.ssp.read_ssp`
write it; :func:`dmeda_ctrl.fmu.systemfile.build_system` turns it into a
:class:`~dmeda_ctrl.fmu.system.System`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .ssp_nested import SspConnector, SspSystem

__all__ = ["SystemSpec", "SspSystem", "SspConnector"]


@dataclass
class SystemSpec:
    """A parsed system description (TOML or SSP).

    Attributes
    ----------
    source : Path
        The file it came from.
    fmus : dict
        Instance -> ``{"path": Path, "interface": str}``.
    blocks : dict
        Instance -> native block description (``kind`` and its options).
    connections : list of (str, str)
    parameters, start, simulation : dict
        ``[parameters]``, ``[start]`` and ``[simulation]`` (SSP: ``start_time`` and
        ``duration`` from ``ssd:DefaultExperiment``).
    bindings : dict
        SSP ``ParameterBindings``: ``"instance.name" -> value``, a parameter value or a
        start value depending on the variable's causality (decided when the FMUs are open).
    qualified : dict
        SSP: instance -> its name in the system hierarchy (``robot__plant`` ->
        ``robot.plant``) for the components of nested systems.
    units : dict
        SSP: ``"instance.connector" -> unit`` declared by the component's connectors.
    unit_definitions : dict
        SSP ``ssd:Units``: unit name -> :class:`~dmeda_ctrl.fmu.units.BaseUnit`.
    connection_units : dict
        SSP: connection -> ``[(what, unit), ...]`` of the system connectors it passes.
    transformations : dict
        SSP: connection -> ``(factor, offset)`` of its ``ssc:LinearTransformation`` (composed).
    structure : SspSystem or None
        SSP: the top ``ssd:System`` with its nested systems as written (the nested export).
    cleanup : list of callables
        Run when the system is closed (temporary extraction of an ``.ssp``).
    """

    source: Path
    fmus: dict[str, dict[str, Any]] = field(default_factory=dict)
    blocks: dict[str, dict[str, Any]] = field(default_factory=dict)
    connections: list[tuple[str, str]] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    start: dict[str, Any] = field(default_factory=dict)
    simulation: dict[str, Any] = field(default_factory=dict)
    bindings: dict[str, Any] = field(default_factory=dict)
    qualified: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    unit_definitions: dict[str, Any] = field(default_factory=dict)
    connection_units: dict[tuple[str, str], list[tuple[str, str]]] = field(default_factory=dict)
    transformations: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)
    structure: SspSystem | None = None
    cleanup: list[Callable[[], None]] = field(default_factory=list)
