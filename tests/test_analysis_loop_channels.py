"""analysis.loop_channels: the helpers of the loop-at-a-time analysis against closed forms.

Each test cross-checks one part against an independent reference — the resonance peak of a
second-order system, the exact crossing of |jω| and |1/(jω)| (straight lines in log-log), a
Kalman decomposition by hand, the documented rounding levels of the RHP-pole count.
(Written for the mutation runs of the loop analysis, issue 17, when these helpers lived in
``analysis/loops.py``.)
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

import dmeda_ctrl.analysis.loop_channels as loop_channels
from dmeda_ctrl.analysis.loop_channels import peak_gain, rhp_pole_count
from dmeda_ctrl.analysis.loops import analytic_velocity_loop


@pytest.mark.parametrize("kf, beta1, beta2", [(100.0, 160.0, 110.0), (100.0, 40.0, 400.0), (3.0, 2e3, 1e6)])
def test_rhp_count_of_the_closed_form_loop(kf, beta1, beta2):
    """L(s) = (...)/(s² (s + β1)): no RHP pole, whatever the realisation rounding does."""
    sys = control.ss(analytic_velocity_loop(kf, beta1, beta2))
    assert rhp_pole_count(sys.A) == 0
    assert rhp_pole_count(np.diag([-1.0, 0.0, 0.0])) == 0


def test_rhp_count_keeps_genuine_rhp_poles():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(4, 4)) + 4 * np.eye(4)
    for eig, expected in (
        ([0.0, 0.0, -80.0, 1e-3], 1),  # a slow real RHP pole beside an exact double integrator
        ([1.0, -1.0, -5.0, -6.0], 1),  # symmetric pair ±1: the mean is 0 but the modulus is not small
        ([1e-7, -80.0, -90.0, -100.0], 0),  # growth 1e9 times slower than the fastest mode: marginal
        ([1e-3, -80.0, -90.0, -100.0], 1),
        ([2.0, 3.0, -1.0, -1.0], 2),
        ([-1.0, -2.0, -3.0, -4.0], 0),
    ):
        A = V @ np.diag(eig) @ np.linalg.inv(V)
        assert rhp_pole_count(A) == expected, eig
    jordan = V @ (np.diag([0.0, 0.0, -80.0, -90.0]) + np.diag([1.0, 0.0, 0.0], 1)) @ np.linalg.inv(V)
    assert np.linalg.eigvals(jordan).real.max() > 1e-12  # split by rounding
    assert rhp_pole_count(jordan) == 0
    assert rhp_pole_count(np.zeros((0, 0))) == 0 and rhp_pole_count(np.zeros((3, 3))) == 0


ZETA, WN = 0.1, 3.0

#: Resonance of wn²/(s² + 2ζ wn s + wn²): Mr = 1/(2ζ√(1−ζ²)) at wr = wn √(1−2ζ²).
MR = 1.0 / (2.0 * ZETA * math.sqrt(1.0 - ZETA**2))

WR = WN * math.sqrt(1.0 - 2.0 * ZETA**2)


def _resonance():
    return control.tf([WN**2], [1.0, 2.0 * ZETA * WN, WN**2])


def test_peak_gain_refines_a_coarse_grid_to_the_resonance():
    """25 points over three decades (grid max ~3 % off): the refined peak is Mr to 1e-9 and
    its frequency wr to 1e-5 (the peak is flat: the frequency is the sensitive part).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    grid = np.logspace(-1, 2, 25)
    assert np.abs(_resonance()(1j * grid)).max() < 0.99 * MR  # the grid alone is not enough
    mr, wr = peak_gain(_resonance(), grid)
    assert mr == pytest.approx(MR, rel=1e-9)
    assert wr == pytest.approx(WR, rel=1e-5)


@pytest.mark.parametrize(
    "grid",
    [
        [WR * 0.999, WR * 1.0005, WR * 1.2, WR * 2.0],  # grid max at index 1, peak left of it
        [WR * 0.5, WR * 0.8, WR * 0.999, WR * 1.0005],  # grid max at the last point, peak left of it
        [WR * 0.5, WR * 0.9995, WR * 1.001, WR * 2.0],  # grid max at index 1, peak left of it, wide
    ],
    ids=["second", "last", "interior"],
)
def test_peak_gain_searches_both_neighbours_of_the_grid_maximum(grid):
    """The peak lies between the grid maximum and its left neighbour: the search must cover
    both neighbouring intervals (Mr to 1e-9, wr to 1e-5).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    grid = np.asarray(grid)
    mag = np.abs(_resonance()(1j * grid))
    assert mag.max() < MR * (1 - 1e-8)
    mr, wr = peak_gain(_resonance(), grid)
    assert mr == pytest.approx(MR, rel=1e-9)
    assert wr == pytest.approx(WR, rel=1e-5)


def test_peak_gain_of_a_monotone_response_is_the_grid_end():
    """|1/(s+1)| falls, |s/(s+1)| rises: the peak is the first / last grid point exactly.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    grid = np.array([0.5, 1.0, 2.0, 4.0])
    low, high = control.tf([1.0], [1.0, 1.0]), control.tf([1.0, 0.0], [1.0, 1.0])
    assert peak_gain(low, grid) == pytest.approx((1 / math.sqrt(1.25), 0.5), rel=1e-12)
    assert peak_gain(high, grid) == pytest.approx((4.0 / math.sqrt(17.0), 4.0), rel=1e-12)


@pytest.mark.parametrize("level", [1 / math.sqrt(2), 0.3, 2.0])
def test_crossing_interpolates_exactly_on_power_laws(level):
    """|jω| = ω and |k/(jω)| = k/ω are straight lines in log-log: the log-log interpolation
    between grid points must give the crossing exactly (1e-12), rising and falling.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    grid = np.logspace(-2, 2, 9)  # no grid point on any of the crossings
    rising = control.tf([1.0, 0.0], [1.0])
    falling = control.tf([1.5], [1.0, 0.0])
    assert loop_channels._crossing_bandwidth(rising, grid, level, True) == pytest.approx(level, rel=1e-12)
    assert loop_channels._crossing_bandwidth(falling, grid, level, False) == pytest.approx(
        1.5 / level, rel=1e-12
    )


def test_crossing_absent_or_at_the_first_point_is_nan():
    """Written against a mutation-run survivor of analysis/loops.py."""
    grid = np.logspace(0, 2, 5)
    rising = control.tf([1.0, 0.0], [1.0])
    assert math.isnan(loop_channels._crossing_bandwidth(rising, grid, 0.5, True))  # already above at grid[0]
    assert math.isnan(loop_channels._crossing_bandwidth(rising, grid, 500.0, True))  # never reached
    assert math.isnan(loop_channels._crossing_bandwidth(rising, grid, 500.0, False))  # below from grid[0]


def _freq(sys, w):
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.size == 0:
        return np.full(w.shape, D[0, 0], dtype=complex)
    M = 1j * w[:, None, None] * np.eye(A.shape[0]) - A
    return (C @ np.linalg.solve(M, np.broadcast_to(B, (w.size, *B.shape))))[:, 0, 0] + D[0, 0]


def test_reduce_keeps_exactly_the_controllable_and_observable_part():
    """Kalman decomposition by hand: modes −1, −2 controllable and observable, −3 only
    controllable, −4 only observable, mixed by a random similarity.  The reduction keeps
    2 states (the Hankel rank rank(O·K), computed here), the poles −1, −2 and L(jω) (1e-9);
    a single hidden state leaves a static gain; a static system is returned as it is.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    rng = np.random.default_rng(3)
    A0 = np.diag([-1.0, -2.0, -3.0, -4.0])
    B0 = np.array([[1.0], [2.0], [0.5], [0.0]])
    C0 = np.array([[1.0, -1.0, 0.0, 3.0]])
    T = rng.normal(size=(4, 4)) + 3 * np.eye(4)
    Ti = np.linalg.inv(T)
    sys = control.ss(T @ A0 @ Ti, T @ B0, C0 @ Ti, [[0.5]])
    K = np.hstack([np.linalg.matrix_power(sys.A, k) @ sys.B for k in range(4)])
    O = np.vstack([sys.C @ np.linalg.matrix_power(sys.A, k) for k in range(4)])
    hankel_rank = np.linalg.matrix_rank(O @ K, tol=1e-9 * np.linalg.norm(O @ K))
    red = loop_channels._reduce(sys)
    assert red.nstates == hankel_rank == 2
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(red.A).real), [-2.0, -1.0], rtol=1e-9)
    w = np.logspace(-2, 2, 15)
    np.testing.assert_allclose(_freq(red, w), _freq(sys, w), rtol=1e-9)
    one = loop_channels._reduce(control.ss([[-1.0]], [[0.0]], [[1.0]], [[2.0]]))  # uncontrollable
    assert one.nstates == 0 and complex(_freq(one, w[:1])[0]) == pytest.approx(2.0)
    static = control.ss([], [], [], [[1.5]])
    assert loop_channels._reduce(static).nstates == 0
    assert complex(_freq(loop_channels._reduce(static), w[:1])[0]) == pytest.approx(1.5)


@pytest.mark.parametrize(("coupling", "order"), [(1e-5, 2), (1e-12, 1)])
def test_reduce_is_invariant_to_the_time_scale(coupling, order):
    """The rank threshold is relative (1e-9 of ‖B‖, then of ‖A‖): a mode driven at 1e-5 of
    the input's strength stays, one at 1e-12 goes, whether the system runs in seconds or
    in 1e±4 of them (A, B scaled by c).  An absolute threshold would keep the weak mode of
    a fast system and drop the strong one of a slow system.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    orders = []
    for c in (1e-4, 1e-2, 1.0, 1e2, 1e4):
        A = c * np.diag([-1.0, -2.0, -3.0])
        B = c * np.array([[1.0], [coupling], [0.0]])
        orders.append(loop_channels._reduce(control.ss(A, B, [[1.0, 1.0, 1.0]], [[0.0]])).nstates)
    assert orders == [order] * 5


def test_rhp_count_rounding_floor_without_the_relative_tolerance():
    """With ``axis_tol = 0`` only the rounding level decides: a real part of 0.5·100·n·ε·‖A‖
    (what a backward-stable eigensolver may produce for a pole at 0) is on the axis, ten
    times that level is a genuine RHP pole; a pole at +1e-3 is always counted.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    eps = np.finfo(float).eps
    n, scale = 3, 2.0
    level = 100.0 * n * eps * scale
    for delta, expected in ((0.5 * level, 0), (10.0 * level, 1), (1e-3, 1), (-1e-3, 0)):
        A = np.diag([-1.0, -2.0, delta])
        assert np.linalg.norm(A, 2) == scale
        assert rhp_pole_count(A, axis_tol=0.0) == expected, delta


@pytest.mark.parametrize(("factor", "expected"), [(0.99, 0), (1.01, 1)])
def test_rhp_count_rounding_floor_is_exactly_the_documented_level(factor, expected):
    """The second rule's floor is 100·n·ε·‖A‖, to 1 %: a real part 1 % below it is on the
    axis, 1 % above it is counted (no group of the first rule forms: |λ| ≫ 10·ε^(1/k)·‖A‖).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    level = 100.0 * 3 * np.finfo(float).eps * 2.0
    assert rhp_pole_count(np.diag([-1.0, -2.0, factor * level]), axis_tol=0.0) == expected


@pytest.mark.parametrize(("factor", "expected"), [(0.95, 0), (1.05, 1)])
def test_rhp_count_zero_group_modulus_bound_is_the_documented_one(factor, expected):
    """First rule, k = 2: the pair ±δ (mean exactly 0) is a split double pole at 0 when
    δ <= 10·ε^(1/2)·‖A‖; 5 % beyond that bound +δ is a genuine RHP pole (‖A‖ = 1).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    delta = factor * 10.0 * math.sqrt(np.finfo(float).eps)
    assert rhp_pole_count(np.diag([delta, -delta, -1.0]), axis_tol=0.0) == expected


@pytest.mark.parametrize(("factor", "expected"), [(0.995, 0), (1.005, 1)])
def test_rhp_count_zero_group_mean_bound_is_the_documented_one(factor, expected):
    """First rule, k = 2: a pair m ± d with |m ± d| inside the modulus bound is on the axis
    when its mean m <= 100·n·ε·‖A‖ (n = 3, ‖A‖ = 1), to 0.5 %; above it, m + d counts.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    d = 0.9 * 10.0 * math.sqrt(np.finfo(float).eps)
    m = factor * 100.0 * 3 * np.finfo(float).eps
    A = np.diag([m + d, m - d, -1.0])
    assert np.mean(np.diag(A)[:2]) == pytest.approx(m, rel=1e-6)
    assert rhp_pole_count(A, axis_tol=0.0) == expected


@pytest.mark.parametrize("rising", [True, False])
def test_crossing_lies_between_the_grid_points_that_bracket_it(rising):
    """|jω/(jω + 1)| rises through 1/√2 at ω = 1 exactly (|1/(jω + 1)| falls through it):
    on a coarse grid the reported crossing must lie inside the bracketing interval
    [0.5, 2] (log-log interpolation: |G|² = 0.2, 0.8 there, so 0.5·4^(ln 2.5 / ln 4) = 1.25 rising and
    0.5·4^(ln 1.6 / ln 4) = 0.8 falling, to 1e-12).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    g = control.tf([1.0, 0.0], [1.0, 1.0]) if rising else control.tf([1.0], [1.0, 1.0])
    grid = np.array([0.1, 0.5, 2.0, 8.0, 32.0])
    w = loop_channels._crossing_bandwidth(g, grid, 1 / math.sqrt(2), rising)
    assert 0.5 < w < 2.0
    assert w == pytest.approx(1.25 if rising else 0.8, rel=1e-12)
