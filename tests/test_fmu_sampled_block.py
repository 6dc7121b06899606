"""fmu/sampled_block.py: the discrete DME-DA as a native block that samples and holds, alone in a
System against a signal block (no FMU), against the controller's own ``run``."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError, ModelError
from dmeda_ctrl.fmu.native import NativeBlock, SignalBlock
from dmeda_ctrl.fmu.sampled_block import sampled_controller_block, steps_per_sample
from dmeda_ctrl.fmu.system import System, SystemOptions
from dmeda_ctrl.layouts import Layout
from dmeda_ctrl.models.discrete_robot import discretise_dme_da
from dmeda_ctrl.models.plant import PLANT_STATES
from dmeda_ctrl.models.tracking_loop import closed_loop


@pytest.mark.parametrize(
    "period, step, m", [(4e-3, 4e-3, 1), (4e-3, 1e-3, 4), (0.3, 0.1, 3), (1e-2, 2e-3, 5)]
)
def test_steps_per_sample_is_t_over_h(period, step, m):
    assert steps_per_sample(period, step) == m


@pytest.mark.parametrize("period, step", [(4e-3, 3e-3), (4e-3, 8e-3), (1e-2, 3e-3)])
def test_a_step_that_does_not_divide_the_period_is_refused(period, step):
    with pytest.raises(FMUInputError, match=f"the communication step {step:g} s must divide --period"):
        steps_per_sample(period, step)


def test_the_block_samples_every_m_points_and_equals_the_controllers_run():
    """Measurements from a signal block (a smooth made-up trajectory), h = T / 3: the block's
    torques at the samples equal ``DiscreteDmeDa.run`` on the sampled measurements and
    reference bit for bit up to CasADi's re-association (1e-12 N·m), held in between; the
    controller state after the run is the run's."""
    loop = closed_loop(reference="circle")
    T, m, K = 6e-3, 3, 40
    ctrl = discretise_dme_da(T, "tustin", "current", config=loop.config, delay_samples=1)
    block = sampled_controller_block(loop, ctrl, T / m)

    def meas(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.stack(
            [0.1 * t, 1.0 + 0.2 * np.sin(t), 0.3 * t, 0.5 + 0.1 * np.cos(3 * t), np.full_like(t, 0.2)],
            axis=-1,
        )

    signal = SignalBlock("meas", PLANT_STATES.names, lambda t: meas(t))
    conns = [(f"meas.{n}", f"ctrl.{n}") for n in PLANT_STATES.names]
    with System([signal, block], conns, options=SystemOptions()) as system:
        res = system.run(K * T, T / m, start_time=float(loop.t0))
    tau = np.column_stack([res.outputs["ctrl.tau_r"], res.outputs["ctrl.tau_l"]])
    tk = loop.t0 + np.arange(K) * T
    r = np.vstack([np.asarray(loop.reference.function(t), dtype=float).ravel() for t in tk])
    s0 = np.concatenate([loop.x0()[5:9], np.zeros(ctrl.n_state - 4)])
    u, states = ctrl.run(meas(tk), r, s0)
    np.testing.assert_allclose(tau[: K * m : m], u, rtol=0, atol=1e-12)
    held = tau[: K * m].reshape(K, m, 2)
    assert np.array_equal(held, np.repeat(held[:, :1], m, axis=1))
    x_ctrl = res.states["ctrl"]
    np.testing.assert_allclose(x_ctrl[K * m, : ctrl.n_state], states[K], rtol=0, atol=1e-12)
    assert np.array_equal(x_ctrl[: K * m, -1], np.tile(np.arange(m, dtype=float), K))  # the phase


def test_the_block_starts_its_observer_at_the_loops_eso_by_the_layouts():
    """The block's start: the loop's ``eso`` group of x0 at the controller's ``observer``
    group, the torque history, the held torques and the phase zero — also for a controller
    whose layout puts the history first (a literal slice would misplace it)."""
    loop = closed_loop()
    ctrl = discretise_dme_da(4e-3, config=loop.config, delay_samples=1)
    moved = dataclasses.replace(
        ctrl,
        states=Layout.concat(
            "state", history=ctrl.states.group("history"), observer=ctrl.states.group("observer")
        ),
    )
    x0 = loop.x0() + np.linspace(0.1, 0.9, loop.states.size)
    eso = loop.states.part(x0, "eso")
    for c, expected in ((ctrl, np.r_[eso, 0.0, 0.0]), (moved, np.r_[0.0, 0.0, eso])):
        block = sampled_controller_block(loop, c, 1e-3, x0=x0)
        np.testing.assert_array_equal(block.x0, np.r_[expected, 0.0, 0.0, 0.0])


def test_the_block_is_refused_for_what_it_does_not_replace():
    loop = closed_loop(reference="line")
    ctrl = discretise_dme_da(4e-3, config=loop.config)
    with pytest.raises(FMUInputError, match="controller must be a DiscreteDmeDa"):
        sampled_controller_block(loop, object(), 4e-3)
    baseline = closed_loop(reference="line", velocity_controller="pso-ga-pid")
    with pytest.raises(FMUInputError, match="replaces the DME-DA loop's controller"):
        sampled_controller_block(baseline, ctrl, 4e-3)
    with pytest.raises(FMUInputError, match="must divide"):
        sampled_controller_block(loop, ctrl, 3e-3)


def test_a_discrete_native_block_takes_its_next_state_from_the_function_and_refuses_stage():
    """``discretization="discrete"``: x_next = f(x, u, t, p)[1] (a counter), not a rate."""
    x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("t"), ca.SX.sym("p", 0)
    counter = ca.Function("counter", [x, u, t, p], [x, 2 * x + 1])
    block = NativeBlock(
        "c", counter, inputs=[], outputs=["n"], states=["n"], x0=[0.0], discretization="discrete"
    )
    with System([block], []) as system:
        res = system.run(0.5, 0.1)
    assert res.outputs["c.n"].tolist() == [0.0, 1.0, 3.0, 7.0, 15.0, 31.0]
    stage = NativeBlock(
        "c", counter, inputs=[], outputs=["n"], states=["n"], x0=[0.0], discretization="discrete"
    )
    with (
        pytest.raises(FMUInputError, match="stage coupling"),
        System([stage], [], options=SystemOptions(coupling="stage")) as s,
    ):
        s.run(0.5, 0.1)
    with pytest.raises(ModelError, match="discretization must be rk4, euler, discrete"):
        NativeBlock("c", counter, inputs=[], outputs=["n"], states=["n"], discretization="exact")
