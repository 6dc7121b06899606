"""The sampled DME-DA controller: its torque is the continuous closed loop's at the same state
(the loop's own wiring), the ESO update is the discrete recursion on the control acceleration,
the generated C (libm: sin, cos) equals it bit for bit in double, bad input."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from dmeda_ctrl.config import Config, ESOGains
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout
from dmeda_ctrl.models.codegen_c import generate_c
from dmeda_ctrl.models.codegen_run import FLOAT_BOUND, load_c, verify_c
from dmeda_ctrl.models.discrete_robot import discretise_dme_da
from dmeda_ctrl.models.tracking_loop import closed_loop


def _acceleration(tau, robot):
    """M̄⁻¹ B̄ τ for d = 0 in NumPy: ((τr + τl)/(r m), R (τr − τl)/(r I))."""
    m, inertia, r, b = robot.mass, robot.inertia, robot.wheel_radius, robot.track_width
    return np.array([(tau[0] + tau[1]) / (r * m), 0.5 * b * (tau[0] - tau[1]) / (r * inertia)])


def test_torque_is_the_continuous_loops_and_the_eso_is_the_discrete_recursion():
    cfg = Config(eso=ESOGains.from_bandwidth(30.0))
    loop = closed_loop(cfg, reference="circle")
    c = discretise_dme_da(2e-3, config=cfg)
    obs = c.observers[0]
    rng = np.random.default_rng(6)
    for t in (0.5, 3.0, 7.5):
        x = loop.x0() + np.concatenate([rng.normal(0, 0.05, 5), rng.normal(0, 0.5, 4)])
        out = dict(zip(loop.outputs.name_out(), loop.outputs(x, t, loop.p0, np.zeros(2))))
        ref, tau = np.asarray(out["ref"]).ravel(), np.asarray(out["tau"]).ravel()
        z, y = x[5:], x[:5]
        u, z_next = (np.asarray(v).ravel() for v in c.ctrl_step(z, y, ref))
        np.testing.assert_allclose(u, tau, rtol=1e-12, atol=1e-12)
        acc = _acceleration(u, cfg.robot)
        for ch in (0, 1):
            zc = z[[ch, ch + 2]]
            expect = obs.Phi @ zc + obs.Gamma * acc[ch] + obs.L * (y[3 + ch] - zc[0])
            np.testing.assert_allclose(z_next[[ch, ch + 2]], expect, rtol=1e-12, atol=1e-12)


def test_kinematic_law_open_takes_the_reference_velocities():
    """kinematic_law=False: the command ignores the measured pose; on the reference (zero frame
    errors, the reference velocities) the kinematic law gives V_c = (v_r, ω_r) and
    V̇_c = (v̇_r, ω̇_r), so both steps agree there (1e-12) and differ off it."""
    loop = closed_loop(reference="circle")
    closed, opened = discretise_dme_da(2e-3), discretise_dme_da(2e-3, kinematic_law=False)
    assert opened.kinematic_law is False and "reference velocity command" in opened.describe()[0]
    assert "Kanayama" in closed.describe()[0]
    rng = np.random.default_rng(8)
    for t in (0.5, 3.0, 7.5):
        r = loop.reference.evaluate(t)
        z = rng.normal(0, 0.5, 4)
        y = np.r_[r[0:5]]
        u1, s1 = (np.asarray(v).ravel() for v in closed.ctrl_step(z, y, r))
        u0, s0 = (np.asarray(v).ravel() for v in opened.ctrl_step(z, y, r))
        np.testing.assert_allclose(u0, u1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s0, s1, rtol=1e-12, atol=1e-12)
        off = y + np.r_[rng.normal(0, 0.1, 3), 0.0, 0.0]
        assert np.array_equal(np.asarray(opened.ctrl_step(z, off, r)[0]).ravel(), u0)
        assert np.abs(np.asarray(closed.ctrl_step(z, off, r)[0]).ravel() - u1).max() > 1e-3


def test_limit_delay_and_layout():
    c = discretise_dme_da(1e-3, torque_limit=2.0, delay_samples=2)
    assert c.states.names[4:] == ("tau_r_hist0", "tau_l_hist0", "tau_r_hist1", "tau_l_hist1")
    rng = np.random.default_rng(7)
    y = rng.normal(0, 0.5, (50, 5))
    r = np.tile([1.0, 1.0, 0.3, 0.5, 0.1, 0.0, 0.0], (50, 1))
    u, states = c.run(y, r)
    assert u.shape == (50, 2) and np.all(np.abs(u) <= 2.0) and np.max(np.abs(u)) == 2.0
    np.testing.assert_array_equal(u[:2], 0.0)  # the first N outputs of a delay of N samples
    np.testing.assert_array_equal(u[2:], states[1:-2, 6:8])  # the command computed two samples earlier


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")
def test_generated_c_equals_the_step(tmp_path):
    c = discretise_dme_da(1e-3, "zoh", "current", torque_limit=5.0, delay_samples=1)
    code = generate_c(c, "double", "robot")
    assert code.libm and (code.ny, code.nr, code.nu) == (5, 7, 2)
    assert "#define ROBOT_NY 5" in code.header and "sin(" in code.source and "cos(" in code.source
    v = verify_c(c, load_c(code, tmp_path))
    assert v.bitwise and v.max_ulp == 0.0 and v.passed
    vf = verify_c(c, load_c(generate_c(c, "float", "robot"), tmp_path))
    assert vf.bitwise is None and 0.0 < vf.relative_error <= FLOAT_BOUND and vf.passed


def test_bad_input():
    with pytest.raises(ModelError, match="needs the linear ESO"):
        discretise_dme_da(1e-3, config=Config(eso=ESOGains(alpha=0.5)))
    with pytest.raises(ModelError, match="torque_limit"):
        discretise_dme_da(1e-3, torque_limit=-1.0)
    with pytest.raises(ModelError, match="delay_samples"):
        discretise_dme_da(1e-3, delay_samples=-1)
    with pytest.raises(ModelError, match="period"):
        discretise_dme_da(0.0)


def _history_first(ctrl):
    """*ctrl* with its state layout reordered: the torque history before the observer."""
    states = Layout.concat(
        "state", history=ctrl.states.group("history"), observer=ctrl.states.group("observer")
    )
    return dataclasses.replace(ctrl, states=states)


def test_the_observer_is_the_loops_eso_and_the_start_is_placed_by_the_layout():
    """The observer group has the closed loop's ESO names in order; start_state writes the ESO
    there and zeros in the torque history — also where a layout puts the history first (which
    a literal ``[:4]`` would get wrong); a start of the wrong size is refused."""
    loop = closed_loop()
    ctrl = discretise_dme_da(1e-3, config=loop.config, delay_samples=2)
    assert ctrl.states.group("observer").names == loop.states.group("eso").names
    eso = loop.states.part(loop.x0(), "eso")
    assert np.all(eso[:2] != 0.0)  # V_r: a misplaced start would show
    np.testing.assert_array_equal(ctrl.start_state(eso), np.r_[eso, np.zeros(4)])
    np.testing.assert_array_equal(_history_first(ctrl).start_state(eso), np.r_[np.zeros(4), eso])
    with pytest.raises(
        ModelError, match=r"the observer starts from 4 values \(z1_v, z1_omega, z2_v, z2_omega\), got 3"
    ):
        ctrl.start_state(eso[:3])
