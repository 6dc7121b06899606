"""The CVODES path of ``models/simulation.py`` (tests written against its mutation-run
survivors): the wall-time limit from the environment, the output grid cut into pieces between
jump times (at most ``_CVODES_PIECE`` samples, every sample exactly once), the piecewise run
against a piece-free scipy ``solve_ivp`` (DOP853) on the same ``ClosedLoop.f`` (a reference
from t0 = 2, jump times at the ends, off the grid, closer than dt), the cached integrators,
the tolerances (reaching the solver, bad input), step-budget and other solver failures (a
piece redone sample by sample) and a divergence found between pieces."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.errors import ConfigError, DivergenceError, SimulationError
from dmeda_ctrl.models import simulation as sim_mod
from dmeda_ctrl.models.disturbance import DisturbanceSpec, step
from dmeda_ctrl.models.simulation import cvodes_wall_time, simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop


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
