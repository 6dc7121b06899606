"""Parallel stepping (threads > 1): the waves of a Gauss–Seidel sequence, bitwise the numbers
of one thread under Jacobi and Gauss–Seidel, early stops, and the thread-count checks."""

from __future__ import annotations

import functools

import casadi as ca
import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError, LimitError
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.native import NativeBlock
from dmeda_ctrl.fmu.parallel import thread_control, waves
from dmeda_ctrl.fmu.system import System, SystemOptions


@functools.cache
def oscillator_fmu():
    """FMI 2 CS Van der Pol oscillator ``ẍ = (1 - x²) ẋ - x + u``, output ``y = x`` (no feedthrough)."""
    from dmeda_ctrl.fmu import export_model

    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 1)
    ode = ca.Function("ode", [x, u, p], [ca.vertcat(x[1], p[0] * (1 - x[0] ** 2) * x[1] - x[0] + u)])
    y = ca.Function("y", [x, u, p], [x[0]], ["x", "u", "p"], ["y"])
    return export_model(
        ode,
        cache.ROOT / "oscillator_fmi2_cs.fmu",
        fmi="2.0",
        interface="cs",
        states=["x", "v"],
        inputs=["u"],
        parameters=["mu"],
        outputs=y,
        start={"x": 1.0, "v": 0.0, "mu": 1.0},
        step=1e-4,
    ).path


def _ring(n: int = 4, **options) -> System:
    """*n* oscillators, each driven by the next one's position (x_{i+1} -> u_i), different mu."""
    blocks = [FMUBlock(f"o{i}", oscillator_fmu()) for i in range(n)]
    conns = [(f"o{(i + 1) % n}.y", f"o{i}.u") for i in range(n)]
    params = {f"o{i}.mu": 0.5 + 0.25 * i for i in range(n)}
    start = {f"o{i}.x": 1.0 + 0.1 * i for i in range(n)}
    return System(blocks, conns, params, start, options=SystemOptions(**options))


def test_gauss_seidel_waves_keep_the_sequence_reads():
    """b reads a (later wave); a reads c, so c may not advance before a pulled: same wave as a."""
    assert waves(["a", "b", "c"], {"b": {"a"}, "a": {"c"}}, True) == [[0, 2], [1]]
    # a chain read forwards is fully sequential; Jacobi is one wave
    assert waves(["a", "b", "c"], {"b": {"a"}, "c": {"b"}}, True) == [[0], [1], [2]]
    assert waves(["a", "b", "c"], {"b": {"a"}, "c": {"b"}}, False) == [[0, 1, 2]]


@functools.cache
def _runs(order: str, threads: int):
    with _ring(order=order, threads=threads) as system:
        return system.run(0.3, 0.01)


@pytest.mark.parametrize(("order", "widest"), [("jacobi", 4), ("gauss-seidel", 3)])
def test_threads_give_bitwise_the_numbers_of_one_thread(order, widest):
    """Four coupled oscillator FMUs, 0.3 s at 10 ms (100 internal RK4 steps each): every
    recorded value of threads = 2 and threads = 8 equals threads = 1 exactly. Threads in use:
    at most the widest wave (Jacobi: all 4; the Gauss–Seidel ring o0 <- o1 <- o2 <- o3 <- o0:
    o3 reads o0's new value, so the waves are {o0, o1, o2}, {o3})."""
    one = _runs(order, 1)
    assert one.meta["threads"] == 1 and _runs(order, 2).meta["threads"] == 2
    assert _runs(order, 8).meta["threads"] == widest
    # Jacobi and the Gauss-Seidel waves: the compiled loop's worker threads
    assert _runs(order, 2).meta["loop"] == "compiled"
    for threads in (2, 8):
        other = _runs(order, threads)
        assert other.outputs.keys() == one.outputs.keys()
        for key, values in one.outputs.items():
            assert np.array_equal(other.outputs[key], values), (threads, key)
    # the coupling is real: Jacobi and Gauss-Seidel differ (by O(h) of the coupling)
    other = _runs("gauss-seidel" if order == "jacobi" else "jacobi", 1)
    assert 0 < np.max(np.abs(other.outputs["o3.y"] - one.outputs["o3.y"])) < 1e-2


def test_an_fmu_stopping_in_a_parallel_step_ends_the_run_as_with_one_thread():
    """Stair requests termination at t = 9 s in a wave beside the oscillators: same end, same values."""
    results = []
    for threads in (1, 3):
        blocks = [FMUBlock("stair", cache.reference_fmu("Stair", 2))]
        blocks += [FMUBlock(f"o{i}", oscillator_fmu()) for i in range(2)]
        conns = [("o1.y", "o0.u"), ("o0.y", "o1.u")]
        with System(blocks, conns, options=SystemOptions(threads=threads)) as system:
            results.append(system.run(10.0, 0.5))
    one, three = results
    assert one.stopped is not None and one.stopped["kind"] == "terminate"
    assert three.stopped == one.stopped and np.array_equal(three.time, one.time)
    for key, values in one.outputs.items():
        assert np.array_equal(three.outputs[key], values), key


def test_the_compiled_threads_give_the_python_threads_numbers_and_end_with_the_run(monkeypatch):
    """The compiled loop's worker threads against the Python threads (DMEDA_FMU_COMPILED_LOOP=0),
    Jacobi, three threads for four FMUs (chunks of 2, 1, 1): the same values bitwise; the workers
    end with the run (the process's thread count back where it was)."""
    import os

    def count() -> int:
        return len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else 0

    before = count()
    compiled = _runs("jacobi", 3)
    assert compiled.meta["loop"] == "compiled" and compiled.meta["threads"] == 3
    assert count() == before
    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", "0")
    with _ring(order="jacobi", threads=3) as system:
        python = system.run(0.3, 0.01)
    assert python.meta["loop"].startswith("python") and python.meta["threads"] == 3
    for key, values in python.outputs.items():
        assert np.array_equal(compiled.outputs[key], values), key


def test_two_fmus_stopping_in_one_step_of_the_compiled_threads_end_it_where_it_began():
    """Two Stair FMUs request termination at t = 9 s in the same step, on two compiled threads:
    as with one thread, the step is not completed (the run ends at its start, 8.5 s); one
    stopping FMU ends it at 9 s."""
    stair = cache.reference_fmu("Stair", 2)
    ends = {}
    for n_stairs in (1, 2):
        for threads in (1, 2):
            # two threads: s0 and o0 on the caller's, the second Stair (or o1) on the worker
            blocks = [FMUBlock("s0", stair), FMUBlock("o0", oscillator_fmu())]
            blocks.append(FMUBlock("s1", stair) if n_stairs == 2 else FMUBlock("o1", oscillator_fmu()))
            with System(blocks, options=SystemOptions(threads=threads)) as system:
                res = system.run(10.0, 0.5)
            assert res.meta["loop"] == "compiled" and res.meta["threads"] == threads
            ends[n_stairs, threads] = (res.stopped["kind"], float(res.time[-1]))
    assert ends[1, 1] == ends[1, 2] == ("terminate", 9.0)
    # the one stopping FMU on the worker thread: the same end
    blocks = [FMUBlock("o0", oscillator_fmu()), FMUBlock("o1", oscillator_fmu()), FMUBlock("s1", stair)]
    with System(blocks, options=SystemOptions(threads=2)) as system:
        res = system.run(10.0, 0.5)
    assert (res.stopped["kind"], float(res.time[-1]), res.meta["threads"]) == ("terminate", 9.0, 2)
    assert ends[2, 1] == ends[2, 2] == ("terminate", 8.5)


def _stair_waves(stairs: int, threads: int, compiled: bool, monkeypatch):
    """Gauss–Seidel s0, s1, o0, o1 (o1 reads o0): two Stairs s0, s1 (waves {s0, s1, o0}, {o1}),
    or a Stair s0 and an oscillator s1 driving o0 (waves {s0, s1}, {o0}, {o1})."""
    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", "1" if compiled else "0")
    stair = cache.reference_fmu("Stair", 2)
    blocks = [FMUBlock("s0", stair), FMUBlock("s1", stair if stairs == 2 else oscillator_fmu())]
    blocks += [FMUBlock("o0", oscillator_fmu()), FMUBlock("o1", oscillator_fmu())]
    conns = [("o0.y", "o1.u")] + ([("s1.y", "o0.u")] if stairs == 1 else [])
    sources = {t.split(".")[0]: {f.split(".")[0]} for f, t in conns}
    assert waves(["s0", "s1", "o0", "o1"], sources, True) == (
        [[0, 1, 2], [3]] if stairs == 2 else [[0, 1], [2], [3]]
    )
    options = SystemOptions(order="gauss-seidel", threads=threads)
    with System(blocks, conns, options=options) as system:
        return system.run(10.0, 0.5)


@pytest.mark.parametrize("stairs", [1, 2])
def test_an_fmu_stopping_in_a_gauss_seidel_wave_of_the_compiled_threads(stairs, monkeypatch):
    """A Stair requests termination at t = 9 s in the first wave on two compiled threads: the
    later waves (o1, and o0 when it reads s1) still complete the step, and the run ends at 9 s with bitwise
    the values of one thread and of the Python threads. Two Stairs stopping in the wave end the
    run at the step's start (8.5 s), as one thread does."""
    one = _stair_waves(stairs, 1, True, monkeypatch)
    two = _stair_waves(stairs, 2, True, monkeypatch)
    python = _stair_waves(stairs, 2, False, monkeypatch)
    assert (two.meta["loop"], two.meta["threads"]) == ("compiled", 2)
    assert python.meta["loop"].startswith("python") and python.meta["threads"] == 2
    assert one.stopped["kind"] == "terminate" and float(one.time[-1]) == (9.0 if stairs == 1 else 8.5)
    for other in (two, python):
        assert other.stopped == one.stopped and np.array_equal(other.time, one.time)
        for key, values in one.outputs.items():
            assert np.array_equal(other.outputs[key], values), key
    assert one.outputs["o1.y"][-1] != one.outputs["o1.y"][-2]  # o1 advanced in the last step


def test_threads_the_compiled_loop_cannot_start_are_an_error_naming_them(monkeypatch):
    """No worker thread could be started: FMUError naming how many, nothing left running."""
    from dmeda_ctrl.errors import FMUError
    from dmeda_ctrl.fmu import cloop

    real = cloop._library()

    class NoThreads:
        def __getattr__(self, name):
            return getattr(real, name)

        @staticmethod
        def dmeda_cloop_pool_new(*args):
            return None

    monkeypatch.setattr(cloop, "_library", lambda: NoThreads())
    with (
        _ring(order="jacobi", threads=2) as system,
        pytest.raises(FMUError, match="cannot start 1 worker thread to step the FMUs"),
    ):
        system.run(0.05, 0.01)


def test_only_co_simulation_fmus_go_to_the_threads():
    """A native block advances on the calling thread: two CS FMUs and a native integrator
    use two threads of eight, with bitwise the values of one thread."""
    x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function("integrator", [x, u, t, p], [x, u])
    runs = []
    for threads in (1, 8):
        blocks = [FMUBlock(f"o{i}", oscillator_fmu()) for i in range(2)]
        blocks.append(NativeBlock("acc", f, ["u"], ["y"], states=["x"], x0=[0.0]))
        conns = [("o1.y", "o0.u"), ("o0.y", "o1.u"), ("o0.y", "acc.u")]
        with System(blocks, conns, options=SystemOptions(threads=threads)) as system:
            runs.append(system.run(0.2, 0.01))
    assert runs[1].meta["threads"] == 2
    for key, values in runs[0].outputs.items():
        assert np.array_equal(runs[1].outputs[key], values), key
    assert runs[0].outputs["acc.y"][-1] > 0.1  # the native block integrated o0's position


def test_one_fmu_with_threads_keeps_the_compiled_loop():
    """Nothing to step concurrently: no pool, the compiled loop, the same values."""
    runs = []
    for threads in (1, 4):
        with System([FMUBlock("o", oscillator_fmu())], options=SystemOptions(threads=threads)) as system:
            runs.append(system.run(0.1, 0.01))
    assert [r.meta["threads"] for r in runs] == [1, 1] and runs[1].meta["loop"] == runs[0].meta["loop"]
    assert np.array_equal(runs[1].outputs["o.y"], runs[0].outputs["o.y"])


def test_thread_counts_are_checked():
    with pytest.raises(FMUInputError, match="threads must be an integer >= 1, got 0"):
        SystemOptions(threads=0)
    with pytest.raises(LimitError, match=r"threads = 65 needs 65 workers.*set DMEDA_MAX_WORKERS to raise it"):
        SystemOptions(threads=65)
    with pytest.raises(FMUInputError, match="coupling 'stage' integrates them as one system"):
        SystemOptions(threads=2, coupling="stage")


def test_thread_control_times_one_and_two_threads_of_hashing(monkeypatch):
    """The benchmarks' second-core control: four hashes of the data, two wall times."""
    import hashlib

    seen = []
    real = hashlib.sha256
    monkeypatch.setattr(hashlib, "sha256", lambda data: seen.append(len(data)) or real(data))
    one, two = thread_control(bytes(1 << 16))
    assert seen == [1 << 16] * 4  # twice on one thread, then once on each of two
    assert one > 0 and two > 0 and np.isfinite([one, two]).all()
