"""The generated C compiled and called through ctypes against the toolbox's own step over 10^4
steps: bitwise in double, bitwise to the float32 emulation and within FLOAT_BOUND in float."""

from __future__ import annotations

import runpy
import shutil
from pathlib import Path

import numpy as np
import pytest

from dmeda_ctrl.models.codegen_c import generate_c
from dmeda_ctrl.models.codegen_run import FLOAT_BOUND, excitation, load_c, ulp_distance, verify_c
from dmeda_ctrl.models.discrete_control import discretise

MODEL = Path(__file__).resolve().parent / "fixtures" / "codegen" / "msd_model.py"
pytestmark = pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler"
)

CASES = {
    "zoh-predictive": dict(method="zoh", form="predictive"),
    "tustin-current": dict(method="tustin", form="current"),
    "limits-delay": dict(
        method="zoh", form="current", u_min=-5.0, u_max=5.0, rate_limit=100.0, delay_samples=2
    ),
    "euler-no-aw": dict(method="euler", u_min=-3.0, u_max=3.0, anti_windup=False),
}


@pytest.fixture(scope="module")
def loop():
    return runpy.run_path(str(MODEL))["msd_loop"]()


@pytest.mark.parametrize("case", sorted(CASES))
def test_double_is_bitwise_the_toolbox_step(loop, tmp_path, case):
    """10^4 steps: u and the final state equal CasADi's evaluation of ctrl_step bit for bit."""
    c = discretise(loop, 1e-3, **CASES[case])
    compiled = load_c(generate_c(c, "double"), tmp_path)
    y, r = excitation(10_000)
    u_ref, states = c.run(y, r)
    u, last = compiled.run(y, r)
    np.testing.assert_array_equal(u, u_ref)
    np.testing.assert_array_equal(last, states[-1])
    assert np.max(np.abs(u)) > 1.0  # the excitation exercises the controller
    v = verify_c(c, compiled)
    assert v.passed and v.bitwise and v.max_ulp == 0.0 and v.max_abs_error == 0.0


@pytest.mark.parametrize("case", ["zoh-predictive", "limits-delay"])
def test_float_is_bitwise_the_float32_emulation_and_within_the_bound(loop, tmp_path, case):
    c = discretise(loop, 1e-3, **CASES[case])
    compiled = load_c(generate_c(c, "float"), tmp_path)
    assert compiled.dtype is np.float32 and compiled.init().nbytes == 4 * c.n_state
    v = verify_c(c, compiled, steps=10_000)
    assert v.bitwise and v.max_ulp == 0.0
    assert 0.0 < v.relative_error <= FLOAT_BOUND and v.passed  # float differs from double, within the bound


def test_ulp_distance_and_a_mismatch_is_reported(loop, tmp_path):
    a = np.array([1.0, -1.0, 0.0])
    b = np.array([np.nextafter(1.0, 2.0), np.nextafter(-1.0, -2.0), -0.0])
    np.testing.assert_array_equal(ulp_distance(a, b), [1.0, 1.0, 0.0])
    assert ulp_distance(np.float32([1.0]), np.nextafter(np.float32([1.0]), np.float32(2)))[0] == 1.0
    c = discretise(loop, 1e-3)
    other = discretise(loop, 1e-3, "tustin")
    v = verify_c(c, load_c(generate_c(other, "double"), tmp_path), steps=500)
    assert not v.passed and not v.bitwise and v.max_ulp > 0


def test_timed_loop_reports_a_positive_duration(loop, tmp_path):
    compiled = load_c(generate_c(discretise(loop, 1e-3), "double"), tmp_path)
    ns = compiled.ns_per_call(20_000, repeats=1)
    assert 0.0 < ns < 1e6


def test_init_writes_the_initial_state_and_state_size_is_in_bytes(loop, tmp_path):
    c = discretise(loop, 1e-3, rate_limit=20.0, initial_state=[0.25, -1.5, 3.0e-7, 0.125])
    for precision, width in (("double", 8), ("float", 4)):
        compiled = load_c(generate_c(c, precision), tmp_path)
        state = compiled.init()  # checks ctrl_state_size() == width * CTRL_NSTATE
        assert state.nbytes == width * 4
        np.testing.assert_array_equal(state, c.initial_state.astype(state.dtype))
