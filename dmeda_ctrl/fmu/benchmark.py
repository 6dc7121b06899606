"""Benchmark of the co-simulation master: steps per second and overhead against a hand loop.

Cases (all at the same communication step, on the toolbox's plant FMU):

- ``cs_fmu``: one FMI 2.0 CS FMU alone in a :class:`~dmeda_ctrl.fmu.system.System`;
- ``me_fmu``: one FMI 3.0 ME FMU alone (the master's RK4, one sub-step per step);
- ``system_cs``: the plant+controller system — the CS plant, the DME-DA controller as a
  native block and the square-wave disturbance as a signal block (:func:`cosimulate`);
- ``system_me``: the same with the ME plant;
- ``hand_loop``: the same plant+controller computation written by hand over FMPy's
  low-level calls (``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` of an ``FMU2Slave``) with
  preallocated value references and buffers, the disturbance tabulated once and the same
  fused controller step Function;
- ``native``: the toolbox's compiled native RK4 closed loop (:mod:`dmeda_ctrl.models.simulation`).

``overhead_ratio`` = time per step of ``system_cs`` / time per step of ``hand_loop`` (the
target is ≤ 1.3). Times are CPU seconds of the stepping loop (``time.process_time``: on a
shared, oversubscribed machine wall time mostly measures waiting for a core); each case is
the best of *repeats* interleaved runs. Wall-clock steps/s are reported beside.

``peers``: the FMU-only systems (robot plant + controller FMUs, VanDerPol → Feedthrough →
Feedthrough) in dmeda beside a hand-written FMPy loop and libcosim (:mod:`.peers`).

Run ``dmeda bench fmu`` or ``python -c "from dmeda_ctrl.fmu.benchmark import
cosim_benchmark as b; print(b())"``.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.errors import BenchmarkError
from dmeda_ctrl.models.disturbance import square_wave
from dmeda_ctrl.models.evaluate import BufferedFunction
from dmeda_ctrl.models.plant import PLANT_DISTURBANCES, PLANT_INPUTS, PLANT_STATES
from dmeda_ctrl.models.simulation import fixed_step_simulator, simulate
from dmeda_ctrl.options import require_positive

from .blocks import FMUBlock
from .export import build_closed_loop, export_plant_fmu
from .master import _as_block_function, controller_function, cosimulate
from .native import _fused_step
from .peers import peer_benchmark
from .reader import open_fmu
from .system import System
from .threadbench import thread_benchmark

__all__ = ["cosim_benchmark", "hand_loop", "LIGHT_SUBSTEPS"]

#: Internal RK4 steps a communication step of the light FMUs of the parallel-stepping case
#: (some microseconds a ``doStep``; the heavy case takes the thread benchmark's default).
LIGHT_SUBSTEPS = 100


def hand_loop(fmu_path: str | Path, loop: Any, duration: float, step: float) -> dict[str, Any]:
    """The plant+controller co-simulation written by hand over FMPy's low-level FMI 2 calls.

    Parameters
    ----------
    fmu_path : path
        FMI 2.0 CS plant FMU.
    loop : ClosedLoop
        Closed loop providing controller, parameters and disturbance profile.
    duration, step : float
        Simulated time and communication step [s].

    Returns
    -------
    dict
        ``loop_seconds``, ``steps``, ``states`` (final plant state), ``position``
        (x, y history for the cross-check).
    """
    n = int(math.ceil(duration / step - 1e-9))  # - 1e-9: no extra step from 1.0 / 0.1 = 10.000000000000002
    t0 = float(loop.t0)
    grid = t0 + step * np.arange(n + 1)
    w = np.ascontiguousarray(loop.disturbance.profile.sample(grid))
    ctrl = BufferedFunction(_fused_step(_as_block_function(controller_function(loop)), step, "euler"))
    x0 = loop.x0()
    ctrl.args[0][:] = x0[5 : loop.n_core]
    ctrl.args[3][:] = loop.p0
    u, tbuf, tau, x, x_next = ctrl.args[1], ctrl.args[2], ctrl.res[0], ctrl.args[0], ctrl.res[1]
    with open_fmu(fmu_path, interface="CS") as h:
        fmu, vr_in, vr_out, in_c, out_c = _hand_fmu(h, t0, x0[:5])
        meas, inp = np.ctypeslib.as_array(out_c), np.ctypeslib.as_array(in_c)
        rec_meas, rec_x, rec_tau = np.empty((n + 1, 5)), np.empty((n + 1, x.size)), np.empty((n + 1, 2))
        c, set_real, do_step, get_real = fmu.component, fmu.fmi2SetReal, fmu.fmi2DoStep, fmu.fmi2GetReal
        began, cpu0 = time.perf_counter(), time.process_time()
        for k in range(n):
            t = t0 + k * step
            u[:] = meas
            tbuf[0] = t
            ctrl()
            rec_meas[k] = meas
            rec_x[k] = x
            rec_tau[k] = tau
            inp[:2] = tau
            inp[2:] = w[k]
            set_real(c, vr_in, 7, in_c)
            do_step(c, t, step, 1)
            get_real(c, vr_out, 5, out_c)
            x[:] = x_next
        seconds = time.perf_counter() - began
        cpu = time.process_time() - cpu0
        rec_meas[n] = meas
        fmu.terminate()
        fmu.freeInstance()
    return {
        "loop_seconds": seconds,
        "loop_cpu_seconds": cpu,
        "steps": n,
        "states": rec_meas[-1].copy(),
        "position": rec_meas[:, :2].copy(),
    }


def _hand_fmu(h: Any, t0: float, x0: np.ndarray) -> tuple[Any, Any, Any, Any, Any]:
    """Instantiate and initialise the CS plant with FMPy's FMU2Slave; value references once."""
    import ctypes

    from fmpy.fmi2 import FMU2Slave

    md = h.model_description
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(h.directory), modelIdentifier=h.model_identifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=t0)
    vr_out = (ctypes.c_uint32 * 5)(*[h.vr(s) for s in PLANT_STATES.names])
    vr_in = (ctypes.c_uint32 * 7)(*[h.vr(s) for s in PLANT_INPUTS.names + PLANT_DISTURBANCES.names])
    out_c, in_c = (ctypes.c_double * 5)(), (ctypes.c_double * 7)()
    fmu.fmi2SetReal(fmu.component, vr_out, 5, (ctypes.c_double * 5)(*x0))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.fmi2GetReal(fmu.component, vr_out, 5, out_c)
    return fmu, vr_in, vr_out, in_c, out_c


def _seconds(res: Any) -> tuple[float, float]:
    meta = res if isinstance(res, dict) else res.meta
    return float(meta["loop_cpu_seconds"]), float(meta["loop_seconds"])


def _best(fn: Any, repeats: int) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(repeats):
        res = fn()
        seconds = _seconds(res)[0]
        if seconds < best:
            best, out = seconds, res
    return best, out


def _alone(path: Path, duration: float, step: float) -> dict[str, Any]:
    with System([FMUBlock("plant", path)]) as s:
        res = s.run(duration, step)
    return {
        "loop_seconds": res.meta["loop_seconds"],
        "loop_cpu_seconds": res.meta["loop_cpu_seconds"],
        "steps": res.meta["steps"],
    }


def cosim_benchmark(
    duration: float = 5.0,
    step: float = 1e-3,
    reference: str = "circle",
    repeats: int = 3,
    config: Any = None,
    peers: bool = True,
    threads: int = 2,
    stream_duration: float | None = None,
) -> dict[str, Any]:
    """Steps/s of the master (one CS FMU, one ME FMU, plant+controller) beside the hand loop and native.

    Parameters
    ----------
    duration : float
        Simulated time per run [s].
    step : float
        Communication step = native RK4 step = the CS FMU's internal step [s].
    reference : str
        Reference of the closed loop.
    repeats : int
        Runs per case; the best (fastest) is reported.
    config : Config, optional
        Configuration of the closed loop.
    peers : bool
        Also run :func:`~dmeda_ctrl.fmu.peers.peer_benchmark` (FMU-only systems: dmeda beside
        a hand-written FMPy loop and libcosim) into ``peers``.
    threads : int
        Threads of :func:`~dmeda_ctrl.fmu.threadbench.thread_benchmark` (four heavy CS FMUs
        with 1 and *threads* threads, into ``threads``; four light ones, :data:`LIGHT_SUBSTEPS`
        internal steps a communication step, into ``threads_light``, and the same under
        Gauss–Seidel, into ``threads_gauss_seidel``); 0 leaves them out.
    stream_duration : float, optional
        Simulated time of the peer benchmark's runs with the CSV written while stepping
        (default *duration*).

    Returns
    -------
    dict
        ``peers`` (see *peers*), ``cases`` (steps/s, µs per step, loop seconds), ``overhead_ratio`` (system_cs /
        hand_loop per step), ``hand_vs_master_max_position_difference_m`` and
        ``master_vs_native_max_position_difference_m``.
    """
    duration = require_positive("duration", duration)
    step = require_positive("step", step)
    if int(repeats) < 1:
        raise BenchmarkError(f"repeats must be >= 1, got {repeats!r}")
    loop = build_closed_loop(
        reference, config, disturbance=square_wave(amplitude=5.0, period=1.0, start=0.25)
    )
    sim = fixed_step_simulator(loop, step)
    native_s, native = _best(lambda: _timed_native(simulate, loop, duration, step, sim), repeats)
    with tempfile.TemporaryDirectory(prefix="dmeda_cosim_bench_") as tmp:
        me = export_plant_fmu(Path(tmp) / "plant_me.fmu", fmi=3).path
        cs = export_plant_fmu(Path(tmp) / "plant_cs.fmu", fmi=2, fixed_step=step).path
        runs = {
            "cs_fmu": lambda: _alone(cs, duration, step),
            "me_fmu": lambda: _alone(me, duration, step),
            "system_cs": lambda: cosimulate(cs, loop, duration, step),
            "system_me": lambda: cosimulate(me, loop, duration, step),
            "hand_loop": lambda: hand_loop(cs, loop, duration, step),
        }
        cases, results = _interleaved(runs, int(repeats))
        peer = (
            peer_benchmark(Path(tmp), duration, step, int(repeats), stream_duration=stream_duration)
            if peers
            else None
        )
        rounds = max(3, int(repeats))
        par = thread_benchmark(Path(tmp), duration, rounds=rounds, threads=threads) if threads else None
        # FMUs of some microseconds a step: what a hand-over between threads costs
        light = gauss_seidel = None
        if threads:
            light = thread_benchmark(
                Path(tmp), duration, rounds=rounds, threads=threads, substeps=LIGHT_SUBSTEPS
            )
            gauss_seidel = thread_benchmark(
                Path(tmp),
                duration,
                rounds=rounds,
                threads=threads,
                substeps=LIGHT_SUBSTEPS,
                order="gauss-seidel",
            )
    cases["native"] = _row(native.t.size - 1, native_s, native.meta["loop_seconds"])
    master, hand = results["system_cs"], results["hand_loop"]
    return {
        "duration": duration,
        "step": step,
        "reference": reference,
        "disturbance": loop.disturbance.name,
        "cases": cases,
        "overhead_ratio": cases["system_cs"]["us_per_step"] / cases["hand_loop"]["us_per_step"],
        "overhead_target": 1.3,
        "hand_vs_master_max_position_difference_m": float(
            np.max(np.abs(master.states[:, :2] - hand["position"]))
        ),
        "master_vs_native_max_position_difference_m": float(
            np.max(np.abs(master.states[:, :2] - native.states[:, :2]))
        ),
        "native_compiled": bool(sim.compiled),
        "peers": peer,
        "threads": par,
        "threads_light": light,
        "threads_gauss_seidel": gauss_seidel,
        "note": "CPU time of the stepping loop (master, hand); native = models.simulation rk4 "
        "(compiled, with outputs); best of interleaved repeats on a shared 2-core machine",
    }


def _interleaved(runs: dict[str, Any], repeats: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Best (least CPU) of *repeats* interleaved runs per case: load changes hit every case alike."""
    results: dict[str, Any] = {}
    best: dict[str, float] = {}
    for _ in range(repeats):
        for name, fn in runs.items():
            seconds, res = _best(fn, 1)
            if seconds < best.get(name, float("inf")):
                best[name], results[name] = seconds, res
    cases = {}
    for name, res in results.items():
        steps = res["steps"] if isinstance(res, dict) else res.meta["steps"]
        cases[name] = _row(steps, best[name], _seconds(res)[1])
    return cases, results


def _timed_native(simulate: Any, loop: Any, duration: float, step: float, sim: Any) -> Any:
    began, cpu = time.perf_counter(), time.process_time()
    res = simulate(loop, duration, step, method="rk4", simulator=sim)
    res.meta["loop_cpu_seconds"] = time.process_time() - cpu
    res.meta["loop_seconds"] = time.perf_counter() - began
    return res


def _row(steps: int, cpu_seconds: float, wall_seconds: float) -> dict[str, Any]:
    return {
        "steps": steps,
        "cpu_seconds": cpu_seconds,
        "steps_per_second": steps / cpu_seconds if cpu_seconds > 0 else None,
        "us_per_step": 1e6 * cpu_seconds / steps if steps else None,
        "wall_steps_per_second": steps / wall_seconds if wall_seconds > 0 else None,
    }
