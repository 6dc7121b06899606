"""Process pools whose workers do not outlive the process that made them, and stop at once.

A :class:`concurrent.futures.ProcessPoolExecutor` worker notices its parent's death only
through the pool's pipes; when the parent is killed outright (SIGKILL, a crash in native
code), every forked worker holds those pipes open for its siblings, so none of them sees
the parent go, and they stay alive, idle, for good.  :func:`process_pool` starts each worker
with a watchdog thread that ends the worker once its parent process is gone.

A plain pool leaving a ``with`` block on an exception — Ctrl-C, SIGTERM, a failed task —
still runs every queued task before it returns.  The pool of :func:`process_pool` then
cancels the queued tasks and ends its workers (:meth:`WatchedProcessPool.stop`), so the
caller's interrupt takes effect within a fraction of a second.  Workers ignore SIGINT (a
Ctrl-C in a terminal reaches the whole process group: the parent decides, and stops them)
and end on SIGTERM without a traceback.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from types import TracebackType

__all__ = ["process_pool", "WatchedProcessPool", "PARENT_POLL_S", "STOP_GRACE_S"]

#: How often a worker's watchdog checks that its parent is alive [s].
PARENT_POLL_S = 0.5

#: How long :meth:`WatchedProcessPool.stop` waits for a worker to end on SIGTERM before it
#: kills it [s].
STOP_GRACE_S = 0.5


def _watch_parent(parent: int, poll: float) -> None:
    while os.getppid() == parent:
        time.sleep(poll)
    os._exit(1)  # the parent is gone: no one will read this worker's results


def _start_watchdog(parent: int, poll: float) -> None:
    """Pool initialiser: end this worker when *parent* is no longer its parent process.

    The worker also ignores SIGINT and takes the default action on SIGTERM (a forked worker
    inherits the parent's Python handlers, which would raise inside the worker's loop).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(
        target=_watch_parent, args=(parent, poll), name="dmeda-parent-watch", daemon=True
    ).start()


class WatchedProcessPool(ProcessPoolExecutor):
    """A process pool that ends its workers when a ``with`` block leaves on an exception."""

    def stop(self, grace: float = STOP_GRACE_S) -> None:
        """Cancel the queued tasks and end the workers now (running tasks are lost).

        When it returns, every task submitted is done: cancelled, or failed with
        :class:`~concurrent.futures.process.BrokenProcessPool` (those a worker had taken).

        Parameters
        ----------
        grace : float
            Seconds a worker has to end on SIGTERM before it is killed (and, after that, the
            pool's manager thread to settle the tasks).
        """
        processes = list((getattr(self, "_processes", None) or {}).values())
        # the manager thread cancels the queued tasks and fails the taken ones, after the
        # shutdown below has dropped the executor's reference to it: kept here to wait for it
        manager = getattr(self, "_executor_manager_thread", None)
        self.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            if proc.is_alive():
                proc.terminate()
        deadline = time.monotonic() + grace
        for proc in processes:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(grace)
        if manager is not None:
            manager.join(grace)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> bool | None:
        if exc_type is not None:
            self.stop()
            return False
        return super().__exit__(exc_type, exc, tb)


def process_pool(workers: int, poll: float = PARENT_POLL_S) -> WatchedProcessPool:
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
    WatchedProcessPool
        Used as a context manager, it stops its workers at once when the block raises.
    """
    return WatchedProcessPool(max_workers=workers, initializer=_start_watchdog, initargs=(os.getpid(), poll))
