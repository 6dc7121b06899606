"""Algebraic loops of a co-simulated system: found, torn and solved by Newton iteration.

An algebraic loop is a cycle of direct-feedthrough dependencies: ``a.y`` depends on ``a.u``
without delay, ``a.y`` drives ``b.u``, ``b.y`` depends on ``b.u`` and drives ``a.u``. At a
communication point the values on such a cycle are the solution of a system of equations,
not the result of evaluating the blocks once in some order.

:func:`find_loops` groups the feedthrough blocks into the strongly connected parts of their
dependency graph and keeps those with a cycle at variable level (:func:`find_algebraic_loop`).
Each loop is *torn*: a few of its blocks are chosen so that every cycle passes through one of
them (a greedy feedback vertex set: blocks on no cycle are pruned, then the block with a
self-cycle or the most in × out loop connections is taken) and the loop connections into
their feedthrough inputs are the tearing variables ``x``. With ``x`` written into those
inputs the loop's blocks are evaluated once in dependency order, which gives the values
``g(x)`` their sources now hold; :class:`LoopSolver` solves ``r(x) = g(x) - x = 0`` by
Newton's method with the Jacobian from the blocks' own derivatives where all of them provide
them (:mod:`.loopjac`), else by forward differences, starting from the previous
communication point's solution, until ``|r_i| <= tolerance · max(1, |x_i|)`` for every
component. The Jacobian is kept from iterate to iterate and point to point (a chord
iteration) as long as each step with it cuts the scaled residual tenfold; otherwise it is
recomputed, at the better of the two points (a step with a fresh Jacobian is a Newton step,
always taken). A singular Jacobian, non-finite values or no convergence within the iteration
limit raise :class:`~dmeda_ctrl.errors.AlgebraicLoopError` naming the loop (its blocks, the
cycle and the tearing variables), the time and the residual.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import AlgebraicLoopError

from .block_base import Block

__all__ = ["AlgebraicLoop", "LoopSolver", "find_algebraic_loop", "find_loops", "unit_names", "unit_order"]

#: Condition number beyond which a loop's Jacobian is treated as singular.
SINGULAR_CONDITION = 1e12
#: A step with an earlier iterate's Jacobian must cut the scaled residual by this factor.
CHORD_CONTRACTION = 0.1


def find_algebraic_loop(blocks: Sequence[Block], connections: Sequence[Any]) -> list[str] | None:
    """A cycle of direct-feedthrough dependencies through the connections, or None.

    Parameters
    ----------
    blocks : sequence of Block
        The system's blocks.
    connections : sequence of Connection
        The connections.

    Returns
    -------
    list of str or None
        ``["a.y", "b.u", "b.y", "a.u", "a.y"]`` for a loop.
    """
    graph: dict[str, list[str]] = {}
    for c in connections:
        graph.setdefault(c.source, []).append(c.target)
    for b in blocks:
        for o in b.outputs:
            for i in b.depends(o):
                graph.setdefault(f"{b.name}.{i}", []).append(f"{b.name}.{o}")
    state: dict[str, int] = {}
    for start in list(graph):
        if state.get(start):
            continue
        stack: list[tuple[str, int]] = [(start, 0)]
        path: list[str] = []
        while stack:
            node, idx = stack.pop()
            if idx == 0:
                state[node] = 1
                path.append(node)
            succ = graph.get(node, [])
            if idx < len(succ):
                stack.append((node, idx + 1))
                nxt = succ[idx]
                if state.get(nxt) == 1:
                    return path[path.index(nxt) :] + [nxt]
                if not state.get(nxt):
                    stack.append((nxt, 0))
            else:
                state[node] = 2
                path.pop()
    return None


@dataclass(frozen=True)
class AlgebraicLoop:
    """One algebraic loop of a system and its tearing.

    Attributes
    ----------
    blocks : tuple of str
        The instances of the loop (in the system's block order).
    cycle : tuple of str
        One cycle through it, ``("a.y", "b.u", "b.y", "a.u", "a.y")``.
    torn : tuple of Connection
        The connections whose targets are the tearing variables.
    """

    blocks: tuple[str, ...]
    cycle: tuple[str, ...]
    torn: tuple[Any, ...]

    @property
    def tearing(self) -> tuple[str, ...]:
        """The tearing variables (``instance.input``)."""
        return tuple(c.target for c in self.torn)

    def describe(self) -> str:
        """The loop in one phrase, for messages.

        Returns
        -------
        str
            ``"algebraic loop a.y -> b.u -> ... (blocks a, b; tearing a.u)"``.
        """
        return (
            f"algebraic loop {' -> '.join(self.cycle)} (blocks {', '.join(self.blocks)}; "
            f"tearing {', '.join(self.tearing)})"
        )


def _split(name: str) -> tuple[str, str]:
    inst, _, var = name.partition(".")
    return inst, var


def _feeds_through(block: Block, var: str) -> bool:
    return any(var in block.depends(o) for o in block.outputs)


def _block_graph(blocks: Sequence[Block], connections: Sequence[Any]) -> dict[str, set[str]]:
    """Feedthrough block -> the feedthrough blocks it needs now (self included for a self-cycle)."""
    by_name = {b.name: b for b in blocks}
    ft = {b.name for b in blocks if b.feedthrough}
    needs: dict[str, set[str]] = {n: set() for n in by_name if n in ft}
    for c in connections:
        (si, _), (ti, tv) = _split(c.source), _split(c.target)
        if si in ft and ti in ft and _feeds_through(by_name[ti], tv):
            needs[ti].add(si)
    return needs


def _components(names: list[str], needs: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected parts of the dependency graph (Tarjan, iterative), each in *names* order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    succ = {n: [m for m in names if m in needs[n]] for n in names}
    for root in names:
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            node, i = work.pop()
            if i == 0:
                index[node] = low[node] = len(index)
                stack.append(node)
                on.add(node)
            if i < len(succ[node]):
                work.append((node, i + 1))
                nxt = succ[node][i]
                if nxt not in index:
                    work.append((nxt, 0))
                elif nxt in on:
                    low[node] = min(low[node], index[nxt])
                continue
            if low[node] == index[node]:
                part = []
                while True:
                    m = stack.pop()
                    on.discard(m)
                    part.append(m)
                    if m == node:
                        break
                out.append([n for n in names if n in part])
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
    return out


def _feedback_blocks(part: list[str], needs: dict[str, set[str]]) -> list[str]:
    """A greedy feedback vertex set of *part*: every cycle passes through one of them."""
    left = list(part)
    chosen: list[str] = []
    while True:
        changed = True
        while changed:  # prune the blocks on no cycle: without a predecessor or successor left
            changed = False
            for n in list(left):
                pred = needs[n] & set(left)
                succ = {m for m in left if n in needs[m]}
                if not pred or not succ:
                    left.remove(n)
                    changed = True
        if not left:
            return chosen
        own = [n for n in left if n in needs[n]]
        if own:
            pick = own[0]
        else:
            degree = {n: len(needs[n] & set(left)) * sum(n in needs[m] for m in left) for n in left}
            pick = max(left, key=lambda n: degree[n])
        chosen.append(pick)
        left.remove(pick)


def find_loops(blocks: Sequence[Block], connections: Sequence[Any]) -> list[AlgebraicLoop]:
    """The algebraic loops of a system, each with its tearing variables.

    Parameters
    ----------
    blocks : sequence of Block
        The system's blocks.
    connections : sequence of Connection
        The connections.

    Returns
    -------
    list of AlgebraicLoop
        Empty without a cycle of direct-feedthrough dependencies. Blocks that depend on
        each other only through inputs without feedthrough form no loop.
    """
    needs = _block_graph(blocks, connections)
    names = [b.name for b in blocks if b.name in needs]
    by_name = {b.name: b for b in blocks}
    loops = []
    for part in _components(names, needs):
        members = set(part)
        inner = [c for c in connections if _split(c.source)[0] in members and _split(c.target)[0] in members]
        cycle = find_algebraic_loop([by_name[n] for n in part], inner)
        if cycle is None:
            continue
        cut = set(_feedback_blocks(part, needs))
        torn = tuple(
            c
            for c in inner
            if _split(c.target)[0] in cut
            and _feeds_through(by_name[_split(c.target)[0]], _split(c.target)[1])
        )
        loops.append(AlgebraicLoop(tuple(part), tuple(cycle), torn))
    return loops


def unit_names(unit: Block | AlgebraicLoop) -> tuple[str, ...]:
    """The instances of a unit of :func:`unit_order`: a loop's blocks, or the block itself.

    Parameters
    ----------
    unit : Block or AlgebraicLoop
        A unit of the evaluation order.

    Returns
    -------
    tuple of str
        Instance names.
    """
    return unit.blocks if isinstance(unit, AlgebraicLoop) else (unit.name,)


def unit_order(
    blocks: Sequence[Block], connections: Sequence[Any], loops: Sequence[AlgebraicLoop]
) -> tuple[list[Block | AlgebraicLoop], int]:
    """Feedthrough blocks and loops in dependency order (each loop one unit), and the passes.

    Parameters
    ----------
    blocks : sequence of Block
        All blocks.
    connections : sequence of Connection
        The connections.
    loops : sequence of AlgebraicLoop
        The system's loops (:func:`find_loops`).

    Returns
    -------
    tuple
        ``(units, passes)``: a unit is a block or a loop; more than one pass only when units
        depend on each other without a loop at variable level (as
        :func:`~dmeda_ctrl.fmu.plan.feedthrough_order`).
    """
    needs = _block_graph(blocks, connections)
    owner: dict[str, Block | AlgebraicLoop] = {}
    for b in blocks:
        if b.name in needs:
            owner[b.name] = b
    for lp in loops:
        for n in lp.blocks:
            owner[n] = lp
    units: list[Block | AlgebraicLoop] = list({id(u): u for u in owner.values()}.values())
    wants = {id(u): {id(owner[s]) for n in unit_names(u) for s in needs[n]} - {id(u)} for u in units}
    order: list[Block | AlgebraicLoop] = []
    done: set[int] = set()
    while len(order) < len(units):
        ready = [u for u in units if id(u) not in done and wants[id(u)] <= done]
        if not ready:
            rest = [u for u in units if id(u) not in done]
            return order + rest, len(rest)
        for u in ready:
            order.append(u)
            done.add(id(u))
    return order, 1


#: One evaluation step of a loop's block: (input copies, send, refresh).
Step = tuple[list[Callable[[int], None]], Callable[[int, float], None], Callable[[int, float], None]]


class LoopSolver:
    """Newton iteration on one loop's tearing variables, run at each communication point.

    Parameters
    ----------
    loop : AlgebraicLoop
        The loop (for messages).
    steps : list
        ``(copies, send, refresh)`` per block of the loop in evaluation order; the copies
        leave out the torn connections.
    torn : list of tuple
        ``(target array, target slice, source array, source slice)`` per torn connection.
    tolerance : float
        Converged when ``|r_i| <= tolerance · max(1, |x_i|)`` for every component.
    max_iterations : int
        Newton iterations allowed per communication point.
    final_pass : bool
        Evaluate the loop once more after convergence (a block reads a loop value without
        feedthrough that is computed after it).
    chain : callable, optional
        ``g'(x)`` from the blocks' own derivatives at their current values
        (:class:`~dmeda_ctrl.fmu.loopjac.ChainJacobian`); None: finite differences.
    """

    def __init__(
        self,
        loop: AlgebraicLoop,
        steps: list[Step],
        torn: list[tuple[np.ndarray, slice, np.ndarray, slice]],
        tolerance: float,
        max_iterations: int,
        final_pass: bool = False,
        chain: Callable[[], np.ndarray] | None = None,
    ) -> None:
        self.loop, self.steps, self.torn, self.chain = loop, steps, torn, chain
        #: how the Jacobian is computed, for the run summary
        self.jacobian_kind = "finite differences" if chain is None else "directional derivatives"
        self._last: np.ndarray | None = None  # the tearing values of the last evaluation
        self.tolerance, self.max_iterations, self.final_pass = tolerance, max_iterations, final_pass
        sizes = [d[sl].size for d, sl, _, _ in torn]
        bounds = np.cumsum([0, *sizes])
        self.slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        self.n = int(bounds[-1])
        #: counters for the run summary
        self.stats = {"solves": 0, "iterations": 0, "max_iterations": 0, "evaluations": 0, "jacobians": 0}
        self._jac: np.ndarray | None = None  # kept from point to point while it contracts

    def _x(self) -> np.ndarray:
        x = np.empty(self.n)
        for (d, dsl, _, _), sl in zip(self.torn, self.slices):
            x[sl] = d[dsl]
        return x

    def residual(self, k: int, t: float, x: np.ndarray) -> np.ndarray:
        """``g(x) - x``: write *x* into the torn inputs, evaluate the loop, read the sources.

        Parameters
        ----------
        k : int
            Communication point.
        t : float
            Time [s].
        x : ndarray
            Tearing variables.

        Returns
        -------
        ndarray
            Shape (n,), in the torn variables' order and units: the values the loop's sources send
            back minus *x* (zero at a solution); the blocks are left holding this evaluation.
        """
        for (d, dsl, _, _), sl in zip(self.torn, self.slices):
            d[dsl] = x[sl]
        for copies, send, refresh in self.steps:
            for c in copies:
                c(k)
            send(k, t)
            refresh(k, t)
        self.stats["evaluations"] += 1
        self._last = x
        g = np.empty(self.n)
        for (_, _, s, ssl), sl in zip(self.torn, self.slices):
            g[sl] = s[ssl]
        return g - x

    def __call__(self, k: int, t: float) -> None:
        """Solve the loop at communication point *k* (time *t*); the blocks hold the solution.

        Parameters
        ----------
        k : int
            Communication point.
        t : float
            Time [s].

        Raises
        ------
        AlgebraicLoopError
            Singular Jacobian, non-finite values or no convergence.
        """
        x = self._x()
        r = self.residual(k, t, x)
        err = self._error(r, x, t)
        it = 0
        while err > self.tolerance:
            if it == self.max_iterations:
                raise AlgebraicLoopError(
                    f"{self.loop.describe()}: Newton iteration did not converge in {it} iterations at "
                    f"t = {t:.6g} s: residual {_norm(r):.3g} (scaled {err:.3g}, tolerance {self.tolerance:g})"
                )
            fresh = self._jac is None
            if self._jac is None:
                self._jac = self.jacobian(k, t, x, r)
            x_new = x + np.linalg.solve(self._jac, -r)
            r_new = self.residual(k, t, x_new)
            err_new = self._error(r_new, x_new, t)
            it += 1
            if not fresh and err_new > CHORD_CONTRACTION * err:
                self._jac = None  # an earlier iterate's Jacobian contracts too little: a fresh one
                if err_new > err:
                    continue  # and from x, not from the worse point
            x, r, err = x_new, r_new, err_new
        if self.final_pass:
            self.residual(k, t, x)
        s = self.stats
        s["solves"] += 1
        s["iterations"] += it
        s["max_iterations"] = max(s["max_iterations"], it)

    def _error(self, r: np.ndarray, x: np.ndarray, t: float) -> float:
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(x))):
            raise AlgebraicLoopError(
                f"{self.loop.describe()}: non-finite values at t = {t:.6g} s (tearing {x.tolist()}, "
                f"residual {r.tolist()})"
            )
        return float(np.max(np.abs(r) / np.maximum(1.0, np.abs(x)))) if self.n else 0.0

    def jacobian(
        self, k: int, t: float, x: np.ndarray, r: np.ndarray, differences: bool = False
    ) -> np.ndarray:
        """The Jacobian of the residual at *x*, checked not singular.

        Parameters
        ----------
        k : int
            Communication point.
        t : float
            Time [s].
        x, r : ndarray
            Tearing variables and their residual.
        differences : bool
            Forward differences even where the blocks' own derivatives are available.

        Returns
        -------
        ndarray
            ``(n, n)``: ``g'(x) - I``.

        Raises
        ------
        AlgebraicLoopError
            Singular (condition number above :data:`SINGULAR_CONDITION`) or non-finite.
        """
        self.stats["jacobians"] += 1
        if self.chain is not None and not differences:
            if self._last is not x:
                self.residual(k, t, x)  # the blocks at x (the last evaluation was elsewhere)
            jac = self.chain() - np.eye(self.n)
        else:
            jac = np.empty((self.n, self.n))
            for j in range(self.n):
                dx = np.sqrt(np.finfo(float).eps) * max(1.0, abs(x[j]))
                xp = x.copy()
                xp[j] += dx
                jac[:, j] = (self.residual(k, t, xp) - r) / (xp[j] - x[j])
        cond = np.linalg.cond(jac) if np.all(np.isfinite(jac)) else np.inf
        if not cond < SINGULAR_CONDITION:
            raise AlgebraicLoopError(
                f"{self.loop.describe()}: singular Jacobian at t = {t:.6g} s (condition number "
                f"{cond:.3g}): residual {_norm(r):.3g} (tolerance {self.tolerance:g}); the loop has no "
                "unique solution there"
            )
        return jac


def _norm(r: np.ndarray) -> float:
    return float(np.max(np.abs(r))) if r.size else 0.0
