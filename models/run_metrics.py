"""Old home of the streaming tracking metrics, kept for one release.

:class:`~.metrics.MetricsAccumulator` is now in :mod:`dmeda_ctrl.models.metrics`, beside
:func:`~.metrics.tracking_metrics` whose numbers it computes chunk by chunk; importing it
from here still works but warns (:class:`DeprecationWarning`).
"""

from __future__ import annotations

from dmeda_ctrl._lazy import moved_names

__all__: list[str] = []

__getattr__ = moved_names(__name__, {"MetricsAccumulator": "dmeda_ctrl.models.metrics"})
