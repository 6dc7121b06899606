"""Old home of the per-chunk sums of the streaming tracking metrics, kept for one release.

They are now the private fast path :mod:`dmeda_ctrl.models._chunk_sums` of
:class:`~.metrics.MetricsAccumulator`; importing them from here still works but warns
(:class:`DeprecationWarning`).
"""

from __future__ import annotations

from dmeda_ctrl._lazy import moved_names

__all__: list[str] = []

__getattr__ = moved_names(
    __name__,
    {
        "SUMS": "dmeda_ctrl.models._chunk_sums",
        "numpy_sums": "dmeda_ctrl.models._chunk_sums",
        "native_sums": "dmeda_ctrl.models._chunk_sums",
        "sums_kernel": "dmeda_ctrl.models._chunk_sums",
    },
)
