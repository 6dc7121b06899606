"""``dmeda fmu cosim FILE.fmu --compare`` and ``--period`` (commands/fmu_cosim.py): the native
counterpart of a co-simulation, the discrete controller of track --period, its refusals."""

from __future__ import annotations

import json

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import pytest


def test_cosim_json_and_compare(cli):
    proc = cli(
        "fmu",
        "cosim",
        str(cache.plant_fmu(3)),
        "--duration",
        "2",
        "--step",
        "0.001",
        "--reference",
        "line",
        "--coupling",
        "stage",
        "--compare",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert res["native_max_position_difference"] < 1e-9
    assert res["meta"]["coupling"] == "stage"
    # the metric is the native run's own (stage coupling = the native RK4 loop to round-off)
    from dmeda_ctrl.fmu.export import build_closed_loop
    from dmeda_ctrl.models.simulation import simulate

    native = simulate(build_closed_loop("line"), 2.0, 1e-3, method="rk4")
    assert res["position_error_max"] == pytest.approx(native.metrics.position_error_max, abs=1e-9)


def test_cosim_period_equals_track_period(cli, tmp_path):
    """``fmu cosim PLANT --period T`` runs the discrete DME-DA as ``track --period T`` does: the
    metrics of both JSON objects equal to 1e-9 relative (the plant in C against CasADi; measured
    6e-13), ``--compare`` (the sampled native run) within 1e-10 m at every sample."""
    sampled = ["--period", "0.004", "--method", "tustin", "--form", "current", "--delay-samples", "1"]
    common = ["--reference", "line", "--duration", "1", *sampled]
    co = cli("fmu", "cosim", str(cache.plant_fmu(3)), *common, "--me-step", "0.001", "--compare", "--json")
    tr = cli("track", *common, "--dt", "0.001", "--json")
    assert co.returncode == 0 and tr.returncode == 0, (co.stderr, tr.stderr)
    a, b = json.loads(co.stdout), json.loads(tr.stdout)
    assert a["native_max_position_difference"] < 1e-10
    assert a["meta"]["period"] == b["period"] == 0.004 and a["meta"]["steps_per_sample"] == 1
    keys = (
        "position_error_max",
        "position_error_rms",
        "heading_error_max",
        "velocity_error_rms",
        "itae_position",
    )
    for key in keys:
        assert a[key] == pytest.approx(b[key], rel=1e-9), key
    text = cli("fmu", "cosim", str(cache.plant_fmu(3)), *common, "--step", "0.002")
    assert (
        text.returncode == 0
        and "discrete DME-DA: tustin current ESO at T = 0.004 s (every 2 steps)" in text.stdout
    )


@pytest.mark.parametrize(
    "extra, message",
    [
        (
            ["--period", "0.004", "--step", "0.003"],
            "the communication step 0.003 s must divide --period 0.004 s",
        ),
        (
            ["--period", "0.004", "--step", "0.008"],
            "the communication step 0.008 s must divide --period 0.004 s",
        ),
        (
            ["--period", "0.004", "--coupling", "stage"],
            "--period samples the controller at communication points",
        ),
        (["--period", "0"], "argument --period: expected finite number > 0"),
        (["--form", "current"], "--form is an option of the discrete controller: it needs --period T"),
        (["--delay-samples", "1"], "--delay-samples is an option of the discrete controller"),
    ],
)
def test_cosim_period_bad_values_exit_2_with_one_line(cli, tmp_path, extra, message):
    csv = tmp_path / "run.csv"
    proc = cli("fmu", "cosim", str(cache.plant_fmu(3)), "--duration", "0.1", *extra, "--csv", str(csv))
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and message in err[0], proc.stderr
    assert not csv.exists()
