"""The result of a loop's run (:class:`LoopSimulation`), continuous or sampled.

:func:`loop_result` turns the checked states of a run (:func:`~.loop_run.simulate_loop`,
:func:`~.sampled_loop.simulate_sampled_loop`) into a :class:`LoopSimulation`: the signals at
every sample (applied inputs, command, disturbance, outputs, the ESO's estimation error), the
step metrics of :mod:`.loop_metrics`, unique CSV column names (:func:`unique_names`) and the
settings; the result writes its CSV and draws its figure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.io import atomic_path

from .input_disturbance import InputDisturbance
from .loop_checks import Probe, fail
from .loop_metrics import StepMetrics, step_metrics

__all__ = ["LoopSimulation", "loop_result", "output_names", "unique_names"]


def unique_names(taken: list[str] | tuple[str, ...], names: Any, suffix: str) -> list[str]:
    """*names* with ``_<suffix>`` (then a number) appended where one is already *taken*.

    Parameters
    ----------
    taken : sequence of str
        Names in use (not modified).
    names : iterable of str
        The new names.
    suffix : str
        What they are (``"output"``, ``"input"``).

    Returns
    -------
    list of str
        One unique name per entry of *names*.
    """
    used, out = set(taken), []
    for name in names:
        new, k = str(name), 1
        if new in used:
            new = f"{name}_{suffix}"
        while new in used:
            k += 1
            new = f"{name}_{suffix}{k}"
        used.add(new)
        out.append(new)
    return out


@dataclass(frozen=True, eq=False)
class LoopSimulation:
    """One run of :func:`simulate_loop`.

    Attributes
    ----------
    t : ndarray (N,)
        Times [s].
    states, outputs, inputs : ndarray (N, ·)
        Closed-loop states, outputs and the loop inputs applied (disturbance included).
    command : ndarray (N,)
        The controller's command on the (first) control input.
    disturbance : ndarray (N,) or None
        The disturbance signal.
    estimation : ndarray (N, 2) or None
        ``z_{ρ+1} − f`` and ``z_1 − y`` of an ADRC loop.
    columns_names : tuple of str
        CSV column names after ``time`` (states, outputs, inputs, disturbance; unique).
    metrics : StepMetrics
        :mod:`.loop_metrics`.
    meta : dict
        Settings and the checks' figures.
    """

    t: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    inputs: np.ndarray
    command: np.ndarray
    disturbance: np.ndarray | None
    estimation: np.ndarray | None
    columns_names: tuple[str, ...]
    metrics: StepMetrics
    meta: dict[str, Any] = field(default_factory=dict)

    def columns(self) -> dict[str, np.ndarray]:
        """``time`` and every state, output, input (and the disturbance) by name.

        Returns
        -------
        dict
            Column name -> ndarray (N,): ``time`` [s] first, then :attr:`columns_names` in order
            (the CSV's columns).
        """
        blocks = [self.states, self.outputs, self.inputs]
        if self.disturbance is not None:
            blocks.append(self.disturbance[:, None])
        data = np.column_stack(blocks)
        return {"time": self.t, **{n: data[:, i] for i, n in enumerate(self.columns_names)}}

    def save_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` as CSV (header row), atomically.

        Parameters
        ----------
        path : path-like
            The CSV file (replaced if it exists).

        Returns
        -------
        Path
            *path*: a header row and one ``%.12g`` row per sample, renamed onto it atomically
            (staged until the commit inside an output-files transaction).
        """
        cols = self.columns()
        with atomic_path(path) as tmp:
            np.savetxt(
                tmp,
                np.column_stack(list(cols.values())),
                delimiter=",",
                header=",".join(cols),
                comments="",
                fmt="%.12g",
            )
        return Path(path)

    def plot(self, path: str | Path | None = None) -> Any:
        """Output against reference, the command, and the ESO estimate (ADRC loops).

        Parameters
        ----------
        path : path-like, optional
            Save the figure there (atomically; format from the suffix).

        Returns
        -------
        matplotlib.figure.Figure
            Two rows (output against reference; the command and any disturbance), a third with the ESO's
            estimation error of an ADRC loop; also saved to *path* when given.
        """
        from .plots import _new_figure, save_figure  # matplotlib loads only when a figure is drawn

        rows = 3 if self.estimation is not None else 2
        fig = _new_figure(8.0, 2.4 * rows)
        axes = fig.subplots(rows, 1, sharex=True)
        names = self.columns_names
        y_name, r_name = self.meta["output"], self.meta["reference"]
        axes[0].plot(self.t, self.inputs[:, 0], "k--", lw=1.2, label=r_name)
        axes[0].plot(self.t, self.outputs[:, 0], lw=1.5, label=y_name)
        axes[1].plot(self.t, self.command, lw=1.2, label=f"{self.meta['control_input']} (command)")
        if self.disturbance is not None:
            axes[1].plot(self.t, self.disturbance, lw=1.0, label=names[-1])
        if self.estimation is not None:
            axes[2].plot(self.t, self.estimation[:, 0], lw=1.2, label="estimate − true total disturbance")
            axes[2].set_xlabel("t [s]")
        else:
            axes[1].set_xlabel("t [s]")
        for ax in axes:
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        sampled = self.meta.get("period")
        fig.suptitle(
            f"{self.meta['model']}: set-point {self.meta['setpoint']:g}, disturbance "
            f"{self.meta['disturbance'] or 'none'}"
            + ("" if sampled is None else f", {self.meta['discretisation']} controller at T = {sampled:g} s")
        )
        if path is not None:
            save_figure(fig, path)
        return fig

    def to_dict(self) -> dict[str, Any]:
        """Metrics, settings and the final state by name (JSON-ready).

        Returns
        -------
        dict
            The step metrics by field name, the ``meta`` settings (but ``state_names``) and
            ``final_state``: state name -> its value at the last sample.
        """
        final = {n: float(v) for n, v in zip(self.meta["state_names"], self.states[-1])}
        meta = {k: v for k, v in self.meta.items() if k != "state_names"}
        return {**self.metrics.to_dict(), **meta, "final_state": final}


def output_names(loop: Any) -> tuple[str, ...]:
    """The names of a loop's outputs (its ``output_layout``, else ``y0``, ``y1`` …).

    Parameters
    ----------
    loop : object
        A loop with ``outputs`` (a CasADi Function) and optionally ``output_layout``.

    Returns
    -------
    tuple of str
        One name per output: the ``output_layout``'s names when its size matches, else
        ``y0``, ``y1`` ….
    """
    lay = getattr(loop, "output_layout", None)
    n = loop.outputs.numel_out(0)
    if lay is not None and getattr(lay, "size", None) == n:
        return tuple(lay.names)
    return tuple(f"y{i}" for i in range(n))


def loop_result(
    ml: Any,
    times: np.ndarray,
    states: np.ndarray,
    signals: ca.Function,
    p: np.ndarray,
    inputs: np.ndarray,
    disturbance: InputDisturbance | None,
    probe: Probe,
    state_names: tuple[str, ...] | None = None,
    extra: dict[str, Any] | None = None,
) -> LoopSimulation:
    """The :class:`LoopSimulation` of a checked run, continuous or sampled.

    Parameters
    ----------
    ml : ModelLoop
        The loop run.
    times, states : ndarray
        The grid (N,) and the run's states (N, n).
    signals : casadi.Function
        ``(x, t, p, u) -> (u applied, command, disturbance, y, estimation)`` at one sample.
    p : ndarray
        Parameters.
    inputs : ndarray
        The loop inputs ``u`` of *signals*: one vector (the reference first), or one column
        per sample (n_u × N, the reference in row 0).
    disturbance : InputDisturbance or None
        The run's disturbance.
    probe : Probe
        The fixed-step checks made (:func:`~.loop_checks.check_run`).
    state_names : tuple of str, optional
        Names of the states' columns (default: the loop's).
    extra : dict, optional
        Further settings recorded in ``meta``.

    Returns
    -------
    LoopSimulation
        The run's signals at every sample of *times*, its step metrics for the set-point (the
        reference at the first sample) and ``meta``: the settings, the checks' figures and *extra*.

    Raises
    ------
    DivergenceError
        A non-finite output or command.
    """
    sig = [
        np.asarray(v, dtype=float) for v in signals.map(states.shape[0])(states.T, times[None, :], p, inputs)
    ]
    ua, command, dsig, y, est = (s.T for s in sig)
    if not (np.isfinite(y).all() and np.isfinite(command).all()):
        k = int(np.argmax(~(np.isfinite(y).all(axis=1) & np.isfinite(command).all(axis=1))))
        fail(float(times[k]), "non-finite output", "check the model's output at this state")
    est_arr = est if est.shape[1] else None
    setpoint = float(np.asarray(inputs, dtype=float).reshape(inputs.shape[0], -1)[0, 0])
    metrics = step_metrics(
        times,
        y[:, 0],
        setpoint,
        command[:, 0],
        *((est_arr[:, 0], est_arr[:, 1]) if est_arr is not None else (None, None)),
    )
    return _simulation(
        ml,
        times,
        states,
        y,
        ua,
        command[:, 0],
        dsig[:, 0],
        est_arr,
        metrics,
        disturbance,
        probe,
        setpoint,
        state_names,
        extra,
    )


def _simulation(
    ml: Any,
    times: np.ndarray,
    states: np.ndarray,
    y: np.ndarray,
    ua: np.ndarray,
    command: np.ndarray,
    dsig: np.ndarray,
    est: np.ndarray | None,
    metrics: StepMetrics,
    disturbance: InputDisturbance | None,
    probe: Probe,
    setpoint: float,
    state_names: tuple[str, ...] | None,
    extra: dict[str, Any] | None,
) -> LoopSimulation:
    loop = ml.loop
    states_named: list[str] = list(loop.states.names if state_names is None else state_names)
    outs = unique_names(states_named, output_names(loop), "output")
    ins = unique_names(states_named + outs, loop.inputs.names, "input")
    names = states_named + outs + ins
    if disturbance is not None:
        names += unique_names(names, [f"{disturbance.name}_disturbance"], "signal")
    meta = {
        "model": ml.name,
        "output": output_names(loop)[0],
        "reference": loop.inputs.names[0],
        "control_input": ml.control_inputs[0],
        "setpoint": setpoint,
        "disturbance": None if disturbance is None else disturbance.describe(),
        "duration": float(times[-1]),
        "dt": float(times[1] - times[0]),
        "method": "rk4",
        "samples": int(times.size),
        "checks": probe.count,
        "max_dt_rho": probe.max_dt_rho,
        "max_step_error": probe.max_step_error,
        "state_names": tuple(states_named),
        **(extra or {}),
    }
    return LoopSimulation(
        t=times,
        states=states,
        outputs=y,
        inputs=ua,
        command=command,
        disturbance=dsig if disturbance is not None else None,
        estimation=est,
        columns_names=tuple(names),
        metrics=metrics,
        meta=meta,
    )
