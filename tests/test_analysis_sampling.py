"""Sample-period sweep: rows against single analyses, the recommendation rule checked by hand,
the largest stable ω_o T, the figure, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.analysis.model_loop import analyse_model_loop
from dmeda_ctrl.analysis.sampled_loop import analyse_sampled_loop
from dmeda_ctrl.analysis.sampling import (
    RECOMMENDATION_RULE,
    default_periods,
    sampling_figure,
    sampling_sweep,
)
from dmeda_ctrl.errors import AnalysisError, LimitError
from dmeda_ctrl.models.entry import resolve_model

PERIODS = (0.002, 0.05, 0.2, 0.375)  # w_o T = 0.016, 0.4, 1.6, 3 (w_o = 8)


@pytest.fixture(scope="module")
def cartpole():
    return resolve_model("cartpole")


@pytest.fixture(scope="module")
def sweep(cartpole):
    return sampling_sweep(cartpole, PERIODS, ("zoh", "euler"))


def test_rows_are_the_single_analyses(sweep, cartpole):
    """Each row = analyse_sampled_loop at that period and method; loss against analyse_model_loop."""
    (cont,) = analyse_model_loop(cartpole).channels
    assert sweep.continuous_phase_margin_deg == cont.phase_margin_deg
    r = sweep.method_rows("euler")[1]
    (c,) = analyse_sampled_loop(cartpole, 0.05, "euler").channels
    assert r.phase_margin_deg == c.phase_margin_deg and r.period == 0.05
    assert r.phase_loss_deg == cont.phase_margin_deg - c.phase_margin_deg
    assert r.omega_o_T == pytest.approx(0.4)


def test_recommendation_follows_the_stated_rule(sweep):
    """The recommended period is the last of the leading rows meeting every clause of the rule."""
    for m in ("zoh", "euler"):
        rows = sweep.method_rows(m)
        expect = None
        for r in rows:
            ok = r.stable and r.observer_margin and r.phase_loss_deg <= 5.0
            if not ok:
                break
            expect = r.period
        assert sweep.recommended_period(m) == expect
    # euler at w_o T = 3 is beyond its limit (|1 - 3| > 1): observer and loop unstable
    last = sweep.method_rows("euler")[-1]
    assert not last.observer_stable and not last.stable
    # the zoh observer is stable at any period; its loop is not at w_o T = 3
    assert sweep.method_rows("zoh")[-1].observer_stable
    d = sweep.to_dict()
    assert d["rule"] == RECOMMENDATION_RULE.format(loss=5.0)
    rec = sweep.recommendation
    assert d["recommended"]["method"] == rec[0] and d["recommended"]["rate_hz"] == pytest.approx(1 / rec[1])
    assert d["methods"]["euler"]["largest_stable_omega_o_T"] == sweep.largest_stable_omega_o_T("euler")


def test_largest_stable_omega_o_T(sweep):
    """Largest w_o T of the leading stable rows (cart-pole: stable to 1.6 with zoh and Euler at
    these periods, unstable at 3)."""
    for m in ("zoh", "euler"):
        rows = sweep.method_rows(m)
        k = next((i for i, r in enumerate(rows) if not r.stable), len(rows))
        assert sweep.largest_stable_omega_o_T(m) == (rows[k - 1].omega_o_T if k else None)


def test_a_tight_rule_recommends_nothing(cartpole):
    """An allowed loss below the smallest period's loss: no recommendation (None, JSON null)."""
    s = sampling_sweep(cartpole, (0.01, 0.02), ("zoh",), max_phase_loss_deg=1e-3)
    assert s.recommended_period("zoh") is None and s.recommendation is None
    assert s.to_dict()["recommended"] is None


def test_default_periods(cartpole):
    T = default_periods(cartpole, 5)
    np.testing.assert_allclose(T * 8.0, np.logspace(-2, math.log10(3.0), 5), rtol=1e-12)


def test_figure_has_a_curve_per_method(sweep):
    """One phase-margin line per method, the continuous margin and the recommended period."""
    from dmeda_ctrl.analysis.frequency import figure_png

    fig = sampling_figure(sweep)
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert {"zoh", "euler", "continuous"} <= set(labels)
    assert any(str(label).startswith("recommended T = ") for label in labels)
    assert figure_png(fig)[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input(cartpole):
    with pytest.raises(AnalysisError, match="finite and > 0"):
        sampling_sweep(cartpole, (0.01, -1.0))
    with pytest.raises(AnalysisError, match="finite and > 0"):
        sampling_sweep(cartpole, ())
    with pytest.raises(AnalysisError, match="no discretisation method"):
        sampling_sweep(cartpole, (0.01,), ())
    with pytest.raises(AnalysisError, match="allowed phase loss"):
        sampling_sweep(cartpole, (0.01,), max_phase_loss_deg=0.0)
    with pytest.raises(LimitError, match="periods x"):
        sampling_sweep(cartpole, np.full(10**6, 0.01))
