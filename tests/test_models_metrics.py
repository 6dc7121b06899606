"""Known-answer tests of models/metrics.py on synthetic series."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.io import dumps_json
from dmeda_ctrl.models.metrics import (
    estimation_mask,
    frame_errors,
    overshoot_percent,
    position_error,
    tracking_metrics,
    wrap_angle,
)


def _line_run(n=1001, duration=10.0, offset=None):
    """Reference on the x axis at 1 m/s; the robot lags/offsets by a known amount."""
    t = np.linspace(0.0, duration, n)
    refs = np.column_stack([t, 0 * t, 0 * t, 1 + 0 * t, 0 * t, 0 * t, 0 * t])
    off = np.zeros_like(t) if offset is None else offset(t)
    states = np.column_stack([t, off, 0 * t, 1 + 0 * t, 0 * t])
    return t, states, refs


def test_frame_errors_known_values():
    ex, ey, eth = frame_errors(0.0, 0.0, np.pi / 2, 1.0, 2.0, -np.pi + 0.1)
    # robot faces +y: the reference (1, 2) is 2 ahead and 1 to the right (e_y = −1)
    assert ex == pytest.approx(2.0) and ey == pytest.approx(-1.0)
    assert eth == pytest.approx(wrap_angle(-np.pi + 0.1 - np.pi / 2))
    assert eth == pytest.approx(np.pi / 2 + 0.1)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi) and wrap_angle(3 * np.pi) == pytest.approx(np.pi)


def test_position_error():
    e = position_error([0, 1], [0, 1], [0, 1], [3, 1], [4, 1])
    assert np.allclose(e, [5.0, 0.0])
    with pytest.raises(AnalysisError, match="x_r has 1 samples, expected 2"):
        position_error([0, 1], [0, 1], [0, 1], [3], [4, 1])


def test_constant_offset_metrics():
    t, st, rf = _line_run(offset=lambda t: 0.3 + 0 * t)  # robot 0.3 m left of the path
    m = tracking_metrics(t, st, rf)
    assert m.position_error_max == pytest.approx(0.3) and m.position_error_rms == pytest.approx(0.3)
    assert m.lateral_error_max == pytest.approx(0.3) and m.longitudinal_error_max == pytest.approx(0.0)
    assert m.steady_position_error_max == pytest.approx(0.3)
    assert m.heading_error_max == 0.0 and m.velocity_error_rms == 0.0
    assert m.overshoot_percent == 0.0  # never crosses zero
    assert m.itae_position == pytest.approx(0.3 * 10.0**2 / 2, rel=1e-9)  # ∫ t·0.3 dt
    assert m.disturbance_estimate_error_max is None and m.command_velocity_error_rms is None


def test_steady_state_window():
    # error 1 m before t = 5 s, 0.1 m afterwards
    t, st, rf = _line_run(offset=lambda t: np.where(t < 5.0, 1.0, 0.1))
    m = tracking_metrics(t, st, rf)
    assert m.position_error_max == pytest.approx(1.0)
    assert m.steady_position_error_max == pytest.approx(0.1)
    assert tracking_metrics(t, st, rf, settle_time=8.0).steady_position_error_rms == pytest.approx(0.1)
    assert tracking_metrics(t, st, rf, settle_time=2.0).steady_position_error_max == pytest.approx(1.0)
    # RMS with half the samples at 1 and half at 0.1 (500 of 1001 samples are < 5 s)
    assert m.position_error_rms == pytest.approx(math.sqrt((500 * 1.0 + 501 * 0.01) / 1001))


def test_overshoot_of_damped_lateral_error():
    # e_y(t) = −y (robot heading 0): y(t) = 0.5 e^{−t} cos(2t) swings past zero
    y = lambda t: 0.5 * np.exp(-t) * np.cos(2 * t)  # noqa: E731
    t, st, rf = _line_run(n=20001, offset=y)
    m = tracking_metrics(t, st, rf)
    # first minimum of e^{−t} cos 2t: tan(2t) = −1/2 → t* = (π − atan(1/2))/2
    ts = (np.pi - np.arctan(0.5)) / 2
    expected = 100 * np.exp(-ts) * abs(np.cos(2 * ts))
    assert m.overshoot_percent == pytest.approx(expected, rel=1e-6)
    assert overshoot_percent([0.0, 0.1, -0.2]) == 0.0  # no initial lateral error
    assert overshoot_percent([-0.5, 0.1, 0.05]) == pytest.approx(20.0)


def test_disturbance_estimation_windows():
    t = np.linspace(0.0, 300.0, 30001)
    xt = np.where((t % 100.0) < 50.0, 10.0, -10.0)
    # estimate: wrong by 5 inside [edge, edge + 1 s), by 0.2 elsewhere, huge at start-up
    z2 = xt + 0.2
    edges = (0.0, 50.0, 100.0, 150.0, 200.0, 250.0)
    for e in edges:
        z2[(t >= e) & (t < e + 1.0)] = xt[(t >= e) & (t < e + 1.0)] + 5.0
    z2[t < 1.5] = 100.0
    t_, st, rf = _line_run(n=t.size, duration=300.0)
    m = tracking_metrics(t, st, rf, z2=z2, xt=xt, edges=edges)
    assert m.disturbance_estimate_error_max == pytest.approx(0.2)
    assert m.disturbance_estimate_error_rms == pytest.approx(0.2)
    wide = tracking_metrics(t, st, rf, z2=z2, xt=xt, edges=edges, edge_window=0.5)
    assert wide.disturbance_estimate_error_max == pytest.approx(5.0)
    two = tracking_metrics(
        t, st, rf, z2=np.column_stack([z2, 0 * t + 1]), xt=np.column_stack([xt, 0 * t]), edges=edges
    )
    assert two.disturbance_estimate_error_omega_max == pytest.approx(1.0)
    keep = estimation_mask([0.0, 1.0, 2.0, 3.0, 4.0], edges=[3.0], edge_window=1.0)
    assert keep.tolist() == [False, False, True, False, True]


def test_commands_and_velocity_errors():
    t, st, rf = _line_run()
    st[:, 3] = 1.2
    cmd = np.column_stack([1.0 + 0 * t, 0.5 + 0 * t])
    m = tracking_metrics(t, st, rf, commands=cmd)
    assert m.velocity_error_rms == pytest.approx(0.2)
    assert m.command_velocity_error_rms == pytest.approx(0.2)
    assert m.command_angular_velocity_error_rms == pytest.approx(0.5)


def test_to_dict_and_json_with_nonfinite():
    t, st, rf = _line_run(n=11, duration=1.0)  # shorter than the settle time
    st[3, 0] = np.nan
    d = tracking_metrics(t, st, rf).to_dict()
    assert math.isnan(d["steady_position_error_max"])
    assert {
        "position_error_max",
        "position_error_rms",
        "steady_position_error_max",
        "disturbance_estimate_error_max",
        "overshoot_percent",
    } <= set(d)
    assert json.loads(dumps_json(d))["steady_position_error_max"] is None


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(states=np.zeros((5, 5))), r"states must have shape \(11, >= 5\)"),
        (dict(z2=np.zeros(11)), "give both z2 and xt"),
        (dict(settle_time=-1.0), "settle_time"),
        (dict(t=np.linspace(1, 0, 11)), "non-decreasing"),
    ],
)
def test_bad_inputs(kwargs, match):
    t, st, rf = _line_run(n=11, duration=1.0)
    args = dict(t=t, states=st, refs=rf)
    args.update(kwargs)
    with pytest.raises(AnalysisError, match=match):
        tracking_metrics(**args)


# --- models/plots.py (figures are built from the same arrays as the metrics) ---------


def test_plots_headless_and_atomic(tmp_path):
    import matplotlib.pyplot as plt  # only to check that no pyplot figure is created

    from dmeda_ctrl.models.plots import comparison_figure, disturbance_figure, save_figure, tracking_figure

    before = plt.get_fignums()
    t, st, rf = _line_run(n=201, duration=20.0, offset=lambda t: 0.5 * np.exp(-t))
    xt = np.where((t % 10.0) < 5.0, 1.0, -1.0)
    z2 = xt + 0.1
    fig = tracking_figure(
        t,
        st,
        rf,
        commands=st[:, 3:5],
        z2=np.column_stack([z2, z2]),
        xt=np.column_stack([xt, xt]),
        title="run",
    )
    assert len(fig.axes) == 6
    path = save_figure(fig, tmp_path / "sub" / "run.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = save_figure(comparison_figure(t, {"a": st, "b": st}, rf), tmp_path / "cmp.svg")
    assert svg.read_text().lstrip().startswith("<?xml")
    save_figure(disturbance_figure(t, z2, xt, edges=(0.0, 5.0, 10.0, 15.0)), tmp_path / "d.pdf")
    assert (tmp_path / "d.pdf").read_bytes()[:4] == b"%PDF"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp.svg", "d.pdf", "sub"]  # no temp files
    assert plt.get_fignums() == before
    with pytest.raises(AnalysisError, match="unsupported figure format 'xyz'"):
        save_figure(fig, tmp_path / "f.xyz")
    with pytest.raises(AnalysisError, match="give both z2 and xt"):
        tracking_figure(t, st, rf, z2=z2)
    assert not (tmp_path / "f.xyz").exists()


def test_plots_refuse_non_finite_runs():
    """A diverged run is never drawn: every figure refuses NaN/inf samples."""
    from dmeda_ctrl.models.plots import comparison_figure, disturbance_figure, tracking_figure

    t, st, rf = _line_run(n=51, duration=5.0, offset=lambda t: 0.5 * np.exp(-t))
    bad = st.copy()
    bad[30, 1] = np.nan
    with pytest.raises(AnalysisError, match="cannot plot states: it has non-finite samples"):
        tracking_figure(t, bad, rf)
    with pytest.raises(AnalysisError, match=r"cannot plot runs\['b'\]: it has non-finite"):
        comparison_figure(t, {"a": st, "b": bad}, rf)
    z2 = np.zeros(t.size)
    z2[-1] = np.inf
    with pytest.raises(AnalysisError, match="cannot plot z2"):
        disturbance_figure(t, z2, np.zeros(t.size))
    t_bad = t.copy()
    t_bad[0] = np.nan
    with pytest.raises(AnalysisError, match="sample times are not finite"):
        tracking_figure(t_bad, st, rf)
