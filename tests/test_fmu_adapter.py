"""Tests of dmeda_ctrl/fmu/adapter.py."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

_AFTER_ADAPTERS = textwrap.dedent(
    """
    import gc, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    from dmeda_ctrl.fmu.adapter import adapter_for
    from dmeda_ctrl.fmu.reader import open_fmu

    path = sys.argv[1]
    for i in range(3):  # adapters come and go; their FMUs' logger must not go with them
        a = adapter_for(open_fmu(path, "CS"), f"p{i}")
        a.instantiate()
        a.close()
        del a
        gc.collect()
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="plain")
    fmu.instantiate()  # FMPy's default callbacks: its native printf proxy logs through the
    fmu.setupExperiment(startTime=0.0)  # last logger it was given
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    try:
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.0)  # logs an error
    except FMICallException:
        print("refused")
    """
)


def test_an_fmu_on_fmpys_default_callbacks_logs_safely_after_adapters_are_gone():
    """A collected adapter left FMPy's native logger proxy pointing at its freed callback:
    the next FMU on FMPy's default callbacks crashed (SIGSEGV) on its first log message.
    Run in a child process, which a crash would kill."""
    proc = subprocess.run(
        [sys.executable, "-c", _AFTER_ADAPTERS, str(cache.plant_fmu(2))],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("refused")


def _adapter(fmi, interface, name="p"):
    from dmeda_ctrl.fmu.adapter import FMUAdapter
    from dmeda_ctrl.fmu.reader import open_fmu

    return FMUAdapter(open_fmu(cache.plant_fmu(fmi, interface.lower()), interface), name)


def _initialised(fmi, interface, inputs):
    a = _adapter(fmi, interface)
    a.instantiate()
    a.set_values(inputs)
    a.enter_initialization(0.0, None, None)
    a.exit_initialization()
    return a


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("interface", ["CS", "ME"])
def test_the_constructor_returns_the_adapter_of_the_fmus_version_and_interface(fmi, interface):
    """``FMUAdapter(handle, name)`` is the class of (version, interface), an FMUAdapter, with
    the calls of its interface only."""
    from dmeda_ctrl.fmu import adapter as ad

    a = _adapter(fmi, interface)
    expected = {
        (2, "CS"): ad.FMI2CoSimulationAdapter,
        (2, "ME"): ad.FMI2ModelExchangeAdapter,
        (3, "CS"): ad.FMI3CoSimulationAdapter,
        (3, "ME"): ad.FMI3ModelExchangeAdapter,
    }[fmi, interface]
    assert type(a) is expected and isinstance(a, ad.FMUAdapter)
    assert (a.fmi3, a.interface, a.name) == (fmi == 3, interface, "p")
    assert hasattr(a, "do_step") == (interface == "CS")
    assert hasattr(a, "event_iteration") == (interface == "ME")
    assert a.n_states == (5 if interface == "ME" else 0)
    assert type(ad.adapter_for(a.handle, "q")) is expected


def test_an_adapter_class_refuses_an_fmu_of_another_version_or_interface():
    from dmeda_ctrl.errors import FMUError
    from dmeda_ctrl.fmu.adapter import FMI3ModelExchangeAdapter

    handle = _adapter(2, "CS").handle
    with pytest.raises(FMUError, match=r"FMI3ModelExchangeAdapter runs FMI 3 ME FMUs, not FMI 2 CS"):
        FMI3ModelExchangeAdapter(handle, "p")


def test_model_exchange_derivatives_of_both_versions_are_the_kinematics():
    """FMI 2 (``fmi2GetDerivatives``) and FMI 3 (``fmi3GetContinuousStateDerivatives``) give
    the same ẋ, and its kinematic rows are the closed form ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω
    (1e-12)."""
    x = np.array([0.1, 0.2, 0.7, 0.5, 0.3])
    rows = []
    for fmi in (2, 3):
        a = _initialised(fmi, "ME", {"tau_r": 0.3, "tau_l": -0.1})
        a.set_time(0.2)
        a.set_states(x)
        rows.append(a.get_derivatives().copy())
        assert np.array_equal(a.get_states(), x) and not a.completed_step()
        assert a.event_iteration().terminate is False
        a.close()
    assert np.max(np.abs(rows[0] - rows[1])) < 1e-12
    closed = [x[3] * np.cos(x[2]), x[3] * np.sin(x[2]), x[4]]
    assert np.max(np.abs(rows[0][:3] - closed)) < 1e-12
    assert abs(rows[0][3]) > 1e-3 and abs(rows[0][4]) > 1e-3  # the torques drive v and ω


def test_the_fused_co_simulation_stepper_is_do_step_then_get():
    """``cs_stepper`` (FMI 2: one fused closure; FMI 3: the generic one) reads the same bits as
    ``do_step`` + a getter on a second instance, and both versions agree (1e-12)."""
    outs = ["x", "y", "theta", "v", "omega"]
    stepped = []
    for fmi in (2, 3):
        a = _initialised(fmi, "CS", {"tau_r": 0.3, "tau_l": -0.1})
        b = _initialised(fmi, "CS", {"tau_r": 0.3, "tau_l": -0.1})
        ba, bb = a.buffer(outs), b.buffer(outs)
        fused, read = a.cs_stepper(ba), b.getter(bb)
        for k in range(20):
            fused(k, k * 1e-3, 1e-3)
            b.do_step(k * 1e-3, 1e-3)
            read()
        assert np.array_equal(ba.view, bb.view) and b.time == pytest.approx(0.02, abs=1e-15)
        assert ba.view[4] != 0.0  # the torques turned the robot
        stepped.append(ba.view.copy())
        a.close()
        b.close()
    assert np.max(np.abs(stepped[0] - stepped[1])) < 1e-12


def test_no_adapter_method_branches_on_the_fmi_version_or_the_interface():
    """The version and interface classes hold what differs: an ``if`` (statement or
    expression) on ``fmi3``/``fmi_major``/``fmi_version``/``interface``/``prefix`` appears only
    where the class is chosen (:func:`adapter_kind`) and where a class refuses an FMU of
    another kind (``AdapterBase.__init__``)."""
    import ast
    import inspect

    from dmeda_ctrl.fmu import adapter, adapter_base, adapter_cs, adapter_fmi2, adapter_fmi3, adapter_me

    keys = {"fmi3", "fmi_major", "fmi_version", "interface", "prefix"}
    allowed = {("adapter_base", "adapter_kind"), ("adapter_base", "__init__")}
    found = []
    for module in (adapter, adapter_base, adapter_cs, adapter_fmi2, adapter_fmi3, adapter_me):
        short = module.__name__.rsplit(".", 1)[1]
        for fn in ast.walk(ast.parse(inspect.getsource(module))):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef) or (short, fn.name) in allowed:
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.If | ast.IfExp | ast.While):
                    names = {n.attr for n in ast.walk(node.test) if isinstance(n, ast.Attribute)}
                    if names & keys:
                        found.append(f"{short}.{fn.name}:{node.lineno}")
    assert found == []
