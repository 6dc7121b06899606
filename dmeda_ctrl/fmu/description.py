"""``modelDescription.xml`` for the FMUs dmeda_ctrl writes (FMI 3.0 ME and FMI 2.0 CS).

Written by hand (not by CasADi's DaeBuilder) so that the file passes
``fmpy.validation.validate_fmu`` without problems: no units, plain structured names
(``der(x)`` for derivatives), states as outputs with ``initial="exact"``, and a complete
ModelStructure.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import uuid
from xml.sax.saxutils import quoteattr

from .._version import __version__
from .spec import ModelSpec

__all__ = ["model_description_xml", "instantiation_token", "build_description_xml", "MAIN_SOURCE"]

#: The one translation unit to compile (it includes the generated code) per FMI version.
MAIN_SOURCE = {3: "fmi3_me.c", 2: "fmi2_cs.c"}


def instantiation_token(spec: ModelSpec, fmi: int, fixed_step: float) -> str:
    """Deterministic GUID-style token from the variables and the model function."""
    h = hashlib.sha256()
    h.update(f"{fmi}|{fixed_step!r}|{spec.identifier}|".encode())
    for v in spec.variables():
        h.update(f"{v.name}={v.start!r};".encode())
    h.update(spec.function.serialize().encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16])) + "}"


def _fmt(value: float) -> str:
    return repr(float(value))


def _attrs(**kw) -> str:
    return " ".join(f"{k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None and v != "")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _groups(spec: ModelSpec):
    """(variable, vr, causality, variability, initial, has_start) for the declared variables."""
    rows = []
    for i, v in enumerate(spec.states):
        rows.append((v, spec.vr_states + i, "output", "continuous", "exact", True))
    for i, v in enumerate(spec.inputs):
        rows.append((v, spec.vr_inputs + i, "input", "continuous", None, True))
    for i, v in enumerate(spec.parameters):
        rows.append((v, spec.vr_parameters + i, "parameter", "tunable", "exact", True))
    for i, v in enumerate(spec.outputs):
        rows.append((v, spec.vr_outputs + i, "output", "continuous", "calculated", False))
    return rows


def _fmi3(spec: ModelSpec, token: str, fixed_step: float) -> str:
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
        "  <ModelExchange "
        + _attrs(
            modelIdentifier=spec.identifier,
            needsCompletedIntegratorStep="false",
            canGetAndSetFMUState="true",
            canSerializeFMUState="true",
        )
        + "/>",
        "  <DefaultExperiment "
        + _attrs(
            startTime=_fmt(spec.start_time),
            stopTime=_fmt(spec.stop_time),
            tolerance="1e-06",
            stepSize=_fmt(fixed_step),
        )
        + "/>",
        "  <ModelVariables>",
        "    <Float64 "
        + _attrs(
            name="time",
            valueReference=0,
            causality="independent",
            variability="continuous",
            description="simulation time [s]",
        )
        + "/>",
    ]
    rows = _groups(spec)
    for v, vr, causality, variability, initial, has_start in rows:
        lines.append(
            "    <Float64 "
            + _attrs(
                name=v.name,
                valueReference=vr,
                description=v.description,
                causality=causality,
                variability=variability,
                initial=initial if initial != "calculated" else None,
                start=_fmt(v.start) if has_start else None,
            )
            + "/>"
        )
    for i, v in enumerate(spec.states):
        lines.append(
            "    <Float64 "
            + _attrs(
                name=f"der({v.name})",
                valueReference=spec.vr_derivatives + i,
                description=f"derivative of {v.name}",
                causality="local",
                variability="continuous",
                derivative=spec.vr_states + i,
            )
            + "/>"
        )
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    outputs = [vr for _v, vr, c, *_ in rows if c == "output"]
    lines += [f'    <Output valueReference="{vr}"/>' for vr in outputs]
    ders = [spec.vr_derivatives + i for i in range(len(spec.states))]
    lines += [f'    <ContinuousStateDerivative valueReference="{vr}"/>' for vr in ders]
    calculated = [spec.vr_outputs + i for i in range(len(spec.outputs))]
    lines += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in sorted(calculated + ders)]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _fmi2(spec: ModelSpec, token: str, fixed_step: float) -> str:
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
        "  <CoSimulation "
        + _attrs(
            modelIdentifier=spec.identifier,
            canHandleVariableCommunicationStepSize="true",
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="true",
        )
        + ">",
        "    <SourceFiles>",
        f'      <File name="{MAIN_SOURCE[2]}"/>',
        "    </SourceFiles>",
        "  </CoSimulation>",
        "  <DefaultExperiment "
        + _attrs(
            startTime=_fmt(spec.start_time),
            stopTime=_fmt(spec.stop_time),
            tolerance="1e-06",
            stepSize=_fmt(fixed_step),
        )
        + "/>",
        "  <ModelVariables>",
    ]
    rows = _groups(spec)
    index = {}
    for k, (v, vr, causality, variability, initial, has_start) in enumerate(rows, start=1):
        index[vr] = k
        real = f'<Real start="{_fmt(v.start)}"/>' if has_start else "<Real/>"
        lines.append(f"    <!-- index {k} -->")
        lines.append(
            "    <ScalarVariable "
            + _attrs(
                name=v.name,
                valueReference=vr,
                description=v.description,
                causality=causality,
                variability=variability,
                initial=initial,
            )
            + f">{real}</ScalarVariable>"
        )
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{index[vr]}"/>' for _v, vr, c, *_ in rows if c == "output"]
    lines.append("    </Outputs>")
    calculated = [index[spec.vr_outputs + i] for i in range(len(spec.outputs))]
    if calculated:
        lines.append("    <InitialUnknowns>")
        lines += [f'      <Unknown index="{k}"/>' for k in calculated]
        lines.append("    </InitialUnknowns>")
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def model_description_xml(spec: ModelSpec, fmi: int, token: str, fixed_step: float) -> str:
    """The ``modelDescription.xml`` text of *spec* for FMI version *fmi* (3: ME, 2: CS)."""
    if fmi == 3:
        return _fmi3(spec, token, fixed_step)
    if fmi == 2:
        return _fmi2(spec, token, fixed_step)
    raise ValueError(f"fmi must be 2 or 3, got {fmi!r}")


def build_description_xml(spec: ModelSpec) -> str:
    """``sources/buildDescription.xml`` of an FMI 3.0 FMU (lets importers rebuild the binary)."""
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
