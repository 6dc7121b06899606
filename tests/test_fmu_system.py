"""Systems of FMUs and native blocks: checks before the first step, master algorithms, files."""

from __future__ import annotations

import zipfile
from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from conftest import PLANT_MEAS as _MEAS
from conftest import plant_ctrl_system as _plant_ctrl

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.master import controller_block
from dmeda_ctrl.fmu.native import SignalBlock
from dmeda_ctrl.fmu.system import System, SystemOptions


@pytest.mark.parametrize("order", ["jacobi", "gauss-seidel"])
def test_plant_fmu_with_native_controller_vs_native_loop(order):
    """Zero-order hold at h: O(h) to the continuous loop (CVODES 1e-11); halving h halves it."""
    from dmeda_ctrl.models.simulation import simulate

    loop = cache.closed_loop("line")
    exact = simulate(loop, 2.0, 1e-3, method="cvodes", rtol=1e-11, atol=1e-12)
    diffs = {}
    for h in (2e-3, 1e-3):
        _, system = _plant_ctrl(2, order=order)
        with system:
            res = system.run(2.0, h, start_time=float(loop.t0))
        ours = np.column_stack([res.outputs[f"plant.{n}"] for n in _MEAS])
        stride = int(round(h / 1e-3))
        diffs[h] = float(np.max(np.abs(ours - exact.states[::stride][: ours.shape[0], :5])))
    assert diffs[1e-3] < 5e-3
    assert 1.6 < diffs[2e-3] / diffs[1e-3] < 2.5
    assert res.meta["order"] == order


def test_gauss_seidel_sequence_matters_and_is_checked():
    _, a = _plant_ctrl(2, order="gauss-seidel")
    _, b = _plant_ctrl(2, order="gauss-seidel")
    b.options = SystemOptions(order="gauss-seidel", sequence=("ctrl", "plant"))
    with a, b:
        ra, rb = a.run(0.5, 1e-3), b.run(0.5, 1e-3)
    d = np.max(np.abs(ra.outputs["plant.x"] - rb.outputs["plant.x"]))
    assert 0 < d < 1e-3  # a different (consistent) sampled-data scheme
    _, c = _plant_ctrl(2, order="gauss-seidel")
    c.options = SystemOptions(order="gauss-seidel", sequence=("ctrl", "ctrl"))
    with c, pytest.raises(FMUInputError, match="Gauss-Seidel sequence must name each instance once"):
        c.run(0.1, 1e-3)


def _ft(name="a", iface="CS", version=3):
    return FMUBlock(name, cache.reference_fmu("Feedthrough", version), interface=iface)


def test_algebraic_loop_is_rejected_with_the_cycle():
    a, b = _ft("a"), _ft("b")
    conns = [
        ("a.Float64_continuous_output", "b.Float64_continuous_input"),
        ("b.Float64_continuous_output", "a.Float64_continuous_input"),
    ]
    refuse = SystemOptions(algebraic_loops="refuse")
    with System([a, b], conns, options=refuse) as s, pytest.raises(FMUInputError) as err:
        s.run(1.0, 0.1)
    msg = str(err.value)
    assert msg.startswith("algebraic loop: ")
    assert "a.Float64_continuous_output -> b.Float64_continuous_input -> b.Float64_continuous_output" in msg
    assert "-> a.Float64_continuous_input -> a.Float64_continuous_output" in msg
    # a loop through different variables without feedthrough between them is fine
    conns2 = [
        ("a.Float64_continuous_output", "b.Float64_continuous_input"),
        ("b.Int32_output", "a.Int32_input"),
    ]
    with System([_ft("a"), _ft("b")], conns2) as s2:
        assert s2.run(0.2, 0.1).complete


@pytest.mark.parametrize(
    "conn, message",
    [
        (
            ("a.Float64_continuous_input", "b.Float64_continuous_input"),
            "source a.Float64_continuous_input is not an output",
        ),
        (
            ("a.Float64_continuous_output", "b.Float64_continuous_output"),
            "target b.Float64_continuous_output is not an input",
        ),
        (
            ("a.Int32_output", "b.Float64_continuous_input"),
            r"type mismatch \(a.Int32_output is Int32, b.Float64_continuous_input is Float64\)",
        ),
        (
            ("a.Float64_continuous_output", "b.Float64_tunable_parameter"),
            "is a parameter, which cannot be driven after initialisation",
        ),
        (
            ("a.Float64_continuos_output", "b.Float64_continuous_input"),
            "a has no variable 'Float64_continuos_output' .did you mean 'Float64_continuous_output'",
        ),
        (("c.Float64_continuous_output", "b.Float64_continuous_input"), "unknown instance 'c'"),
        (("a.Float64_continuous_output", "bFloat64"), "expected 'instance.variable'"),
    ],
)
def test_connection_errors_name_the_connection(conn, message):
    with System([_ft("a"), _ft("b")], [conn]) as s, pytest.raises(FMUInputError, match=message) as err:
        s.check()
    assert f"connection {conn[0]} -> {conn[1]}" in str(err.value) and "\n" not in str(err.value)


def test_shape_double_driving_and_value_errors():
    ss = FMUBlock("ss", cache.reference_fmu("StateSpace", 3))
    with (
        System([ss, _ft("b")], [("ss.y", "b.Float64_continuous_input")]) as s,
        pytest.raises(FMUInputError, match=r"shape mismatch \(ss.y \[3\], b.Float64_continuous_input \[\]\)"),
    ):
        s.check()
    conns = [
        ("a.Float64_continuous_output", "b.Float64_continuous_input"),
        ("a.Float64_discrete_output", "b.Float64_continuous_input"),
    ]
    with (
        System([_ft("a"), _ft("b")], conns) as s,
        pytest.raises(FMUInputError, match="already driven by a.Float64_continuous_output"),
    ):
        s.check()
    for values, message in [
        ({"a.Int8_input": 1000}, r"1000 is outside the Int8 range \[-128, 127\]"),
        ({"a.UInt8_input": -1}, "outside the UInt8 range"),
        ({"a.Int32_input": 1.5}, "expected an integer"),
        ({"a.Boolean_input": "maybe"}, "expected a Boolean"),
        ({"a.Float64_continuous_input": float("nan")}, "not a finite number"),
        ({"a.Float64_continuous_output": 1.0}, "cannot be set"),
    ]:
        with System([_ft("a")], start=values) as s, pytest.raises(FMUInputError, match=message):
            s.check()
    ball = FMUBlock("ball", cache.reference_fmu("BouncingBall", 3))
    with (
        System([ball], parameters={"ball.e": 2.0}) as s,
        pytest.raises(FMUInputError, match="above the declared maximum 1"),
    ):
        s.check()  # the model description declares e in [0.5, 1]
    ball = FMUBlock("ball", cache.reference_fmu("BouncingBall", 3))
    with (
        System([ball], parameters={"ball.h": 2.0}) as s,
        pytest.raises(FMUInputError, match="ball.h: not a parameter"),
    ):
        s.check()


def test_one_fmu_without_connections_and_signal_blocks():
    """A single FMU is a valid system; a signal block drives an input (tabulated once)."""
    sig = SignalBlock("u", ["value"], lambda t: np.sin(t).reshape(-1, 1))
    with System([_ft("a"), sig], [("u.value", "a.Float64_continuous_input")]) as s:
        res = s.run(1.0, 0.1)
    np.testing.assert_allclose(res.outputs["a.Float64_continuous_output"], np.sin(res.time), atol=1e-15)
    np.testing.assert_allclose(res.outputs["u.value"], np.sin(res.time))


def test_controller_block_declares_its_feedthrough():
    ctrl = controller_block(cache.closed_loop("line"), "ctrl")
    assert ctrl.depends("tau_r") >= {"x", "y", "theta"} and ctrl.feedthrough
    assert ctrl.inputs == list(_MEAS) and ctrl.outputs == ["tau_r", "tau_l"]


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [
        ("native", "controller_block", "master"),
        ("system", "check_finite", "results"),
        ("system", "wall_check", "results"),
        ("system", "load_path", "systemfile"),
        ("runner", "feedthrough_order", "plan"),
    ],
)
def test_moved_names_keep_their_old_import_path_for_a_release(old, name, new):
    import importlib

    old_module = importlib.import_module(f"dmeda_ctrl.fmu.{old}")
    new_module = importlib.import_module(f"dmeda_ctrl.fmu.{new}")
    with pytest.warns(
        DeprecationWarning, match=rf"fmu\.{old}\.{name} moved to dmeda_ctrl\.fmu\.{new}\.{name}"
    ):
        assert getattr(old_module, name) is getattr(new_module, name)
    assert name not in old_module.__all__ and name in new_module.__all__


def _system_file(tmp_path: Path, plant: Path, extra: str = "") -> Path:
    text = f'''
[fmus]
plant = "{plant.name}"

[blocks]
ctrl = {{ kind = "dmeda-controller", reference = "line" }}

[parameters]
"plant.mass" = 20.0

[simulation]
step = 2e-3
duration = 0.5
{extra}
'''
    text += "".join(f'\n[[connections]]\nfrom = "plant.{n}"\nto = "ctrl.{n}"\n' for n in _MEAS)
    text += "".join(f'\n[[connections]]\nfrom = "ctrl.{n}"\nto = "plant.{n}"\n' for n in ("tau_r", "tau_l"))
    path = tmp_path / "system.toml"
    path.write_text(text)
    return path


def test_toml_system_file(tmp_path):
    from dmeda_ctrl.fmu.systemfile import load_system

    plant = tmp_path / "robot.fmu"
    plant.write_bytes(cache.plant_fmu(2).read_bytes())
    system, defaults = load_system(_system_file(tmp_path, plant))
    with system:
        res = system.run(defaults["duration"], defaults["step"])
    assert res.time.size == 251 and res.complete
    assert {"plant.x", "ctrl.tau_r"} <= set(res.outputs)
    bad = _system_file(tmp_path, plant, 'ordr = "jacobi"')
    with pytest.raises(FMUInputError, match="unknown option 'ordr' .*did you mean 'order'"):
        load_system(bad)


def _ssd(tmp_path: Path, source: str) -> Path:
    conns = "".join(
        f'<ssd:Connection startElement="a" startConnector="{o}" endElement="b" endConnector="{i}"/>'
        for o, i in (
            ("Float64_continuous_output", "Float64_continuous_input"),
            ("Int32_output", "Int32_input"),
        )
    )
    text = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="two">
  <ssd:System name="root">
    <ssd:Elements>
      <ssd:Component name="a" type="application/x-fmu-sharedlibrary" source="{source}">
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="Float64_fixed_parameter"><ssv:Real value="7.5"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="b" type="application/x-fmu-sharedlibrary" source="{source}"/>
    </ssd:Elements>
    <ssd:Connections>{conns}</ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>'''
    path = tmp_path / "SystemStructure.ssd"
    path.write_text(text)
    return path


def test_ssd_and_ssp(tmp_path):
    from dmeda_ctrl.fmu.systemfile import load_system

    fmu = cache.reference_fmu("Feedthrough", 3)
    (tmp_path / "resources").mkdir()
    (tmp_path / "resources" / "ft.fmu").write_bytes(fmu.read_bytes())
    ssd = _ssd(tmp_path, "resources/ft.fmu")
    system, _ = load_system(ssd)
    with system:
        assert system.parameters == {"a.Float64_fixed_parameter": 7.5}
        res = system.run(0.2, 0.1)
    assert len(system.connections) == 2 and res.complete
    ssp = tmp_path / "two.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.write(ssd, "SystemStructure.ssd")
        zf.write(tmp_path / "resources" / "ft.fmu", "resources/ft.fmu")
    system, _ = load_system(ssp)
    folder = Path(system.blocks["a"].handle.path).parent
    with system:
        assert system.run(0.2, 0.1).complete
    assert not folder.exists()  # the .ssp extraction is removed with the system
    evil = tmp_path / "evil.ssd"
    evil.write_text('<!DOCTYPE x [<!ENTITY a "aaaa">]><ssd:SystemStructureDescription/>')
    with pytest.raises(FMUInputError, match="document type declarations are not accepted"):
        load_system(evil)
    outside = _ssd(tmp_path / "resources", "../../ft.fmu")
    with pytest.raises(FMUInputError, match="leaves the SSP folder"):
        load_system(outside)


def _fixed_step_fmu(tmp_path: Path) -> Path:
    """The plant FMU 2 CS declaring canHandleVariableCommunicationStepSize="false"."""
    src, dst = cache.plant_fmu(2), tmp_path / "fixed.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                old = b'canHandleVariableCommunicationStepSize="true"'
                assert old in data
                data = data.replace(old, b'canHandleVariableCommunicationStepSize="false"')
            zout.writestr(info.filename, data)
    return dst


def test_a_fixed_step_cs_fmu_refuses_the_shortened_step_before_running(tmp_path):
    block = FMUBlock("plant", _fixed_step_fmu(tmp_path))
    with System([block]) as s:
        with pytest.raises(FMUInputError, match=r"plant cannot take the shortened last step of 0\.1 s"):
            s.run(1.0, 0.3)
        assert not block.adapter.instantiated  # refused before anything ran
        assert s.run(0.9, 0.3).time[-1] == pytest.approx(0.9)  # steps that divide: runs


def test_record_default_reads_connected_and_float_outputs_only():
    """Default: Float64 outputs and the connected Int32 one; a pattern adds the rest; no match raises."""
    conns = [
        ("a.Float64_continuous_output", "b.Float64_continuous_input"),
        ("a.Int32_output", "b.Int32_input"),
    ]
    with System([_ft("a"), _ft("b")], conns, start={"a.Int32_input": 7}) as s:
        res = s.run(0.2, 0.1)
    assert "a.Int32_output" in res.outputs and res.outputs["a.Int32_output"][-1] == 7
    assert "b.Int32_output" not in res.outputs and "b.Boolean_output" not in res.outputs
    assert "b.Float64_continuous_output" in res.outputs and "b.Float64_discrete_output" in res.outputs
    with System([_ft("a"), _ft("b")], conns, options=SystemOptions(record=("b.Int*",))) as s:
        res = s.run(0.2, 0.1)
    assert "b.Int32_output" in res.outputs and "b.Int8_output" in res.outputs
    assert "b.Float64_continuous_output" not in res.outputs and "a.Int32_output" in res.outputs
    with (
        System([_ft("a")], options=SystemOptions(record=("a.nothing*",))) as s,
        pytest.raises(FMUInputError, match="record pattern 'a.nothing\\*' matches no FMU output"),
    ):
        s.run(0.2, 0.1)
    with pytest.raises(FMUInputError, match="record must be a sequence of patterns"):
        SystemOptions(record="a.*")
