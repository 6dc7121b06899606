"""Running a system (dmeda_ctrl/fmu/runner.py): the same run twice, clean stops (discard,
terminate), divergence, the last step shortened to end at the duration."""

from __future__ import annotations

import casadi as ca
import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from conftest import PLANT_MEAS as _MEAS

from dmeda_ctrl.errors import DivergenceError
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.native import NativeBlock, SignalBlock
from dmeda_ctrl.fmu.system import System, SystemOptions


def test_a_system_runs_twice_identically():
    with System([FMUBlock("ball", cache.reference_fmu("BouncingBall", 2), interface="ME")]) as s:
        a, b = s.run(1.0, 0.01), s.run(1.0, 0.01)
    assert np.array_equal(a.outputs["ball.h"], b.outputs["ball.h"])
    assert a.meta["blocks"]["ball"]["event_times"] == b.meta["blocks"]["ball"]["event_times"]


def test_discard_and_terminate_stop_cleanly(monkeypatch):
    """fmi2Discard: a clean stop with what was computed (FMI 2 terminated flag -> terminate)."""
    path = cache.discard_slave()
    with System([FMUBlock("d", path)]) as s:
        res = s.run(1.0, 0.1)
    assert res.stopped["kind"] == "terminate" and res.stopped["t"] == pytest.approx(0.5)
    np.testing.assert_allclose(res.time, np.arange(6) * 0.1)
    np.testing.assert_allclose(res.outputs["d.y"], res.time)
    block = FMUBlock("d", path)
    with System([block]) as s:
        s.check()
        original = block.adapter.instantiate

        def instantiate_without_terminated_flag():
            original()

            def not_terminated(c, kind, ref):
                ref._obj.value = 0
                return 0

            block.adapter._lib.functions["fmi2GetBooleanStatus"] = not_terminated

        monkeypatch.setattr(block.adapter, "instantiate", instantiate_without_terminated_flag)
        res = s.run(1.0, 0.1)
    assert res.stopped["kind"] == "discard"
    assert res.stopped["message"].startswith("d discarded the step at t = 0.5 s")
    assert res.time[-1] == pytest.approx(0.5) and not res.complete


def test_nonfinite_values_raise_divergence():
    x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function("blowup", [x, u, t, p], [x, x**2])  # x' = x², x(0) = 1: x = 1/(1 − t)
    block = NativeBlock("b", f, inputs=[], outputs=["y"], states=["x"], x0=[1.0])
    with (
        System([block]) as s,
        pytest.raises(DivergenceError, match=r"diverged at t = .* s: non-finite value of b:y") as err,
    ):
        s.run(3.0, 0.05)
    assert 0.9 < err.value.t <= 3.0


def _rk4_factor(h: float) -> float:
    """One classical RK4 step of x' = -x multiplies x by this (closed form)."""
    return 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24


def _decay_blocks() -> list:
    """a: x' = -x, y = x (no inputs); b: x' = 1 - x, y = x + u (feedthrough), u = 1 from a signal."""
    x, t = ca.SX.sym("x"), ca.SX.sym("t")
    u0, u1, p = ca.SX.sym("u", 0), ca.SX.sym("u"), ca.SX.sym("p", 0)
    fa = ca.Function("decay", [x, u0, t, p], [x, -x])
    fb = ca.Function("relax", [x, u1, t, p], [x + u1, u1 - x])
    return [
        NativeBlock("a", fa, inputs=[], outputs=["y"], states=["x"], x0=[1.0]),
        NativeBlock("b", fb, inputs=["u"], outputs=["y"], states=["x"], x0=[0.0]),
        SignalBlock("one", ["value"], lambda t: np.ones((np.size(t), 1))),
    ]


@pytest.mark.parametrize("order", ["jacobi", "gauss-seidel"])
def test_the_last_step_is_shortened_to_end_at_the_duration(order):
    """1 s at 0.3 s: steps 0.3, 0.3, 0.3, 0.1 (not 1.2 s); native RK4 = its closed form to 1e-15."""
    conns = [("one.value", "b.u")]
    with System(_decay_blocks(), conns, options=SystemOptions(order=order)) as s:
        res, whole = s.run(1.0, 0.3), s.run(0.9, 0.3)
    assert res.time.tolist() == [0.0, 0.3, 0.6, 0.8999999999999999, 1.0] and res.time[-1] == 1.0
    assert res.meta["step"] == 0.3 and res.meta["last_step"] == pytest.approx(0.1, abs=1e-15)
    gain = _rk4_factor(0.3) ** 3 * _rk4_factor(res.meta["last_step"])
    assert res.states["a"][-1, 0] == pytest.approx(gain, abs=1e-15)  # not the fixed-h RK4 step
    assert res.states["b"][-1, 0] == pytest.approx(1 - gain, abs=1e-15)  # feedthrough block too
    for name in ("a.y", "b.y"):  # up to 0.9 s: the run whose steps divide its duration, bitwise
        assert np.array_equal(res.outputs[name][:4], whole.outputs[name])


def test_a_cs_fmu_takes_the_shortened_last_step():
    """Plant CS FMU (internal RK4 at 1 ms) to 1 s at 0.3 s = at 0.1 s to 1e-12, and ends at 1 s."""
    start = {"plant.v": 0.5, "plant.omega": 0.25, "plant.y": -2.0}
    runs = []
    for h in (0.3, 0.1):
        with System([FMUBlock("plant", cache.plant_fmu(2))], start=start) as s:
            runs.append(s.run(1.0, h))
    short, fine = runs
    assert short.time[-1] == fine.time[-1] == 1.0 and short.time.size == 5
    for n in _MEAS:
        assert short.outputs[f"plant.{n}"][-1] == pytest.approx(fine.outputs[f"plant.{n}"][-1], abs=1e-12)


@pytest.mark.parametrize("coupling", ["zoh", "stage"])
def test_a_run_an_fmu_stops_is_checked_for_non_finite_rows_up_to_the_stop(coupling):
    """Stair (ME) terminates at t = 9 s; a native block turns NaN at t = 8.95 s, after the last
    periodic check: the run is a divergence, not a stopped result holding NaN rows (under both
    couplings; the stage loop returned the rows unchecked)."""
    x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function("g", [x, u, t, p], [ca.sqrt(8.95 - t), ca.SX(0)])
    g = NativeBlock("g", f, inputs=[], outputs=["y"], states=["x"], x0=[0.0])
    stair = FMUBlock("m", cache.reference_fmu("Stair", 2), interface="ME")
    # the first NaN row is t = 8.95 or 8.96 s: the couplings round t_k = t0 + k h differently
    message = r"diverged at t = 8\.9[56] s: non-finite value of g:y"
    with (
        System([stair, g], options=SystemOptions(coupling=coupling)) as system,
        pytest.raises(DivergenceError, match=message),
    ):
        system.run(12.0, 0.01)


def test_the_thread_pool_is_shut_down_when_the_run_raises_after_creating_it(monkeypatch):
    """threads = 2 with two CS FMUs that step together: the pool is created, then the compiled
    loop's preparation raises (monkeypatched); the error propagates and the pool is shut down
    (it refuses new work) — as after an ordinary run."""
    from dmeda_ctrl.fmu import parallel, runner

    made = []

    class Recorded(parallel.ParallelStepper):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append((self, self._pool))

    def fail(*args, **kwargs):
        raise RuntimeError("the compiled loop failed")

    monkeypatch.setattr(runner, "ParallelStepper", Recorded)
    path = cache.reference_fmu("Dahlquist", 2)
    blocks = [FMUBlock("a", path, interface="CS"), FMUBlock("b", path, interface="CS")]
    with System(blocks, options=SystemOptions(threads=2)) as s:
        assert s.run(0.05, 0.01).meta["threads"] == 2
        monkeypatch.setattr(runner, "compiled_loop", fail)
        with pytest.raises(RuntimeError, match="the compiled loop failed"):
            s.run(0.05, 0.01)
    assert len(made) == 2
    for stepper, pool in made:
        assert stepper.threads == 2 and pool is not None
        with pytest.raises(RuntimeError, match="shutdown"):
            pool.submit(int)
