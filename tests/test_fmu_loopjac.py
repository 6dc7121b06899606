"""dmeda_ctrl.fmu.loopjac: a loop's Jacobian from FMI 2 directional derivatives and CasADi,
against its closed form and forward differences; finite differences where an FMU has none."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
from test_fmu_algebraic import _gain, _ring, gain_fmu

from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.plan import RunPlan
from dmeda_ctrl.fmu.system import System

_PA, _PB = {"k": 0.3, "c": 1.0, "q": 0.8}, {"k": -0.6, "c": -0.5, "q": 1.5}


def _solver(system):
    system.check()
    plan = RunPlan(system, 0.0, 0.1, 1)
    plan.prepare()
    (solver,) = plan.solvers
    return solver


def test_directional_derivatives_give_the_closed_form_jacobian():
    """Ring of two gain FMUs torn at a.u: g(u) = y_b(y_a(u)), so g'(u) = (k_b + q_b cos y_a)
    (k_a + q_a cos u); the chain through fmi2GetDirectionalDerivative equals it to 1e-12,
    forward differences to 1e-6."""
    with _ring(_PA, _PB) as system:
        solver = _solver(system)
        assert solver.jacobian_kind == "directional derivatives"
        for u in (-1.0, 0.2, 2.5):
            x = np.array([u])
            r = solver.residual(0, 0.0, x)
            ya = _PA["c"] + _PA["k"] * u + _PA["q"] * np.sin(u)
            exact = (_PB["k"] + _PB["q"] * np.cos(ya)) * (_PA["k"] + _PA["q"] * np.cos(u)) - 1.0
            np.testing.assert_allclose(solver.jacobian(0, 0.0, x, r), [[exact]], rtol=0, atol=1e-12)
            fd = solver.jacobian(0, 0.0, x, r, differences=True)
            np.testing.assert_allclose(fd, [[exact]], rtol=0, atol=1e-6)


def test_an_fmu_without_directional_derivatives_falls_back_to_differences():
    """Feedthrough (y = u, no providesDirectionalDerivative) in a ring with a native gain
    ``y = 1 + 0.5 u``: finite differences, and the loop's value u = 1 / (1 - 0.5) = 2."""
    ft = FMUBlock("ft", cache.reference_fmu("Feedthrough", 2))
    conns = [("ft.Float64_continuous_output", "g.u1"), ("g.y", "ft.Float64_continuous_input")]
    with System([ft, _gain("g", 0.5, 1.0)], conns) as system:
        res = system.run(0.2, 0.1)
    (stats,) = res.meta["algebraic_loops"]
    assert stats["jacobian"] == "finite differences"
    np.testing.assert_allclose(res.outputs["g.y"], 2.0, rtol=0, atol=1e-10)


def test_native_and_fmu_blocks_chain_together():
    """A gain FMU and a native gain (CasADi ∂y/∂u) in one loop: directional derivatives,
    a.u = c_g + k_g (c_a + k_a a.u + t)."""
    a = FMUBlock("a", gain_fmu())
    conns = [("a.y", "g.u1"), ("g.y", "a.u")]
    with System([a, _gain("g", -2.0, 3.0)], conns, {"a.k": 0.5, "a.c": 1.0}) as system:
        res = system.run(0.3, 0.1)
    assert res.meta["algebraic_loops"][0]["jacobian"] == "directional derivatives"
    t = res.time
    np.testing.assert_allclose(res.outputs["g.y"], (3.0 - 2.0 * (1.0 + t)) / 2.0, rtol=0, atol=1e-10)


def test_fmi3_fmus_chain_their_directional_derivatives():
    """The gain ring as FMI 3.0 Co-Simulation FMUs (``providesDirectionalDerivatives``, read
    from the modelDescription): fmi3GetDirectionalDerivative gives the closed-form g'(u)."""
    import casadi as ca

    from dmeda_ctrl.fmu import export_model

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p", 3)
    ode = ca.Function("ode", [x, u, p], [ca.SX(1.0)])
    y = ca.Function("y", [x, u, p], [p[1] + p[0] * u + p[2] * ca.sin(u) + x], ["x", "u", "p"], ["y"])
    path = cache.ROOT / "gain_fmi3_cs.fmu"
    if not path.exists():
        names = {"states": ["x"], "inputs": ["u"], "parameters": ["k", "c", "q"]}
        start = {"k": 1.0, "c": 0.0, "q": 0.0}
        export_model(ode, path, fmi="3.0", interface="cs", outputs=y, step=1e-3, start=start, **names)
    params = {f"a.{k}": v for k, v in _PA.items()} | {f"b.{k}": v for k, v in _PB.items()}
    blocks = [FMUBlock("a", path), FMUBlock("b", path)]
    with System(blocks, [("a.y", "b.u"), ("b.y", "a.u")], params) as system:
        solver = _solver(system)
        assert solver.jacobian_kind == "directional derivatives"
        x0 = np.array([0.7])
        r = solver.residual(0, 0.0, x0)
        ya = _PA["c"] + _PA["k"] * 0.7 + _PA["q"] * np.sin(0.7)
        exact = (_PB["k"] + _PB["q"] * np.cos(ya)) * (_PA["k"] + _PA["q"] * np.cos(0.7)) - 1.0
        np.testing.assert_allclose(solver.jacobian(0, 0.0, x0, r), [[exact]], rtol=0, atol=1e-12)


def test_an_input_without_feedthrough_from_a_later_loop_block_carries_no_derivative():
    """Native ring a.y = x - 0.5 a.u, b.y = 1 + 0.3 b.u, and b.z = 2 b.u into a.w, an input of
    a without feedthrough (it drives ẋ only) from the block evaluated after a: the chain
    treats it as constant (it was an IndexError), equal to forward differences to 1e-6; at
    t0 (x = 1) a.y = (1 - 0.5) / 1.15 to 1e-10, with either block first."""
    import casadi as ca

    from dmeda_ctrl.fmu.native import NativeBlock

    x, t, p = ca.SX.sym("x", 1), ca.SX.sym("t"), ca.SX.sym("p", 0)
    ua, ub = ca.SX.sym("ua", 2), ca.SX.sym("ub", 1)
    fa = ca.Function("fa", [x, ua, t, p], [ca.vertcat(x[0] - 0.5 * ua[0]), ca.vertcat(ua[1] - x[0])])
    fb = ca.Function(
        "fb", [ca.SX.sym("xb", 0), ub, t, p], [ca.vertcat(1 + 0.3 * ub[0], 2 * ub[0]), ca.SX(0, 1)]
    )
    conns = [("a.y", "b.u"), ("b.y", "a.u"), ("b.z", "a.w")]
    for first in ("a", "b"):
        a = NativeBlock("a", fa, inputs=["u", "w"], outputs=["y"], states=["x"], x0=[1.0])
        b = NativeBlock("b", fb, inputs=["u"], outputs=["y", "z"])
        blocks = [a, b] if first == "a" else [b, a]
        solver = _solver(System(blocks, conns))
        assert solver.jacobian_kind == "directional derivatives" and solver.final_pass == (first == "a")
        xt = np.array([0.7])
        r = solver.residual(0, 0.0, xt)
        fd = solver.jacobian(0, 0.0, xt, r, differences=True)
        np.testing.assert_allclose(solver.jacobian(0, 0.0, xt, r), fd, rtol=0, atol=1e-6)
        res = System(blocks, conns).run(0.02, 0.01)
        assert res.meta["algebraic_loops"][0]["jacobian"] == "directional derivatives"
        np.testing.assert_allclose(res.outputs["a.y"][0], 0.5 / 1.15, rtol=0, atol=1e-10)
