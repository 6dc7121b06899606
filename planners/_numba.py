"""numba for the planners, or the one-line error naming the ``planners`` extra when it is missing."""

from __future__ import annotations

from dmeda_ctrl.extras import missing_extra

try:
    from numba import njit
except ModuleNotFoundError as exc:  # pip install 'dmeda-ctrl[planners]'
    raise missing_extra(exc, "planners", "dmeda_ctrl.planners") from None

__all__ = ["njit"]
