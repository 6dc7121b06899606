"""Co-simulation master (``dmeda_ctrl/fmu/master.py``): cross-checks found by mutation testing.

The name mapping and input checks are exact unit tests; :func:`check_divergence` is fed
native runs with one sample corrupted; explicit start states and the documented defaults
(duration, step, CVODE tolerance) are cross-checked against the native closed loop.
"""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError, FMUInputError, ModelError
from dmeda_ctrl.fmu.master import CANONICAL_NAMES, check_divergence, cosimulate, resolve_mapping
from dmeda_ctrl.models.simulate import simulate


@pytest.fixture(scope="module")
def line_run():
    """Native RK4 run of the line loop (6 s: the reference travels 3 m)."""
    loop = cache.closed_loop("line")
    return loop, simulate(loop, 6.0, 2e-3, method="rk4")


def test_resolve_mapping_is_identity_plus_overrides():
    full = resolve_mapping(None)
    assert list(full) == list(CANONICAL_NAMES) and len(full) == 23
    assert all(k == v for k, v in full.items())
    mapped = resolve_mapping({"x": "pos_x", "mass": "m"})
    assert mapped["x"] == "pos_x" and mapped["mass"] == "m"
    assert {k: v for k, v in mapped.items() if k not in ("x", "mass")} == {
        k: k for k in CANONICAL_NAMES if k not in ("x", "mass")
    }
    for bad in ("", 5, None):
        with pytest.raises(FMUInputError, match="mapping for 'theta' must be a non-empty string"):
            resolve_mapping({"theta": bad})


def test_x0_and_p_sizes_are_checked_before_the_fmu_is_opened(tmp_path):
    loop = cache.closed_loop("line")
    missing = tmp_path / "none.fmu"  # never opened: the size check comes first
    with pytest.raises(ModelError, match=f"x0 needs {loop.n_states} and p {loop.p0.size} values"):
        cosimulate(missing, loop, duration=0.1, x0=np.zeros(loop.n_states + 1))
    with pytest.raises(ModelError, match="x0 needs"):
        cosimulate(missing, loop, duration=0.1, p=np.r_[loop.p0, 1.0])
    with pytest.raises(FMUInputError, match=r"step \(0.5 s\) must not exceed the duration \(0.1 s\)"):
        cosimulate(missing, loop, duration=0.1, step=0.5)
    with pytest.raises(FMUInputError, match="coupling must be one of"):
        cosimulate(missing, loop, duration=0.1, coupling="euler")
    from dmeda_ctrl.models.closed_loop import ClosedLoopOptions, closed_loop

    delayed = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.05))
    with pytest.raises(ModelError, match="does not model actuation delay"):
        cosimulate(missing, delayed, duration=0.1)


def test_the_plant_fmu_is_closed_after_the_run():
    """No extraction folder of the plant FMU is left behind (without waiting for the GC)."""
    import gc
    import os
    import tempfile
    from pathlib import Path

    from dmeda_ctrl.fmu.reader import TEMP_PREFIX

    def folders():
        return set(Path(tempfile.gettempdir()).glob(f"{TEMP_PREFIX}{os.getpid()}_*"))

    loop = cache.closed_loop("line")
    before = folders()
    gc.disable()
    try:
        res = cosimulate(cache.plant_fmu(2), loop, duration=0.01, step=1e-3)
        assert folders() == before
    finally:
        gc.enable()
    assert res.t.size == 11


def test_one_step_run_with_step_equal_to_the_duration():
    """step == duration is allowed: one communication step, equal to the native RK4 step (stage)."""
    loop = cache.closed_loop("line")
    res = cosimulate(cache.plant_fmu(3), loop, duration=2e-3, step=2e-3, coupling="stage")
    native = simulate(loop, 4e-3, 2e-3, method="rk4")  # the native path needs dt < duration
    assert res.t.tolist() == [0.0, 2e-3] and res.meta["steps"] == 1
    assert np.max(np.abs(res.states - native.states[:2])) < 1e-12


def test_check_divergence_accepts_a_native_run_and_uses_its_whole_duration(line_run):
    """A run that tracks the line for 6 s (3 m) passes; the box spans the whole run, not one step."""
    loop, res = line_run
    check_divergence(loop, res.t, res.states, loop.p0)
    assert res.states[-1, 0] > 2.9  # m: far beyond a one-step box plus the 1 m margin


def test_check_divergence_checks_the_first_and_the_second_sample(line_run):
    loop, res = line_run
    t, states = res.t[:2], res.states[:2].copy()
    other = loop.n_core - 1  # a controller/observer state (not pose or velocity)
    assert loop.states.names[other] not in ("x", "y", "theta", "v", "omega")
    check_divergence(loop, t, states, loop.p0)
    for k in (0, 1):
        bad = states.copy()
        bad[k, other] = np.nan
        with pytest.raises(DivergenceError, match="non-finite") as err:
            check_divergence(loop, t, bad, loop.p0)
        assert err.value.t == pytest.approx(t[k], abs=0)


def test_check_divergence_speed_bound_comes_from_the_first_sample(line_run):
    """The speed bound is 10 x max(|v_r|, |v(t0)|) + margin with v(t0) of the *first* sample."""
    loop, res = line_run
    t, states = res.t[:2], res.states[:2].copy()
    states[1, loop.states.index("v")] = 1e3  # m/s
    with pytest.raises(DivergenceError, match=r"speed \|v\|") as err:
        check_divergence(loop, t, states, loop.p0)
    assert err.value.t == pytest.approx(t[1], abs=0)


def test_explicit_x0_is_the_start_of_plant_and_controller():
    """An off-reference start: stage coupling equals the native RK4 run from the same x0 (1e-10)."""
    loop = cache.closed_loop("line")
    x0 = loop.x0().copy()
    x0[1] += 0.05  # y [m]
    x0[2] += 0.1  # theta [rad]
    x0[loop.n_core - 1] += 0.01  # a controller/observer state
    res = cosimulate(cache.plant_fmu(3), loop, duration=0.3, step=1e-3, coupling="stage", x0=x0)
    native = simulate(loop, 0.3, 1e-3, method="rk4", x0=x0)
    assert np.array_equal(res.states[0], x0)
    assert np.max(np.abs(res.states - native.states)) < 1e-10
    assert res.meta["start_values_skipped"] == [] and res.meta["mapping"] == {}
    assert res.meta["duration"] == pytest.approx(0.3, rel=1e-12)


def test_defaults_duration_10_s_at_1_ms():
    """Defaults: 10 s at h = 1 ms (10 001 samples), tracking the circle like the native loop."""
    loop = cache.closed_loop("circle")
    res = cosimulate(cache.plant_fmu(2), loop)
    assert res.t.size == 10001 and res.t[-1] == pytest.approx(10.0, rel=1e-12)
    assert res.meta["step"] == 1e-3 and res.meta["duration"] == pytest.approx(10.0, rel=1e-12)
    assert res.metrics.position_error_max < 1e-3


def test_cvode_default_tolerance():
    """CVODE at its default rtol 1e-6 vs RK4 on the same held torques (h = 10 ms, 1 s).

    RK4 at 10 ms is within 3e-8 of CVODE at rtol 1e-11 here; CVODE restarts at every
    communication step, so at rtol 1e-6 it is 1.1e-3 away (at rtol 1: 2.6e-3).
    """
    loop = cache.closed_loop("circle")
    a = cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=1e-2, solver="rk4")
    b = cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=1e-2, solver="cvode")
    assert b.meta["solver"] == "cvode"
    assert np.max(np.abs(a.states[:, :5] - b.states[:, :5])) < 1.5e-3


def test_check_divergence_box_spans_the_run_from_a_late_start():
    """A planned reference starting at t0 = 5 s (20 m in 40 s): a 2 s run may roam its first 1 m.

    The box covers the reference over [t0, t0 + 2 s] (x in [0, 1] m, bound 5 x 1 + 1 = 6 m):
    a jump to x = 10 m (on the reference's later part, 9 m outside the box) is a divergence.
    """
    from dmeda_ctrl.models.closed_loop import closed_loop
    from dmeda_ctrl.models.reference import table_reference

    tt = np.linspace(5.0, 45.0, 401)
    n = tt.size
    ref = table_reference(tt, 0.5 * (tt - 5.0), np.zeros(n), np.zeros(n), np.full(n, 0.5), np.zeros(n))
    loop = closed_loop(reference=ref)
    assert loop.t0 == 5.0
    t = 5.0 + np.arange(201) * 1e-2
    states = np.tile(loop.x0(), (t.size, 1))
    states[:, 0] = 0.5 * (t - 5.0)  # on the reference
    check_divergence(loop, t, states, loop.p0)
    states[-1, 0] = 10.0
    with pytest.raises(DivergenceError, match=r"position 9 m away from the reference \(bound 6 m\)"):
        check_divergence(loop, t, states, loop.p0)
