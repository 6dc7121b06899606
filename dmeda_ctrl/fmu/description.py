"""``modelDescription.xml`` for the FMUs dmeda_ctrl writes: FMI 3.0 / 2.0, ME / CS.

Written by hand (not by CasADi's DaeBuilder) so that every file passes
``fmpy.validation.validate_fmu`` without problems: plain identifiers (``der(x)`` for
derivatives), units declared in ``UnitDefinitions`` (derivative units derived from the
state's: ``m`` -> ``m/s``), states as outputs with ``initial="exact"``, and a complete
ModelStructure whose dependencies come from the sparsity of CasADi's Jacobian (states
exposed as outputs depend on nothing, so a plant FMU has no direct feedthrough).
Directional derivatives are provided (computed with CasADi's forward-mode AD).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import uuid
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from .._version import __version__
from .spec import FMUVariable, ModelSpec
from .units import derivative_unit, unit_definitions_xml

__all__ = [
    "model_description_xml",
    "instantiation_token",
    "build_description_xml",
    "MAIN_SOURCE",
    "INTERFACES",
    "interface_name",
]

#: The one translation unit to compile (it includes the generated code) per FMI version.
MAIN_SOURCE = {3: "fmi3.c", 2: "fmi2.c"}
#: Interfaces an FMU can be exported with: Model Exchange, Co-Simulation.
INTERFACES = ("me", "cs")


def interface_name(interface: str) -> str:
    """The FMI element name of *interface* (``"ModelExchange"`` / ``"CoSimulation"``).

    Parameters
    ----------
    interface : {"me", "cs"}

    Returns
    -------
    str
        The element's tag.
    """
    return {"me": "ModelExchange", "cs": "CoSimulation"}[interface]


def instantiation_token(spec: ModelSpec, fmi: int, interface: str, fixed_step: float) -> str:
    """Deterministic GUID-style token from the variables and the model function.

    Parameters
    ----------
    spec : ModelSpec
    fmi : {2, 3}
    interface : {"me", "cs"}
    fixed_step : float
        Internal step of CS FMUs [s].

    Returns
    -------
    str
        ``"{xxxxxxxx-...}"``.
    """
    h = hashlib.sha256()
    h.update(f"{fmi}|{interface}|{fixed_step!r}|{spec.identifier}|".encode())
    for v in spec.variables():
        h.update(f"{v.name}={v.start!r}[{v.unit}];".encode())
    h.update(spec.function.serialize().encode())
    if spec.discrete_step is not None:
        h.update(spec.discrete_step.serialize().encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16])) + "}"


def _fmt(value: float) -> str:
    return repr(float(value))


def _attrs(**kw: object) -> str:
    return " ".join(f"{k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None and v != "")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


@dataclass(frozen=True)
class _Row:
    """One variable of the modelDescription."""

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None
    start: float | None
    description: str
    unit: str
    derivative_of: int | None = None
    minimum: float | None = None
    maximum: float | None = None


def _rows(spec: ModelSpec, interface: str) -> list[_Row]:
    """All variables in value-reference order (derivatives only for Model Exchange)."""
    rows = [_Row("time", 0, "independent", "continuous", None, None, "simulation time", "s")]

    def add(
        group: tuple[FMUVariable, ...], base: int, causality: str, variability: str, initial: str
    ) -> None:
        for i, v in enumerate(group):
            start = None if initial == "calculated" else v.start
            rows.append(
                _Row(
                    v.name, base + i, causality, variability, initial, start, v.description, v.unit,
                    minimum=v.minimum, maximum=v.maximum,
                )
            )  # fmt: skip

    add(spec.states, spec.vr_states, "output", "continuous", "exact")
    if interface == "me":
        for i, v in enumerate(spec.states):
            rows.append(
                _Row(
                    f"der({v.name})",
                    spec.vr_derivatives + i,
                    "local",
                    "continuous",
                    "calculated",
                    None,
                    f"time derivative of {v.name}",
                    derivative_unit(v.unit),
                    spec.vr_states + i,
                )
            )
    add(spec.inputs, spec.vr_inputs, "input", "continuous", "")
    add(spec.parameters, spec.vr_parameters, "parameter", "tunable", "exact")
    add(spec.outputs, spec.vr_outputs, "output", "continuous", "calculated")
    return rows


_Entries = list[tuple[int, list[int] | None]]


def _structure(spec: ModelSpec, interface: str) -> dict[str, _Entries]:
    """ModelStructure entries as ``(vr, dependency vrs or None = all)``."""
    deps = spec.dependencies()
    states: _Entries = [(spec.vr_states + i, []) for i in range(len(spec.states))]

    def known(xs: list[int], us: list[int]) -> list[int]:
        own = [spec.vr_states + i for i in xs] if interface == "me" else []
        return own + [spec.vr_inputs + j for j in us]

    calc: _Entries = [(spec.vr_outputs + i, known(xs, us)) for i, (xs, us) in enumerate(deps["outputs"])]
    ders: _Entries = [
        (spec.vr_derivatives + i, known(xs, us)) for i, (xs, us) in enumerate(deps["derivatives"])
    ]
    initial: _Entries = [(vr, None) for vr, _ in calc]
    if interface == "me":
        initial = sorted(initial + [(vr, None) for vr, _ in ders], key=lambda e: e[0])
    return {"outputs": states + calc, "derivatives": ders if interface == "me" else [], "initial": initial}


def _experiment(spec: ModelSpec, fixed_step: float) -> str:
    return (
        "  <DefaultExperiment "
        + _attrs(
            startTime=_fmt(spec.start_time),
            stopTime=_fmt(spec.stop_time),
            tolerance="1e-06",
            stepSize=_fmt(fixed_step),
        )
        + "/>"
    )


def _fmi3_variable(row: _Row) -> str:
    return (
        "    <Float64 "
        + _attrs(
            name=row.name,
            valueReference=row.vr,
            description=row.description,
            causality=row.causality,
            variability=row.variability,
            initial=row.initial if row.initial not in (None, "calculated") else None,
            unit=row.unit,
            min=_fmt(row.minimum) if row.minimum is not None else None,
            max=_fmt(row.maximum) if row.maximum is not None else None,
            start=_fmt(row.start) if row.start is not None else None,
            derivative=row.derivative_of,
        )
        + "/>"
    )


def _deps(values: list[int] | None) -> str:
    return "" if values is None else f' dependencies="{" ".join(str(v) for v in values)}"'


def _fmi3(spec: ModelSpec, interface: str, token: str, fixed_step: float) -> str:
    common = dict(
        modelIdentifier=spec.identifier,
        canGetAndSetFMUState="true",
        canSerializeFMUState="true",
        providesDirectionalDerivatives="true",
    )
    if interface == "me":
        element = _attrs(**common, needsCompletedIntegratorStep="false")
    else:
        element = _attrs(**common, canHandleVariableCommunicationStepSize="true")
    rows = _rows(spec, interface)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription "
        + _attrs(
            fmiVersion="3.0",
            modelName=spec.identifier,
            description=spec.description,
            instantiationToken=token,
            generationTool=f"dmeda_ctrl {__version__}",
            generationDateAndTime=_now(),
            variableNamingConvention="structured",
        )
        + ">",
        f"  <{interface_name(interface)} {element}/>",
        *unit_definitions_xml(r.unit for r in rows),
        _experiment(spec, fixed_step),
        "  <ModelVariables>",
        *[_fmi3_variable(r) for r in rows],
        "  </ModelVariables>",
        "  <ModelStructure>",
    ]
    st = _structure(spec, interface)
    lines += [f'    <Output valueReference="{vr}"{_deps(d)}/>' for vr, d in st["outputs"]]
    lines += [
        f'    <ContinuousStateDerivative valueReference="{vr}"{_deps(d)}/>' for vr, d in st["derivatives"]
    ]
    lines += [f'    <InitialUnknown valueReference="{vr}"{_deps(d)}/>' for vr, d in st["initial"]]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _fmi2_variable(row: _Row, index: dict[int, int]) -> str:
    real = _attrs(
        unit=row.unit,
        min=_fmt(row.minimum) if row.minimum is not None else None,
        max=_fmt(row.maximum) if row.maximum is not None else None,
        start=_fmt(row.start) if row.start is not None else None,
        derivative=index[row.derivative_of] if row.derivative_of is not None else None,
    )
    return (
        f"    <!-- index {index[row.vr]} -->\n    <ScalarVariable "
        + _attrs(
            name=row.name,
            valueReference=row.vr,
            description=row.description,
            causality=row.causality,
            variability=row.variability,
            initial=row.initial,
        )
        + f"><Real{' ' + real if real else ''}/></ScalarVariable>"
    )


def _fmi2(spec: ModelSpec, interface: str, token: str, fixed_step: float) -> str:
    caps = dict(
        modelIdentifier=spec.identifier,
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
        providesDirectionalDerivative="true",
    )
    if interface == "me":
        element = _attrs(**caps, completedIntegratorStepNotNeeded="true")
    else:
        element = _attrs(**caps, canHandleVariableCommunicationStepSize="true")
    rows = _rows(spec, interface)
    index = {r.vr: k for k, r in enumerate(rows, start=1)}
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription "
        + _attrs(
            fmiVersion="2.0",
            modelName=spec.identifier,
            description=spec.description,
            guid=token,
            generationTool=f"dmeda_ctrl {__version__}",
            generationDateAndTime=_now(),
            variableNamingConvention="structured",
            numberOfEventIndicators="0",
        )
        + ">",
        f"  <{interface_name(interface)} {element}>",
        "    <SourceFiles>",
        f'      <File name="{MAIN_SOURCE[2]}"/>',
        "    </SourceFiles>",
        f"  </{interface_name(interface)}>",
        *unit_definitions_xml(r.unit for r in rows),
        _experiment(spec, fixed_step),
        "  <ModelVariables>",
        *[_fmi2_variable(r, index) for r in rows],
        "  </ModelVariables>",
        "  <ModelStructure>",
    ]
    st = _structure(spec, interface)

    def unknowns(tag: str, entries: list[tuple[int, list[int] | None]]) -> list[str]:
        if not entries:
            return []
        body = [
            f'      <Unknown index="{index[vr]}"{_deps(None if d is None else [index[k] for k in d])}/>'
            for vr, d in entries
        ]
        return [f"    <{tag}>", *body, f"    </{tag}>"]

    lines += unknowns("Outputs", st["outputs"])
    lines += unknowns("Derivatives", st["derivatives"])
    lines += unknowns("InitialUnknowns", st["initial"])
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def model_description_xml(spec: ModelSpec, fmi: int, interface: str, token: str, fixed_step: float) -> str:
    """The ``modelDescription.xml`` text of *spec*.

    Parameters
    ----------
    spec : ModelSpec
    fmi : {3, 2}
        FMI version.
    interface : {"me", "cs"}
        Model Exchange or Co-Simulation.
    token : str
        Instantiation token / GUID (:func:`instantiation_token`).
    fixed_step : float
        Internal RK4 step of CS FMUs, also the default experiment's step size [s].

    Returns
    -------
    str
        The XML document as text (UTF-8 when written).
    """
    if interface not in INTERFACES:
        raise ValueError(f"interface must be 'me' or 'cs', got {interface!r}")
    if fmi == 3:
        return _fmi3(spec, interface, token, fixed_step)
    if fmi == 2:
        return _fmi2(spec, interface, token, fixed_step)
    raise ValueError(f"fmi must be 2 or 3, got {fmi!r}")


def build_description_xml(spec: ModelSpec) -> str:
    """``sources/buildDescription.xml`` of an FMI 3.0 FMU (lets importers rebuild the binary).

    Parameters
    ----------
    spec : ModelSpec

    Returns
    -------
    str
        The XML document as text.
    """
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiBuildDescription fmiVersion="3.0">',
            f'  <BuildConfiguration modelIdentifier="{spec.identifier}">',
            '    <SourceFileSet language="C99">',
            f'      <SourceFile name="{MAIN_SOURCE[3]}"/>',
            "    </SourceFileSet>",
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )
