"""Nested SSP export (dmeda_ctrl/fmu/ssp_nested.py with fmu/ssp_export.py): a system read from
nested ``ssd:System``s written nested again - structure, values, trajectory bitwise - or flat."""

from __future__ import annotations

import zipfile
from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from test_fmu_ssp import nested_robot_ssd
from test_fmu_ssp_export import validate_ssd

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.ssp import read_ssp
from dmeda_ctrl.fmu.ssp_nested import components, connector_values, extra_connectors
from dmeda_ctrl.fmu.systemfile import load_system

_STEP, _DURATION = 1e-3, 0.2


def _robot(folder: Path) -> Path:
    """The robot's plant two systems deep (robot.body.plant), the controller on top."""
    (folder / "plant.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    (folder / "ctrl.fmu").write_bytes(cache.controller_fmu("circle", 2, "cs").read_bytes())
    return nested_robot_ssd(folder)


def _export(path: Path, out: Path, **kw):
    """Run *path* (0.2 s at 1 ms), export it to *out*; the result and the SSD text."""
    system, _ = load_system(path)
    with system:
        result = system.run(_DURATION, _STEP)
        system.to_ssp(out, _DURATION, _STEP, **kw)
    with zipfile.ZipFile(out) as zf:
        return result, zf.read("SystemStructure.ssd").decode()


def _rerun(path: Path):
    system, defaults = load_system(path)
    with system:
        return defaults, system.run(defaults["duration"], defaults["step"])


def _assert_same(got, ref) -> None:
    assert set(got.outputs) == set(ref.outputs)
    for name, col in ref.outputs.items():
        assert np.array_equal(got.outputs[name], col), name


def test_a_nested_system_exports_nested_and_reimports_to_the_same_structure_bitwise(tmp_path):
    """The systems, their connectors, the value bound to robot's parameter connector m (on m
    again, not on the plant) and the connections across three levels survive; the archive is
    valid SSP 1.0 and runs bitwise as the SSD did (start values on states, the mass via m)."""
    ssd = _robot(tmp_path)
    ref, text = _export(ssd, tmp_path / "nested.ssp")
    validate_ssd(text)
    assert text.count("<ssd:System ") == 3 and '<ssd:System name="robot">' in text
    assert 'name="robot__body__plant"' not in text  # the components keep their own names
    assert text.count('<ssv:Parameter name="m">') == 1 and 'name="mass"><ssv' not in text
    assert '<ssd:Connector name="mass" kind="parameter">' in text  # the plant's end of m -> mass
    read, again = read_ssp(ssd), read_ssp(tmp_path / "nested.ssp")
    try:
        assert again.structure == read.structure
        assert again.qualified == read.qualified and sorted(again.connections) == sorted(read.connections)
        assert again.bindings == read.bindings
    finally:
        for c in read.cleanup + again.cleanup:
            c()
    defaults, got = _rerun(tmp_path / "nested.ssp")
    assert defaults["duration"] == _DURATION and defaults["step"] == _STEP
    assert (
        got.outputs["robot__body__plant.y"][0] == -2.0 and abs(got.outputs["robot__body__plant.x"][-1]) > 0.05
    )
    _assert_same(got, ref)


def test_the_flat_export_of_a_nested_system_runs_the_same(tmp_path):
    """nested=False: one ssd:System, the instances named as flattened, every value on its
    component (the mass on the plant); bitwise the nested run again."""
    ssd = _robot(tmp_path)
    ref, text = _export(ssd, tmp_path / "flat.ssp", nested=False)
    validate_ssd(text)
    assert text.count("<ssd:System ") == 1 and 'name="robot__body__plant"' in text
    assert '<ssv:Parameter name="mass"><ssv:Real value="20.0"/>' in text
    _, got = _rerun(tmp_path / "flat.ssp")
    _assert_same(got, ref)


def test_libcosim_reads_no_nested_system_but_runs_the_flat_export(tmp_path):
    """libcosim (1) takes every element of the top ssd:System for an FMU component: the nested
    archive fails to load there, which is why it needs nested=False; the flat one runs, its
    binding of the mass read (20 kg), the plant moved by the controller's torques."""
    pytest.importorskip("libcosimpy", reason="libcosimpy (the test extra) is not installed")
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.FATAL)
    ssd = _robot(tmp_path)
    _export(ssd, tmp_path / "nested.ssp")
    _export(ssd, tmp_path / "flat.ssp", nested=False)
    with pytest.raises(Exception, match="Unable to create execution"):
        CosimExecution.from_ssp_file(ssp_path=str(tmp_path / "nested.ssp"))
    execution = CosimExecution.from_ssp_file(ssp_path=str(tmp_path / "flat.ssp"))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    index = execution.slave_index_from_instance_name("robot__body__plant")
    vr = {
        v.name: v.valueReference for v in read_model_description(str(tmp_path / "plant.fmu")).modelVariables
    }
    for _ in range(50):
        assert execution.step(step_count=1)
    x, mass = observer.last_real_values(slave_index=index, variable_references=[vr["x"], vr["mass"]])
    assert mass == 20.0 and abs(x) > 1e-4


def _feedthrough(folder: Path, system_unit_only: bool = False) -> Path:
    """FMI 3 Feedthrough a inside the system 'src' (its Float32 output through src's connector
    'y', in m) -> b at the top (Float32 input, in mm); a's input bound to 1.2345678."""
    (folder / "ft.fmu").write_bytes(cache.reference_fmu("Feedthrough", 3).read_bytes())
    ns = (
        'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
    )
    out_unit = "" if system_unit_only else ' unit="m"'
    binding = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        '<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>'
        '<ssv:Parameter name="Float32_continuous_input"><ssv:Real value="1.2345678"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {ns} version="1.0" name="f32">
  <ssd:System name="top">
    <ssd:Elements>
      <ssd:System name="src">
        <ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real unit="m"/></ssd:Connector></ssd:Connectors>
        <ssd:Elements>
          <ssd:Component name="a" source="ft.fmu">
            <ssd:Connectors><ssd:Connector name="Float32_continuous_output" kind="output"><ssc:Real{out_unit}/></ssd:Connector></ssd:Connectors>
            {binding}
          </ssd:Component>
        </ssd:Elements>
        <ssd:Connections>
          <ssd:Connection startElement="a" startConnector="Float32_continuous_output" endConnector="y"/>
        </ssd:Connections>
      </ssd:System>
      <ssd:Component name="b" source="ft.fmu">
        <ssd:Connectors><ssd:Connector name="Float32_continuous_input" kind="input"><ssc:Real unit="mm"/></ssd:Connector></ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="src" startConnector="y" endElement="b" endConnector="Float32_continuous_input"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>
</ssd:SystemStructureDescription>"""
    path = folder / "f32.ssd"
    path.write_text(text)
    return path


@pytest.mark.parametrize("system_unit_only", [False, True])
def test_a_float32_unit_conversion_survives_both_exports(tmp_path, system_unit_only):
    """Float32 m -> mm through a system connector: the SSD's units (the FMU declares none) are
    written with the connectors, nested and flat, so the conversion comes back; with the unit
    on the system connector only, the flat export writes the conversion as the connection's
    ssc:LinearTransformation. Bitwise the first run each time (b's Float32 input: 1000·a
    rounded to Float32)."""
    ssd = _feedthrough(tmp_path, system_unit_only)
    for nested, out in ((None, tmp_path / "nested.ssp"), (False, tmp_path / "flat.ssp")):
        ref, text = _export(ssd, out, nested=nested)
        validate_ssd(text)
        assert '<ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/>' in text
        linear = "<ssc:LinearTransformation" in text
        assert linear == (nested is False and system_unit_only), text
        a = ref.outputs["src__a.Float32_continuous_output"]
        b = ref.outputs["b.Float32_continuous_output"]
        assert np.array_equal(b, np.float32(1000.0 * a.astype(np.float64))) and float(b[0]) != 1000.0 * float(
            a[0]
        )
        system, _ = load_system(out)
        with system:
            got = system.run(_DURATION, _STEP)
            assert [n for n in system.blocks if n.startswith("unit_")] == ["unit_1"]
        _assert_same(got, ref)


def test_a_transformed_bound_connector_keeps_its_value_and_a_changed_system_is_refused(tmp_path):
    """robot's m passes an ssc:LinearTransformation (factor 2) to body: the export binds m = 20
    again and writes the transformation (mass 40 on re-import). A mass changed since the import
    cannot be bound through it; an untransformed connector takes the new value. Connections
    added or removed since the import refuse the nested export (flat still works)."""
    ssd = _robot(tmp_path)
    plain = '<ssd:Connection startConnector="m" endElement="body" endConnector="m"/>'
    scaled = plain[:-2] + '><ssc:LinearTransformation factor="2"/></ssd:Connection>'
    text = ssd.read_text()
    assert plain in text
    ssd.write_text(text.replace(plain, scaled))
    system, _ = load_system(ssd)
    with system:
        assert system.parameters["robot__body__plant.mass"] == 40.0
        system.to_ssp(tmp_path / "scaled.ssp")
        system.parameters["robot__body__plant.mass"] = 25.0
        with pytest.raises(
            FMUInputError,
            match=r"connector 'm' of system 'top.robot' is bound and sets robot__body__plant.mass, whose "
            r"values \(25.0\) one value on that connector cannot give; write the system flat",
        ):
            system.to_ssp(tmp_path / "changed.ssp")
        assert not (tmp_path / "changed.ssp").exists()  # nothing half-written
        system.to_ssp(tmp_path / "changed.ssp", nested=False)  # the mass on the plant
    flat, _ = load_system(tmp_path / "changed.ssp")
    with flat:
        assert flat.parameters["robot__body__plant.mass"] == 25.0
    again, _ = load_system(tmp_path / "scaled.ssp")
    with again:
        assert again.parameters["robot__body__plant.mass"] == 40.0
    ssd.write_text(text)
    system, _ = load_system(ssd)
    with system:
        system.parameters["robot__body__plant.mass"] = 25.0  # untransformed: m = 25
        system.to_ssp(tmp_path / "m25.ssp")
        dropped = system.connections.pop()
        with pytest.raises(
            FMUInputError,
            match=rf"differs from the nested systems of nested.ssd \(the connection {dropped} is gone\); "
            r"write it flat \(nested=False",
        ):
            system.to_ssp(tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()
    again, _ = load_system(tmp_path / "m25.ssp")
    with again:
        assert again.parameters["robot__body__plant.mass"] == 25.0


def test_nested_true_needs_nested_systems_and_the_structure_helpers(tmp_path):
    """A system without nested systems (TOML) refuses nested=True; the helpers' view of the
    robot's structure and of the value its connector m is bound to."""
    (tmp_path / "vdp.fmu").write_bytes(cache.reference_fmu("VanDerPol", 2).read_bytes())
    (tmp_path / "vdp.toml").write_text('[fmus]\nvdp = "vdp.fmu"\n')
    system, _ = load_system(tmp_path / "vdp.toml")
    with system, pytest.raises(FMUInputError, match="nested=True, but the system was not read from an SSD"):
        system.to_ssp(tmp_path / "vdp.ssp", nested=True)
    spec = read_ssp(_robot(tmp_path))
    assert [(p, n, i) for p, n, i in components(spec.structure)] == [
        ((), "ctrl", "ctrl"),
        (("robot", "body"), "plant", "robot__body__plant"),
    ]
    assert extra_connectors(spec.structure)["robot__body__plant"] >= {"mass", "x", "tau_r"}
    assert connector_values(spec.structure, spec.bindings) == {("robot",): {"m": 20.0}}
    changed = {**spec.bindings, "robot__body__plant.mass": 20}  # an int now: bound as it is
    assert connector_values(spec.structure, changed) == {("robot",): {"m": 20}}
    del changed["robot__body__plant.mass"]  # a value the connector set, gone: no binding gives that
    with pytest.raises(FMUInputError, match=r"connector 'm' of system 'top.robot' is bound .* \(None\)"):
        connector_values(spec.structure, changed)


def test_a_linear_transformation_on_a_connection_survives_both_exports(tmp_path):
    """robot.x -> ctrl.x with an ssc:LinearTransformation (offset 0.5 m): written on that
    connection nested (where it was) and on the component connection flat; bitwise both."""
    ssd = _robot(tmp_path)
    plain = '<ssd:Connection startElement="robot" startConnector="x" endElement="ctrl" endConnector="x"/>'
    text = ssd.read_text()
    assert plain in text
    ssd.write_text(
        text.replace(plain, plain[:-2] + '><ssc:LinearTransformation offset="0.5"/></ssd:Connection>')
    )
    for nested, flat_name in ((None, False), (False, True)):
        out = tmp_path / f"{'flat' if flat_name else 'nested'}.ssp"
        ref, text = _export(ssd, out, nested=nested)
        validate_ssd(text)
        start = 'startElement="robot__body__plant"' if flat_name else 'startElement="robot"'
        assert text.count("<ssc:LinearTransformation") == 1
        assert f'<ssd:Connection {start} startConnector="x" endElement="ctrl" endConnector="x">' in text
        assert np.array_equal(ref.outputs["unit_1.y"], ref.outputs["robot__body__plant.x"] + 0.5)
        _, got = _rerun(out)
        _assert_same(got, ref)
