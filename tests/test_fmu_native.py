"""dmeda_ctrl.fmu.native: CasADi blocks in a system — the RK4 and forward-Euler steps of a
spring-mass against their matrix recursions, a tabulated signal driving it, bad blocks."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError, ModelError
from dmeda_ctrl.fmu.native import NativeBlock, SignalBlock
from dmeda_ctrl.fmu.system import System, SystemOptions

K, M, H = 8.0, 2.0, 0.01
A = np.array([[0.0, 1.0], [-K / M, 0.0]])
B = np.array([0.0, 1.0 / M])


def _spring(**kw) -> NativeBlock:
    x, u, t, p = ca.SX.sym("x", 2), ca.SX.sym("F"), ca.SX.sym("t"), ca.SX.sym("p", 1)
    f = ca.Function("spring", [x, u, t, p], [x[0], ca.vertcat(x[1], (u - p[0] * x[0]) / M)])
    args = {
        "inputs": ["F"],
        "outputs": ["x"],
        "states": ["x", "v"],
        "parameters": ["k"],
        "x0": [1.0, 0.0],
        "p0": [K],
    }
    return NativeBlock("plant", f, **{**args, **kw})


@pytest.mark.parametrize("discretization", ["rk4", "euler"])
def test_free_motion_is_the_discretisations_matrix_power(discretization):
    """x_{k+1} = Φ x_k with Φ = I + hA (Euler) or the RK4 polynomial of hA, to 1e-14; the output
    is the position state at every communication point, the start included (y(x0) = 1 at t0)."""
    z = H * A
    phi = (
        np.eye(2) + z
        if discretization == "euler"
        else np.eye(2) + z + z @ z / 2 + z @ z @ z / 6 + z @ z @ z @ z / 24
    )
    with System([_spring(discretization=discretization)], []) as system:
        res = system.run(0.2, H)
    expected = np.array([np.linalg.matrix_power(phi, k) @ [1.0, 0.0] for k in range(res.time.size)])
    np.testing.assert_allclose(res.states["plant"], expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(res.outputs["plant.x"], expected[:, 0], rtol=0, atol=1e-14)


def test_a_signal_block_drives_the_input_held_over_each_step():
    """F = sin t tabulated on the grid, held over each step (zero-order hold): the Euler
    recursion x_{k+1} = (I + hA) x_k + h B sin(t_k)."""
    signal = SignalBlock("u", ["value"], lambda t: np.sin(t).reshape(-1, 1))
    with System([_spring(discretization="euler"), signal], [("u.value", "plant.F")]) as system:
        res = system.run(0.1, H)
    np.testing.assert_allclose(res.outputs["u.value"], np.sin(res.time), rtol=0, atol=1e-15)
    x, expected = np.array([1.0, 0.0]), [np.array([1.0, 0.0])]
    for t in res.time[:-1]:
        x = x + H * (A @ x + B * np.sin(t))
        expected.append(x)
    np.testing.assert_allclose(res.states["plant"], np.array(expected), rtol=0, atol=1e-14)


def test_the_start_output_of_a_block_without_feedthrough_reaches_its_reader():
    """A spring (y = x, no feedthrough, x0 = 1) drives an Euler integrator z' = y: its first
    step takes y(x0) = 1, not the 0 an output left unevaluated at t0 would hold: under Jacobi
    z_{k+1} = z_k + h x_k from z(h) = h x0 on; under Gauss-Seidel (the spring first) the
    integrator reads the spring's new output, z_{k+1} = z_k + h x_{k+1}, and the record at t0
    is y(x0) = 1 in both."""
    z, y, t, p = ca.SX.sym("z"), ca.SX.sym("y"), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function("integ", [z, y, t, p], [z, y])
    for order in ("jacobi", "gauss-seidel"):
        integ = NativeBlock(
            "integ", f, inputs=["y"], outputs=["z"], states=["z"], x0=[0.0], discretization="euler"
        )
        blocks = [_spring(discretization="euler"), integ]
        with System(blocks, [("plant.x", "integ.y")], options=SystemOptions(order=order)) as system:
            res = system.run(0.05, H)
        x = res.states["plant"][:, 0]
        assert res.outputs["plant.x"][0] == 1.0
        read = x[:-1] if order == "jacobi" else x[1:]
        np.testing.assert_allclose(np.diff(res.states["integ"][:, 0]), H * read, rtol=0, atol=1e-15)


def test_a_parameter_set_before_the_run_is_used():
    block = _spring(discretization="euler")
    block.set_parameter("k", 2.0)
    with System([block], []) as system:
        res = system.run(0.02, H)
    np.testing.assert_allclose(res.states["plant"][2], [1.0 - H * H * 2.0 / M, -2 * H * 2.0 / M], rtol=1e-14)


def test_bad_blocks_and_signals_are_refused():
    for kw, message in [
        ({"discretization": "rk45"}, "plant: discretization must be rk4, euler, discrete, got 'rk45'"),
        ({"outputs": ["x", "y"]}, r"plant: names do not match the Function's sizes \[2, 1, 1, 1\]/1"),
        ({"parameters": []}, "plant: 1 parameters, 0 names"),
        ({"x0": [1.0]}, "plant: x0 needs 2 and p 1 values"),
    ]:
        with pytest.raises(ModelError, match=message):
            _spring(**kw)
    spike = SignalBlock("u", ["value"], lambda t: np.where(t > 0.015, np.inf, 0.0).reshape(-1, 1))
    with (
        pytest.raises(FMUInputError, match="u: the signal has non-finite values on the time grid"),
        System([_spring(), spike], [("u.value", "plant.F")]) as system,
    ):
        system.run(0.05, H)
