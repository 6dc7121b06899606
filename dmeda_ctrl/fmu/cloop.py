"""The communication steps (Jacobi or Gauss–Seidel) of an all-FMI-2-CS system as one compiled loop.

Where every block is an FMI 2 Co-Simulation FMU exchanging Real/Integer values, a step of
:mod:`.runner`'s zero-order-hold loop is a fixed program — connection copies,
``fmi2Set/GetReal`` (``Integer``) on the prepared buffers, the record copies, ``fmi2DoStep``
and the reads after it (Gauss–Seidel: each FMU's input copies and sets just before its step).
:class:`CompiledLoop` hands that program (the FMUs' own C function pointers and the
NumPy/ctypes arrays' addresses) to a small C loop (``c/cloop.c``, compiled with the C compiler
of :func:`~dmeda_ctrl.fmu.build.find_compiler` once and kept in the user cache,
:mod:`.helper_cache`), which runs a chunk of steps without returning to Python: the same calls
in the same order, so the same numbers. A failing call returns to Python, which raises what the
Python loop raises. Without a C compiler (or with ``DMEDA_FMU_COMPILED_LOOP=0``) the runner
keeps its Python loop.

With ``threads > 1`` the FMUs' advances of a step (``doStep`` and the reads after it) run on
worker threads of the C loop that live as long as the run, in *phases*: under Jacobi one phase
of every FMU, under Gauss–Seidel the sequence's waves (:func:`~dmeda_ctrl.fmu.parallel.waves`),
whose input copies and sets run first, on the caller's thread, in sequence order. A phase's
FMUs are dealt in contiguous chunks, the caller's thread running the first. A phase is handed
over through a word per worker that both sides spin on (then sleep on a condition variable:
between chunks and after the run the workers take no CPU), so it costs some microseconds, not
the tens of microseconds of waking a Python thread. A chunk whose worker has not begun it by
the time the caller's own chunk is done (its CPU busy with other work) is run by the caller,
so on a machine without free cores a step costs about what it costs on one thread. Each
block's calls are those of one thread, in the same order: the same numbers. A call that fails
ends its block's step, the other blocks of the phase complete theirs, the later phases do not
run, and the first failure in sequence order is raised (two blocks stopping in one phase end
the run at the step's start, as one thread does).
"""

from __future__ import annotations

import ctypes
import functools
import os
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUError

from .blocks import FMUBlock
from .plan import RunPlan

__all__ = ["CompiledLoop", "compiled_loop"]

_COPY, _XFER, _STEP, _RECORD = 0, 1, 2, 3
_TYPES = ("Float64", "Int32")


class _Op(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_int),
        ("fn", ctypes.c_void_p),
        ("c", ctypes.c_void_p),
        ("a", ctypes.c_void_p),
        ("b", ctypes.c_void_p),
        ("n", ctypes.c_size_t),
    ]


@functools.cache
def _library() -> Any:
    """The compiled loop (loaded once per process), or the reason it is unavailable (a str)."""
    from .build import helper_library

    lib = helper_library("cloop.c", "the loop")
    if isinstance(lib, str):
        return lib
    p_op, p_int, p_long = ctypes.POINTER(_Op), ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_long)
    steps = [ctypes.c_double, ctypes.c_double, ctypes.c_long, ctypes.c_long, ctypes.c_long, p_long, p_int]
    fn = lib.dmeda_cloop_run
    fn.argtypes = [p_op, ctypes.c_int, p_op, ctypes.c_int, p_op, ctypes.c_int, *steps]
    fn.restype = ctypes.c_int
    par = lib.dmeda_cloop_run_parallel
    par.argtypes = [ctypes.c_void_p, p_op, ctypes.c_int, p_op, ctypes.c_int, *steps, p_int]
    par.restype = ctypes.c_int
    lib.dmeda_cloop_pool_new.argtypes = [p_op, p_int, p_int, p_int, ctypes.c_int, ctypes.c_int]
    lib.dmeda_cloop_pool_new.restype = ctypes.c_void_p
    lib.dmeda_cloop_pool_free.argtypes = [ctypes.c_void_p]
    lib.dmeda_cloop_pool_free.restype = None
    return lib


def _addr(fn: Any) -> int:
    return int(ctypes.cast(fn, ctypes.c_void_p).value or 0)


def _ptr(arr: np.ndarray, sl: slice) -> tuple[int, int]:
    start = sl.start or 0
    stop = arr.size if sl.stop is None else sl.stop
    return arr.ctypes.data + start * arr.itemsize, (stop - start) * arr.itemsize


def why_not(plan: RunPlan) -> str | None:
    """Why *plan* cannot run compiled (None: it can).

    Parameters
    ----------
    plan : RunPlan
        A prepared, initialised plan.

    Returns
    -------
    str or None
        The reason in words, None when the compiled loop can run *plan*.
    """
    if os.environ.get("DMEDA_FMU_COMPILED_LOOP", "1") == "0":
        return "DMEDA_FMU_COMPILED_LOOP=0"
    opts = plan.system.options
    if opts.coupling != "zoh":
        return f"coupling {opts.coupling} runs in Python"
    if plan.loops:
        return "an algebraic loop is solved by Newton iteration in Python"
    last = plan.t0 + plan.n * plan.h
    if plan.grid.size != plan.n + 1 or float(plan.grid[-1]) != last:
        return "the communication points are not t0 + k h (a shortened last step)"
    for b in plan.blocks:
        if not isinstance(b, FMUBlock) or b.interface != "CS" or b.adapter.fmi3:
            return f"{b.name} is not an FMI 2 Co-Simulation FMU"
        ins, outs = b.exchange_buffers()
        bad = [buf.type for buf in ins + outs if buf.type not in _TYPES]
        if bad:
            return f"{b.name} exchanges {bad[0]} values"
    for copies in plan.copies.values():
        for c in copies:
            if getattr(c, "table", False) or c.spec[1].step not in (None, 1):  # type: ignore[attr-defined]
                return "a connection is not a plain copy"
    lib = _library()
    return lib if isinstance(lib, str) else None


class CompiledLoop:
    """The prepared program of a plan's communication steps (see the module docstring).

    Parameters
    ----------
    plan : RunPlan
        A prepared, initialised plan :func:`why_not` accepts.
    recs : list
        ``(key, live view, record array)`` of the run.
    seq : list of Block
        The blocks in stepping order (Gauss–Seidel: the sequence; Jacobi: the plan's).
    reads : list of bool
        Per block of *seq*: read the outputs after ``doStep``.
    gauss_seidel : bool
        Copy and set each block's inputs just before its step (the latest values).
    threads : int
        The advances of a step on this many threads (compiled worker threads; each phase's
        blocks dealt in contiguous chunks of nearly equal size, the first to the caller's
        thread), at most the blocks of the widest phase.
    phases : list of list of int, optional
        The phases of a step on threads, indices into *seq* (Gauss–Seidel: the waves of
        :func:`~dmeda_ctrl.fmu.parallel.waves`).  Default: Jacobi one phase of every block,
        Gauss–Seidel a phase a block (no two blocks at once).

    Attributes
    ----------
    threads : int
        Threads stepping the FMUs.
    phases : list of list of int
        The phases of a step.
    fail_block : int
        After a failed step: the index into *seq* of the block whose step failed.
    failed_blocks : int
        After a failed step of several threads: how many blocks failed in its phase.
    """

    def __init__(
        self,
        plan: RunPlan,
        recs: list[Any],
        seq: list[Any],
        reads: list[bool],
        gauss_seidel: bool = False,
        threads: int = 1,
        phases: list[list[int]] | None = None,
    ) -> None:
        self.plan = plan
        self.fmus: list[FMUBlock] = [b for b in plan.blocks if isinstance(b, FMUBlock)]
        by_name = {b.name: b for b in self.fmus}
        if len(self.fmus) != len(plan.blocks):
            raise FMUError("the compiled loop runs FMU blocks only")  # why_not refuses before
        self._fn = _library()
        self._fail: list[tuple[str, Any]] = []  # per op: what to raise on a failed status
        ex, rec = self._exchanges(by_name), self._records(recs)
        n = len(seq)
        default = [[i] for i in range(n)] if gauss_seidel else [list(range(n))]
        self.phases = [list(w) for w in phases] if phases else default
        self._gs, self._seq, self._reads = gauss_seidel, [by_name[b.name] for b in seq], reads
        adv: list[tuple[Any, ...]] = []
        self.threads, self._pool = 1, None
        parallel = threads > 1 and max(len(w) for w in self.phases) > 1
        bounds = self._phased(adv) if parallel else None
        if not parallel:
            self._serial(adv)
        self._keep = [ex, rec, adv]
        self._ex, self._rec, self._adv = (self._ops(x) for x in (ex, rec, adv))
        self._n = (len(ex), len(rec), len(adv))
        self.fail_k, self.fail_block = ctypes.c_long(-1), -1
        self._fail_op, self._failed = ctypes.c_int(-1), ctypes.c_int(0)
        self.failed_blocks = 0
        if bounds is not None:
            self._start_pool(*bounds, threads)

    def _exchanges(self, by_name: dict[str, FMUBlock]) -> list[tuple[Any, ...]]:
        """The exchange ops at a communication point (as :meth:`RunPlan.exchange_calls`)."""
        plan = self.plan
        ex: list[tuple[Any, ...]] = []
        for _ in range(plan.passes):
            for b in plan.ft_blocks:
                self._exchange(ex, by_name[b.name], refresh=True)
        for b, conns in plan.late:
            self._pull(ex, by_name[b.name], [plan.connection_copy(c) for c in conns])
        for b in plan.other:
            if plan.copies[b.name]:
                self._exchange(ex, by_name[b.name], refresh=False)
        return ex

    def _records(self, recs: list[Any]) -> list[tuple[Any, ...]]:
        """The record ops: each live view copied into its row of the record array."""
        rec = []
        for _, view, arr in recs:
            if not (arr.flags.c_contiguous and view.flags.c_contiguous and arr.dtype == view.dtype):
                raise FMUError("record arrays must be contiguous")  # not reached: plan.records
            rec.append((_RECORD, 0, 0, arr.ctypes.data, view.ctypes.data, view.nbytes))
            self._fail.append(("record", None))
        return rec

    def _block(self, adv: list[tuple[Any, ...]], i: int) -> None:
        """The advance ops of the *i*-th block of the sequence: ``doStep``, then its reads."""
        fb = self._seq[i]
        fmu = fb.adapter
        adv.append((_STEP, _addr(fmu._do_step), fmu._c, 0, 0, 0))
        self._fail.append(("step", (i, fb)))
        if self._reads[i]:
            for buf in fb.exchange_buffers()[1]:
                self._xfer(adv, fb, buf, get=True)

    def _pulls(self, adv: list[tuple[Any, ...]], i: int) -> None:
        """Gauss–Seidel: the copies into the *i*-th block's inputs and their set calls."""
        fb = self._seq[i]
        if self._gs and self.plan.copies[fb.name]:
            self._pull(adv, fb)

    def _serial(self, adv: list[tuple[Any, ...]]) -> None:
        """One thread: each block's pulls, step and reads, in sequence order."""
        for i in range(len(self._seq)):
            self._pulls(adv, i)
            self._block(adv, i)

    def _phased(self, adv: list[tuple[Any, ...]]) -> tuple[list[int], list[int], list[list[int]]]:
        """Threads: phase after phase (the waves), its pulls in sequence order, then its blocks.

        Returns each block's first op (and the end), each phase's pull range, and each phase's
        blocks (indices into the op layout, which is phase-major).
        """
        block_start: list[int] = []
        pulls: list[int] = []
        blocks: list[list[int]] = []
        for wave in self.phases:
            pulls.append(len(adv))
            for i in wave:
                self._pulls(adv, i)
            pulls.append(len(adv))
            blocks.append(list(range(len(block_start), len(block_start) + len(wave))))
            for i in wave:
                block_start.append(len(adv))
                self._block(adv, i)
        block_start.append(len(adv))
        return block_start, pulls, blocks

    def _start_pool(
        self, block_start: list[int], pulls: list[int], blocks: list[list[int]], threads: int
    ) -> None:
        """The compiled worker threads: each phase's blocks in *threads* contiguous chunks (at most
        the widest phase's blocks; a chunk of a narrower phase may be empty)."""
        n = min(threads, max(len(b) for b in blocks))
        first: list[int] = []
        for b in blocks:
            sizes = [len(c) for c in np.array_split(np.arange(len(b)), n)]
            first += [b[0] + int(x) for x in np.concatenate([[0], np.cumsum(sizes)])]
        ints = ctypes.c_int
        self._bounds = tuple((ints * len(x))(*x) for x in (block_start, pulls, first))
        pool = self._fn.dmeda_cloop_pool_new(self._adv, *self._bounds, len(blocks), n)
        if not pool:
            raise FMUError(f"cannot start {n - 1} worker thread{'s' * (n != 2)} to step the FMUs")
        self._pool, self.threads = pool, n

    def close(self) -> None:
        """End the worker threads (idempotent; a loop without them has nothing to end)."""
        pool, self._pool = self._pool, None
        if pool:
            self._fn.dmeda_cloop_pool_free(pool)

    def __del__(self) -> None:
        self.close()

    def _exchange(self, ex: list[tuple[Any, ...]], b: FMUBlock, refresh: bool) -> None:
        ins, outs = self._pull(ex, b)
        if refresh:
            for buf in outs:
                self._xfer(ex, b, buf, get=True)

    def _pull(
        self, ex: list[tuple[Any, ...]], b: FMUBlock, copies: list[Any] | None = None
    ) -> tuple[list[Any], list[Any]]:
        """The copies into *b*'s inputs (default: all) and their set calls; returns *b*'s buffers."""
        chosen: list[Any] = self.plan.copies[b.name] if copies is None else copies
        for c in chosen:
            d_arr, d_sl, s_arr, s_sl = c.spec[4], c.spec[1], c.spec[5], c.spec[3]  # type: ignore[attr-defined]
            (d, nd), (s, ns) = _ptr(d_arr, d_sl), _ptr(s_arr, s_sl)
            ex.append((_COPY, 0, 0, d, s, min(nd, ns)))
            self._fail.append(("copy", None))
        ins, outs = b.exchange_buffers()
        for buf in ins:
            self._xfer(ex, b, buf, get=False)
        return ins, outs

    def _xfer(self, ops: list[tuple[Any, ...]], b: FMUBlock, buf: Any, get: bool) -> None:
        if buf.n_vr == 0:
            return
        fn, what = b.adapter._accessor(buf, get)
        ops.append(
            (_XFER, _addr(fn), b.adapter._c, ctypes.addressof(buf.vr), ctypes.addressof(buf.values), buf.n_vr)
        )
        self._fail.append(("xfer", (b, what)))

    @staticmethod
    def _ops(ops: list[tuple[Any, ...]]) -> Any:
        arr = (_Op * max(len(ops), 1))()
        for o, (kind, fn, c, a, b, n) in zip(arr, ops):
            o.kind, o.fn, o.c, o.a, o.b, o.n = kind, fn, c, a, b, n
        return arr

    def run(self, k0: int, k1: int) -> None:
        """Steps ``k0 .. k1-1`` (and the last point's exchange and record when ``k1`` is the end).

        Parameters
        ----------
        k0, k1 : int
            First and one-past-last step.

        Raises
        ------
        FMUStop
            An FMU stopped (terminate/discard): ``fail_k``/``fail_block`` say where.
        FMUError
            A get/set call failed.
        """
        plan = self.plan
        n_ex, n_rec, n_adv = self._n
        where = (ctypes.byref(self.fail_k), ctypes.byref(self._fail_op))
        if self._pool:
            status = self._fn.dmeda_cloop_run_parallel(
                self._pool, self._ex, n_ex, self._rec, n_rec, plan.t0, plan.h, k0, k1, plan.n,
                *where, ctypes.byref(self._failed),
            )  # fmt: skip
            self.failed_blocks = int(self._failed.value)
        else:
            status = self._fn.dmeda_cloop_run(
                self._ex, n_ex, self._rec, n_rec, self._adv, n_adv, plan.t0, plan.h, k0, k1, plan.n, *where
            )
        done = k1 if not status else int(self.fail_k.value)
        for b in self.fmus:
            b.adapter.record_time(plan.t0 + done * plan.h)
        if status:
            self._raise(status, int(self.fail_k.value), int(self._fail_op.value))

    def _raise(self, status: int, k: int, op: int) -> None:
        kind, what = self._fail[op]
        t, h = self.plan.t0 + k * self.plan.h, self.plan.h
        if kind == "step":
            self.fail_block, b = what
            b.adapter._cs2_outcome(status, t, h)
        b, name = what
        b.adapter._check(status, name)


def compiled_loop(
    plan: RunPlan,
    recs: list[Any],
    seq: list[Any],
    reads: list[bool],
    gauss_seidel: bool = False,
    threads: int = 1,
    phases: list[list[int]] | None = None,
) -> tuple[CompiledLoop | None, str]:
    """A :class:`CompiledLoop` for *plan*, or None and the reason the Python loop runs.

    Parameters
    ----------
    plan : RunPlan
        A prepared, initialised plan.
    recs : list
        ``(key, live view, record array)`` of the run.
    seq : list of Block
        The blocks in stepping order.
    reads : list of bool
        Per block of *seq*: read the outputs after ``doStep``.
    gauss_seidel : bool
        Gauss–Seidel: each block's inputs copied and set just before its step.
    threads : int
        Threads stepping the FMUs (see :class:`CompiledLoop`).
    phases : list of list of int, optional
        The phases of a step on threads (see :class:`CompiledLoop`).

    Returns
    -------
    tuple
        ``(loop or None, "compiled" or the reason)``.
    """
    reason = why_not(plan)
    if reason is not None:
        return None, reason
    return CompiledLoop(plan, recs, seq, reads, gauss_seidel, threads, phases), "compiled"
