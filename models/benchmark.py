"""Speed benchmark of the closed-loop simulation (issue: ≥ 1000× real time).

:func:`speed_benchmark` runs the paper's DME-DA closed loop on the circle for ``duration``
seconds at ``dt`` three ways, side by side in one process:

1. the compiled fixed-step path (:func:`~.simulate.simulate`, RK4 ``mapaccum`` chunks in
   native code) — integration alone and the whole ``simulate`` call (outputs + metrics);
   compilation (or cache loading) is timed separately;
2. ``scipy.integrate.solve_ivp`` (RK45, ``rtol=1e-8``) on an independent NumPy
   implementation of the same closed-loop equations (:func:`numpy_closed_loop_rhs`);
3. a plain Python loop calling the CasADi RK4 step Function once per step (in the CasADi
   VM, and again with the step compiled, to separate interpreter from call overhead).

Timings are wall-clock minima over ``repeats`` runs and depend on the machine load.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from typing import Any

import numpy as np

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


def _best(fn, repeats: int) -> tuple[float, Any, float]:
    """Minimum wall time, last result and minimum CPU (process) time over *repeats* calls."""
    best, best_cpu, out = math.inf, math.inf, None
    for _ in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best, out, best_cpu


def speed_benchmark(
    duration: float = 60.0, dt: float = 1e-3, quick: bool = False, repeats: int = 5
) -> dict[str, Any]:
    """Time the compiled fixed-step closed loop against solve_ivp and a Python step loop.

    Parameters
    ----------
    duration : float
        Simulated time [s] of the compiled run (default 60 s = 60 000 steps at 1 ms).
    dt : float
        Fixed step [s].
    quick : bool
        Shorter reference runs: solve_ivp over ``min(duration, 10)`` s and the Python
        loop over 2 000 steps, both scaled to *duration* (marked ``*_extrapolated``).
    repeats : int
        Repetitions of the compiled run (the minimum is reported).

    Returns
    -------
    dict
        ``compiled_integration_s``, ``compiled_simulate_s`` (incl. outputs and metrics),
        ``compile_s`` (code generation + gcc into a fresh cache), ``load_cached_s``, ``realtime_factor``, ``solve_ivp_s``, ``python_loop_s``, the
        ratios, ``goal_met`` (integration ≤ duration/1000), agreement with solve_ivp, ...
    """
    import casadi as ca
    from scipy.integrate import solve_ivp

    from dmeda_ctrl.config import Config, ESOGains

    from .closed_loop import closed_loop
    from .compiled import compile_function
    from .reference import circle_reference
    from .simulate import _run_fixed, fixed_step_simulator, rk4_step, simulate

    config = Config(eso=ESOGains.paper())
    loop = closed_loop(config, circle_reference(), "constant")
    n_steps = int(round(duration / dt))
    with tempfile.TemporaryDirectory(prefix="dmeda_bench_") as fresh:  # time a real compilation
        start = time.perf_counter()
        sim = fixed_step_simulator(loop, dt, cache_directory=fresh)
        compile_s = time.perf_counter() - start
        start = time.perf_counter()
        sim = fixed_step_simulator(loop, dt, cache_directory=fresh)
        cached_s = time.perf_counter() - start
    x0, p = loop.x0(), loop.p0
    integ_s, states, integ_cpu = _best(lambda: _run_fixed(loop, sim, x0, p, n_steps, None), repeats)
    simulate_s, _, simulate_cpu = _best(
        lambda: simulate(loop, duration, dt=dt, simulator=sim), max(1, repeats // 2)
    )

    ivp_T = min(duration, 10.0) if quick else duration
    consts = PaperLoopConstants(config)
    start = time.perf_counter()
    sol = solve_ivp(
        numpy_closed_loop_rhs, (0.0, ivp_T), x0, method="RK45", rtol=1e-8, atol=1e-10, args=(consts,)
    )
    ivp_s = (time.perf_counter() - start) * duration / ivp_T
    k_ivp = int(round(ivp_T / dt))
    agreement = float(np.max(np.abs(sol.y[:, -1] - states[k_ivp])))

    step = rk4_step(loop.f_noisy, dt)
    py_steps = min(n_steps, 2000) if quick else n_steps
    zero = np.zeros(2)

    def python_loop():
        x = x0
        for k in range(py_steps):
            x = step(x, k * dt, p, zero)
        return np.asarray(x).ravel()

    start = time.perf_counter()
    x_py = python_loop()
    py_s = (time.perf_counter() - start) * n_steps / py_steps
    py_agreement = float(np.max(np.abs(x_py - states[py_steps])))
    step = compile_function(step).function  # same loop, native step: isolates Python overhead
    start = time.perf_counter()
    python_loop()
    py_native_s = (time.perf_counter() - start) * n_steps / py_steps

    return {
        "duration_s": duration,
        "dt": dt,
        "steps": n_steps,
        "cores": os.cpu_count(),
        "compiled": sim.compiled,
        "compile_s": compile_s,
        "load_cached_s": cached_s,
        "compiled_integration_s": integ_s,
        "compiled_simulate_s": simulate_s,
        "compiled_integration_cpu_s": integ_cpu,
        "compiled_simulate_cpu_s": simulate_cpu,
        "realtime_factor": duration / integ_s,
        "goal_s": duration / 1000.0,
        "goal_met": bool(integ_s <= duration / 1000.0),
        "solve_ivp_s": ivp_s,
        "solve_ivp_extrapolated": ivp_T < duration,
        "solve_ivp_nfev": int(sol.nfev),
        "solve_ivp_vs_rk4_max_state_diff": agreement,
        "python_loop_s": py_s,
        "python_loop_extrapolated": py_steps < n_steps,
        "python_loop_vs_chunk_max_state_diff": py_agreement,
        "python_loop_compiled_step_s": py_native_s,
        "speedup_vs_solve_ivp": ivp_s / integ_s,
        "speedup_vs_python_loop": py_s / integ_s,
        "casadi_version": ca.__version__,
        "note": "wall-clock minima on a shared machine; re-run with "
        "python -c 'from dmeda_ctrl.models.benchmark import speed_benchmark as b; print(b())'",
    }
