"""analysis/report_observer.py: the report's ESO gain study — each gain set's row against the
closed forms of its error dynamics, the recommendation carried over, nothing simulated when
the simulations are off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.analysis.observer import recommend_bandwidth
from dmeda_ctrl.analysis.report_html import ReportData
from dmeda_ctrl.analysis.report_observer import observer_section
from dmeda_ctrl.config import ESOGains, default_config


@pytest.fixture(scope="module")
def section():
    config = default_config()
    data, rec = ReportData(), recommend_bandwidth()
    observer_section(data, config, config.eso, ESOGains.paper(), quick=True, simulate_square=False, rec=rec)
    return data, rec


def test_the_paper_row_is_the_closed_form_of_its_error_dynamics(section):
    """s² + 160 s + 110: slowest pole (−160 + √(160² − 440))/2, its time constant; the
    recommended row is the double pole at −ω_o (time constant 1/ω_o)."""
    data, rec = section
    rows = data.summary["observer"]
    paper = next(v for k, v in rows.items() if k.startswith("paper"))
    slow = (-160.0 + math.sqrt(160.0**2 - 4 * 110.0)) / 2
    assert paper["slowest_time_constant_s"] == pytest.approx(-1.0 / slow, rel=1e-9)
    assert paper["square_wave_error_max_simulated"] is None  # simulations off
    recommended = next(v for k, v in rows.items() if "RECOMMENDED_ESO_BANDWIDTH" in k)
    assert recommended["slowest_time_constant_s"] == pytest.approx(1.0 / rec.bandwidth, rel=1e-9)
    assert recommended["square_wave_error_max_linear"] < 1e-12 < paper["square_wave_error_max_linear"]


def test_the_recommendation_figures_and_no_simulation_rows(section):
    data, rec = section
    summary = data.summary["recommendation"]
    assert summary["bandwidth_rad_s"] == rec.bandwidth == 40.0
    assert (summary["beta1"], summary["beta2"]) == (2 * rec.bandwidth, rec.bandwidth**2)
    assert set(data.figures) == {"observer_sweep", "eso_poles"}
    assert data.context["osc_rows"] == [] and data.context["noise_rows"] == []
    assert np.all(np.isfinite([r for r in summary["criteria"].values() if isinstance(r, float)]))
