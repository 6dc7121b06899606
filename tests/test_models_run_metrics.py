"""models/run_metrics.py: the old home of MetricsAccumulator still imports it, with a warning."""

from __future__ import annotations

import pytest

from dmeda_ctrl.models import metrics


def test_the_moved_accumulator_is_the_same_class_and_warns():
    from dmeda_ctrl.models import run_metrics

    with pytest.warns(DeprecationWarning, match="MetricsAccumulator.*dmeda_ctrl.models.metrics"):
        moved = run_metrics.MetricsAccumulator
    assert moved is metrics.MetricsAccumulator
    with pytest.raises(AttributeError, match="no attribute 'tracking_metrics'"):
        run_metrics.tracking_metrics  # noqa: B018 - only the moved name is redirected
