"""Tests of dmeda_ctrl/fmu/adapter.py."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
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


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("interface", ["CS", "ME"])
def test_the_constructor_returns_the_adapter_of_the_fmus_version_and_interface(fmi, interface):
    """``FMUAdapter(handle, name)`` is the class of (version, interface), an FMUAdapter, with
    the calls of its interface only."""
    from dmeda_ctrl.fmu import adapter as ad

    a = cache.plant_adapter(fmi, interface)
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
