"""Control experiments of the paper (Figs. 9–11, Table 2 control rows), as picklable tasks.

Controllers (the Table 2 / Fig. 9–11 columns): ``dme-da`` with the toolbox's recommended
ESO (the default config: ω_o = ``RECOMMENDED_ESO_BANDWIDTH``, β1 = 2ω_o, β2 = ω_o²), ``dme-da-paper-eso`` (the paper's β1 = 160,
β2 = 110, an extra column), and the three tuned baselines of
:mod:`dmeda_ctrl.models.baselines`.  All share the plant, the paper's kinematic gains, the
paper's constant disturbance ε_d and the fixed RK4 step ``DT`` = 1 ms.

Disturbance estimate of each controller (Fig. 10, Table 2 row 1), always compared with the
true lumped disturbance ``x_t`` on the v channel: DME-DA — the ESO state ``z2``; PID — the
integrator's learnt disturbance ``−K_i ξ``; SMC — the equivalent-control estimate
``−(η s + K sat(s/Φ))``; NN — the network output ``−Ŵᵀφ``
(:func:`dmeda_ctrl.models.baselines.disturbance_estimate_function`).

Repeats (Table 2): repeat r scales the plant's ε_d by a factor ``s_r ~ U(0.8, 1.2)`` (the
controllers keep their nominal design) and, for the noise row, draws its own noise
sequence; the seeds are shared by all controllers of a repeat (common random numbers), so
the Wilcoxon signed-rank test against DME-DA is paired.  The repeats of one (row,
controller) run as one :func:`~dmeda_ctrl.models.batch.simulate_batch` (the parameter sets
differ only in ε_d) whenever the row's metric is a tracking metric of the batch; the
baselines' implied disturbance estimates (square-wave row) need the full series and run
one :func:`control_run` each.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from typing import Any

import numpy as np

from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import SimulationError

__all__ = [
    "DT",
    "CONTROLLER_COLUMNS",
    "SCENARIOS",
    "control_run",
    "control_repeats",
    "scenario_settings",
    "estimate_series",
    "DELAY_AWARE_KF",
]

#: Fixed RK4 step of every control experiment [s].
DT = 1e-3
#: Controller columns (toolbox names); "dme-da-paper-eso" = DME-DA with the paper's ESO gains.
CONTROLLER_COLUMNS = ("dme-da", "dme-da-paper-eso", "pso-ga-pid", "aco-nn", "ga-smc")
#: K_f of the delay-aware DME-DA configuration (K_f·T = 0.5 < π/2 at T = 0.1 s).
DELAY_AWARE_KF = 5.0

#: scenario -> (reference, disturbance, duration full, duration quick, initial offset, noise, delay, at_rest)
SCENARIOS: dict[str, dict[str, Any]] = {
    "fig9_line": dict(reference="line", disturbance="constant", duration=20.0, quick=5.0, offset=0.5),
    "fig9_circle": dict(reference="circle", disturbance="constant", duration=30.0, quick=5.0, offset=0.0),
    "fig10_square": dict(reference="line", disturbance="square", duration=300.0, quick=60.0, offset=0.0),
    "fig11_velocity": dict(
        reference="circle", disturbance="constant", duration=20.0, quick=5.0, offset=0.3, at_rest=True
    ),
    "noise": dict(
        reference="circle", disturbance="constant", duration=30.0, quick=6.0, offset=0.0, noise=0.2
    ),
    "delay": dict(reference="line", disturbance="constant", duration=20.0, quick=5.0, offset=0.5, delay=0.1),
    "delay_aware": dict(
        reference="line",
        disturbance="constant",
        duration=20.0,
        quick=5.0,
        offset=0.5,
        delay=0.1,
        delay_aware=True,
    ),
}


def scenario_settings(name: str, quick: bool) -> dict[str, Any]:
    """Settings of scenario *name* with the duration resolved for *quick*.

    Parameters
    ----------
    name : str
        Key of :data:`SCENARIOS`.
    quick : bool
        Short durations.

    Returns
    -------
    dict
        A copy of the scenario with ``duration`` [s] set and ``noise``, ``delay``,
        ``at_rest``, ``delay_aware`` defaulted.
    """
    s = dict(SCENARIOS[name])
    s["duration"] = s.pop("quick") if quick else s["duration"]
    s.setdefault("noise", 0.0)
    s.setdefault("delay", 0.0)
    s.setdefault("at_rest", False)
    s.setdefault("delay_aware", False)
    return s


def _config(column: str, delay_aware: bool):
    config = default_config()
    if column == "dme-da-paper-eso":
        config = dataclasses.replace(config, eso=ESOGains.paper())
    if delay_aware and column.startswith("dme-da"):
        config = dataclasses.replace(
            config, dynamic=dataclasses.replace(config.dynamic, kv=DELAY_AWARE_KF, komega=DELAY_AWARE_KF)
        )
    return config


@lru_cache(maxsize=32)
def _loop(column: str, reference: str, disturbance: str, noise: float, delay: float, delay_aware: bool):
    from dmeda_ctrl.models.baselines import baseline_controller, baseline_gains, delay_aware_gains
    from dmeda_ctrl.models.simulation import fixed_step_simulator
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

    config = _config(column, delay_aware)
    ctrl: Any
    if column.startswith("dme-da"):
        ctrl = "dme-da"
    else:
        gains = baseline_gains(column)
        if delay_aware:
            gains = delay_aware_gains(column, gains, delay)
        ctrl = baseline_controller(column, config, gains)
    eso_input = "applied" if (delay_aware and delay > 0) else "commanded"
    options = ClosedLoopOptions(noise=noise, delay=delay, eso_input=eso_input)
    loop = closed_loop(config, reference, disturbance, ctrl, options)
    return loop, fixed_step_simulator(loop, DT)


def estimate_series(column: str, loop: Any, result: Any) -> np.ndarray:
    """The controller's disturbance estimate (N, 2) on a simulated run (module docstring).

    Parameters
    ----------
    column : str
        Controller column.
    loop : ClosedLoop
        Its closed loop.
    result : SimulationResult
        The run.

    Returns
    -------
    ndarray (N, 2)
        One row per sample of *result*, columns the v and ω channels.
    """
    from dmeda_ctrl.models.baselines import controller_disturbance_estimate

    return controller_disturbance_estimate(loop, result)


def _lateral_at(result, x_value: float) -> float:
    """|e_y| when the robot's x first reaches *x_value* (line along +x)."""
    x = result.states[:, 0]
    idx = np.flatnonzero(x >= x_value)
    return float(abs(result.errors[idx[0], 1])) if idx.size else math.nan


def _settling_time(t: np.ndarray, err: np.ndarray, tol: float) -> float:
    """First time after which |err| stays below *tol* (NaN if never)."""
    bad = np.flatnonzero(np.abs(err) >= tol)
    if bad.size == 0:
        return 0.0
    if bad[-1] + 1 >= t.size:
        return math.nan
    return float(t[bad[-1] + 1] - t[0])


def _series(result, est: np.ndarray | None, every: int) -> dict[str, list]:
    s = slice(None, None, every)
    out = {
        "t": result.t[s],
        "x": result.states[s, 0],
        "y": result.states[s, 1],
        "v": result.states[s, 3],
        "omega": result.states[s, 4],
        "x_r": result.refs[s, 0],
        "y_r": result.refs[s, 1],
        "v_r": result.refs[s, 3],
        "omega_r": result.refs[s, 4],
        "position_error": result.position_error[s],
        "xt_v": result.xt[s, 0],
    }
    if est is not None:
        out["d_hat_v"] = est[s, 0]
    return {k: np.asarray(v, dtype=float).round(6).tolist() for k, v in out.items()}


def control_run(
    scenario: str,
    column: str,
    seed: int,
    quick: bool = False,
    disturbance_scale: float = 1.0,
    series_every: int = 0,
) -> dict[str, Any]:
    """One simulation of *column* in *scenario*; returns scalar metrics (and a series).

    Parameters
    ----------
    scenario : str
        Key of :data:`SCENARIOS`.
    column : str
        One of :data:`CONTROLLER_COLUMNS`.
    seed : int
        Noise seed (noise scenario) — recorded for every scenario.
    quick : bool
        Short durations.
    disturbance_scale : float
        Factor on the plant's ε_d (the Table 2 repeats).
    series_every : int
        If > 0, also return the time series down-sampled by this factor (figures).

    Returns
    -------
    dict
        Scenario, controller, seed, scale, ``diverged`` (with the monitor's ``error``), the
        tracking metrics and the scenario's extra quantities.
    """
    from dmeda_ctrl.models.simulation import simulate

    s = scenario_settings(scenario, quick)
    loop, sim = _loop(column, s["reference"], s["disturbance"], s["noise"], s["delay"], s["delay_aware"])
    p = np.array(loop.p0, dtype=float)
    for name in ("disturbance_x", "disturbance_y", "disturbance_theta"):
        p[loop.parameter_names.index(name)] *= disturbance_scale
    x0 = loop.x0(s["offset"], at_rest=s["at_rest"])
    out: dict[str, Any] = {
        "scenario": scenario,
        "controller": column,
        "seed": int(seed),
        "disturbance_scale": float(disturbance_scale),
        "duration": s["duration"],
        "diverged": False,
    }
    try:
        res = simulate(loop, s["duration"], dt=DT, simulator=sim, x0=x0, p=p, seed=int(seed))
    except SimulationError as exc:
        out.update(diverged=True, error=str(exc))
        return out
    m = res.metrics
    out.update(
        position_error_max=m.position_error_max,
        position_error_rms=m.position_error_rms,
        steady_position_error_max=m.steady_position_error_max,
        lateral_error_max=m.lateral_error_max,
        overshoot_percent=m.overshoot_percent,
        velocity_error_rms=m.velocity_error_rms,
        angular_velocity_error_rms=m.angular_velocity_error_rms,
        itae_position=m.itae_position,
    )
    est = _scenario_extras(scenario, column, loop, res, out)
    if series_every > 0:
        out["series"] = _series(res, est, series_every)
    return out


def _scenario_extras(
    scenario: str, column: str, loop: Any, res: Any, out: dict[str, Any]
) -> np.ndarray | None:
    """The figure-specific quantities of :func:`control_run` (into *out*); the estimate series."""
    from dmeda_ctrl.models.metrics import estimation_mask

    est = None
    if scenario.startswith(("fig10", "fig9")) or scenario == "fig11_velocity":
        est = estimate_series(column, loop, res)
        edges = loop.disturbance.profile.edges_until(res.t[-1])
        mask = estimation_mask(res.t, edges, 2.0, 2.0)
        err = np.abs(est[:, 0] - res.xt[:, 0])[mask]
        out.update(estimate_error_max=float(err.max()), estimate_error_rms=float(np.sqrt(np.mean(err**2))))
    if scenario == "fig9_line":
        out.update(lateral_at_x_0_5=_lateral_at(res, 0.5), lateral_at_x_1_5=_lateral_at(res, 1.5))
    if scenario == "fig11_velocity":
        t = res.t
        out.update(
            v_settling_s=_settling_time(t, res.states[:, 3] - res.refs[:, 3], 0.02),
            omega_settling_s=_settling_time(t, res.states[:, 4] - res.refs[:, 4], 0.02),
        )
    return est


#: Metrics of :func:`control_run` that a batch run provides too.
_BATCH_METRICS = (
    "position_error_max",
    "position_error_rms",
    "steady_position_error_max",
    "lateral_error_max",
    "overshoot_percent",
    "velocity_error_rms",
    "angular_velocity_error_rms",
    "itae_position",
)


def _batchable(scenario: str, column: str) -> bool:
    """True when every quantity :func:`control_run` returns comes from the batch metrics."""
    if scenario in ("noise", "delay", "delay_aware"):
        return True
    return scenario == "fig10_square" and column.startswith("dme-da")  # the estimate is the ESO's z2


def _scaled(loop: Any, scales: list[float]) -> np.ndarray:
    p = np.tile(np.asarray(loop.p0, dtype=float), (len(scales), 1))
    for name in ("disturbance_x", "disturbance_y", "disturbance_theta"):
        p[:, loop.parameter_names.index(name)] *= np.asarray(scales, dtype=float)
    return p


def control_repeats(
    scenario: str, column: str, seeds: list[int], disturbance_scales: list[float], quick: bool = False
) -> list[dict[str, Any]]:
    """:func:`control_run` for each (seed, ε_d scale) pair — one task, one loop build, one batch.

    Parameters
    ----------
    scenario : str
        Key of :data:`SCENARIOS`.
    column : str
        One of :data:`CONTROLLER_COLUMNS`.
    seeds : list of int
        Noise seed of each repeat.
    disturbance_scales : list of float
        ε_d factor of each repeat.
    quick : bool
        Short durations.

    Returns
    -------
    list of dict
        One :func:`control_run`-like row per repeat (same keys and values, to rounding).
    """
    if len(seeds) != len(disturbance_scales):
        raise ValueError("give one disturbance scale per seed")
    if not _batchable(scenario, column):
        return [control_run(scenario, column, s, quick, d) for s, d in zip(seeds, disturbance_scales)]
    from dmeda_ctrl.models.batch import simulate_batch

    s = scenario_settings(scenario, quick)
    loop, _sim = _loop(column, s["reference"], s["disturbance"], s["noise"], s["delay"], s["delay_aware"])
    x0 = loop.x0(s["offset"], at_rest=s["at_rest"])
    batch = simulate_batch(
        loop,
        _scaled(loop, disturbance_scales),
        s["duration"],
        DT,
        x0=x0,
        seeds=[int(v) for v in seeds],
        threads=1,
    )
    rows = []
    for i, (seed, scale) in enumerate(zip(seeds, disturbance_scales)):
        out: dict[str, Any] = {
            "scenario": scenario,
            "controller": column,
            "seed": int(seed),
            "disturbance_scale": float(scale),
            "duration": s["duration"],
            "diverged": bool(batch.diverged[i]),
        }
        if out["diverged"]:
            out["error"] = batch.reasons[i]
        else:
            out.update({k: float(batch.metrics[k][i]) for k in _BATCH_METRICS})
            if scenario == "fig10_square":
                out["estimate_error_max"] = float(batch.metrics["disturbance_estimate_error_max"][i])
                out["estimate_error_rms"] = float(batch.metrics["disturbance_estimate_error_rms"][i])
        rows.append(out)
    return rows
