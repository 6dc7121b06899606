"""Benchmark: co-simulation master steps per second vs native compiled simulation.

Run ``python -c "from dmeda_ctrl.fmu.benchmark import cosim_benchmark as b; print(b())"``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.errors import BenchmarkError
from dmeda_ctrl.options import require_positive

__all__ = ["cosim_benchmark"]


def cosim_benchmark(
    duration: float = 5.0, step: float = 1e-3, reference: str = "circle", repeats: int = 1, config=None
) -> dict[str, Any]:
    """Steps/s of the master on the plant FMU (ME and CS) and of native compiled RK4, side by side.

    Parameters
    ----------
    duration : float
        Simulated time per run [s].
    step : float
        Communication step = native RK4 step [s].
    reference : str
        Reference of the closed loop.
    repeats : int
        Runs per case; the best (fastest) is reported.

    Returns
    -------
    dict
        ``cases``: per case steps/s, wall seconds, max position difference to native;
        ``native_steps_per_second``; ``ratio_native_to_master`` per case.
    """
    from dmeda_ctrl.models.simulate import fixed_step_simulator, simulate

    from .export import build_closed_loop, export_plant_fmu
    from .master import cosimulate

    duration = require_positive("duration", duration)
    step = require_positive("step", step)
    if int(repeats) < 1:
        raise BenchmarkError(f"repeats must be >= 1, got {repeats!r}")
    loop = build_closed_loop(reference, config)
    sim = fixed_step_simulator(loop, step)
    native_best, native = float("inf"), None
    for _ in range(int(repeats)):
        t = time.perf_counter()
        native = simulate(loop, duration, step, method="rk4", simulator=sim)
        native_best = min(native_best, time.perf_counter() - t)
    n_steps = native.t.size - 1
    native_sps = n_steps / native_best
    cases: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="dmeda_cosim_bench_") as tmp:
        me = export_plant_fmu(Path(tmp) / "plant_me.fmu", fmi=3).path
        cs = export_plant_fmu(Path(tmp) / "plant_cs.fmu", fmi=2, fixed_step=step).path
        for name, path, coupling in (
            ("ME (FMI 3) zoh", me, "zoh"),
            ("ME (FMI 3) stage-RK4", me, "stage"),
            ("CS (FMI 2) zoh", cs, "zoh"),
        ):
            best, res = float("inf"), None
            for _ in range(int(repeats)):
                res = cosimulate(path, loop, duration, step, coupling=coupling)
                best = min(best, res.meta["loop_seconds"])
            sps = res.meta["steps"] / best
            diff = float(
                np.max(
                    np.hypot(res.states[:, 0] - native.states[:, 0], res.states[:, 1] - native.states[:, 1])
                )
            )
            cases[name] = {
                "steps_per_second": sps,
                "loop_seconds": best,
                "ratio_native_to_master": native_sps / sps,
                "max_position_difference_to_native_m": diff,
            }
    return {
        "duration": duration,
        "step": step,
        "steps": n_steps,
        "reference": reference,
        "native_steps_per_second": native_sps,
        "native_seconds": native_best,
        "native_compiled": bool(sim.compiled),
        "cases": cases,
        "note": "native = models.simulate rk4 (compiled chunk, incl. output evaluation); "
        "master = Python loop time only; 2 shared cores, timings noisy",
    }
