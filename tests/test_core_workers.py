"""Process-pool workers end when the process that made them is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")

_PARENT = textwrap.dedent(
    """
    import os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from dmeda_ctrl.workers import process_pool

    def hold(folder):
        open(os.path.join(folder, str(os.getpid())), "w").close()
        time.sleep(120)

    if __name__ == "__main__":
        folder, kind = sys.argv[1], sys.argv[2]
        pool = process_pool(2, poll=0.1) if kind == "watched" else ProcessPoolExecutor(2)
        for _ in range(2):
            pool.submit(hold, folder)
        time.sleep(120)
    """
)


def _alive(pid: int) -> bool:
    """Running or sleeping (a zombie, or no process, is not alive)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def _workers_after_parent_killed(tmp_path: Path, kind: str, wait: float) -> list[int]:
    script = tmp_path / "parent.py"
    script.write_text(_PARENT)
    folder = tmp_path / kind
    folder.mkdir()
    parent = subprocess.Popen([sys.executable, str(script), str(folder), kind])
    try:
        deadline = time.monotonic() + 60
        while len(list(folder.iterdir())) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        pids = [int(p.name) for p in folder.iterdir()]
        assert len(pids) == 2, "the workers did not start"
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + wait
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def test_watched_workers_end_when_their_parent_is_killed(tmp_path):
    assert _workers_after_parent_killed(tmp_path, "watched", 10.0) == []


def test_plain_pool_workers_outlive_a_killed_parent(tmp_path):
    """The control: without the watchdog the workers stay (so the test above can fail)."""
    left = _workers_after_parent_killed(tmp_path, "plain", 2.0)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert len(left) == 2


def _hold(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_a_pool_left_on_an_exception_ends_its_workers_at_once():
    """A plain pool runs every queued task before the block's exception propagates; the
    watched pool cancels them and ends its busy workers (8 tasks of 30 s; about 0.3 s)."""
    from dmeda_ctrl.workers import process_pool

    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt), process_pool(2) as pool:
        pids = {pool.submit(os.getpid).result() for _ in range(8)}
        futures = [pool.submit(_hold, 30.0) for _ in range(8)]
        time.sleep(0.3)
        raise KeyboardInterrupt
    took = time.monotonic() - start
    assert took < 5.0, f"{took:.2f} s to leave the block"  # a plain pool: 30 s and more
    assert all(f.cancelled() or f.done() for f in futures)
    assert [p for p in pids if _alive(p)] == [], "a worker outlived its pool"


def test_every_task_is_settled_when_the_block_is_left():
    """When the block has been left, every task is cancelled or failed: the pool's manager
    thread settles them, and stop() waits for it.  Without the wait, 5 of 30 such blocks left
    tasks still running (pending) in a direct count; ten blocks here, each must be settled."""
    from concurrent.futures.process import BrokenProcessPool

    from dmeda_ctrl.workers import process_pool

    for _ in range(10):
        with pytest.raises(KeyboardInterrupt), process_pool(2) as pool:
            for _ in range(4):
                pool.submit(os.getpid).result()
            futures = [pool.submit(_hold, 30.0) for _ in range(8)]
            time.sleep(0.05)
            raise KeyboardInterrupt
        assert all(f.done() for f in futures)  # a cancelled future is done too
        taken = [f for f in futures if not f.cancelled()]
        assert taken and all(isinstance(f.exception(), BrokenProcessPool) for f in taken)


def test_pool_workers_ignore_sigint():
    """Ctrl-C reaches the whole process group: a worker ignores it (the parent stops the pool)."""
    from dmeda_ctrl.workers import process_pool

    with process_pool(1) as pool:
        pid = pool.submit(os.getpid).result()
        os.kill(pid, signal.SIGINT)
        assert pool.submit(_hold, 0.0).result() == pid
