"""Loop-at-a-time margins: CasADi-cut loops vs the closed form, S/T identities, delay margin by Padé."""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

import dmeda_ctrl.analysis.loop_channels as loop_channels
import dmeda_ctrl.analysis.loops as loops
import dmeda_ctrl.analysis.model_loop as model_loop
from dmeda_ctrl.analysis.linearisation import finite_difference_jacobians
from dmeda_ctrl.analysis.loops import analytic_velocity_loop, loop_analysis
from dmeda_ctrl.analysis.stability_analysis_margins import GAIN_MARGIN_INFINITE, MARGIN_EPSW
from dmeda_ctrl.cli import build_parser
from dmeda_ctrl.config import (
    ESOGains,
    default_config,
)
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import resolve_model, robot_model_loop


def _frictionless():
    c = default_config()
    return dataclasses.replace(c, robot=dataclasses.replace(c.robot, friction=(0.0, 0.0, 0.0)))


@pytest.fixture(scope="module")
def frictionless_loops():
    return loop_analysis(_frictionless(), eso=ESOGains.paper())


def test_cut_loop_equals_closed_form(frictionless_loops):
    La = analytic_velocity_loop(100.0, 160.0, 110.0)
    w = np.array([0.05, 0.7, 3.0, 20.0, 100.0, 1e3])
    for ch in ("v", "omega"):
        L = frictionless_loops.channel(ch).L
        np.testing.assert_allclose(L(1j * w).ravel(), La(1j * w).ravel(), rtol=1e-9)
        assert L.nstates == 3  # the other channel's states are removed (not controllable/observable)
    gm, pm, _sm, _wpc, wgc, _ = control.stability_margins(La, epsw=1e-3)
    c = frictionless_loops.channel("v")
    assert c.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert c.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-6)


def test_closed_velocity_loop_separates(frictionless_loops):
    ev = np.sort(frictionless_loops.closed_loop.eigenvalues.real)
    expected = np.sort(
        np.concatenate([[-100.0, -100.0], np.roots([1, 160, 110]), np.roots([1, 160, 110])]).real
    )
    np.testing.assert_allclose(ev, expected, rtol=1e-7)
    assert frictionless_loops.stable


def test_sensitivity_identities_and_peaks():
    res = loop_analysis(eso=ESOGains.from_bandwidth(20.0))
    w = np.logspace(-2, 4, 400)
    for c in res.channels:
        L, S, T = (np.asarray(g(1j * w)).ravel() for g in (c.L, c.S, c.T))
        np.testing.assert_allclose(S, 1 / (1 + L), rtol=1e-8)
        np.testing.assert_allclose(S + T, 1.0, atol=1e-8)
        grid = np.logspace(-3, 5, 8000)
        assert c.Ms == pytest.approx(np.abs(c.S(1j * grid)).max(), rel=1e-4)
        assert c.Mt == pytest.approx(np.abs(c.T(1j * grid)).max(), rel=1e-4)
        assert c.stability_margin == pytest.approx(1 / c.Ms)


def test_delay_margin_checked_with_pade():
    c = loop_analysis(eso=ESOGains.from_bandwidth(20.0)).channel("v")
    dm = c.delay_margin_s
    assert 0.01 < dm < 0.02  # K_f = 100: crossover near 100 rad/s, PM ~87 deg

    def closed_stable(delay):
        num, den = control.pade(delay, 8)
        Lt = c.L * control.tf(num, den)
        return bool(np.all(control.feedback(Lt, 1).poles().real < 0))

    assert closed_stable(0.9 * dm)
    assert not closed_stable(1.1 * dm)


def test_torque_cut_is_symmetric_and_outer_loop_reports_rhp_poles():
    t = loop_analysis(coordinates="torque")
    a, b = t.channel("tau_r").to_dict(), t.channel("tau_l").to_dict()
    for k in ("phase_margin_deg", "gain_crossover_rad_s", "Ms", "Mt"):
        assert a[k] == pytest.approx(b[k], rel=1e-8)
    full = loop_analysis(eso=ESOGains.paper(), outer_loop=True)
    assert full.stable
    # yaw channel open, kinematic loop closed: heading and ESO integrators (poles at 0), no RHP
    # pole (the +2.2 and +15 rad/s poles reported before were artefacts of the state reduction)
    assert full.channel("omega").open_loop_rhp_poles == 0


def test_loop_bad_requests():
    with pytest.raises(AnalysisError, match="coordinates"):
        loop_analysis(coordinates="wheels")
    with pytest.raises(AnalysisError, match="no channel"):
        loop_analysis().channel("x")
    with pytest.raises(AnalysisError, match="v_ref must be finite"):
        loop_analysis(v_ref=float("nan"))


# --------------------------------------------------------------------------- RHP pole count
def _clockwise_encirclements(L, rho: float = 5e-4, big: float = 1e6) -> int:
    """Clockwise encirclements of -1 by L(s) on the Nyquist D-contour (argument principle).

    The contour runs up the imaginary axis from -j·big to +j·big, passing the origin on a
    half circle of radius *rho* to its right (poles within *rho* of 0 count as on the axis),
    and closes through the right half plane (L is strictly proper: 1 + L -> 1 there).
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    w = np.logspace(np.log10(rho), np.log10(big), 20000)
    theta = np.linspace(-np.pi / 2, np.pi / 2, 4001)
    s = np.concatenate([-1j * w[::-1], rho * np.exp(1j * theta), 1j * w])
    eye = np.eye(A.shape[0])
    F = np.empty(s.size, dtype=complex)
    for k in range(0, s.size, 4096):  # batched solves of (sI - A) X = B
        part = s[k : k + 4096]
        X = np.linalg.solve(part[:, None, None] * eye - A, np.broadcast_to(B, (part.size, *B.shape)))
        F[k : k + 4096] = 1.0 + (C @ X)[:, 0, 0] + D[0, 0]
    turns = (np.unwrap(np.angle(F))[-1] - np.angle(F[0])) / (2 * np.pi)  # counter-clockwise
    assert abs(turns - round(turns)) < 1e-3  # a closed, well-sampled curve
    return -round(turns)


@pytest.mark.parametrize("outer", [False, True])
@pytest.mark.parametrize("coordinates", ["acceleration", "torque"])
@pytest.mark.parametrize("eso", [None, ESOGains.paper()], ids=["recommended", "paper"])
def test_rhp_pole_count_satisfies_the_nyquist_criterion(outer, coordinates, eso):
    """P (open-loop RHP poles) must equal Z - N: Z the closed loop's RHP poles, N the clockwise
    encirclements of -1 computed independently by the argument principle on L(jω).

    The contour passes the origin at radius 5e-4: the poles within it (split integrators,
    and with the torque cut and the kinematic loop closed a pair 2e-6 ± 1e-4j, 1e-8 of the
    fastest pole off the axis) count as on the axis; a slow real pole at ±2e-3 rad/s of
    that loop lies outside and is counted by both.
    """
    res = loop_analysis(eso=eso, outer_loop=outer, coordinates=coordinates)
    for c in res.channels:
        Z = int(np.sum(control.feedback(c.L).poles().real > 1e-6))
        assert c.open_loop_rhp_poles == Z - _clockwise_encirclements(c.L), c.channel


def test_split_double_integrator_is_not_an_rhp_pole():
    """The issue's case: L_v has a double pole at 0 that rounding splits to about ±1e-6.

    The naive count (real part > 1e-9) says 1; the loop has none (closed-form denominator
    s²(s + β1)).  The argument principle on the realisation gives N = 0, and python-control's
    Nyquist count of the closed form with the paper gains agrees (N = 0, Z = 0).  Not
    python-control's count of the rounded realisation: where the split pair lands (±3.6e-7 on
    the real axis, or 2.8e-16 ± 8.5e-8j) depends on the machine's LAPACK, and with the pair
    python-control's contour gives -2 on some machines.
    """
    import warnings

    for eso in (None, ESOGains.paper()):
        c = loop_analysis(eso=eso).channel("v")
        ev = np.linalg.eigvals(c.L.A)
        assert np.sort(np.abs(ev))[1] < 1e-5  # the double pole at 0, split by rounding
        assert c.open_loop_rhp_poles == 0
        assert _clockwise_encirclements(c.L) == 0
    g = ESOGains.paper()
    exact = analytic_velocity_loop(100.0, g.beta1, g.beta2)  # paper K_f = 100
    w = np.logspace(-1, 4, 50)
    np.testing.assert_allclose(c.L(1j * w), exact(1j * w), rtol=1e-9)  # the same loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert control.nyquist_response(exact).count == 0


@pytest.mark.parametrize("outer", [False, True])
@pytest.mark.parametrize("coordinates", ["acceleration", "torque"])
@pytest.mark.parametrize("eso", [None, ESOGains.paper()], ids=["recommended", "paper"])
def test_reduced_loop_equals_the_full_realisation(monkeypatch, outer, coordinates, eso):
    """Removing hidden states must not change L(jω) nor add poles.

    Independent path: the same loop without the reduction (all 9 states).  Tolerance: relative
    1e-9 for ω >= 1 rad/s (below, |L| ~ 1/ω³ amplifies rounding of both realisations), and
    every pole of the reduced L within 1e-3·max(1, |p|) of a pole of the full realisation.
    """
    reduced = loop_analysis(eso=eso, outer_loop=outer, coordinates=coordinates)
    monkeypatch.setattr(loop_channels, "_reduce", lambda sys, tol=1e-9: sys)
    full = loop_analysis(eso=eso, outer_loop=outer, coordinates=coordinates)
    w = np.logspace(0, 4, 30)
    for r, f in zip(reduced.channels, full.channels):
        a, b = (np.asarray(c.L(1j * w)).ravel() for c in (r, f))
        np.testing.assert_allclose(a, b, rtol=1e-9)
        poles_full = np.linalg.eigvals(f.L.A)
        for p in np.linalg.eigvals(r.L.A):
            assert np.abs(poles_full - p).min() <= 1e-3 * max(1.0, abs(p)), (r.channel, p)
        assert np.all(control.feedback(r.L).poles().real < 0) == full.stable


# -- From the mutation run of analysis/loops.py ----------------------------------------------------
# analysis.loops: the helpers of the loop-at-a-time analysis against closed forms.
#
# Written for the mutation run of ``analysis/loops.py`` (issue 17): each test cross-checks
# one part against an independent reference — the resonance peak of a second-order system,
# the exact crossing of |jω| and |1/(jω)| (straight lines in log-log), 20·log10 by hand, the
# CLI's own defaults, and the guards of :func:`loop_analysis` on doctored loops.


@pytest.fixture(scope="module")
def default_loops():
    return loop_analysis()


# --------------------------------------------------------------------------- peak_gain


# --------------------------------------------------------------------------- crossing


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
    """A gain-reduction margin (< 1) is a negative dB value; inf/0/NaN have no dB form.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    d = dataclasses.replace(default_loops.channels[0], gain_margin=gm).to_dict()
    if db is None:
        assert d["gain_margin_db"] is None
    else:
        assert d["gain_margin_db"] == pytest.approx(db, rel=1e-12)


def test_loop_analysis_json_form_carries_every_number(default_loops):
    """``to_dict`` is what ``dmeda analyse loop --json`` prints: it must be JSON and agree
    with the objects' own attributes (poles, gains, per-channel numbers).

    Written against a mutation-run survivor of analysis/loops.py.
    """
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
    default (same v_ref, omega_ref, cut, outer loop) — compared on the closed-loop poles.

    Written against a mutation-run survivor of analysis/loops.py.
    """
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
    yaw friction.

    Written against a mutation-run survivor of analysis/loops.py.
    """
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
    cut at the plant input: AnalysisError, not margins of a wrong loop (the check of the
    common path, :func:`~dmeda_ctrl.analysis.model_loop.cut_matrices`).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    real = model_loop.linearise_function

    def with_feedthrough(*args, **kwargs):
        lin = real(*args, **kwargs)
        return dataclasses.replace(lin, D=np.asarray(lin.D) + 1e-3)

    monkeypatch.setattr(model_loop, "linearise_function", with_feedthrough)
    with pytest.raises(AnalysisError, match="depends directly on the cut input"):
        loop_analysis()


def test_acceleration_cut_needs_the_input_matrix(monkeypatch):
    """Without the loop's input matrix the acceleration cut is refused (torque cut works).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    real = loops.robot_model_loop

    def without_matrix(*args, **kwargs):
        ml = real(*args, **kwargs)
        return dataclasses.replace(ml, loop=dataclasses.replace(ml.loop, input_matrix=None))

    monkeypatch.setattr(loops, "robot_model_loop", without_matrix)
    with pytest.raises(AnalysisError, match="torque coordinates"):
        loop_analysis()
    assert loop_analysis(coordinates="torque", eso=ESOGains.paper()).stable


def test_given_frequency_grid_is_used_and_peaks_are_refined(default_loops):
    """A coarse user grid: the peaks still agree with the default 3000-point grid (1e-6),
    the sensitivity bandwidth is interpolated on the given grid (within one grid step).

    Written against a mutation-run survivor of analysis/loops.py.
    """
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
    a low frequency the margin computation must still see.

    Written against a mutation-run survivor of analysis/loops.py.
    """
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


# --------------------------------------------------------------------------- rhp_pole_count


# -- Written against the survivors of the mutation run of analysis/loops.py ------------------------


MINUS_3DB = 10.0 ** (-3.0 / 20.0)


# --------------------------------------------------------------------------- bandwidths
@pytest.fixture(scope="module")
def loops_at_20():
    return loop_analysis(eso=ESOGains.from_bandwidth(20.0))


def _level_crossing(g, level: float, lo: float, hi: float) -> float:
    """First frequency in [lo, hi] where |g(jω)| crosses *level*, by bisection on a log grid."""
    w = np.logspace(math.log10(lo), math.log10(hi), 4000)
    mag = np.abs(np.asarray(g(1j * w)).ravel())
    k = int(np.flatnonzero(np.diff(np.sign(mag - level)) != 0)[0])

    def f(x: float) -> float:
        return abs(complex(np.squeeze(g(1j * x)))) - level

    return brentq(f, w[k], w[k + 1], xtol=1e-14, rtol=1e-13)


def test_loop_bandwidth_is_the_minus_3db_point_of_t(loops_at_20):
    """Kills the −2 dB (or any other level) bandwidth of T in analysis.loops:
    |T(j·ω_b)| = 10^(−3/20)·|T(0)| to 1e-9, and ω_b is the first such crossing (bisection on
    |T(jω)| from python-control's frequency response, to 1e-8 relative).

    Written against a mutation-run survivor of analysis/loops.py.
    """
    for c in loops_at_20.channels:
        dc = abs(complex(np.squeeze(c.T(0j))))
        assert dc == pytest.approx(1.0, rel=1e-9)  # integral action: T(0) = 1
        bw = c.bandwidth_rad_s
        assert abs(complex(np.squeeze(c.T(1j * bw)))) == pytest.approx(MINUS_3DB * dc, rel=1e-9)
        assert bw == pytest.approx(_level_crossing(c.T, MINUS_3DB * dc, 1e-3, 1e5), rel=1e-8)


def test_sensitivity_bandwidth_is_where_s_first_reaches_1_over_sqrt2(loops_at_20):
    """Kills a changed level or a changed direction in ``_crossing_bandwidth``: |S(j·ω_s)| =
    1/√2 to 1e-5 (log-log interpolation on the 3000-point grid) and ω_s is the first rising
    crossing found by bisection, to 1e-5 relative.

    Written against a mutation-run survivor of analysis/loops.py.
    """
    level = 1.0 / math.sqrt(2.0)
    for c in loops_at_20.channels:
        ws = c.sensitivity_bandwidth_rad_s
        assert abs(complex(np.squeeze(c.S(1j * ws)))) == pytest.approx(level, rel=1e-5)
        assert ws == pytest.approx(_level_crossing(c.S, level, 1e-3, 1e5), rel=1e-5)
        below = np.logspace(-3, math.log10(ws) - 0.01, 200)
        assert np.all(np.abs(np.asarray(c.S(1j * below)).ravel()) < level)


# -- The robot through the common path (issue 24): loop_analysis = analyse_model_loop + additions --
ROBOT_CASES = [
    {},
    {"coordinates": "torque"},
    {"outer_loop": True, "eso": ESOGains.paper()},
    {"v_ref": 0.8, "omega_ref": 0.3, "outer_loop": True, "coordinates": "torque"},
]


def _robot_cut(case):
    """The common path's cut of the robot loop of *case*, in the case's coordinates."""
    ml = robot_model_loop(
        v_ref=case.get("v_ref", 0.5),
        omega_ref=case.get("omega_ref", 0.0),
        eso=case.get("eso"),
        outer_loop=case.get("outer_loop", False),
    )
    A, B, C = model_loop.cut_matrices(ml)
    if case.get("coordinates", "acceleration") == "acceleration":
        M = ml.loop.input_matrix
        B, C = B @ np.linalg.inv(M), M @ C
    return ml, A, B, C


@pytest.mark.parametrize("case", ROBOT_CASES, ids=["default", "torque", "outer-paper", "circle-outer-torque"])
def test_robot_margins_equal_python_control_on_the_same_linearisation(case):
    """Each channel L_i = −e_iᵀC(sI − A − B P_i C)⁻¹B e_i of the cut, unreduced, through
    python-control's own margins: PM, crossover, GM, delay margin over every crossover to
    1e-9 relative; the closed-loop poles are eig(A + B C) of that cut to 1e-9."""
    res = loop_analysis(**case)
    _, A, B, C = _robot_cut(case)
    for i, c in enumerate(res.channels):
        e = np.zeros((2, 1))
        e[i] = 1.0
        P = np.eye(2) - e @ e.T
        L = control.ss(A + B @ P @ C, B @ e, -(e.T @ C), [[0.0]])
        gm, pm, _sm, _wpc, wgc, _ = control.stability_margins(L, epsw=MARGIN_EPSW)
        assert c.phase_margin_deg == pytest.approx(pm, rel=1e-9), c.channel
        assert c.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-9), c.channel
        if math.isinf(c.gain_margin):
            assert not gm <= GAIN_MARGIN_INFINITE
        else:
            assert c.gain_margin == pytest.approx(gm, rel=1e-9), c.channel
        _, pms, _, _, wgcs, _ = control.stability_margins(L, epsw=MARGIN_EPSW, returnall=True)
        delay = min(math.radians(p % 360.0) / w for p, w in zip(pms, wgcs))
        assert c.delay_margin_s == pytest.approx(delay, rel=1e-9), c.channel
    ref = np.sort_complex(np.asarray(control.poles(control.ss(A + B @ C, B, C, 0))))
    ours = np.sort_complex(res.closed_loop.eigenvalues)
    assert np.abs(ours - ref).max() <= 1e-9 * np.abs(ref).max()


@pytest.mark.parametrize("case", ROBOT_CASES[::2], ids=["default", "outer-paper"])
def test_robot_cut_linearisation_equals_central_differences(case):
    """A, B (of ẋ) and C (of τ_c) of the cut against central finite differences (1e-7
    relative to the largest entry), at the operating torque."""
    ml, A, B, C = _robot_cut({**case, "coordinates": "torque"})
    loop = ml.loop
    tau0 = np.asarray(loop.outputs(ml.x0, ml.u0, ml.p0), dtype=float).ravel()[2:]
    point = {"x": ml.x0, "tau_p": tau0, "u": ml.u0, "p": ml.p0}
    A_fd, B_fd = finite_difference_jacobians(
        loop.cut, point, states="x", inputs=("tau_p",), derivative="xdot"
    )
    assert np.abs(A - A_fd).max() <= 1e-7 * np.abs(A).max()
    assert np.abs(B - B_fd).max() <= 1e-7 * np.abs(B).max()
    C_fd = np.empty_like(C)
    for j in range(ml.x0.size):
        h = 1e-6 * max(1.0, abs(ml.x0[j]))
        up, down = ml.x0.copy(), ml.x0.copy()
        up[j] += h
        down[j] -= h
        diff = np.asarray(loop.cut(up, tau0, ml.u0, ml.p0)[1] - loop.cut(down, tau0, ml.u0, ml.p0)[1])
        C_fd[:, j] = diff.ravel() / (2 * h)
    assert np.abs(C - C_fd).max() <= 1e-7 * np.abs(C).max()


def test_loop_analysis_is_the_common_path_with_the_robot_additions():
    """The robot's analysis is analyse_model_loop on its loop (bitwise the same numbers as
    the analysis of resolve_model("robot")); the common result is kept; the closed loop of
    the cut agrees with the linearisation of f (1e-6: the ESO's double pole is split at
    √ε by rounding, differently by the two matrices)."""
    res = loop_analysis()
    again = loops.robot_loop_analysis(resolve_model("robot"))
    assert json.dumps(res.to_dict(), sort_keys=True) == json.dumps(again.to_dict(), sort_keys=True)
    common = res.common
    assert common is not None and common.name == "robot"
    assert [c.channel for c in common.channels] == ["v", "omega"]
    assert common.linear.state_names == ("v", "omega", "z1_v", "z1_omega", "z2_v", "z2_omega")
    assert common.reason.startswith("stable: slowest pole")
    from_f = np.sort_complex(np.linalg.eigvals(common.linear.A))
    from_cut = np.sort_complex(res.closed_loop.eigenvalues)
    assert np.abs(from_f - from_cut).max() <= 1e-6 * np.abs(from_cut).max()
    assert res.closed_loop.state_names == common.linear.state_names
    with pytest.raises(AnalysisError, match="not the robot's loop"):
        loops.robot_loop_analysis(resolve_model("cartpole"))


def _former_dedicated_pipeline(
    v_ref=0.5, omega_ref=0.0, eso=None, outer_loop=False, coordinates="acceleration"
):
    """The robot's analysis as it was before it went through the common path: the analysis's
    own error loop (tracking_error_loop, parameters bound), cut at τ_p = 0, the acceleration
    transform, channel_loop, eig(A + B C)."""
    from dmeda_ctrl.analysis.error_models import tracking_error_loop
    from dmeda_ctrl.analysis.linearisation import linearise_function
    from dmeda_ctrl.analysis.stability_analysis import stability

    loop = tracking_error_loop(None, v_ref, omega_ref, 0.0, eso, outer_loop=outer_loop)
    lin = linearise_function(
        loop.open_f,
        {"x": loop.x0, "tau_p": np.zeros(2), "w": np.zeros(5)},
        states="x",
        inputs=("tau_p",),
        outputs="tau_c",
    )
    A, B, C = np.array(lin.A), np.array(lin.B), np.array(lin.C)
    if coordinates == "acceleration":
        B, C = B @ np.linalg.inv(loop.input_matrix), loop.input_matrix @ C
    names = ("v", "omega") if coordinates == "acceleration" else ("tau_r", "tau_l")
    grid = np.logspace(-3, 5, 3000)
    channels = [loop_channels.channel_loop(n, A, B, C, i, grid).to_dict() for i, n in enumerate(names)]
    return channels, stability(A + B @ C).eigenvalues


@pytest.mark.parametrize(
    "case",
    [*ROBOT_CASES, {"omega_ref": 0.005, "eso": ESOGains.from_bandwidth(30.0)}],
    ids=["default", "torque", "outer-paper", "circle-outer-torque", "slow-yaw-wo30"],
)
def test_the_common_path_gives_the_former_dedicated_numbers_bitwise(case):
    """No golden numbers: the former pipeline recomputed from the analysis's own error loop.
    Every channel number and every pole equal bit for bit (the common path binds the
    parameters before differentiating, so CasADi folds the same constants)."""
    res = loop_analysis(**case)
    channels, poles = _former_dedicated_pipeline(**case)
    assert json.dumps([c.to_dict() for c in res.channels]) == json.dumps(channels)
    np.testing.assert_array_equal(res.closed_loop.eigenvalues, poles)
