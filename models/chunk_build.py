"""How the chunk of :mod:`.fixed_step` is built: the recording RK4 step, the ``mapaccum``
chunk, the native driver (:mod:`.native_chunk`), and which of them a simulator runs.

:func:`chunks` prefers the native driver (compiled once, cached on disk under the
simulator's recipe); without a C compiler, or if the driver cannot be compiled or loaded
(a :class:`RuntimeWarning` says why), the ``mapaccum`` chunk runs instead — compiled when a
compiler exists, else in the CasADi virtual machine.  With the native driver the
``mapaccum`` chunk is built only on demand (:attr:`.fixed_step.FixedStepSimulator.chunk`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from types import SimpleNamespace

import casadi as ca

from dmeda_ctrl.errors import CompilerWarning

from .compiled import compile_cached, compile_source
from .integrators import rk4_expr, rk4_step
from .native_chunk import DRIVER_DIGEST, NATIVE_FLAGS, ChunkGroup, NativeChunk, chunk_source, load_chunk
from .tracking_loop import CLOSED_LOOP_OUTPUTS, ClosedLoop

__all__ = [
    "chunks",
    "record_step",
    "build_chunk",
    "recorded_outputs",
    "applied_torque_source",
    "single_step",
]


def chunks(
    loop: ClosedLoop,
    dt: float,
    n_shift: int,
    steps: tuple[int, int],
    recipe: str,
    folder: str | None,
    compile: bool,
) -> tuple[NativeChunk | None, Callable[[], ca.Function], bool, int, str]:
    """The chunk a simulator runs: the native driver when it can be compiled and loaded,
    else the ``mapaccum`` chunk.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    dt : float
        Step [s].
    n_shift : int
        Shift-register length in steps (0: none).
    steps : (int, int)
        Steps per chunk of the native driver and of the ``mapaccum`` chunk.
    recipe : str
        What the simulator is made from (the cache key of the compiled libraries, without
        the chunk length: the driver takes it at run time).
    folder : str or None
        Cache folder (None: the default).
    compile : bool
        Native code wanted (False: the ``mapaccum`` chunk in the CasADi VM).

    Returns
    -------
    (NativeChunk or None, callable, bool, int, str)
        The driver (None: the ``mapaccum`` chunk runs), the maker of the ``mapaccum`` chunk,
        whether native code runs, the steps per chunk, and the full recipe.
    """
    native = _native_chunk(loop, dt, n_shift, steps[0], recipe, folder) if compile else None
    m = steps[0] if native is not None else steps[1]
    full = f"{recipe}|m={m}"
    if native is not None:
        return native, _chunk_maker(loop, dt, n_shift, m, full, folder), True, m, full
    if compile:
        res = compile_cached("sim_chunk", full, lambda: build_chunk(loop, dt, n_shift, m), directory=folder)
        return None, _constant(res.function), res.compiled, m, full
    return None, _constant(build_chunk(loop, dt, n_shift, m)), False, m, full


def record_step(loop: ClosedLoop, dt: float, n_shift: int) -> ca.Function:
    """``(x, t, p, noise) -> (x_next, y)``: one RK4 step and, stacked in ``y``, the recorded
    outputs of its starting sample (:func:`recorded_outputs`, in order).

    The states are not an output of the step: the ``mapaccum`` chunk takes them from the
    accumulated ``x_next`` of the step before (:func:`build_chunk`), the native driver from
    its own state, so every step writes two outputs whatever the number of recorded groups
    (each output costs copies at every level of a ``mapaccum``).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    dt : float
        Step [s].
    n_shift : int
        Shift-register length in steps (0: none).

    Returns
    -------
    casadi.Function
        The step the chunk repeats; ``y`` holds what is recorded of the sample the step
        starts from.
    """
    t, p, noise = ca.SX.sym("t"), ca.SX.sym("p", loop.p0.size), ca.SX.sym("noise", 2)
    if n_shift == 0:
        x = ca.SX.sym("x", loop.n_states)
        x_next = rk4_expr(lambda xx, tt: loop.f_noisy(xx, tt, p, noise), x, t, dt)
        groups = dict(zip(CLOSED_LOOP_OUTPUTS.groups, loop.outputs(x, t, p, noise)))
    else:
        n, w = loop.n_core, loop.delay_width
        x = ca.SX.sym("x", n + w * n_shift)
        xk, buf = x[:n], x[n:]
        applied = buf[0:w]
        _, fresh = loop.core(xk, t, p, noise, applied)
        xk_next = rk4_expr(lambda xx, tt: loop.core(xx, tt, p, noise, applied)[0], xk, t, dt)
        x_next = ca.vertcat(xk_next, buf[w:], fresh)
        groups = dict(zip(CLOSED_LOOP_OUTPUTS.groups, loop.core_outputs(xk, t, p, noise, applied)))
    y = ca.vertcat(*(groups[nm] for nm in recorded_outputs(loop, n_shift)))
    return ca.Function(
        "rk4_record_step",
        [x, t, p, noise],
        [x_next, y],
        ["x", "t", "p", "noise"],
        ["x_next", "y"],
        {"cse": True},
    )


def applied_torque_source(loop: ClosedLoop, n_shift: int) -> str:
    """Which record holds the applied torque: a copy of the command, the register, or its own.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    n_shift : int
        Shift-register length in steps (0: none).

    Returns
    -------
    str
        ``"tau"``, ``"applied"`` or ``"tau_applied"``.
    """
    if loop.options.delay == 0:
        return "tau"
    if n_shift:
        return "applied" if loop.options.delay_signal == "torque" else "tau"
    return "tau_applied"  # Padé: the delayed torque differs from the command


def recorded_outputs(loop: ClosedLoop, n_shift: int) -> tuple[str, ...]:
    """The output groups the chunk records (the others are copies of recorded values, or unused).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    n_shift : int
        Shift-register length in steps (0: none).

    Returns
    -------
    tuple of str
        The groups computed in the chunk; the result fills the others from them.
    """
    skip = {"z2", "dvc"} | (
        {"tau_applied"} if applied_torque_source(loop, n_shift) != "tau_applied" else set()
    )
    return tuple(g for g in CLOSED_LOOP_OUTPUTS.groups if g not in skip)


def build_chunk(loop: ClosedLoop, dt: float, n_shift: int, m: int) -> ca.Function:
    """The ``mapaccum`` chunk ``sim_chunk`` of *m* steps (:class:`.fixed_step.FixedStepSimulator`).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    dt : float
        Step [s].
    n_shift : int
        Shift-register length in steps (0: none).
    m : int
        Steps per chunk.

    Returns
    -------
    casadi.Function
        ``m`` steps in one call, accumulating the state and stacking the records of every
        step.
    """
    step = record_step(loop, dt, n_shift)
    base = max(2, math.ceil(math.sqrt(m)))
    acc = step.mapaccum("sim_chunk_acc", m, [0], [0], {"base": base})
    n_x = step.numel_in(0)
    xs, ts = ca.MX.sym("x0", n_x), ca.MX.sym("t", 1, m)
    ps, ns = ca.MX.sym("p", step.sparsity_in(2)), ca.MX.sym("noise", 2, m)
    x_all, y_all = acc(xs, ts, ca.repmat(ps, 1, m), ns)
    starts = ca.horzcat(xs, x_all[:, : m - 1])  # the state at the start of each step
    n_record = loop.n_core if n_shift else loop.n_states
    rec = starts[:n_record, :]
    records = [rec] + ([starts[n_record : n_record + loop.delay_width, :]] if n_shift else [])
    sizes = {g: hi - lo for g, (lo, hi) in CLOSED_LOOP_OUTPUTS.groups.items()}
    row = 0
    for name in recorded_outputs(loop, n_shift):
        records.append(y_all[row : row + sizes[name], :])
        row += sizes[name]
    names = ["states"] + (["applied"] if n_shift else []) + list(recorded_outputs(loop, n_shift))
    rows = [rec[i, :] for i in range(rec.size1())]  # extremes and sums for the divergence monitor
    extremes = ca.horzcat(
        ca.vertcat(*[ca.mmax(r) for r in rows]), ca.vertcat(*[ca.mmin(r) for r in rows]), ca.sum2(rec)
    )
    return ca.Function(
        "sim_chunk",
        [xs, ts, ps, ns],
        [x_all[:, m - 1], *records, extremes],
        ["x0", "t", "p", "noise"],
        ["x_last", *names, "extremes"],
    )


def _chunk_groups(loop: ClosedLoop, n_shift: int) -> list[ChunkGroup]:
    """The record groups of the chunk, in output order, as slices of ``x_k`` and ``y``."""
    n_record = loop.n_core if n_shift else loop.n_states
    groups = [ChunkGroup("states", "x", 0, n_record)]
    if n_shift:
        groups.append(ChunkGroup("applied", "x", n_record, loop.delay_width))
    sizes = {g: hi - lo for g, (lo, hi) in CLOSED_LOOP_OUTPUTS.groups.items()}
    row = 0
    for name in recorded_outputs(loop, n_shift):
        groups.append(ChunkGroup(name, "y", row, sizes[name]))
        row += sizes[name]
    return groups


def _native_chunk(
    loop: ClosedLoop, dt: float, n_shift: int, m: int, recipe: str, folder: str | None
) -> NativeChunk | None:
    """The native driver of the chunk (compiled once, cached on disk), or None if it cannot
    be compiled or loaded (the CasADi chunk is used instead)."""
    groups = _chunk_groups(loop, n_shift)
    n_record = groups[0].width

    def code() -> str:
        return chunk_source(record_step(loop, dt, n_shift), groups, n_record)

    found = compile_source("sim_native", f"native|{DRIVER_DIGEST}|{recipe}", code, NATIVE_FLAGS, folder)
    if isinstance(found, str):
        if found != "no C compiler found":  # the CasADi chunk's fallback warns about that one
            warnings.warn(
                CompilerWarning(f"native chunk: {found}; using the CasADi chunk", found), stacklevel=4
            )
        return None
    n_x = loop.n_core + loop.delay_width * n_shift if n_shift else loop.n_states
    try:
        return load_chunk(found[0], n_x, int(loop.p0.size), groups, n_record, m)
    except OSError as exc:
        warnings.warn(
            CompilerWarning(
                f"native chunk: cannot load ({exc}); using the CasADi chunk", f"cannot load ({exc})"
            ),
            stacklevel=4,
        )
        return None


def _constant(fun: ca.Function) -> Callable[[], ca.Function]:
    return lambda: fun


def _chunk_maker(
    loop: ClosedLoop, dt: float, n_shift: int, m: int, recipe: str, folder: str | None
) -> Callable[[], ca.Function]:
    """``make() -> sim_chunk``: the ``mapaccum`` chunk, compiled (cached under *recipe*).

    It keeps what the chunk is built from, not *loop* itself (the caches stay weak)."""
    parts = SimpleNamespace(
        **{name: getattr(loop, name) for name in ("f_noisy", "core", "outputs", "core_outputs", "options")},
        n_core=loop.n_core,
        n_states=loop.n_states,
        delay_width=loop.delay_width,
        p0=loop.p0,
    )

    def make() -> ca.Function:
        build = lambda: build_chunk(parts, dt, n_shift, m)  # type: ignore[arg-type] # noqa: E731
        return compile_cached("sim_chunk", recipe, build, directory=folder).function

    return make


def single_step(loop: ClosedLoop, dt: float, n_shift: int) -> Callable[[], ca.Function]:
    """``make() -> step``: the single RK4 step of :attr:`.fixed_step.FixedStepSimulator.step`.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    dt : float
        Step [s].
    n_shift : int
        Shift-register length in steps (0: none).

    Returns
    -------
    callable
        A factory, so the single step is built only when first needed.
    """
    f_noisy, core = loop.f_noisy, loop.core  # no reference to the loop: the caches stay weak
    n, w, n_p = loop.n_core, loop.delay_width, loop.p0.size

    def make() -> ca.Function:
        if n_shift == 0:
            return rk4_step(f_noisy, dt)
        xb = ca.SX.sym("x", n + w * n_shift)
        t, p, noise = ca.SX.sym("t"), ca.SX.sym("p", n_p), ca.SX.sym("noise", 2)
        xk, buf = xb[:n], xb[n:]
        applied = buf[0:w]
        _, fresh = core(xk, t, p, noise, applied)
        x_next = rk4_expr(lambda xx, tt: core(xx, tt, p, noise, applied)[0], xk, t, dt)
        return ca.Function(
            "rk4_shift_step",
            [xb, t, p, noise],
            [ca.vertcat(x_next, buf[w:], fresh), ca.vertcat(x_next, applied)],
            ["x", "t", "p", "noise"],
            ["x_next", "y"],
            {"cse": True},
        )

    return make
