"""commands/model_options.py: the one definition of the discrete controller's options
(``--period``, ``--method``, ``--form``, ``--delay-samples``) every command uses."""

from __future__ import annotations

import argparse

import pytest

from dmeda_ctrl.cli import build_parser
from dmeda_ctrl.commands.argtypes import nonnegative_int, positive_float
from dmeda_ctrl.commands.model_options import (
    DEFAULT_DISCRETISATION,
    DEFAULT_FORM,
    DISCRETISATIONS,
    FORMS,
    add_period_arguments,
    period_settings,
)
from dmeda_ctrl.models.discrete import FORMS as LIBRARY_FORMS
from dmeda_ctrl.models.discrete import METHODS as LIBRARY_METHODS


def _sub(parser: argparse.ArgumentParser, *path: str) -> argparse.ArgumentParser:
    for name in path:
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = action.choices[name]
    return parser


def _actions(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {a.option_strings[0]: a for a in parser._actions if a.option_strings}


# every command with the discrete controller's options: (path, has --period, --period required)
COMMANDS = [
    (("track",), True, False),
    (("sweep",), True, False),
    (("codegen",), True, True),
    (("analyse", "loop"), True, False),
    (("analyse", "sampling"), False, False),
    (("fmu", "export"), True, False),
]


@pytest.mark.parametrize("path, has_period, required", COMMANDS)
def test_every_command_has_the_same_period_form_and_delay_options(path, has_period, required):
    acts = _actions(_sub(build_parser(), *path))
    pre = "with --period: " if has_period and not required else ""
    form, delay = acts["--form"], acts["--delay-samples"]
    assert (form.choices, form.default, form.type) == (FORMS, None, None)
    assert form.help == f"{pre}the discrete observer's form, predictive (default) or current"
    assert (delay.type, delay.default, delay.metavar) == (nonnegative_int, None, "N")
    assert delay.help == f"{pre}computation delay of N samples (default 0)"
    if has_period:
        period = acts["--period"]
        assert (period.type, period.default, period.required, period.metavar) == (
            positive_float,
            None,
            required,
            "T",
        )
    else:
        assert "--period" not in acts
    method = acts["--method"]
    assert method.default is None and set(DISCRETISATIONS) <= set(method.choices)


def test_the_names_and_defaults_are_the_librarys():
    assert DISCRETISATIONS == LIBRARY_METHODS and FORMS == LIBRARY_FORMS
    assert (DEFAULT_DISCRETISATION, DEFAULT_FORM) == ("zoh", "predictive")


def test_period_settings_applies_the_defaults_once():
    p = argparse.ArgumentParser()
    add_period_arguments(p, "T", True)
    assert period_settings(p.parse_args([])) == {
        "period": None,
        "discretisation": "zoh",
        "form": "predictive",
        "delay_samples": 0,
    }
    args = p.parse_args(
        ["--period", "0.01", "--method", "tustin", "--form", "current", "--delay-samples", "2"]
    )
    assert period_settings(args) == {
        "period": 0.01,
        "discretisation": "tustin",
        "form": "current",
        "delay_samples": 2,
    }
    # the robot's integrator (track --method rk4) is not a discretisation: the default
    assert period_settings(argparse.Namespace(method="rk4"))["discretisation"] == "zoh"


def test_per_command_differences_are_parameters():
    required = argparse.ArgumentParser(exit_on_error=False)
    add_period_arguments(required, "T", True, required=True)
    with pytest.raises(SystemExit):
        required.parse_args([])  # codegen: --period is required
    repeated = argparse.ArgumentParser()
    add_period_arguments(repeated, None, True, repeat_method=True)
    assert repeated.parse_args(["--method", "zoh", "--method", "euler"]).method == ["zoh", "euler"]
    with pytest.raises(SystemExit):
        repeated.parse_args(["--period", "0.1"])  # analyse sampling: no --period
    bad = argparse.ArgumentParser()
    add_period_arguments(bad, "T")
    for text in ("0", "-1", "nan", "inf", "x"):
        with pytest.raises(SystemExit):
            bad.parse_args(["--period", text])


def test_the_scenario_checks_track_and_sweep_share():
    """The robot's --setpoint/--disturbance: refused, defaulted, checked; a loop's: finite, parsed."""
    from dmeda_ctrl.commands.model_options import (
        ROBOT_DISTURBANCE,
        check_loop_scenario,
        check_robot_scenario,
        finite,
    )
    from dmeda_ctrl.errors import ConfigError, ModelError

    args = argparse.Namespace(setpoint=None, disturbance=None)
    check_robot_scenario(args)
    assert args.disturbance == ROBOT_DISTURBANCE == "constant"
    for disturbance in ("none", "square"):
        check_robot_scenario(argparse.Namespace(setpoint=None, disturbance=disturbance))
    with pytest.raises(ConfigError, match="^--setpoint is an option of a --model loop"):
        check_robot_scenario(argparse.Namespace(setpoint=1.0, disturbance=None))
    with pytest.raises(
        ConfigError, match="^--disturbance F:step:1: NAME:KIND:AMPLITUDE.*none, constant, square$"
    ):
        check_robot_scenario(argparse.Namespace(setpoint=None, disturbance="F:step:1"))
    with pytest.raises(ConfigError, match="unknown disturbance 'sqaure'; did you mean 'square'"):
        check_robot_scenario(argparse.Namespace(setpoint=None, disturbance="sqaure"))
    for disturbance in (None, "none", "F:sine:0.5:2"):
        check_loop_scenario(argparse.Namespace(setpoint=0.5, disturbance=disturbance))
    with pytest.raises(ConfigError, match=r"^--setpoint must be finite, got nan$"):
        check_loop_scenario(argparse.Namespace(setpoint=float("nan"), disturbance=None))
    with pytest.raises(ModelError, match="unknown kind 'ramp'"):
        check_loop_scenario(argparse.Namespace(setpoint=None, disturbance="F:ramp:1"))
    with pytest.raises(ConfigError, match=r"^--dt must be > 0, got 0.0$"):
        finite("--dt", 0.0, 0.0, strict=True)
    with pytest.raises(ConfigError, match=r"^--noise must be >= 0, got -0.1$"):
        finite("--noise", -0.1, 0.0)
    finite("--noise", 0.0, 0.0)
    finite("--duration", None, 0.0, strict=True)  # not given: accepted


def test_robot_loop_options_of_track_and_of_sweep():
    """track has --no-eso and --delay-signal, sweep does not: both map onto the same options."""
    from dmeda_ctrl.commands.model_options import robot_loop_options
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions

    sweep = argparse.Namespace(torque_limit=5.0, delay=0.01, noise=0.1)
    assert robot_loop_options(sweep) == ClosedLoopOptions(torque_limit=5.0, delay=0.01, noise=0.1)
    track = argparse.Namespace(**vars(sweep), no_eso=True, delay_signal="command")
    options = robot_loop_options(track)
    assert options.use_eso is False and options.delay_signal == "command" and options.noise == 0.1
    track.delay_signal = None
    assert robot_loop_options(track).delay_signal == "torque"
