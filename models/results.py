"""What a closed-loop simulation returns, assembled in one place for every simulation path.

:func:`record_result` turns the record of the compiled fixed-step simulator (states and
outputs of every sample, :mod:`.fixed_step`) into a :class:`SimulationResult` without any
re-evaluation; :func:`assemble_result` does the same for integrated states alone (CVODES,
the co-simulation master): it evaluates the closed loop's output Function at every sample
(chunked, zero-copy).  Both compute the tracking metrics with the streaming
:class:`~.metrics.MetricsAccumulator` from the recorded frame errors and name every
column from the closed loop's layouts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.io import atomic_path

from .compiled import compile_cached
from .evaluate import call_into
from .fixed_step import loop_digest
from .metrics import MetricsAccumulator, TrackingMetrics
from .tracking_loop import CLOSED_LOOP_OUTPUTS, ClosedLoop

__all__ = [
    "SimulationResult",
    "assemble_result",
    "record_result",
    "output_function",
    "cached_output_function",
    "evaluate_outputs",
    "run_metrics",
]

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

    See Also
    --------
    dmeda_ctrl.models.simulation.simulate : Produces it.
    dmeda_ctrl.models.metrics.tracking_metrics : The metrics.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> result = dc.simulate(dc.closed_loop(reference="line"), 0.2, dt=0.002, compile=False)
    >>> result.state_names[:5]
    ('x', 'y', 'theta', 'v', 'omega')
    >>> float(result.state("v")[0])                       # starts at the reference speed
    0.5
    >>> columns = result.columns()                    # the CSV columns by name
    >>> list(columns)[0], columns["position_error"].shape
    ('t', (101,))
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
            The column of :attr:`states` for that state, one value per sample time.
        """
        if name not in self.state_names:
            raise ModelError(f"unknown state {name!r}; states: {', '.join(self.state_names)}")
        return self.states[:, self.state_names.index(name)]

    @property
    def position_error(self) -> np.ndarray:
        """Euclidean position error ‖(x, y) − (x_r, y_r)‖ (N,)."""
        return np.hypot(self.states[:, 0] - self.refs[:, 0], self.states[:, 1] - self.refs[:, 1])

    def to_dict(self, series: bool = False) -> dict[str, Any]:
        """Metrics and metadata (plus the time series with ``series=True``).

        Parameters
        ----------
        series : bool
            Include every column (:meth:`columns`).

        Returns
        -------
        dict
            JSON-ready: the metrics by name, ``meta``, and with *series* every column as a
            list.
        """
        out: dict[str, Any] = dict(self.metrics.to_dict())
        out["meta"] = dict(self.meta)
        if series:
            out["series"] = dict(self.columns().items())
        return out

    def columns(self) -> dict[str, np.ndarray]:
        """Every time series by name (the CSV columns; names from the closed loop's layouts).

        Returns
        -------
        dict
            Column name -> ndarray (N,), ``t`` first.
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
        """Write the time series as CSV (header row; every *every*-th sample), atomically.

        Parameters
        ----------
        path : path-like
            CSV file.
        every : int
            Keep every *every*-th sample.

        Returns
        -------
        Path
            The file written.
        """
        every = max(1, int(every))
        cols = self.columns()
        data = np.column_stack(list(cols.values()))[::every]
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        return Path(path)

    def plot(self, path: str | Path | None = None) -> Any:
        """Tracking figure (XY path, position error, v/ω vs commands, z2 vs x_t).

        Parameters
        ----------
        path : path-like, optional
            Save the figure there (atomically; format from the suffix).

        Returns
        -------
        matplotlib.figure.Figure
            The figure (also written to *path* when given).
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
        Takes ``samples`` columns of states (and times, parameters) at once.
    """
    fun = loop.core_outputs if core else loop.outputs
    name = "sim_core_outputs" if core else "sim_outputs"

    def build() -> ca.Function:
        return fun.map(name, "serial", int(samples), [2], [])

    if not compile:
        return build()
    recipe = f"outputs|{loop_digest(loop)}|core={core}|samples={int(samples)}"
    return compile_cached(name, recipe, build, directory=cache_directory).function


_OUTPUTS: dict[tuple[str, int, bool, bool], ca.Function] = {}


def cached_output_function(
    loop: ClosedLoop, samples: int = 2000, compile: bool = True, core: bool = False
) -> ca.Function:
    """:func:`output_function`, kept in memory per closed-loop content (no rebuild per call).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    samples : int
        Points per call.
    compile : bool
        Compile (cached) to native code.
    core : bool
        Map the core outputs.

    Returns
    -------
    casadi.Function
        The same Function for the same loop content, built once.
    """
    key = (loop_digest(loop), int(samples), bool(compile), bool(core))
    fun = _OUTPUTS.get(key)
    if fun is None:
        if len(_OUTPUTS) > 32:
            _OUTPUTS.clear()
        fun = _OUTPUTS[key] = output_function(loop, samples, compile=compile, core=core)
    return fun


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
        The run's time series, its tracking metrics and its metadata.
    """
    if outputs is None:
        outputs = cached_output_function(loop, 2000, compile=False, core=applied is not None)
    sig = evaluate_outputs(loop, outputs, states, times, p, noise, applied)
    metrics = run_metrics(loop, times, states, sig)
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


def run_metrics(
    loop: ClosedLoop, times: np.ndarray, states: np.ndarray, signals: dict[str, np.ndarray]
) -> TrackingMetrics:
    """Tracking metrics of one run from its states and output signals (streaming definitions).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop (its disturbance edges set the estimation windows).
    times : ndarray (N,)
        Sample times.
    states : ndarray (N, >= 5)
        States (plant states first).
    signals : dict
        Output group -> array (N, size): ``ref``, ``e``, ``z2``, ``xt``, ``vc``.

    Returns
    -------
    TrackingMetrics
        The tracking metrics of the run (errors, overshoot, ITAE, disturbance estimation).
    """
    acc = MetricsAccumulator(times[0], loop.disturbance.profile.edges_until(times[-1]))
    acc.add(
        times,
        states,
        signals["ref"],
        signals["e"],
        z2=signals["z2"],
        xt=signals["xt"],
        commands=signals["vc"],
    )
    return acc.result()


def record_result(
    loop: ClosedLoop,
    times: np.ndarray,
    record: dict[str, np.ndarray],
    meta: dict[str, Any],
    metrics: TrackingMetrics | None = None,
) -> SimulationResult:
    """The :class:`SimulationResult` of a fixed-step record (row k = sample k, no re-evaluation).

    Parameters
    ----------
    loop : ClosedLoop
        The simulated closed loop.
    times : ndarray (N,)
        Sample times.
    record : dict
        ``states`` and every output group of :data:`~.tracking_loop_layouts.CLOSED_LOOP_OUTPUTS`
        (arrays (N, size); :func:`~.fixed_step.integrate`).
    meta : dict
        Run metadata.
    metrics : TrackingMetrics, optional
        The run's metrics, if already accumulated chunk by chunk (:func:`run_metrics`'s
        definitions); default: computed here from the whole record.

    Returns
    -------
    SimulationResult
        The run's time series, its tracking metrics and its metadata.
    """
    states = record["states"]
    sig = record
    return SimulationResult(
        t=times,
        states=states,
        state_names=loop.state_names[: states.shape[1]],
        refs=sig["ref"],
        commands=sig["vc"],
        torques=sig["tau_applied"],
        torque_commands=sig["tau"],
        z2=sig["z2"],
        xt=sig["xt"],
        errors=sig["e"],
        metrics=metrics if metrics is not None else run_metrics(loop, times, states, sig),
        meta=meta,
    )
