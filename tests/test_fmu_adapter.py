"""Tests of dmeda_ctrl/fmu/adapter.py."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py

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
