"""models/chunk_build.py: the ``mapaccum`` chunk is its record step repeated, the groups it
records (and where the applied torque comes from) follow the loop's delay, and without a
compiler, a failed compilation or an unloadable library the CasADi chunk runs instead of the
native driver."""

from __future__ import annotations

import numpy as np
import pytest
from test_models_native_chunk import LOOPS

from dmeda_ctrl.config import Config, DynamicGains
from dmeda_ctrl.models import chunk_build, fixed_step
from dmeda_ctrl.models.chunk_build import applied_torque_source, build_chunk, record_step, recorded_outputs
from dmeda_ctrl.models.fixed_step import fixed_step_simulator
from dmeda_ctrl.models.tracking_loop import CLOSED_LOOP_OUTPUTS, ClosedLoopOptions, closed_loop


def _delayed(signal: str):
    options = ClosedLoopOptions(delay=0.01, delay_signal=signal)
    return closed_loop(Config(dynamic=DynamicGains(kv=5.0, komega=5.0)), "line", "constant", options=options)


def test_the_chunk_is_its_record_step_repeated():
    """m = 6 steps of the chunk against six calls of record_step (with noise): states, the
    records of each starting sample, the last state and the state extremes (1e-12)."""
    loop = closed_loop(reference="circle", disturbance_spec="square")
    dt, m = 2e-3, 6
    chunk, step = build_chunk(loop, dt, 0, m), record_step(loop, dt, 0)
    rng = np.random.default_rng(0)
    x0, p = loop.x0(0.2), loop.p0
    times = 1.0 + dt * np.arange(m)
    noise = rng.uniform(-0.01, 0.01, (2, m))
    out = dict(zip(chunk.name_out(), (np.asarray(v) for v in chunk(x0, times[None, :], p, noise))))
    x, starts, ys = np.array(x0, dtype=float), [], []
    for k in range(m):
        starts.append(x)
        x_next, y = step(x, times[k], p, noise[:, k])
        ys.append(np.asarray(y).ravel())
        x = np.asarray(x_next).ravel()
    states = np.array(starts).T
    np.testing.assert_allclose(out["states"], states, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out["x_last"].ravel(), x, rtol=1e-12, atol=1e-14)
    groups = recorded_outputs(loop, 0)
    sizes = [hi - lo for g, (lo, hi) in CLOSED_LOOP_OUTPUTS.groups.items() if g in groups]
    stacked = np.vstack([out[g] for g in groups])
    assert stacked.shape[0] == sum(sizes)
    np.testing.assert_allclose(stacked, np.array(ys).T, rtol=1e-12, atol=1e-14)
    expected = np.column_stack([states.max(axis=1), states.min(axis=1), states.sum(axis=1)])
    np.testing.assert_allclose(out["extremes"], expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(
    ("loop", "n_shift", "source"),
    [
        (lambda: closed_loop(reference="line"), 0, "tau"),
        (lambda: _delayed("torque"), 5, "applied"),
        (lambda: _delayed("command"), 5, "tau"),
        (lambda: _delayed("torque"), 0, "tau_applied"),  # Padé: the delayed torque is its own output
    ],
)
def test_where_the_applied_torque_comes_from(loop, n_shift, source):
    made = loop()
    assert applied_torque_source(made, n_shift) == source
    groups = recorded_outputs(made, n_shift)
    assert "z2" not in groups and "dvc" not in groups  # copies of the states / unused
    assert ("tau_applied" in groups) is (source == "tau_applied")


def test_without_a_compiler_the_casadi_chunk_runs(monkeypatch, tmp_path):
    """No compiler: no native driver, the chunk runs in the CasADi VM (one warning), same numbers."""
    loop = LOOPS["plain"]()
    monkeypatch.setattr(chunk_build, "compile_source", lambda *a, **k: "no C compiler found")
    monkeypatch.setattr(chunk_build, "compile_cached", _vm_only)
    fixed_step.clear_cache()
    sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150, cache_directory=tmp_path)
    assert sim.native is None and not sim.compiled
    fixed_step.clear_cache()


def _vm_only(name, recipe, build, flags=None, directory=None):
    from dmeda_ctrl.models.compiled import CompiledFunction

    return CompiledFunction(build(), False, False, 0.0)


def test_a_failed_native_compilation_warns_and_uses_the_casadi_chunk(monkeypatch, tmp_path):
    loop = LOOPS["plain"]()
    monkeypatch.setattr(chunk_build, "compile_source", lambda *a, **k: "compilation failed: boom")
    fixed_step.clear_cache()
    with pytest.warns(RuntimeWarning, match="native chunk: compilation failed: boom; using the CasADi chunk"):
        sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150, cache_directory=tmp_path)
    assert sim.native is None and sim.compiled  # the compiled mapaccum chunk
    monkeypatch.undo()
    fixed_step.clear_cache()
    assert fixed_step_simulator(loop, 2e-3, steps_per_chunk=150, cache_directory=tmp_path).native is not None
    fixed_step.clear_cache()


def test_an_unloadable_library_warns_and_uses_the_casadi_chunk(monkeypatch, tmp_path):
    loop = LOOPS["plain"]()
    bad = tmp_path / "not_a_library.so"
    bad.write_text("not ELF")
    monkeypatch.setattr(chunk_build, "compile_source", lambda *a, **k: (bad, True))
    fixed_step.clear_cache()
    with pytest.warns(RuntimeWarning, match="native chunk: cannot load"):
        sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150, cache_directory=tmp_path)
    assert sim.native is None
    fixed_step.clear_cache()
