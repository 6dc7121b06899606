"""dmeda_ctrl.fmu.plan: the feedthrough order, the connection copies and the pull-then-send call.

Native and signal blocks only (no FMU is built): the plan is the same for every block kind.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.fmu.native import NativeBlock, SignalBlock
from dmeda_ctrl.fmu.plan import RunPlan, feedthrough_order, pull_send
from dmeda_ctrl.fmu.system import Connection, System


def _gain(name: str, gain: float, n: int = 1) -> NativeBlock:
    """``y = gain * u`` (direct feedthrough, no states), *n* channels ``u1..`` -> ``y1..``."""
    x, u, t, p = ca.SX.sym("x", 0), ca.SX.sym("u", n), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function(name, [x, u, t, p], [gain * u, ca.SX(0, 1)])
    return NativeBlock(name, f, [f"u{i + 1}" for i in range(n)], [f"y{i + 1}" for i in range(n)])


def _source(name: str, n: int = 2) -> NativeBlock:
    """Outputs ``y1..`` = the block's states (no feedthrough), held at 3, 4, ..."""
    x, u, t, p = ca.SX.sym("x", n), ca.SX.sym("u", 0), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function(name, [x, u, t, p], [x, ca.SX.zeros(n)])
    return NativeBlock(
        name,
        f,
        [],
        [f"y{i + 1}" for i in range(n)],
        states=[f"x{i + 1}" for i in range(n)],
        x0=np.arange(3.0, 3.0 + n),
    )


def test_feedthrough_blocks_are_ordered_by_their_dependencies_in_one_pass():
    """c needs b needs a needs the signal: listed backwards, resolved forwards; the signal
    (no feedthrough) is not among them."""
    sig = SignalBlock("s", ["y"], lambda times: times[:, None])
    a, b, c = _gain("a", 2.0), _gain("b", 3.0), _gain("c", 5.0)
    conns = [Connection("b.y1", "c.u1"), Connection("a.y1", "b.u1"), Connection("s.y", "a.u1")]
    order, passes = feedthrough_order([c, b, sig, a], conns)
    assert [blk.name for blk in order] == ["a", "b", "c"] and passes == 1
    order, passes = feedthrough_order([c, b, a], conns[:1])  # b -> c only; a is free
    assert [blk.name for blk in order] == ["b", "a", "c"] and passes == 1


def _plan(blocks, conns) -> RunPlan:
    plan = RunPlan(System(blocks, conns), 0.0, 0.1, 10)
    plan.prepare()
    return plan


def test_copies_between_continuing_slices_merge_into_one():
    """y1 -> u1 and y2 -> u2 continue each other: one copy moves both; crossed, two copies."""
    src, dst = _source("src"), _gain("dst", 1.0, n=2)
    plan = _plan([src, dst], [("src.y1", "dst.u1"), ("src.y2", "dst.u2")])
    assert len(plan.copies["dst"]) == 1 and plan.copies["src"] == []
    src.refresh()(0, 0.0)  # the source's outputs: its states 3, 4
    plan.copies["dst"][0](0)
    np.testing.assert_array_equal(dst.u, [3.0, 4.0])

    src, dst = _source("src"), _gain("dst", 1.0, n=2)
    plan = _plan([src, dst], [("src.y1", "dst.u2"), ("src.y2", "dst.u1")])
    assert len(plan.copies["dst"]) == 2
    src.refresh()(0, 0.0)
    for copy in plan.copies["dst"]:
        copy(0)
    np.testing.assert_array_equal(dst.u, [4.0, 3.0])


def test_a_signal_is_copied_from_its_table_row_of_the_step():
    sig = SignalBlock("s", ["a", "b"], lambda times: np.column_stack([times, -times]))
    dst = _gain("dst", 1.0, n=2)
    plan = _plan([sig, dst], [("s.a", "dst.u1"), ("s.b", "dst.u2")])
    (copy,) = plan.copies["dst"]  # the two table columns merged too
    copy(7)
    np.testing.assert_allclose(dst.u, [0.7, -0.7], rtol=0, atol=1e-15)


def test_exchange_calls_evaluate_the_feedthrough_chain_in_order():
    """At one communication point the chain src -> a -> b is resolved: b.y1 = 3 * 2 * 3."""
    src, a, b = _source("src", n=1), _gain("a", 2.0), _gain("b", 3.0)
    plan = _plan([b, a, src], [("a.y1", "b.u1"), ("src.y1", "a.u1")])
    assert [blk.name for blk in plan.ft_blocks] == ["a", "b"]
    src.refresh()(0, 0.0)
    for call in plan.exchange_calls():
        call(0, 0.0)
    assert b.y[0] == pytest.approx(18.0, abs=0)


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_pull_send_runs_every_copy_in_order_then_sends(n):
    log: list[tuple[str, int, float]] = []
    copies = [lambda k, i=i: log.append((f"copy{i}", k, 0.0)) for i in range(n)]
    pull = pull_send(copies, lambda k, t: log.append(("send", k, t)))
    pull(4, 0.25)
    assert log == [(f"copy{i}", 4, 0.0) for i in range(n)] + [("send", 4, 0.25)]


def _late_system(coupling: str = "zoh") -> System:
    """A (y1 = u1, ẋ = u2, y2 = x) -> B (y = 2 u) -> A.u2, A.u1 = t: A.u2 has no feedthrough
    but its source B comes after A in the feedthrough order."""
    x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u", 2), ca.SX.sym("t"), ca.SX.sym("p", 0)
    fa = ca.Function("A", [x, u, t, p], [ca.vertcat(u[0], x), u[1]])
    a = NativeBlock("A", fa, ["u1", "u2"], ["y1", "y2"], states=["x"], x0=[0.0])
    sig = SignalBlock("s", ["y"], lambda times: times[:, None])
    conns = [("s.y", "A.u1"), ("A.y1", "B.u1"), ("B.y1", "A.u2")]
    from dmeda_ctrl.fmu.system import SystemOptions

    return System([a, _gain("B", 2.0), sig], conns, options=SystemOptions(coupling=coupling))


def test_an_input_whose_source_comes_later_is_sent_again_after_it():
    """Zero-order hold: A.u2 held at B.y(t_k) = 2 t_k over each step, so x(t_n) = Σ h 2 t_k
    (RK4 exact for a constant rate); stage coupling: ẋ = 2 t, x = t². The value
    of the step before (2 t_{k-1}) would give x(1) = 0.72 instead of 0.90 at h = 0.1."""
    with _late_system() as system:
        res = system.run(1.0, 0.1)
    tk = res.time
    expect = np.concatenate([[0.0], np.cumsum(0.1 * 2.0 * tk[:-1])])
    np.testing.assert_allclose(res.outputs["A.y2"], expect, rtol=0, atol=1e-12)
    with _late_system("stage") as system:
        res = system.run(1.0, 0.1)
    # 1e-9: the stage integrator's own rounding is 3e-11 here; a stale input would be O(h)
    np.testing.assert_allclose(res.outputs["A.y2"], res.time**2, rtol=0, atol=1e-9)
