"""Closed-loop simulation: paper tracking figures, square-wave estimation, RK4 vs CVODES,
noise seeding, actuation delay, bad input, outputs."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.config import RECOMMENDED_ESO_BANDWIDTH, Config, DynamicGains, ESOGains
from dmeda_ctrl.errors import ConfigError, DivergenceError, LimitError, ModelError, SimulationError
from dmeda_ctrl.models import simulation as sim_mod
from dmeda_ctrl.models.disturbance import DisturbanceSpec, step
from dmeda_ctrl.models.monitor import MonitorOptions
from dmeda_ctrl.models.simulation import check_run, cvodes_wall_time, simulate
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
# Cross-checks: the step count against ``ceil(duration/dt)`` computed by hand, the CVODES
# run against a piece-free scipy ``solve_ivp`` (DOP853) on the same ``ClosedLoop.f``, the
# piecing of the CVODES grid against its definition (pieces between jump times, at most
# ``_CVODES_PIECE`` samples, covering every sample exactly once).


def _dop853_reference(loop, times, x0, edges):
    """States at *times* from one scipy DOP853 run (rtol 1e-11) per smooth interval between
    the *edges* (jump times, with the run's start and end), each started from the last."""
    x, ref = x0, [x0]
    for a, b in zip(edges[:-1], edges[1:]):
        grid = times[(times > a + 1e-12) & (times <= b + 1e-12)]
        end = max(b, grid[-1]) if grid.size else b  # the last sample may sit 1e-16 after the edge
        t_eval = np.append(grid, end) if not grid.size or grid[-1] < end else grid
        sol = solve_ivp(
            lambda tt, s: loop.rhs(s, tt), (a, end), x, "DOP853", t_eval=t_eval, rtol=1e-11, atol=1e-12
        )
        ref.extend(sol.y.T[: grid.size])
        x = sol.y[:, -1]
    return np.array(ref)


def test_cvodes_wall_time_from_the_environment(monkeypatch):
    """Written against a mutation-run survivor of models/simulation.py."""
    monkeypatch.delenv("DMEDA_CVODES_WALL_TIME", raising=False)
    assert cvodes_wall_time() == 600.0
    monkeypatch.setenv("DMEDA_CVODES_WALL_TIME", "  ")
    assert cvodes_wall_time() == 600.0
    monkeypatch.setenv("DMEDA_CVODES_WALL_TIME", " 12.5 ")
    assert cvodes_wall_time() == 12.5
    for bad in ("abc", "-3", "0", "nan"):
        monkeypatch.setenv("DMEDA_CVODES_WALL_TIME", bad)
        with pytest.raises(
            ConfigError, match=f"DMEDA_CVODES_WALL_TIME must be a number of seconds > 0, got '{bad}'"
        ):
            cvodes_wall_time()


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


@pytest.mark.parametrize("dt", [1e-3, 0.003, 0.1])
def test_pieces_cover_every_sample_once_between_jump_times(dt):
    """Written against a mutation-run survivor of models/simulation.py."""
    t0, t_end = 0.0, 3.0
    times = t0 + dt * np.arange(int(math.ceil(t_end / dt - 1e-9)) + 1)
    bounds = [t0, 0.4, 1.25, times[-1]]
    pieces = sim_mod._pieces(times, bounds, dt)
    idx = np.concatenate([p[1] for p in pieces])
    np.testing.assert_array_equal(idx, np.arange(1, times.size))  # every sample after t0, once, in order
    size = max(1, min(sim_mod._CVODES_PIECE, int(round(sim_mod._CVODES_PIECE_SECONDS / dt))))
    assert max(p[1].size for p in pieces) == size or len(pieces) == len(bounds) - 1
    for (a, part, b), (a2, _, _) in zip(pieces, pieces[1:] + [(times[-1], None, None)]):
        assert part.size <= size and a < b
        assert np.all(times[part] > a) and np.all(times[part] <= b + 1e-12)
        assert not any(a < e < b for e in bounds)  # no jump time inside a piece
        assert a2 == pytest.approx(b)  # contiguous
    assert pieces[0][0] == t0 and pieces[-1][2] == times[-1]


def test_cvodes_across_steps_matches_solve_ivp():
    """The piecewise CVODES run against one scipy DOP853 run per smooth interval (1e-6).

    Written against a mutation-run survivor of models/simulation.py.
    """
    dist = DisturbanceSpec("steps", step(2.0, 0.35, "accel_v") + step(-1.5, 0.8, "accel_omega"), True)
    loop = closed_loop(reference="circle", disturbance_spec=dist)
    res = simulate(loop, 1.2, 0.01, method="cvodes", initial_offset=0.1, rtol=1e-10, atol=1e-12)
    assert res.t.size == 121
    ref = _dop853_reference(loop, res.t, loop.x0(0.1), [0.0, 0.35, 0.8, 1.2])
    np.testing.assert_allclose(res.states, ref, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("dt, size", [(1e-4, 500), (1e-3, 500), (0.01, 50), (0.3, 2), (2.0, 1)])
def test_cvodes_pieces_hold_at_most_500_samples_and_about_half_a_second(dt, size):
    """The documented granularity of the checks: 500 samples or 0.5 s of simulated time,
    whichever is fewer samples (at least one).

    Written against a mutation-run survivor of models/simulation.py.
    """
    n = 2000 if dt < 0.1 else 20
    times = dt * np.arange(n + 1)
    pieces = sim_mod._pieces(times, [0.0, float(times[-1])], dt)
    sizes = [p[1].size for p in pieces]
    assert sizes[:-1] == [size] * (len(sizes) - 1) and 0 < sizes[-1] <= size and sum(sizes) == n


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


def test_a_non_finite_cvodes_result_without_monitor_is_refused(monkeypatch):
    """Never a result of garbage: states with a NaN row from the integrator raise.

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="line")

    def nan_run(loop_, x0, p, times, tol, budget, mon):
        out = np.tile(x0, (times.size, 1))
        out[7:, 3] = np.nan
        return out

    monkeypatch.setattr(sim_mod, "_run_cvodes", nan_run)
    with pytest.raises(DivergenceError, match=r"diverged at t = 0\.07 s: non-finite state"):
        simulate(loop, 0.2, 0.01, method="cvodes", monitor=False)


def test_cvodes_integrators_are_cached_per_loop_and_bounded():
    """Written against a mutation-run survivor of models/simulation.py."""
    loop = closed_loop(reference="line")
    tol = (1e-8, 1e-10)
    a = sim_mod._cvodes_integrator(loop, (0.1, 0.2), tol, 1000)
    assert sim_mod._cvodes_integrator(loop, (0.1, 0.2), tol, 1000) is a
    assert sim_mod._cvodes_integrator(loop, (0.1, 0.2), tol, 2000) is not a
    sizes = []
    for k in range(40):
        sim_mod._cvodes_integrator(loop, (0.01 * (k + 1),), tol, 1000)
        sizes.append(len(sim_mod._INTEGRATORS[loop]))
    assert max(sizes) == 17 and min(sizes) == 1  # cleared once it holds more than 16
    # a cached integrator computes what a new one does
    fresh = sim_mod._cvodes_integrator(loop, (0.3,), tol, 999)
    again = sim_mod._cvodes_integrator(loop, (0.3,), tol, 999)
    x = loop.x0(0.2)
    arg = dict(x0=x, p=np.append(loop.p0, 0.0))
    np.testing.assert_array_equal(np.asarray(fresh(**arg)["xf"]), np.asarray(again(**arg)["xf"]))


def test_cvodes_tolerances_reach_the_solver():
    """Each tolerance reaches CVODES: loosening rtol or atol changes the result (by more than
    1e-10, differently), and both stay near the tight solution (1e-2, relative 1e-3).

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="circle")
    kw = dict(method="cvodes", initial_offset=0.3)
    tight = simulate(loop, 1.0, 0.01, rtol=1e-12, atol=1e-12, **kw).states
    loose_r = simulate(loop, 1.0, 0.01, rtol=1e-4, atol=1e-12, **kw).states
    loose_a = simulate(loop, 1.0, 0.01, rtol=1e-12, atol=1e-4, **kw).states
    assert np.abs(loose_r - tight).max() > 1e-10 and np.abs(loose_a - tight).max() > 1e-10
    np.testing.assert_allclose(loose_r, tight, rtol=1e-3, atol=1e-2)
    np.testing.assert_allclose(loose_a, tight, rtol=1e-3, atol=1e-2)
    assert not np.array_equal(loose_r, loose_a)


@pytest.mark.parametrize(
    "text, kind",
    [
        ("Error in Function\nCV_TOO_MUCH_WORK at t=0.1", "budget"),
        ("Integrator: Too Much Work", "budget"),
        ("first line\nsecond line\nCVodeSStolerances returned CV_ILL_INPUT", "failed"),
        ("", "failed"),
    ],
)
def test_cvodes_errors_are_told_apart(monkeypatch, text, kind):
    """The step-budget error (by its text, any case) versus any other CVODES failure,
    reported with the last line of CasADi's message (or the exception's repr).

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="line")

    def failing(*args, **kwargs):
        def call(**_):
            raise RuntimeError(text)

        return call

    monkeypatch.setattr(sim_mod, "_cvodes_integrator", failing)
    if kind == "budget":
        with pytest.raises(sim_mod._TooMuchWork):
            sim_mod._cvodes_piece(loop, loop.x0(), loop.p0, 0.25, (0.1,), (1e-8, 1e-10), 100)
        with pytest.raises(
            SimulationError, match=r"CVODES needed more than 7 steps between two output samples after t = 0 s"
        ):
            simulate(loop, 0.2, 0.01, method="cvodes", max_steps=7)
    else:
        last = text.splitlines()[-1] if text else "RuntimeError('')"
        with pytest.raises(SimulationError, match=r"CVODES failed after t = 0\.25 s: ") as info:
            sim_mod._cvodes_piece(loop, loop.x0(), loop.p0, 0.25, (0.1,), (1e-8, 1e-10), 100)
        assert str(info.value) == f"CVODES failed after t = 0.25 s: {last}"


@pytest.mark.parametrize("mode", ["none", "fail", "diverge"])
def test_a_piece_out_of_steps_is_redone_sample_by_sample(monkeypatch, mode):
    """The whole piece runs out of steps; each sample is then integrated alone from the
    previous one (offsets t_k − t_{k−1}), checked by the monitor, and the budget error
    names the sample where it ran out (or the piece's end).

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="line")
    real, calls = sim_mod._cvodes_piece, []

    def fake(loop_, xk, p, a, offsets, tol, max_steps):
        calls.append((round(a, 12), tuple(round(o, 12) for o in offsets)))
        if len(offsets) > 1 or (mode == "fail" and a > 0.025):
            raise sim_mod._TooMuchWork()
        res = real(loop_, xk, p, a, offsets, tol, max_steps)
        if mode == "diverge" and a > 0.015:
            res = res + 1e3
        return res

    monkeypatch.setattr(sim_mod, "_cvodes_piece", fake)
    if mode == "diverge":
        with pytest.raises(DivergenceError, match=r"diverged at t = 0\.03 s"):
            simulate(loop, 0.05, 0.01, method="cvodes")
        return
    with pytest.raises(SimulationError, match="CVODES needed more than 100000 steps") as info:
        simulate(loop, 0.05, 0.01, method="cvodes")
    stop = 0.03 if mode == "fail" else 0.05
    assert f"after t = {stop:g} s" in str(info.value)
    singles = [(0.0, (0.01,)), (0.01, (0.01,)), (0.02, (0.01,)), (0.03, (0.01,)), (0.04, (0.01,))]
    assert calls[0] == (0.0, (0.01, 0.02, 0.03, 0.04, 0.05))
    assert calls[1:] == singles[: 4 if mode == "fail" else 5]


def test_cvodes_from_a_reference_starting_at_t0_2(monkeypatch):
    """A table reference from t = 2 s: the run starts at t0 = 2, is cut into 0.5 s pieces
    (2 CVODES calls for 1 s at dt = 0.01) and agrees with solve_ivp on ``loop.f`` (1e-6).

    Written against a mutation-run survivor of models/simulation.py.
    """
    from dmeda_ctrl.models.reference import table_reference

    t = np.linspace(2.0, 10.0, 81)
    ref = table_reference(
        t, 0.5 * (t - 2.0), 0.1 * np.ones_like(t), np.zeros_like(t), 0.5 * np.ones_like(t), np.zeros_like(t)
    )
    loop = closed_loop(reference=ref)
    assert loop.t0 == 2.0
    real, calls = sim_mod._cvodes_piece, []

    def counting(*args):
        calls.append(args[3])
        return real(*args)

    res = simulate(loop, 1.0, 0.01, method="cvodes", initial_offset=0.2, rtol=1e-10, atol=1e-12)
    ref = _dop853_reference(loop, res.t, loop.x0(0.2), [2.0, float(res.t[-1])])
    np.testing.assert_allclose(res.states, ref, rtol=1e-6, atol=1e-6)
    monkeypatch.setattr(sim_mod, "_cvodes_piece", counting)
    simulate(loop, 1.0, 0.01, method="cvodes", initial_offset=0.2)
    assert calls == [2.0, 2.5]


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


def test_jump_times_at_the_start_and_the_end_are_not_inside_the_run():
    """Written against a mutation-run survivor of models/simulation.py."""
    dist = DisturbanceSpec("edges", step(1.0, 0.0, "accel_v") + step(-2.0, 0.3, "accel_v"), True)
    loop = closed_loop(reference="line", disturbance_spec=dist)
    res = simulate(loop, 0.3, 0.01, method="cvodes", initial_offset=0.1, rtol=1e-10, atol=1e-12)
    ref = _dop853_reference(loop, res.t, loop.x0(0.1), [0.0, float(res.t[-1])])
    np.testing.assert_allclose(res.states, ref, rtol=1e-6, atol=1e-6)


def test_jump_times_off_the_grid_and_closer_than_dt():
    """Edges at 0.105 and 0.107 s (dt = 0.01): a piece ends between samples, one holds no
    sample at all; the run still equals piecewise solve_ivp (1e-6).

    Written against a mutation-run survivor of models/simulation.py.
    """
    dist = DisturbanceSpec("close", step(3.0, 0.105, "accel_v") + step(-3.0, 0.107, "accel_omega"), True)
    loop = closed_loop(reference="line", disturbance_spec=dist)
    res = simulate(loop, 0.3, 0.01, method="cvodes", initial_offset=0.1, rtol=1e-10, atol=1e-12)
    ref = _dop853_reference(loop, res.t, loop.x0(0.1), [0.0, 0.105, 0.107, 0.3])
    np.testing.assert_allclose(res.states, ref, rtol=1e-6, atol=1e-6)


def test_wall_time_is_checked_between_pieces_only():
    """A run that needs one piece finishes however small the wall-time limit; with two
    pieces the limit stops it at the first piece's end.

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="line")
    res = simulate(loop, 0.2, 0.01, method="cvodes", wall_time=1e-9)
    assert res.t.size == 21 and np.all(np.isfinite(res.states))
    with pytest.raises(
        SimulationError, match=r"CVODES stopped at t = 0\.5 s of 0\.8 s after .* \(limit 1e-09 s;"
    ):
        simulate(loop, 0.8, 0.01, method="cvodes", wall_time=1e-9)


def test_a_single_sample_is_one_piece():
    """Written against a mutation-run survivor of models/simulation.py."""
    pieces = sim_mod._pieces(np.array([0.0, 2.0]), [0.0, 2.0], 2.0)
    assert len(pieces) == 1 and pieces[0][0] == 0.0 and list(pieces[0][1]) == [1] and pieces[0][2] == 2.0


def test_cvodes_divergence_after_the_start_is_caught_by_the_monitor():
    """A saturated robot pushed by 1000 m/s² from t = 0.2 s leaves the speed bound: the
    CVODES path raises at the first piece that shows it, not a result.

    Written against a mutation-run survivor of models/simulation.py.
    """
    dist = DisturbanceSpec("push", step(1000.0, 0.2, "accel_v"), True)
    loop = closed_loop(reference="line", disturbance_spec=dist, options=ClosedLoopOptions(torque_limit=1.0))
    with pytest.raises(DivergenceError, match="diverged at t = ") as info:
        simulate(loop, 0.6, 0.01, method="cvodes")
    assert 0.2 < info.value.t <= 0.6


@pytest.mark.parametrize("name, value", [("rtol", -1.0), ("atol", 0.0), ("rtol", float("nan"))])
def test_cvodes_tolerances_are_bad_input_not_a_solver_failure(name, value):
    """Regression: a negative tolerance reached CVODES and came back as a SimulationError
    (exit 1, "CV_ILL_INPUT"); it is bad input (ConfigError, exit 2) naming the argument.

    Written against a mutation-run survivor of models/simulation.py.
    """
    loop = closed_loop(reference="line")
    with pytest.raises(ConfigError, match=f"{name} must be"):
        simulate(loop, 0.1, 0.01, method="cvodes", **{name: value})


def test_a_piece_holding_exactly_its_size_still_ends_at_the_jump_time():
    """50 samples (0.01 … 0.50 s, the piece size at dt = 0.01) before an edge at 0.505 s:
    the piece must be integrated on to the edge, not stop at its last sample (1e-6).

    Written against a mutation-run survivor of models/simulation.py.
    """
    dist = DisturbanceSpec("late", step(4.0, 0.505, "accel_v"), True)
    loop = closed_loop(reference="line", disturbance_spec=dist)
    res = simulate(loop, 0.7, 0.01, method="cvodes", initial_offset=0.1, rtol=1e-10, atol=1e-12)
    ref = _dop853_reference(loop, res.t, loop.x0(0.1), [0.0, 0.505, float(res.t[-1])])
    np.testing.assert_allclose(res.states, ref, rtol=1e-6, atol=1e-6)
