"""Tests of dmeda_ctrl/fmu/adapter_cs.py."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest


def test_the_fused_co_simulation_stepper_is_do_step_then_get():
    """``cs_stepper`` (FMI 2: one fused closure; FMI 3: the generic one) reads the same bits as
    ``do_step`` + a getter on a second instance, and both versions agree (1e-12)."""
    outs = ["x", "y", "theta", "v", "omega"]
    stepped = []
    for fmi in (2, 3):
        a = cache.plant_adapter(fmi, "CS", inputs={"tau_r": 0.3, "tau_l": -0.1})
        b = cache.plant_adapter(fmi, "CS", inputs={"tau_r": 0.3, "tau_l": -0.1})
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


def test_the_fused_stepper_keeps_the_time_and_record_time_sets_it():
    """After fused steps the adapter's time is the last step's t + h, as after ``do_step``
    (FMI 2's fused closure and FMI 3's generic one, exactly); ``record_time`` (the compiled
    loop's) sets it without stepping the FMU (the outputs unchanged)."""
    for fmi in (2, 3):
        a = cache.plant_adapter(fmi, "CS", inputs={"tau_r": 0.3, "tau_l": -0.1})
        buf = a.buffer(["x", "v"])
        fused = a.cs_stepper(buf)
        for k in range(5):
            fused(k, k * 1e-3, 1e-3)
        assert a.time == 4 * 1e-3 + 1e-3
        before = buf.view.copy()
        a.record_time(0.25)
        assert a.time == 0.25
        a.getter(buf)()
        assert np.array_equal(buf.view, before)
        a.close()
