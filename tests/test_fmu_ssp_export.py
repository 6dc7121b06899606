"""SSP export (dmeda_ctrl.fmu.ssp_export): the archive re-imported and run by libcosim."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError, OutputPathError
from dmeda_ctrl.fmu.ssp_values import NAMESPACES
from dmeda_ctrl.fmu.systemfile import load_system

_STATES = ("x", "y", "theta", "v", "omega")
_STEP, _DURATION = 1e-3, 0.2


def _robot_toml(folder, start: bool = True, order: str = "jacobi"):
    (folder / "plant.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    (folder / "ctrl.fmu").write_bytes(cache.controller_fmu("circle", 2, "cs").read_bytes())
    lines = ['[fmus]\nplant = "plant.fmu"\nctrl = "ctrl.fmu"\n[parameters]\n"plant.mass" = 20.0']
    if start:
        lines.append('[start]\n"plant.y" = -2.0\n"plant.v" = 0.5\n"plant.omega" = 0.25')
    lines += [f'[[connections]]\nfrom = "plant.{n}"\nto = "ctrl.{n}"' for n in _STATES]
    lines += [f'[[connections]]\nfrom = "ctrl.{n}"\nto = "plant.{n}"' for n in ("tau_r", "tau_l")]
    lines.append(f'[simulation]\nstep = {_STEP}\nduration = {_DURATION}\norder = "{order}"')
    if order == "gauss-seidel":
        lines.append('sequence = ["ctrl", "plant"]')
    path = folder / "robot.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _run(path):
    system, defaults = load_system(path)
    with system:
        return defaults, system.run(defaults["duration"], defaults["step"], defaults.get("start_time", 0.0))


@pytest.mark.parametrize("order", ["jacobi", "gauss-seidel"])
def test_the_exported_archive_reimports_to_the_same_trajectory_bitwise(tmp_path, order):
    """Start values on states, a parameter, the step, duration and master options survive the archive."""
    toml = _robot_toml(tmp_path, order=order)
    out = tmp_path / "robot.ssp"
    system, defaults = load_system(toml)
    with system:
        system.to_ssp(out, defaults["duration"], defaults["step"])
    with zipfile.ZipFile(out) as zf:
        text = zf.read("SystemStructure.ssd").decode()
    assert ('type="dmeda-ctrl.master"' in text) == (order != "jacobi")  # only non-default options
    validate_ssd(text)
    _, ref = _run(toml)
    got_defaults, got = _run(out)
    assert got_defaults["step"] == _STEP and got_defaults["duration"] == _DURATION
    assert got_defaults.get("order", "jacobi") == order
    assert got.outputs["plant.y"][0] == -2.0 and abs(got.outputs["plant.x"][-1]) > 0.05
    assert set(got.outputs) == set(ref.outputs)
    for name, col in ref.outputs.items():
        assert np.array_equal(got.outputs[name], col), name


def validate_ssd(text: str) -> None:
    """Validate SSD text against the SSP 1.0 XML schema (the copy FMPy ships, checked by lxml)."""
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    validate_tree(etree.fromstring(text.encode()), "SystemStructureDescription.xsd")  # raises when invalid


def test_the_ssd_has_the_standard_structure(tmp_path):
    """Valid against the SSP 1.0 schema; the standard's prefixes (libcosim matches them literally),
    required attributes, one typed connector per input and output, values and units in place."""
    toml = _robot_toml(tmp_path)
    system, defaults = load_system(toml)
    with system:
        system.to_ssp(tmp_path / "robot.ssp", defaults["duration"], defaults["step"])
    with zipfile.ZipFile(tmp_path / "robot.ssp") as zf:
        assert sorted(zf.namelist()) == ["SystemStructure.ssd", "resources/ctrl.fmu", "resources/plant.fmu"]
        text = zf.read("SystemStructure.ssd").decode()
    validate_ssd(text)
    with pytest.raises(Exception, match="Failed to validate"):  # the check can fail: a Connector without kind
        validate_ssd(text.replace(' kind="input"', "", 1))
    root = ET.fromstring(text)
    ssd, ssc, ssv = (f"{{{NAMESPACES[p]}}}" for p in ("ssd", "ssc", "ssv"))
    assert (
        root.tag == f"{ssd}SystemStructureDescription" and root.get("version") == "1.0" and root.get("name")
    )
    assert text.count("<ssd:") > 10  # the standard's prefixes, literally (libcosim matches them)
    system_el = root.find(f"{ssd}System")
    components = system_el.findall(f"{ssd}Elements/{ssd}Component")
    assert [c.get("name") for c in components] == ["plant", "ctrl"]
    for c in components:
        assert c.get("type") == "application/x-fmu-sharedlibrary" and c.get("source").startswith("resources/")
        for conn in c.findall(f"{ssd}Connectors/{ssd}Connector"):
            assert conn.get("name") and conn.get("kind") in ("input", "output")
            assert len(list(conn)) == 1 and list(conn)[0].tag.startswith(ssc)
    plant = components[0]
    units = {k.get("name"): k.find(f"{ssc}Real").get("unit") for k in plant.iter(f"{ssd}Connector")}
    assert units["x"] == "m" and units["tau_r"] == "N.m"
    params = {p.get("name"): float(p.find(f"{ssv}Real").get("value")) for p in plant.iter(f"{ssv}Parameter")}
    assert params == {"mass": 20.0, "y": -2.0, "v": 0.5, "omega": 0.25}
    connections = system_el.findall(f"{ssd}Connections/{ssd}Connection")
    assert len(connections) == 7
    for c in connections:
        assert all(c.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector"))
    defined = {u.get("name"): u.find(f"{ssc}BaseUnit").attrib for u in root.iter(f"{ssc}Unit")}
    assert defined["N.m"] == {"kg": "1", "m": "2", "s": "-2"} and defined["m/s"] == {"m": "1", "s": "-1"}
    assert set(units.values()) <= set(defined)
    exp = root.find(f"{ssd}DefaultExperiment")
    assert float(exp.get("startTime")) == 0.0 and float(exp.get("stopTime")) == _DURATION


def test_export_refusals(tmp_path):
    from dmeda_ctrl.fmu.ssp_export import write_ssp

    system, _ = load_system(_robot_toml(tmp_path))
    with system:
        with pytest.raises(FMUInputError, match="SSP archive name must end in .ssp, got 'plant.fmu'"):
            write_ssp(system, tmp_path / "plant.fmu")  # one of its FMUs
        (tmp_path / "plant.ssp").write_bytes((tmp_path / "plant.fmu").read_bytes())
        system.blocks["plant"].handle.path = str(tmp_path / "plant.ssp")  # an FMU named .ssp
        with pytest.raises(OutputPathError, match="SSP archive"):
            write_ssp(system, tmp_path / "plant.ssp")
        system.blocks["plant"].handle.path = str(tmp_path / "plant.fmu")
        (tmp_path / "folder.ssp").mkdir()
        with pytest.raises(OutputPathError, match="names a folder|is a folder|folder"):
            write_ssp(system, tmp_path / "folder.ssp")
        system.start["plant.y"] = [1.0, 2.0]
        with pytest.raises(FMUInputError, match=r"plant.y: \[1.0, 2.0\] has no SSP 1.0 form"):
            write_ssp(system, tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()
    lines = ["[blocks]", 'ctrl = { kind = "dmeda-controller", reference = "line" }']
    (tmp_path / "native.toml").write_text("\n".join(lines) + "\n")
    native, _ = load_system(tmp_path / "native.toml")
    with native, pytest.raises(FMUInputError, match="ctrl is a native block, not an FMU"):
        native.to_ssp(tmp_path / "native.ssp")


def _libcosim_values(execution, index, names, n):
    """Plant outputs after each of *n* steps of a libcosim execution (a last-value observer)."""
    from libcosimpy.CosimObserver import CosimObserver

    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    vrs = [names[k] for k in _STATES]
    rows = []
    for _ in range(n):
        assert execution.step(step_count=1)
        rows.append(observer.last_real_values(slave_index=index, variable_references=vrs))
    return np.array(rows)


def test_libcosim_runs_the_exported_archive(tmp_path):
    """libcosim loads the archive (CosimExecution.from_ssp_file): bitwise its own API run of the same
    system (so it read every connection and the mass). Against the toolbox: within 10 % of each
    signal's range over 0.2 s at 1 ms (measured 0.7-6 %; the start from rest, far from the circle,
    is fast), and the gap doubles (x 1.6 to 3) at 2 ms: first order in the step, as the lag it is -
    libcosim hands outputs over after the step, so the controller's torque lags one step, where
    the toolbox evaluates the direct feedthrough within the step (as OMSimulator does)."""
    pytest.importorskip("libcosimpy", reason="libcosimpy (the test extra) is not installed")
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.FATAL)
    toml = _robot_toml(tmp_path, start=False)  # libcosim applies SSP bindings to parameters and inputs only
    system, defaults = load_system(toml)
    with system:
        system.to_ssp(tmp_path / "robot.ssp", defaults["duration"], defaults["step"])
    _, ours = _run(toml)
    n = int(round(_DURATION / _STEP))
    names = {
        v.name: v.valueReference for v in read_model_description(str(tmp_path / "plant.fmu")).modelVariables
    }
    from_ssp = CosimExecution.from_ssp_file(ssp_path=str(tmp_path / "robot.ssp"))
    ssp_rows = _libcosim_values(from_ssp, from_ssp.slave_index_from_instance_name("plant"), names, n)
    api = CosimExecution.from_step_size(step_size=int(round(_STEP * 1e9)))
    slaves = {
        k: CosimLocalSlave(fmu_path=str(tmp_path / f"{k}.fmu"), instance_name=k) for k in ("plant", "ctrl")
    }
    index = {k: api.add_local_slave(local_slave=s) for k, s in slaves.items()}
    ctrl = {
        v.name: v.valueReference for v in read_model_description(str(tmp_path / "ctrl.fmu")).modelVariables
    }
    for s in _STATES:
        api.connect_real_variables(index["plant"], names[s], index["ctrl"], ctrl[s])
    for t in ("tau_r", "tau_l"):
        api.connect_real_variables(index["ctrl"], ctrl[t], index["plant"], names[t])
    api.real_initial_value(index["plant"], names["mass"], 20.0)
    api_rows = _libcosim_values(api, index["plant"], names, n)
    assert np.array_equal(ssp_rows, api_rows)
    assert np.max(np.abs(ssp_rows[:, 0])) > 0.01  # it moved
    gaps = {}
    for h, rows, run in ((_STEP, ssp_rows, ours), (2 * _STEP, None, None)):
        if rows is None:  # the same system at twice the step: the archive's step read by libcosim
            system, _ = load_system(toml)
            with system:
                run = system.run(_DURATION, h)
                system.to_ssp(tmp_path / "robot2.ssp", _DURATION, h)
            twice = CosimExecution.from_ssp_file(ssp_path=str(tmp_path / "robot2.ssp"))
            rows = _libcosim_values(twice, twice.slave_index_from_instance_name("plant"), names, n // 2)
        gaps[h] = np.array(
            [
                np.max(np.abs(rows[:, j] - run.outputs[f"plant.{s}"][1:])) / np.ptp(run.outputs[f"plant.{s}"])
                for j, s in enumerate(_STATES)
            ]
        )
    assert np.all(gaps[_STEP] < 0.1), gaps[_STEP]
    ratio = gaps[2 * _STEP] / gaps[_STEP]  # measured 1.9-2.5: the gap is first order in h, a lag
    assert np.all((ratio > 1.6) & (ratio < 3.0)), ratio


def test_libcosim_runs_an_exported_fmu_as_the_toolbox_does(tmp_path):
    """Van der Pol (Reference FMU, FMI 2 CS) with its parameter mu bound: no coupling, so no lag,
    and libcosim's run of the archive (its step read from the OSP annotation) equals the toolbox's
    bitwise."""
    pytest.importorskip("libcosimpy", reason="libcosimpy (the test extra) is not installed")
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.FATAL)
    (tmp_path / "vdp.fmu").write_bytes(cache.reference_fmu("VanDerPol", 2).read_bytes())
    toml = tmp_path / "vdp.toml"
    toml.write_text(
        '[fmus]\nvdp = "vdp.fmu"\n[parameters]\n"vdp.mu" = 1.5\n[simulation]\nstep = 0.01\nduration = 1.0\n'
    )
    system, defaults = load_system(toml)
    with system:
        system.to_ssp(tmp_path / "vdp.ssp", defaults["duration"], defaults["step"])
    _, ours = _run(toml)
    vr = {v.name: v.valueReference for v in read_model_description(str(tmp_path / "vdp.fmu")).modelVariables}
    execution = CosimExecution.from_ssp_file(ssp_path=str(tmp_path / "vdp.ssp"))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    index = execution.slave_index_from_instance_name("vdp")
    rows = []
    for _ in range(100):
        assert execution.step(step_count=1)
        rows.append(
            observer.last_real_values(slave_index=index, variable_references=[vr["x0"], vr["x1"], vr["mu"]])
        )
    rows = np.array(rows)
    assert np.all(rows[:, 2] == 1.5)  # the binding reached libcosim
    assert np.array_equal(rows[:, 0], ours.outputs["vdp.x0"][1:])
    assert np.array_equal(rows[:, 1], ours.outputs["vdp.x1"][1:])


def test_export_refuses_an_interface_an_importer_would_not_choose(tmp_path):
    """Van der Pol (ME and CS) forced to ME: SSP names no interface and importers take CS."""
    (tmp_path / "vdp.fmu").write_bytes(cache.reference_fmu("VanDerPol", 2).read_bytes())
    (tmp_path / "me.toml").write_text('[fmus]\nvdp = { path = "vdp.fmu", interface = "ME" }\n')
    system, _ = load_system(tmp_path / "me.toml")
    with system, pytest.raises(FMUInputError, match="vdp runs as ME, but SSP does not name the interface"):
        system.to_ssp(tmp_path / "me.ssp")
    assert not (tmp_path / "me.ssp").exists()


def test_a_system_without_connections_or_scalar_connectors_is_valid_ssp(tmp_path):
    """One FMU, no connections (dmeda fmu cosim of a single FMU): no empty ssd:Connections, and
    no empty ssd:Connectors for an FMU whose variables are all arrays (StateSpace); the schema
    wants one child at least in each (the archive was written and failed validation)."""
    (tmp_path / "vdp.fmu").write_bytes(cache.reference_fmu("VanDerPol", 2).read_bytes())
    (tmp_path / "ss.fmu").write_bytes(cache.reference_fmu("StateSpace", 3).read_bytes())
    for name in ("vdp", "ss"):
        (tmp_path / f"{name}.toml").write_text(f'[fmus]\n{name} = "{name}.fmu"\n')
        system, _ = load_system(tmp_path / f"{name}.toml")
        with system:
            system.to_ssp(tmp_path / f"{name}.ssp", 0.1, 0.01)
        with zipfile.ZipFile(tmp_path / f"{name}.ssp") as zf:
            text = zf.read("SystemStructure.ssd").decode()
        validate_ssd(text)
        assert "<ssd:Connections>" not in text and ("<ssd:Connectors>" in text) == (name == "vdp")
        again, _ = load_system(tmp_path / f"{name}.ssp")
        with again:
            assert list(again.blocks) == [name] and again.connections == []


def test_an_integer_beyond_32_bits_is_refused_and_nothing_written(tmp_path):
    """SSP 1.0's ssv:Integer is an xs:int: an Int64 start value of 2^40 was written as it is (an
    archive that fails validation and other tools reject); refused, naming the range. The ends
    of the range are written and validate."""
    (tmp_path / "ft.fmu").write_bytes(cache.reference_fmu("Feedthrough", 3).read_bytes())
    (tmp_path / "ft.toml").write_text('[fmus]\nft = "ft.fmu"\n[start]\n"ft.Int64_input" = 1099511627776\n')
    system, _ = load_system(tmp_path / "ft.toml")
    with system:
        with pytest.raises(
            FMUInputError,
            match=r"^SSP export: ft.Int64_input: the integer 1099511627776 is outside the range of SSP "
            r"1.0's ssv:Integer \(32 bits, -2147483648 to 2147483647\)$",
        ):
            system.to_ssp(tmp_path / "ft.ssp")
        assert list(tmp_path.glob("ft*.ssp*")) == []
        system.start["ft.Int64_input"] = -(2**31)
        system.start["ft.UInt64_input"] = 2**31 - 1
        system.to_ssp(tmp_path / "ft.ssp")
    with zipfile.ZipFile(tmp_path / "ft.ssp") as zf:
        validate_ssd(zf.read("SystemStructure.ssd").decode())
    again, _ = load_system(tmp_path / "ft.ssp")
    with again:
        assert again.start == {"ft.Int64_input": -(2**31), "ft.UInt64_input": 2**31 - 1}


def test_a_character_xml_cannot_hold_is_refused_and_nothing_written(tmp_path):
    """A String value with a control character was written into the SSD as it is: the archive
    came out under a success exit and its re-import failed ("not valid XML"). Refused, named;
    the characters XML escapes (<&>"' and a newline) are written and read back as they were."""
    (tmp_path / "ft.fmu").write_bytes(cache.reference_fmu("Feedthrough", 3).read_bytes())
    (tmp_path / "ft.toml").write_text('[fmus]\nft = "ft.fmu"\n[start]\n"ft.String_input" = "a\\u0001b"\n')
    system, _ = load_system(tmp_path / "ft.toml")
    with system:
        with pytest.raises(
            FMUInputError,
            match=r"^SSP export: ft.String_input: the string 'a\\x01b' holds the character '\\x01', "
            "which XML 1.0 cannot hold$",
        ):
            system.to_ssp(tmp_path / "ft.ssp")
        assert list(tmp_path.glob("ft*.ssp*")) == []
        system.start["ft.String_input"] = "<&>\"' \n\ttab é 𝄞"
        system.to_ssp(tmp_path / "ft.ssp")
    with zipfile.ZipFile(tmp_path / "ft.ssp") as zf:
        validate_ssd(zf.read("SystemStructure.ssd").decode())
    again, _ = load_system(tmp_path / "ft.ssp")
    with again:
        assert again.start == {"ft.String_input": "<&>\"' \n\ttab é 𝄞"}


_EVERY_OPTION = {  # a value other than the default for each master option
    "order": "gauss-seidel",
    "sequence": ("vdp",),
    "solver": "cvode",
    "me_step": 0.002,
    "tolerance": 1e-7,
    "event_tolerance": 1e-10,
    "fmu_tolerance": 1e-8,
    "timeout": 30.0,
    "record": ("vdp.x0",),
    "algebraic_loops": "refuse",
    "loop_tolerance": 1e-9,
    "loop_iterations": 7,
    "threads": 2,
}


@pytest.mark.parametrize("options", [_EVERY_OPTION, {"coupling": "stage"}], ids=["all", "stage"])
def test_every_master_option_survives_the_archive(tmp_path, options):
    """Every SystemOptions field that differs from its default is written in the master
    annotation and read back (algebraic_loops, loop_tolerance, loop_iterations and threads
    were written and then refused by the import as unknown options: the archive of a run
    with --threads 2 could not be read again)."""
    from dataclasses import fields

    from dmeda_ctrl.fmu.system import SystemOptions

    assert {f.name for f in fields(SystemOptions)} == set(_EVERY_OPTION) | {"coupling"}
    (tmp_path / "vdp.fmu").write_bytes(cache.reference_fmu("VanDerPol", 2).read_bytes())
    (tmp_path / "vdp.toml").write_text('[fmus]\nvdp = "vdp.fmu"\n')
    system, _ = load_system(tmp_path / "vdp.toml", **options)
    with system:
        system.to_ssp(tmp_path / "vdp.ssp", 0.1, 0.01)
        written = system.options
    assert all(getattr(written, k) == v for k, v in options.items())
    with zipfile.ZipFile(tmp_path / "vdp.ssp") as zf:
        validate_ssd(zf.read("SystemStructure.ssd").decode())
    again, defaults = load_system(tmp_path / "vdp.ssp")
    with again:
        assert again.options == written
    assert {k: defaults[k] for k in options} == options
    if "threads" in options:
        from dmeda_ctrl.fmu.ssp import read_ssp

        with zipfile.ZipFile(tmp_path / "vdp.ssp") as zf:
            text = zf.read("SystemStructure.ssd").decode()
        (tmp_path / "bad.ssd").write_text(text.replace('threads="2"', 'threads="2.5"'))
        with pytest.raises(
            FMUInputError, match=r"^bad.ssd: master option threads must be an integer, got '2.5'$"
        ):
            read_ssp(tmp_path / "bad.ssd")


def test_the_archive_name_must_end_in_ssp(tmp_path):
    """System.to_ssp("x.ssd") wrote a zip archive under the name of the XML file (read again as
    XML: refused) and to_ssp("robot.toml") over the system file; refused, nothing written."""
    toml = _robot_toml(tmp_path)
    before = toml.read_text()
    system, _ = load_system(toml)
    with system:
        for name in ("robot.toml", "robot.ssd", "robot"):
            with pytest.raises(FMUInputError, match=rf"^SSP archive name must end in .ssp, got '{name}'$"):
                system.to_ssp(tmp_path / name)
        system.to_ssp(tmp_path / "robot.SSP")
    assert toml.read_text() == before and not (tmp_path / "robot.ssd").exists()
    assert not (tmp_path / "robot").exists() and zipfile.is_zipfile(tmp_path / "robot.SSP")
