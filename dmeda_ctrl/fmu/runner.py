"""The co-simulation master's run loop (used by :meth:`dmeda_ctrl.fmu.system.System.run`).

The loop is prepared once — value buffers, connection copies (array slices), the
evaluation order of the direct-feedthrough blocks, record arrays for every output — so a
communication step is a fixed list of argument-free foreign calls and array copies. See
:mod:`.system` for the master algorithm.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from dmeda_ctrl.errors import FMUInputError

from .adapter import FMUStop
from .blocks import Block, FMUBlock, _noop2
from .events import MEIntegrator
from .native import NativeBlock, SignalBlock
from .stage import StagePart

if TYPE_CHECKING:
    from .system import System, SystemResult

__all__ = ["run_system", "feedthrough_order", "build_result"]

_CHECK_EVERY = 256


def feedthrough_order(blocks: Sequence[Block], connections: Sequence[Any]) -> tuple[list[Block], int]:
    """Direct-feedthrough blocks in dependency order, and how many passes resolve them.

    Parameters
    ----------
    blocks : sequence of Block
        All blocks.
    connections : sequence of Connection
        The connections.

    Returns
    -------
    tuple
        ``(ordered feedthrough blocks, passes)``; more than one pass only when the blocks
        depend on each other through outputs without feedthrough (no algebraic loop).
    """
    ft = [b for b in blocks if b.feedthrough]
    names = {b.name for b in ft}
    needs: dict[str, set[str]] = {b.name: set() for b in ft}
    by_name = {b.name: b for b in blocks}
    for c in connections:
        si, sv = c.source.split(".", 1)
        ti, tv = c.target.split(".", 1)
        if ti in names and si in names and si != ti:
            tb = by_name[ti]
            if any(tv in tb.depends(o) for o in tb.outputs):
                needs[ti].add(si)
    order: list[Block] = []
    done: set[str] = set()
    while len(order) < len(ft):
        ready = [b for b in ft if b.name not in done and needs[b.name] <= done]
        if not ready:  # mutual dependence without a loop at variable level: iterate passes
            rest = [b for b in ft if b.name not in done]
            return order + rest, len(rest)
        for b in ready:
            order.append(b)
            done.add(b.name)
    return order, 1


class _Plan:
    """Copies, calls and records of one run, prepared once."""

    def __init__(self, system: System, t0: float, h: float, n_steps: int) -> None:
        self.system = system
        self.blocks = list(system.blocks.values())
        self.t0, self.h, self.n = t0, h, n_steps
        self.grid = t0 + h * np.arange(n_steps + 1)
        self.options = dict(system.options.__dict__)

    def prepare(self) -> None:
        t_end = float(self.grid[-1])
        for b in self.blocks:
            b.prepare(self.t0, t_end, self.h, self.grid, self.options)
        self.copies = self._copies()
        ft, self.passes = feedthrough_order(self.blocks, self.system.connections)
        self.ft_blocks = ft
        self.other = [b for b in self.blocks if b not in ft]

    def _copies(self) -> dict[str, list[Callable[[int], None]]]:
        """Per target block: functions ``f(k)`` copying source outputs into its inputs."""
        out: dict[str, list[Callable[[int], None]]] = {b.name: [] for b in self.blocks}
        for c in self.system.connections:
            si, sv = c.source.split(".", 1)
            ti, tv = c.target.split(".", 1)
            src, dst = self.system.blocks[si], self.system.blocks[ti]
            d_arr, d_sl = dst.input_array(tv)
            if isinstance(src, SignalBlock) and self.options.get("coupling") != "stage":
                table, col = src.table, src.output_names.index(sv)
                out[ti].append(_table_copy(d_arr, d_sl, table, col))
            else:
                s_arr, s_sl = src.output_array(sv)
                out[ti].append(_copy(d_arr, d_sl, s_arr, s_sl))
        return {k: _merge(v) for k, v in out.items()}

    def exchange_calls(self) -> list[Callable[[int, float], None]]:
        """Feedthrough blocks in order (copy, send, refresh), then the others (copy, send)."""
        calls: list[Callable[[int, float], None]] = []
        for _ in range(self.passes):
            for b in self.ft_blocks:
                calls.append(_fused(self.copies[b.name], b.send(), b.refresh()))
        for b in self.other:
            if self.copies[b.name]:
                calls.append(_fused(self.copies[b.name], b.send(), None))
        return calls

    def records(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        recs = []
        for b in self.blocks:
            if isinstance(b, SignalBlock):
                continue  # tabulated beforehand: filled in after the run
            for key, view in b.records():
                if view.size:
                    recs.append((key, view, np.empty((self.n + 1, view.size), dtype=view.dtype)))
        return recs


def _copy(d_arr: np.ndarray, d_sl: slice, s_arr: np.ndarray, s_sl: slice) -> Callable[[int], None]:
    def copy(k: int) -> None:
        d_arr[d_sl] = s_arr[s_sl]

    copy.spec = (id(d_arr), d_sl, id(s_arr), s_sl, d_arr, s_arr)  # type: ignore[attr-defined]
    return copy


def _table_copy(d_arr: np.ndarray, d_sl: slice, table: np.ndarray, col: int) -> Callable[[int], None]:
    def copy(k: int) -> None:
        d_arr[d_sl] = table[k, col]

    copy.spec = (id(d_arr), d_sl, id(table), slice(col, col + 1), d_arr, table)  # type: ignore[attr-defined]
    copy.table = True  # type: ignore[attr-defined]
    return copy


def _merge(copies: list[Callable[[int], None]]) -> list[Callable[[int], None]]:
    """Join copies between the same arrays whose slices continue each other."""
    out: list[Callable[[int], None]] = []
    for c in copies:
        if out:
            p = out[-1]
            pd, ps, cd, cs = p.spec[1], p.spec[3], c.spec[1], c.spec[3]  # type: ignore[attr-defined]
            same = p.spec[0] == c.spec[0] and p.spec[2] == c.spec[2]  # type: ignore[attr-defined]
            table = getattr(p, "table", False)
            if same and table == getattr(c, "table", False) and pd.stop == cd.start and ps.stop == cs.start:
                d_arr, s_arr = c.spec[4], c.spec[5]  # type: ignore[attr-defined]
                dsl, ssl = slice(pd.start, cd.stop), slice(ps.start, cs.stop)
                if table:
                    merged = _table_slice_copy(d_arr, dsl, s_arr, ssl)
                else:
                    merged = _copy(d_arr, dsl, s_arr, ssl)
                out[-1] = merged
                continue
        out.append(c)
    return out


def _table_slice_copy(
    d_arr: np.ndarray, d_sl: slice, table: np.ndarray, cols: slice
) -> Callable[[int], None]:
    def copy(k: int) -> None:
        d_arr[d_sl] = table[k, cols]

    copy.spec = (id(d_arr), d_sl, id(table), cols, d_arr, table)  # type: ignore[attr-defined]
    copy.table = True  # type: ignore[attr-defined]
    return copy


def _fused(
    copies: list[Callable[[int], None]],
    send: Callable[[int, float], None],
    refresh: Callable[[int, float], None] | None,
) -> Callable[[int, float], None]:
    """One call per block and step: the input copies (inlined), send, refresh."""
    specs = [(c.spec[4], c.spec[1], c.spec[5], c.spec[3], getattr(c, "table", False)) for c in copies]  # type: ignore[attr-defined]
    plain = tuple((d, ds, s, ss) for d, ds, s, ss, tab in specs if not tab)
    tables = tuple((d, ds, s, ss) for d, ds, s, ss, tab in specs if tab)
    snd = None if send is _noop2 else send
    if len(plain) == 1 and not tables and snd is None and refresh is not None:
        (d0, ds0, s0, ss0), r = plain[0], refresh

        def copy_refresh(k: int, t: float) -> None:
            d0[ds0] = s0[ss0]
            r(k, t)

        return copy_refresh

    def fused(k: int, t: float) -> None:
        for d, ds, src, ss in plain:
            d[ds] = src[ss]
        for d, ds, src, ss in tables:
            d[ds] = src[k, ss]
        if snd is not None:
            snd(k, t)
        if refresh is not None:
            refresh(k, t)

    return fused


def _pull_send(
    copies: list[Callable[[int], None]], send: Callable[[int, float], None]
) -> Callable[[int, float], None]:
    if len(copies) == 1:
        c0 = copies[0]

        def one(k: int, t: float) -> None:
            c0(k)
            send(k, t)

        return one
    if len(copies) == 2:
        c0, c1 = copies

        def two(k: int, t: float) -> None:
            c0(k)
            c1(k)
            send(k, t)

        return two

    def many(k: int, t: float) -> None:
        for c in copies:
            c(k)
        send(k, t)

    return many


def run_system(system: System, t0: float, h: float, n_steps: int) -> SystemResult:
    """Prepare, initialise and run *system* (see :meth:`System.run`).

    Parameters
    ----------
    system : System
        A checked system.
    t0, h : float
        Start time and communication step [s].
    n_steps : int
        Communication steps.

    Returns
    -------
    SystemResult
    """
    wall = time.perf_counter()
    plan = _Plan(system, t0, h, n_steps)
    plan.prepare()
    stopped: dict[str, Any] | None = None
    recs: list[tuple[str, np.ndarray, np.ndarray]] = []
    k_done = -1
    cpu = time.process_time()
    try:
        _initialise(plan)
        for b in plan.blocks:
            if isinstance(b, FMUBlock) and b.integrator is not None:
                b.integrator.set_wall_limit(wall, system.options.timeout)
        recs = plan.records()
        cpu = time.process_time()
        if system.options.coupling == "stage":
            k_done, stopped, loop_s = _loop_stage(plan, recs, wall)
        else:
            k_done, stopped, loop_s = _loop_zoh(plan, recs, wall)
    except FMUStop as stop:
        if k_done < 0 and not recs:
            raise
        stopped = {"kind": stop.kind, "instance": stop.instance, "t": stop.t, "message": str(stop)}
        loop_s = time.perf_counter() - wall
    result = build_result(plan, recs, k_done, stopped, loop_s, time.perf_counter() - wall)
    result.meta["loop_cpu_seconds"] = time.process_time() - cpu
    return result


def _initialise(plan: _Plan) -> None:
    """Exchange in Initialization Mode (two passes settle feedthrough chains), then leave it."""
    calls = plan.exchange_calls()
    for _ in range(2):
        for c in calls:
            c(0, plan.t0)
    for b in plan.blocks:
        b.finish_initialization()


def _loop_zoh(plan: _Plan, recs: list[Any], wall: float) -> tuple[int, dict[str, Any] | None, float]:
    exchange = plan.exchange_calls()
    gs = plan.system.options.order == "gauss-seidel"
    seq = [b for b in (_sequence(plan) if gs else plan.blocks) if not isinstance(b, SignalBlock)]
    advance = [b.advance() for b in seq]
    pre = [_pre_advance(plan, b, gs) for b in seq]
    rec_pairs = [(view, arr) for _, view, arr in recs]
    t0, h, n = plan.t0, plan.h, plan.n
    timeout = plan.system.options.timeout
    from .system import check_finite, wall_check

    floats = {key: arr for key, _, arr in recs if arr.dtype.kind == "f"}
    started = time.perf_counter()
    last, k, i = -1, 0, 0
    try:
        for k in range(n):
            t = t0 + k * h
            for f in exchange:
                f(k, t)
            for view, arr in rec_pairs:
                arr[k] = view
            last = k
            if gs:
                for i, (p, a) in enumerate(zip(pre, advance)):  # noqa: B007 - i read on FMUStop
                    p(k, t)
                    a(k, t, h)
            else:
                for i, a in enumerate(advance):  # noqa: B007 - i read on FMUStop
                    a(k, t, h)
            if not (k + 1) % _CHECK_EVERY:
                check_finite(plan.grid, floats, k)
                wall_check(wall, timeout, t + h)
        t = t0 + n * h
        for f in exchange:
            f(n, t)
        for view, arr in rec_pairs:
            arr[n] = view
    except FMUStop as stop:
        if last == k and k < n:
            last = _finish_step(plan, exchange, rec_pairs, pre, advance, k, i, stop)
        check_finite(plan.grid, floats, last)
        return last, _stop(stop), time.perf_counter() - started
    check_finite(plan.grid, floats, n)
    return n, None, time.perf_counter() - started


def _finish_step(
    plan: _Plan,
    exchange: list[Any],
    rec_pairs: list[Any],
    pre: list[Any],
    advance: list[Any],
    k: int,
    i: int,
    stop: FMUStop,
) -> int:
    """An FMU stopped exactly at t_{k+1}: advance the other blocks, record t_{k+1} if all agree."""
    t, h = plan.t0 + k * plan.h, plan.h
    if abs(stop.t - (t + h)) > 1e-9 * max(1.0, abs(t + h)):
        return k
    try:
        for p, a in list(zip(pre, advance))[i + 1 :]:
            p(k, t)
            a(k, t, h)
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


def _stop(stop: FMUStop) -> dict[str, Any]:
    return {"kind": stop.kind, "instance": stop.instance, "t": stop.t, "message": str(stop)}


def _sequence(plan: _Plan) -> list[Block]:
    names = plan.system.options.sequence or tuple(plan.system.blocks)
    unknown = [n for n in names if n not in plan.system.blocks]
    if unknown or len(set(names)) != len(names):
        raise FMUInputError(f"Gauss-Seidel sequence must name each instance once, got {list(names)}")
    rest = [b for b in plan.blocks if b.name not in names]
    return [plan.system.blocks[n] for n in names] + rest


def _pre_advance(plan: _Plan, b: Block, gs: bool) -> Callable[[int, float], None]:
    """Gauss–Seidel: copy the latest source values in (and re-evaluate a native block) first."""
    if not gs:
        return _noop
    pull = _pull_send(plan.copies[b.name], b.send()) if plan.copies[b.name] else _noop
    if isinstance(b, NativeBlock) and b.feedthrough:
        refresh = b.refresh()

        def both(k: int, t: float) -> None:
            pull(k, t)
            refresh(k, t)

        return both
    return pull


def _noop(k: int, t: float) -> None:
    return None


def _loop_stage(plan: _Plan, recs: list[Any], wall: float) -> tuple[int, dict[str, Any] | None, float]:
    """Monolithic RK4 over all continuous states, values exchanged at every stage."""
    from .system import check_finite, wall_check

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
    floats = {key: arr for key, _, arr in recs if arr.dtype.kind == "f"}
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
            integ.advance(t + plan.h)
            if not (k + 1) % _CHECK_EVERY:
                check_finite(plan.grid, floats, k)
                wall_check(wall, o.timeout, t + plan.h)
    except FMUStop as stop:
        return last, _stop(stop), time.perf_counter() - started
    check_finite(plan.grid, floats, plan.n)
    return plan.n, None, time.perf_counter() - started


def build_result(
    plan: _Plan,
    recs: list[tuple[str, np.ndarray, np.ndarray]],
    k_done: int,
    stopped: dict[str, Any] | None,
    loop_seconds: float,
    wall_seconds: float,
) -> SystemResult:
    """Name the recorded columns and assemble the :class:`SystemResult`.

    Parameters
    ----------
    plan : _Plan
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
    """
    from .system import SystemResult

    n = k_done + 1
    by_key = {key: arr[:n] for key, _, arr in recs}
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
                    outputs[f"{b.name}.{v.name}"] = (
                        col.reshape((n, *v.shape)) if v.shape else col[:, 0].copy()
                    )
        elif isinstance(b, NativeBlock):
            y = by_key.get(f"{b.name}:y")
            for i, o in enumerate(b.output_names):
                outputs[f"{b.name}.{o}"] = y[:, i].copy() if y is not None else np.zeros(n)
            x = by_key.get(f"{b.name}:x")
            states[b.name] = x.copy() if x is not None else np.zeros((n, 0))
        elif isinstance(b, SignalBlock):
            for i, o in enumerate(b.output_names):
                outputs[f"{b.name}.{o}"] = b.table[:n, i].copy()
    steps = max(k_done, 0)
    opts = plan.system.options
    meta = {
        "steps": steps,
        "step": plan.h,
        "t_start": plan.t0,
        "order": opts.order,
        "coupling": opts.coupling,
        "solver": opts.solver,
        "loop_seconds": loop_seconds,
        "wall_seconds": wall_seconds,
        "steps_per_second": steps / loop_seconds if loop_seconds > 0 and steps else None,
        "blocks": {b.name: b.summary() for b in plan.blocks},
        "connections": [str(c) for c in plan.system.connections],
    }
    return SystemResult(plan.grid[:n].copy(), outputs, states, stopped, meta)
