"""Tests written against mutants that survived the rest of the suite (docs/testing.rst).

Each test names the mutant it kills; the mutation runner is ``.ci/mutation``.
"""

from __future__ import annotations

import errno
import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from dmeda_ctrl.analysis.loops import loop_analysis
from dmeda_ctrl.analysis.observer import analyse_observer, recommend_bandwidth
from dmeda_ctrl.config import (
    RECOMMENDED_ESO_BANDWIDTH,
    ROBOT_PARAMETER_LAYOUT,
    Config,
    DynamicGains,
    KinematicGains,
    RobotParameters,
    config_from_dict,
    config_to_toml,
    default_config,
    load_config,
)
from dmeda_ctrl.errors import ConfigError, OutputPathError, OutputWriteError
from dmeda_ctrl.io import OutputFiles, atomic_path, atomic_write_bytes, atomic_write_text, check_output_file
from dmeda_ctrl.models.eso import ESOGains

MINUS_3DB = 10.0 ** (-3.0 / 20.0)


# --------------------------------------------------------------------------- atomic writes
def _failing_write_bytes(monkeypatch: pytest.MonkeyPatch, fraction: float = 0.5) -> list[Path]:
    """Make ``Path.write_bytes`` write *fraction* of the data, then fail with ENOSPC.

    Returns the list of paths it was called on.
    """
    calls: list[Path] = []

    def write_bytes(self: Path, data: bytes) -> int:
        calls.append(self)
        with open(self, "wb") as f:
            f.write(data[: int(len(data) * fraction)])
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_bytes", write_bytes)
    return calls


def test_write_failing_part_way_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch):
    """Kills "write the target directly" in atomic_write_bytes: a disk-full error half-way
    through the write leaves the previous content whole and no temporary beside it."""
    target = tmp_path / "table.csv"
    target.write_text("old content\n")
    calls = _failing_write_bytes(monkeypatch)
    with pytest.raises(OutputWriteError, match=r"cannot write '.*table\.csv': No space left on device"):
        atomic_write_text(target, "new content\n" * 1000)
    monkeypatch.undo()
    assert calls and all(c != target for c in calls)  # the bytes went to a temporary
    assert target.read_text() == "old content\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_new_file_failing_part_way_leaves_nothing(tmp_path, monkeypatch):
    """No half-written file appears where none existed (nor the folder made for it)."""
    target = tmp_path / "sub" / "fig.png"
    _failing_write_bytes(monkeypatch, fraction=0.9)
    with pytest.raises(OutputWriteError, match="No space left"):
        atomic_write_bytes(target, b"\x89PNG" + bytes(4096))
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


def test_atomic_path_yields_a_temporary_and_renames_it_at_the_end(tmp_path):
    """Kills ``atomic_path`` yielding the target itself: inside the block the target still
    has its old content; the new content appears only when the block succeeds."""
    target = tmp_path / "x.json"
    target.write_text("old")
    with atomic_path(target) as tmp:
        assert tmp != target and tmp.parent == target.parent
        tmp.write_text("new, half")
        assert target.read_text() == "old"
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_atomic_write_returns_the_target_and_passes_foreign_os_errors_through(tmp_path):
    """The return value is the target; an OSError about another file raised inside the block
    is not turned into an error about the target (it propagates as it is)."""
    assert atomic_write_bytes(tmp_path / "a.bin", b"x") == tmp_path / "a.bin"
    assert atomic_write_text(str(tmp_path / "b.txt"), "x") == tmp_path / "b.txt"
    foreign = OSError(errno.ENOSPC, "No space left on device", "/elsewhere/input.csv")
    with pytest.raises(OSError) as info, atomic_path(tmp_path / "c.txt") as tmp:
        tmp.write_text("half")
        raise foreign
    assert info.value is foreign
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "b.txt"]


# --------------------------------------------------------------------------- output files
def test_output_may_not_be_an_input_through_a_dangling_link_or_a_hard_link(tmp_path):
    """``_same_file``: the same path (even a dangling symbolic link, which samefile cannot
    compare) and a hard link to the input are refused; a different file is accepted."""
    data = tmp_path / "data.csv"
    data.write_text("1,2\n")
    dangling = tmp_path / "gone.csv"
    dangling.symlink_to(tmp_path / "missing.csv")
    with pytest.raises(OutputPathError, match="is the input --reference"):
        check_output_file(dangling, "--csv", {"--reference": dangling})
    hard = tmp_path / "hard.csv"
    os.link(data, hard)
    with pytest.raises(OutputPathError, match="is the input --config"):
        check_output_file(hard, "--csv", {"--config": data})
    other = tmp_path / "out.csv"
    assert check_output_file(other, "--csv", {"--config": data}) == other  # new file
    other.write_text("old")
    assert check_output_file(other, "--csv", {"--config": data}) == other  # existing other file


def test_output_below_a_dangling_link_or_with_a_too_long_name_is_refused(tmp_path):
    link = tmp_path / "lnk"
    link.symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputPathError, match=r"--plot '.*lnk/p\.png': '.*lnk' is not a folder"):
        check_output_file(link / "p.png", "--plot")
    with pytest.raises(OutputPathError, match="--csv '.*': File name too long"):
        check_output_file(tmp_path / ("x" * 300), "--csv")


def _fail_rename_onto(monkeypatch: pytest.MonkeyPatch, victim: Path) -> None:
    """``os.replace(temporary, victim)`` fails with EIO; every other rename works."""
    real = os.replace

    def replace(src, dst, **kw):
        if Path(dst) == victim and ".dmeda-tmp-" in os.fspath(src):
            raise OSError(errno.EIO, "Input/output error", os.fspath(src))
        return real(src, dst, **kw)

    monkeypatch.setattr(os, "replace", replace)


def test_commit_failing_after_the_backup_restores_every_file(tmp_path, monkeypatch):
    """A rename failing after the old file was moved aside: the old file comes back, an
    output committed before it is undone (restored, or removed if it was new), nothing else
    is left in the folder."""
    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    a.write_text("old a")
    c.write_text("old c")
    _fail_rename_onto(monkeypatch, c)
    with (
        pytest.raises(OutputWriteError, match=r"cannot write '.*c\.txt': Input/output error"),
        OutputFiles({"--a": a, "--b": b, "--c": c}),
    ):
        for path in (a, b, c):
            atomic_write_text(path, "new")
    assert a.read_text() == "old a" and c.read_text() == "old c"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "c.txt"]


def test_output_files_commit_returns_the_written_files_once(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    files = OutputFiles({"--a": a, "--b": b})
    with files:
        atomic_write_text(b, "b")
    assert b.read_text() == "b" and not a.exists()
    assert files.commit() == []  # closed: a second commit does nothing
    files = OutputFiles({"--a": a})
    with files:
        atomic_write_text(a, "a")
        assert files.commit() == [a]  # written now, inside the block
        assert a.read_text() == "a"


def test_stage_refuses_undeclared_or_closed_outputs_and_names_the_target(tmp_path, monkeypatch):
    a = tmp_path / "a.txt"
    with OutputFiles({"--a": a}) as files:
        with (
            pytest.raises(OutputPathError, match="is not an output of this command"),
            files.stage(tmp_path / "b"),
        ):
            pass
        calls = _failing_write_bytes(monkeypatch)
        with pytest.raises(OutputWriteError) as info:
            atomic_write_text(a, "new")
        monkeypatch.undo()
        assert calls and ".dmeda-tmp-" in calls[0].name  # the staged temporary got the bytes
        assert "a.txt" in str(info.value) and "dmeda-tmp" not in str(info.value)
    with pytest.raises(OutputPathError, match="is not an output"), files.stage(a):
        pass
    files.rollback()
    assert files.commit() == []


def test_foreign_os_error_in_a_staged_write_propagates_and_rolls_back(tmp_path):
    """An OSError about another file inside a staged write is neither swallowed nor renamed,
    and the output is not committed."""
    a = tmp_path / "a.txt"
    foreign = OSError(errno.EIO, "Input/output error", "/elsewhere/input.csv")
    with pytest.raises(OSError) as info, OutputFiles({"--a": a}), atomic_path(a) as tmp:
        tmp.write_text("half")
        raise foreign
    assert info.value is foreign
    assert list(tmp_path.iterdir()) == []


def test_transaction_ends_with_its_block(tmp_path):
    """After the ``with`` block, a write to a former output goes straight to its file."""
    a = tmp_path / "a.txt"
    with OutputFiles({"--a": a}):
        atomic_write_text(a, "staged")
        assert not a.exists()
    atomic_write_text(a, "direct")
    assert a.read_text() == "direct"
    with pytest.raises(RuntimeError, match="boom"), OutputFiles({"--a": a}):
        raise RuntimeError("boom")
    atomic_write_text(a, "direct again")
    assert a.read_text() == "direct again"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


# --------------------------------------------------------------------------- bandwidths
@pytest.fixture(scope="module")
def loops():
    return loop_analysis(eso=ESOGains.from_bandwidth(20.0))


def _level_crossing(g, level: float, lo: float, hi: float) -> float:
    """First frequency in [lo, hi] where |g(jω)| crosses *level*, by bisection on a log grid."""
    w = np.logspace(math.log10(lo), math.log10(hi), 4000)
    mag = np.abs(np.asarray(g(1j * w)).ravel())
    k = int(np.flatnonzero(np.diff(np.sign(mag - level)) != 0)[0])

    def f(x: float) -> float:
        return abs(complex(np.squeeze(g(1j * x)))) - level

    return brentq(f, w[k], w[k + 1], xtol=1e-14, rtol=1e-13)


def test_loop_bandwidth_is_the_minus_3db_point_of_t(loops):
    """Kills the −2 dB (or any other level) bandwidth of T in analysis.loops:
    |T(j·ω_b)| = 10^(−3/20)·|T(0)| to 1e-9, and ω_b is the first such crossing (bisection on
    |T(jω)| from python-control's frequency response, to 1e-8 relative)."""
    for c in loops.channels:
        dc = abs(complex(np.squeeze(c.T(0j))))
        assert dc == pytest.approx(1.0, rel=1e-9)  # integral action: T(0) = 1
        bw = c.bandwidth_rad_s
        assert abs(complex(np.squeeze(c.T(1j * bw)))) == pytest.approx(MINUS_3DB * dc, rel=1e-9)
        assert bw == pytest.approx(_level_crossing(c.T, MINUS_3DB * dc, 1e-3, 1e5), rel=1e-8)


def test_sensitivity_bandwidth_is_where_s_first_reaches_1_over_sqrt2(loops):
    """Kills a changed level or a changed direction in ``_crossing_bandwidth``: |S(j·ω_s)| =
    1/√2 to 1e-5 (log-log interpolation on the 3000-point grid) and ω_s is the first rising
    crossing found by bisection, to 1e-5 relative."""
    level = 1.0 / math.sqrt(2.0)
    for c in loops.channels:
        ws = c.sensitivity_bandwidth_rad_s
        assert abs(complex(np.squeeze(c.S(1j * ws)))) == pytest.approx(level, rel=1e-5)
        assert ws == pytest.approx(_level_crossing(c.S, level, 1e-3, 1e5), rel=1e-5)
        below = np.logspace(-3, math.log10(ws) - 0.01, 200)
        assert np.all(np.abs(np.asarray(c.S(1j * below)).ravel()) < level)


@pytest.mark.parametrize("beta1,beta2", [(160.0, 110.0), (40.0, 400.0), (2.0, 100.0)])
def test_disturbance_bandwidth_is_the_minus_3db_point(beta1, beta2):
    """The ESO's disturbance bandwidth: |β2/(β2 − ω² + jβ1ω)| = 10^(−3/20) at ω_b, evaluated
    here by hand (not through the module's transfer function), to 1e-9."""
    wb = analyse_observer(ESOGains(beta1, beta2)).disturbance_bandwidth_rad_s
    assert abs(beta2 / complex(beta2 - wb**2, beta1 * wb)) == pytest.approx(MINUS_3DB, rel=1e-9)


# --------------------------------------------------------------------------- configuration
PAPER_ROBOT = [20.0, 0.8, 0.04, 0.25, 2.1, 1.4, 2.0, 5.0, 3.3, 4.5, 0.01, 0.0]


def test_parameter_layout_defaults_and_names_agree_with_robot_parameters():
    """The layout (plant FMU parameter defaults) and the dataclass carry the same paper values
    in the same order; the vector round trip keeps every entry in its place."""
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
    gain study (``recommend_bandwidth``, run here) recommends for the default robot; δ = 0.01."""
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
    with pytest.raises(ConfigError, match=match):
        make()


def test_configuration_tables_must_be_tables():
    with pytest.raises(ConfigError, match="configuration must be a table of sections"):
        config_from_dict([("robot", {})])  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"\[robot\] must be a table, got list"):
        config_from_dict({"robot": [1, 2]})


def test_toml_values_of_every_kind_read_back_with_a_toml_parser():
    """``_toml_value`` against the standard TOML parser: booleans, integers, floats, strings
    with quotes and backslashes, lists."""
    from dmeda_ctrl.config import _toml_value, tomllib

    for value in (True, False, 3, -7, 2.5, 1e-12, 'a "quoted" \\ path', [1.0, 2.0], [True, 2, "x"]):
        assert tomllib.loads(f"x = {_toml_value(value)}")["x"] == value


def test_toml_text_is_one_table_per_section_with_blank_lines(tmp_path):
    text = config_to_toml(Config())
    assert text.count("\n\n[") == 3 and text.startswith("[robot]\n") and text.endswith("\n")
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert load_config(path) == Config()


def test_deeply_nested_toml_is_a_config_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 50000 + "]" * 50000 + "\n")
    with pytest.raises(ConfigError, match="deep.toml: invalid TOML: nested too deeply"):
        load_config(path)
