"""Parallel stepping: the advances of one communication step on several Python threads.

An all-FMI-2-CS system steps on the compiled loop's own threads instead (:mod:`.cloop`, in
the phases :func:`waves` gives); this pool serves systems with other blocks.

Under Jacobi every block advances from the values exchanged at t_k, so all advances of a
step are independent. Under Gauss–Seidel a block advances after pulling the latest outputs
of those before it in the sequence; the blocks are grouped into *waves* so that the waves,
run one after the other, do what the sequence does: a block goes into a later wave than every
earlier block it reads, and into no earlier wave than every earlier block that reads it (which
must pull the value before it changes). Within a wave the pulls run first, in sequence order,
then the advances run concurrently. Each block's own calls are exactly those of the
sequential loop, in the same order, so the numbers are bitwise the same.

The threads pay where ``doStep`` dominates a step: a Co-Simulation FMU's ``doStep`` is a
foreign call, during which :mod:`ctypes` releases the interpreter lock. Only Co-Simulation
FMUs go to the threads: ME FMUs (integrated by the master in Python, CVODE calling back
into Python) and native CasADi blocks would hold the lock and gain nothing, so they advance
on the calling thread, before its own share of the wave. The CS FMUs of a wave are dealt to
the threads in contiguous chunks of (nearly) equal size; no more threads run than CS FMUs
in the largest wave. FMU instances are assumed not to share state (as FMI expects of
separate instances).
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from .adapter import FMUStop

__all__ = ["ParallelStepper", "waves", "thread_control", "several_stopped"]

Advance = Callable[[int, float, float], None]
Pull = Callable[[int, float], None]


def waves(names: Sequence[str], sources: dict[str, set[str]], gauss_seidel: bool) -> list[list[int]]:
    """Indices of *names* (the stepping sequence) grouped into waves that may run concurrently.

    Parameters
    ----------
    names : sequence of str
        The blocks in stepping order.
    sources : dict
        Block -> the blocks whose outputs it reads (through connections).
    gauss_seidel : bool
        Gauss–Seidel (waves by the rule of the module docstring); Jacobi: one wave.

    Returns
    -------
    list of list of int
        The waves, each in sequence order.
    """
    if not gauss_seidel:
        return [list(range(len(names)))] if names else []
    level: list[int] = []
    for i, n in enumerate(names):
        after = [level[j] + 1 for j in range(i) if names[j] in sources.get(n, set())]
        not_before = [level[j] for j in range(i) if n in sources.get(names[j], set())]
        level.append(max([0, *after, *not_before]))
    out: list[list[int]] = [[] for _ in range(max(level, default=-1) + 1)]
    for i, lv in enumerate(level):
        out[lv].append(i)
    return out


def _chunks(items: list[int], n: int) -> list[list[int]]:
    """*items* cut into at most *n* contiguous, nearly equal chunks."""
    n = max(1, min(n, len(items)))
    size, extra = divmod(len(items), n)
    out, start = [], 0
    for c in range(n):
        stop = start + size + (1 if c < extra else 0)
        out.append(items[start:stop])
        start = stop
    return [c for c in out if c]


class ParallelStepper:
    """The advance phase of a communication step on a pool of threads.

    Parameters
    ----------
    names : sequence of str
        The blocks in stepping order.
    pre : list of callable
        Per block: ``pull(k, t)`` before its advance (Gauss–Seidel), else a no-op.
    advance : list of callable
        Per block: ``advance(k, t, h)``.
    sources : dict
        Block -> the blocks it reads.
    gauss_seidel : bool
        The stepping order.
    threads : int
        Threads asked for (at most the CS FMUs of the largest wave are used).
    threaded : list of bool, optional
        Per block: may advance on a pool thread (a Co-Simulation FMU); default all.
    """

    def __init__(
        self,
        names: Sequence[str],
        pre: list[Pull],
        advance: list[Advance],
        sources: dict[str, set[str]],
        gauss_seidel: bool,
        threads: int,
        threaded: Sequence[bool] | None = None,
    ) -> None:
        self.pre, self.advance = pre, advance
        self.waves = waves(names, sources, gauss_seidel)
        ok = [True] * len(names) if threaded is None else list(threaded)
        pooled = [[i for i in w if ok[i]] for w in self.waves]
        widest = max((len(w) for w in pooled), default=1)
        #: threads in use: the asked number, at most the widest wave (the caller's thread is one)
        self.threads = max(1, min(int(threads), widest))
        self._serial = [[i for i in w if not ok[i]] for w in self.waves]
        self._chunks = [_chunks(w, self.threads) for w in pooled]
        self._pool = ThreadPoolExecutor(self.threads - 1, "dmeda-step") if self.threads > 1 else None
        self._rest: list[int] = []  # waves not run after a failure, for finish()

    def close(self) -> None:
        """Stop the pool's threads (idempotent)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def _run_chunk(self, chunk: list[int], k: int, t: float, h: float) -> list[tuple[int, Exception]]:
        failed: list[tuple[int, Exception]] = []
        for i in chunk:
            try:
                self.advance[i](k, t, h)
            except Exception as exc:  # noqa: BLE001 - collected, re-raised by step() in sequence order
                failed.append((i, exc))
        return failed

    def _wave(self, w: int, k: int, t: float, h: float) -> list[tuple[int, Exception]]:
        try:
            for i in self.waves[w]:
                self.pre[i](k, t)
        except FMUStop:
            self._rest = [-1]  # a block stopped before its step: the step is not completed
            raise
        chunks = self._chunks[w]
        pool = self._pool
        if pool is None or len(chunks) <= 1:
            return self._run_chunk(self.waves[w], k, t, h)
        futures = [pool.submit(self._run_chunk, c, k, t, h) for c in chunks[1:]]
        failed = self._run_chunk(self._serial[w] + chunks[0], k, t, h)
        for f in futures:
            failed += f.result()  # every thread has finished before anything is raised
        return failed

    def step(self, k: int, t: float, h: float) -> None:
        """Advance every block from *t* by *h*, wave after wave.

        Parameters
        ----------
        k : int
            Communication step.
        t, h : float
            Its start and length [s].

        Raises
        ------
        FMUStop
            The first block (in sequence order) that stopped; :meth:`finish` completes the
            step when that stop is exactly at its end.
        Exception
            Whatever the first failing block raised.
        """
        for w in range(len(self.waves)):
            failed = self._wave(w, k, t, h)
            if failed:
                failed.sort(key=lambda f: f[0])
                exc = failed[0][1]
                self._rest = list(range(w + 1, len(self.waves))) if len(failed) == 1 else [-1]
                raise exc

    def finish(self, k: int, t: float, h: float) -> None:
        """After a single :class:`FMUStop` in :meth:`step`: run the waves it left out.

        Parameters
        ----------
        k : int
            Communication step.
        t, h : float
            Its start and length [s].

        Raises
        ------
        FMUStop
            Another block stopped too (also when several stopped in the failing wave).
        """
        rest, self._rest = self._rest, []
        if rest == [-1]:
            raise several_stopped(t)
        for w in rest:
            failed = self._wave(w, k, t, h)
            if failed:
                exc = min(failed, key=lambda f: f[0])[1]
                raise exc


def several_stopped(t: float) -> FMUStop:
    """The stop of a step in which more than one block stopped: it ends where it began.

    Parameters
    ----------
    t : float
        The step's start [s].

    Returns
    -------
    FMUStop
        A ``"terminate"`` stop at *t* naming no instance, to be raised (the step is not
        completed, so the run ends at *t*).
    """
    return FMUStop("several blocks stopped in one step", "terminate", t, "")


def sources_of(connections: Sequence[Any]) -> dict[str, set[str]]:
    """Block -> the blocks whose outputs it reads.

    Parameters
    ----------
    connections : sequence of Connection
        The system's connections.

    Returns
    -------
    dict
    """
    out: dict[str, set[str]] = {}
    for c in connections:
        out.setdefault(c.target.split(".", 1)[0], set()).add(c.source.split(".", 1)[0])
    return out


def thread_control(data: bytes) -> tuple[float, float]:
    """Wall time of hashing *data* twice on one thread, and once on each of two threads.

    ``hashlib`` releases the GIL, so the ratio is the machine's share of a second core at
    that moment (about 2 when one is free, about 1 when other work holds it): the control
    of the benchmarks of :mod:`.threadbench` and :mod:`.peers`.

    Parameters
    ----------
    data : bytes
        What is hashed.

    Returns
    -------
    tuple of float
        Wall seconds on one thread, on two threads.
    """

    def work() -> None:
        hashlib.sha256(data).digest()

    began = time.perf_counter()
    work()
    work()
    one = time.perf_counter() - began
    began = time.perf_counter()
    other = threading.Thread(target=work)
    other.start()
    work()
    other.join()
    return one, time.perf_counter() - began
