"""The co-simulation master's run loop (used by :meth:`dmeda_ctrl.fmu.system.System.run`).

The loop is prepared once (:class:`~dmeda_ctrl.fmu.plan.RunPlan`: value buffers, connection
copies, the evaluation order of the direct-feedthrough blocks, record arrays for every
output), so a communication step is a fixed list of argument-free foreign calls and array
copies. See :mod:`.system` for the master algorithm.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from dmeda_ctrl._lazy import moved_names
from dmeda_ctrl.errors import FMUInputError

from .adapter import FMUStop
from .block_base import Block
from .blocks import FMUBlock
from .cloop import CompiledLoop, compiled_loop
from .csvstream import CSVStream
from .events import MEIntegrator
from .native import NativeBlock, SignalBlock
from .parallel import ParallelStepper, several_stopped, sources_of
from .plan import RunPlan, SystemParts, pull_send
from .results import FiniteCheck, SystemResult, wall_check, write_columns
from .stage import StagePart
from .values import flat_columns

__all__ = ["run_system", "build_result"]

#: Steps between the run-time checks (finite values, wall time).
_CHECK_EVERY = 256


def run_system(
    system: SystemParts,
    t0: float,
    h: float,
    n_steps: int,
    h_last: float | None = None,
    csv: str | os.PathLike[str] | None = None,
) -> SystemResult:
    """Prepare, initialise and run *system* (see :meth:`System.run`).

    Parameters
    ----------
    system : System
        A checked system (its blocks, connections and options).
    t0, h : float
        Start time and communication step [s].
    n_steps : int
        Communication steps.
    h_last : float, optional
        Length of the last step (default *h*): shorter to end at the stop time.
    csv : path, optional
        A ``.csv`` file written while stepping (:class:`~dmeda_ctrl.fmu.csvstream.CSVStream`,
        fed after each checked chunk of steps), renamed into place when the run ends complete
        or terminated by an FMU (committed as the loop ends: the writer thread writes the last
        rows and renames the file while the result is built), removed when it diverges, raises
        in the loop or ends by a discarded step.

    Returns
    -------
    SystemResult
        The communication times, outputs and native states, and how the run ended.
    """
    wall = time.perf_counter()
    plan = RunPlan(system, t0, h, n_steps, h_last)
    plan.prepare()
    stopped: dict[str, Any] | None = None
    recs: list[tuple[str, np.ndarray, np.ndarray]] = []
    k_done, open_s = -1, 0.0
    cpu = time.process_time()
    stream: CSVStream | None = None
    try:
        try:
            _initialise(plan)
            for b in plan.blocks:
                if isinstance(b, FMUBlock) and b.integrator is not None:
                    b.integrator.set_wall_limit(wall, system.options.timeout)
            recs = plan.records()
            opened = time.perf_counter()
            stream = _open_stream(csv, plan, recs) if csv is not None else None
            open_s = time.perf_counter() - opened
            on_rows = stream.rows_ready if stream is not None else _no_rows
            cpu = time.process_time()
            if system.options.coupling == "stage":
                k_done, stopped, loop_s = _loop_stage(plan, recs, wall, on_rows)
            else:
                k_done, stopped, loop_s = _loop_zoh(plan, recs, wall, on_rows)
        except FMUStop as stop:
            if k_done < 0 and not recs:
                raise
            stopped = {"kind": stop.kind, "instance": stop.instance, "t": stop.t, "message": str(stop)}
            loop_s = time.perf_counter() - wall
        committing = time.perf_counter()
        if stream is not None and not _discarded(stopped):
            stream.commit(k_done + 1)  # the writer ends the file while the result is built
        commit_s = time.perf_counter() - committing
        result = build_result(plan, recs, k_done, stopped, loop_s, time.perf_counter() - wall)
        result.meta["result_seconds"] = time.perf_counter() - committing - commit_s
        result.meta["loop_cpu_seconds"] = time.process_time() - cpu
        if csv is not None:
            closing = time.perf_counter()
            facts = _finish_csv(csv, stream, result)
            stream = None
            if facts["streamed"] and facts["written"]:  # the runner's share included: the columns, the facts
                facts.update(open_seconds=open_s, close_seconds=commit_s + time.perf_counter() - closing)
            result.meta["csv"] = facts
            result.meta["wall_seconds"] = time.perf_counter() - wall
    finally:
        if stream is not None:
            stream.abort()  # diverged or raised: nothing is left of the table
    return result


def _no_rows(rows: int) -> None:
    return None


def _open_stream(csv: str | os.PathLike[str], plan: RunPlan, recs: list[Any]) -> CSVStream | None:
    """A :class:`CSVStream` over views of the record arrays (None if a column is not one)."""
    by_key = {key: arr for key, _, arr in recs}
    outputs, _ = _named(plan, by_key, plan.n + 1, copy=False)
    columns = {"time": plan.grid, **flat_columns(outputs.items())}
    sources = [plan.grid, *by_key.values()]
    sources += [b.table for b in plan.blocks if isinstance(b, SignalBlock)]
    # a column whose memory is a source's (a view of it, or the source) shows the rows filled
    # later; a copy is freshly allocated, a memory of its own.  A view's base is the object that
    # owns the memory (numpy makes a view of a view a view of the owner)
    owners = {id(src if src.base is None else src.base) for src in sources}
    if not all(id(c if c.base is None else c.base) in owners for c in columns.values()):
        return None
    return CSVStream(csv, columns)


def _discarded(stopped: dict[str, Any] | None) -> bool:
    """Whether a run that ended so writes no result file (an FMU discarded its last step)."""
    return stopped is not None and stopped["kind"] == "discard"


def _finish_csv(
    csv: str | os.PathLike[str], stream: CSVStream | None, result: SystemResult
) -> dict[str, Any]:
    """Close the stream (or write after the run); a discarded run writes nothing. Its facts."""
    if _discarded(result.stopped):
        if stream is not None:
            stream.abort()
        return {"path": os.fspath(csv), "written": False, "streamed": stream is not None}
    if stream is None:
        write_columns(csv, result.columns())
        return {"path": os.fspath(csv), "written": True, "streamed": False}
    stream.close(result.time.size)
    return {"path": os.fspath(csv), "written": True, "streamed": True, **stream.stats}


def _initialise(plan: RunPlan) -> None:
    """Exchange in Initialization Mode (two passes settle feedthrough chains), then leave it."""
    calls = plan.exchange_calls()
    for _ in range(2):
        for c in calls:
            c(0, plan.t0)
    for b in plan.blocks:
        b.finish_initialization()


def _loop_zoh(
    plan: RunPlan, recs: list[Any], wall: float, on_rows: Callable[[int], None]
) -> tuple[int, dict[str, Any] | None, float]:
    exchange = plan.exchange_calls()
    gs = plan.system.options.order == "gauss-seidel"
    seq = [b for b in (_sequence(plan) if gs else plan.blocks) if not isinstance(b, SignalBlock)]
    ft = {b.name for b in plan.ft_blocks}
    advance = [_advance(b, read=gs or b.name not in ft) for b in seq]
    pre = [_pre_advance(plan, b, gs) for b in seq]
    rec_pairs = [(view, arr) for _, view, arr in recs]
    stepper = _stepper(plan, seq, pre, advance, gs)
    loop = None
    try:  # the pools are shut down whatever raises from here on
        phases = stepper.waves if stepper is not None else None
        reads = [gs or b.name not in ft for b in seq]
        loop, why = compiled_loop(plan, recs, seq, reads, gs, plan.threads, phases)
        plan.loop_kind = "compiled" if loop is not None else f"python ({why})"
        python = (exchange, rec_pairs, pre, advance)
        if loop is not None:
            if stepper is not None:  # the compiled loop has threads of its own
                stepper.close()
                stepper = None
            return _loop_compiled(plan, loop, recs, wall, python, on_rows)
        return _loop_python(plan, recs, wall, python, on_rows, stepper, gs)
    finally:
        if stepper is not None:
            stepper.close()
        if loop is not None:
            loop.close()


def _loop_python(
    plan: RunPlan,
    recs: list[Any],
    wall: float,
    python: tuple[Any, ...],
    on_rows: Callable[[int], None],
    stepper: ParallelStepper | None,
    gs: bool,
) -> tuple[int, dict[str, Any] | None, float]:
    """The loop in Python (the pool of *stepper*, if any, is the caller's to close)."""
    exchange, rec_pairs, pre, advance = python
    t0, h, n = plan.t0, plan.h, plan.n
    short_k, hk = plan.short_k, h
    timeout = plan.system.options.timeout
    check = FiniteCheck(plan.grid, {key: arr for key, _, arr in recs if arr.dtype.kind == "f"})
    started = time.perf_counter()
    last, k, i = -1, 0, 0
    try:
        for k in range(n):
            t = t0 + k * h
            if k == short_k:
                hk = _shorten(plan)
            for f in exchange:
                f(k, t)
            for view, arr in rec_pairs:
                arr[k] = view
            last = k
            if stepper is not None:
                stepper.step(k, t, hk)
            elif gs:
                for i, (p, a) in enumerate(zip(pre, advance)):  # noqa: B007 - i read on FMUStop
                    p(k, t)
                    a(k, t, hk)
            else:
                for i, a in enumerate(advance):  # noqa: B007 - i read on FMUStop
                    a(k, t, hk)
            if not (k + 1) % _CHECK_EVERY:
                check(k)
                wall_check(wall, timeout, t + h)
                on_rows(k + 1)  # rows 0..k are checked and final
        t = t0 + n * h if short_k < 0 else float(plan.grid[n])
        for f in exchange:
            f(n, t)
        for view, arr in rec_pairs:
            arr[n] = view
    except FMUStop as stop:
        if last == k and k < n:
            rest = stepper.finish if stepper is not None else _rest(pre, advance, i)
            last = _finish_step(plan, exchange, rec_pairs, rest, k, stop)
        check(last)
        return last, _stop(stop), time.perf_counter() - started
    check(n)
    return n, None, time.perf_counter() - started


def _stepper(
    plan: RunPlan, seq: list[Block], pre: list[Any], advance: list[Any], gs: bool
) -> ParallelStepper | None:
    """The thread pool of ``threads > 1`` (None when no two CS FMUs can step together)."""
    plan.threads = 1
    if plan.system.options.threads == 1:
        return None
    names = [b.name for b in seq]
    cs = [isinstance(b, FMUBlock) and b.interface == "CS" for b in seq]
    sources = sources_of(plan.system.connections)
    stepper = ParallelStepper(names, pre, advance, sources, gs, plan.system.options.threads, threaded=cs)
    if stepper.threads == 1:
        stepper.close()
        return None
    plan.threads = stepper.threads
    return stepper


def _advance_blocks(
    pre: list[Any], advance: list[Any], blocks: Sequence[int]
) -> Callable[[int, float, float], None]:
    """Pull and advance the given blocks of the sequence, one after the other."""

    def rest(k: int, t: float, h: float) -> None:
        for j in blocks:
            pre[j](k, t)
            advance[j](k, t, h)

    return rest


def _rest(pre: list[Any], advance: list[Any], i: int) -> Callable[[int, float, float], None]:
    """Advance the blocks after the *i*-th (the one that stopped) of the sequence."""
    return _advance_blocks(pre, advance, range(i + 1, len(advance)))


def _after_phase(
    pre: list[Any], advance: list[Any], phases: list[list[int]], i: int, failed: int
) -> Callable[[int, float, float], None]:
    """After the *i*-th block of the sequence stopped in a phase of the compiled threads, whose
    other blocks completed their step: the later phases' blocks advance (each in sequence
    order), unless a second block stopped in the phase, which ends the step where it began."""
    if failed > 1:

        def several(k: int, t: float, h: float) -> None:
            raise several_stopped(t)

        return several
    at = next(f for f, phase in enumerate(phases) if i in phase)
    return _advance_blocks(pre, advance, [j for phase in phases[at + 1 :] for j in phase])


def _loop_compiled(
    plan: RunPlan,
    loop: CompiledLoop,
    recs: list[Any],
    wall: float,
    python: tuple[Any, ...],
    on_rows: Callable[[int], None],
) -> tuple[int, dict[str, Any] | None, float]:
    """The loop in C, in chunks of :data:`_CHECK_EVERY` steps (checks, then *on_rows*, between them)."""
    exchange, rec_pairs, pre, advance = python
    check = FiniteCheck(plan.grid, {key: arr for key, _, arr in recs if arr.dtype.kind == "f"})
    timeout = plan.system.options.timeout
    n, started = plan.n, time.perf_counter()
    try:
        for k0 in range(0, n, _CHECK_EVERY):
            k1 = min(k0 + _CHECK_EVERY, n)
            loop.run(k0, k1)
            check(k1 if k1 == n else k1 - 1)
            wall_check(wall, timeout, plan.t0 + k1 * plan.h)
            on_rows(k1)  # rows 0..k1-1 are checked and final (row n: at the end)
        if n == 0:
            loop.run(0, 0)
            check(0)
    except FMUStop as stop:
        k = int(loop.fail_k.value)
        if loop.threads == 1:
            rest = _rest(pre, advance, loop.fail_block)
        else:
            rest = _after_phase(pre, advance, loop.phases, loop.fail_block, loop.failed_blocks)
        last = _finish_step(plan, exchange, rec_pairs, rest, k, stop)
        check(last)
        return last, _stop(stop), time.perf_counter() - started
    return n, None, time.perf_counter() - started


def _advance(b: Block, read: bool) -> Callable[[int, float, float], None]:
    """The block's step; a feedthrough CS FMU under Jacobi without the read the exchange repeats."""
    return b.advance(read=False) if not read and isinstance(b, FMUBlock) else b.advance()


def _finish_step(
    plan: RunPlan,
    exchange: list[Any],
    rec_pairs: list[Any],
    rest: Callable[[int, float, float], None],
    k: int,
    stop: FMUStop,
) -> int:
    """An FMU stopped exactly at t_{k+1}: advance the other blocks (*rest*), record t_{k+1} if all agree."""
    t, h = plan.t0 + k * plan.h, plan.step_at(k)
    # "exactly": equal to t_{k+1} up to the rounding of t0 + k·h and of the FMU's own clock
    if abs(stop.t - (t + h)) > 1e-9 * max(1.0, abs(t + h)):
        return k
    try:
        rest(k, t, h)
        for b in plan.blocks:
            if isinstance(b, FMUBlock):
                b.refresh()(k + 1, t + h)
        for f in exchange:
            f(k + 1, t + h)
    except FMUStop:
        return k
    for view, arr in rec_pairs:
        arr[k + 1] = view
    return k + 1


def _shorten(plan: RunPlan) -> float:
    """Before the shortened last step: tell the blocks its length (native blocks rebuild theirs)."""
    for b in plan.blocks:
        b.last_step(plan.h_last)
    return plan.h_last


def _stop(stop: FMUStop) -> dict[str, Any]:
    return {"kind": stop.kind, "instance": stop.instance, "t": stop.t, "message": str(stop)}


def _sequence(plan: RunPlan) -> list[Block]:
    names = plan.system.options.sequence or tuple(plan.system.blocks)
    unknown = [n for n in names if n not in plan.system.blocks]
    if unknown or len(set(names)) != len(names):
        raise FMUInputError(f"Gauss-Seidel sequence must name each instance once, got {list(names)}")
    rest = [b for b in plan.blocks if b.name not in names]
    return [plan.system.blocks[n] for n in names] + rest


def _pre_advance(plan: RunPlan, b: Block, gs: bool) -> Callable[[int, float], None]:
    """Gauss–Seidel: copy the latest source values in (and re-evaluate a native block) first."""
    if not gs:
        return _noop
    pull = pull_send(plan.copies[b.name], b.send()) if plan.copies[b.name] else _noop
    if isinstance(b, NativeBlock) and b.feedthrough:
        refresh = b.refresh()

        def both(k: int, t: float) -> None:
            pull(k, t)
            refresh(k, t)

        return both
    return pull


def _noop(k: int, t: float) -> None:
    return None


def _loop_stage(
    plan: RunPlan, recs: list[Any], wall: float, on_rows: Callable[[int], None]
) -> tuple[int, dict[str, Any] | None, float]:
    """Monolithic RK4 over all continuous states, values exchanged at every stage."""
    part = StagePart(plan)
    o = plan.system.options
    integ = MEIntegrator(
        part,
        plan.t0,
        solver="rk4",
        max_step=plan.h,
        event_tolerance=o.event_tolerance,
        next_event_time=part.next_event_time,
        name="system",
    )
    part.integrator = integ
    integ.set_wall_limit(wall, o.timeout)
    rec_pairs = [(view, arr) for _, view, arr in recs]
    check = FiniteCheck(plan.grid, {key: arr for key, _, arr in recs if arr.dtype.kind == "f"})
    started = time.perf_counter()
    last = -1
    try:
        for k in range(plan.n + 1):
            t = plan.t0 + k * plan.h
            part.evaluate(t, part.states())
            for view, arr in rec_pairs:
                arr[k] = view
            last = k
            if k == plan.n:
                break
            integ.advance(t + plan.h if k != plan.short_k else float(plan.grid[k + 1]))
            if not (k + 1) % _CHECK_EVERY:
                check(k)
                wall_check(wall, o.timeout, t + plan.h)
                on_rows(k + 1)
    except FMUStop as stop:
        check(last)  # the rows since the last check, as the zoh loops do: a stop is no pass for NaN
        return last, _stop(stop), time.perf_counter() - started
    check(plan.n)
    return plan.n, None, time.perf_counter() - started


def build_result(
    plan: RunPlan,
    recs: list[tuple[str, np.ndarray, np.ndarray]],
    k_done: int,
    stopped: dict[str, Any] | None,
    loop_seconds: float,
    wall_seconds: float,
) -> SystemResult:
    """Name the recorded columns and assemble the :class:`SystemResult`.

    Parameters
    ----------
    plan : RunPlan
        The run's plan.
    recs : list
        ``(key, view, record array)`` per recorded buffer.
    k_done : int
        Last complete communication point.
    stopped : dict or None
        Early-stop facts.
    loop_seconds, wall_seconds : float
        Time of the stepping loop and of the whole run [s].

    Returns
    -------
    SystemResult
        The communication times, outputs and native states, and how the run ended.
    """
    n = k_done + 1
    outputs, states = _named(plan, {key: arr[:n] for key, _, arr in recs}, n, copy=True)
    steps = max(k_done, 0)
    opts = plan.system.options
    meta = {
        "steps": steps,
        "step": plan.h,
        "last_step": plan.h_last,
        "t_start": plan.t0,
        "order": opts.order,
        "coupling": opts.coupling,
        "solver": opts.solver,
        "loop": plan.loop_kind,
        "threads": plan.threads,
        "loop_seconds": loop_seconds,
        "wall_seconds": wall_seconds,
        "steps_per_second": steps / loop_seconds if loop_seconds > 0 and steps else None,
        "blocks": {b.name: b.summary() for b in plan.blocks},
        "connections": [str(c) for c in plan.system.connections],
    }
    if plan.loops:
        meta["algebraic_loops"] = _loop_meta(plan)
    return SystemResult(plan.grid[:n].copy(), outputs, states, stopped, meta)


def _named(
    plan: RunPlan, by_key: dict[str, np.ndarray], n: int, copy: bool
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Outputs by ``instance.output`` and native states by block of the first *n* recorded rows.

    With ``copy=False`` the arrays are views of the record arrays (and signal tables).
    """
    outputs: dict[str, np.ndarray] = {}
    states: dict[str, np.ndarray] = {}
    for b in plan.blocks:
        if isinstance(b, FMUBlock):
            for key, buf in b.record_columns():
                arr = by_key.get(key)
                for v in buf.variables:
                    if arr is None:
                        continue
                    col = arr[:, buf.offsets[v.name]]
                    if v.shape:
                        outputs[f"{b.name}.{v.name}"] = col.reshape((n, *v.shape))
                    else:
                        outputs[f"{b.name}.{v.name}"] = col[:, 0].copy() if copy else col[:, 0]
        elif isinstance(b, NativeBlock):
            y = by_key.get(f"{b.name}:y")
            for i, o in enumerate(b.output_names):
                y_i = (y[:, i].copy() if copy else y[:, i]) if y is not None else np.zeros(n)
                outputs[f"{b.name}.{o}"] = y_i
            x = by_key.get(f"{b.name}:x")
            states[b.name] = (x.copy() if copy else x) if x is not None else np.zeros((n, 0))
        elif isinstance(b, SignalBlock):
            for i, o in enumerate(b.output_names):
                outputs[f"{b.name}.{o}"] = b.table[:n, i].copy() if copy else b.table[:n, i]
    return outputs, states


def _loop_meta(plan: RunPlan) -> list[dict[str, Any]]:
    """Per algebraic loop: its cycle, blocks, tearing variables, Jacobian kind and Newton counters."""
    return [
        {
            "cycle": list(s.loop.cycle),
            "blocks": list(s.loop.blocks),
            "tearing": list(s.loop.tearing),
            "jacobian": s.jacobian_kind,
            **s.stats,
        }
        for s in plan.solvers
    ]


#: Names that moved to :mod:`.plan` (importable from here for one more release).
__getattr__ = moved_names(__name__, {"feedthrough_order": "dmeda_ctrl.fmu.plan"})
