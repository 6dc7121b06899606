"""System files (dmeda_ctrl.fmu.systemfile): SSP bindings split into parameter and start values."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from test_fmu_ssp import _NS, _VALUES, _inline, _write_ssd

from dmeda_ctrl.errors import FMUInputError


def test_bindings_on_states_are_start_values_and_give_the_toml_start_trajectory(tmp_path):
    """The initial state bound in ParameterBindings = the TOML [start] table (bitwise), mass a parameter."""
    from dmeda_ctrl.fmu.systemfile import load_system

    (tmp_path / "robot.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    ssd = _write_ssd(tmp_path, _inline(_VALUES))
    toml = tmp_path / "robot.toml"
    toml.write_text(
        '[fmus]\nplant = "robot.fmu"\n[parameters]\n"plant.mass" = 20.0\n'
        '[start]\n"plant.y" = -2.0\n"plant.v" = 0.5\n"plant.omega" = 0.25\n'
    )
    runs = {}
    for path in (ssd, toml):
        system, _ = load_system(path)
        with system:
            runs[path.suffix] = (dict(system.parameters), dict(system.start), system.run(0.2, 1e-3))
    (p_ssd, s_ssd, ssp), (p_toml, s_toml, ref) = runs[".ssd"], runs[".toml"]
    assert p_ssd == p_toml == {"plant.mass": 20.0}
    assert s_ssd == s_toml == {"plant.y": -2.0, "plant.v": 0.5, "plant.omega": 0.25}
    assert ssp.outputs["plant.y"][0] == -2.0 and ssp.outputs["plant.x"][-1] > 0.09  # it moved
    for name, col in ref.outputs.items():
        assert np.array_equal(ssp.outputs[name], col), name


def test_a_binding_on_an_unknown_name_is_named_with_a_suggestion(tmp_path):
    from dmeda_ctrl.fmu.systemfile import load_system

    (tmp_path / "robot.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    system, _ = load_system(_write_ssd(tmp_path, _inline({"omgea": 0.25})))
    with (
        system,
        pytest.raises(FMUInputError, match=r"plant has no variable 'omgea' \(did you mean 'omega'\?\)"),
    ):
        system.run(0.01, 1e-3)


def _robot_fmus(folder):
    (folder / "plant.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    (folder / "ctrl.fmu").write_bytes(cache.controller_fmu("circle", 2, "cs").read_bytes())


def _flat_toml(folder, spec):
    lines = ['[fmus]\nrobot__body__plant = "plant.fmu"\nctrl = "ctrl.fmu"\n[parameters]']
    lines.append('"robot__body__plant.mass" = 20.0\n[start]')
    lines += [f'"{k}" = {v!r}' for k, v in spec["bindings"].items() if not k.endswith(".mass")]
    lines += [f'[[connections]]\nfrom = "{a}"\nto = "{b}"' for a, b in spec["connections"]]
    path = folder / "flat.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_nested_system_runs_bitwise_as_its_flat_equivalent(tmp_path):
    """Plant two systems deep, controller on top (FMI 2 CS): every output equal to the flat TOML system."""
    from test_fmu_ssp import NESTED_FLAT, nested_robot_ssd

    from dmeda_ctrl.fmu.systemfile import load_system

    _robot_fmus(tmp_path)
    runs = {}
    for path in (nested_robot_ssd(tmp_path), _flat_toml(tmp_path, NESTED_FLAT)):
        system, defaults = load_system(path)
        with system:
            runs[path.suffix] = (defaults, system.run(defaults.get("duration", 0.2), 1e-3))
    (defaults, nested), (_, flat) = runs[".ssd"], runs[".toml"]
    assert defaults == {"start_time": 0.0, "duration": 0.2}
    assert nested.outputs["robot__body__plant.y"][0] == -2.0  # the top system's binding, not the plant's 7
    assert abs(nested.outputs["robot__body__plant.x"][-1]) > 0.05  # it moved
    assert set(nested.outputs) == set(flat.outputs)
    for name, col in flat.outputs.items():
        assert np.array_equal(nested.outputs[name], col), name


def test_connector_units_are_checked_against_the_fmus_and_along_connections(tmp_path):
    """The SSD says 'mm' where the FMU says 'm' (convertible: the factor named), 's' (incompatible)."""
    from test_fmu_ssp import nested_robot_ssd

    from dmeda_ctrl.fmu.systemfile import load_system

    _robot_fmus(tmp_path)
    system, _ = load_system(nested_robot_ssd(tmp_path, units={"x": "m", "tau_r": "N.m"}))
    system.close()  # the units agree: accepted
    defs = '<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>'
    path = nested_robot_ssd(tmp_path, units={"x": "mm"})
    path.write_text(path.read_text().replace("<ssd:DefaultExperiment", defs + "<ssd:DefaultExperiment"))
    system, _ = load_system(path)  # m -> mm -> mm -> m: the value arrives in the unit it left in
    with system:
        assert list(system.blocks) == ["ctrl", "robot__body__plant"]  # no conversion block
    with pytest.raises(
        FMUInputError, match=r"connector x of system top.robot.body is 's' \(incompatible units\)"
    ):
        load_system(nested_robot_ssd(tmp_path, units={"x": "s"}))
    path = nested_robot_ssd(tmp_path)  # the component's own connector against the FMU's declaration
    ctrl = '<ssd:Connectors><ssd:Connector name="x" kind="input"><ssc:Real unit="mm"/></ssd:Connector></ssd:Connectors>'
    path.write_text(
        path.read_text().replace('source="ctrl.fmu"/>', f'source="ctrl.fmu">{ctrl}</ssd:Component>')
    )
    with pytest.raises(
        FMUInputError,
        match=r"ctrl.x: the SSD gives the connector unit 'mm', the FMU declares 'm' \(1 mm = 0.001 m",
    ):
        load_system(path)


@pytest.fixture(scope="module")
def integrator_fmu(tmp_path_factory):
    """An FMI 2 CS integrator q' = u with u in mm (q in mm.s), exported by the toolbox."""
    import casadi as ca

    from dmeda_ctrl.fmu.export import export_model

    q, u, p = ca.SX.sym("q"), ca.SX.sym("u"), ca.SX.sym("p", 0)
    path = tmp_path_factory.mktemp("integ") / "integ.fmu"
    units = {"u": "mm", "q": "mm.s"}
    return export_model(
        ca.Function("ode", [q, u, p], [u]),
        path,
        fmi=2,
        interface="cs",
        states=["q"],
        inputs=["u"],
        units=units,
    ).path


def test_an_ssp_connection_between_m_and_mm_is_converted_a_toml_one_refused(tmp_path, integrator_fmu):
    """plant.x [m] -> integ.u [mm]: in SSP through a conversion block (x 1000), checked against the
    recorded plant.x: q(t_n) = 1000 h sum x(t_k) to 1e-12 relative (RK4 on a held input is exact);
    the same connection in a TOML file exits with the conversion named."""
    from dmeda_ctrl.fmu.systemfile import load_system

    (tmp_path / "plant.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    (tmp_path / "integ.fmu").write_bytes(integrator_fmu.read_bytes())
    toml = tmp_path / "sys.toml"
    toml.write_text(
        '[fmus]\nplant = "plant.fmu"\ninteg = "integ.fmu"\n[start]\n"plant.v" = 0.5\n'
        '[[connections]]\nfrom = "plant.x"\nto = "integ.u"\n'
    )
    with pytest.raises(
        FMUInputError,
        match=r"connection plant.x -> integ.u: unit mismatch, plant.x is 'm' and integ.u is 'mm' \(1 m = 1000 mm\); "
        "a system file passes values unconverted",
    ):
        load_system(toml)
    ssd = tmp_path / "sys.ssd"
    ssd.write_text(
        f"""<?xml version="1.0"?>
<ssd:SystemStructureDescription {_NS} version="1.0" name="u"><ssd:System name="root"><ssd:Elements>
<ssd:Component name="plant" source="plant.fmu">{_inline({"v": 0.5})}</ssd:Component>
<ssd:Component name="integ" source="integ.fmu"/></ssd:Elements><ssd:Connections>
<ssd:Connection startElement="plant" startConnector="x" endElement="integ" endConnector="u"/>
</ssd:Connections></ssd:System></ssd:SystemStructureDescription>""".replace(
            f">{_inline({'v': 0.5})}<",
            f"><ssd:ParameterBindings>{_inline({'v': 0.5})}</ssd:ParameterBindings><",
        )
    )
    system, _ = load_system(ssd)
    with system:
        assert list(system.blocks) == ["plant", "integ", "unit_1"]
        res = system.run(0.1, 1e-3)
        system.to_ssp(tmp_path / "again.ssp")  # the conversion block written as the connection it converts
    again, _ = load_system(tmp_path / "again.ssp")
    with again:
        assert list(again.blocks) == ["plant", "integ", "unit_1"]
        assert np.array_equal(again.run(0.1, 1e-3).outputs["integ.q"], res.outputs["integ.q"])
    x, q = res.outputs["plant.x"], res.outputs["integ.q"]
    assert x[-1] > 0.04  # moving at about 0.5 m/s
    assert np.allclose(res.outputs["unit_1.y"], 1000.0 * x, rtol=1e-15, atol=0)
    expected = np.concatenate([[0.0], np.cumsum(1e-3 * 1000.0 * x[:-1])])
    assert np.allclose(q, expected, rtol=1e-12, atol=1e-15)
    linear = '<ssc:LinearTransformation factor="1000"/></ssd:Connection>'
    ssd.write_text(ssd.read_text().replace('endConnector="u"/>', f'endConnector="u">{linear}'))
    with pytest.raises(
        FMUInputError, match="plant.x -> integ.u: an ssc:LinearTransformation between different units"
    ):
        load_system(ssd)


def test_linear_transformations_on_connections_compose_through_a_system_connector(tmp_path):
    """Van der Pol -> (x 2) -> connector of sub-system -> (+ 0.5) -> Feedthrough (Reference FMUs, FMI 2
    CS): the feedthrough output is 2 x0 + 0.5 bitwise; exported and re-imported, the same bitwise."""
    from dmeda_ctrl.fmu.systemfile import load_system

    (tmp_path / "vdp.fmu").write_bytes(cache.reference_fmu("VanDerPol", 2).read_bytes())
    (tmp_path / "ft.fmu").write_bytes(cache.reference_fmu("Feedthrough", 2).read_bytes())
    ssd = tmp_path / "lin.ssd"
    ssd.write_text(
        f"""<?xml version="1.0"?>
<ssd:SystemStructureDescription {_NS} version="1.0" name="lin"><ssd:System name="root"><ssd:Elements>
<ssd:Component name="vdp" source="vdp.fmu"/>
<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector></ssd:Connectors>
<ssd:Elements><ssd:Component name="ft" source="ft.fmu"/></ssd:Elements><ssd:Connections>
<ssd:Connection startConnector="u" endElement="ft" endConnector="Float64_continuous_input">
<ssc:LinearTransformation offset="0.5"/></ssd:Connection></ssd:Connections></ssd:System>
</ssd:Elements><ssd:Connections>
<ssd:Connection startElement="vdp" startConnector="x0" endElement="sub" endConnector="u">
<ssc:LinearTransformation factor="2"/></ssd:Connection>
</ssd:Connections></ssd:System></ssd:SystemStructureDescription>"""
    )
    system, _ = load_system(ssd)
    with system:
        assert list(system.blocks) == ["vdp", "sub__ft", "unit_1"]
        res = system.run(0.5, 0.01)
        system.to_ssp(tmp_path / "lin.ssp")
    x0, y = res.outputs["vdp.x0"], res.outputs["sub__ft.Float64_continuous_output"]
    assert np.ptp(x0) > 0.1 and np.array_equal(y, 2.0 * x0 + 0.5)
    again, _ = load_system(tmp_path / "lin.ssp")  # written as one connection with its transformation
    with again:
        assert np.array_equal(again.run(0.5, 0.01).outputs["sub__ft.Float64_continuous_output"], y)
    bad = ssd.read_text().replace('factor="2"', 'factor="nan"')
    ssd.write_text(bad)
    with pytest.raises(FMUInputError, match="LinearTransformation factor and offset must be finite numbers"):
        load_system(ssd)


def test_the_simulation_table_sets_the_loop_and_thread_options(tmp_path):
    """``[simulation]`` takes the master options of ``--algebraic-loops``, ``--loop-tolerance``,
    ``--loop-iterations`` and ``--threads``; their own checks apply, and a command-line value wins."""
    from dmeda_ctrl.fmu.systemfile import load_system

    _robot_fmus(tmp_path)
    lines = ["[fmus]", 'plant = "plant.fmu"', 'ctrl = "ctrl.fmu"', "[simulation]"]
    toml = tmp_path / "sys.toml"
    extra = ['algebraic_loops = "refuse"', "loop_tolerance = 1e-8", "loop_iterations = 7", "threads = 2"]
    toml.write_text("\n".join(lines + extra) + "\n")
    system, _ = load_system(toml)
    with system:
        o = system.options
        assert (o.algebraic_loops, o.loop_tolerance, o.loop_iterations, o.threads) == ("refuse", 1e-8, 7, 2)
    system, _ = load_system(toml, threads=1)
    with system:
        assert system.options.threads == 1
    toml.write_text("\n".join([*lines, "threads = 0"]) + "\n")
    with pytest.raises(FMUInputError, match="threads"):
        load_system(toml)
    toml.write_text("\n".join([*lines, "thread = 2"]) + "\n")
    with pytest.raises(FMUInputError, match="did you mean 'threads'"):
        load_system(toml)
