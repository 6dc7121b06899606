"""dmeda_ctrl.fmu.cosim_report: units of the recorded signals, the figure and the summary folder."""

from __future__ import annotations

import json
from types import SimpleNamespace

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError, FMUInputError
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.cosim_report import (
    plot_format,
    result_figure,
    signal_units,
    write_plot,
    write_summary,
)
from dmeda_ctrl.fmu.results import SystemResult


def _result(y_last: float = 0.5) -> SystemResult:
    t = np.linspace(0.0, 1.0, 11)
    outputs = {
        "plant.x": t**2,
        "plant.y": np.r_[np.zeros(10), y_last],
        "plant.v": np.c_[np.cos(t), np.sin(t)],  # an array of two: v[1], v[2]
        "ctrl.tau_r": -t,
        "ctrl.flag": t > 0.5,
    }
    meta = {"steps": 10, "step": 0.1, "order": "jacobi", "coupling": "zoh", "loop": "compiled"}
    meta |= {
        "loop_seconds": 1e-4,
        "blocks": {"plant": {"kind": "fmu-CS", "fmu": "p.fmu"}, "ctrl": {"kind": "native"}},
    }
    return SystemResult(t, outputs, {}, None, meta)


_UNITS = {"plant.x": "m", "plant.y": "m", "plant.v": "m/s", "ctrl.tau_r": "N.m"}


def test_units_come_from_the_model_description_and_feed_native_outputs():
    """The plant FMU declares m, rad, m/s, N.m; a native output takes its FMU target's unit."""
    plant = FMUBlock("plant", cache.plant_fmu(2))
    conns = [
        SimpleNamespace(source="ctrl.tau_r", target="plant.tau_r"),
        SimpleNamespace(source="ctrl.tau_l", target="plant.tau_l"),
        SimpleNamespace(source="ctrl.both", target="plant.tau_l"),
        SimpleNamespace(source="ctrl.both", target="plant.x"),  # N.m and m: no unit
        SimpleNamespace(source="plant.x", target="ctrl.x"),
    ]
    try:
        units = signal_units([plant], conns)
    finally:
        plant.close()
    assert units["plant.x"] == "m" and units["plant.theta"] == "rad" and units["plant.v"] == "m/s"
    assert units["ctrl.tau_r"] == units["ctrl.tau_l"] == units["plant.tau_r"] == "N.m"
    assert "ctrl.both" not in units and "ctrl.x" not in units


def test_one_axis_per_unit_and_unitless_signals_on_their_own():
    fig = result_figure(_result(), _UNITS, "sys.toml")
    axes = fig.get_axes()
    assert [ax.get_ylabel() for ax in axes] == ["[m]", "[m/s]", "[N.m]", "(no unit)"]
    labels = [[line.get_label() for line in ax.get_lines()] for ax in axes]
    assert labels == [["plant.x", "plant.y"], ["plant.v[1]", "plant.v[2]"], ["ctrl.tau_r"], ["ctrl.flag"]]
    x, y = axes[0].get_lines()[0].get_data()
    assert np.array_equal(x, np.linspace(0.0, 1.0, 11)) and np.array_equal(y, x**2)
    assert axes[-1].get_xlabel() == "time [s]"


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml")])
def test_write_plot_writes_png_or_svg_by_the_suffix(tmp_path, suffix, magic):
    path = tmp_path / f"p{suffix}"
    write_plot(path, _result(), _UNITS)
    assert path.read_bytes().startswith(magic) and [p.name for p in tmp_path.iterdir()] == [path.name]


def test_unknown_figure_suffixes_and_non_finite_signals_write_nothing(tmp_path):
    with pytest.raises(FMUInputError, match=r"--plot f\.pdf: unknown figure format '\.pdf'.*\.png, \.svg"):
        plot_format("f.pdf")
    with pytest.raises(FMUInputError, match="unknown figure format"):
        write_plot(tmp_path / "f.jpg", _result(), _UNITS)
    with pytest.raises(DivergenceError, match=r"non-finite value \(nan\) of plant\.y at t = 1 s"):
        write_plot(tmp_path / "f.png", _result(np.nan), _UNITS)
    with pytest.raises(DivergenceError, match="plant.y"):
        write_summary(tmp_path, _result(np.inf), _UNITS, "sys.toml")
    assert list(tmp_path.iterdir()) == []


def test_summary_folder_lists_the_run_and_its_signals(tmp_path):
    files = write_summary(tmp_path, _result(), _UNITS, "sys.toml")
    assert sorted(files) == sorted(p.name for p in tmp_path.iterdir())
    html = (tmp_path / "index.html").read_text()
    assert "<code>sys.toml</code>" in html and "10 communication steps of h = 0.1 s" in html
    assert 'href="result.csv"' in html and "data:image/png;base64," in html and "p.fmu" in html
    row = html[html.index("<code>plant.x</code>") :].split("</tr>")[0]
    assert [c.split(">")[-1] for c in row.split("</td>")[1:5]] == [
        "m",
        "1",
        "0",
        "1",
    ]  # unit, final, min, max
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["system"] == "sys.toml" and summary["units"]["plant.v[2]"] == "m/s"
    assert summary["units"]["ctrl.flag"] == "" and summary["samples"] == 11
    back = np.loadtxt(tmp_path / "result.csv", delimiter=",", skiprows=1)
    assert back[:, 1].tobytes() == (np.linspace(0.0, 1.0, 11) ** 2).tobytes()
