"""``dmeda analyse loop|observer --model`` of a user model (commands/analyse_model.py): its
margins, uncontrolled states, trim and configuration file, observer and bandwidth sweep."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import FIXTURES
from conftest import analyse_json as _main_json

from dmeda_ctrl.cli import main

PLANTS = FIXTURES / "models" / "plants.py"
MSD = ("--model", f"{PLANTS}:msd", "--output", "pos", "--b0", "1", "--controller-bandwidth", "2")


def test_loop_of_a_user_model(capsys):
    d = json.loads(_main_json(capsys, "loop", *MSD))
    assert d["model"] == f"{PLANTS}:msd" and d["stable"] is True
    assert d["reason"].startswith("stable: slowest pole")
    assert set(d["channels"]) == {"F"}
    ch = d["channels"]["F"]
    assert isinstance(ch["gain_margin"], float) and ch["gain_margin"] > 1 and 0 < ch["phase_margin_deg"] < 180
    assert ch["delay_margin_s"] == pytest.approx(
        np.radians(ch["phase_margin_deg"]) / ch["gain_crossover_rad_s"]
    )


def test_loop_of_the_motor_names_its_uncontrolled_integrator(capsys):
    args = ("--model", f"{PLANTS}:motor", "--output", "omega", "--b0", "2", "--controller-bandwidth", "5")
    assert main(["analyse", "loop", *args]) == 0
    out, _ = capsys.readouterr()
    assert out.splitlines()[0].endswith("marginally stable: pole 0 from theta (not fed back)")


def test_trim_and_config_file(capsys, tmp_path):
    d = json.loads(_main_json(capsys, "loop", *MSD, "--x0", "pos=0.5", "--trim"))
    assert d["trimmed"] is True and d["operating_point"]["x"]["eso_z3"] == pytest.approx(-1.0)
    cfg = tmp_path / "msd.toml"
    cfg.write_text(
        '[controller]\noutput = "pos"\nb0 = 1.0\ncontroller_bandwidth = 2.0\n[parameters]\nk = 4.0\n'
    )
    e = json.loads(_main_json(capsys, "loop", "--model", f"{PLANTS}:msd", "--config", str(cfg)))
    assert e["operating_point"]["p"]["k"] == 4.0
    f = json.loads(
        _main_json(capsys, "loop", "--model", f"{PLANTS}:msd", "--config", str(cfg), "--set", "k=2")
    )
    assert f == {**f, "channels": json.loads(_main_json(capsys, "loop", *MSD))["channels"]}  # CLI wins


def test_observer_of_a_user_model(capsys):
    d = json.loads(_main_json(capsys, "observer", *MSD))
    assert d["order"] == 3 and d["stable"] is True
    np.testing.assert_allclose([p[0] for p in d["poles"]], [-10.0] * 3, rtol=1e-4)  # omega_o = 5 omega_c
    s = json.loads(_main_json(capsys, "observer", *MSD, "--sweep-bandwidth", "5:20:2"))
    assert [r["bandwidth_rad_s"] for r in s["sweep"]] == pytest.approx([5.0, 20.0])
    assert all(r["loop_stable"] for r in s["sweep"])
    b = json.loads(_main_json(capsys, "observer", *MSD, "--bandwidth", "20"))
    assert b["beta"] == pytest.approx([60.0, 1200.0, 8000.0])
