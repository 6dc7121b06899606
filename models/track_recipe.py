"""One tracking run for any loop: a *track recipe* built once, run into one kind of result.

``dmeda track`` is one sequence for every model: options → recipe → :meth:`TrackRecipe.run`
→ :class:`TrackResult` → CSV, JSON, plot.  A recipe holds everything the run needs, resolved
and checked when it is built (bad input raises there, before any simulation):

* :func:`robot_track` → :class:`RobotTrack`: the paper's robot following a reference
  trajectory with a velocity controller, the ESO, noise, delay and saturation
  (:func:`~.simulation.simulate`); with ``period`` the discrete DME-DA held between samples
  on the continuous plant (:func:`~.sampled_robot.simulate_sampled_robot`);
* :func:`loop_track` → :class:`LoopTrack`: a resolved ``--model`` loop's set-point step
  with a disturbance on one input (:func:`~.loop_run.prepare_loop_run`); with ``period`` its
  ADRC controller discretised (:func:`~.sampled_loop.prepare_sampled_loop_run`).

Both give a :class:`TrackResult` with one interface: :meth:`~TrackResult.columns` (the CSV),
:meth:`~TrackResult.to_dict` (the JSON: metrics and settings), :meth:`~TrackResult.write`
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

from dmeda_ctrl.errors import ConfigError, DivergenceError

from .input_disturbance import InputDisturbance

__all__ = [
    "LOOP_DURATION",
    "ROBOT_DURATION",
    "MAX_ROBOT_SUBSTEPS",
    "LoopTrack",
    "RobotTrack",
    "TrackRecipe",
    "TrackResult",
    "loop_track",
    "robot_track",
]

#: Simulated time without a duration [s]: the robot's (unless its reference file has one), a loop's.
ROBOT_DURATION = 30.0
LOOP_DURATION = 10.0
#: Most RK4 steps per sample of the robot's sampled run (:func:`~.sampled_robot.robot_sample_function`).
MAX_ROBOT_SUBSTEPS = 10_000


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
    """A tracking run built once (:func:`robot_track`, :func:`loop_track`): settings and ``run()``."""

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


def _failed(settings: dict[str, Any], exc: DivergenceError, summary: Callable) -> TrackResult:
    report = dict(settings, diverged=True, reason=exc.reason, diverged_at_s=exc.t, error=str(exc))
    return TrackResult(report, summary, None, exc)


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.6g}"


# --------------------------------------------------------------------------- the robot
def robot_summary(payload: dict[str, Any]) -> str:
    """The text report of a robot track's JSON object.

    Parameters
    ----------
    payload : dict
        :meth:`TrackResult.to_dict` of a :class:`RobotTrack` run (with ``plot`` if written).

    Returns
    -------
    str
        The lines of the text report.
    """
    lines = [
        f"tracking {payload['reference']} with {payload['controller']} for {payload['duration']:g} s "
        f"(disturbance {payload['disturbance']}, ESO β1={payload['eso_beta1']:g} β2={payload['eso_beta2']:g})",
        f"position error max       {_fmt(payload['position_error_max'])} m",
        f"position error rms       {_fmt(payload['position_error_rms'])} m",
        f"steady position err max  {_fmt(payload['steady_position_error_max'])} m (t >= 5 s)",
        f"disturbance est. err max {_fmt(payload['disturbance_estimate_error_max'])} m/s² (outside edge windows)",
        f"overshoot                {_fmt(payload['overshoot_percent'])} %",
    ]
    if payload.get("period") is not None:
        lines.append(
            f"discrete DME-DA: {payload['discretisation']} {payload['form']} ESO at T = "
            f"{payload['period']:g} s, delay {payload['delay_samples']} samples (reported per sample)"
        )
    return "\n".join(lines + ([f"plot: {payload['plot']}"] if payload.get("plot") else []))


def controller_estimate_metrics(loop: Any, result: Any) -> dict[str, Any]:
    """For a baseline (no ESO compensation): score its own implied disturbance estimate.

    ``disturbance_estimate_error_*`` then describe the controller's estimate (as in the
    paper's Fig. 10); the ESO that runs alongside is reported as ``eso_disturbance_estimate_error_*``.

    Parameters
    ----------
    loop : ClosedLoop
        The robot's closed loop.
    result : SimulationResult
        Its run.

    Returns
    -------
    dict
        Empty for DME-DA (or a baseline without its own estimate), else the four keys.
    """
    if loop.controller.uses_eso:
        return {}
    from .baselines import controller_disturbance_estimate
    from .metrics import tracking_metrics

    estimate = controller_disturbance_estimate(loop, result)
    if estimate is result.z2:
        return {}
    edges = loop.disturbance.profile.edges_until(result.t[-1])
    own = tracking_metrics(
        result.t,
        result.states[:, :5],
        result.refs,
        z2=estimate,
        xt=result.xt,
        edges=edges,
        commands=result.commands,
    ).to_dict()
    keys = ("disturbance_estimate_error_max", "disturbance_estimate_error_rms")
    out = {f"eso_{k}": result.metrics.to_dict()[k] for k in keys}
    out.update({k: own[k] for k in keys})
    return out


@dataclass(frozen=True, eq=False)
class RobotTrack:
    """The robot's tracking run, built by :func:`robot_track`.

    Attributes
    ----------
    loop : ClosedLoop
        Plant, reference, disturbance, controller and options.
    duration, dt : float
        Simulated time and step / output interval [s].
    method : str
        ``rk4`` or ``cvodes`` (a sampled run: the plant's RK4).
    seed : int or None
        Seed of the measurement noise.
    initial_offset : float
        Initial lateral offset from the reference [m].
    settings : dict
        What the run reports with its metrics.
    discrete : DiscreteDmeDa or None
        The discrete DME-DA of a sampled run (None: continuous).
    substeps : int
        RK4 steps per sample of a sampled run.
    """

    loop: Any
    duration: float
    dt: float
    method: str
    seed: int | None
    initial_offset: float
    settings: dict[str, Any]
    discrete: Any = None
    substeps: int = 1

    def run(self) -> TrackResult:
        """Simulate (continuous or sampled) and report.

        Returns
        -------
        TrackResult
            The run, or its failure (``diverged``).
        """
        if self.discrete is not None:
            return self._run_sampled()
        from .simulation import simulate

        try:
            result = simulate(
                self.loop,
                self.duration,
                dt=self.dt,
                method=self.method,
                seed=self.seed,
                initial_offset=self.initial_offset,
            )
        except DivergenceError as exc:
            return _failed(self.settings, exc, robot_summary)
        report: dict[str, Any] = dict(result.metrics.to_dict())
        report.update(controller_estimate_metrics(self.loop, result))
        report.update(
            self.settings,
            diverged=False,
            delay=result.meta.get("delay", 0.0),
            compiled=result.meta.get("compiled"),
        )
        return TrackResult(report, robot_summary, result)

    def _run_sampled(self) -> TrackResult:
        from .sampled_robot import sampled_robot_result, simulate_sampled_robot

        ctrl, loop = self.discrete, self.loop
        try:
            run = simulate_sampled_robot(
                loop, ctrl, self.duration, substeps=self.substeps, x0=loop.x0(self.initial_offset)
            )
        except DivergenceError as exc:
            if not ctrl.observer.is_stable:
                s = self.settings
                hint = (
                    f"the discrete ESO is unstable ({s['discretisation']} at --period {s['period']:g} s): "
                    "try --method zoh"
                )
                exc = DivergenceError(f"{exc}; {hint}", exc.t, exc.reason)
            return _failed(self.settings, exc, robot_summary)
        result = sampled_robot_result(loop, ctrl, run, dict(self.settings))
        report: dict[str, Any] = dict(result.metrics.to_dict(), **self.settings, diverged=False)
        report["observer_stable"] = bool(ctrl.observer.is_stable)
        return TrackResult(report, robot_summary, result)


def robot_track(
    config: Any,
    reference: str = "circle",
    controller: str = "dme-da",
    disturbance: str = "constant",
    options: Any = None,
    *,
    duration: float | None = None,
    dt: float = 1e-3,
    method: str = "rk4",
    seed: int | None = 0,
    initial_offset: float = 0.0,
    period: float | None = None,
    discretisation: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
) -> RobotTrack:
    """Build the robot's tracking run (its reference, closed loop and discrete controller) once.

    Parameters
    ----------
    config : Config
        The robot's configuration (plant, ESO gains, controller gains).
    reference : str
        ``line``, ``circle`` or a reference file (only the samples the run needs are read).
    controller : str
        Velocity controller (:func:`~.velocity.get_velocity_controller`).
    disturbance : str
        ``none``, ``constant`` or ``square`` (:func:`~.disturbance.disturbance_from_spec`).
    options : ClosedLoopOptions, optional
        Torque limit, delay, noise, ESO switch, delayed signal.
    duration : float, optional
        Simulated time [s] (default: a reference file's duration, else :data:`ROBOT_DURATION`).
    dt : float
        Step / output interval [s] (a sampled run: the plant's RK4 step, dividing *period*).
    method : str
        ``rk4`` or ``cvodes`` (continuous runs).
    seed : int, optional
        Seed of the measurement noise.
    initial_offset : float
        Initial lateral offset [m].
    period : float, optional
        Run the discrete DME-DA at this sample period [s] (:func:`~.discrete_robot.discretise_dme_da`).
    discretisation, form : str
        The discrete ESO's method and form.
    delay_samples : int
        Computation delay [samples].

    Returns
    -------
    RobotTrack
        The closed loop (and discrete controller) built and checked, ready to :meth:`~RobotTrack.run`.

    Raises
    ------
    ConfigError, ModelError
        Bad times, reference, controller, disturbance, or more steps per sample than
        :data:`MAX_ROBOT_SUBSTEPS`.
    LimitError
        More samples than the ``samples`` limit.
    """
    from .disturbance import disturbance_from_spec
    from .reference import reference_from_spec
    from .simulation import check_run
    from .tracking_loop import ClosedLoopOptions, closed_loop
    from .velocity import get_velocity_controller

    options = options or ClosedLoopOptions()
    ref = reference_from_spec(reference, span=duration)
    T = float(duration if duration is not None else (ref.duration or ROBOT_DURATION))
    substeps = 1
    if period is None:
        check_run(T, dt, method, options.delay)
    else:
        from .sampled_loop import samples_per_period

        substeps = samples_per_period(period, dt)
        if substeps > MAX_ROBOT_SUBSTEPS:  # the robot's sample unrolls its RK4 steps
            raise ConfigError(
                f"--period {period:g} s is {substeps} steps of --dt {dt:g} s; the robot's sampled "
                f"run takes at most {MAX_ROBOT_SUBSTEPS} per sample (use a larger --dt)"
            )
    velocity = get_velocity_controller(controller, config)
    loop = closed_loop(config, ref, disturbance_from_spec(disturbance), velocity, options)
    settings = dict(
        controller=controller,
        reference=ref.name,
        disturbance=disturbance,
        duration=T,
        dt=dt,
        method=method,
        seed=seed,
        noise=options.noise,
        delay_signal=options.delay_signal,
        eso_beta1=config.eso.beta1,
        eso_beta2=config.eso.beta2,
        use_eso=options.use_eso,
        initial_offset=initial_offset,
    )
    if period is None:
        return RobotTrack(loop, T, dt, method, seed, initial_offset, settings)
    from .discrete_robot import discretise_dme_da

    settings.update(
        period=period,
        discretisation=discretisation,
        form=form,
        delay_samples=delay_samples,
        torque_limit=options.torque_limit,
    )
    ctrl = discretise_dme_da(
        period,
        discretisation,
        form,
        config=config,
        torque_limit=options.torque_limit,
        delay_samples=delay_samples,
    )
    return RobotTrack(loop, T, dt, method, seed, initial_offset, settings, ctrl, substeps)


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
            return _failed(self.settings, exc, loop_summary)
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
    from .loop_run import prepare_loop_run
    from .sampled_loop import prepare_sampled_loop_run

    given = disturbance not in (None, "none")
    dist = InputDisturbance.parse(str(disturbance)) if given else None
    T = LOOP_DURATION if duration is None else float(duration)
    settings: dict[str, Any] = dict(
        model=ml.name, setpoint=setpoint, disturbance=disturbance, duration=T, dt=dt
    )
    if period is None:
        prepared = prepare_loop_run(ml, T, dt, setpoint=setpoint, disturbance=dist)
        return LoopTrack(ml, prepared, settings)
    settings.update(period=period, discretisation=discretisation, form=form, delay_samples=delay_samples)
    prepared = prepare_sampled_loop_run(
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
