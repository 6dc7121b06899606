"""Configuration dataclasses, TOML loading and validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dmeda_ctrl.analysis.observer import recommend_bandwidth
from dmeda_ctrl.config import (
    RECOMMENDED_ESO_BANDWIDTH,
    ROBOT_PARAMETER_LAYOUT,
    Config,
    DynamicGains,
    ESOGains,
    KinematicGains,
    RobotParameters,
    config_from_dict,
    config_to_toml,
    default_config,
    load_config,
)
from dmeda_ctrl.errors import ConfigError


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


# -- Written against the survivors of the mutation run of dmeda_ctrl/config.py ---------------------


# --------------------------------------------------------------------------- configuration
PAPER_ROBOT = [20.0, 0.8, 0.04, 0.25, 2.1, 1.4, 2.0, 5.0, 3.3, 4.5, 0.01, 0.0]


def test_parameter_layout_defaults_and_names_agree_with_robot_parameters():
    """The layout (plant FMU parameter defaults) and the dataclass carry the same paper values
    in the same order; the vector round trip keeps every entry in its place.

    Written against a mutation-run survivor of dmeda_ctrl/config.py.
    """
    assert RobotParameters().as_vector() == PAPER_ROBOT
    np.testing.assert_array_equal(ROBOT_PARAMETER_LAYOUT.defaults, PAPER_ROBOT)
    assert ROBOT_PARAMETER_LAYOUT.names == RobotParameters.PARAMETER_NAMES
    assert ROBOT_PARAMETER_LAYOUT.names[:4] == ("mass", "inertia", "wheel_radius", "track_width")
    assert ROBOT_PARAMETER_LAYOUT.names[-2:] == ("friction_smoothing", "com_offset")
    values = [21.0, 0.9, 0.05, 0.3, 1.1, 1.2, 1.3, 0.4, 0.5, 0.6, 0.02, 0.03]
    robot = RobotParameters.from_vector(values)
    assert robot.friction == (1.1, 1.2, 1.3) and robot.disturbance == (0.4, 0.5, 0.6)
    assert robot.as_vector() == values
    np.testing.assert_array_equal(robot.layout().defaults, values)
    assert default_config() == Config() and default_config().robot == RobotParameters()


def test_gain_defaults_follow_the_recommended_bandwidth():
    """β1 = 2ω_o, β2 = ω_o² at ω_o = RECOMMENDED_ESO_BANDWIDTH, which is what the observer
    gain study (``recommend_bandwidth``, run here) recommends for the default robot; δ = 0.01.

    Written against a mutation-run survivor of dmeda_ctrl/config.py.
    """
    w = RECOMMENDED_ESO_BANDWIDTH
    assert recommend_bandwidth().bandwidth == w
    assert ESOGains() == ESOGains(beta1=2.0 * w, beta2=w * w, alpha=1.0, delta=0.01)
    assert (ESOGains().beta1, ESOGains().beta2) == (80.0, 1600.0)
    assert ESOGains.from_bandwidth(7.0).delta == 0.01 and ESOGains.from_bandwidth(7.0).alpha == 1.0


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: KinematicGains(kx=0.0), "kx"),
        (lambda: KinematicGains(ky=-1.0), "ky"),
        (lambda: KinematicGains(ktheta=math.nan), "ktheta"),
        (lambda: DynamicGains(kv=0.0), "kv"),
        (lambda: DynamicGains(komega=-5.0), "komega"),
        (lambda: ESOGains(beta1=-1.0), "beta1"),
        (lambda: ESOGains(beta2=0.0), "beta2"),
        (lambda: ESOGains(delta=0.0), "delta"),
        (lambda: RobotParameters(com_offset=math.inf), "com_offset"),
        (lambda: RobotParameters(mass=-2.0), "mass"),
    ],
)
def test_every_gain_and_parameter_is_validated(make, match):
    """Written against a mutation-run survivor of dmeda_ctrl/config.py."""
    with pytest.raises(ConfigError, match=match):
        make()


def test_configuration_tables_must_be_tables():
    """Written against a mutation-run survivor of dmeda_ctrl/config.py."""
    with pytest.raises(ConfigError, match="configuration must be a table of sections"):
        config_from_dict([("robot", {})])  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"\[robot\] must be a table, got list"):
        config_from_dict({"robot": [1, 2]})


def test_toml_values_of_every_kind_read_back_with_a_toml_parser():
    """``_toml_value`` against the standard TOML parser: booleans, integers, floats, strings
    with quotes and backslashes, lists.

    Written against a mutation-run survivor of dmeda_ctrl/config.py.
    """
    from dmeda_ctrl.config import _toml_value
    from dmeda_ctrl.io.inputs import tomllib  # tomli on 3.10

    for value in (True, False, 3, -7, 2.5, 1e-12, 'a "quoted" \\ path', [1.0, 2.0], [True, 2, "x"]):
        assert tomllib.loads(f"x = {_toml_value(value)}")["x"] == value


def test_toml_text_is_one_table_per_section_with_blank_lines(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/config.py."""
    text = config_to_toml(Config())
    assert text.count("\n\n[") == 3 and text.startswith("[robot]\n") and text.endswith("\n")
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert load_config(path) == Config()


def test_deeply_nested_toml_is_a_config_error(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/config.py."""
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 50000 + "]" * 50000 + "\n")
    with pytest.raises(ConfigError, match="deep.toml: invalid TOML: nested too deeply"):
        load_config(path)
