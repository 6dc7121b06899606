"""The native chunk driver against the ``mapaccum`` chunk it replaces, and its fallbacks.

Both run the same generated code of one RK4 step, so the records must agree to the last
bit (tolerance 0); the extremes (max, min, sum over a chunk) to 1e-12 relative (the sum's
order may differ).  The CasADi virtual machine (``compile=False``) is a third path, equal
up to rounding (1e-12).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dmeda_ctrl.config import Config, DynamicGains
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models import chunk_build, fixed_step
from dmeda_ctrl.models import native_chunk as nc
from dmeda_ctrl.models.fixed_step import fixed_step_simulator, initial_state
from dmeda_ctrl.models.reference import circle_reference, reference_from_table
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop


def _delay_config() -> Config:
    return Config(dynamic=DynamicGains(kv=5.0, komega=5.0))


LOOPS = {
    "plain": lambda: closed_loop(Config(), "line", "constant"),
    "torque-delay": lambda: closed_loop(
        _delay_config(), "line", "constant", options=ClosedLoopOptions(delay=0.01, eso_input="applied")
    ),
    "table": lambda: closed_loop(  # the reference is a CasADi interpolant called from SX
        Config(), reference_from_table(circle_reference().to_table(np.linspace(0.0, 20.0, 401))), "constant"
    ),
    "command-delay": lambda: closed_loop(
        _delay_config(), "line", "constant", options=ClosedLoopOptions(delay=0.01, delay_signal="command")
    ),
}


def _runs(sim, run, loop, params, n_chunks, rng):
    """Run *n_chunks* chunks of ``len(params)`` runs side by side through *run*."""
    r, m = len(params), sim.steps_per_chunk
    x = np.stack([initial_state(loop, sim, loop.x0(), p) for p in params])
    x_next = np.empty_like(x)
    p = np.ascontiguousarray(params)
    out: dict[str, list[np.ndarray]] = {name: [] for name, _ in sim.groups}
    ext = []
    for c in range(n_chunks):
        times = loop.t0 + sim.dt * np.arange(c * m, (c + 1) * m, dtype=float)
        noise = rng.uniform(-0.01, 0.01, size=(r * m, 2))
        records = [np.empty((r * m, w)) for _, w in sim.groups]
        extremes = np.empty((3 * r, sim.n_record))
        run(x, times, p, noise, x_next, records, extremes)
        x, x_next = x_next, x
        for (name, _), rec in zip(sim.groups, records):
            out[name].append(rec.copy())
        ext.append(extremes.copy())
    return {k: np.concatenate(v) for k, v in out.items()}, np.concatenate(ext), x.copy()


@pytest.mark.parametrize("name", sorted(LOOPS))
@pytest.mark.parametrize("runs", [1, 3])
def test_native_chunk_equals_the_mapaccum_chunk_bit_for_bit(name, runs):
    loop = LOOPS[name]()
    sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150)
    assert sim.native is not None and sim.compiled
    params = np.tile(loop.p0, (runs, 1))
    params[:, 0] *= np.linspace(0.9, 1.1, runs)  # distinct runs (first parameter scaled)
    native = _runs(sim, sim.evaluator(runs), loop, params, 3, np.random.default_rng(4))
    buf, evaluate = (sim.chunk if runs == 1 else sim.mapped(runs)).buffer()

    def casadi_run(x0, times, p, noise, x_last, records, extremes):
        for i, a in enumerate((x0, times, p, noise)):
            fixed_step.point(buf.set_arg, i, a)
        fixed_step.point(buf.set_res, 0, x_last)
        for i, r in enumerate(records):
            fixed_step.point(buf.set_res, i + 1, r)
        fixed_step.point(buf.set_res, len(records) + 1, extremes)
        evaluate()

    reference = _runs(sim, casadi_run, loop, params, 3, np.random.default_rng(4))
    for group in native[0]:
        np.testing.assert_array_equal(native[0][group], reference[0][group], err_msg=group)
    np.testing.assert_array_equal(native[2], reference[2])
    np.testing.assert_allclose(native[1], reference[1], rtol=1e-12, atol=1e-12)
    if runs > 1:  # the runs differ, so a mix-up of their offsets would show
        m = sim.steps_per_chunk
        assert not np.array_equal(native[0]["states"][m - 1], native[0]["states"][2 * m - 1])


def test_extremes_are_the_max_min_and_sum_of_the_recorded_states():
    loop = LOOPS["torque-delay"]()
    sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150)
    rec, ext, _ = _runs(sim, sim.evaluator(2), loop, np.tile(loop.p0, (2, 1)), 1, np.random.default_rng(0))
    m = sim.steps_per_chunk
    for r in range(2):
        states = rec["states"][r * m : (r + 1) * m]
        expected = np.stack([states.max(axis=0), states.min(axis=0), states.sum(axis=0)])
        np.testing.assert_allclose(ext[3 * r : 3 * r + 3], expected, rtol=1e-12, atol=1e-12)
    assert rec["applied"].shape == (2 * m, loop.delay_width)


def test_simulate_native_equals_the_virtual_machine():
    loop = closed_loop(Config(), "line", "constant", options=ClosedLoopOptions(noise=0.01))
    native = simulate(loop, 1.0, dt=2e-3, initial_offset=0.3, seed=3)
    vm = simulate(loop, 1.0, dt=2e-3, initial_offset=0.3, seed=3, compile=False)
    np.testing.assert_allclose(native.states, vm.states, rtol=1e-12, atol=1e-12)
    for name in ("refs", "commands", "torques", "xt", "errors"):
        np.testing.assert_allclose(getattr(native, name), getattr(vm, name), rtol=1e-12, atol=1e-12)
    assert native.metrics.position_error_rms == pytest.approx(vm.metrics.position_error_rms, rel=1e-12)


def test_a_failing_step_is_an_error(monkeypatch):
    loop = LOOPS["plain"]()
    sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150)
    native = sim.native
    broken = nc.NativeChunk(
        path=native.path,
        n_state=native.n_state,
        n_p=native.n_p,
        steps=native.steps,
        widths=native.widths,
        n_record=native.n_record,
        _function=lambda *args: 1,
    )
    m = sim.steps_per_chunk
    with pytest.raises(ModelError, match=r"native chunk sim_native_.*\.so failed \(code 1\)"):
        broken(1, np.zeros(sim.n_state), np.zeros(m), loop.p0, np.zeros((m, 2)), np.zeros(sim.n_state),
               [np.zeros((m, w)) for _, w in sim.groups], None)  # fmt: skip


def test_state_groups_must_precede_output_groups():
    loop = LOOPS["plain"]()
    step = chunk_build.record_step(loop, 2e-3, 0)
    groups = [nc.ChunkGroup("e", "y", 0, 3), nc.ChunkGroup("states", "x", 0, loop.n_states)]
    with pytest.raises(ModelError, match="state groups come before the output groups"):
        nc.chunk_source(step, groups, loop.n_states)


def test_the_casadi_chunk_of_a_native_simulator_is_built_on_demand():
    loop = LOOPS["plain"]()
    sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chunk = sim.chunk
    assert chunk.numel_in(0) == sim.n_state and chunk.size2_in(1) == 150
    assert sim.chunk is chunk


def test_every_driver_recipe_names_the_driver_version(monkeypatch, tmp_path):
    """A library built from another version of the driver (another calling convention) must
    never be loaded under the same key: the driver digest is part of each recipe."""
    import hashlib

    from dmeda_ctrl.models import benchmark

    seen = []

    def capture(name, recipe, make_code, flags=(), directory=None):
        seen.append(recipe)
        return "no C compiler found"

    assert hashlib.sha256((nc._DRIVER + repr(nc.NATIVE_FLAGS)).encode()).hexdigest()[:16] == nc.DRIVER_DIGEST
    monkeypatch.setattr(chunk_build, "compile_source", capture)
    monkeypatch.setattr(benchmark, "compile_source", capture)
    loop = LOOPS["plain"]()
    assert chunk_build._native_chunk(loop, 2e-3, 0, 150, "recipe", str(tmp_path)) is None
    assert benchmark._plain_native(loop, 2e-3, 150) is None
    assert len(seen) == 2 and all(nc.DRIVER_DIGEST in r for r in seen)


def test_arrays_that_do_not_fit_are_refused_before_the_driver_writes():
    """The driver writes through raw pointers: a short, strided or non-float64 array, or a
    step count beyond M, is a ModelError, never memory corruption."""
    loop = LOOPS["plain"]()
    sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=150)
    m = sim.steps_per_chunk
    args = [np.zeros(sim.n_state), np.zeros(m), loop.p0.copy(), np.zeros((m, 2)), np.zeros(sim.n_state)]
    records = [np.zeros((m, w)) for _, w in sim.groups]
    ext = np.zeros((3, sim.n_record))
    sim.native(1, *args, records, ext)  # fits
    bad = [
        ({"x0": np.zeros(sim.n_state - 1)}, "array 0 must be contiguous float64 with >= 9 entries"),
        ({"noise": np.zeros((m, 4))[:, ::2]}, "array 3 must be contiguous"),
        ({"x_last": np.zeros(sim.n_state, dtype=np.float32)}, "array 4 must be"),
        ({"record": np.zeros((m - 1, records[0].shape[1]))}, "array 5 must be"),
        ({"extremes": np.zeros(3)}, r"array \d+ must be"),
    ]
    names = ["x0", "times", "p", "noise", "x_last"]
    for change, match in bad:
        a, r, e = list(args), list(records), ext
        for key, value in change.items():
            if key in names:
                a[names.index(key)] = value
            elif key == "record":
                r[0] = value
            else:
                e = value
        with pytest.raises(ModelError, match=match):
            sim.native(1, *a, r, e)
    with pytest.raises(ModelError, match="do not fit"):
        sim.native(1, *args, records, ext, steps=m + 1)
    with pytest.raises(ModelError, match="do not fit"):
        sim.native(1, *args, records[:-1], ext)
