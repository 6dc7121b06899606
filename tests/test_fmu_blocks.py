"""dmeda_ctrl.fmu.blocks: an FMU instance as a block — its ports from the model description,
checked parameters and starts, and the Dahlquist Reference FMU (x' = −k x) run through both
interfaces against the closed forms of its solvers."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.blocks import FMUBlock, Port
from dmeda_ctrl.fmu.system import System


def _dahlquist(interface: str) -> FMUBlock:
    return FMUBlock("d", cache.reference_fmu("Dahlquist", 3), interface=interface)


def test_ports_come_from_the_model_description():
    block = _dahlquist("ME")
    assert block.kind == "fmu-ME" and block.default_step == 0.1
    assert block.variables["x"] == Port("x", "Float64", (), "output", "continuous")
    assert block.variables["k"].causality == "parameter" and block.info["k"].start == 1.0
    assert Port("y", shape=(2, 3)).size == 6 and Port("z").size == 1


def test_parameters_and_starts_are_checked_before_the_run():
    block = _dahlquist("ME")
    with pytest.raises(FMUInputError, match="parameter d.k: expected a number, got 'x'"):
        block.set_parameter("k", "x")
    with pytest.raises(FMUInputError, match=r"parameter d.x: not a parameter \(causality output"):
        block.set_parameter("x", 2.0)
    with pytest.raises(FMUInputError, match=r"parameter d.kk: d has no variable 'kk'; did you mean 'k'\?"):
        block.set_parameter("kk", 1.0)
    with pytest.raises(FMUInputError, match=r"start value d.xx: d has no variable 'xx'; did you mean 'x'\?"):
        block.set_start("xx", 1.0)


def test_model_exchange_through_the_master_rk4():
    """k = 2, x0 = 2: one master RK4 step per communication step h = 0.1, so
    x(1) = 2 R(−0.2)¹⁰ with R the RK4 amplification (1e-12)."""
    block = _dahlquist("ME")
    block.set_parameter("k", 2.0)
    block.set_start("x", 2.0)
    with System([block], []) as system:
        res = system.run(1.0, 0.1)
    z = -0.2
    r = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    np.testing.assert_allclose(res.outputs["d.x"], 2.0 * r ** np.arange(11), rtol=1e-12)
    assert res.meta["solver"] == "rk4"


def test_co_simulation_runs_the_fmus_own_euler_steps():
    """The Reference FMU's CS interface takes forward-Euler steps of its 0.1 s: x_k = 0.9^k."""
    with System([_dahlquist("CS")], []) as system:
        res = system.run(1.0, 0.1)
    np.testing.assert_allclose(res.outputs["d.x"], 0.9 ** np.arange(11), rtol=1e-12)
