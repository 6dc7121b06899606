"""Configuration dataclasses, TOML loading and validation."""

from __future__ import annotations

import dataclasses
import math

import pytest

from dmeda_ctrl.config import (
    Config,
    DynamicGains,
    ESOGains,
    KinematicGains,
    RobotParameters,
    config_from_dict,
    config_to_toml,
    load_config,
)
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import from_mapping, replace


def test_defaults_match_design():
    r = RobotParameters()
    assert (r.mass, r.inertia, r.wheel_radius, r.track_width) == (20.0, 0.8, 0.04, 0.25)
    assert r.friction == (2.1, 1.4, 2.0) and r.disturbance == (5.0, 3.3, 4.5)
    assert r.friction_smoothing == 0.01 and r.half_track == 0.125
    k = KinematicGains()
    assert (k.kx, k.ky, k.ktheta) == (2.8, 50.0, 6.5)
    assert DynamicGains() == DynamicGains(100.0, 100.0)
    assert ESOGains.paper() == ESOGains(beta1=160.0, beta2=110.0)


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RobotParameters().mass = 3.0  # type: ignore[misc]


def test_bandwidth_parameterisation():
    g = ESOGains.from_bandwidth(15.0)
    assert g.beta1 == 30.0 and g.beta2 == 225.0 and g.is_linear


def test_fal_linear_zone_gain():
    g = ESOGains(beta1=40, beta2=400, alpha=0.5, delta=0.04)
    assert math.isclose(g.linear_zone_beta2, 400 * 0.04**-0.5)


def test_toml_round_trip(tmp_path):
    cfg = Config(
        robot=RobotParameters(mass=25.0, friction=(1.0, 2.0, 3.0)), eso=ESOGains.from_bandwidth(12.5)
    )
    path = tmp_path / "c.toml"
    path.write_text(config_to_toml(cfg))
    assert load_config(path) == cfg


def test_partial_toml_uses_defaults(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[kinematic]\nky = 40\n")
    cfg = load_config(path)
    assert cfg.kinematic.ky == 40.0 and cfg.robot == RobotParameters()


def test_unknown_key_suggests(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[robot]\nwheel_radus = 0.05\n")
    with pytest.raises(ConfigError, match=r"did you mean 'wheel_radius'.*valid names: mass"):
        load_config(path)


def test_unknown_section():
    with pytest.raises(ConfigError, match="did you mean 'robot'"):
        config_from_dict({"robto": {}})


def test_nan_rejected(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[robot]\nmass = nan\n")
    with pytest.raises(ConfigError, match="mass must be finite"):
        load_config(path)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mass": 0.0}, "mass must be > 0"),
        ({"inertia": -1.0}, "inertia must be > 0"),
        ({"wheel_radius": float("inf")}, "wheel_radius must be finite"),
        ({"friction": (1.0, -1.0, 0.0)}, r"friction\[1\] must be >= 0"),
        ({"disturbance": (1.0, 2.0)}, "disturbance must have 3 entries"),
        ({"mass": "heavy"}, "mass must be a number"),
    ],
)
def test_impossible_robot_values(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        RobotParameters(**kwargs)


def test_eso_alpha_range():
    with pytest.raises(ConfigError, match=r"alpha must be in \(0.0, 1.0\]"):
        ESOGains(alpha=1.5)
    with pytest.raises(ConfigError, match="beta2 must be > 0"):
        ESOGains(beta2=-1)


def test_invalid_toml(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[robot\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(path)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        load_config(tmp_path / "none.toml")


def test_from_mapping_and_replace():
    k = from_mapping(KinematicGains, {"kx": 1.0}, ky=2.0)
    assert k == KinematicGains(kx=1.0, ky=2.0)
    with pytest.raises(ConfigError, match="did you mean 'ktheta'"):
        replace(k, kteta=1.0)
    assert replace(k, ktheta=3.0).ktheta == 3.0
