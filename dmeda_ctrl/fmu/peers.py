"""The master's per-step cost beside a hand-written FMPy loop and libcosim, on the same systems.

The systems (the robot's plant + controller FMUs, the Reference FMUs' VanDerPol chain) and the
outside engines (a hand-written FMPy loop, libcosim) are in :mod:`.peer_engines`
(re-exported here); the toolbox's engine is :func:`run_dmeda`:
:class:`~dmeda_ctrl.fmu.system.System` (Jacobi, direct feedthrough resolved within the step,
the default recording), its connected values cross-checked against the FMPy loop's.

Times are CPU seconds of the stepping loop (``time.process_time``, all threads), best of
*repeats* interleaved rounds; wall-clock µs/step beside.

The result CSV: its CPU time when written after the run, and what writing it while stepping
(the compiled writer thread, :meth:`System.run` with ``csv=``) adds to the stepping's wall
time, medians of pairs with and without it interleaved with the rounds (:func:`stream_cost`),
beside the machine's load average and two controls (:func:`thread_control`,
:func:`sibling_slowdown`).
"""

from __future__ import annotations

import hashlib
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from .blocks import FMUBlock
from .csvwrite import formatter_status
from .parallel import thread_control
from .peer_engines import (
    PeerSystem,
    chain_system,
    libcosim_missing,
    robot_system,
    run_fmpy,
    run_libcosim,
)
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
    "STREAM_PAIRS_PER_ROUND",
]


#: Pairs of :func:`stream_cost` per round of :func:`peer_benchmark`.  Two plain loops of the
#: chain differ by up to 25 % from one run to the next, in a sequence that repeats from one
#: process to the next (the memory's layout, not the machine's load), so the median of a few
#: pairs moves by some per cent: the control's median over 15 pairs ranged from -4 to +12 %
#: in six processes, over 45 pairs from -2 to +3 %.  A pair costs some 30 ms.
STREAM_PAIRS_PER_ROUND = 15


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
        rename included), ``result_seconds`` (building the result after the loop), ``steps``,
        ``values`` (connected sources' histories); with *csv* ``csv_cpu_seconds``,
        ``csv_columns`` and ``csv_rows``; with *stream* ``stream`` (the writer's facts,
        ``meta["csv"]``).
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
        "result_seconds": res.meta["result_seconds"],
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

    Each pair runs the system without a result file and with ``--csv`` streamed, and once
    more without a result file: the control (the third run against the first: two runs of the
    same kind), in an order that rotates from one pair to the next, so that each kind takes
    each place equally.  The time the CSV adds is the streamed run's stepping loop over the
    plain one's, plus the stream's opening (the temporary, the header, the writer's start),
    its closing (the commit that leaves the rows left and the rename to the writer, and the wait
    for it) and what building the result took longer than in the plain run (the writer ends
    the file meanwhile): everything between the FMUs' set-up and the renamed file that the CSV
    costs, without the set-up's own scatter (instantiating the FMUs
    varies by more than the loop takes).  Two loops of the same kind differ too, from one run
    to the next (:data:`STREAM_PAIRS_PER_ROUND`; the control measures it), so the figures are
    medians over many pairs.  The run right after a streamed one is some per cent slower
    (whatever follows: a plain run as much as another streamed one), so neither plain run
    follows it: a run that is not measured does.  The CSV is removed before each
    pair: replacing an existing file by a rename makes ext4 write the new one out first
    (``auto_da_alloc``), milliseconds that any writer of that file pays.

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
        loop's), ``fixed_fraction`` (its opening, closing and the result's extra time alone over
        the plain loop: the part outside the loop), ``result_added_ms`` (that extra time),
        ``loop_slowdown_fraction`` (the streamed loop over the plain one, minus 1),
        ``control_fraction`` (the control's loop over the plain one, minus 1: what the same
        comparison gives with no CSV at all),
        ``open_ms`` and ``close_ms`` (the stream's opening and closing), ``tail_rows`` (rows the
        closing thread formatted), ``added_run_wall_fraction`` (the whole runs' difference: the
        set-up's scatter included), ``added_cpu_fraction`` (CPU time of all threads the CSV adds
        over the loop's CPU time), ``writer_cpu_fraction`` (the writer thread's CPU time over
        the loop's) and ``control_speedup`` (two threads hashing against one, just before:
        about 2 when a second core was free, about 1 when it was not).
    """
    out = []
    data = bytes(4 * 2**20)
    order = ("plain", "streamed", "control")
    for i in range(max(1, int(pairs))):
        one, two = thread_control(data)
        # a new file each time: renaming over an existing one makes ext4 flush it first
        # (auto_da_alloc, milliseconds), a cost of the file system, not of the recording
        csv.unlink(missing_ok=True)
        runs = {}
        for kind in order[i % 3 :] + order[: i % 3]:
            runs[kind] = run_dmeda(spec, duration, step, stream=csv if kind == "streamed" else None)
            if kind == "streamed":  # a run after it, not measured: the next run is slower (below)
                run_dmeda(spec, duration, step)
        plain, streamed = runs["plain"], runs["streamed"]
        facts, loop = streamed["stream"], plain["wall_seconds"]
        result_added = streamed["result_seconds"] - plain["result_seconds"]
        fixed = facts["open_seconds"] + facts["close_seconds"] + result_added
        out.append(
            {
                "added_wall_fraction": (streamed["wall_seconds"] - loop + fixed) / loop,
                "fixed_fraction": fixed / loop,
                "loop_slowdown_fraction": streamed["wall_seconds"] / loop - 1.0,
                "control_fraction": runs["control"]["wall_seconds"] / loop - 1.0,
                "result_added_ms": 1e3 * result_added,
                "open_ms": 1e3 * facts["open_seconds"],
                "close_ms": 1e3 * facts["close_seconds"],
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


def peer_benchmark(
    folder: Path,
    duration: float = 2.0,
    step: float = 1e-3,
    repeats: int = 3,
    reference_fmus: str | os.PathLike[str] | None = None,
    stream_duration: float | None = None,
    stream_pairs: int = STREAM_PAIRS_PER_ROUND,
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
    stream_pairs : int
        Pairs of :func:`stream_cost` per round (default :data:`STREAM_PAIRS_PER_ROUND`).

    Returns
    -------
    dict
        Per system: ``us_per_step`` and ``wall_us_per_step`` per engine, ``ratio_to_libcosim``,
        ``csv_fraction_of_stepping`` (CPU time of writing dmeda's result as CSV after the run,
        atomically, over its stepping loop's), ``csv_columns`` and ``csv_values_per_second``;
        the CSV written while stepping (:func:`stream_cost` over ``csv_stream_duration``, medians
        over ``csv_stream_pairs`` interleaved pairs, *stream_pairs* per round):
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
    missing = libcosim_missing()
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
            pairs += stream_cost(spec, stream_duration, step, streamed, pairs=stream_pairs)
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
        for key in ("added_wall_fraction", "control_fraction"):
            row[f"csv_stream_{key}_range"] = [min(p[key] for p in pairs), max(p[key] for p in pairs)]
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
