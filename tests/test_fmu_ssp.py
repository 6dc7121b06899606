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


def test_bindings_of_the_system_itself_are_refused(tmp_path):
    own = f"\n    <ssd:ParameterBindings>{_inline({'plant.y': 1.0})}</ssd:ParameterBindings>"
    with pytest.raises(
        FMUInputError, match="ParameterBindings of the system 'root' itself are not supported"
    ):
        read_ssd(_write_ssd(tmp_path, "", system_extra=own))
