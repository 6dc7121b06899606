"""Process pools whose workers do not outlive the process that made them.

A :class:`concurrent.futures.ProcessPoolExecutor` worker notices its parent's death only
through the pool's pipes; when the parent is killed outright (SIGKILL, a crash in native
code), every forked worker holds those pipes open for its siblings, so none of them sees
the parent go, and they stay alive, idle, for good.  :func:`process_pool` starts each worker
with a watchdog thread that ends the worker once its parent process is gone.
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

__all__ = ["process_pool", "PARENT_POLL_S"]

#: How often a worker's watchdog checks that its parent is alive [s].
PARENT_POLL_S = 0.5


def _watch_parent(parent: int, poll: float) -> None:
    while os.getppid() == parent:
        time.sleep(poll)
    os._exit(1)  # the parent is gone: no one will read this worker's results


def _start_watchdog(parent: int, poll: float) -> None:
    """Pool initialiser: end this worker when *parent* is no longer its parent process."""
    threading.Thread(
        target=_watch_parent, args=(parent, poll), name="dmeda-parent-watch", daemon=True
    ).start()


def process_pool(workers: int, poll: float = PARENT_POLL_S) -> ProcessPoolExecutor:
    """A process pool of *workers* processes that end themselves when this process dies.

    Parameters
    ----------
    workers : int
        Worker processes.
    poll : float
        Seconds between two checks of the parent (a worker ends within about this long
        after its parent dies).

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor
        The pool; its workers also end when this process dies.
    """
    return ProcessPoolExecutor(max_workers=workers, initializer=_start_watchdog, initargs=(os.getpid(), poll))
