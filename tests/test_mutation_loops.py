"""analysis.loops: the helpers of the loop-at-a-time analysis against closed forms.

Written for the mutation run of ``analysis/loops.py`` (issue 17): each test cross-checks
one part against an independent reference — the resonance peak of a second-order system,
the exact crossing of |jω| and |1/(jω)| (straight lines in log-log), 20·log10 by hand, the
CLI's own defaults, and the guards of :func:`loop_analysis` on doctored loops.
"""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest

import dmeda_ctrl.analysis.loops as loops
from dmeda_ctrl.analysis.loops import loop_analysis, peak_gain
from dmeda_ctrl.cli import build_parser
from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError

ZETA, WN = 0.1, 3.0
#: Resonance of wn²/(s² + 2ζ wn s + wn²): Mr = 1/(2ζ√(1−ζ²)) at wr = wn √(1−2ζ²).
MR = 1.0 / (2.0 * ZETA * math.sqrt(1.0 - ZETA**2))
WR = WN * math.sqrt(1.0 - 2.0 * ZETA**2)


def _resonance():
    return control.tf([WN**2], [1.0, 2.0 * ZETA * WN, WN**2])


@pytest.fixture(scope="module")
def default_loops():
    return loop_analysis()


# --------------------------------------------------------------------------- peak_gain
def test_peak_gain_refines_a_coarse_grid_to_the_resonance():
    """25 points over three decades (grid max ~3 % off): the refined peak is Mr to 1e-9 and
    its frequency wr to 1e-5 (the peak is flat: the frequency is the sensitive part)."""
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
    both neighbouring intervals (Mr to 1e-9, wr to 1e-5)."""
    grid = np.asarray(grid)
    mag = np.abs(_resonance()(1j * grid))
    assert mag.max() < MR * (1 - 1e-8)
    mr, wr = peak_gain(_resonance(), grid)
    assert mr == pytest.approx(MR, rel=1e-9)
    assert wr == pytest.approx(WR, rel=1e-5)


def test_peak_gain_of_a_monotone_response_is_the_grid_end():
    """|1/(s+1)| falls, |s/(s+1)| rises: the peak is the first / last grid point exactly."""
    grid = np.array([0.5, 1.0, 2.0, 4.0])
    low, high = control.tf([1.0], [1.0, 1.0]), control.tf([1.0, 0.0], [1.0, 1.0])
    assert peak_gain(low, grid) == pytest.approx((1 / math.sqrt(1.25), 0.5), rel=1e-12)
    assert peak_gain(high, grid) == pytest.approx((4.0 / math.sqrt(17.0), 4.0), rel=1e-12)


# --------------------------------------------------------------------------- crossing
@pytest.mark.parametrize("level", [1 / math.sqrt(2), 0.3, 2.0])
def test_crossing_interpolates_exactly_on_power_laws(level):
    """|jω| = ω and |k/(jω)| = k/ω are straight lines in log-log: the log-log interpolation
    between grid points must give the crossing exactly (1e-12), rising and falling."""
    grid = np.logspace(-2, 2, 9)  # no grid point on any of the crossings
    rising = control.tf([1.0, 0.0], [1.0])
    falling = control.tf([1.5], [1.0, 0.0])
    assert loops._crossing_bandwidth(rising, grid, level, True) == pytest.approx(level, rel=1e-12)
    assert loops._crossing_bandwidth(falling, grid, level, False) == pytest.approx(1.5 / level, rel=1e-12)


def test_crossing_absent_or_at_the_first_point_is_nan():
    grid = np.logspace(0, 2, 5)
    rising = control.tf([1.0, 0.0], [1.0])
    assert math.isnan(loops._crossing_bandwidth(rising, grid, 0.5, True))  # already above at grid[0]
    assert math.isnan(loops._crossing_bandwidth(rising, grid, 500.0, True))  # never reached
    assert math.isnan(loops._crossing_bandwidth(rising, grid, 500.0, False))  # below from grid[0]


# --------------------------------------------------------------------------- JSON forms
@pytest.mark.parametrize(
    "gm, db",
    [
        (2.0, 20 * math.log10(2.0)),
        (0.5, 20 * math.log10(0.5)),
        (math.inf, None),
        (0.0, None),
        (math.nan, None),
    ],
)
def test_gain_margin_in_db_is_20_log10_or_none(default_loops, gm, db):
    """A gain-reduction margin (< 1) is a negative dB value; inf/0/NaN have no dB form."""
    d = dataclasses.replace(default_loops.channels[0], gain_margin=gm).to_dict()
    if db is None:
        assert d["gain_margin_db"] is None
    else:
        assert d["gain_margin_db"] == pytest.approx(db, rel=1e-12)


def test_loop_analysis_json_form_carries_every_number(default_loops):
    """``to_dict`` is what ``dmeda analyse loop --json`` prints: it must be JSON and agree
    with the objects' own attributes (poles, gains, per-channel numbers)."""
    res = default_loops
    d = json.loads(json.dumps(res.to_dict()))
    assert d["stable"] is res.stable is True
    assert d["coordinates"] == "acceleration" and d["outer_loop"] is False
    poles = np.array([complex(re, im) for re, im in d["closed_loop_poles"]])
    np.testing.assert_allclose(
        np.sort_complex(poles), np.sort_complex(res.closed_loop.eigenvalues), rtol=1e-12
    )
    assert d["eso"] == {
        "beta1": res.eso.beta1,
        "beta2": res.eso.beta2,
        "alpha": res.eso.alpha,
        "delta": res.eso.delta,
    }
    assert set(d["channels"]) == {"v", "omega"}
    for c in res.channels:
        dc = d["channels"][c.channel]
        for key, value in (
            ("gain_margin", None if math.isinf(c.gain_margin) else c.gain_margin),  # null: infinite
            ("phase_margin_deg", c.phase_margin_deg),
            ("Ms", c.Ms),
            ("Ms_frequency_rad_s", c.Ms_frequency),
            ("Mt", c.Mt),
            ("Mt_frequency_rad_s", c.Mt_frequency),
            ("delay_margin_s", c.delay_margin_s),
            ("bandwidth_rad_s", c.bandwidth_rad_s),
            ("open_loop_rhp_poles", c.open_loop_rhp_poles),
        ):
            assert dc[key] == value or (value != value and dc[key] is None), key


# --------------------------------------------------------------------------- loop_analysis
def test_library_defaults_are_the_cli_defaults(default_loops):
    """``loop_analysis()`` analyses the operating point ``dmeda analyse loop`` uses by
    default (same v_ref, omega_ref, cut, outer loop) — compared on the closed-loop poles."""
    args = build_parser().parse_args(["analyse", "loop"])
    cli = loop_analysis(
        default_config(),
        v_ref=args.v_ref,
        omega_ref=args.omega_ref,
        outer_loop=args.outer_loop,
        coordinates=args.coordinates,
    )
    assert (default_loops.v_ref, default_loops.omega_ref) == (args.v_ref, args.omega_ref)
    assert default_loops.outer_loop is args.outer_loop
    np.testing.assert_allclose(
        np.sort_complex(default_loops.closed_loop.eigenvalues),
        np.sort_complex(cli.closed_loop.eigenvalues),
        rtol=1e-12,
    )


def test_yaw_friction_note_names_the_viscous_term():
    """Smoothed Coulomb yaw friction F_θ·tanh(ω/v_s) linearises to F_θ/(I v_s) for |ω| < v_s:
    the note gives that value (from the configuration, by hand); none at |ω| = v_s or without
    yaw friction."""
    config = default_config()
    r = config.robot
    assert r.friction[2] > 0
    (note,) = loop_analysis(config).notes
    assert f"{r.friction[2] / (r.inertia * r.friction_smoothing):.4g} 1/s" in note
    assert loop_analysis(config, omega_ref=r.friction_smoothing).notes == ()
    assert loop_analysis(config, omega_ref=-0.5 * r.friction_smoothing).notes != ()
    no_yaw = dataclasses.replace(
        config, robot=dataclasses.replace(r, friction=(r.friction[0], r.friction[1], 0.0))
    )
    assert loop_analysis(no_yaw).notes == ()
    weak = dataclasses.replace(
        config, robot=dataclasses.replace(r, friction=(r.friction[0], r.friction[1], 0.5))
    )
    (note,) = loop_analysis(weak).notes  # any positive yaw friction, not only F_θ > 1 N·m
    assert f"{0.5 / (r.inertia * r.friction_smoothing):.4g} 1/s" in note


def test_direct_feedthrough_cannot_be_cut(monkeypatch):
    """A controller output that depends directly on the plant input (D ≠ 0) has no loop to
    cut at the plant input: AnalysisError, not margins of a wrong loop."""
    real = loops.linearise_function

    def with_feedthrough(*args, **kwargs):
        lin = real(*args, **kwargs)
        return dataclasses.replace(lin, D=np.asarray(lin.D) + 1e-3)

    monkeypatch.setattr(loops, "linearise_function", with_feedthrough)
    with pytest.raises(AnalysisError, match="depends directly on the plant input"):
        loop_analysis()


def test_acceleration_cut_needs_the_input_matrix(monkeypatch):
    """Without the loop's input matrix the acceleration cut is refused (torque cut works)."""
    real = loops.tracking_error_loop
    monkeypatch.setattr(
        loops, "tracking_error_loop", lambda *a, **k: dataclasses.replace(real(*a, **k), input_matrix=None)
    )
    with pytest.raises(AnalysisError, match="torque coordinates"):
        loop_analysis()
    assert loop_analysis(coordinates="torque", eso=ESOGains.paper()).stable


def test_given_frequency_grid_is_used_and_peaks_are_refined(default_loops):
    """A coarse user grid: the peaks still agree with the default 3000-point grid (1e-6),
    the sensitivity bandwidth is interpolated on the given grid (within one grid step)."""
    grid = np.logspace(-3, 5, 81)
    coarse = loop_analysis(omega=grid)
    for a, b in zip(coarse.channels, default_loops.channels):
        assert a.Ms == pytest.approx(b.Ms, rel=1e-6)
        assert a.Mt == pytest.approx(b.Mt, rel=1e-6)
        ratio = a.sensitivity_bandwidth_rad_s / b.sensitivity_bandwidth_rad_s
        assert 0.8 < ratio < 1.25


@pytest.mark.parametrize("eso", [None, ESOGains.paper()], ids=["recommended", "paper"])
def test_phase_margin_at_every_gain_crossover_found_by_bisection(eso):
    """|L(jω)| = 1 located by bisection on a 20000-point grid (1e-3 ... 1e5 rad/s); the
    reported phase margin is the smallest 180° + ∠L there and the gain crossover its
    frequency (1e-9 relative).  With the paper's gains the yaw channel crosses at 0.3 rad/s,
    a low frequency the margin computation must still see."""
    from scipy.optimize import brentq

    res = loop_analysis(eso=eso)
    for c in res.channels:
        A, B, C, D = (np.asarray(m, dtype=float) for m in (c.L.A, c.L.B, c.L.C, c.L.D))

        def L(x, A=A, B=B, C=C, D=D):
            """C (jωI − A)⁻¹ B + D by a dense solve (scalar or array ω)."""
            x = np.atleast_1d(x)
            M = 1j * x[:, None, None] * np.eye(A.shape[0]) - A
            out = (C @ np.linalg.solve(M, np.broadcast_to(B, (x.size, *B.shape))))[:, 0, 0] + D[0, 0]
            return out if out.size > 1 else complex(out[0])

        w = np.logspace(-3, 5, 20000)
        mag = np.abs(L(w))
        ks = np.flatnonzero(np.diff(np.sign(mag - 1.0)) != 0)
        xs = [brentq(lambda x: abs(L(x)) - 1.0, w[k], w[k + 1], xtol=1e-14, rtol=1e-13) for k in ks]
        pms = [180.0 + math.degrees(np.angle(L(x))) for x in xs]
        k = int(np.argmin(pms))
        assert c.phase_margin_deg == pytest.approx(pms[k], rel=1e-9), c.channel
        assert c.gain_crossover_rad_s == pytest.approx(xs[k], rel=1e-9), c.channel
    if eso is not None:
        assert res.channel("omega").gain_crossover_rad_s < 1.0


# --------------------------------------------------------------------------- _reduce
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
    a single hidden state leaves a static gain; a static system is returned as it is."""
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
    red = loops._reduce(sys)
    assert red.nstates == hankel_rank == 2
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(red.A).real), [-2.0, -1.0], rtol=1e-9)
    w = np.logspace(-2, 2, 15)
    np.testing.assert_allclose(_freq(red, w), _freq(sys, w), rtol=1e-9)
    one = loops._reduce(control.ss([[-1.0]], [[0.0]], [[1.0]], [[2.0]]))  # uncontrollable
    assert one.nstates == 0 and complex(_freq(one, w[:1])[0]) == pytest.approx(2.0)
    static = control.ss([], [], [], [[1.5]])
    assert loops._reduce(static).nstates == 0
    assert complex(_freq(loops._reduce(static), w[:1])[0]) == pytest.approx(1.5)


@pytest.mark.parametrize(("coupling", "order"), [(1e-5, 2), (1e-12, 1)])
def test_reduce_is_invariant_to_the_time_scale(coupling, order):
    """The rank threshold is relative (1e-9 of ‖B‖, then of ‖A‖): a mode driven at 1e-5 of
    the input's strength stays, one at 1e-12 goes, whether the system runs in seconds or
    in 1e±4 of them (A, B scaled by c).  An absolute threshold would keep the weak mode of
    a fast system and drop the strong one of a slow system."""
    orders = []
    for c in (1e-4, 1e-2, 1.0, 1e2, 1e4):
        A = c * np.diag([-1.0, -2.0, -3.0])
        B = c * np.array([[1.0], [coupling], [0.0]])
        orders.append(loops._reduce(control.ss(A, B, [[1.0, 1.0, 1.0]], [[0.0]])).nstates)
    assert orders == [order] * 5


# --------------------------------------------------------------------------- rhp_pole_count
def test_rhp_count_rounding_floor_without_the_relative_tolerance():
    """With ``axis_tol = 0`` only the rounding level decides: a real part of 0.5·100·n·ε·‖A‖
    (what a backward-stable eigensolver may produce for a pole at 0) is on the axis, ten
    times that level is a genuine RHP pole; a pole at +1e-3 is always counted."""
    eps = np.finfo(float).eps
    n, scale = 3, 2.0
    level = 100.0 * n * eps * scale
    for delta, expected in ((0.5 * level, 0), (10.0 * level, 1), (1e-3, 1), (-1e-3, 0)):
        A = np.diag([-1.0, -2.0, delta])
        assert np.linalg.norm(A, 2) == scale
        assert loops.rhp_pole_count(A, axis_tol=0.0) == expected, delta


@pytest.mark.parametrize(("factor", "expected"), [(0.99, 0), (1.01, 1)])
def test_rhp_count_rounding_floor_is_exactly_the_documented_level(factor, expected):
    """The second rule's floor is 100·n·ε·‖A‖, to 1 %: a real part 1 % below it is on the
    axis, 1 % above it is counted (no group of the first rule forms: |λ| ≫ 10·ε^(1/k)·‖A‖)."""
    level = 100.0 * 3 * np.finfo(float).eps * 2.0
    assert loops.rhp_pole_count(np.diag([-1.0, -2.0, factor * level]), axis_tol=0.0) == expected


@pytest.mark.parametrize(("factor", "expected"), [(0.95, 0), (1.05, 1)])
def test_rhp_count_zero_group_modulus_bound_is_the_documented_one(factor, expected):
    """First rule, k = 2: the pair ±δ (mean exactly 0) is a split double pole at 0 when
    δ <= 10·ε^(1/2)·‖A‖; 5 % beyond that bound +δ is a genuine RHP pole (‖A‖ = 1)."""
    delta = factor * 10.0 * math.sqrt(np.finfo(float).eps)
    assert loops.rhp_pole_count(np.diag([delta, -delta, -1.0]), axis_tol=0.0) == expected


@pytest.mark.parametrize(("factor", "expected"), [(0.995, 0), (1.005, 1)])
def test_rhp_count_zero_group_mean_bound_is_the_documented_one(factor, expected):
    """First rule, k = 2: a pair m ± d with |m ± d| inside the modulus bound is on the axis
    when its mean m <= 100·n·ε·‖A‖ (n = 3, ‖A‖ = 1), to 0.5 %; above it, m + d counts."""
    d = 0.9 * 10.0 * math.sqrt(np.finfo(float).eps)
    m = factor * 100.0 * 3 * np.finfo(float).eps
    A = np.diag([m + d, m - d, -1.0])
    assert np.mean(np.diag(A)[:2]) == pytest.approx(m, rel=1e-6)
    assert loops.rhp_pole_count(A, axis_tol=0.0) == expected


@pytest.mark.parametrize("rising", [True, False])
def test_crossing_lies_between_the_grid_points_that_bracket_it(rising):
    """|jω/(jω + 1)| rises through 1/√2 at ω = 1 exactly (|1/(jω + 1)| falls through it):
    on a coarse grid the reported crossing must lie inside the bracketing interval
    [0.5, 2] (log-log interpolation: |G|² = 0.2, 0.8 there, so 0.5·4^(ln 2.5 / ln 4) = 1.25 rising and
    0.5·4^(ln 1.6 / ln 4) = 0.8 falling, to 1e-12)."""
    g = control.tf([1.0, 0.0], [1.0, 1.0]) if rising else control.tf([1.0], [1.0, 1.0])
    grid = np.array([0.1, 0.5, 2.0, 8.0, 32.0])
    w = loops._crossing_bandwidth(g, grid, 1 / math.sqrt(2), rising)
    assert 0.5 < w < 2.0
    assert w == pytest.approx(1.25 if rising else 0.8, rel=1e-12)
