"""Tests of dmeda_ctrl/fmu/adapter_base.py."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import pytest

from dmeda_ctrl.errors import FMUError


def test_an_adapter_class_refuses_an_fmu_of_another_version_or_interface():
    """Built directly (not through ``FMUAdapter``), a version x interface class refuses an FMU
    of another kind before any FMI call: its calls would be the wrong ones."""
    from dmeda_ctrl.fmu.adapter import FMI3ModelExchangeAdapter

    handle = cache.plant_adapter(2, "CS").handle
    with pytest.raises(FMUError, match=r"FMI3ModelExchangeAdapter runs FMI 3 ME FMUs, not FMI 2 CS"):
        FMI3ModelExchangeAdapter(handle, "p")


def test_calls_before_instantiation_and_after_close_name_the_problem():
    """Before :meth:`instantiate` (and after :meth:`close`, which may be repeated) an FMI call
    raises naming the instance, not a ctypes error."""
    a = cache.plant_adapter(3, "CS", name="early")
    assert not a.instantiated
    with pytest.raises(FMUError, match=r"^early: the FMU is not instantiated$"):
        a.enter_initialization(0.0, None, None)
    a.instantiate()
    assert a.instantiated
    a.close()
    a.close()
    assert not a.instantiated
    with pytest.raises(FMUError, match=r"^early: the FMU is not instantiated$"):
        a.getter(a.buffer(["x"]))
