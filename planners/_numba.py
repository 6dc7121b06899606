"""numba for the planners, or the one-line error naming the ``planners`` extra when it is missing.

Before numba is imported, its on-disk cache is pointed at the toolbox's user cache folder
unless ``NUMBA_CACHE_DIR`` is set (:func:`dmeda_ctrl.cache.configure_numba`); importing
:mod:`dmeda_ctrl` alone does not, so it touches no file.
"""

from __future__ import annotations

from dmeda_ctrl.cache import configure_numba
from dmeda_ctrl.extras import missing_extra

configure_numba()

try:
    from numba import njit
except ModuleNotFoundError as exc:  # pip install 'dmeda-ctrl[planners]'
    raise missing_extra(exc, "planners", "dmeda_ctrl.planners") from None

__all__ = ["njit"]
