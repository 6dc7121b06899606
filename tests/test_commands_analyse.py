"""``dmeda analyse observer|kinematic|loop``: JSON payloads and exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmeda_ctrl.cli import main


def _json(proc):
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1  # exactly one JSON object on stdout
    return json.loads(proc.stdout)


def test_observer_paper_gains(cli):
    d = _json(cli("analyse", "observer", "--beta1", "160", "--beta2", "110", "--json"))
    np.testing.assert_allclose(sorted(p[0] for p in d["poles"]), [-159.30952, -0.69048], rtol=1e-5)
    assert d["stable"] is True
    assert d["disturbance_bandwidth_rad_s"] == pytest.approx(
        d["disturbance_bandwidth_analytic_rad_s"], rel=1e-8
    )
    assert d["noise_gain_peak"] == pytest.approx(110 / 160)
    assert d["square_wave_error_max_linear"] == pytest.approx(5.0486, rel=1e-3)


def test_observer_sweep_and_bandwidth(cli):
    d = _json(cli("analyse", "observer", "--sweep-bandwidth", "1:100:3", "--json"))
    assert d["bandwidths_rad_s"] == pytest.approx([1.0, 10.0, 100.0])
    assert [row["poles"][0][0] for row in d["sweep"]] == pytest.approx([-1.0, -10.0, -100.0], rel=1e-6)


def test_kinematic_straight_line_and_unstable_choice(cli):
    d = _json(cli("analyse", "kinematic", "--v-ref", "0.5", "--json"))
    assert d["stable"] is True
    np.testing.assert_allclose(
        sorted(p[0] for p in d["poles"]), sorted(p[0] for p in d["closed_form_poles"]), rtol=1e-9
    )
    bad = _json(cli("analyse", "kinematic", "--v-ref", "-0.5", "--json"))  # reported, not a crash
    assert bad["stable"] is False and bad["verdict"] == "unstable"


def test_loop_margins(cli):
    d = _json(cli("analyse", "loop", "--eso", "paper", "--json"))
    assert d["stable"] is True
    assert set(d["channels"]) == {"v", "omega"}
    assert 85 < d["channels"]["v"]["phase_margin_deg"] < 95
    assert d["channels"]["v"]["delay_margin_s"] == pytest.approx(0.0156, rel=0.02)


@pytest.mark.parametrize(
    "args,match",
    [
        (("observer", "--beta1", "-160", "--beta2", "110"), "argument --beta1: expected finite number > 0"),
        (("observer", "--sweep-bandwidth", "10:1:5"), "empty sweep range"),
        (("kinematic", "--kx", "-1"), "argument --kx: expected finite number > 0"),
    ],
)
def test_bad_input_exits_2(args, match, capsys):
    assert main(["analyse", *args]) == 2
    out, err = capsys.readouterr()
    assert match in err and err.count("\n") == 1
    assert out == ""
