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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError, SimulationError
from dmeda_ctrl.io import atomic_path

from .closed_loop import ClosedLoop
from .compiled import compile_function

__all__ = ["SimulationResult", "simulate", "rk4_step", "FixedStepSimulator", "fixed_step_simulator",
           "output_function"]

_METHODS = ("rk4", "cvodes")
_DELAY_METHODS = ("shift", "pade")
#: The last RK4 stage is evaluated at t_k + _END·dt, i.e. just before t_{k+1}: a step then
#: sees piecewise-constant inputs (disturbance edges, table kinks) as they are on the open
#: interval (t_k, t_{k+1}), which makes edges lying on the time grid exact.
_END = 1.0 - 1e-9
#: Doubles per chunk of stored states (bounds the memory of long runs).
_CHUNK_DOUBLES = 2_000_000


def rk4_step(f: ca.Function, dt: float, name: str = "rk4_step") -> ca.Function:
    """One RK4 step of ``f(x, t, p, noise, ...) -> xdot`` (extra inputs held constant).

    Returns ``name(x, t, p, noise, ...) -> x_next``.
    """
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    x, t, rest = ins[0], ins[1], ins[2:]
    k1 = f(x, t, *rest)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt, *rest)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt, *rest)
    k4 = f(x + dt * k3, t + _END * dt, *rest)
    x_next = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, ins, [x_next], [f.name_in(i) for i in range(f.n_in())], ["x_next"],
                       {"cse": True})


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

    def rate(xx, tt):
        return loop.core(xx, tt, p, noise, applied)[0]

    k1 = rate(xk, t)
    k2 = rate(xk + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = rate(xk + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = rate(xk + dt * k3, t + _END * dt)
    x_next = xk + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    out = ca.vertcat(x_next, buf[w:], fresh)
    return ca.Function("rk4_shift_step", [xb, t, p, noise], [out, ca.vertcat(x_next, applied)],
                       ["x", "t", "p", "noise"], ["x_next", "y"], {"cse": True})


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


def fixed_step_simulator(loop: ClosedLoop, dt: float = 1e-3, delay_method: str = "shift",
                         compile: bool = True, steps_per_chunk: int | None = None,
                         cache_directory: str | Path | None = None) -> FixedStepSimulator:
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
    chunk = ca.Function("sim_chunk", [xs, ts, ps, ns], [xall[:, m - 1], yall],
                        ["x0", "t", "p", "noise"], ["x_last", "Y"])
    seconds, compiled = 0.0, False
    if compile:
        res = compile_function(chunk, directory=cache_directory)
        chunk, compiled, seconds = res.function, res.compiled, res.seconds
    outputs = output_function(loop, m, compile=compile, cache_directory=cache_directory,
                              core=n_shift > 0)
    return FixedStepSimulator(chunk=chunk, step=step, outputs=outputs, dt=float(dt), steps_per_chunk=m,
                              n_shift=n_shift, compiled=compiled, compile_seconds=seconds)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time series and metrics of one closed-loop simulation.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times [s].
    states : ndarray (N, n)
        Closed-loop states (:attr:`state_names`; the fixed-step shift-register delay keeps
        no delay states).
    state_names : tuple of str
    refs : ndarray (N, 7)
        Reference vector.
    commands : ndarray (N, 2)
        Kinematic command V_c = (v_c, ω_c).
    torques : ndarray (N, 2)
        Applied wheel torques (τ_r, τ_l) [N·m] (after saturation and delay).
    torque_commands : ndarray (N, 2)
        Commanded (saturated) torques before the delay.
    z2 : ndarray (N, 2)
        ESO disturbance estimate on (v, ω).
    xt : ndarray (N, 2)
        True lumped disturbance on (v, ω).
    errors : ndarray (N, 3)
        Robot-frame tracking errors (e_x, e_y, e_θ).
    metrics : TrackingMetrics
        :func:`~.metrics.tracking_metrics` of the run.
    meta : dict
        Method, dt, seed, effective delay, controller, reference, disturbance, ...
    """

    t: np.ndarray
    states: np.ndarray
    state_names: tuple[str, ...]
    refs: np.ndarray
    commands: np.ndarray
    torques: np.ndarray
    torque_commands: np.ndarray
    z2: np.ndarray
    xt: np.ndarray
    errors: np.ndarray
    metrics: Any
    meta: dict[str, Any] = field(default_factory=dict)

    def state(self, name: str) -> np.ndarray:
        """Time series of state *name*."""
        if name not in self.state_names:
            raise ModelError(f"unknown state {name!r}; states: {', '.join(self.state_names)}")
        return self.states[:, self.state_names.index(name)]

    @property
    def position_error(self) -> np.ndarray:
        """Euclidean position error ‖(x, y) − (x_r, y_r)‖ (N,)."""
        return np.hypot(self.states[:, 0] - self.refs[:, 0], self.states[:, 1] - self.refs[:, 1])

    def to_dict(self, series: bool = False) -> dict[str, Any]:
        """Metrics and metadata (plus the time series with ``series=True``)."""
        out = dict(self.metrics.to_dict())
        out["meta"] = dict(self.meta)
        if series:
            out["series"] = {name: col for name, col in self._columns().items()}
        return out

    def _columns(self) -> dict[str, np.ndarray]:
        cols = {"t": self.t}
        cols.update({n: self.states[:, i] for i, n in enumerate(self.state_names)})
        ref_names = ("x_r", "y_r", "theta_r", "v_r", "omega_r", "dv_r", "domega_r")
        cols.update({n: self.refs[:, i] for i, n in enumerate(ref_names)})
        for prefix, arr, names in (("", self.commands, ("v_c", "omega_c")),
                                   ("", self.torques, ("tau_r", "tau_l")),
                                   ("", self.torque_commands, ("tau_r_cmd", "tau_l_cmd")),
                                   ("", self.z2, ("z2_v_est", "z2_omega_est")),
                                   ("", self.xt, ("xt_v", "xt_omega")),
                                   ("", self.errors, ("e_x", "e_y", "e_theta"))):
            cols.update({prefix + n: arr[:, i] for i, n in enumerate(names)})
        cols["position_error"] = self.position_error
        return cols

    def save_csv(self, path: str | Path, every: int = 1) -> Path:
        """Write the time series as CSV (header row; every *every*-th sample), atomically."""
        every = max(1, int(every))
        cols = self._columns()
        data = np.column_stack(list(cols.values()))[::every]
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        return Path(path)

    def plot(self, path: str | Path | None = None):
        """Tracking figure (XY path, position error, v/ω vs commands, z2 vs x_t).

        Saved to *path* when given (atomically); returns the matplotlib Figure.
        """
        from .plots import save_figure, tracking_figure

        title = (f"{self.meta.get('controller', '')} tracking {self.meta.get('reference', '')} "
                 f"(disturbance {self.meta.get('disturbance', '')})")
        fig = tracking_figure(self.t, self.states[:, :5], self.refs, commands=self.commands,
                              z2=self.z2, xt=self.xt, title=title)
        if path is not None:
            save_figure(fig, path)
        return fig


def _validate(duration: Any, dt: Any, method: str) -> tuple[float, float]:
    from dmeda_ctrl.options import require_positive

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
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return rng.uniform(-level, level, size=(n_steps, 2))


def _call_into(fun: ca.Function, args: list[np.ndarray], results: list[np.ndarray]) -> None:
    """Evaluate *fun* on contiguous NumPy buffers (zero-copy, column-major nonzeros)."""
    buf, evaluate = fun.buffer()
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, r in enumerate(results):
        buf.set_res(i, memoryview(r))
    evaluate()


def _run_fixed(loop: ClosedLoop, sim: FixedStepSimulator, x0: np.ndarray, p: np.ndarray,
               n_steps: int, noise: np.ndarray | None) -> np.ndarray:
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
        nz[:noise.shape[0]] = noise
    p = np.ascontiguousarray(p, dtype=float)
    if sim.n_shift:
        n = loop.n_core
        out[0, :n] = x0[:n]
    else:
        out[0] = x0
    for c in range(n_chunks):
        k0 = c * m
        start = x_last.copy()
        _call_into(sim.chunk, [start, times[k0:k0 + m], p, nz[k0:k0 + m]],
                   [x_last, out[k0 + 1:k0 + 1 + m]])
    if not sim.n_shift:
        return out[:n_steps + 1]
    # y_k (row k+1) holds x_{k+1} and the value applied during step k: realign to t_k
    n, w = loop.n_core, loop.delay_width
    res = np.empty((n_steps + 1, n + w))
    res[:, :n] = out[:n_steps + 1, :n]
    res[:n_steps, n:] = out[1:n_steps + 1, n:]
    res[n_steps, n:] = out[n_steps + 1, n:] if n_steps < total else x_last[n:n + w]
    return res


def _run_cvodes(loop: ClosedLoop, x0: np.ndarray, p: np.ndarray, times: np.ndarray,
                rtol: float, atol: float, duration: float) -> np.ndarray:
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
            raise SimulationError(f"CVODES failed on [{a:g}, {b:g}] s: "
                                  f"{str(exc).splitlines()[-1] if str(exc) else exc}") from None
        out[idx] = res[:, :idx.size].T
        xk = res[:, -1]
    return out


def output_function(loop: ClosedLoop, samples: int = 10_000, compile: bool = True,
                    cache_directory: str | Path | None = None, core: bool = False) -> ca.Function:
    """``loop.outputs`` (or ``loop.core_outputs`` with *core*) mapped over *samples* points.

    Compiled (cached) unless ``compile=False``.
    """
    fun = loop.core_outputs if core else loop.outputs
    mapped = fun.map("sim_core_outputs" if core else "sim_outputs", "serial", int(samples), [2], [])
    return compile_function(mapped, directory=cache_directory).function if compile else mapped


def _signals(loop: ClosedLoop, fun: ca.Function, states: np.ndarray, times: np.ndarray,
             p: np.ndarray, noise: np.ndarray | None, applied: np.ndarray | None = None
             ) -> dict[str, np.ndarray]:
    """Evaluate the mapped outputs at every sample (chunked, zero-copy)."""
    n = times.size
    m = fun.size2_in(1)
    total = -(-n // m) * m
    full = np.zeros((total, fun.size1_in(0)))
    full[:n] = states
    ts = np.full(total, times[-1])
    ts[:n] = times
    nz = np.zeros((total, 2))
    if noise is not None:
        k = min(n, noise.shape[0])
        nz[:k] = noise[:k]
    p = np.ascontiguousarray(p, dtype=float)
    args = [full, ts, None, nz]
    if applied is not None:
        ap = np.zeros((total, applied.shape[1]))
        ap[:n] = applied
        args.append(ap)
    res = [np.zeros((total, fun.size1_out(i))) for i in range(fun.n_out())]
    for k0 in range(0, total, m):
        _call_into(fun, [p if a is None else a[k0:k0 + m] for a in args], [r[k0:k0 + m] for r in res])
    return {name: r[:n] for name, r in zip(loop.outputs.name_out(), res)}


def simulate(loop: ClosedLoop, duration: float, dt: float = 1e-3, method: str = "rk4",
             seed: int | np.random.Generator | None = None, x0: np.ndarray | None = None,
             p: np.ndarray | None = None, initial_offset: float = 0.0,
             delay_method: str = "shift", rtol: float = 1e-8, atol: float = 1e-10,
             simulator: FixedStepSimulator | None = None, compile: bool = True) -> SimulationResult:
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
        Parameter vector (default ``loop.p0``; see ``loop.parameters(**named)``).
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
    meta: dict[str, Any] = {"method": method, "dt": dt, "duration": duration, "seed": None,
                            "controller": loop.controller.name, "reference": loop.reference.name,
                            "disturbance": loop.disturbance.name, "noise": loop.options.noise,
                            "torque_limit": loop.options.torque_limit, "use_eso": loop.options.use_eso}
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
            rec = _run_fixed(loop, sim, np.concatenate([x0[:loop.n_core], history]), p, n_steps, noise)
            states, applied = rec[:, :loop.n_core], rec[:, loop.n_core:]
        else:
            states = _run_fixed(loop, sim, x0, p, n_steps, noise)
        meta.update(compiled=sim.compiled, compile_seconds=sim.compile_seconds)
    else:
        states = _run_cvodes(loop, x0, p, times, rtol, atol, duration)
        meta.update(rtol=rtol, atol=atol)
    if not np.all(np.isfinite(states)):
        bad = int(np.argmax(~np.all(np.isfinite(states), axis=1)))
        raise SimulationError(f"the simulation diverged (non-finite state at t = {times[bad]:.6g} s); "
                              "try a smaller dt or method='cvodes'")
    if method == "rk4":
        out_fun = sim.outputs
    else:
        out_fun = output_function(loop, min(times.size, 10_000), compile=compile)
    sig = _signals(loop, out_fun, states, times, p, noise, applied)
    if n_shift:
        meta.update(delay=n_shift * dt, delay_method="shift")
    elif loop.options.delay > 0:
        meta.update(delay=loop.options.delay, delay_method=f"pade{loop.options.pade_order}")
    else:
        meta["delay"] = 0.0
    meta["delay_signal"] = loop.options.delay_signal
    from .metrics import tracking_metrics

    edges = loop.disturbance.profile.edges_until(times[-1])
    metrics = tracking_metrics(times, states[:, :5], sig["ref"], z2=sig["z2"], xt=sig["xt"],
                               edges=edges, commands=sig["vc"])
    names = loop.state_names[:states.shape[1]]
    return SimulationResult(t=times, states=states, state_names=names, refs=sig["ref"],
                            commands=sig["vc"], torques=sig["tau_applied"], torque_commands=sig["tau"],
                            z2=sig["z2"], xt=sig["xt"], errors=sig["e"], metrics=metrics, meta=meta)
