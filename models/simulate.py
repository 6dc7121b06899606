"""Simulation of a :class:`~.closed_loop.ClosedLoop`: fast fixed-step RK4 or accurate CVODES.

Fixed step (``method="rk4"``)
    One classical RK4 step Function of the closed loop, ``mapaccum``-ed over a chunk of
    steps and compiled once to native code (:func:`~.compiled.compile_function`, cached on
    disk; CasADi VM fallback without a compiler).  Long runs are split into chunks so the
    memory stays bounded.  The last RK4 stage of a step is evaluated an instant
    (1e-9·dt) before the step's end, so a disturbance edge on the time grid takes effect
    exactly at the step it starts (not a quarter step early); edges between grid points cost
    O(dt) as in any fixed-step scheme.  The measurement-noise sample is held over each step.  An
    actuation delay is exact here: the commanded torque sampled at the start of each step
    (or the kinematic command, ``delay_signal="command"``) goes through a shift register of
    ``D = round(delay/dt)`` steps, filled at ``t0`` with the initial value (constant
    history); only the core states and the applied value are stored per step, so memory
    does not grow with D.  ``delay_method="pade"`` integrates the Padé model of
    ``ClosedLoop.f`` instead.
Accurate (``method="cvodes"``)
    CasADi's CVODES integrator on ``ClosedLoop.f`` (delay as Padé approximant; no noise),
    integrated piecewise between the jump times of the disturbance profile so that the
    square wave's discontinuities never sit inside an integration interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError, SimulationError
from dmeda_ctrl.options import require_positive
from dmeda_ctrl.rng import make_rng

from .closed_loop import ClosedLoop
from .compiled import compile_function
from .evaluate import call_into
from .integrators import rk4_expr, rk4_step
from .results import SimulationResult, assemble_result, output_function

__all__ = [
    "SimulationResult",
    "simulate",
    "rk4_step",
    "FixedStepSimulator",
    "fixed_step_simulator",
    "output_function",
]  # SimulationResult, rk4_step, output_function re-exported for users

_METHODS = ("rk4", "cvodes")
_DELAY_METHODS = ("shift", "pade")
#: Doubles per chunk of stored states (bounds the memory of long runs).
_CHUNK_DOUBLES = 2_000_000


def _shift_step(loop: ClosedLoop, dt: float, n_shift: int) -> ca.Function:
    """RK4 step on ``[x_core; buffer]`` with the delayed signal shifted by *n_shift* steps.

    Returns ``(x, t, p, noise) -> (x_next, y)`` with ``y = [x_core_next; applied]``, the
    applied (delayed) value being the one used during this step.
    """
    n, w = loop.n_core, loop.delay_width
    xb = ca.SX.sym("x", n + w * n_shift)
    t, p, noise = ca.SX.sym("t"), ca.SX.sym("p", loop.p0.size), ca.SX.sym("noise", 2)
    xk, buf = xb[:n], xb[n:]
    applied = buf[0:w]
    _, fresh = loop.core(xk, t, p, noise, applied)
    x_next = rk4_expr(lambda xx, tt: loop.core(xx, tt, p, noise, applied)[0], xk, t, dt)
    out = ca.vertcat(x_next, buf[w:], fresh)
    return ca.Function(
        "rk4_shift_step",
        [xb, t, p, noise],
        [out, ca.vertcat(x_next, applied)],
        ["x", "t", "p", "noise"],
        ["x_next", "y"],
        {"cse": True},
    )


@dataclass(frozen=True, eq=False)
class FixedStepSimulator:
    """A compiled chunk of fixed RK4 steps of one closed loop.

    Attributes
    ----------
    chunk : casadi.Function
        ``sim_chunk(x0, t[1×M], p, noise[2×M]) -> (x_last, Y[k×M])``: the integrator state
        after the chunk and the recorded values after each step (the states; with a shift
        register the core states and the applied delayed signal, so the register itself is
        never stored per step).
    step : casadi.Function
        The single step ``(x, t, p, noise) -> x_next`` (shift register: ``(x_next, y)``).
    outputs : casadi.Function
        ``loop.outputs`` (``loop.core_outputs`` with a shift register) mapped over
        *steps_per_chunk* samples (compiled).
    dt : float
    steps_per_chunk : int
    n_shift : int
        Delay in steps (0: no shift register).
    compiled : bool
    compile_seconds : float
    """

    chunk: ca.Function
    step: ca.Function
    outputs: ca.Function
    dt: float
    steps_per_chunk: int
    n_shift: int
    compiled: bool
    compile_seconds: float


def fixed_step_simulator(
    loop: ClosedLoop,
    dt: float = 1e-3,
    delay_method: str = "shift",
    compile: bool = True,
    steps_per_chunk: int | None = None,
    cache_directory: str | Path | None = None,
) -> FixedStepSimulator:
    """Build (and compile) the chunked RK4 integrator of *loop*.

    Parameters
    ----------
    loop : ClosedLoop
    dt : float
        Step [s].
    delay_method : {"shift", "pade"}
        How an actuation delay is represented (module docstring).
    compile : bool
        Compile to native code (default) or run in the CasADi VM.
    steps_per_chunk : int, optional
        Steps per compiled chunk (default: bounded by the stored-state memory, ≤ 10 000).
    cache_directory : path-like, optional
        Folder of the compiled libraries (default :func:`~.compiled.cache_dir`).
    """
    if delay_method not in _DELAY_METHODS:
        raise ModelError(f"delay_method must be one of {', '.join(_DELAY_METHODS)}, got {delay_method!r}")
    n_shift = 0
    if loop.options.delay > 0 and delay_method == "shift":
        n_shift = max(1, int(round(loop.options.delay / dt)))
        step = _shift_step(loop, dt, n_shift)
        acc_step = step
    else:
        step = rk4_step(loop.f_noisy, dt)
        xs_ = [ca.SX.sym(step.name_in(i), step.sparsity_in(i)) for i in range(4)]
        nxt = step(*xs_)
        acc_step = ca.Function("rk4_rec_step", xs_, [nxt, nxt])
    n_x = step.numel_in(0)
    m = steps_per_chunk or int(min(10_000, max(100, _CHUNK_DOUBLES // n_x)))
    acc = acc_step.mapaccum("sim_chunk_acc", m, 1)
    xs, ts = ca.MX.sym("x0", n_x), ca.MX.sym("t", 1, m)
    ps, ns = ca.MX.sym("p", step.sparsity_in(2)), ca.MX.sym("noise", 2, m)
    xall, yall = acc(xs, ts, ca.repmat(ps, 1, m), ns)
    chunk = ca.Function(
        "sim_chunk", [xs, ts, ps, ns], [xall[:, m - 1], yall], ["x0", "t", "p", "noise"], ["x_last", "Y"]
    )
    seconds, compiled = 0.0, False
    if compile:
        res = compile_function(chunk, directory=cache_directory)
        chunk, compiled, seconds = res.function, res.compiled, res.seconds
    outputs = output_function(loop, m, compile=compile, cache_directory=cache_directory, core=n_shift > 0)
    return FixedStepSimulator(
        chunk=chunk,
        step=step,
        outputs=outputs,
        dt=float(dt),
        steps_per_chunk=m,
        n_shift=n_shift,
        compiled=compiled,
        compile_seconds=seconds,
    )


def _validate(duration: Any, dt: Any, method: str) -> tuple[float, float]:
    duration = require_positive("duration", duration)
    dt = require_positive("dt", dt)
    if method not in _METHODS:
        raise ModelError(f"method must be one of {', '.join(_METHODS)}, got {method!r}")
    if dt > duration:
        raise ModelError(f"dt ({dt:g} s) must not exceed the duration ({duration:g} s)")
    return duration, dt


def _noise_samples(loop: ClosedLoop, n_steps: int, seed: Any) -> np.ndarray | None:
    level = loop.options.noise
    if level == 0:
        return None
    rng = make_rng(seed)
    return rng.uniform(-level, level, size=(n_steps, 2))


def _run_fixed(
    loop: ClosedLoop,
    sim: FixedStepSimulator,
    x0: np.ndarray,
    p: np.ndarray,
    n_steps: int,
    noise: np.ndarray | None,
) -> np.ndarray:
    """States at the N+1 grid points (with a shift register: ``[x_core, applied]`` rows)."""
    m, dt, t0 = sim.steps_per_chunk, sim.dt, loop.t0
    n_chunks = -(-n_steps // m)
    total = n_chunks * m
    width = sim.chunk.size1_out(1)
    out = np.zeros((total + 1, width))
    x_last = np.array(x0, dtype=float)
    times = t0 + dt * np.arange(total, dtype=float)
    nz = np.zeros((total, 2))
    if noise is not None:
        nz[: noise.shape[0]] = noise
    p = np.ascontiguousarray(p, dtype=float)
    if sim.n_shift:
        n = loop.n_core
        out[0, :n] = x0[:n]
    else:
        out[0] = x0
    for c in range(n_chunks):
        k0 = c * m
        start = x_last.copy()
        call_into(
            sim.chunk, [start, times[k0 : k0 + m], p, nz[k0 : k0 + m]], [x_last, out[k0 + 1 : k0 + 1 + m]]
        )
    if not sim.n_shift:
        return out[: n_steps + 1]
    # y_k (row k+1) holds x_{k+1} and the value applied during step k: realign to t_k
    n, w = loop.n_core, loop.delay_width
    res = np.empty((n_steps + 1, n + w))
    res[:, :n] = out[: n_steps + 1, :n]
    res[:n_steps, n:] = out[1 : n_steps + 1, n:]
    res[n_steps, n:] = out[n_steps + 1, n:] if n_steps < total else x_last[n : n + w]
    return res


def _run_cvodes(
    loop: ClosedLoop,
    x0: np.ndarray,
    p: np.ndarray,
    times: np.ndarray,
    rtol: float,
    atol: float,
    duration: float,
) -> np.ndarray:
    x = ca.SX.sym("x", loop.n_states)
    t = ca.SX.sym("t")
    pp = ca.SX.sym("p", loop.p0.size)
    dae = {"x": x, "t": t, "p": pp, "ode": loop.f(x, t, pp)}
    t0, t_end = times[0], times[-1]
    edges = [e for e in loop.disturbance.profile.edges_until(t0 + duration) if t0 < e < t_end]
    bounds = [t0, *sorted(set(edges)), t_end]
    out = np.empty((times.size, loop.n_states))
    out[0] = x0
    xk = np.asarray(x0, dtype=float)
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 1_000_000}
    for a, b in zip(bounds[:-1], bounds[1:]):
        idx = np.flatnonzero((times > a) & (times <= b + 1e-12 * max(1.0, abs(b))))
        grid = list(times[idx])
        if not grid or grid[-1] < b:
            grid.append(b)
        try:
            integ = ca.integrator("closed_loop_cvodes", "cvodes", dae, float(a), grid, opts)
            res = np.asarray(integ(x0=xk, p=p)["xf"], dtype=float)
        except RuntimeError as exc:
            raise SimulationError(
                f"CVODES failed on [{a:g}, {b:g}] s: {str(exc).splitlines()[-1] if str(exc) else exc}"
            ) from None
        out[idx] = res[:, : idx.size].T
        xk = res[:, -1]
    return out


def simulate(
    loop: ClosedLoop,
    duration: float,
    dt: float = 1e-3,
    method: str = "rk4",
    seed: int | np.random.Generator | None = None,
    x0: np.ndarray | None = None,
    p: np.ndarray | None = None,
    initial_offset: float = 0.0,
    delay_method: str = "shift",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    simulator: FixedStepSimulator | None = None,
    compile: bool = True,
) -> SimulationResult:
    """Simulate *loop* for *duration* seconds from ``loop.t0``.

    Parameters
    ----------
    loop : ClosedLoop
    duration : float
        Simulated time [s] (> 0).
    dt : float
        Fixed step (``rk4``) or output sampling interval (``cvodes``) [s].
    method : {"rk4", "cvodes"}
    seed : int or numpy.random.Generator, optional
        Seed of the measurement noise (only used when ``loop.options.noise > 0``).
    x0 : array_like, optional
        Initial state (default ``loop.x0(initial_offset)``).
    p : array_like, optional
        Parameter vector (default ``loop.p0``; see ``loop.parameter_vector(**named)``).
    initial_offset : float
        Lateral initial offset [m] when *x0* is not given.
    delay_method : {"shift", "pade"}
        Delay representation of the fixed-step path.
    rtol, atol : float
        CVODES tolerances.
    simulator : FixedStepSimulator, optional
        Reuse a compiled simulator (must come from the same *loop* and *dt*).
    compile : bool
        Compile the fixed-step path to native code.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ModelError, ConfigError
        Bad arguments (non-positive duration/dt, NaN, unknown method, wrong sizes, noise
        with cvodes).
    SimulationError
        The integration failed or produced non-finite states.
    """
    duration, dt = _validate(duration, dt, method)
    n_steps = int(math.ceil(duration / dt - 1e-9))
    p = loop.p0 if p is None else np.asarray(p, dtype=float).ravel()
    if p.size != loop.p0.size or not np.all(np.isfinite(p)):
        raise ModelError(f"p must be {loop.p0.size} finite numbers ({', '.join(loop.parameter_names)})")
    noise = _noise_samples(loop, n_steps, seed) if method == "rk4" else None
    if method == "cvodes" and loop.options.noise > 0:
        raise ModelError("measurement noise needs method='rk4' (the fixed-step path)")
    times = loop.t0 + dt * np.arange(n_steps + 1)
    if x0 is None:
        x0 = loop.x0(initial_offset)
    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.size != loop.n_states or not np.all(np.isfinite(x0)):
        raise ModelError(f"x0 must be {loop.n_states} finite numbers ({', '.join(loop.state_names)})")
    meta: dict[str, Any] = {
        "method": method,
        "dt": dt,
        "duration": duration,
        "seed": None,
        "controller": loop.controller.name,
        "reference": loop.reference.name,
        "disturbance": loop.disturbance.name,
        "noise": loop.options.noise,
        "torque_limit": loop.options.torque_limit,
        "use_eso": loop.options.use_eso,
    }
    if isinstance(seed, (int, np.integer)):
        meta["seed"] = int(seed)
    n_shift, applied = 0, None
    if method == "rk4":
        sim = simulator or fixed_step_simulator(loop, dt, delay_method, compile=compile)
        if not math.isclose(sim.dt, dt):
            raise ModelError(f"simulator was built for dt={sim.dt:g}, not {dt:g}")
        n_shift = sim.n_shift
        if n_shift:  # constant history before t0: the register starts full of the initial value
            history = np.tile(loop.delayed_output(x0, loop.t0, p), n_shift)
            rec = _run_fixed(loop, sim, np.concatenate([x0[: loop.n_core], history]), p, n_steps, noise)
            states, applied = rec[:, : loop.n_core], rec[:, loop.n_core :]
        else:
            states = _run_fixed(loop, sim, x0, p, n_steps, noise)
        meta.update(compiled=sim.compiled, compile_seconds=sim.compile_seconds)
    else:
        states = _run_cvodes(loop, x0, p, times, rtol, atol, duration)
        meta.update(rtol=rtol, atol=atol)
    if not np.all(np.isfinite(states)):
        bad = int(np.argmax(~np.all(np.isfinite(states), axis=1)))
        raise SimulationError(
            f"the simulation diverged (non-finite state at t = {times[bad]:.6g} s); "
            "try a smaller dt or method='cvodes'"
        )
    if n_shift:
        meta.update(delay=n_shift * dt, delay_method="shift")
    elif loop.options.delay > 0:
        meta.update(delay=loop.options.delay, delay_method=f"pade{loop.options.pade_order}")
    else:
        meta["delay"] = 0.0
    meta["delay_signal"] = loop.options.delay_signal
    out_fun = (
        sim.outputs if method == "rk4" else output_function(loop, min(times.size, 10_000), compile=compile)
    )
    return assemble_result(loop, times, states, p, meta, noise=noise, applied=applied, outputs=out_fun)
