"""Speed benchmark of the closed-loop simulation, every layer side by side in one run.

:func:`speed_benchmark` runs the paper's DME-DA closed loop on the circle for ``duration``
seconds at ``dt`` and times, in one process:

1. compilation into a fresh cache, and loading the compiled simulator from disk;
2. *integration alone*: the bare RK4 state integration — the RK4 step's generated code in
   the native loop of :mod:`.native_chunk`, recording nothing but the states — the
   reference of every ratio; beside it the same integration as a compiled ``mapaccum``
   chunk (the fastest bare integration CasADi builds by itself);
3. the simulator's recording chunk (states + every output per step, as ``simulate`` runs it);
4. repeated :func:`~.simulation.simulate` with and without the divergence monitor (the
   simulator is cached: no rebuild), so outputs, metrics and monitor each get their share;
5. ``dmeda track`` end to end on a long run in a fresh process (start-up included), and
   the start-up alone (a 0.1 s run);
6. :func:`~.batch.simulate_batch` throughput with 1 and with 2 threads against single runs;
7. ``scipy.integrate.solve_ivp`` (RK45, ``rtol=1e-8``) on an independent NumPy
   implementation of the same equations (:func:`numpy_closed_loop_rhs`) and a plain Python
   loop over the CasADi step (VM and compiled), as before.

Timings are wall-clock minima over ``repeats`` runs (CPU minima beside the main ones) and
depend on the machine load: on a shared machine compare the ratios, not the absolute values.
The layers of item 2–4 are timed in turn within every round (interleaved, the order reversed
every other round), and every ratio is the median over the rounds of the ratio of that
round's CPU times (``simulate_over_integration_of_minima`` keeps the ratio of the minima
beside it): a machine whose speed changes by 2× from one second to the next (a shared one)
then slows both sides of a ratio alike, where the minima of two layers may come from
different fast moments.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from dmeda_ctrl.config import Config, ESOGains
from dmeda_ctrl.errors import ModelError

from .batch import simulate_batch
from .compiled import compile_function, compile_source
from .evaluate import call_into
from .fixed_step import DEFAULT_STEPS_PER_CHUNK, clear_cache, fixed_step_simulator, initial_state, integrate
from .integrators import rk4_step
from .native_chunk import DRIVER_DIGEST, NATIVE_FLAGS, ChunkGroup, NativeChunk, chunk_source, load_chunk
from .reference import circle_reference
from .simulation import simulate
from .tracking_loop import closed_loop

__all__ = ["speed_benchmark", "numpy_closed_loop_rhs", "PaperLoopConstants"]


class PaperLoopConstants:
    """Numbers of the NumPy closed loop, read from a :class:`~dmeda_ctrl.config.Config`."""

    def __init__(self, config, radius: float = 2.0, speed: float = 0.5) -> None:
        rp = config.robot
        self.m, self.inertia, self.r, self.half = rp.mass, rp.inertia, rp.wheel_radius, rp.half_track
        self.fc = np.array(rp.friction)
        self.eps = np.array(rp.disturbance)
        self.vs = rp.friction_smoothing
        k = config.kinematic
        self.kx, self.ky, self.kth = k.kx, k.ky, k.ktheta
        self.kv, self.kw = config.dynamic.kv, config.dynamic.komega
        self.b1, self.b2 = config.eso.beta1, config.eso.beta2
        self.radius, self.speed = radius, speed


def numpy_closed_loop_rhs(t: float, s: np.ndarray, c: PaperLoopConstants) -> np.ndarray:
    """DME-DA closed loop on the circle in plain NumPy (hand-derived V̇_c), state (9,).

    Written independently of the CasADi model: Kanayama error dynamics
    ``ė_x = ω e_y − v + v_r cos δ``, ``ė_y = −ω e_x + v_r sin δ``, ``δ̇ = ω_r − ω``.

    Parameters
    ----------
    t : float
        Time [s].
    s : ndarray (9,)
        State ``(x, y, θ, v, ω, z1_v, z1_ω, z2_v, z2_ω)``.
    c : PaperLoopConstants
        The loop's numbers.

    Returns
    -------
    ndarray (9,)
        ``ṡ``.
    """
    x, y, th, v, w, z1v, z1w, z2v, z2w = s
    wr = c.speed / c.radius
    thr = wr * t
    xr, yr = c.radius * math.sin(thr), -c.radius * math.cos(thr)
    vr, dvr, dwr = c.speed, 0.0, 0.0
    ct, st = math.cos(th), math.sin(th)
    dx, dy = xr - x, yr - y
    ex, ey, d = ct * dx + st * dy, -st * dx + ct * dy, thr - th
    cd, sd = math.cos(d), math.sin(d)
    vc = vr * cd + c.kx * ex
    wc = wr + vr * (c.ky * ey + c.kth * sd)
    dex, dey, dd = w * ey - v + vr * cd, -w * ex + vr * sd, wr - w
    dvc = dvr * cd - vr * sd * dd + c.kx * dex
    dwc = dwr + dvr * (c.ky * ey + c.kth * sd) + vr * (c.ky * dey + c.kth * cd * dd)
    uv = dvc + c.kv * (vc - v) - z2v  # desired accelerations; tau = B^-1 M u
    uw = dwc + c.kw * (wc - w) - z2w
    sum_t, diff_t = c.m * uv * c.r, c.inertia * uw * c.r / c.half
    tau_r, tau_l = 0.5 * (sum_t + diff_t), 0.5 * (sum_t - diff_t)
    acc_v = (tau_r + tau_l) / (c.r * c.m)
    acc_w = c.half * (tau_r - tau_l) / (c.r * c.inertia)
    qd = np.array([v * ct, v * st, w])
    gen = c.fc * np.tanh(qd / c.vs) + c.eps
    xtv = -(ct * gen[0] + st * gen[1]) / c.m
    xtw = -gen[2] / c.inertia
    e1, e2 = z1v - v, z1w - w
    return np.array(
        [
            qd[0],
            qd[1],
            w,
            acc_v + xtv,
            acc_w + xtw,
            z2v - c.b1 * e1 + acc_v,
            z2w - c.b1 * e2 + acc_w,
            -c.b2 * e1,
            -c.b2 * e2,
        ]
    )


@dataclass(frozen=True)
class _Timed:
    """One callable's timings over the interleaved rounds: minimum wall and CPU time [s], the
    CPU and the wall time of every round (in round order), and the last result."""

    wall: float
    cpu: float
    rounds: tuple[float, ...]
    wall_rounds: tuple[float, ...]
    result: Any


def _interleaved(fns: dict[str, Callable[[], Any]], repeats: int) -> dict[str, _Timed]:
    """Time each callable over *repeats* rounds; every round calls them in turn, forwards in
    even rounds and backwards in odd ones (A B C, C B A, ...), so a machine whose speed
    drifts (a shared one) slows neighbours alike and :func:`_paired` ratios stay fair."""
    names = list(fns)
    cpu: dict[str, list[float]] = {name: [] for name in names}
    wall: dict[str, list[float]] = {name: [] for name in names}
    last: dict[str, Any] = dict.fromkeys(names)
    for r in range(max(1, repeats)):
        for name in names if r % 2 == 0 else reversed(names):
            start, cpu_start = time.perf_counter(), time.process_time()
            last[name] = fns[name]()
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - cpu_start)
    return {n: _Timed(min(wall[n]), min(cpu[n]), tuple(cpu[n]), tuple(wall[n]), last[n]) for n in names}


def _paired(numerator: Callable[[int], float], denominator: Sequence[float]) -> float:
    """Median over the rounds r of ``numerator(r) / denominator[r]``: a ratio of neighbours
    in time, robust to a machine whose speed changes between rounds (the ratio of two minima
    is not: each minimum may come from a different fast moment)."""
    return float(np.median([numerator(r) / d for r, d in enumerate(denominator)]))


def _plain_chunk(loop: Any, dt: float, m: int) -> Any:
    """The bare RK4 state integration over *m* steps (records only the states), compiled."""
    step = rk4_step(loop.f_noisy, dt)
    acc = step.mapaccum("plain_acc", m, [0], [0], {"base": max(2, math.ceil(math.sqrt(m)))})
    n = loop.n_states
    xs, ts, ps, ns = (
        ca.MX.sym("x0", n),
        ca.MX.sym("t", 1, m),
        ca.MX.sym("p", loop.p0.size),
        ca.MX.sym("noise", 2, m),
    )
    xall = acc(xs, ts, ca.repmat(ps, 1, m), ns)
    return compile_function(ca.Function("plain_chunk", [xs, ts, ps, ns], [xall])).function


def _plain_native(loop: Any, dt: float, m: int) -> NativeChunk | None:
    """The bare RK4 state integration over *m* steps in the native loop (None: no compiler)."""
    step = rk4_step(loop.f_noisy, dt)
    n = loop.n_states
    groups = [ChunkGroup("states", "x", 0, n)]
    found = compile_source(
        "plain_native",
        f"plain|{DRIVER_DIGEST}|{step.serialize()}",
        lambda: chunk_source(step, groups, n),
        NATIVE_FLAGS,
    )
    if isinstance(found, str):
        return None
    return load_chunk(found[0], n, int(loop.p0.size), groups, n, m)


def _run_plain_native(
    chunk: NativeChunk, x0: np.ndarray, p: np.ndarray, n_steps: int, dt: float
) -> np.ndarray:
    m = chunk.steps
    n_chunks = -(-n_steps // m)
    out = np.empty((n_chunks * m + 1, x0.size))  # row k: the state at the start of step k
    nz = np.zeros((m, 2))
    x = np.array(x0, dtype=float)
    for c in range(n_chunks):
        k0 = c * m
        chunk(1, x, dt * np.arange(k0, k0 + m, dtype=float), p, nz, out[k0 + m], [out[k0 : k0 + m]], None)
        x = out[k0 + m].copy()
    return out[: n_steps + 1]


def _run_plain(chunk: Any, x0: np.ndarray, p: np.ndarray, n_steps: int, dt: float) -> np.ndarray:
    m = chunk.size2_in(1)
    n_chunks = -(-n_steps // m)
    out = np.empty((n_chunks * m + 1, x0.size))
    out[0] = x0
    nz = np.zeros((m, 2))
    for c in range(n_chunks):
        k0 = c * m
        call_into(
            chunk,
            [out[k0].copy(), dt * np.arange(k0, k0 + m, dtype=float), p, nz],
            [out[k0 + 1 : k0 + 1 + m]],
        )
    return out[: n_steps + 1]


def _compile_times(loop: Any, dt: float) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="dmeda_bench_") as fresh:  # time a real compilation
        start = time.perf_counter()
        fixed_step_simulator(loop, dt, cache_directory=fresh)
        compile_s = time.perf_counter() - start
        clear_cache()
        start = time.perf_counter()
        fixed_step_simulator(loop, dt, cache_directory=fresh)
        load_s = time.perf_counter() - start
    clear_cache()
    return {"compile_s": compile_s, "load_cached_s": load_s}


def _simulation_times(loop: Any, duration: float, dt: float, repeats: int) -> dict[str, Any]:
    """Integration alone, the recording chunk, and repeated simulate with / without monitor."""
    sim = fixed_step_simulator(loop, dt)
    x0, p = loop.x0(), loop.p0
    n_steps = int(round(duration / dt))
    plain = _plain_chunk(loop, dt, DEFAULT_STEPS_PER_CHUNK)  # the mapaccum's own chunk length
    native = _plain_native(loop, dt, sim.steps_per_chunk)
    start = initial_state(loop, sim, x0, p)
    fns: dict[str, Callable[[], Any]] = {
        "integration_mapaccum": lambda: _run_plain(plain, x0, p, n_steps, dt)
    }
    if native is not None:
        fns["integration"] = lambda: _run_plain_native(native, x0, p, n_steps, dt)
    timed = _interleaved(
        {
            **fns,
            "recording": lambda: integrate(sim, start, p, n_steps + 1, loop.t0),
            "no_monitor": lambda: simulate(loop, duration, dt=dt, monitor=False),
            "simulate": lambda: simulate(loop, duration, dt=dt),
        },
        repeats,
    )
    mapaccum = timed["integration_mapaccum"]
    integ = timed.get("integration", mapaccum)
    states = integ.result
    if not np.allclose(states, mapaccum.result, rtol=1e-9, atol=1e-12):
        raise ModelError("the native and the mapaccum integration differ; the benchmark is void")
    rec, nomon, sim_t = timed["recording"], timed["no_monitor"], timed["simulate"]
    integ_s = integ.wall
    mon = sim_t.result.meta["monitor"]

    def over(t: _Timed, minus: _Timed | None = None) -> float:
        return _paired(lambda r: t.rounds[r] - (minus.rounds[r] if minus else 0.0), integ.rounds)

    return {
        "states": states,
        "integration_s": integ_s,
        "integration_cpu_s": integ.cpu,
        "integration_native": native is not None,
        "integration_mapaccum_s": mapaccum.wall,
        "integration_mapaccum_cpu_s": mapaccum.cpu,
        "integration_mapaccum_over_native": over(mapaccum),
        "recording_chunk_s": rec.wall,
        "recording_chunk_cpu_s": rec.cpu,
        "simulate_s": sim_t.wall,
        "simulate_cpu_s": sim_t.cpu,
        "simulate_no_monitor_s": nomon.wall,
        "simulate_no_monitor_cpu_s": nomon.cpu,
        "monitor_s": mon["seconds"],
        "monitor_probes": mon["probes"],
        "rounds": len(integ.rounds),
        "simulate_over_integration": over(sim_t),
        "simulate_over_integration_of_minima": sim_t.cpu / integ.cpu,
        "outputs_and_metrics_share": over(nomon, integ),
        "outputs_share": over(rec, integ),
        "metrics_share": over(nomon, rec),
        "monitor_share": over(sim_t, nomon),
        "monitor_share_measured_inside": mon["seconds"] / integ.cpu,  # CPU / CPU
        "realtime_factor_integration": duration / integ_s,
        "realtime_factor_simulate": duration / sim_t.wall,
    }


def _track_times(duration: float, repeats: int = 3) -> dict[str, Any]:
    """``dmeda track`` in fresh processes: the long run and the start-up alone (0.1 s), each
    the fastest of *repeats* processes (one process's start-up varies by 2x here).

    The processes find their modules' bytecode cached, as in an installation (pip compiles
    it on install), also where ``PYTHONDONTWRITEBYTECODE`` is set: the cache goes to a
    temporary ``PYTHONPYCACHEPREFIX`` that an untimed first run fills (nothing is written
    beside the sources).
    """
    out: dict[str, Any] = {"track_duration_s": duration}
    with tempfile.TemporaryDirectory(prefix="dmeda_pycache_") as prefix:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = prefix
        runs = [("track_warmup", 0.1)] + [("track", duration), ("track_startup", 0.1)] * repeats
        for key, length in runs:
            cmd = [sys.executable, "-m", "dmeda_ctrl", "track", "--duration", f"{length:g}", "--json"]
            start = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
            wall = time.perf_counter() - start
            if proc.returncode != 0:
                out[f"{key}_error"] = proc.stderr.strip().splitlines()[-1:] or ["failed"]
                continue
            if wall < out.get(f"{key}_wall_s", math.inf):
                out[f"{key}_wall_s"] = wall
                out[f"{key}_inside_s"] = json.loads(proc.stdout)["wall_time_s"]
    if "track_wall_s" in out:
        out["track_realtime_factor"] = duration / out["track_wall_s"]
        out["track_goal_met"] = bool(out["track_realtime_factor"] >= 2000.0)
    return out


def _track_bound(out: dict[str, Any]) -> None:
    """The fastest ``dmeda track`` this machine allows: its start-up plus the integration alone
    of the same simulated time, nothing else (``track_bound_realtime_factor``)."""
    if "track_startup_wall_s" not in out or "track_duration_s" not in out:
        return
    T = out["track_duration_s"]
    floor = out["track_startup_wall_s"] + out["integration_s"] * T / out["duration_s"]
    out["track_bound_realtime_factor"] = T / floor
    out["track_goal_attainable"] = bool(out["track_bound_realtime_factor"] >= 2000.0)


def _batch_times(loop: Any, duration: float, dt: float, runs: int) -> dict[str, Any]:
    """simulate_batch runs per second with 1 and 2 threads against a loop of single simulate
    calls over the same parameter sets (interleaved: the loop, the batch with 1 thread, with 2
    threads in every round; each timing covers all *runs*).  Throughputs come from the minima;
    the batch's gain over the loop is the median of the rounds' ratios (:func:`_paired`)."""
    p = np.tile(loop.p0, (runs, 1))
    p[:, loop.parameters.index("mass")] *= np.linspace(0.9, 1.1, runs)
    timed = _interleaved(
        {
            "single": lambda: [simulate(loop, duration, dt=dt, p=row) for row in p],
            "batch_1": lambda: simulate_batch(loop, p, duration, dt, threads=1),
            "batch_2": lambda: simulate_batch(loop, p, duration, dt, threads=2),
        },
        5,
    )
    single = timed["single"]
    single_s = single.wall / runs
    out: dict[str, Any] = {"batch_runs": runs, "single_runs_per_s": 1.0 / single_s}
    for threads in (1, 2):
        wall = timed[f"batch_{threads}"].wall
        out[f"batch_{threads}_thread_runs_per_s"] = runs / wall
        out[f"batch_{threads}_thread_runs_per_s_per_core"] = runs / wall / threads
    two = timed["batch_2"]  # throughput: wall times, the loop of singles and the batch of a round
    out["batch_2_threads_over_single"] = _paired(lambda r: single.wall_rounds[r], two.wall_rounds)
    out["batch_goal_met"] = bool(out["batch_2_threads_over_single"] >= 1.6)
    return out


def _references(
    loop: Any, config: Any, duration: float, dt: float, quick: bool, states: np.ndarray, integ_s: float
) -> dict[str, Any]:
    """solve_ivp on the NumPy model and a Python loop over the CasADi step (as before)."""
    x0, p = loop.x0(), loop.p0
    n_steps = int(round(duration / dt))
    ivp_T = min(duration, 10.0) if quick else duration
    start = time.perf_counter()
    sol = solve_ivp(
        numpy_closed_loop_rhs,
        (0.0, ivp_T),
        x0,
        method="RK45",
        rtol=1e-8,
        atol=1e-10,
        args=(PaperLoopConstants(config),),
    )
    ivp_s = (time.perf_counter() - start) * duration / ivp_T
    agreement = float(np.max(np.abs(sol.y[:, -1] - states[int(round(ivp_T / dt))])))
    step = rk4_step(loop.f_noisy, dt)
    py_steps = min(n_steps, 2000) if quick else n_steps
    zero = np.zeros(2)

    def python_loop() -> np.ndarray:
        x = x0
        for k in range(py_steps):
            x = step(x, k * dt, p, zero)
        return np.asarray(x).ravel()

    start = time.perf_counter()
    x_py = python_loop()
    py_s = (time.perf_counter() - start) * n_steps / py_steps
    step = compile_function(step).function  # same loop, native step: isolates Python overhead
    start = time.perf_counter()
    python_loop()
    return {
        "solve_ivp_s": ivp_s,
        "solve_ivp_extrapolated": ivp_T < duration,
        "solve_ivp_nfev": int(sol.nfev),
        "solve_ivp_vs_rk4_max_state_diff": agreement,
        "python_loop_s": py_s,
        "python_loop_extrapolated": py_steps < n_steps,
        "python_loop_vs_chunk_max_state_diff": float(np.max(np.abs(x_py - states[py_steps]))),
        "python_loop_compiled_step_s": (time.perf_counter() - start) * n_steps / py_steps,
        "speedup_vs_solve_ivp": ivp_s / integ_s,
        "speedup_vs_python_loop": py_s / integ_s,
    }


def speed_benchmark(
    duration: float = 60.0,
    dt: float = 1e-3,
    quick: bool = False,
    repeats: int = 15,
    track_duration: float = 600.0,
    batch_runs: int = 16,
) -> dict[str, Any]:
    """Time every layer of the closed-loop simulation side by side (module docstring).

    Parameters
    ----------
    duration : float
        Simulated time [s] of the compiled runs (default 60 s = 60 000 steps at 1 ms).
    dt : float
        Fixed step [s].
    quick : bool
        Shorter reference runs (solve_ivp over ``min(duration, 10)`` s, the Python loop over
        2 000 steps, scaled; ``*_extrapolated``), a 60 s ``dmeda track`` and 4 batch runs.
    repeats : int
        Repetitions of the compiled runs (minima reported).
    track_duration : float
        Simulated time of the ``dmeda track`` end-to-end run [s] (0: skip).
    batch_runs : int
        Runs of the batch-throughput measurement (0: skip).

    Returns
    -------
    dict
        Every time [s], the real-time factors, the shares of outputs, metrics and monitor
        relative to the integration alone, batch throughput, the goals met, ...
    """
    config = Config(eso=ESOGains.paper())
    loop = closed_loop(config, circle_reference(), "constant")
    out: dict[str, Any] = {
        "duration_s": duration,
        "dt": dt,
        "steps": int(round(duration / dt)),
        "cores": os.cpu_count(),
    }
    out.update(_compile_times(loop, dt))
    sim = _simulation_times(loop, duration, dt, repeats)
    states = sim.pop("states")
    out.update(sim)
    out["goals"] = {
        "repeated_simulate_le_1.3x_integration": bool(sim["simulate_over_integration"] <= 1.3),
        "outputs_and_metrics_le_30pct": bool(sim["outputs_and_metrics_share"] <= 0.30),
        "monitor_le_5pct": bool(sim["monitor_share"] <= 0.05),
    }
    if track_duration > 0:
        out.update(_track_times(60.0 if quick else track_duration, repeats=1 if quick else 3))
        _track_bound(out)
    if batch_runs > 0:
        out.update(_batch_times(loop, duration, dt, 4 if quick else batch_runs))
    out.update(_references(loop, config, duration, dt, quick, states, sim["integration_s"]))
    out["casadi_version"] = str(getattr(ca, "__version__", "unknown"))
    out["note"] = (
        "wall-clock minima (and CPU minima) on a possibly shared machine; shares are CPU-time ratios to the "
        "integration alone; re-run with dmeda bench speed"
    )
    return out
