"""The compiled fixed-step RK4 simulator of a closed loop: built once, cached, run in chunks.

Chunk
    One RK4 step Function of the closed loop (:func:`~.integrators.rk4_expr`, the one RK4
    of the toolbox), run over ``steps_per_chunk`` steps.  With a C compiler the step's
    generated code runs in the native loop of :mod:`.native_chunk`, which writes every
    record straight into the caller's arrays; without one (or with ``compile=False``) the
    step is ``mapaccum``-ed into a CasADi Function that runs in the virtual machine.  Both
    are the same chunk (tested to the last bit against the compiled ``mapaccum``; the
    ``mapaccum`` Function stays available as :attr:`FixedStepSimulator.chunk`).  The chunk
    *records* sample k of every step: the state ``x_k`` (with a
    shift-register delay: the core states, and the delayed value applied during step k) and
    every closed-loop output at ``(x_k, t_k)``, one record output per group of
    :data:`~.tracking_loop_layouts.CLOSED_LOOP_OUTPUTS` — except the groups that are copies of
    recorded values (the ESO estimate ``z2`` is a state; the applied torque equals the
    commanded one, or the shift register's applied value) or that no result uses (``dvc``);
    :meth:`FixedStepSimulator.signals` adds those as views.  The step itself has two
    outputs, ``x_next`` and the recorded outputs stacked in one vector (every output of the
    step costs a copy per step at each level of a ``mapaccum``, so one stacked output
    instead of one per group saves about half of its recording cost); the chunk takes the
    states from the accumulated ``x_next`` of the step before and splits the stack into the
    groups, once per chunk.  The outputs share their subexpressions with the step's first
    RK4 stage (same point), so the whole result of a run comes out of the compiled code and
    nothing is re-evaluated afterwards.  Row k of each record is sample k; each group is its
    own contiguous array.
Caches
    :func:`fixed_step_simulator` returns the same :class:`FixedStepSimulator` for the same
    closed loop (by identity, or by content: a digest of its serialised Functions), step,
    chunking and delay method, so repeated simulations never rebuild it.  Across processes
    the compiled library is found on disk under the same recipe
    (:func:`~.compiled.compile_cached`) and loaded without building the ``mapaccum``.
Delay
    ``delay_method="shift"`` applies an actuation delay exactly: the signal entering the
    delay, sampled at the start of each step, goes through a shift register of
    ``D = round(delay/dt)`` steps (part of the integrator state, never recorded).
    ``"pade"`` integrates the Padé model ``ClosedLoop.f_noisy`` instead.
"""

from __future__ import annotations

import functools
import hashlib
import math
import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError

from . import chunk_build
from .eso import ESO_STATES
from .evaluate import point
from .native_chunk import NativeChunk
from .tracking_loop import CLOSED_LOOP_OUTPUTS, ClosedLoop

__all__ = [
    "FixedStepSimulator",
    "fixed_step_simulator",
    "loop_digest",
    "initial_state",
    "integrate",
    "clear_cache",
    "point",
    "DELAY_METHODS",
    "DEFAULT_STEPS_PER_CHUNK",
    "NATIVE_STEPS_PER_CHUNK",
]

#: How an actuation delay is represented on the fixed-step path.
DELAY_METHODS = ("shift", "pade")
#: Steps per ``mapaccum`` chunk (fewer when the integrator state is large, see
#: _CHUNK_DOUBLES); 45² so that the ``mapaccum`` nests only two levels deep (base 45), which
#: keeps the copies of the recorded outputs between levels few.
DEFAULT_STEPS_PER_CHUNK = 2025
#: Steps per chunk of the native driver: it has no per-level copies, so the chunks are longer
#: and a run pays the per-chunk Python (monitor, a batch run's metrics) 4 times less often;
#: a batch keeps about 8100 × 40 doubles (2.6 MB) per run in flight.
NATIVE_STEPS_PER_CHUNK = 8100
#: Doubles of integrator state per chunk (bounds the chunk's work memory with long delays).
_CHUNK_DOUBLES = 2_000_000
#: Simulators kept in memory (least recently used beyond are dropped).
_CACHE_SIZE = 32

_SIMULATORS: OrderedDict[tuple[Any, ...], FixedStepSimulator] = OrderedDict()
_DIGESTS: weakref.WeakKeyDictionary[ClosedLoop, str] = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()


def _source_digest() -> str:
    """Digest of the code that builds a chunk (this module and the RK4), part of every recipe."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in ("fixed_step.py", "chunk_build.py", "integrators.py", "native_chunk.py"):
        try:
            h.update((here / name).read_bytes())
        except OSError:  # pragma: no cover - e.g. a zip import: fall back on the module name
            h.update(name.encode())
    return h.hexdigest()


_BUILDER = _source_digest()


def loop_digest(loop: ClosedLoop) -> str:
    """Content digest of a closed loop (its serialised Functions), cached per loop object.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.

    Returns
    -------
    str
        Hex SHA-256; equal for two loops built from the same model, gains structure and options.
    """
    with _LOCK:
        found = _DIGESTS.get(loop)
    if found is not None:
        return found
    h = hashlib.sha256()
    for fun in (loop.f_noisy, loop.core, loop.outputs, loop.core_outputs):
        h.update(fun.serialize().encode())
    h.update(repr((loop.n_core, loop.n_states, loop.p0.size, loop.delay_width)).encode())
    digest = h.hexdigest()
    with _LOCK:
        _DIGESTS[loop] = digest
    return digest


@dataclass(frozen=True, eq=False)
class FixedStepSimulator:
    """A compiled chunk of fixed RK4 steps of one closed loop.

    The chunk — as the CasADi Function :attr:`chunk`, or the native driver :attr:`native`
    with the same inputs and outputs — is
    ``sim_chunk(x0, t[1×M], p, noise[2×M]) -> (x_last, <group>[size×M]..., extremes)``:
    the integrator state after the chunk, per record group (:attr:`groups`) the values of
    each step's starting sample (module docstring), and ``extremes[n_record×3]``: the
    maximum, minimum and sum over the chunk of each recorded state (the divergence
    monitor's bounds without a pass over the samples in Python; a NaN shows in the sum).
    :meth:`evaluator` runs whichever is there.

    Attributes
    ----------
    dt : float
        Step [s].
    steps_per_chunk : int
        M.
    n_shift : int
        Delay in steps (0: no shift register).
    n_record : int
        States recorded per sample (the closed loop's states; the core states with a shift register).
    delay_width : int
        Columns of the applied delayed value in the record (0 without a shift register).
    n_state : int
        Size of the integrator state (states, plus the shift register).
    n_parameters : int
        Size of the parameter vector.
    compiled : bool
        Native code (False: CasADi VM).
    compile_seconds : float
        Time to build or load the chunk.
    key : str
        The content key of the simulator (closed loop digest, step, chunking, delay).
    outputs : tuple of str
        The output groups recorded by the chunk.
    z2_columns : slice
        Columns of the ESO estimate z2 among the recorded states.
    tau_applied : str
        Record group that holds the applied torque (``"tau_applied"`` when recorded).
    native : NativeChunk or None
        The native driver (None: the CasADi chunk runs).
    """

    dt: float
    steps_per_chunk: int
    n_shift: int
    n_record: int
    delay_width: int
    n_state: int
    n_parameters: int
    compiled: bool
    compile_seconds: float
    key: str
    outputs: tuple[str, ...]
    z2_columns: slice
    tau_applied: str
    native: NativeChunk | None
    _make_chunk: Callable[[], ca.Function] = field(repr=False)
    _make_step: Callable[[], ca.Function] = field(repr=False)
    _mapped: dict[tuple[int, int], ca.Function] = field(default_factory=dict, repr=False)

    @cached_property
    def chunk(self) -> ca.Function:
        """The chunk as a CasADi Function (built, or loaded compiled, on first use when the
        native driver runs the simulations)."""
        return self._make_chunk()

    def evaluator(self, runs: int = 1) -> Callable[..., None]:
        """``run(x0, times, p, noise, x_last, records, extremes, steps=None)``: *runs* chunks
        side by side (the native driver runs only *steps* ≤ M steps when given; the CasADi
        chunk always runs M).

        The native driver when there is one (:mod:`.native_chunk`), else the CasADi chunk
        (:attr:`chunk`, or :meth:`mapped` for several runs) on the same arrays, zero copy.

        Parameters
        ----------
        runs : int
            Runs per call (R): ``x0``/``x_last`` hold ``n_state·R`` numbers, ``p``
            ``n_parameters·R``, ``noise`` ``2·M·R``, each record group ``width·M·R``,
            ``extremes`` ``3·n_record·R``; ``times`` (M) is shared.

        Returns
        -------
        callable
            It writes into the arrays it is given (no allocation per call).
        """
        native = self.native
        if native is not None:
            return functools.partial(native, runs)
        buf, evaluate = (self.chunk if runs == 1 else self.mapped(runs)).buffer()

        def run_casadi(
            x0: np.ndarray,
            times: np.ndarray,
            p: np.ndarray,
            noise: np.ndarray,
            x_last: np.ndarray,
            records: list[np.ndarray],
            extremes: np.ndarray,
            steps: int | None = None,
        ) -> None:
            for i, a in enumerate((x0, times, p, noise)):
                point(buf.set_arg, i, a)
            point(buf.set_res, 0, x_last)
            for i, r in enumerate(records):
                point(buf.set_res, i + 1, r)
            point(buf.set_res, len(records) + 1, extremes)
            evaluate()

        return run_casadi

    @property
    def groups(self) -> tuple[tuple[str, int], ...]:
        """Record groups in chunk-output order: ``states``, ``applied`` (shift register only),
        then every group of :data:`~.tracking_loop_layouts.CLOSED_LOOP_OUTPUTS`, with their sizes."""
        head = [("states", self.n_record)] + ([("applied", self.delay_width)] if self.delay_width else [])
        sizes = {g: hi - lo for g, (lo, hi) in CLOSED_LOOP_OUTPUTS.groups.items()}
        return tuple(head + [(g, sizes[g]) for g in self.outputs])

    def signals(self, record: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """*record* plus the groups not recorded, as views (``z2``, ``tau_applied``).

        Parameters
        ----------
        record : dict
            Group -> rows, as from :func:`integrate`.

        Returns
        -------
        dict
            Every group of :data:`~.tracking_loop_layouts.CLOSED_LOOP_OUTPUTS` except ``dvc``, plus
            ``states`` (and ``applied``).
        """
        out = dict(record)
        out["z2"] = record["states"][:, self.z2_columns]
        out["tau_applied"] = record[self.tau_applied]
        return out

    @cached_property
    def step(self) -> ca.Function:
        """The single RK4 step ``(x, t, p, noise) -> x_next`` (shift register: ``(x_next, y)``)."""
        return self._make_step()

    def mapped(self, runs: int, threads: int = 1) -> ca.Function:
        """The chunk mapped over *runs* parameter sets (CasADi ``map``; times shared).

        Parameters
        ----------
        runs : int
            Runs per call: ``x0`` is ``n_state × runs``, ``p`` is ``n_p × runs``, ``noise``
            ``2 × (M·runs)``; outputs likewise side by side.
        threads : int
            Threads of the ``"thread"`` map (1: serial).

        Returns
        -------
        casadi.Function
            One call runs the chunk for every parameter set.
        """
        key = (int(runs), int(threads))
        with _LOCK:
            fun = self._mapped.get(key)
            if fun is None:
                mode = "thread" if threads > 1 else "serial"
                opts = {"max_num_threads": int(threads)} if threads > 1 else {}
                fun = self.chunk.map(f"sim_chunk_x{runs}", mode, int(runs), [1], [], opts)
                self._mapped[key] = fun
        return fun


def fixed_step_simulator(
    loop: ClosedLoop,
    dt: float = 1e-3,
    delay_method: str = "shift",
    compile: bool = True,
    steps_per_chunk: int | None = None,
    cache_directory: str | Path | None = None,
) -> FixedStepSimulator:
    """The chunked RK4 simulator of *loop* (built and compiled once, then cached).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    dt : float
        Step [s].
    delay_method : {"shift", "pade"}
        How an actuation delay is represented (module docstring).
    compile : bool
        Compile to native code (default) or run in the CasADi VM.
    steps_per_chunk : int, optional
        Steps per chunk (default :data:`NATIVE_STEPS_PER_CHUNK` for the native driver, else
        :data:`DEFAULT_STEPS_PER_CHUNK`, fewer when the shift register is long).
    cache_directory : path-like, optional
        Folder of the compiled libraries (default :func:`~.compiled.cache_dir`).

    Returns
    -------
    FixedStepSimulator
        The same simulator for the same loop, step and options (a cache keyed on their
        content).
    """
    dt, n_shift, n_x = _state_size(loop, dt, delay_method, steps_per_chunk)
    digest = loop_digest(loop)
    folder = None if cache_directory is None else str(Path(cache_directory).resolve())
    key = (digest, repr(dt), delay_method, n_shift, steps_per_chunk, bool(compile), folder)
    with _LOCK:
        found = _SIMULATORS.get(key)
        if found is not None:
            _SIMULATORS.move_to_end(key)
            return found
    recipe = f"{_BUILDER}|{digest}|dt={dt!r}|shift={n_shift}"
    steps = (
        int(steps_per_chunk or NATIVE_STEPS_PER_CHUNK),
        int(steps_per_chunk or min(DEFAULT_STEPS_PER_CHUNK, max(100, _CHUNK_DOUBLES // n_x))),
    )
    start = time.perf_counter()
    native, make_chunk, compiled, m, recipe = chunk_build.chunks(
        loop, dt, n_shift, steps, recipe, folder, compile
    )
    seconds = time.perf_counter() - start
    sim = FixedStepSimulator(
        dt=dt,
        steps_per_chunk=m,
        n_shift=n_shift,
        n_record=loop.n_core if n_shift else loop.n_states,
        delay_width=loop.delay_width if n_shift else 0,
        n_state=n_x,
        n_parameters=int(loop.p0.size),
        compiled=compiled,
        compile_seconds=seconds,
        native=native,
        _make_chunk=make_chunk,
        key=hashlib.sha256(recipe.encode()).hexdigest()[:16],
        outputs=chunk_build.recorded_outputs(loop, n_shift),
        z2_columns=_z2_columns(loop),
        tau_applied=chunk_build.applied_torque_source(loop, n_shift),
        _make_step=chunk_build.single_step(loop, dt, n_shift),
    )
    with _LOCK:
        _SIMULATORS[key] = sim
        while len(_SIMULATORS) > _CACHE_SIZE:
            _SIMULATORS.popitem(last=False)
    return sim


def _state_size(
    loop: ClosedLoop, dt: float, delay_method: str, steps_per_chunk: int | None
) -> tuple[float, int, int]:
    """Checked arguments of :func:`fixed_step_simulator`: ``(dt, n_shift, n_x)``, the step,
    the length of the delay's shift register (0: none) and the simulated state's size."""
    if delay_method not in DELAY_METHODS:
        raise ModelError(f"delay_method must be one of {', '.join(DELAY_METHODS)}, got {delay_method!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ModelError(f"dt must be a finite number > 0, got {dt!r}")
    dt = float(dt)
    n_shift = 0
    if loop.options.delay > 0 and delay_method == "shift":
        n_shift = max(1, int(round(loop.options.delay / dt)))
    n_x = loop.n_core + loop.delay_width * n_shift if n_shift else loop.n_states
    if steps_per_chunk is not None and int(steps_per_chunk) < 1:
        raise ModelError(f"steps_per_chunk must be >= 1, got {steps_per_chunk!r}")
    return dt, n_shift, n_x


def _z2_columns(loop: ClosedLoop) -> slice:
    cols = [loop.states.index(name) for name in ESO_STATES.group("z2").names]
    if cols != list(range(cols[0], cols[-1] + 1)):  # pragma: no cover - the layout keeps groups together
        raise ModelError("the ESO estimate z2 is not contiguous in the closed-loop state")
    return slice(cols[0], cols[-1] + 1)


def clear_cache() -> None:
    """Forget the simulators kept in memory (the compiled libraries on disk stay).

    The next :func:`fixed_step_simulator` call builds (or loads) its simulator again, e.g.
    after the compiler's availability changed, or to time a cold start.
    """
    with _LOCK:
        _SIMULATORS.clear()


def initial_state(loop: ClosedLoop, sim: FixedStepSimulator, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The integrator state at ``t0``: *x0*, or its core plus a shift register full of the
    initial delayed value (constant history before ``t0``).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop *sim* was built for.
    sim : FixedStepSimulator
        The simulator.
    x0 : ndarray
        Closed-loop initial state (``loop.n_states``).
    p : ndarray
        Parameter vector.

    Returns
    -------
    ndarray
        ``sim.n_state`` numbers.
    """
    if not sim.n_shift:
        return np.array(x0, dtype=float)
    history = np.tile(loop.delayed_output(x0, loop.t0, p), sim.n_shift)
    return np.concatenate([np.asarray(x0, dtype=float)[: loop.n_core], history])


def _bound(
    sim: FixedStepSimulator,
    x: np.ndarray,
    x_next: np.ndarray,
    times: np.ndarray,
    p: np.ndarray,
    nz: np.ndarray,
    buffers: list[np.ndarray],
    extremes: np.ndarray,
    n_samples: int,
) -> Callable[[int, int], None]:
    """``run(k0, odd)``: the chunk from sample *k0* on these arrays (records and times whole
    runs, rows from *k0*); the state is read from *x* and written to *x_next*, or the other
    way round when *odd*.  The native driver gets addresses computed by offsets, and runs
    the last chunk only up to sample ``n_samples − 1``."""
    native = sim.native
    if native is None:
        run = sim.evaluator()
        states = (x, x_next)

        def run_casadi(k0: int, odd: int) -> None:
            m = sim.steps_per_chunk
            rows = [b[k0 : k0 + m] for b in buffers]
            run(states[odd], times[k0 : k0 + m], p, nz, states[1 - odd], rows, extremes)

        return run_casadi
    native.check(1, x, times, p, nz, x_next, buffers, extremes)  # once: the chunks are offsets into these
    addresses = (x.ctypes.data, x_next.ctypes.data)
    t_at, p_at, nz_at, ext_at = times.ctypes.data, p.ctypes.data, nz.ctypes.data, extremes.ctypes.data
    bases = [(b.ctypes.data, b.strides[0]) for b in buffers]
    pointers = native.pointers(len(buffers))

    def run_native(k0: int, odd: int) -> None:
        for i, (base, stride) in enumerate(bases):
            pointers[i] = base + k0 * stride
        steps = min(native.steps, n_samples - k0)  # the last chunk stops at the end of the run
        native.at(1, steps, addresses[odd], t_at + 8 * k0, p_at, nz_at, addresses[1 - odd], pointers, ext_at)

    return run_native


def integrate(
    sim: FixedStepSimulator,
    x_start: np.ndarray,
    p: np.ndarray,
    n_samples: int,
    t0: float,
    noise: tuple[float, np.random.Generator] | None = None,
    on_chunk: Callable[[np.ndarray, dict[str, np.ndarray], np.ndarray | None], None] | None = None,
) -> dict[str, np.ndarray]:
    """Run *sim* for ``n_samples − 1`` steps from *x_start*; returns the record by group.

    Parameters
    ----------
    sim : FixedStepSimulator
        The simulator.
    x_start : ndarray
        Integrator state at *t0* (:func:`initial_state`).
    p : ndarray
        Parameter vector.
    n_samples : int
        Samples of the run (steps + 1); the limit check is the caller's.
    t0 : float
        Time of sample 0.
    noise : (level, Generator), optional
        Measurement noise: each step's factors ``U(−level, level)`` are drawn from the
        generator in step order (the same sequence whatever the chunking); sample N has none.
    on_chunk : callable, optional
        ``on_chunk(times, record, extremes)`` after each chunk with the new samples and the
        chunk's state extremes (``(3, n_record)``: max, min, sum; ``None`` for a last chunk
        that runs past the end) — the divergence monitor; it may raise to stop the run.

    Returns
    -------
    dict
        Every signal group (:meth:`FixedStepSimulator.signals`) -> array (n_samples, size);
        row k = sample k.
    """
    m, dt = sim.steps_per_chunk, sim.dt
    n_chunks = -(-n_samples // m)
    total = n_chunks * m
    rec = {name: np.empty((total, size)) for name, size in sim.groups}
    buffers = list(rec.values())
    times = t0 + dt * np.arange(total, dtype=float)
    nz = np.zeros((m, 2))
    x, x_next = np.array(x_start, dtype=float), np.empty(sim.n_state)
    p = np.ascontiguousarray(p, dtype=float)
    n_steps = n_samples - 1
    extremes = np.zeros((3, sim.n_record))
    run = _bound(sim, x, x_next, times, p, nz, buffers, extremes, n_samples)
    for c in range(n_chunks):
        k0 = c * m
        if noise is not None:
            valid = max(0, min(m, n_steps - k0))
            nz[:valid] = noise[1].uniform(-noise[0], noise[0], size=(valid, 2))
            nz[valid:] = 0.0
        run(k0, c % 2)
        if on_chunk is not None:
            k1 = min(k0 + m, n_samples)
            on_chunk(
                times[k0:k1], {name: b[k0:k1] for name, b in rec.items()}, extremes if k1 == k0 + m else None
            )
    return sim.signals({name: b[:n_samples] for name, b in rec.items()})
