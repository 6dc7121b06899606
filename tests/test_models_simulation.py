"""Closed-loop simulation (``models/simulation.py``): the paper's tracking figures, square-wave
estimation, RK4 against CVODES on a disturbance step, noise seeding, actuation delay, bad input,
the step count and sample limit of ``check_run``, the divergence checks with and without the
monitor, the run's metadata and the given ``p``/``x0``; the CVODES path's pieces, caching,
tolerances and failures are in test_models_simulation_cvodes.py."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from dmeda_ctrl.config import RECOMMENDED_ESO_BANDWIDTH, Config, DynamicGains, ESOGains
from dmeda_ctrl.errors import ConfigError, DivergenceError, LimitError, ModelError, SimulationError
from dmeda_ctrl.models import simulation as sim_mod
from dmeda_ctrl.models.disturbance import DisturbanceSpec, step
from dmeda_ctrl.models.monitor import MonitorOptions
from dmeda_ctrl.models.simulation import check_run, simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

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


def test_parameters_change_without_rebuild():
    from dmeda_ctrl.models.simulation import fixed_step_simulator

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


# -- From the mutation run of models/simulation.py ---------------------------------------------------
# Tests written against mutants of ``models/simulation.py`` that survived (docs/testing.rst).
#
# Cross-checks: the step count against ``ceil(duration/dt)`` computed by hand; the CVODES
# path's cross-checks are in test_models_simulation_cvodes.py.


@pytest.mark.parametrize(
    "duration, dt", [(1.0, 0.3), (1.0, 0.25), (1.0, 0.1), (2.0, 1e-3), (0.7, 0.2), (5.0, 0.5000001)]
)
def test_check_run_counts_steps_to_cover_the_duration(duration, dt):
    """``n = ceil(duration/dt)`` up to a 1e-9 guard, so an exact multiple is not rounded up.

    Written against a mutation-run survivor of models/simulation.py.
    """
    d, h, n = check_run(duration, dt)
    exact = duration / dt
    expected = round(exact) if abs(exact - round(exact)) < 1e-6 else math.ceil(exact)
    assert (d, h, n) == (duration, dt, expected) and isinstance(n, int)
    assert (n - 1) * dt < duration <= n * dt + 1e-12


def test_check_run_delay_and_dt_bounds():
    """Written against a mutation-run survivor of models/simulation.py."""
    assert check_run(1.0, 0.5, "cvodes", delay=0.999)[2] == 2
    with pytest.raises(ModelError, match=r"the delay \(1 s\) must be shorter than the duration \(1 s\)"):
        check_run(1.0, 0.1, delay=1.0)
    with pytest.raises(ModelError, match=r"dt \(1 s\) must be smaller than the duration \(1 s\)"):
        check_run(1.0, 1.0)
    assert check_run(1.0, 0.999999)[2] == 2


def test_final_check_names_the_first_non_finite_sample():
    """Written against a mutation-run survivor of models/simulation.py."""
    times = 0.5 + 0.1 * np.arange(6)
    states = np.ones((6, 3))
    sim_mod._final_check(times, states)  # all finite: no error
    states[4, 2] = np.inf
    states[2, 0] = np.nan
    with pytest.raises(DivergenceError, match=r"diverged at t = 0\.7 s: non-finite state") as info:
        sim_mod._final_check(times, states)
    assert info.value.t == pytest.approx(0.7, abs=1e-12) and info.value.reason == "non-finite state"


@pytest.mark.parametrize("method", ["rk4", "cvodes"])
def test_without_the_monitor_a_diverged_run_is_still_refused(method):
    """Written against a mutation-run survivor of models/simulation.py."""
    loop = closed_loop(reference="line")
    kwargs = dict(dt=0.2) if method == "rk4" else dict(dt=0.1, method="cvodes", max_steps=10**6)
    if method == "rk4":
        with pytest.raises(DivergenceError, match="non-finite state") as info:
            simulate(loop, 20.0, monitor=False, **kwargs)
        assert 0.0 < info.value.t < 20.0
    else:  # the adaptive solver stays finite: a result without a monitor summary
        res = simulate(loop, 1.0, monitor=False, **kwargs)
        assert "monitor" not in res.meta and np.all(np.isfinite(res.states))


@pytest.mark.parametrize("steps_per_chunk", [2, 3, 200])
def test_without_the_monitor_the_first_non_finite_sample_is_found_across_chunks(steps_per_chunk):
    """Without the monitor only chunks whose state sums are not finite are scanned: the
    time reported is still the first non-finite sample's, found here by a full scan of an
    independent run (the diverging line at dt = 0.2 s, non-finite from sample 4 on: in the
    third or second chunk of 2 or 3 steps, in the only one of 200).

    Written against a mutation-run survivor of models/simulation.py.
    """
    from dmeda_ctrl.models.fixed_step import fixed_step_simulator, initial_state, integrate

    loop = closed_loop(reference="line")
    sim = fixed_step_simulator(loop, 0.2, steps_per_chunk=steps_per_chunk)
    x0, p = loop.x0(), loop.p0
    rec = integrate(sim, initial_state(loop, sim, x0, p), p, 101, loop.t0)
    bad = np.flatnonzero(~np.all(np.isfinite(rec["states"]), axis=1))
    assert bad.size and (bad[0] >= steps_per_chunk or steps_per_chunk == 200)
    with pytest.raises(DivergenceError, match="non-finite state") as info:
        sim_mod._simulate_fixed(loop, sim, x0, p, 100, 0, None, {})
    assert info.value.t == pytest.approx(loop.t0 + 0.2 * bad[0], abs=1e-12)


def test_monitor_argument():
    """Written against a mutation-run survivor of models/simulation.py."""
    loop = closed_loop(reference="line")
    assert sim_mod._monitor_options(True) is sim_mod._DEFAULT_MONITOR
    assert sim_mod._monitor_options(False) is None
    for bad in (1, None, "yes"):
        with pytest.raises(ModelError, match="monitor must be True, False or MonitorOptions, got"):
            simulate(loop, 0.5, 0.002, monitor=bad)
    assert "monitor" not in simulate(loop, 0.5, 0.002, monitor=False).meta
    assert simulate(loop, 0.5, 0.002).meta["monitor"]["probes"] >= 1
    mine = MonitorOptions(speed_margin=3.0)
    assert sim_mod._monitor_options(mine) is mine
    assert simulate(loop, 0.5, 0.002, monitor=mine).meta["monitor"]["speed_bound_m_s"] == pytest.approx(
        10.0 * 0.5 + 3.0
    )  # speed_factor · v_ref + speed_margin, as the default 15 = 10 · 0.5 + 10


@pytest.mark.parametrize(
    "seed, expected", [(3, 3), (np.int64(4), 4), (True, None), (None, None), (np.random.default_rng(1), None)]
)
def test_meta_records_integer_seeds_only(seed, expected):
    """Written against a mutation-run survivor of models/simulation.py."""
    meta = sim_mod._meta(closed_loop(reference="line"), "rk4", 0.01, 1.0, seed)
    assert meta["seed"] == expected and (expected is None or type(meta["seed"]) is int)


def test_meta_describes_the_run_and_its_delay():
    """Written against a mutation-run survivor of models/simulation.py."""
    opts = ClosedLoopOptions(torque_limit=50.0, use_eso=False, delay_signal="command", noise=0.01)
    loop = closed_loop(reference="circle", options=opts)
    meta = sim_mod._meta(loop, "cvodes", 0.02, 3.0, 7)
    assert meta == {
        "method": "cvodes",
        "dt": 0.02,
        "duration": 3.0,
        "seed": 7,
        "controller": "dme-da",
        "reference": "circle",
        "disturbance": "constant",
        "noise": 0.01,
        "torque_limit": 50.0,
        "use_eso": False,
        "delay_signal": "command",
    }
    plain = closed_loop(reference="line")
    delayed = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.01, pade_order=1))
    for meta in (simulate(plain, 0.2, 0.002).meta, simulate(plain, 0.2, 0.01, method="cvodes").meta):
        assert meta["delay"] == 0.0 and "delay_method" not in meta
    shift = simulate(delayed, 0.2, 0.005).meta
    assert (shift["delay"], shift["delay_method"]) == (pytest.approx(0.01), "shift")
    pade = simulate(delayed, 0.2, 0.005, delay_method="pade").meta
    assert (pade["delay"], pade["delay_method"]) == (0.01, "pade1")
    cv = simulate(delayed, 0.2, 0.005, method="cvodes").meta
    assert (cv["delay"], cv["delay_method"], cv["rtol"], cv["max_steps"]) == (0.01, "pade1", 1e-8, 100_000)


def test_simulator_of_another_step_and_noise_with_cvodes_are_refused():
    """Written against a mutation-run survivor of models/simulation.py."""
    loop = closed_loop(reference="line")
    for method in ("rk4", "cvodes"):  # checked before any work, whatever the method
        with pytest.raises(ModelError, match="delay_method must be one of shift, pade, got 'smith'"):
            simulate(loop, 0.2, 0.01, method=method, delay_method="smith")
    sim = sim_mod.fixed_step_simulator(loop, 0.002)
    assert simulate(loop, 0.2, 0.002, simulator=sim).t.size == 101
    with pytest.raises(ModelError, match="simulator was built for dt=0.002, not 0.001"):
        simulate(loop, 0.2, 0.001, simulator=sim)
    noisy = closed_loop(reference="line", options=ClosedLoopOptions(noise=0.01))
    with pytest.raises(ModelError, match="measurement noise needs method='rk4'"):
        simulate(noisy, 0.2, 0.01, method="cvodes")
    with pytest.raises(ConfigError, match="wall_time must be > 0"):
        simulate(loop, 0.2, 0.01, method="cvodes", wall_time=0.0)


def test_the_samples_limit_counts_the_initial_sample(monkeypatch):
    """``duration/dt`` steps are ``duration/dt + 1`` samples: exactly at the limit passes.

    Written against a mutation-run survivor of models/simulation.py.
    """
    monkeypatch.setenv("DMEDA_MAX_SAMPLES", "11")
    assert check_run(1.0, 0.1)[2] == 10
    with pytest.raises(LimitError, match="DMEDA_MAX_SAMPLES"):
        check_run(1.1, 0.1)
    monkeypatch.setenv("DMEDA_MAX_SAMPLES", "10")
    with pytest.raises(LimitError, match="DMEDA_MAX_SAMPLES"):
        check_run(1.0, 0.1)


def test_p_and_x0_of_the_right_size_must_still_be_finite():
    """Written against a mutation-run survivor of models/simulation.py."""
    loop = closed_loop(reference="line")
    bad_p, bad_x = loop.p0.copy(), loop.x0()
    bad_p[3], bad_x[4] = np.nan, np.inf
    with pytest.raises(ModelError, match="p must be 19 finite numbers"):
        simulate(loop, 0.1, 0.002, p=bad_p)
    with pytest.raises(ModelError, match="x0 must be 9 finite numbers"):
        simulate(loop, 0.1, 0.002, x0=bad_x)
    with pytest.raises(ModelError, match="p must be 19 finite numbers"):
        simulate(loop, 0.1, 0.002, p=np.ones(18))
    with pytest.raises(ModelError, match="x0 must be 9 finite numbers"):
        simulate(loop, 0.1, 0.002, x0=np.ones(10))


@pytest.mark.parametrize("method", ["rk4", "cvodes"])
def test_given_p_and_x0_are_the_ones_simulated(method):
    """Written against a mutation-run survivor of models/simulation.py."""
    loop = closed_loop(reference="line")
    x0 = loop.x0(0.2)
    x0[3] = 0.2
    base = simulate(loop, 0.3, 0.002, method=method, x0=x0)
    np.testing.assert_array_equal(base.states[0], x0)
    same = simulate(loop, 0.3, 0.002, method=method, x0=x0, p=loop.p0.tolist())
    np.testing.assert_array_equal(same.states, base.states)
    other = simulate(loop, 0.3, 0.002, method=method, x0=x0, p=loop.parameter_vector(kv=20.0))
    assert np.abs(other.states[:, 3] - base.states[:, 3]).max() > 1e-2  # a slower velocity loop
    offset = simulate(loop, 0.3, 0.002, method=method, initial_offset=0.2)
    np.testing.assert_allclose(offset.states[0], loop.x0(0.2), atol=0)


def test_cvodes_and_rk4_monitor_the_same_problem():
    """Both paths derive the monitor's bounds from the run's duration: equal bounds for the
    same run, larger ones for a longer run (the line's box grows with it).

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="line")
    rk4 = simulate(loop, 2.0, 0.002, initial_offset=0.1).meta["monitor"]
    cv = simulate(loop, 2.0, 0.002, method="cvodes", initial_offset=0.1).meta["monitor"]
    longer = simulate(loop, 4.0, 0.01, method="cvodes", initial_offset=0.1).meta["monitor"]
    assert cv["probes"] == 0 and rk4["probes"] >= 1
    assert cv["position_bound_m"] == pytest.approx(rk4["position_bound_m"], rel=1e-12)
    assert longer["position_bound_m"] > cv["position_bound_m"] + 1.0


def test_cvodes_checks_the_initial_state():
    """The monitor sees x0 itself: a state beyond the state bound is refused at t0.

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="line")
    x0 = loop.x0()
    x0[7] = 2e8  # z2_v beyond MonitorOptions.state_bound = 1e8
    for method, dt in (("cvodes", 0.01), ("rk4", 0.002)):
        with pytest.raises(DivergenceError, match=r"diverged at t = 0 s") as info:
            simulate(loop, 0.1, dt, method=method, x0=x0)
        assert info.value.t == 0.0
