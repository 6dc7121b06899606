"""SSP files (dmeda_ctrl.fmu.ssp): bindings as start values, .ssv sets, .ssm mappings, DefaultExperiment."""

from __future__ import annotations

from pathlib import Path

import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.ssp import read_ssd

_NS = (
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
)
#: The robot's initial state (as the issue's comparison with OMSimulator) and a parameter.
_VALUES = {"mass": 20.0, "y": -2.0, "v": 0.5, "omega": 0.25}


def _parameters(values: dict[str, float]) -> str:
    items = "".join(
        f'<ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/></ssv:Parameter>' for k, v in values.items()
    )
    return f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>{items}</ssv:Parameters></ssv:ParameterSet>'


def _write_ssd(folder: Path, binding: str, experiment: str = "", system_extra: str = "") -> Path:
    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {_NS} version="1.0" name="robot">
  <ssd:System name="root">{system_extra}
    <ssd:Elements>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="robot.fmu">
        <ssd:ParameterBindings>{binding}</ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>{experiment}
</ssd:SystemStructureDescription>"""
    path = folder / "robot.ssd"
    path.write_text(text)
    return path


def _inline(values: dict[str, float]) -> str:
    return f"<ssd:ParameterBinding><ssd:ParameterValues>{_parameters(values)}</ssd:ParameterValues></ssd:ParameterBinding>"


def test_ssv_set_with_an_ssm_mapping(tmp_path):
    """A referenced .ssv renamed (and scaled) by a referenced .ssm; unmapped names stay as they are."""
    (tmp_path / "values.ssv").write_text(
        f'<?xml version="1.0"?>\n{_parameters({"m_kg": 20000.0, "y0": -2.0, "v": 0.5})}'.replace(
            "<ssv:ParameterSet ", f"<ssv:ParameterSet {_NS} "
        )
    )
    (tmp_path / "names.ssm").write_text(
        f'<?xml version="1.0"?>\n<ssm:ParameterMapping {_NS} version="1.0">'
        '<ssm:MappingEntry source="m_kg" target="mass"><ssc:LinearTransformation factor="0.001"/></ssm:MappingEntry>'
        '<ssm:MappingEntry source="y0" target="y"/></ssm:ParameterMapping>'
    )
    binding = '<ssd:ParameterBinding source="values.ssv"><ssd:ParameterMapping source="names.ssm"/></ssd:ParameterBinding>'
    spec = read_ssd(_write_ssd(tmp_path, binding))
    assert spec.bindings == {"plant.mass": 20.0, "plant.y": -2.0, "plant.v": 0.5}
    inline = (
        f"<ssd:ParameterBinding><ssd:ParameterValues>{_parameters({'a': 1.0})}</ssd:ParameterValues>"
        '<ssd:ParameterMapping><ssm:ParameterMapping><ssm:MappingEntry source="a" target="mass">'
        '<ssc:LinearTransformation factor="2" offset="0.5"/></ssm:MappingEntry></ssm:ParameterMapping>'
        "</ssd:ParameterMapping></ssd:ParameterBinding>"
    )
    assert read_ssd(_write_ssd(tmp_path, inline)).bindings == {"plant.mass": 2.5}
    mapped = inline.replace("ssc:LinearTransformation", "ssc:BooleanMappingTransformation")
    with pytest.raises(FMUInputError, match="mapping of a: BooleanMappingTransformation is not supported"):
        read_ssd(_write_ssd(tmp_path, mapped))
    twice = inline.replace('source="a" target="mass"', 'source="a" target="v"').replace(
        _parameters({"a": 1.0}), _parameters({"a": 1.0, "v": 3.0})
    )
    with pytest.raises(FMUInputError, match="component plant: parameter mapping: v receives two values"):
        read_ssd(_write_ssd(tmp_path, twice))
    fan_out = inline.replace(
        "</ssm:ParameterMapping>", '<ssm:MappingEntry source="a" target="v"/></ssm:ParameterMapping>'
    )
    assert read_ssd(_write_ssd(tmp_path, fan_out)).bindings == {"plant.mass": 2.5, "plant.v": 1.0}
    with pytest.raises(FMUInputError, match="factor and offset must be finite numbers, got 'inf'"):
        read_ssd(_write_ssd(tmp_path, inline.replace('factor="2"', 'factor="inf"')))


def test_default_experiment_gives_start_and_duration(tmp_path):
    spec = read_ssd(_write_ssd(tmp_path, "", '<ssd:DefaultExperiment startTime="0.5" stopTime="2.0"/>'))
    assert spec.simulation == {"start_time": 0.5, "duration": 1.5}
    assert read_ssd(_write_ssd(tmp_path, "", '<ssd:DefaultExperiment stopTime="2"/>')).simulation == {
        "duration": 2.0
    }
    assert read_ssd(_write_ssd(tmp_path, "")).simulation == {}
    with pytest.raises(FMUInputError, match=r"stopTime \(1\) must be after startTime \(3\)"):
        read_ssd(_write_ssd(tmp_path, "", '<ssd:DefaultExperiment startTime="3" stopTime="1"/>'))
    with pytest.raises(FMUInputError, match="DefaultExperiment stopTime 'soon' is not a number"):
        read_ssd(_write_ssd(tmp_path, "", '<ssd:DefaultExperiment stopTime="soon"/>'))


def test_bindings_of_the_system_itself_name_element_variables_and_override_the_component(tmp_path):
    """A binding on the system names 'element.variable'; it overrides the component's own binding."""
    own = f"\n    <ssd:ParameterBindings>{_inline({'plant.y': 1.0, 'plant.mass': 30.0})}</ssd:ParameterBindings>"
    spec = read_ssd(_write_ssd(tmp_path, _inline({"y": -2.0, "v": 0.5}), system_extra=own))
    assert spec.bindings == {"plant.y": 1.0, "plant.v": 0.5, "plant.mass": 30.0}
    bad = own.replace("plant.mass", "plnat.mass")
    with pytest.raises(FMUInputError, match="binding 'plnat.mass' of system 'root': no connector or element"):
        read_ssd(_write_ssd(tmp_path, "", system_extra=bad))


#: The robot as a nested system: the plant inside the sub-system "robot" (inside "body", two
#: levels), its states and torques through the connectors of both systems, the controller at
#: the top. The mass reaches the plant through the parameter connector "m" of "robot".
_STATES = ("x", "y", "theta", "v", "omega")
_TORQUES = ("tau_r", "tau_l")


def _connector(name: str, kind: str, unit: str | None = None) -> str:
    real = f'<ssc:Real unit="{unit}"/>' if unit else "<ssc:Real/>"
    return f'<ssd:Connector name="{name}" kind="{kind}">{real}</ssd:Connector>'


def _connection(a: str, ca: str, b: str, cb: str) -> str:
    start = f'startElement="{a}" ' if a else ""
    end = f'endElement="{b}" ' if b else ""
    return f'<ssd:Connection {start}startConnector="{ca}" {end}endConnector="{cb}"/>'


def nested_robot_ssd(folder: Path, units: dict[str, str] | None = None, extra_root: str = "") -> Path:
    """The nested robot system (plant.fmu, ctrl.fmu in *folder*); *units*: connector -> unit of 'robot'."""
    units = units or {}
    ports = _STATES + _TORQUES
    kinds = {n: "output" if n in _STATES else "input" for n in ports}
    sys_connectors = "".join(_connector(n, kinds[n], units.get(n)) for n in ports)
    inner = "".join(
        _connection("plant", n, "", n) if n in _STATES else _connection("", n, "plant", n) for n in ports
    )
    middle = "".join(
        _connection("body", n, "", n) if n in _STATES else _connection("", n, "body", n) for n in ports
    )
    outer = "".join(_connection("robot", n, "ctrl", n) for n in _STATES)
    outer += "".join(_connection("ctrl", n, "robot", n) for n in _TORQUES)
    start = _inline({"body.plant.y": -2.0, "body.plant.v": 0.5})
    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {_NS} version="1.0" name="nested">
  <ssd:System name="top">
    <ssd:ParameterBindings>{_inline({"robot.body.plant.omega": 0.25})}</ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="ctrl" type="application/x-fmu-sharedlibrary" source="ctrl.fmu"/>
      <ssd:System name="robot">
        <ssd:Connectors>{sys_connectors}{_connector("m", "parameter")}</ssd:Connectors>
        <ssd:ParameterBindings>{start}{_inline({"m": 20.0})}</ssd:ParameterBindings>
        <ssd:Elements>
          <ssd:System name="body">
            <ssd:Connectors>{sys_connectors}</ssd:Connectors>
            <ssd:Elements>
              <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="plant.fmu">
                <ssd:ParameterBindings>{_inline({"y": 7.0})}</ssd:ParameterBindings>
              </ssd:Component>
            </ssd:Elements>
            <ssd:Connections>{inner}</ssd:Connections>
          </ssd:System>
        </ssd:Elements>
        <ssd:Connections>{middle}{_connection("", "m", "body", "m")}</ssd:Connections>
      </ssd:System>{extra_root}
    </ssd:Elements>
    <ssd:Connections>{outer}</ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="0.2"/>
</ssd:SystemStructureDescription>"""
    text = text.replace(  # "m" of robot goes on to a parameter connector of body, then to the plant's mass
        f"<ssd:Connectors>{sys_connectors}</ssd:Connectors>",
        f"<ssd:Connectors>{sys_connectors}{_connector('m', 'parameter')}</ssd:Connectors>",
    ).replace(inner, inner + _connection("", "m", "plant", "mass"))
    path = folder / "nested.ssd"
    path.write_text(text)
    return path


#: The flat equivalent of :func:`nested_robot_ssd` (instance names as flattened).
NESTED_FLAT = {
    "connections": [("robot__body__plant." + n, "ctrl." + n) for n in _STATES]
    + [("ctrl." + n, "robot__body__plant." + n) for n in _TORQUES],
    "bindings": {
        "robot__body__plant.y": -2.0,
        "robot__body__plant.v": 0.5,
        "robot__body__plant.mass": 20.0,
        "robot__body__plant.omega": 0.25,
    },
}


def test_nested_systems_flatten_to_component_connections_and_bindings(tmp_path):
    """Connections through two levels of system connectors end at the components; bindings resolved,
    the enclosing system's value over the component's (y = -2, not 7)."""
    from test_fmu_ssp_export import validate_ssd

    path = nested_robot_ssd(tmp_path)
    validate_ssd(path.read_text())  # the test's nested system is valid SSP 1.0
    spec = read_ssd(path)
    assert list(spec.fmus) == ["ctrl", "robot__body__plant"]
    assert spec.qualified == {"robot__body__plant": "robot.body.plant"}
    assert sorted(spec.connections) == sorted(NESTED_FLAT["connections"])
    assert spec.bindings == NESTED_FLAT["bindings"]
    assert spec.simulation == {"start_time": 0.0, "duration": 0.2}


def test_nested_system_errors_name_the_system_and_connector(tmp_path):
    path = nested_robot_ssd(tmp_path)
    text = path.read_text()
    cases = {
        'startElement="robot" startConnector="x"': (
            'startElement="robto" startConnector="x"',
            r"system 'top' has no element 'robto' \(did you mean 'robot'\?\)",
        ),
        'startConnector="x" endElement="ctrl"': (
            'startConnector="xx" endElement="ctrl"',
            "system 'top.robot' has no connector 'xx'",
        ),
    }
    for old, (new, message) in cases.items():
        path.write_text(text.replace(old, new, 1))
        with pytest.raises(FMUInputError, match=message):
            read_ssd(path)
    # the parameter connector unbound: it feeds the plant's mass but nothing drives it
    path.write_text(text.replace(_inline({"m": 20.0}), ""))
    with pytest.raises(
        FMUInputError,
        match="robot__body__plant.mass is connected to the connector 'm' of system 'top.robot', which",
    ):
        read_ssd(path)
    clash = (
        '<ssd:Component name="robot__body__plant" type="application/x-fmu-sharedlibrary" source="ctrl.fmu"/>'
    )
    with pytest.raises(FMUInputError, match="both flatten to the instance name 'robot__body__plant'"):
        read_ssd(nested_robot_ssd(tmp_path, extra_root=clash))
    deep = "".join(f'<ssd:System name="s{i}"><ssd:Elements>' for i in range(70))
    deep += "</ssd:Elements></ssd:System>" * 70
    with pytest.raises(FMUInputError, match="is nested more than 64 systems deep"):
        read_ssd(nested_robot_ssd(tmp_path, extra_root=deep))
