"""One tracking run for any loop: a *track recipe* built once, run into one kind of result.

This module holds the protocol, the result and a ``--model`` loop's recipe; the robot's
recipe is :mod:`.robot_track` (its additions on the same result).

``dmeda track`` is one sequence for every model: options → recipe → :meth:`TrackRecipe.run`
→ :class:`TrackResult` → CSV, JSON, plot.  A recipe holds everything the run needs, resolved
and checked when it is built (bad input raises there, before any simulation):

* :func:`~.robot_track.robot_track` → :class:`~.robot_track.RobotTrack`: the paper's robot following a reference
  trajectory with a velocity controller, the ESO, noise, delay and saturation
  (:func:`~.simulation.simulate`); with ``period`` the discrete DME-DA held between samples
  on the continuous plant (:func:`~.sampled_robot.simulate_sampled_robot`);
* :func:`loop_track` → :class:`LoopTrack`: a resolved ``--model`` loop's set-point step
  with a disturbance on one input (:func:`~.loop_run.prepare_loop_run`); with ``period`` its
  ADRC controller discretised (:func:`~.sampled_loop.prepare_sampled_loop_run`).

Both give a :class:`TrackResult` with one interface: :meth:`~TrackResult.columns` (the CSV),
:meth:`~TrackResult.to_dict` (the JSON: metrics and settings; the metrics object
:attr:`~TrackResult.metrics`), :meth:`~TrackResult.write`
(CSV and figure, each written atomically), :meth:`~TrackResult.text` (the summary), and
for a diverged run ``diverged = True`` with the JSON of the failure and no files.  The
robot-specific parts (the baseline controllers' own disturbance estimate, the discrete
ESO's stability hint) are additions of :class:`RobotTrack`, not another pipeline.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from dmeda_ctrl.errors import DivergenceError

from .choices import LOOP_DURATION, ROBOT_DURATION
from .input_disturbance import InputDisturbance

__all__ = [
    "LOOP_DURATION",
    "ROBOT_DURATION",
    "LoopTrack",
    "TrackRecipe",
    "TrackResult",
    "failed_run",
    "loop_summary",
    "loop_track",
]

# ROBOT_DURATION, LOOP_DURATION: the simulated time without a duration [s] (.choices)


# --------------------------------------------------------------------------- the result
@dataclass(frozen=True, eq=False)
class TrackResult:
    """One tracking run of a :class:`TrackRecipe`, checked: its signals, its report, or its failure.

    Attributes
    ----------
    report : dict
        The JSON object of the run (metrics and settings, ``"diverged"``; a diverged run:
        its settings, ``reason``, ``diverged_at_s`` and ``error``).
    summary : callable
        ``summary(payload) -> str``: the text report of a JSON object of this run.
    run : SimulationResult or LoopSimulation or None
        The run's signals (None for a diverged run).
    error : DivergenceError or None
        The failure of a diverged run.
    """

    report: dict[str, Any]
    summary: Callable[[dict[str, Any]], str]
    run: Any = None
    error: DivergenceError | None = None

    @property
    def diverged(self) -> bool:
        """True if the run diverged (no signals, no files)."""
        return self.error is not None

    @property
    def metrics(self) -> Any:
        """The run's metrics object (``TrackingMetrics`` of the robot, ``StepMetrics`` of a loop; None if diverged)."""
        return None if self.run is None else self.run.metrics

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the run (a copy of :attr:`report`).

        Returns
        -------
        dict
            Metrics and settings (or the failure), ready for :func:`~dmeda_ctrl.io.dumps_json`.
        """
        return dict(self.report)

    def _signals(self) -> Any:
        if self.error is not None:
            raise DivergenceError(
                f"no signals of a diverged run: {self.error}", self.error.t, self.error.reason
            )
        return self.run

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns by name (time first).

        Returns
        -------
        dict
            Column name -> ndarray (N,).

        Raises
        ------
        DivergenceError
            A diverged run has no signals.
        """
        return self._signals().columns()

    def write(self, plot: Any = None, csv: Any = None) -> dict[str, str]:
        """Write the figure and the CSV (each atomically; none for a diverged run).

        Parameters
        ----------
        plot, csv : path-like, optional
            Where to write the figure (format from the suffix) and the time series.

        Returns
        -------
        dict
            ``plot`` and ``csv`` → path, for those written (the JSON's file keys).

        Raises
        ------
        DivergenceError
            A diverged run: nothing is written.
        """
        run = self._signals()
        files: dict[str, str] = {}
        if plot:
            run.plot(plot)
            files["plot"] = str(plot)
        if csv:
            run.save_csv(csv)
            files["csv"] = str(csv)
        return files

    def text(self, payload: dict[str, Any] | None = None) -> str:
        """The text summary of *payload* (default :meth:`to_dict`).

        Parameters
        ----------
        payload : dict, optional
            The JSON object reported (with the files written).

        Returns
        -------
        str
            The lines of the text report (metrics, settings, the files written).
        """
        return self.summary(self.to_dict() if payload is None else payload)


class TrackRecipe(Protocol):
    """A tracking run built once (:func:`~.robot_track.robot_track`, :func:`loop_track`): settings and ``run()``."""

    @property
    def settings(self) -> dict[str, Any]:
        """The run's settings, reported with its metrics and with a failure."""
        ...

    def run(self) -> TrackResult:
        """Simulate once.

        Returns
        -------
        TrackResult
            The checked run, or its failure (``diverged``, no signals).
        """
        ...


def failed_run(settings: dict[str, Any], exc: DivergenceError, summary: Callable) -> TrackResult:
    """The result of a diverged run: its settings and the failure, no signals.

    Parameters
    ----------
    settings : dict
        The recipe's settings.
    exc : DivergenceError
        The failure.
    summary : callable
        The recipe's text report.

    Returns
    -------
    TrackResult
        ``diverged``; :meth:`~TrackResult.to_dict` holds the settings, ``"diverged": true``,
        ``reason``, ``diverged_at_s`` and ``error``.
    """
    report = dict(settings, diverged=True, reason=exc.reason, diverged_at_s=exc.t, error=str(exc))
    return TrackResult(report, summary, None, exc)


# --------------------------------------------------------------------------- any other loop
def loop_summary(payload: dict[str, Any]) -> str:
    """The text report of a loop track's JSON object.

    Parameters
    ----------
    payload : dict
        :meth:`TrackResult.to_dict` of a :class:`LoopTrack` run (with ``plot``/``csv`` if written).

    Returns
    -------
    str
        The lines of the text report.
    """

    def fmt(key: str, unit: str = "") -> str:
        v = payload.get(key)
        return "n/a" if v is None else f"{v:.6g}{unit}"

    head = (
        f"{payload['model']}: {payload['output']} to set-point {payload['setpoint']:g} for "
        f"{payload['duration']:g} s (disturbance {payload['disturbance'] or 'none'})"
    )
    lines = [
        head,
        f"rise time          {fmt('rise_time_s', ' s')}",
        f"settling time (2%) {fmt('settling_time_s', ' s')}",
        f"overshoot          {fmt('overshoot_percent', ' %')}",
        f"IAE / ITAE         {fmt('iae')} / {fmt('itae')}",
        f"control effort     {fmt('control_effort')} (peak {fmt('control_peak')})",
        f"estimation error   {fmt('estimation_error_max')} (peak, total disturbance)",
    ]
    if payload.get("period") is not None:
        lines.insert(
            1,
            f"discrete controller: {payload['discretisation']} {payload['form']} observer at T = "
            f"{payload['period']:g} s, delay {payload['delay_samples']} samples "
            f"(largest observer |pole| {payload['observer_poles_max']:.4g})",
        )
    return "\n".join(lines + [f"{k}: {payload[k]}" for k in ("plot", "csv") if payload.get(k)])


@dataclass(frozen=True, eq=False)
class LoopTrack:
    """A ``--model`` loop's tracking run, built by :func:`loop_track`.

    Attributes
    ----------
    ml : ModelLoop
        The resolved loop.
    prepared : PreparedRun or PreparedSampledRun
        The run compiled once (continuous, or with the discrete controller).
    settings : dict
        What a failure reports (a run reports its result's own ``to_dict``).
    """

    ml: Any
    prepared: Any
    settings: dict[str, Any]

    def run(self) -> TrackResult:
        """Simulate at the loop's nominal parameters and report.

        Returns
        -------
        TrackResult
            The run, or its failure (``diverged``).
        """
        try:
            result = self.prepared.simulate(np.asarray(self.ml.p0, dtype=float))
        except DivergenceError as exc:
            return failed_run(self.settings, exc, loop_summary)
        return TrackResult(dict(result.to_dict(), diverged=False), loop_summary, result)


def loop_track(
    ml: Any,
    *,
    duration: float | None = None,
    dt: float = 1e-3,
    setpoint: float | None = None,
    disturbance: str | None = None,
    period: float | None = None,
    discretisation: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
) -> LoopTrack:
    """Build a resolved loop's tracking run once (set-point step, input disturbance, checks).

    Parameters
    ----------
    ml : ModelLoop
        :func:`~.entry.resolve_model` of a model other than the robot.
    duration : float, optional
        Simulated time [s] (default :data:`LOOP_DURATION`).
    dt : float
        Fixed RK4 step [s] (a sampled run: dividing *period*).
    setpoint : float, optional
        The reference from t = 0 (default: no step).
    disturbance : str, optional
        ``NAME:step|square|sine:AMPLITUDE[:PERIOD]`` (:class:`~.input_disturbance.InputDisturbance`;
        None or ``none``: no disturbance).
    period : float, optional
        Run the loop's ADRC controller discretely at this sample period [s].
    discretisation, form : str
        The discrete observer's method and form.
    delay_samples : int
        Computation delay [samples].

    Returns
    -------
    LoopTrack
        The run compiled and checked, ready to :meth:`~LoopTrack.run`.

    Raises
    ------
    ModelError
        Bad times, set-point or disturbance, an unknown disturbance input, a loop that
        cannot be sampled.
    LimitError
        More samples than the ``samples`` limit.
    """
    from .sampled_loop import prepare_loop_or_sampled_run

    dist = InputDisturbance.from_option(disturbance)
    T = LOOP_DURATION if duration is None else float(duration)
    settings: dict[str, Any] = dict(
        model=ml.name, setpoint=setpoint, disturbance=disturbance, duration=T, dt=dt
    )
    if period is not None:
        settings.update(period=period, discretisation=discretisation, form=form, delay_samples=delay_samples)
    prepared = prepare_loop_or_sampled_run(
        ml,
        T,
        dt,
        period,
        method=discretisation,
        form=form,
        delay_samples=delay_samples,
        setpoint=setpoint,
        disturbance=dist,
    )
    return LoopTrack(ml, prepared, settings)
