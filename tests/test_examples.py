"""The examples run headless and produce what they promise."""

from __future__ import annotations

import math

from examples import (
    cartpole,
    dc_motor,
    discrete_drive,
    fmu_cosim,
    observer_study,
    plan_and_track,
    two_link_arm,
)


def test_plan_and_track(tmp_path):
    out = plan_and_track.main(tmp_path, show=False)
    assert out["found"] and out["length"] >= out["astar_length"] - 1e-9
    assert (tmp_path / "reference.json").is_file() and (tmp_path / "paths.png").is_file()
    # tracking a planned reference: both ESO choices stay within 5 cm of the reference
    assert out["position_error_max_paper"] < 0.05
    assert out["position_error_max_recommended"] < 0.05


def test_observer_study(tmp_path):
    rows = observer_study.main(tmp_path)
    paper = rows["paper"]
    slow = max(p[0] for p in paper["poles"])  # slowest real part
    assert math.isclose(slow, (-160 + math.sqrt(160**2 - 4 * 110)) / 2, rel_tol=1e-9)
    assert rows["omega_o=40"]["disturbance_bandwidth_rad_s"] > paper["disturbance_bandwidth_rad_s"]
    assert (tmp_path / "observer.json").is_file()


def test_fmu_cosim(tmp_path):
    out = fmu_cosim.main(tmp_path, duration=2.0)
    assert out["max_position_difference_m"] < 1e-8  # stage coupling equals native RK4


def test_two_link_arm(tmp_path):
    out = two_link_arm.main(tmp_path, samples=30)
    # derived M, C, G vs the textbook closed form: relative 1e-12
    assert max(out["max_relative_difference"].values()) < 1e-12
    assert out["states"] == ["q1", "q2", "dq1", "dq2"] and (tmp_path / "arm.json").is_file()


def test_cartpole(tmp_path):
    out = cartpole.main(tmp_path, duration=6.0)
    assert out["states"] == ["x", "theta", "dx", "dtheta", "eso_z1", "eso_z2", "eso_z3"]
    # linearised plant vs textbook D_P roots; ADRC loop vs the closed-form polynomial χ
    assert out["plant_pole_max_difference"] < 1e-9
    assert out["loop_polynomial_max_relative_difference"] < 1e-10
    assert out["loop_pole_max_relative_difference"] < 1e-8
    assert out["stability"]["verdict"] == "stable" and out["margins"]["closed_loop_stable"]
    assert out["margins"]["phase_margin_deg"] > 30 and out["margins"]["open_loop_rhp_poles"] == 0
    # native RK4 vs solve_ivp on the same Function; the set-point is reached
    sim = out["simulation"]
    assert sim["rk4_vs_solve_ivp_max_abs"] < 1e-8
    assert abs(sim["final_position_m"] - sim["step_m"]) < 0.01 * sim["step_m"]
    # the derived plant as an FMU (validated) in a System with the ADRC block: the hold's
    # O(h) difference to the continuous loop (0.13 mm at 1 ms), first order (ratio 2 ± 10 %)
    cosim = out["cosimulation"]
    assert cosim["validation_problems"] == []
    assert cosim["position_difference_h1ms_m"] < 1e-3 * sim["step_m"] * 2
    assert 1.8 < cosim["ratio_h2_h1"] < 2.2
    for name in ("cartpole.json", "cartpole_poles.png", "cartpole_bode.png", "cartpole.fmu"):
        assert (tmp_path / name).is_file()


def test_discrete_drive(tmp_path):
    out = discrete_drive.main(tmp_path)
    # forward-Euler ESO at omega_o*T = 2.5: poles at -1.5; zoh at the same T: e^-2.5
    assert not out["observer_25ms"]["euler"]["stable"] and out["observer_25ms"]["zoh"]["stable"]
    assert abs(out["observer_25ms"]["zoh"]["spectral_radius"] - 0.0821) < 1e-3
    # sampled vs continuous loop: 1.8 mrad at 1 ms on a 1 rad step, first order in T
    assert out["angle_difference_1ms_rad"] < 3e-3 and 1.8 < out["ratio_1ms_0_5ms"] < 2.2
    assert out["verification"]["bitwise"] and out["verification"]["steps"] == 10_000
    assert abs(out["final_angle_rad"] - 1.0) < 1e-4 and out["max_current_a"] == 2.0
    assert (tmp_path / "drive-c" / "drive.c").is_file() and (tmp_path / "drive.json").is_file()


def test_discrete_drive_deploy(tmp_path):
    out = discrete_drive.deploy(tmp_path)
    # the period is the sweep's recommendation: within the rule's 5 deg of the continuous PM
    assert 1e-3 < out["period_s"] < 1e-2 and "5 deg" in out["rule"]
    assert 0 < out["continuous_phase_margin_deg"] - out["phase_margin_deg"] <= 5.0
    # compiled C + plant FMU (RK4 at T/4) vs track --period T --dt T/4 (the toolbox's RK4 at
    # the same step): equal to rounding (measured 0.0; a plant FMU at T/8 is 5e-10 rad/s off)
    assert out["samples"] == round(0.5 / out["period_s"])
    assert out["max_angle_difference_rad"] <= 1e-12 and out["max_speed_difference_rad_s"] <= 1e-12
    assert out["max_current_difference_a"] <= 1e-12
    assert abs(out["final_angle_rad"] - 1.0) < 0.01  # the 1 rad step is tracked
    for name in ("drive_plant.fmu", "deploy.json", "drive-deploy-c/drive.c"):
        assert (tmp_path / name).is_file()


def test_dc_motor(tmp_path):
    out = dc_motor.main(tmp_path)
    assert out["speed"]["reason"] == "marginally stable: pole 0 from theta (not fed back)"
    assert out["angle"]["stable"] is True and (tmp_path / "summary.json").is_file()
