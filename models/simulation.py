"""Simulation of a :class:`~.tracking_loop.ClosedLoop`: fast fixed-step RK4 or accurate CVODES.

Fixed step (``method="rk4"``)
    The compiled, cached chunk simulator of :mod:`.fixed_step`: one classical RK4 step
    ``mapaccum``-ed over chunks of steps, recording each sample's states *and* outputs, so
    a run is the integration plus a streaming metric pass (:mod:`.metrics`).  The
    simulator is built once per closed loop, step, chunking and delay method (a repeated
    ``simulate`` does not rebuild it; a new process loads the compiled library from disk).
    The last RK4 stage of a step is evaluated an instant (1e-9·dt) before the step's end,
    so a disturbance edge on the time grid takes effect exactly at the step it starts; edges
    between grid points cost O(dt) as in any fixed-step scheme.  The measurement-noise sample
    is held over each step.  An actuation delay is exact (shift register of
    ``D = round(delay/dt)`` steps filled at ``t0`` with the initial value, constant history);
    ``delay_method="pade"`` integrates the Padé model of ``ClosedLoop.f`` instead.
Accurate (``method="cvodes"``)
    CasADi's CVODES integrator on ``ClosedLoop.f`` (delay as Padé approximant; no noise),
    integrated piecewise between the jump times of the disturbance profile (so the square
    wave's discontinuities never sit inside an integration interval) and in pieces of
    output samples, each checked as it comes.  Bounded work: at most ``max_steps`` internal
    steps between two output samples and ``wall_time`` seconds in all
    (``$DMEDA_CVODES_WALL_TIME``, default 600 s), each with a one-line error.
Validity
    Every run is watched by the divergence monitor (:mod:`.monitor`): a run that diverges or
    whose fixed step is unstable raises :class:`~dmeda_ctrl.errors.DivergenceError` (never
    a result of garbage).
"""

from __future__ import annotations

import math
import os
import time
import weakref
from typing import Any, NoReturn

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ConfigError, DivergenceError, ModelError, SimulationError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_positive
from dmeda_ctrl.rng import make_rng

from .fixed_step import DELAY_METHODS, FixedStepSimulator, fixed_step_simulator, initial_state, integrate
from .integrators import rk4_step
from .metrics import MetricsAccumulator
from .monitor import DivergenceMonitor, MonitorOptions, divergence_monitor
from .results import SimulationResult, assemble_result, cached_output_function, output_function, record_result
from .tracking_loop import ClosedLoop

__all__ = [
    "SimulationResult",
    "simulate",
    "check_run",
    "rk4_step",
    "FixedStepSimulator",
    "fixed_step_simulator",
    "output_function",
    "CVODES_MAX_STEPS",
    "cvodes_wall_time",
]  # SimulationResult, rk4_step, output_function, fixed_step_simulator re-exported for users

_METHODS = ("rk4", "cvodes")
#: Default bound on CVODES' internal steps between two output samples.
CVODES_MAX_STEPS = 100_000
#: Output samples (and simulated seconds) per CVODES call: the granularity of the checks and
#: of the wall-time limit.
_CVODES_PIECE = 500
_CVODES_PIECE_SECONDS = 0.5
_INTEGRATORS: weakref.WeakKeyDictionary[ClosedLoop, dict[tuple[Any, ...], ca.Function]] = (
    weakref.WeakKeyDictionary()
)


def cvodes_wall_time() -> float:
    """Wall-time limit of one CVODES run [s]: ``$DMEDA_CVODES_WALL_TIME``, default 600.

    Returns
    -------
    float
        Seconds.
    """
    env = os.environ.get("DMEDA_CVODES_WALL_TIME", "").strip()
    if not env:
        return 600.0
    try:
        return require_positive("DMEDA_CVODES_WALL_TIME", float(env))
    except ValueError:
        raise ConfigError(f"DMEDA_CVODES_WALL_TIME must be a number of seconds > 0, got {env!r}") from None


def check_run(duration: Any, dt: Any, method: str = "rk4", delay: float = 0.0) -> tuple[float, float, int]:
    """Validate a run's time settings before any work; returns ``(duration, dt, steps)``.

    Parameters
    ----------
    duration : float
        Simulated time [s] (> 0).
    dt : float
        Step / output interval [s] (> 0, smaller than *duration*).
    method : {"rk4", "cvodes"}
        Integration method.
    delay : float
        Actuation delay of the closed loop [s] (must be shorter than *duration*).

    Returns
    -------
    tuple
        ``(duration, dt, n_steps)``.

    Raises
    ------
    ConfigError, ModelError, LimitError
        Non-positive or non-finite values, unknown method, ``dt ≥ duration``,
        ``delay ≥ duration``, more samples than the ``samples`` limit.
    """
    duration = require_positive("duration", duration)
    dt = require_positive("dt", dt)
    if method not in _METHODS:
        raise ModelError(f"method must be one of {', '.join(_METHODS)}, got {method!r}")
    if dt >= duration:
        raise ModelError(f"dt ({dt:g} s) must be smaller than the duration ({duration:g} s)")
    if delay >= duration:
        raise ModelError(f"the delay ({delay:g} s) must be shorter than the duration ({duration:g} s)")
    # - 1e-9: a duration that is a whole number of steps up to rounding (1.0 / 0.1 is
    # 10.000000000000002 in floats) must not get an extra step from the ceil below
    n_steps = duration / dt - 1e-9
    check_limit("samples", n_steps + 1, f"a simulation of {duration:g} s at dt = {dt:g} s")
    return duration, dt, int(math.ceil(n_steps))


def _vectors(loop: ClosedLoop, p: Any, x0: Any, initial_offset: float) -> tuple[np.ndarray, np.ndarray]:
    p = loop.p0 if p is None else np.asarray(p, dtype=float).ravel()
    if p.size != loop.p0.size or not np.all(np.isfinite(p)):
        raise ModelError(f"p must be {loop.p0.size} finite numbers ({', '.join(loop.parameter_names)})")
    x0 = loop.x0(initial_offset) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x0.size != loop.n_states or not np.all(np.isfinite(x0)):
        raise ModelError(f"x0 must be {loop.n_states} finite numbers ({', '.join(loop.state_names)})")
    return p, x0


def _meta(loop: ClosedLoop, method: str, dt: float, duration: float, seed: Any) -> dict[str, Any]:
    meta: dict[str, Any] = {
        "method": method,
        "dt": dt,
        "duration": duration,
        "seed": int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else None,
        "controller": loop.controller.name,
        "reference": loop.reference.name,
        "disturbance": loop.disturbance.name,
        "noise": loop.options.noise,
        "torque_limit": loop.options.torque_limit,
        "use_eso": loop.options.use_eso,
        "delay_signal": loop.options.delay_signal,
    }
    return meta


_DEFAULT_MONITOR = MonitorOptions()


def _monitor_options(monitor: bool | MonitorOptions) -> MonitorOptions | None:
    if isinstance(monitor, MonitorOptions):
        return monitor
    if monitor is True:
        return _DEFAULT_MONITOR
    if monitor is False:
        return None
    raise ModelError(f"monitor must be True, False or MonitorOptions, got {monitor!r}")


def _final_check(times: np.ndarray, states: np.ndarray) -> None:
    """Without the monitor: at least refuse non-finite states."""
    if not np.all(np.isfinite(states)):
        bad = int(np.argmax(~np.all(np.isfinite(states), axis=1)))
        raise DivergenceError(
            f"diverged at t = {times[bad]:.6g} s: non-finite state; try --dt / --method cvodes",
            t=float(times[bad]),
            reason="non-finite state",
        )


def _simulate_fixed(
    loop: ClosedLoop,
    sim: FixedStepSimulator,
    x0: np.ndarray,
    p: np.ndarray,
    n_steps: int,
    seed: Any,
    options: MonitorOptions | None,
    meta: dict[str, Any],
) -> SimulationResult:
    x_start = initial_state(loop, sim, x0, p)
    times = loop.t0 + sim.dt * np.arange(n_steps + 1, dtype=float)  # a float arange: 10x faster
    mon: DivergenceMonitor | None = None
    if options is not None:
        mon = divergence_monitor(loop, n_steps * sim.dt, sim.dt, "rk4", x0, p, bool(sim.n_shift), options)
        head = x_start[loop.n_core : loop.n_core + sim.delay_width] if sim.n_shift else None
        mon.start(loop.t0, x_start[: sim.n_record], head)
    # the metrics take each chunk while it is still in the cache (as a batch run does)
    metrics = MetricsAccumulator(loop.t0, loop.disturbance.profile.edges_until(float(times[-1])))

    # without the monitor, a chunk whose state sums are finite has only finite states (a NaN
    # or ±inf sample makes its sum non-finite); the others are scanned after the run
    suspect: list[slice] = []
    done = 0  # samples of the chunks before this one

    def on_chunk(chunk_times: np.ndarray, rec: dict[str, np.ndarray], extremes: np.ndarray | None) -> None:
        nonlocal done
        rows = sim.signals(rec)
        k0, done = done, done + chunk_times.size
        if mon is not None:
            mon.check_chunk(chunk_times, rows["states"], rows.get("applied"), extremes)
        elif extremes is None or not np.isfinite(extremes[2]).all():
            suspect.append(slice(k0, done))
        metrics.add(chunk_times, rows["states"], rows["ref"], rows["e"], rows["z2"], rows["xt"], rows["vc"])

    noise = (loop.options.noise, make_rng(seed)) if loop.options.noise > 0 else None
    rec = integrate(sim, x_start, p, n_steps + 1, loop.t0, noise, on_chunk)
    if mon is None:
        for part in suspect:  # in time order: the first non-finite sample is reported
            _final_check(times[part], rec["states"][part])
    else:
        meta["monitor"] = mon.summary()
    meta.update(compiled=sim.compiled, compile_seconds=sim.compile_seconds)
    if sim.n_shift:
        meta.update(delay=sim.n_shift * sim.dt, delay_method="shift")
    elif loop.options.delay > 0:
        meta.update(delay=loop.options.delay, delay_method=f"pade{loop.options.pade_order}")
    else:
        meta["delay"] = 0.0
    return record_result(loop, times, rec, meta, metrics.result())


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
    monitor: bool | MonitorOptions = True,
    max_steps: int = CVODES_MAX_STEPS,
    wall_time: float | None = None,
) -> SimulationResult:
    """Simulate *loop* for *duration* seconds from ``loop.t0``.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    duration, dt : float
        Simulated time [s] (> 0); fixed step (``rk4``) or sampling interval (``cvodes``) [s].
    method : {"rk4", "cvodes"}
        Integration method.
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
        A simulator of this *loop* and *dt* (default: the cached one).
    compile : bool
        Compile the fixed-step path to native code.
    monitor : bool or MonitorOptions
        Watch the run for divergence (:mod:`.monitor`); ``False``: the non-finite check only.
    max_steps, wall_time : int, float
        CVODES budget: internal steps between two samples; seconds (:func:`cvodes_wall_time`).

    Returns
    -------
    SimulationResult
        The time series (states, reference, commands, torques, disturbance estimate,
        errors), the tracking metrics of the run and its metadata.

    Raises
    ------
    ModelError, ConfigError, LimitError
        Bad arguments (before any work).
    DivergenceError, SimulationError
        Diverged / unstable fixed step (one line with time and reason); CVODES failed or
        exceeded its budget.

    See Also
    --------
    dmeda_ctrl.models.tracking_loop.closed_loop : Build the loop.
    dmeda_ctrl.models.batch.simulate_batch : One run per parameter set.
    dmeda_ctrl.fmu.master.cosimulate : The same loop with the plant as an FMU.

    Examples
    --------
    Start 0.1 m beside a straight line and watch the error shrink (``compile=False`` skips
    the native build, which a one-second run does not repay):

    >>> import dmeda_ctrl as dc
    >>> loop = dc.closed_loop(reference="line")
    >>> result = dc.simulate(loop, 1.0, dt=0.002, initial_offset=0.1, compile=False)
    >>> float(result.t[-1]), result.states.shape
    (1.0, (501, 9))
    >>> print(f"{result.metrics.position_error_max:.2f} m -> {result.metrics.position_error_final:.3f} m")
    0.10 m -> 0.019 m
    """
    duration, dt, n_steps = check_run(duration, dt, method, loop.options.delay)
    if delay_method not in DELAY_METHODS:
        raise ModelError(f"delay_method must be one of {', '.join(DELAY_METHODS)}, got {delay_method!r}")
    p, x0 = _vectors(loop, p, x0, initial_offset)
    if method == "cvodes" and loop.options.noise > 0:
        raise ModelError("measurement noise needs method='rk4' (the fixed-step path)")
    options = _monitor_options(monitor)
    meta = _meta(loop, method, dt, duration, seed)
    if method == "rk4":
        sim = simulator or fixed_step_simulator(loop, dt, delay_method, compile=compile)
        if not math.isclose(sim.dt, dt):
            raise ModelError(f"simulator was built for dt={sim.dt:g}, not {dt:g}")
        return _simulate_fixed(loop, sim, x0, p, n_steps, seed, options, meta)
    wall = cvodes_wall_time() if wall_time is None else require_positive("wall_time", wall_time)
    rtol, atol = require_positive("rtol", rtol), require_positive("atol", atol)
    meta.update(rtol=rtol, atol=atol, max_steps=int(max_steps))
    return _simulate_cvodes(
        loop, x0, p, n_steps, dt, (rtol, atol), (int(max_steps), wall), options, meta, compile
    )


def _simulate_cvodes(
    loop: ClosedLoop,
    x0: np.ndarray,
    p: np.ndarray,
    n_steps: int,
    dt: float,
    tol: tuple[float, float],
    budget: tuple[int, float],
    options: MonitorOptions | None,
    meta: dict[str, Any],
    compile: bool,
) -> SimulationResult:
    times = loop.t0 + dt * np.arange(n_steps + 1, dtype=float)
    mon = divergence_monitor(loop, n_steps * dt, dt, "cvodes", x0, p, False, options) if options else None
    states = _run_cvodes(loop, x0, p, times, tol, budget, mon)
    if mon is None:
        _final_check(times, states)
    else:
        meta["monitor"] = mon.summary()
    if loop.options.delay > 0:
        meta.update(delay=loop.options.delay, delay_method=f"pade{loop.options.pade_order}")
    else:
        meta["delay"] = 0.0
    out = cached_output_function(loop, min(times.size, 2000), compile=compile)
    return assemble_result(loop, times, states, p, meta, outputs=out)


# --------------------------------------------------------------------------- CVODES
def _cvodes_integrator(
    loop: ClosedLoop, offsets: tuple[float, ...], tol: tuple[float, float], max_steps: int
) -> ca.Function:
    """CVODES on ``ẋ = f(x, t_a + τ, p)`` from τ = 0 to the grid *offsets* (cached per loop)."""
    cache = _INTEGRATORS.setdefault(loop, {})
    key = (offsets, tol, max_steps)
    found = cache.get(key)
    if found is not None:
        return found
    x, tau = ca.SX.sym("x", loop.n_states), ca.SX.sym("tau")
    pp, ta = ca.SX.sym("p", loop.p0.size), ca.SX.sym("t_a")
    dae = {"x": x, "t": tau, "p": ca.vertcat(pp, ta), "ode": loop.f(x, ta + tau, pp)}
    opts = {"reltol": tol[0], "abstol": tol[1], "max_num_steps": int(max_steps)}
    integ = ca.integrator("closed_loop_cvodes", "cvodes", dae, 0.0, list(offsets), opts)
    if len(cache) > 16:
        cache.clear()
    cache[key] = integ
    return integ


def _pieces(times: np.ndarray, bounds: list[float], dt: float) -> list[tuple[float, np.ndarray, float]]:
    """(start, sample indices, end) pieces: between jump times, at most _CVODES_PIECE samples
    and about _CVODES_PIECE_SECONDS of simulated time."""
    out = []
    size = max(1, min(_CVODES_PIECE, int(round(_CVODES_PIECE_SECONDS / dt))))
    for a, b in zip(bounds[:-1], bounds[1:]):
        # relative slack: a sample time equal to the bound b up to rounding belongs to this piece
        idx = np.flatnonzero((times > a) & (times <= b + 1e-12 * max(1.0, abs(b))))
        start = a
        for k in range(0, max(idx.size, 1), size):
            part = idx[k : k + size]
            last = k + size >= idx.size
            end = b if last else float(times[part[-1]])
            out.append((start, part, end))
            if part.size:
                start = float(times[part[-1]])
    return out


class _TooMuchWork(Exception):
    """CVODES hit max_steps inside a piece."""


def _cvodes_piece(
    loop: ClosedLoop,
    xk: np.ndarray,
    p: np.ndarray,
    a: float,
    offsets: tuple[float, ...],
    tol: tuple[float, float],
    max_steps: int,
) -> np.ndarray:
    """States at ``a + offsets`` from *xk* at *a* (columns)."""
    try:
        return np.asarray(_cvodes_integrator(loop, offsets, tol, max_steps)(x0=xk, p=np.append(p, a))["xf"])
    except RuntimeError as exc:
        text = str(exc)
        if "TOO_MUCH_WORK" in text or "too much work" in text.lower():
            raise _TooMuchWork() from None
        last = text.splitlines()[-1] if text else repr(exc)
        raise SimulationError(f"CVODES failed after t = {a:g} s: {last}") from None


def _too_much_work(a: float, max_steps: int) -> SimulationError:
    return SimulationError(
        f"CVODES needed more than {max_steps} steps between two output samples after t = {a:.6g} s "
        "(stiff or diverging); raise max_steps, loosen rtol/atol or use --method rk4 with a small --dt"
    )


def _sample_by_sample(
    loop: ClosedLoop, xk: np.ndarray, p: np.ndarray, a: float, times: np.ndarray, idx: np.ndarray,
    out: np.ndarray, ctx: tuple[tuple[float, float], int, DivergenceMonitor | None],
) -> NoReturn:  # fmt: skip
    """Redo a piece that ran out of steps one sample at a time, checking each sample: a
    diverging solution is reported as such (not as a step-budget failure)."""
    tol, max_steps, mon = ctx
    start = a
    for k in idx:
        try:
            res = _cvodes_piece(loop, xk, p, start, (float(times[k]) - start,), tol, max_steps)
        except _TooMuchWork:
            raise _too_much_work(start, max_steps) from None
        out[k] = xk = res[:, -1]
        if mon is not None:
            mon.check_chunk(times[k : k + 1], out[k : k + 1])
        start = float(times[k])
    raise _too_much_work(start, max_steps)  # the piece's end (a jump time) was the hard part


def _run_cvodes(
    loop: ClosedLoop,
    x0: np.ndarray,
    p: np.ndarray,
    times: np.ndarray,
    tol: tuple[float, float],
    budget: tuple[int, float],
    mon: DivergenceMonitor | None,
) -> np.ndarray:
    max_steps, wall = budget
    t0, t_end = float(times[0]), float(times[-1])
    dt = float(times[1] - times[0])
    edges = [e for e in loop.disturbance.profile.edges_until(t_end) if t0 < e < t_end]
    out = np.empty((times.size, loop.n_states))
    out[0] = x0
    if mon is not None:
        mon.start(t0, x0)
    xk, begin = np.asarray(x0, dtype=float), time.perf_counter()
    for a, idx, b in _pieces(times, [t0, *sorted(set(edges)), t_end], dt):
        grid = list(times[idx] - a)
        if idx.size == 0 or times[idx[-1]] < b:
            grid.append(b - a)
        offsets = tuple(round(g / dt, 9) * dt for g in grid)
        try:
            res = _cvodes_piece(loop, xk, p, a, offsets, tol, max_steps)
        except _TooMuchWork:
            _sample_by_sample(loop, xk, p, a, times, idx, out, (tol, max_steps, mon))
        out[idx] = res[:, : idx.size].T
        xk = res[:, -1]
        if mon is not None and idx.size:
            mon.check_chunk(times[idx], out[idx])
        elapsed = time.perf_counter() - begin
        if elapsed > wall and b < t_end:
            raise SimulationError(
                f"CVODES stopped at t = {b:.6g} s of {t_end:g} s after {elapsed:.3g} s of wall time "
                f"(limit {wall:g} s; set DMEDA_CVODES_WALL_TIME or wall_time= to raise it)"
            )
    return out
