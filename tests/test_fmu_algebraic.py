"""Algebraic loops of a co-simulated system: tearing, Newton solution against closed forms and
scipy.optimize.root, and the failures (singular, not converged, not Real) with their messages."""

from __future__ import annotations

import functools

import casadi as ca
import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from scipy.optimize import root

from dmeda_ctrl.errors import AlgebraicLoopError, FMUInputError
from dmeda_ctrl.fmu.algebraic import find_loops, unit_order
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.native import NativeBlock, SignalBlock
from dmeda_ctrl.fmu.system import Connection, System, SystemOptions


@functools.cache
def gain_fmu():
    """FMI 2 CS FMU ``y = c + k u + q sin(u) + x`` with ``ẋ = 1``, ``x(0) = 0`` (so x = t).

    Built with the toolbox's own :func:`~dmeda_ctrl.fmu.export_model`: ``y`` depends on
    ``u`` directly (declared in the model structure), so two of them in a ring are an
    algebraic loop.
    """
    from dmeda_ctrl.fmu import export_model

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p", 3)
    ode = ca.Function("ode", [x, u, p], [ca.SX(1.0)])
    y = ca.Function("y", [x, u, p], [p[1] + p[0] * u + p[2] * ca.sin(u) + x], ["x", "u", "p"], ["y"])
    return export_model(
        ode,
        cache.ROOT / "gain_fmi2_cs.fmu",
        fmi="2.0",
        interface="cs",
        states=["x"],
        inputs=["u"],
        parameters=["k", "c", "q"],
        outputs=y,
        start={"k": 1.0, "c": 0.0, "q": 0.0},
        step=1e-3,
    ).path


def _ring(a: dict, b: dict, **options):
    """Two gain FMUs in a ring (a.y -> b.u, b.y -> a.u) with parameters *a*, *b*."""
    blocks = [FMUBlock("a", gain_fmu()), FMUBlock("b", gain_fmu())]
    params = {f"a.{k}": v for k, v in a.items()} | {f"b.{k}": v for k, v in b.items()}
    return System(blocks, [("a.y", "b.u"), ("b.y", "a.u")], params, options=SystemOptions(**options))


def _gain(name: str, k: float, c: float = 0.0, n_in: int = 1) -> NativeBlock:
    """Native ``y = c + k · (u1 + ... )`` (direct feedthrough, no states)."""
    x, u, t, p = ca.SX.sym("x", 0), ca.SX.sym("u", n_in), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function(name, [x, u, t, p], [c + k * ca.sum1(u), ca.SX(0, 1)])
    return NativeBlock(name, f, [f"u{i + 1}" for i in range(n_in)], ["y"])


def test_tearing_breaks_every_cycle_and_loops_are_ordered_between_their_neighbours():
    """s -> a; ring a -> b -> c -> a; c -> d: one loop {a, b, c} torn at one input, which
    the order puts after a (its source) and before d (which reads it)."""
    s = SignalBlock("s", ["y"], lambda t: t[:, None])
    a, b, c, d = _gain("a", 0.5, n_in=2), _gain("b", 2.0), _gain("c", 0.25), _gain("d", 3.0)
    conns = [
        Connection("s.y", "a.u1"),
        Connection("c.y", "a.u2"),
        Connection("a.y", "b.u1"),
        Connection("b.y", "c.u1"),
        Connection("c.y", "d.u1"),
    ]
    blocks = [d, c, b, a, s]  # listed against the flow
    (loop,) = find_loops(blocks, conns)
    assert set(loop.blocks) == {"a", "b", "c"} and len(loop.torn) == 1
    assert loop.cycle[0] == loop.cycle[-1] and len(loop.cycle) == 7
    units, passes = unit_order(blocks, conns, [loop])
    assert units == [loop, d] and passes == 1
    # the solution: a.y = 0.5 (t + 0.25 · 2 a.y) -> a.y = 0.5 t / 0.75
    with System(blocks, conns) as system:
        res = system.run(1.0, 0.25)
    ay = 0.5 * res.time / 0.75
    np.testing.assert_allclose(res.outputs["a.y"], ay, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.outputs["d.y"], 3.0 * 0.25 * 2.0 * ay, rtol=0, atol=1e-9)
    assert res.meta["algebraic_loops"][0]["tearing"] == list(loop.tearing)


def test_blocks_coupled_without_a_variable_level_loop_are_no_loop():
    """a.y1 -> b.u1 and b.y2 -> a.u2 where b.y2 does not depend on b.u1: no loop to solve."""
    x, u, t, p = ca.SX.sym("x", 0), ca.SX.sym("u", 2), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function("f", [x, u, t, p], [ca.vertcat(2 * u[0], 3 * u[1]), ca.SX(0, 1)])
    a = NativeBlock("a", f, ["u1", "u2"], ["y1", "y2"])
    b = NativeBlock("b", f, ["u1", "u2"], ["y1", "y2"])
    assert find_loops([a, b], [Connection("a.y1", "b.u1"), Connection("b.y2", "a.u2")]) == []


@pytest.mark.parametrize("order", ["jacobi", "gauss-seidel"])
def test_linear_loop_of_two_fmus_equals_its_closed_form(order):
    """a.y = 1 + 0.5 a.u + t, b.y = 3 - 2 b.u + t, a.u = b.y, b.u = a.y:
    a.u = (3 - 2 (1 + t) + t) / (1 + 1) at every communication point. Newton stops at a
    scaled residual <= 1e-10, so the error is at most 1e-10 · max(1, |a.u|) / |1 - k_a k_b|."""
    with _ring({"k": 0.5, "c": 1.0}, {"k": -2.0, "c": 3.0}, order=order) as system:
        res = system.run(1.0, 0.1)
    t = res.time
    au = (3.0 - 2.0 * (1.0 + t) + t) / 2.0
    np.testing.assert_allclose(res.outputs["b.y"], au, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.outputs["a.y"], 1.0 + 0.5 * au + t, rtol=0, atol=1e-10)
    stats = res.meta["algebraic_loops"][0]
    assert res.complete and stats["blocks"] == ["a", "b"] and stats["max_iterations"] == 1
    assert stats["jacobians"] == 1  # linear: the first Jacobian serves every point (chord steps)
    assert res.meta["loop"].startswith("python (an algebraic loop")


def test_nonlinear_loop_matches_scipy_root():
    """With sine terms the loop is solved to the tolerance of scipy.optimize.root (hybr,
    xtol 1e-13) on the same two equations at every communication point (agreement 1e-9)."""
    pa, pb = {"k": 0.3, "c": 1.0, "q": 0.8}, {"k": -0.6, "c": -0.5, "q": 1.5}
    with _ring(pa, pb, loop_tolerance=1e-12) as system:
        res = system.run(0.5, 0.05)

    def y(p, u, t):
        return p["c"] + p["k"] * u + p["q"] * np.sin(u) + t

    for i, t in enumerate(res.time):
        sol = root(lambda v, t=t: [v[0] - y(pb, v[1], t), v[1] - y(pa, v[0], t)], [0.0, 0.0], tol=1e-13)
        assert np.max(np.abs(sol.fun)) < 1e-12  # scipy's own solution, checked
        np.testing.assert_allclose([res.outputs["b.y"][i], res.outputs["a.y"][i]], sol.x, rtol=0, atol=1e-9)
    assert res.meta["algebraic_loops"][0]["max_iterations"] >= 2  # nonlinear: more than one step


def test_singular_loop_stops_naming_the_loop_and_its_residual():
    """k_a k_b = 1: r(u) = 3 + 0.5 (1 + t) + t - ... has slope 0 and no root."""
    singular = _ring({"k": 2.0, "c": 1.0}, {"k": 0.5, "c": 3.0})
    with singular, pytest.raises(AlgebraicLoopError, match="singular Jacobian at t = 0 s") as err:
        singular.run(1.0, 0.1)
    msg = str(err.value)
    assert msg.startswith("algebraic loop a.y -> b.u -> b.y -> a.u -> a.y (blocks a, b; tearing a.u)")
    assert "residual 3.5 (tolerance 1e-10)" in msg


def test_loop_not_converging_within_the_limit_stops():
    system = _ring({"k": 0.3, "c": 1.0, "q": 0.8}, {"k": -0.6, "c": -0.5, "q": 1.5}, loop_iterations=1)
    with system, pytest.raises(AlgebraicLoopError, match=r"did not converge in 1 iterations at t = 0 s"):
        system.run(0.5, 0.05)


def test_refuse_keeps_the_refusal_and_an_integer_loop_is_refused_before_running():
    refused = _ring({"k": 0.5}, {"k": 0.5}, algebraic_loops="refuse")
    with (
        refused,
        pytest.raises(FMUInputError, match=r"^algebraic loop: a.y -> b.u -> b.y -> a.u -> a.y \(direct"),
    ):
        refused.run(1.0, 0.1)
    ft = [FMUBlock(n, cache.reference_fmu("Feedthrough", 2)) for n in ("a", "b")]
    conns = [("a.Int32_output", "b.Int32_input"), ("b.Int32_output", "a.Int32_input")]
    with (
        System(ft, conns) as system,
        pytest.raises(FMUInputError, match="the tearing variable a.Int32_input is Int32"),
    ):
        system.run(1.0, 0.1)


def test_stage_coupling_solves_the_loop_at_every_stage():
    """Native ring under monolithic RK4: the same closed form at every communication point."""
    a, b = _gain("a", 0.5, 1.0), _gain("b", -2.0, 3.0)
    with System([a, b], [("a.y", "b.u1"), ("b.y", "a.u1")], options=SystemOptions(coupling="stage")) as s:
        res = s.run(0.5, 0.1)
    np.testing.assert_allclose(res.outputs["b.y"], (3.0 - 2.0) / 2.0, rtol=0, atol=1e-10)
