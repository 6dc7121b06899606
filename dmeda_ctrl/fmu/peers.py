"""The master's per-step cost beside a hand-written FMPy loop and libcosim, on the same systems.

Systems (FMI 2.0 Co-Simulation FMUs only, so every engine runs the same binaries):

- ``robot``: the toolbox's plant FMU and DME-DA controller FMU (both exported with the
  communication step as their fixed step), start y = −2 m, v = 0.5 m/s, ω = 0.25 rad/s;
- ``chain``: VanDerPol → Feedthrough → Feedthrough of the Modelica Reference FMUs (built
  FMI 2 FMUs in the folder *reference_fmus* or ``$DMEDA_BENCH_REFERENCE_FMUS``; without
  them the case is left out with the reason).

Engines:

- ``dmeda``: :class:`~dmeda_ctrl.fmu.system.System` (Jacobi, direct feedthrough resolved
  within the step, the default recording);
- ``fmpy_loop``: the same algorithm written by hand over FMPy's ``FMU2Slave`` low-level
  calls: per FMU and step one ``fmi2SetReal`` of its connected inputs, one ``fmi2GetReal``
  of the outputs the master reads (connected + Real), one ``fmi2DoStep``; ctypes arrays
  prepared once; the connected values are cross-checked against ``dmeda``;
- ``libcosim``: DNV's libcosim through ``libcosimpy`` (its fixed-step algorithm, worker
  threads on, no observer) when importable, else left out with the reason.

Times are CPU seconds of the stepping loop (``time.process_time``, all threads), best of
*repeats* interleaved rounds; wall-clock µs/step beside.

The result CSV: its CPU time when written after the run, and what writing it while stepping
(a writer thread, :meth:`System.run` with ``csv=``) adds to the run's wall and CPU time,
medians of pairs with and without it interleaved with the rounds (:func:`stream_cost`),
beside the machine's load average.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import math
import os
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .blocks import FMUBlock
from .csvwrite import formatter_status
from .parallel import thread_control
from .system import System, SystemOptions

__all__ = [
    "PeerSystem",
    "robot_system",
    "chain_system",
    "run_dmeda",
    "stream_cost",
    "sibling_slowdown",
    "thread_control",
    "run_fmpy",
    "run_libcosim",
    "peer_benchmark",
]


@dataclass(frozen=True)
class PeerSystem:
    """FMUs (in dependency order), connections and start values of one benchmark system.

    Attributes
    ----------
    name : str
    fmus : dict
        Instance name -> FMI 2 CS ``.fmu`` path.
    connections : tuple of (str, str)
        ``("instance.output", "instance.input")``.
    start : dict
        ``"instance.variable"`` -> start value (Real).
    """

    name: str
    fmus: Mapping[str, Path]
    connections: tuple[tuple[str, str], ...]
    start: Mapping[str, float] = field(default_factory=dict)


def robot_system(folder: Path, step: float, reference: str = "circle") -> PeerSystem:
    """Export the plant and DME-DA controller as FMI 2 CS FMUs into *folder* and connect them.

    Parameters
    ----------
    folder : path
        Where the FMUs are written.
    step : float
        Communication step = the FMUs' fixed step [s].
    reference : str
        Reference of the controller.

    Returns
    -------
    PeerSystem
        The two FMUs, their connections and start values.
    """
    from .export import export_controller_fmu, export_plant_fmu

    plant = export_plant_fmu(Path(folder) / "plant.fmu", fmi=2, interface="cs", fixed_step=step).path
    ctrl = export_controller_fmu(
        Path(folder) / "ctrl.fmu", reference=reference, fmi=2, interface="cs", fixed_step=step
    ).path
    states = ("x", "y", "theta", "v", "omega")
    conns = tuple((f"plant.{n}", f"ctrl.{n}") for n in states)
    conns += tuple((f"ctrl.{n}", f"plant.{n}") for n in ("tau_r", "tau_l"))
    start = {"plant.y": -2.0, "plant.v": 0.5, "plant.omega": 0.25}
    return PeerSystem("robot", {"plant": Path(plant), "ctrl": Path(ctrl)}, conns, start)


def chain_system(reference_fmus: str | os.PathLike[str] | None = None) -> PeerSystem | str:
    """VanDerPol → Feedthrough → Feedthrough, or the reason it cannot be built.

    Parameters
    ----------
    reference_fmus : path, optional
        Folder with the built FMI 2 ``VanDerPol.fmu`` and ``Feedthrough.fmu`` (default
        ``$DMEDA_BENCH_REFERENCE_FMUS``).

    Returns
    -------
    PeerSystem or str
        The system, or why it is left out.
    """
    where = reference_fmus or os.environ.get("DMEDA_BENCH_REFERENCE_FMUS")
    if not where:
        return "no Reference FMUs: set DMEDA_BENCH_REFERENCE_FMUS to a folder of built FMI 2 Reference FMUs"
    folder = Path(where)
    vdp, ft = folder / "VanDerPol.fmu", folder / "Feedthrough.fmu"
    missing = [p.name for p in (vdp, ft) if not p.is_file()]
    if missing:
        return f"no Reference FMUs: {', '.join(missing)} not in {folder}"
    conns = (
        ("vdp.x0", "ft1.Float64_continuous_input"),
        ("ft1.Float64_continuous_output", "ft2.Float64_continuous_input"),
    )
    return PeerSystem("chain", {"vdp": vdp, "ft1": ft, "ft2": ft}, conns)


def _timed(fn: Any, steps: int) -> dict[str, Any]:
    began, cpu = time.perf_counter(), time.process_time()
    out = fn()
    cpu, wall = time.process_time() - cpu, time.perf_counter() - began
    return {"cpu_seconds": cpu, "wall_seconds": wall, "steps": steps, "values": out}


def run_dmeda(
    spec: PeerSystem, duration: float, step: float, csv: Path | None = None, stream: Path | None = None
) -> dict[str, Any]:
    """The system in a :class:`~dmeda_ctrl.fmu.system.System` (CPU time of its stepping loop).

    Parameters
    ----------
    spec : PeerSystem
    duration, step : float
        Simulated time and communication step [s].
    csv : path, optional
        Also write the recorded result there after the run (:meth:`SystemResult.to_csv`) and
        time it (the least CPU time of three writes).
    stream : path, optional
        Write the CSV while stepping (``System.run(csv=stream)``, the writer thread).

    Returns
    -------
    dict
        ``cpu_seconds``, ``wall_seconds`` (the stepping loop; CPU of all threads),
        ``run_cpu_seconds``, ``run_wall_seconds`` (the whole :meth:`System.run`, the CSV's
        rename included), ``steps``, ``values`` (connected sources' histories); with *csv*
        ``csv_cpu_seconds``, ``csv_columns`` and ``csv_rows``; with *stream* ``stream``
        (the writer's facts, ``meta["csv"]``).
    """
    blocks = [FMUBlock(n, p, interface="CS") for n, p in spec.fmus.items()]
    with System(blocks, spec.connections, start=dict(spec.start), options=SystemOptions()) as s:
        began, cpu = time.perf_counter(), time.process_time()
        res = s.run(duration, step, csv=stream)
        run_cpu, run_wall = time.process_time() - cpu, time.perf_counter() - began
    sources = sorted({src for src, _ in spec.connections})
    out = {
        "cpu_seconds": res.meta["loop_cpu_seconds"],
        "wall_seconds": res.meta["loop_seconds"],
        "run_cpu_seconds": run_cpu,
        "run_wall_seconds": run_wall,
        "steps": res.meta["steps"],
        "values": {n: res.outputs[n] for n in sources},
    }
    if stream is not None:
        out["stream"] = res.meta["csv"]
    if csv is not None:  # the least CPU time of three writes (one costs about a millisecond)
        best = float("inf")
        for _ in range(3):
            cpu = time.process_time()
            res.to_csv(csv)
            best = min(best, time.process_time() - cpu)
        out["csv_cpu_seconds"] = best
        out["csv_columns"] = len(res.columns())
        out["csv_rows"] = int(res.time.size)
    return out


def stream_cost(
    spec: PeerSystem, duration: float, step: float, csv: Path, pairs: int = 3
) -> list[dict[str, float]]:
    """What writing the CSV while stepping adds, from *pairs* runs with and without it, interleaved.

    Each pair runs the system without a result file and with ``--csv`` streamed (the order
    alternating between pairs).  The time the CSV adds is the streamed run's stepping loop over
    the plain one's, plus the stream's opening (the temporary, the header, the writer's start)
    and its closing (the rows left, the rename): everything between the FMUs' set-up and the
    renamed file that the CSV costs, without the set-up's own scatter (instantiating the FMUs
    varies by more than the loop takes).  The CSV is removed before each pair: replacing an
    existing file by a rename makes ext4 write the new one out first (``auto_da_alloc``),
    milliseconds that any writer of that file pays.

    Parameters
    ----------
    spec : PeerSystem
    duration, step : float
        Simulated time and communication step [s].
    csv : path
        The streamed CSV (overwritten by every run).
    pairs : int
        Runs of each kind.

    Returns
    -------
    list of dict
        Per pair: ``added_wall_fraction`` (the wall time the CSV adds, as above, over the plain
        loop's), ``loop_slowdown_fraction`` (the streamed loop over the plain one, minus 1),
        ``open_ms`` and ``close_ms`` (the stream's opening and closing), ``tail_rows`` (rows the
        closing thread formatted), ``added_run_wall_fraction`` (the whole runs' difference: the
        set-up's scatter included), ``added_cpu_fraction`` (CPU time of all threads the CSV adds
        over the loop's CPU time), ``writer_cpu_fraction`` (the writer thread's CPU time over
        the loop's) and ``control_speedup`` (two threads hashing against one, just before:
        about 2 when a second core was free, about 1 when it was not).
    """
    out = []
    data = bytes(4 * 2**20)
    for i in range(max(1, int(pairs))):
        one, two = thread_control(data)
        kinds = (None, csv) if i % 2 == 0 else (csv, None)
        # a new file each time: renaming over an existing one makes ext4 flush it first
        # (auto_da_alloc, milliseconds), a cost of the file system, not of the recording
        csv.unlink(missing_ok=True)
        runs = {k: run_dmeda(spec, duration, step, stream=k) for k in kinds}
        plain, streamed = runs[None], runs[csv]
        facts, loop = streamed["stream"], plain["wall_seconds"]
        fixed = facts["open_seconds"] + facts["close_wait_seconds"]
        out.append(
            {
                "added_wall_fraction": (streamed["wall_seconds"] - loop + fixed) / loop,
                "loop_slowdown_fraction": streamed["wall_seconds"] / loop - 1.0,
                "open_ms": 1e3 * facts["open_seconds"],
                "close_ms": 1e3 * facts["close_wait_seconds"],
                "tail_rows": float(facts["tail_rows"]),
                "added_run_wall_fraction": (streamed["run_wall_seconds"] - plain["run_wall_seconds"]) / loop,
                "added_cpu_fraction": (streamed["run_cpu_seconds"] - plain["run_cpu_seconds"])
                / plain["cpu_seconds"],
                "writer_cpu_fraction": facts["writer_cpu_seconds"] / plain["cpu_seconds"],
                "control_speedup": one / two,
            }
        )
    return out


def sibling_slowdown(spec: PeerSystem, duration: float, step: float, runs: int = 3) -> float:
    """How much an unrelated busy thread on the other core slows dmeda's stepping loop.

    The loop's wall time with a thread hashing beside it (``hashlib`` releases the GIL: it
    only competes for the hardware) over the loop alone, least of *runs* each, minus 1: the
    part of :func:`stream_cost`'s ``loop_slowdown_fraction`` that any work on the second core
    would cost (on a virtual machine whose two CPUs share a physical core, not small).

    Parameters
    ----------
    spec : PeerSystem
    duration, step : float
        Simulated time and communication step [s].
    runs : int
        Runs of each kind (interleaved).

    Returns
    -------
    float
        The slowdown fraction (0: none).
    """
    data, busy = bytes(8 * 2**20), threading.Event()

    def hashing() -> None:
        while busy.is_set():
            hashlib.sha256(data).digest()

    alone, beside = float("inf"), float("inf")
    for _ in range(max(1, int(runs))):
        alone = min(alone, run_dmeda(spec, duration, step)["wall_seconds"])
        busy.set()
        other = threading.Thread(target=hashing, daemon=True)
        other.start()
        try:
            beside = min(beside, run_dmeda(spec, duration, step)["wall_seconds"])
        finally:
            busy.clear()
            other.join()
    return beside / alone - 1.0


class _HandFMU:
    """One FMPy ``FMU2Slave`` with its value references and ctypes buffers prepared once."""

    def __init__(self, name: str, path: Path, inputs: list[str], t0: float, start: dict[str, float]) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=t0)
        for n, value in start.items():
            self.fmu.setReal([self.vars[n].valueReference], [value])
        self.inputs = inputs
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        # as the master: an output without declared dependencies is sampled (no feedthrough)
        self.feedthrough = any(
            u.dependencies is not None and any(d.name in inputs for d in u.dependencies) for u in md.outputs
        )
        self.vr_in = (ctypes.c_uint32 * len(inputs))(*[self.vars[n].valueReference for n in inputs])
        self.vr_out = (ctypes.c_uint32 * len(self.outputs))(
            *[self.vars[n].valueReference for n in self.outputs]
        )
        self.val_in, self.val_out = (ctypes.c_double * len(inputs))(), (ctypes.c_double * len(self.outputs))()
        self.inp, self.out = np.ctypeslib.as_array(self.val_in), np.ctypeslib.as_array(self.val_out)

    def close(self) -> None:
        import shutil

        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def run_fmpy(spec: PeerSystem, duration: float, step: float) -> dict[str, Any]:
    """The same algorithm as the master, by hand over FMPy's ``FMU2Slave`` calls.

    Per step: the direct-feedthrough FMUs in dependency order (inputs copied in, set, outputs
    read), the others' inputs set, every FMU ``doStep`` and the non-feedthrough ones read.

    Parameters
    ----------
    spec : PeerSystem
    duration, step : float
        Simulated time and communication step [s].

    Returns
    -------
    dict
        ``cpu_seconds``, ``wall_seconds``, ``steps``, ``values`` (connected sources' histories).
    """
    n = int(math.ceil(duration / step - 1e-9))
    inputs: dict[str, list[str]] = {name: [] for name in spec.fmus}
    for _, dst in spec.connections:
        inst, var = dst.split(".", 1)
        inputs[inst].append(var)
    starts: dict[str, dict[str, float]] = {name: {} for name in spec.fmus}
    for key, value in spec.start.items():
        inst, var = key.split(".", 1)
        starts[inst][var] = value
    fmus = {name: _HandFMU(name, p, inputs[name], 0.0, starts[name]) for name, p in spec.fmus.items()}
    try:
        return _hand_run(spec, fmus, n, step)
    finally:
        for f in fmus.values():
            f.close()


def _hand_run(spec: PeerSystem, fmus: dict[str, _HandFMU], n: int, step: float) -> dict[str, Any]:
    copies: dict[str, list[tuple[np.ndarray, int, np.ndarray, int]]] = {name: [] for name in fmus}
    for src, dst in spec.connections:
        si, sv = src.split(".", 1)
        ti, tv = dst.split(".", 1)
        s, d = fmus[si], fmus[ti]
        copies[ti].append((d.inp, d.inputs.index(tv), s.out, s.outputs.index(sv)))
    for f in fmus.values():
        f.fmu.enterInitializationMode()
        f.fmu.exitInitializationMode()
        f.fmu.fmi2GetReal(f.fmu.component, f.vr_out, len(f.outputs), f.val_out)

    def calls(f: _HandFMU) -> tuple[Any, ...]:
        c, m = f.fmu.component, f.fmu
        return (
            c,
            m.fmi2SetReal,
            f.vr_in,
            len(f.inputs),
            f.val_in,
            m.fmi2GetReal,
            f.vr_out,
            len(f.outputs),
            f.val_out,
        )

    ft = [(calls(f), copies[k]) for k, f in fmus.items() if f.feedthrough]
    rest = [(calls(f), copies[k]) for k, f in fmus.items() if not f.feedthrough and f.inputs]
    steppers = [(calls(f), f.fmu.fmi2DoStep, not f.feedthrough) for f in fmus.values()]
    sources = sorted({src for src, _ in spec.connections})
    cols = []
    for src in sources:
        inst, var = src.split(".", 1)
        cols.append((fmus[inst].out, fmus[inst].outputs.index(var)))
    rec = np.empty((n + 1, len(cols)))

    def loop() -> None:
        for k in range(n + 1):
            for (c, set_real, vi, ni, xi, get_real, vo, no, xo), cps in ft:
                for d, di, src, si in cps:
                    d[di] = src[si]
                set_real(c, vi, ni, xi)
                get_real(c, vo, no, xo)
            for (c, set_real, vi, ni, xi, _, _, _, _), cps in rest:
                for d, di, src, si in cps:
                    d[di] = src[si]
                set_real(c, vi, ni, xi)
            for j, (arr, i) in enumerate(cols):
                rec[k, j] = arr[i]
            if k == n:
                break
            t = k * step
            for (c, _, _, _, _, get_real, vo, no, xo), do_step, read in steppers:
                do_step(c, t, step, 1)
                if read:
                    get_real(c, vo, no, xo)

    out = _timed(loop, n)
    out["values"] = {s: rec[:, j].copy() for j, s in enumerate(sources)}
    return out


def run_libcosim(spec: PeerSystem, duration: float, step: float) -> dict[str, Any]:
    """The system in libcosim (``libcosimpy``): its fixed-step algorithm, no observer.

    Parameters
    ----------
    spec : PeerSystem
    duration, step : float
        Simulated time and communication step [s].

    Returns
    -------
    dict
        ``cpu_seconds``, ``wall_seconds``, ``steps``.

    Raises
    ------
    ImportError
        ``libcosimpy`` is not installed.
    """
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.FATAL)
    with _native_stdout_to_stderr():  # libcosim logs on stdout: keep `--json` one object
        return _libcosim_run(spec, duration, step, CosimExecution, CosimLocalSlave, read_model_description)


@contextlib.contextmanager
def _native_stdout_to_stderr() -> Iterator[None]:
    """Within the block, what native code writes on file descriptor 1 goes to descriptor 2."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _libcosim_run(
    spec: PeerSystem, duration: float, step: float, execution: Any, local_slave: Any, model_description: Any
) -> dict[str, Any]:
    """The body of :func:`run_libcosim` (libcosimpy's classes passed in)."""
    CosimExecution, CosimLocalSlave, read_model_description = execution, local_slave, model_description
    n = int(math.ceil(duration / step - 1e-9))
    ex = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
    index, slaves, vrs = {}, [], {}
    for name, path in spec.fmus.items():
        slave = CosimLocalSlave(fmu_path=str(path), instance_name=name)
        slaves.append(slave)
        index[name] = ex.add_local_slave(local_slave=slave)
        vrs[name] = {v.name: v.valueReference for v in read_model_description(str(path)).modelVariables}
    for src, dst in spec.connections:
        si, sv = src.split(".", 1)
        ti, tv = dst.split(".", 1)
        ex.connect_real_variables(index[si], vrs[si][sv], index[ti], vrs[ti][tv])
    for key, value in spec.start.items():
        inst, var = key.split(".", 1)
        ex.real_initial_value(index[inst], vrs[inst][var], float(value))
    ok = _timed(lambda: ex.step(step_count=n), n)
    if not ok["values"]:
        raise RuntimeError(f"libcosim failed to step the {spec.name} system")
    ok["values"] = None
    del slaves
    return ok


def _libcosim_missing() -> str | None:
    try:
        import libcosimpy  # noqa: F401
    except ImportError as exc:
        return f"libcosimpy is not importable ({exc}); pip install libcosimpy"
    return None


def peer_benchmark(
    folder: Path,
    duration: float = 2.0,
    step: float = 1e-3,
    repeats: int = 3,
    reference_fmus: str | os.PathLike[str] | None = None,
    stream_duration: float | None = None,
) -> dict[str, Any]:
    """µs per communication step of dmeda, the FMPy hand loop and libcosim on both systems.

    Parameters
    ----------
    folder : path
        Scratch folder for the exported robot FMUs.
    duration, step : float
        Simulated time and communication step [s].
    repeats : int
        Interleaved rounds; the least CPU time per engine is reported.
    reference_fmus : path, optional
        Folder of built FMI 2 Reference FMUs (see :func:`chain_system`).
    stream_duration : float, optional
        Simulated time of the runs that measure the CSV written while stepping (default
        *duration*; ``dmeda bench fmu`` uses 10 s: a file's opening and closing cost a fixed
        0.3-0.5 ms, which a 5 s run's 2 ms of stepping would mostly measure).

    Returns
    -------
    dict
        Per system: ``us_per_step`` and ``wall_us_per_step`` per engine, ``ratio_to_libcosim``,
        ``csv_fraction_of_stepping`` (CPU time of writing dmeda's result as CSV after the run,
        atomically, over its stepping loop's), ``csv_columns`` and ``csv_values_per_second``;
        the CSV written while stepping (:func:`stream_cost` over ``csv_stream_duration``, medians
        over ``csv_stream_pairs`` interleaved pairs, three per round):
        ``csv_stream_added_wall_fraction`` (the target ≤ 0.2; its range beside) and the other
        keys of :func:`stream_cost` with the prefix ``csv_stream_``;
        ``csv_stream_sibling_slowdown_fraction`` (:func:`sibling_slowdown`: what an unrelated
        busy thread costs the loop, the control of ``csv_stream_loop_slowdown_fraction``);
        ``csv_stream_added_wall_fraction_free_core``, the
        median over the ``csv_stream_pairs_with_a_free_core`` pairs whose control speed-up
        was at least 1.8 (None without one);
        ``load_average_before``/``load_average_after`` and ``cpu_count`` (the machine's load:
        the wall time gained needs a free second core); ``csv_formatter`` (``compiled`` or
        why the Python fallback wrote),
        ``fmpy_vs_dmeda_max_difference`` (connected values), and ``skipped`` (reasons).
    """
    skipped: dict[str, str] = {}
    specs = [robot_system(folder, step)]
    chain = chain_system(reference_fmus)
    if isinstance(chain, str):
        skipped["chain"] = chain
    else:
        specs.append(chain)
    csv = Path(folder) / "peer_result.csv"
    formatter = formatter_status()  # compiled once per process: before the timed writes
    engines: dict[str, Any] = {
        "dmeda": lambda spec, duration, step: run_dmeda(spec, duration, step, csv),
        "fmpy_loop": run_fmpy,
    }
    missing = _libcosim_missing()
    if missing:
        skipped["libcosim"] = missing
    else:
        engines["libcosim"] = run_libcosim
    out: dict[str, Any] = {"duration": duration, "step": step, "systems": {}, "skipped": skipped}
    out["csv_formatter"] = formatter
    stream_duration = duration if stream_duration is None else float(stream_duration)
    out["csv_stream_duration"] = stream_duration
    out["load_average_before"] = _load()
    streamed = Path(folder) / "peer_streamed.csv"
    for spec in specs:
        best: dict[str, dict[str, Any]] = {}
        pairs: list[dict[str, float]] = []
        sibling: list[float] = []
        for _ in range(max(1, int(repeats))):
            for name, run in engines.items():
                r = run(spec, duration, step)
                if name not in best or r["cpu_seconds"] < best[name]["cpu_seconds"]:
                    best[name] = r
            pairs += stream_cost(spec, stream_duration, step, streamed)
            sibling.append(sibling_slowdown(spec, stream_duration, step, runs=1))
        row: dict[str, Any] = {
            name: {
                "us_per_step": 1e6 * r["cpu_seconds"] / r["steps"],
                "wall_us_per_step": 1e6 * r["wall_seconds"] / r["steps"],
            }
            for name, r in best.items()
        }
        dm = best["dmeda"]
        row["csv_columns"] = dm["csv_columns"]
        row["csv_fraction_of_stepping"] = dm["csv_cpu_seconds"] / dm["cpu_seconds"]
        row["csv_values_per_second"] = dm["csv_columns"] * dm["csv_rows"] / dm["csv_cpu_seconds"]
        row["csv_stream_pairs"] = len(pairs)
        for key in pairs[0]:
            row[f"csv_stream_{key}"] = float(np.median([p[key] for p in pairs]))
        row["csv_stream_added_wall_fraction_range"] = [
            min(p["added_wall_fraction"] for p in pairs),
            max(p["added_wall_fraction"] for p in pairs),
        ]
        free = [p["added_wall_fraction"] for p in pairs if p["control_speedup"] >= _FREE_CORE]
        row["csv_stream_pairs_with_a_free_core"] = len(free)
        row["csv_stream_sibling_slowdown_fraction"] = float(np.median(sibling))
        row["csv_stream_added_wall_fraction_free_core"] = float(np.median(free)) if free else None
        d, f = dm["values"], best["fmpy_loop"]["values"]
        row["fmpy_vs_dmeda_max_difference"] = max(float(np.max(np.abs(d[k] - f[k]))) for k in d)
        if "libcosim" in row:
            row["ratio_to_libcosim"] = row["dmeda"]["us_per_step"] / row["libcosim"]["us_per_step"]
        out["systems"][spec.name] = row
    out["load_average_after"] = _load()
    out["cpu_count"] = os.cpu_count()
    return out


#: Control speed-up of two threads over one from which a second core counts as free.
_FREE_CORE = 1.8


def _load() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (``uptime``'s), None where the system has none."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None
