"""The statistics of the bench tables (``dmeda_ctrl/bench/results.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.bench.results import mean_std, wilcoxon_p


def test_statistics_helpers():
    m, s, n = mean_std([1.0, 2.0, None, float("nan"), 3.0])
    assert (m, n) == (2.0, 3) and s == pytest.approx(1.0)
    assert math.isnan(mean_std([None])[0])
    rng = np.random.default_rng(0)
    x = rng.normal(size=20)
    assert wilcoxon_p(x + 1.0, x) < 1e-4  # a clear shift
    assert wilcoxon_p(x, x) == 1.0
    assert wilcoxon_p([1.0], [2.0]) is None
    from scipy.stats import wilcoxon

    y = x + rng.normal(scale=0.5, size=20)
    assert wilcoxon_p(y, x) == pytest.approx(wilcoxon(y, x).pvalue)


def test_targets_note_says_all_met_or_names_the_misses():
    from dmeda_ctrl.bench.results import targets_note

    assert targets_note("sampled-data targets", []) == "sampled-data targets: all met."
    assert targets_note("speed targets", ["a", "b"]) == "speed targets: NOT met for a, b."
