"""``dmeda bench`` in a terminal: progress bars (also for Table 1's inner process pool), as
the bench executor decides (none with ``--json``); help texts that state what the code does."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

from dmeda_ctrl.bench import continuous, runner
from dmeda_ctrl.bench.results import BenchContext
from dmeda_ctrl.bench.runner import Executor, Task, task_seeds
from dmeda_ctrl.cli import build_parser
from dmeda_ctrl.errors import ConfigError


def _in_terminal(args: list[str], timeout: float = 600) -> tuple[int, str]:
    """Run ``python -m dmeda_ctrl ARGS`` with stdout and stderr on a pseudo-terminal."""
    master, slave = pty.openpty()
    # a terminal of 24 x 120 characters (a fresh pty has size 0 x 0, where tqdm draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.Popen(
        [sys.executable, "-m", "dmeda_ctrl", *args],
        stdin=subprocess.DEVNULL,
        stdout=slave,
        stderr=slave,
        env=env,
    )
    os.close(slave)
    chunks: list[bytes] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        # after the child's exit, read on until EIO (all read): a pty hands written bytes to
        # the reading side a moment later, so a silent select does not mean nothing is left
        exited = proc.poll() is not None
        ready, _, _ = select.select([master], [], [], 5.0 if exited else 1.0)
        if not ready:
            if exited:
                break
            continue
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal and everything was read
            break
        if not data:
            break
        chunks.append(data)
    else:
        proc.kill()
    os.close(master)
    return proc.wait(timeout=60), b"".join(chunks).decode("utf-8", "replace")


def _bars(text: str, description: str) -> list[str]:
    """tqdm frames ``description:  40%|████      | 8/20 [...]`` of one bar."""
    return re.findall(rf"{re.escape(description)}:\s+\d+%\|[^|]*\|\s*(\d+)/(\d+)", text)


@pytest.mark.slow
def test_table1_shows_a_progress_bar_in_a_terminal(tmp_path: Path) -> None:
    status, text = _in_terminal(["bench", "table1", "--quick", "--out", str(tmp_path / "out")])
    assert status == 0, text[-2000:]
    frames = _bars(text, "table1")
    # --quick: 2 runs x 5 algorithms x 2 functions, counted by the inner pool's bar
    assert frames and {total for _, total in frames} == {"20"}, text[-2000:]
    assert max(int(done) for done, _ in frames) >= 1, text[-3000:]  # what was read, to tell why


def test_progress_default_follows_the_enclosing_executor() -> None:
    """What an inner pool (Table 1's) shows: the outer executor's choice (``--json``: none)."""
    assert runner.progress_default() is False
    with runner.Executor("serial", progress=True):
        assert runner.progress_default() is True
        with runner.Executor("serial", progress=False):  # a nested pool keeps the outer choice
            assert runner.progress_default() is True
    assert runner.progress_default() is False


def test_table1_same_numbers_serial_and_pool() -> None:
    """The inner runs go through the bench executor: same seeds, same results, any workers."""
    kwargs = dict(runs=2, dim=3, iterations=5, ants=6, algorithms=("de-mmaco", "pso"), functions=("sphere",))
    serial = continuous.table1(workers=1, progress=False, **kwargs)
    pooled = continuous.table1(workers=2, progress=False, **kwargs)
    for a in ("de-mmaco", "pso"):
        assert serial["results"]["sphere"][a]["runs"] == pooled["results"]["sphere"][a]["runs"]
        assert serial["results"]["sphere"][a]["seeds"] == pooled["results"]["sphere"][a]["seeds"]


def _help(option: str) -> str:
    parser = build_parser()
    sub = next(a for a in parser._subparsers._group_actions if a.dest == "command")
    bench = sub.choices["bench"]
    action = next(a for a in bench._actions if option in a.option_strings)
    return " ".join(action.help.split())


def test_runs_help_states_the_repeats_the_code_uses() -> None:
    text = _help("--runs")
    full, fig7, quick = (
        int(n) for n in re.search(r"paper's (\d+), Fig\. 7 at most (\d+); with --quick: (\d+)", text).groups()
    )
    assert BenchContext(out=Path("."), quick=False).repeats() == full
    assert BenchContext(out=Path("."), quick=True).repeats() == quick
    assert continuous._FULL_FIG7["runs"] == fig7
    assert continuous.TABLE1_ALGORITHMS and continuous._FULL["runs"] == full


def test_workers_help_states_the_default() -> None:
    text = _help("--workers")
    default = int(re.search(r"default (\d+)", text).group(1))
    assert build_parser().parse_args(["bench", "table1", "--out", "x"]).workers == default


def test_task_seeds_spawned_and_stable():
    s = task_seeds(0, "table2/noise", 20)
    assert s == task_seeds(0, "table2/noise", 20)
    assert task_seeds(0, "table2/noise", 5) == s[:5]  # prefix-stable: independent of the count
    assert len(set(s)) == 20
    assert s != task_seeds(1, "table2/noise", 20) and s != task_seeds(0, "table2/square", 20)
    with pytest.raises(ConfigError, match="seed must be a non-negative integer"):
        task_seeds(-1, "x", 2)


def _hold(seconds: float) -> float:
    """A task that takes *seconds* (module level: pool workers run it)."""
    time.sleep(seconds)
    return seconds


def test_a_failed_or_interrupted_map_ends_the_pool_at_once():
    """A failing task (here a TypeError at once) ends the pool's other busy workers and
    queued tasks instead of waiting 30 s for them (a Ctrl-C takes the same path); the
    executor's next map gets a new pool."""
    tasks = [Task("math:sqrt", {"x": -1.0})] + [Task(f"{__name__}:_hold", {"seconds": 30.0})] * 5
    start = time.monotonic()
    with Executor("process", 2) as ex:
        with pytest.raises(TypeError, match="keyword"):
            ex.map(tasks)
        assert ex.map([Task(f"{__name__}:_hold", {"seconds": 0.0})]) == [0.0]
    took = time.monotonic() - start
    assert took < 5.0, f"{took:.1f} s to fail, map again and close"
