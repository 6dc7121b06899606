"""What a closed-loop simulation returns, assembled in one place for every simulation path.

:func:`assemble_result` turns integrated states into a :class:`SimulationResult`: it
evaluates the closed loop's output Function at every sample (chunked, zero-copy), computes
the tracking metrics and names every column from the closed loop's layouts.  The native
simulator (:mod:`.simulate`) and the co-simulation master use it alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.io import atomic_path

from .closed_loop import CLOSED_LOOP_OUTPUTS, ClosedLoop
from .compiled import compile_function
from .evaluate import call_into
from .metrics import TrackingMetrics, tracking_metrics

__all__ = ["SimulationResult", "assemble_result", "output_function", "evaluate_outputs"]

#: SimulationResult attribute -> group of CLOSED_LOOP_OUTPUTS naming its columns.
_SERIES_GROUPS = (
    ("refs", "ref"),
    ("commands", "vc"),
    ("torques", "tau_applied"),
    ("torque_commands", "tau"),
    ("z2", "z2"),
    ("xt", "xt"),
    ("errors", "e"),
)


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
    metrics: TrackingMetrics
    meta: dict[str, Any] = field(default_factory=dict)

    def state(self, name: str) -> np.ndarray:
        """Time series of state *name*.

        Parameters
        ----------
        name : str
            State name.

        Returns
        -------
        ndarray
        """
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
            out["series"] = dict(self.columns().items())
        return out

    def columns(self) -> dict[str, np.ndarray]:
        """Every time series by name (the CSV columns; names from the closed loop's layouts).

        Returns
        -------
        dict
        """
        cols = {"t": self.t}
        cols.update({n: self.states[:, i] for i, n in enumerate(self.state_names)})
        for attr, group in _SERIES_GROUPS:
            names = CLOSED_LOOP_OUTPUTS.group(group).names
            arr = getattr(self, attr)
            cols.update({n: arr[:, i] for i, n in enumerate(names)})
        cols["position_error"] = self.position_error
        return cols

    def save_csv(self, path: str | Path, every: int = 1) -> Path:
        """Write the time series as CSV (header row; every *every*-th sample), atomically."""
        every = max(1, int(every))
        cols = self.columns()
        data = np.column_stack(list(cols.values()))[::every]
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        return Path(path)

    def plot(self, path: str | Path | None = None):
        """Tracking figure (XY path, position error, v/ω vs commands, z2 vs x_t).

        Saved to *path* when given (atomically); returns the matplotlib Figure.
        """
        from .plots import save_figure, tracking_figure  # matplotlib loads only when a figure is drawn

        title = (
            f"{self.meta.get('controller', '')} tracking {self.meta.get('reference', '')} "
            f"(disturbance {self.meta.get('disturbance', '')})"
        )
        fig = tracking_figure(
            self.t, self.states[:, :5], self.refs, commands=self.commands, z2=self.z2, xt=self.xt, title=title
        )
        if path is not None:
            save_figure(fig, path)
        return fig


def output_function(
    loop: ClosedLoop,
    samples: int = 10_000,
    compile: bool = True,
    cache_directory: str | Path | None = None,
    core: bool = False,
) -> ca.Function:
    """``loop.outputs`` (or ``loop.core_outputs`` with *core*) mapped over *samples* points.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    samples : int
        Points per call.
    compile : bool
        Compile (cached) to native code.
    cache_directory : path-like, optional
        Folder of the compiled libraries.
    core : bool
        Map the core outputs (delay cut open; with a shift-register delay).

    Returns
    -------
    casadi.Function
    """
    fun = loop.core_outputs if core else loop.outputs
    mapped = fun.map("sim_core_outputs" if core else "sim_outputs", "serial", int(samples), [2], [])
    return compile_function(mapped, directory=cache_directory).function if compile else mapped


def evaluate_outputs(
    loop: ClosedLoop,
    fun: ca.Function,
    states: np.ndarray,
    times: np.ndarray,
    p: np.ndarray,
    noise: np.ndarray | None = None,
    applied: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Evaluate the mapped outputs *fun* at every sample (chunked, zero-copy).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    fun : casadi.Function
        From :func:`output_function`.
    states : ndarray (N, n)
        States at the samples.
    times : ndarray (N,)
        Sample times.
    p : ndarray
        Parameter vector.
    noise : ndarray (N, 2), optional
        Measurement-noise factors held over each step.
    applied : ndarray (N, w), optional
        The applied delayed signal (core outputs only).

    Returns
    -------
    dict
        Output name -> array (N, size).
    """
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
    args: list[np.ndarray | None] = [full, ts, None, nz]
    if applied is not None:
        ap = np.zeros((total, applied.shape[1]))
        ap[:n] = applied
        args.append(ap)
    res = [np.zeros((total, fun.size1_out(i))) for i in range(fun.n_out())]
    for k0 in range(0, total, m):
        call_into(fun, [p if a is None else a[k0 : k0 + m] for a in args], [r[k0 : k0 + m] for r in res])
    return {name: r[:n] for name, r in zip(loop.outputs.name_out(), res)}


def assemble_result(
    loop: ClosedLoop,
    times: np.ndarray,
    states: np.ndarray,
    p: np.ndarray,
    meta: dict[str, Any],
    noise: np.ndarray | None = None,
    applied: np.ndarray | None = None,
    outputs: ca.Function | None = None,
    torques: np.ndarray | None = None,
) -> SimulationResult:
    """Outputs, metrics and named columns of one run: the :class:`SimulationResult`.

    Parameters
    ----------
    loop : ClosedLoop
        The simulated closed loop.
    times : ndarray (N,)
        Sample times.
    states : ndarray (N, n)
        States at the samples (core states only with a shift-register delay).
    p : ndarray
        Parameter vector of the run.
    meta : dict
        Run metadata (method, dt, ...).
    noise : ndarray, optional
        Measurement-noise factors of the fixed-step path.
    applied : ndarray, optional
        Applied delayed signal per sample (shift-register delay).
    outputs : casadi.Function, optional
        Mapped output Function (default: built uncompiled for these samples).
    torques : ndarray (N, 2), optional
        Torques actually applied, when they were not computed by the closed loop (a
        co-simulation master's zero-order hold).

    Returns
    -------
    SimulationResult
    """
    if outputs is None:
        outputs = output_function(loop, min(times.size, 10_000), compile=False, core=applied is not None)
    sig = evaluate_outputs(loop, outputs, states, times, p, noise, applied)
    edges = loop.disturbance.profile.edges_until(times[-1])
    metrics = tracking_metrics(
        times, states[:, :5], sig["ref"], z2=sig["z2"], xt=sig["xt"], edges=edges, commands=sig["vc"]
    )
    applied_tau = sig["tau_applied"] if torques is None else torques
    commanded = sig["tau"] if torques is None else torques
    return SimulationResult(
        t=times,
        states=states,
        state_names=loop.state_names[: states.shape[1]],
        refs=sig["ref"],
        commands=sig["vc"],
        torques=applied_tau,
        torque_commands=commanded,
        z2=sig["z2"],
        xt=sig["xt"],
        errors=sig["e"],
        metrics=metrics,
        meta=meta,
    )
