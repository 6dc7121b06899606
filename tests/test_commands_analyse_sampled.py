"""``dmeda analyse loop --period`` and ``dmeda analyse sampling`` (commands/analyse_sampled.py):
the sampled margins, the period sweep and its figure, bad input."""

from __future__ import annotations

import json

import pytest
from conftest import FIXTURES
from conftest import analyse_json as _main_json

from dmeda_ctrl.cli import main

PLANTS = FIXTURES / "models" / "plants.py"


# ---------------------------------------------------------------- --period, analyse sampling (issue 28)
def test_loop_period_gives_the_sampled_margins(capsys):
    """--period: the continuous JSON keys, z-plane poles, the sampling block; the loss beside."""
    cont = json.loads(_main_json(capsys, "loop", "--model", "cartpole"))
    d = json.loads(_main_json(capsys, "loop", "--model", "cartpole", "--period", "0.01", "--form", "current"))
    assert set(cont["channels"]["F"]) <= set(d["channels"]["F"])
    assert d["sampling"]["form"] == "current" and d["sampling"]["period_s"] == 0.01
    assert d["stable"] is True and len(d["closed_loop_poles_z"]) == len(d["closed_loop_poles"])
    ch = d["channels"]["F"]
    assert ch["continuous_phase_margin_deg"] == cont["channels"]["F"]["phase_margin_deg"]
    assert 0 < ch["phase_margin_loss_deg"] < 2
    # the sampled loop's phase crossover lies just below the continuous one (a small phase loss)
    gm_c, w_c = cont["channels"]["F"]["gain_margin"], cont["channels"]["F"]["phase_crossover_rad_s"]
    assert 0.95 * gm_c < ch["gain_margin"] < gm_c and 0.95 * w_c < ch["phase_crossover_rad_s"] < w_c


def test_sampling_sweep_of_the_robot(capsys):
    """The robot (default model): its v channel's rows, the 5-deg rule at 1 ms (2.6 deg lost;
    5.2 at 2 ms), the channel named in the JSON and the text."""
    args = ("sampling", "--periods", "5e-4:2e-3:3", "--method", "zoh")
    d = json.loads(_main_json(capsys, *args))
    assert d["model"] == "robot" and d["channel"] == "v" and d["continuous"]["observer_bandwidth_rad_s"] == 40
    rows = d["methods"]["zoh"]["rows"]
    assert [r["period_s"] for r in rows] == pytest.approx([5e-4, 1e-3, 2e-3])
    assert rows[1]["phase_loss_deg"] < 5.0 < rows[2]["phase_loss_deg"]
    assert d["recommended"]["period_s"] == pytest.approx(1e-3)
    assert main(["analyse", *args]) == 0
    out, _ = capsys.readouterr()
    assert out.startswith("robot (channel v): continuous PM 79.8 deg at w_gc 99.61 rad/s, w_o 40 rad/s")


def test_loop_period_unstable_euler_is_a_result(capsys):
    assert main(["analyse", "loop", "--model", "cartpole", "--period", "0.3", "--method", "euler"]) == 0
    out, _ = capsys.readouterr()
    assert out.splitlines()[1].startswith("unstable: pole z = ") and "observer UNSTABLE" in out


def test_sampling_sweep_writes_its_figure(capsys, tmp_path):
    fig = tmp_path / "pm.png"
    args = ("sampling", "--model", "cartpole", "--periods", "0.005:0.05:2", "--method", "zoh")
    d = json.loads(_main_json(capsys, *args, "--figure", str(fig)))
    assert list(d["methods"]) == ["zoh"] and d["figure"] == str(fig)
    assert fig.read_bytes()[:4] == b"\x89PNG"
    assert d["recommended"] == {
        "method": "zoh",
        "period_s": 0.05,
        "rate_hz": pytest.approx(20.0),
        "omega_o_T": pytest.approx(0.4),
    }
    assert main(["analyse", *args]) == 0
    out, _ = capsys.readouterr()
    assert "recommended: zoh at T = 0.05 s (20 Hz, w_o T = 0.4)" in out and out.rstrip().splitlines()[
        -1
    ].startswith("rule: the largest swept period T")


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("loop", "--period", "0.01", "--coordinates", "wheel"), "invalid choice"),
        (("loop", "--method", "euler"), "--method needs --period"),
        (("loop", "--model", "cartpole", "--method", "euler"), "--method needs --period"),
        (("loop", "--model", "cartpole", "--delay-samples", "1"), "--delay-samples needs --period"),
        (("loop", "--model", "cartpole", "--period", "0"), "expected finite number > 0"),
        (("loop", "--model", "cartpole", "--period", "0.01", "--delay-samples", "65"), "delay_samples"),
        (
            ("loop", "--model", f"{PLANTS}:p_controlled_msd", "--period", "0.01"),
            "discretise needs an ADRCLoop",
        ),
        (("sampling", "--periods", "0:1:3"), "LO"),
        (("sampling", "--model", "cartpole", "--periods", "1:0.1:3"), "LO > HI"),
        (("sampling", "--model", "cartpole", "--figure", "f.xyz"), "--figure: unsupported format 'xyz'"),
        (("sampling", "--model", "cartpole", "--max-phase-loss", "-1"), "expected finite number > 0"),
    ],
)
def test_sampled_bad_input_exits_2(args, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["analyse", *args]) == 2
    out, err = capsys.readouterr()
    assert match in err and err.count("\n") == 1
    assert out == "" and not any(tmp_path.iterdir())
