"""dmeda_ctrl.fmu.cloop: the compiled loop gives the Python loop's numbers bit for bit; its
worker pool gives the serial loop's."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.system import System, SystemOptions


def _chain(version=2, **options):
    ref = cache.reference_fmu
    blocks = [
        FMUBlock("vdp", ref("VanDerPol", version), interface="CS"),
        FMUBlock("ft1", ref("Feedthrough", version), interface="CS"),
        FMUBlock("ft2", ref("Feedthrough", version), interface="CS"),
    ]
    conns = [
        ("vdp.x0", "ft1.Float64_continuous_input"),
        ("ft1.Float64_continuous_output", "ft2.Float64_continuous_input"),
        ("vdp.x1", "ft2.Float64_discrete_input"),
    ]
    with System(blocks, conns, options=SystemOptions(**options)) as s:
        return s.run(0.7, 1e-3)  # 700 steps: two full chunks of 256 and a partial one


def _same(a, b):
    assert a.outputs.keys() == b.outputs.keys() and np.array_equal(a.time, b.time)
    for k in a.outputs:
        assert np.array_equal(a.outputs[k], b.outputs[k]), k


def test_compiled_chain_equals_the_python_loop_bitwise(monkeypatch):
    fast = _chain()
    assert fast.meta["loop"] == "compiled" and fast.complete and fast.time.size == 701
    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", "0")
    slow = _chain()
    assert slow.meta["loop"] == "python (DMEDA_FMU_COMPILED_LOOP=0)"
    _same(fast, slow)
    assert np.array_equal(fast.outputs["ft2.Float64_continuous_output"], fast.outputs["vdp.x0"])
    assert np.ptp(fast.outputs["vdp.x0"]) > 0.1


@pytest.mark.parametrize("env", ["1", "0"])
def test_terminate_request_stops_both_loops_alike(monkeypatch, env):
    """Stair (FMI 2 CS) asks to terminate at t = 9 s: the same rows and stop facts either way."""
    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", env)
    opts = SystemOptions(record=("m.counter",))
    with System([FMUBlock("m", cache.reference_fmu("Stair", 2), interface="CS")], options=opts) as s:
        res = s.run(12.0, 0.2)
    assert res.meta["loop"] == ("compiled" if env == "1" else "python (DMEDA_FMU_COMPILED_LOOP=0)")
    assert res.stopped["kind"] == "terminate" and res.time[-1] == pytest.approx(9.0, abs=1e-12)
    assert res.outputs["m.counter"][-1] == 10 and res.outputs["m.counter"][25] == 6


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("sequence", [(), ("ft2", "ft1", "vdp")])
def test_compiled_gauss_seidel_equals_the_python_loop_bitwise(monkeypatch, sequence, threads):
    """Gauss–Seidel (each block's inputs set just before its step), in both sequences, on one
    thread and on two: the sequence vdp, ft1, ft2 is three waves of one block (no pool), the
    sequence ft2, ft1, vdp one wave of three (each reads only later blocks: the pulls first,
    then the steps on the compiled threads), against the Python loop on one thread."""
    fast = _chain(order="gauss-seidel", sequence=sequence, threads=threads)
    assert fast.meta["loop"] == "compiled"
    assert fast.meta["threads"] == (threads if sequence else 1)
    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", "0")
    _same(fast, _chain(order="gauss-seidel", sequence=sequence))


def test_systems_the_compiled_loop_does_not_take_say_why():
    assert _chain(version=3).meta["loop"] == "python (vdp is not an FMI 2 Co-Simulation FMU)"
    ref = cache.reference_fmu("Feedthrough", 2)
    blocks = [FMUBlock("a", ref, interface="CS"), FMUBlock("b", ref, interface="CS")]
    with System(blocks, [("a.Boolean_output", "b.Boolean_input")]) as s:
        assert s.run(0.01, 1e-3).meta["loop"] == "python (a exchanges Boolean values)"


def test_a_grid_other_than_t0_plus_k_h_runs_in_python():
    """The C loop computes t = t0 + k h: a plan whose last point differs (a shortened last step) is refused."""
    from types import SimpleNamespace

    from dmeda_ctrl.fmu.cloop import why_not

    opts = SimpleNamespace(options=SystemOptions())
    grid = np.array([0.0, 0.3, 0.6, 0.9, 1.0])
    plan = SimpleNamespace(
        system=opts, t0=0.0, h=0.3, n=4, grid=grid, blocks=[], copies={}, loops=[], threads=1
    )
    assert why_not(plan) == "the communication points are not t0 + k h (a shortened last step)"
    plan.grid = 0.3 * np.arange(5)
    assert why_not(plan) is None  # (no blocks: nothing else to refuse)


def _mixed_fmu():
    """FMI 2 CS: ``y1 = u1`` (feedthrough), ``ẋ = u2``, ``y2 = x`` (u2 without feedthrough)."""
    import casadi as ca

    from dmeda_ctrl.fmu import export_model

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u", 2), ca.SX.sym("p", 0)
    ode = ca.Function("ode", [x, u, p], [u[1]])
    y = ca.Function("y", [x, u, p], [u[0], x], ["x", "u", "p"], ["y1", "y2"])
    path = cache.ROOT / "mixed_fmi2_cs.fmu"
    if not path.exists():
        export_model(
            ode, path, fmi="2.0", interface="cs", states=["x"], inputs=["u1", "u2"], outputs=y, step=1e-3
        )
    return path


def test_an_input_sent_again_after_its_later_source_compiled_and_in_python(monkeypatch):
    """A.y1 -> B.u (B: y = 3 + 0.5 u + t), B.y -> A.u2 (no feedthrough, but B comes after A):
    A steps with u2 = B.y(t_k) = 3 + t_k, so x_A(t_n) = Σ h (3 + t_k); compiled = Python bitwise."""
    from test_fmu_algebraic import gain_fmu

    def run():
        blocks = [FMUBlock("A", _mixed_fmu()), FMUBlock("B", gain_fmu())]
        conns = [("A.y1", "B.u"), ("B.y", "A.u2")]
        with System(blocks, conns, {"B.k": 0.5, "B.c": 3.0}) as s:
            return s.run(0.5, 0.05)

    fast = run()
    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", "0")
    slow = run()
    assert fast.meta["loop"] == "compiled" and slow.meta["loop"].startswith("python")
    _same(fast, slow)
    tk = fast.time
    expect = np.concatenate([[0.0], np.cumsum(0.05 * (3.0 + tk[:-1]))])
    np.testing.assert_allclose(fast.outputs["A.y2"], expect, rtol=0, atol=1e-12)


@pytest.mark.parametrize("env", ["1", "0"])
def test_both_loops_leave_the_adapters_at_the_end_time(monkeypatch, env):
    """The compiled loop records the time it reached (``record_time``); the Python loop's fused
    FMI 2 steps keep it: every adapter ends at the stop time (1e-12)."""
    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", env)
    ref = cache.reference_fmu
    blocks = [
        FMUBlock("vdp", ref("VanDerPol", 2), interface="CS"),
        FMUBlock("d", ref("Dahlquist", 2), interface="CS"),
    ]
    with System(blocks) as s:
        res = s.run(0.3, 1e-2)
    assert res.meta["loop"] == ("compiled" if env == "1" else "python (DMEDA_FMU_COMPILED_LOOP=0)")
    for b in blocks:
        assert b.adapter.time == pytest.approx(0.3, abs=1e-12), b.name


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="pins the threads to one CPU")
def test_the_worker_pool_gives_the_serial_numbers_and_takes_back_late_chunks(tmp_path):
    """``cloop.c``'s pool on fake FMUs (a C program, tests/fixtures/fmu/cloop_phases.c): three
    phases of 3, 1 and 1 blocks (pulls between them) on 1, 2 and 3 chunks, 20 runs each, with
    and without a failing block, every thread free and then pinned to one CPU. Each run ends
    with bitwise the serial loop's states (and its failure's step, op and count); pinned, the
    caller takes the chunks its workers have not begun (the program counts them)."""
    from dmeda_ctrl.fmu import build

    source = Path(__file__).resolve().parent / "fixtures" / "fmu" / "cloop_phases.c"
    c_dir = Path(build.__file__).resolve().parent / "c"
    program = tmp_path / "cloop_phases"
    cc = [build.find_compiler(), "-O1", "-pthread", f"-I{c_dir}", str(source), "-o", str(program)]
    subprocess.run(cc, check=True, capture_output=True, timeout=120)
    run = subprocess.run([str(program)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    taken = int(re.search(r"pinned: (\d+) steps", run.stdout).group(1))
    assert taken > 0, run.stdout
