"""Closed-loop simulation: paper tracking figures, square-wave estimation, RK4 vs CVODES,
noise seeding, actuation delay, bad input, outputs."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from dmeda_ctrl.config import RECOMMENDED_ESO_BANDWIDTH, Config, DynamicGains, ESOGains
from dmeda_ctrl.errors import ConfigError, LimitError, ModelError, SimulationError
from dmeda_ctrl.models import compiled as compiled_mod
from dmeda_ctrl.models.closed_loop import ClosedLoopOptions, closed_loop
from dmeda_ctrl.models.disturbance import DisturbanceSpec, step
from dmeda_ctrl.models.fixed_step import clear_cache
from dmeda_ctrl.models.simulate import simulate

PAPER = Config(eso=ESOGains.paper())


@pytest.mark.parametrize("reference, bound", [("line", 0.10), ("circle", 0.20)])
def test_paper_gains_track_under_paper_disturbance(reference, bound):
    loop = closed_loop(PAPER, reference, "constant")
    res = simulate(loop, 20.0, dt=1e-3, initial_offset=0.3)
    m = res.metrics
    assert m.position_error_max == pytest.approx(0.3, abs=1e-9)  # starts 0.3 m off
    assert m.steady_position_error_max <= bound  # paper's own figures
    assert m.position_error_final < 0.01  # converged
    assert res.meta["compiled"] is True


def _square(gains):
    loop = closed_loop(Config(eso=gains), "line", "square")
    return simulate(loop, 300.0, dt=2e-3).metrics


def test_square_wave_estimation_paper_vs_tuned(record_property, capsys):
    """The Fig. 10 test: ±10 m/s², period 100 s, 300 s; error outside 2 s after each edge."""
    paper = _square(ESOGains.paper())
    tuned = _square(ESOGains.from_bandwidth(RECOMMENDED_ESO_BANDWIDTH))
    record_property("square_paper_max", paper.disturbance_estimate_error_max)
    record_property("square_tuned_max", tuned.disturbance_estimate_error_max)
    with capsys.disabled():
        print(
            f"\nsquare-wave |z2 - x_t| max outside edge windows: paper {paper.disturbance_estimate_error_max:.4g}"
            f" (rms {paper.disturbance_estimate_error_rms:.4g}), tuned ω_o={RECOMMENDED_ESO_BANDWIDTH:g}: "
            f"{tuned.disturbance_estimate_error_max:.4g} (rms {tuned.disturbance_estimate_error_rms:.4g}) m/s²"
        )
    assert tuned.disturbance_estimate_error_max <= 0.5
    # the paper's slow pole (−0.69) leaves e^{-1.38}·20 ≈ 5 m/s² two seconds after an edge
    assert 2.0 < paper.disturbance_estimate_error_max < 10.0


def test_rk4_compiled_agrees_with_cvodes_across_a_disturbance_step():
    spec = DisturbanceSpec("step", step(3.0, 4.0, "accel_v") + step(-2.0, 7.5, "force_theta"), True)
    loop = closed_loop(PAPER, "circle", spec)
    a = simulate(loop, 12.0, dt=1e-3)
    b = simulate(loop, 12.0, dt=1e-3, method="cvodes", rtol=1e-10, atol=1e-12)
    assert b.meta["method"] == "cvodes" and a.t.shape == b.t.shape
    assert np.ptp(a.z2[:, 0]) > 2.0  # the steps really act
    # tolerance: 1e-6 on every state (RK4 at 1 ms, edges on the grid, CVODES piecewise)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-6)
    np.testing.assert_allclose(a.z2, b.z2, rtol=0, atol=1e-6)
    # a fast friction sign change (ω through the tanh(ω/0.01) zone in ~40 µs after a 0.1 m
    # offset) is not resolved by a 1 ms step: agreement drops to ~1e-3
    c = simulate(loop, 3.0, dt=1e-3, initial_offset=0.1)
    d = simulate(loop, 3.0, dt=1e-3, method="cvodes", initial_offset=0.1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(c.states, d.states, rtol=0, atol=1e-3)


def test_noise_is_seeded_and_reproducible():
    loop = closed_loop(reference="line", options=ClosedLoopOptions(noise=0.2))
    a = simulate(loop, 5.0, dt=1e-3, seed=7)
    b = simulate(loop, 5.0, dt=1e-3, seed=7)
    c = simulate(loop, 5.0, dt=1e-3, seed=8)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, c.states)
    clean = simulate(closed_loop(reference="line"), 5.0, dt=1e-3)
    assert a.metrics.velocity_error_rms > 10 * clean.metrics.velocity_error_rms
    assert a.metrics.steady_position_error_max < 0.10
    gen = simulate(loop, 5.0, dt=1e-3, seed=np.random.default_rng(7))
    np.testing.assert_array_equal(gen.states, a.states)
    with pytest.raises(ModelError, match="noise needs method='rk4'"):
        simulate(loop, 1.0, method="cvodes")


def _delay_config():
    # K_f·T must stay below π/2 for a delayed velocity loop: kv = komega = 5 with T = 0.1 s
    return Config(dynamic=DynamicGains(kv=5.0, komega=5.0))


def test_delay_100ms_shift_register_is_exact_and_tracks():
    opts = ClosedLoopOptions(delay=0.1, eso_input="applied")
    loop = closed_loop(_delay_config(), "line", "constant", options=opts)
    res = simulate(loop, 20.0, dt=1e-3, initial_offset=0.5)
    assert res.meta["delay"] == pytest.approx(0.1) and res.meta["delay_method"] == "shift"
    assert res.states.shape[1] == loop.n_core
    np.testing.assert_array_equal(res.torques[:100], np.tile(res.torque_commands[0], (100, 1)))
    np.testing.assert_allclose(res.torques[100:], res.torque_commands[:-100], rtol=0, atol=0)
    assert res.metrics.position_error_final < 0.02
    assert res.metrics.overshoot_percent > 0.0
    pade = simulate(loop, 20.0, dt=1e-3, initial_offset=0.5, delay_method="pade")
    assert pade.states.shape[1] == loop.n_states and pade.meta["delay_method"] == "pade2"
    assert pade.metrics.position_error_final < 0.02
    assert abs(pade.metrics.overshoot_percent - res.metrics.overshoot_percent) < 10.0


def test_command_delay_keeps_paper_gains_stable():
    """A 100 ms delay of the velocity set-point (not the torque) leaves the inner loop intact."""
    opts = ClosedLoopOptions(delay=0.1, delay_signal="command")
    loop = closed_loop(PAPER, "line", "constant", options=opts)
    assert loop.delay_width == 4 and loop.n_states == loop.n_core + 8
    res = simulate(loop, 20.0, dt=1e-3, initial_offset=0.5)
    assert res.metrics.position_error_final < 0.01 and res.metrics.overshoot_percent > 0.0
    pade = simulate(loop, 20.0, dt=1e-3, initial_offset=0.5, delay_method="pade")
    assert pade.metrics.position_error_final < 0.01
    assert abs(pade.metrics.overshoot_percent - res.metrics.overshoot_percent) < 5.0
    cv = simulate(loop, 5.0, dt=1e-2, method="cvodes", initial_offset=0.5)
    np.testing.assert_allclose(
        cv.states[:, :9], pade.states[:5001:10, :9], rtol=0, atol=1e-3
    )  # friction switch, see above
    no_delay = simulate(closed_loop(PAPER, "line", "constant"), 20.0, dt=1e-3, initial_offset=0.5)
    assert res.metrics.overshoot_percent > no_delay.metrics.overshoot_percent


def test_paper_dynamic_gain_is_unstable_with_100ms_delay():
    """K_f = 100 with T = 0.1 s violates K_f·T < π/2: the loop diverges (reported clearly)."""
    loop = closed_loop(PAPER, "line", "constant", options=ClosedLoopOptions(delay=0.1))
    with pytest.raises(SimulationError, match="diverged"):
        simulate(loop, 10.0, dt=1e-3, initial_offset=0.5)


def test_torque_limit_and_eso_switch():
    loop = closed_loop(reference="line", options=ClosedLoopOptions(torque_limit=1.0))
    res = simulate(loop, 5.0, dt=1e-3, initial_offset=0.3)
    assert np.max(np.abs(res.torques)) <= 1.0 + 1e-12
    assert np.isclose(np.max(np.abs(res.torques)), 1.0)
    on = simulate(closed_loop(PAPER, "line", "constant"), 10.0, dt=1e-3, initial_offset=0.3)
    off = simulate(
        closed_loop(PAPER, "line", "constant", options=ClosedLoopOptions(use_eso=False)),
        10.0,
        dt=1e-3,
        initial_offset=0.3,
    )
    assert off.metrics.steady_position_error_max > 3 * on.metrics.steady_position_error_max
    # the observer still runs passively when its compensation is off
    assert off.metrics.disturbance_estimate_error_max < 1.0


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"duration": -1.0}, ConfigError, "duration must be > 0"),
        ({"duration": float("nan")}, ConfigError, "duration must be finite"),
        ({"duration": 1.0, "dt": 0.0}, ConfigError, "dt must be > 0"),
        ({"duration": 1.0, "dt": 2.0}, ModelError, r"dt \(2 s\) must be smaller than the duration \(1 s\)"),
        ({"duration": 1.0, "dt": 1.0}, ModelError, "must be smaller than the duration"),
        ({"duration": 1.0, "dt": -1e-3}, ConfigError, "dt must be > 0"),
        ({"duration": 1e7, "dt": 1e-3}, LimitError, "DMEDA_MAX_SAMPLES"),
        ({"duration": 1.0, "method": "euler"}, ModelError, "method must be one of rk4, cvodes"),
        ({"duration": 1.0, "x0": np.zeros(3)}, ModelError, "x0 must be 9 finite numbers"),
        ({"duration": 1.0, "p": np.full(18, np.nan)}, ModelError, "p must be 19 finite numbers"),
        ({"duration": 1.0, "delay_method": "smith"}, ModelError, "delay_method"),
    ],
)
def test_bad_simulation_input(kwargs, error, match):
    loop = closed_loop(reference="line")
    with pytest.raises(error, match=match):
        simulate(loop, **kwargs)


def test_vm_fallback_without_compiler_gives_same_result(monkeypatch, tmp_path):
    loop = closed_loop(reference="circle")
    fast = simulate(loop, 2.0, dt=1e-3)
    monkeypatch.setattr(compiled_mod, "_compiler", lambda: None)
    clear_cache()  # the compiled simulator of the first run is kept in memory
    with pytest.warns(RuntimeWarning, match="no C compiler found"):
        slow = simulate(loop, 2.0, dt=1e-3)
    assert slow.meta["compiled"] is False
    clear_cache()
    np.testing.assert_allclose(slow.states, fast.states, rtol=1e-12, atol=1e-12)


def test_compile_cache_is_reused(tmp_path):
    import casadi as ca

    x = ca.SX.sym("x", 2)
    f = ca.Function("cache_probe", [x], [ca.sin(x) * 3])
    first = compiled_mod.compile_function(f, directory=tmp_path)
    second = compiled_mod.compile_function(f, directory=tmp_path)
    assert first.compiled and not first.cached and second.cached and first.path == second.path
    np.testing.assert_allclose(np.asarray(second.function([0.1, 0.2])).ravel(), 3 * np.sin([0.1, 0.2]))
    assert not list(tmp_path.glob(".build_*"))  # no temporary leftovers


def test_result_outputs_csv_plot_dict(tmp_path):
    loop = closed_loop(reference="circle")
    res = simulate(loop, 3.0, dt=1e-3, initial_offset=0.1)
    assert res.t[0] == 0.0 and res.t[-1] == pytest.approx(3.0) and res.states.shape == (3001, 9)
    assert res.refs.shape == (3001, 7) and res.z2.shape == res.xt.shape == (3001, 2)
    np.testing.assert_allclose(res.position_error, np.hypot(res.errors[:, 0], res.errors[:, 1]), atol=1e-12)
    d = res.to_dict()
    for key in (
        "position_error_max",
        "position_error_rms",
        "steady_position_error_max",
        "disturbance_estimate_error_max",
        "overshoot_percent",
    ):
        assert key in d
    json.dumps(d["meta"])
    csv = res.save_csv(tmp_path / "run.csv", every=10)
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "x", "y"] and "z2_v_est" in header and "xt_v" in header
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (301, len(header))
    res.plot(tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 10_000
    with pytest.raises(ModelError, match="unknown state 'vv'"):
        res.state("vv")


def test_parameters_change_without_rebuild():
    from dmeda_ctrl.models.simulate import fixed_step_simulator

    loop = closed_loop(reference="line", disturbance_spec="square")
    sim = fixed_step_simulator(loop, 2e-3)
    slow = simulate(loop, 60.0, dt=2e-3, simulator=sim, p=loop.parameter_vector(eso_beta1=4.0, eso_beta2=4.0))
    fast = simulate(loop, 60.0, dt=2e-3, simulator=sim)
    assert slow.metrics.disturbance_estimate_error_max > 10 * fast.metrics.disturbance_estimate_error_max
    assert not math.isclose(slow.metrics.itae_position, fast.metrics.itae_position)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ModelError, match="simulator was built for dt=0.002"):
            simulate(loop, 1.0, dt=1e-3, simulator=sim)


def test_demo_track_stage_tracks_the_planned_reference(tmp_path):
    from dmeda_ctrl.demo import DemoContext
    from dmeda_ctrl.demo.track import track_stage
    from dmeda_ctrl.models.reference import circle_reference, save_reference

    save_reference(circle_reference(), tmp_path / "reference.json", times=np.linspace(0.0, 4.0, 41))
    ctx = DemoContext(
        out=tmp_path,
        config=Config(),
        seed=1,
        rng=np.random.default_rng(1),
        quick=True,
        results={"plan": {"reference": "reference.json"}},
    )
    summary = track_stage(ctx)
    assert summary["files"] == ["tracking.png", "tracking.csv", "tracking.json"]
    assert all((tmp_path / f).is_file() for f in summary["files"])
    assert summary["reference"] == "reference" and summary["duration"] == pytest.approx(6.0)
    assert summary["position_error_max"] < 0.05
    saved = json.loads((tmp_path / "tracking.json").read_text())
    assert saved["position_error_max"] == pytest.approx(summary["position_error_max"])
