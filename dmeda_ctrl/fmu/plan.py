"""The prepared plan of a system run: value copies, feedthrough order, exchange calls.

A run is prepared once — every block's buffers, the connection copies (array slices, merged
where they continue each other), the evaluation order of the direct-feedthrough blocks, the
Newton solvers of algebraic loops (:mod:`.algebraic`, each loop one unit of that order) and
the record arrays — so that a communication step of :mod:`.runner` (and every stage of the
``"stage"`` coupling, :mod:`.stage`) is a fixed list of argument-free foreign calls and
array copies.  The plan reads a system's ``blocks``, ``connections`` and ``options``
(:class:`~dmeda_ctrl.fmu.system.System`); it does not import the system module, which
runs it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from .algebraic import AlgebraicLoop, LoopSolver, find_loops, unit_names, unit_order
from .block_base import Block, _noop2
from .loopjac import chain_jacobian
from .native import NativeBlock, SignalBlock

__all__ = ["RunPlan", "SystemParts", "feedthrough_order", "pull_send"]


class SystemParts(Protocol):
    """What a run plan reads of a system (:class:`~dmeda_ctrl.fmu.system.System` has it)."""

    @property
    def blocks(self) -> Mapping[str, Block]:
        """Instance name -> block."""
        ...

    @property
    def connections(self) -> Sequence[Any]:
        """The connections (``source``/``target`` as ``"instance.variable"``)."""
        ...

    @property
    def options(self) -> Any:
        """The run options (:class:`~dmeda_ctrl.fmu.system.SystemOptions`)."""
        ...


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
    units, passes = unit_order(blocks, connections, ())  # without loops every unit is a block
    return [u for u in units if isinstance(u, Block)], passes


class RunPlan:
    """Copies, calls and records of one run, prepared once.

    Parameters
    ----------
    system : SystemParts
        The checked system (its blocks, connections and options).
    t0, h : float
        Start time and communication step [s].
    n_steps : int
        Communication steps.
    h_last : float, optional
        Length of the last step (default *h*); shorter to end at the stop time.
    """

    def __init__(
        self, system: SystemParts, t0: float, h: float, n_steps: int, h_last: float | None = None
    ) -> None:
        self.system = system
        self.blocks = list(system.blocks.values())
        self.t0, self.h, self.n = t0, h, n_steps
        self.h_last = h if h_last is None else h_last
        self.grid = t0 + h * np.arange(n_steps + 1)
        #: index of the shortened last step (-1: every step is *h*)
        self.short_k = n_steps - 1 if self.h_last != h else -1
        if self.short_k >= 0:
            self.grid[-1] = (t0 + self.short_k * h) + self.h_last
        self.options = dict(system.options.__dict__)
        #: "compiled" (the C loop of :mod:`.cloop`) or "python (why)", set by the run loop
        self.loop_kind = "python"
        #: threads stepping the FMUs (set by the run loop: the option, cut to the FMUs)
        self.threads = 1

    def step_at(self, k: int) -> float:
        """Length of communication step *k* [s].

        Parameters
        ----------
        k : int
            Step index.

        Returns
        -------
        float
            The step ``h``, or the shortened last one.
        """
        return self.h_last if k == self.short_k else self.h

    def prepare(self) -> None:
        """Prepare every block, the copies and the feedthrough order (once, before the run)."""
        t_end = float(self.grid[-1])
        for b in self.blocks:
            b.prepare(self.t0, t_end, self.h, self.grid, self.options)
        self.copies = self._copies()
        conns = self.system.connections
        solve = self.options.get("algebraic_loops", "refuse") == "solve"
        #: the algebraic loops solved at each communication point (empty: none, or refused)
        self.loops: list[AlgebraicLoop] = find_loops(self.blocks, conns) if solve else []
        self.solvers: list[LoopSolver] = [self._solver(lp) for lp in self.loops]
        if self.loops:
            self.units, self.passes = unit_order(self.blocks, conns, self.loops)
            by_name = self.system.blocks
            ft = [by_name[n] for u in self.units for n in unit_names(u)]
        else:
            ft, self.passes = feedthrough_order(self.blocks, conns)
            self.units = list(ft)
        self.ft_blocks = ft
        self.other = [b for b in self.blocks if b not in ft]
        self.late = self._late_inputs()

    def _late_inputs(self) -> list[tuple[Block, list[Any]]]:
        """Feedthrough blocks with inputs whose source is evaluated at or after them.

        Such an input has no direct feedthrough (else the order would put its source first),
        but the block still steps with it: after every unit is evaluated it is copied and
        sent again (a native block re-evaluated). Inside a loop its own final pass does it.
        """
        unit_of = {n: i for i, u in enumerate(self.units) for n in unit_names(u)}
        out = []
        for b in self.ft_blocks:
            conns = []
            for c in self.system.connections:
                si, ti = c.source.split(".", 1)[0], c.target.split(".", 1)[0]
                if ti != b.name or si not in unit_of or unit_of[si] < unit_of[ti]:
                    continue
                if si != ti and unit_of[si] == unit_of[ti]:
                    continue  # both in one loop: its final pass
                conns.append(c)
            if conns:
                out.append((b, conns))
        return out

    def _solver(self, loop: AlgebraicLoop) -> LoopSolver:
        """The Newton solver of *loop*: its blocks in order without the torn connections."""
        torn = set(loop.torn)
        by_name = self.system.blocks
        rest = [c for c in self.system.connections if c not in torn]
        order, passes = feedthrough_order([by_name[n] for n in loop.blocks], rest)
        position = {b.name: i for i, b in enumerate(order)}
        steps, final = [], False
        for b in order:
            into = [c for c in rest if c.target.split(".", 1)[0] == b.name]
            final = final or any(
                position.get(c.source.split(".", 1)[0], -1) >= position[b.name] for c in into
            )
            steps.append((_merge([self.connection_copy(c) for c in into]), b.send(), b.refresh()))
        specs = []
        for c in loop.torn:
            (si, sv), (ti, tv) = c.source.split(".", 1), c.target.split(".", 1)
            specs.append((*by_name[ti].input_array(tv), *by_name[si].output_array(sv)))
        solver = LoopSolver(
            loop,
            steps * passes,
            specs,
            float(self.options.get("loop_tolerance", 1e-10)),
            int(self.options.get("loop_iterations", 50)),
            final_pass=final,
        )
        if passes == 1:  # the chain rule needs a dependency order
            solver.chain = chain_jacobian(order, rest, loop.torn, solver.slices, by_name)
            solver.jacobian_kind = "finite differences" if solver.chain is None else "directional derivatives"
        return solver

    def _copies(self) -> dict[str, list[Callable[[int], None]]]:
        """Per target block: functions ``f(k)`` copying source outputs into its inputs."""
        out: dict[str, list[Callable[[int], None]]] = {b.name: [] for b in self.blocks}
        for c in self.system.connections:
            out[c.target.split(".", 1)[0]].append(self.connection_copy(c))
        return {k: _merge(v) for k, v in out.items()}

    def connection_copy(self, c: Any) -> Callable[[int], None]:
        """``copy(k)`` of one connection (a signal's table row, or the source's output array).

        Parameters
        ----------
        c : Connection
            A connection of the system (after :meth:`prepare` bound the buffers).

        Returns
        -------
        callable
            ``copy(k)`` at communication point k (its ``spec`` names the arrays).
        """
        si, sv = c.source.split(".", 1)
        ti, tv = c.target.split(".", 1)
        src, dst = self.system.blocks[si], self.system.blocks[ti]
        d_arr, d_sl = dst.input_array(tv)
        if isinstance(src, SignalBlock) and self.options.get("coupling") != "stage":
            return _table_copy(d_arr, d_sl, src.table, src.output_names.index(sv))
        s_arr, s_sl = src.output_array(sv)
        return _copy(d_arr, d_sl, s_arr, s_sl)

    def exchange_calls(self) -> list[Callable[[int, float], None]]:
        """Feedthrough blocks in order (copy, send, refresh; a loop: its Newton solve), their late
        inputs (:meth:`_late_inputs`), then the others (copy, send).

        Returns
        -------
        list of callable
            ``call(k, t)`` per block, to run in this order at each communication point.
        """
        calls: list[Callable[[int, float], None]] = []
        solvers = {id(s.loop): s for s in self.solvers}
        for _ in range(self.passes):
            for u in self.units:
                if isinstance(u, AlgebraicLoop):
                    calls.append(solvers[id(u)])
                else:
                    calls.append(_fused(self.copies[u.name], u.send(), u.refresh()))
        for b, conns in self.late:
            refresh = b.refresh() if isinstance(b, NativeBlock) else None
            calls.append(_fused(_merge([self.connection_copy(c) for c in conns]), b.send(), refresh))
        for b in self.other:
            if self.copies[b.name]:
                calls.append(_fused(self.copies[b.name], b.send(), None))
        return calls

    def records(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """Record arrays of every block's outputs and states (signals are filled in later).

        Returns
        -------
        list of tuple
            ``(key, live view, record array (n_steps + 1, size))``.
        """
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


def pull_send(
    copies: list[Callable[[int], None]], send: Callable[[int, float], None]
) -> Callable[[int, float], None]:
    """One call copying a block's inputs in (the plan's copies of it), then sending them.

    Parameters
    ----------
    copies : list of callable
        ``copy(k)`` per connection into the block (:attr:`RunPlan.copies`).
    send : callable
        The block's ``send(k, t)``.

    Returns
    -------
    callable
        ``pull(k, t)``.
    """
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
