"""Tests of dmeda_ctrl/fmu/adapter_fmi2.py."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import pytest

from dmeda_ctrl.errors import FMUError


def test_each_adapter_gets_its_own_fmus_log_messages():
    """FMI 2: one process-wide logger that hands each message to the adapter whose key the FMU passes
    as its environment: a refused step's error carries the message of its own FMU, the other
    adapter's messages stay its own."""
    a = cache.plant_adapter(2, "CS", name="first", inputs={})
    b = cache.plant_adapter(2, "CS", name="second", inputs={})
    try:
        with pytest.raises(
            FMUError, match=r"^first \(plant_fmi2_cs\.fmu\): fmi2DoStep at t = 0 s returned Error: .*got 0$"
        ):
            a.do_step(0.0, 0.0)
        with pytest.raises(FMUError, match=r"^second .*returned Error: .*got -0.5$"):
            b.do_step(0.0, -0.5)
        assert [m[-5:] for m in a.messages] == ["got 0"] and [m[-8:] for m in b.messages] == ["got -0.5"]
        b.do_step(0.0, 1e-3)  # a refused step leaves the instance usable
        assert b.time == 1e-3
    finally:
        a.close()
        b.close()
