"""Speed-up of parallel stepping (``System(threads=N)``) on a ring of heavy Co-Simulation FMUs.

Four (by default) Van der Pol oscillators ``ẍ = μ (1 - x²) ẋ - x + u``, exported with the
toolbox's :func:`~dmeda_ctrl.fmu.export.export_model` as FMI 2 Co-Simulation FMUs whose
internal RK4 takes *substeps* steps per communication step, so ``doStep`` dominates a
step; each is driven by the next one's position (``o_{i+1}.y -> o_i.u``, no direct
feedthrough), Jacobi or Gauss–Seidel. The same system runs with one thread and with *threads* threads in
interleaved rounds (load changes hit both alike); the report gives the medians of the
loops' wall times, the speed-up (ratio of the medians, and median of the per-round
ratios), and checks that every run recorded bitwise the same values. A control measures
what the machine offers at that moment: the same speed-up of two threads hashing (SHA-256
releases the interpreter lock) in the same rounds — on a shared machine whose cores are
busy it is near 1, and so is any speed-up of the FMUs.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import BenchmarkError

from .blocks import FMUBlock
from .export import export_model
from .parallel import thread_control, waves
from .system import System, SystemOptions

__all__ = ["oscillator_fmu", "thread_benchmark"]


def oscillator_fmu(path: Path, internal_step: float) -> Path:
    """Export the Van der Pol oscillator FMU (FMI 2 CS, fixed internal RK4 step).

    Parameters
    ----------
    path : Path
        Target ``.fmu``.
    internal_step : float
        Internal RK4 step [s].

    Returns
    -------
    Path
        The written FMU (inputs ``u``, output ``y = x``, parameter ``mu``).
    """
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 1)
    ode = ca.Function("ode", [x, u, p], [ca.vertcat(x[1], p[0] * (1 - x[0] ** 2) * x[1] - x[0] + u)])
    y = ca.Function("y", [x, u, p], [x[0]], ["x", "u", "p"], ["y"])
    return export_model(
        ode,
        path,
        fmi="2.0",
        interface="cs",
        states=["x", "v"],
        inputs=["u"],
        parameters=["mu"],
        outputs=y,
        start={"x": 1.0, "v": 0.0, "mu": 1.0},
        step=internal_step,
    ).path


_ORDERS = ("jacobi", "gauss-seidel")


def _ring_connections(n: int) -> list[tuple[str, str]]:
    """``o_{i+1}.y -> o_i.u`` around the ring."""
    return [(f"o{(i + 1) % n}.y", f"o{i}.u") for i in range(n)]


def _waves(n: int, order: str) -> list[list[str]]:
    """The ring's waves in *order* (Jacobi: one), by block name."""
    names = [f"o{i}" for i in range(n)]
    sources = {target.split(".")[0]: {source.split(".")[0]} for source, target in _ring_connections(n)}
    return [[names[i] for i in w] for w in waves(names, sources, order == "gauss-seidel")]


def _ring(path: Path, n: int, threads: int, order: str = "jacobi") -> System:
    blocks = [FMUBlock(f"o{i}", path) for i in range(n)]
    conns = _ring_connections(n)
    params = {f"o{i}.mu": 0.5 + 0.25 * i for i in range(n)}
    start = {f"o{i}.x": 1.0 + 0.1 * i for i in range(n)}
    return System(blocks, conns, params, start, options=SystemOptions(threads=threads, order=order))


def thread_benchmark(
    folder: Path,
    duration: float = 1.0,
    step: float = 1e-2,
    rounds: int = 5,
    threads: int = 2,
    fmus: int = 4,
    substeps: int = 10_000,
    order: str = "jacobi",
) -> dict[str, Any]:
    """Wall time of the ring with 1 and *threads* threads, interleaved rounds.

    Parameters
    ----------
    folder : Path
        Where the FMU is exported.
    duration, step : float
        Simulated time and communication step [s].
    rounds : int
        Interleaved rounds (one run of each thread count per round).
    threads : int
        Threads of the parallel runs.
    fmus : int
        Oscillators in the ring.
    substeps : int
        Internal RK4 steps of each FMU per communication step.
    order : {"jacobi", "gauss-seidel"}
        The stepping order. Gauss–Seidel in the ring's order: ``o_{n-1}`` reads ``o_0``'s new
        value, so the waves are ``{o_0 … o_{n-2}}, {o_{n-1}}`` (at most ``n / (n/2 + 1)``
        on two threads); the waves are reported.

    Returns
    -------
    dict
        ``us_per_step`` (medians of wall time per communication step, by thread count),
        ``speedup`` (ratio of the medians), ``speedup_rounds`` (median of the per-round
        ratios), ``threads_used``, ``identical`` (always True: a difference raises),
        ``control_speedup`` (two hashing threads against one, the machine's share of a
        second core), ``loop`` (the loop that ran), ``cpu_count`` and the set-up (with
        ``order`` and its ``waves``).

    Raises
    ------
    BenchmarkError
        Bad arguments, or a parallel run whose values differ from the one-thread run.
    """
    if int(rounds) < 1 or int(threads) < 2 or int(fmus) < 2 or int(substeps) < 1 or order not in _ORDERS:
        raise BenchmarkError(
            f"bad thread benchmark set-up: rounds {rounds}, threads {threads}, fmus {fmus}, order {order!r}"
        )
    path = oscillator_fmu(Path(folder) / "oscillator_heavy.fmu", step / int(substeps))
    walls: dict[int, list[float]] = {1: [], int(threads): []}
    reference: dict[str, np.ndarray] | None = None
    steps, used, loop = 0, 1, ""
    control: list[tuple[float, float]] = []
    data = bytes(8 * 2**20)
    for _ in range(int(rounds)):
        control.append(thread_control(data))
        for n_threads in walls:
            with _ring(path, int(fmus), n_threads, order) as system:
                res = system.run(duration, step)
            if n_threads > 1:
                loop = str(res.meta["loop"])
            walls[n_threads].append(float(res.meta["loop_seconds"]))
            steps = int(res.meta["steps"])
            used = max(used, int(res.meta["threads"]))
            if reference is None:
                reference = res.outputs
            elif any(not np.array_equal(res.outputs[k], v) for k, v in reference.items()):
                raise BenchmarkError(f"threads = {n_threads} changed the recorded values")
    one, many = walls[1], walls[int(threads)]
    return {
        "fmus": int(fmus),
        "substeps": int(substeps),
        "duration": duration,
        "step": step,
        "rounds": int(rounds),
        "threads": int(threads),
        "threads_used": used,
        "order": order,
        "waves": _waves(int(fmus), order),
        "loop": loop,
        "cpu_count": os.cpu_count(),
        "us_per_step": {str(n): 1e6 * float(np.median(w)) / steps for n, w in walls.items()},
        "speedup": float(np.median(one) / np.median(many)),
        "speedup_rounds": float(np.median(np.array(one) / np.array(many))),
        "identical": True,
        "control_speedup": float(np.median([a for a, _ in control]) / np.median([b for _, b in control])),
        "note": "wall time of the stepping loop, medians of interleaved rounds on a shared machine",
    }
