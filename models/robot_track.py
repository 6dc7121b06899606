"""The robot's track recipe: the paper's robot through the one tracking path of :mod:`.track_recipe`.

:func:`robot_track` builds the robot's run once — its reference (only the samples the run
needs), the closed loop with a velocity controller, the ESO, noise, delay and saturation
(:func:`~.tracking_loop.closed_loop`), and with ``period`` the discrete DME-DA
(:func:`~.discrete_robot.discretise_dme_da`) — and :meth:`RobotTrack.run` simulates it
(:func:`~.simulation.simulate`, or :func:`~.sampled_robot.simulate_sampled_robot` held on
the continuous plant) into the same :class:`~.track_recipe.TrackResult` a ``--model`` loop
gives.  The robot's additions: the baseline controllers' own disturbance estimate
(:func:`controller_estimate_metrics`), the discrete ESO's stability in the report and as
the hint of a diverged sampled run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dmeda_ctrl.errors import ConfigError, DivergenceError, ModelError

from .track_recipe import ROBOT_DURATION, TrackResult, failed_run

__all__ = ["MAX_ROBOT_SUBSTEPS", "RobotTrack", "controller_estimate_metrics", "robot_summary", "robot_track"]

#: Most RK4 steps per sample of the robot's sampled run (:func:`~.sampled_robot.robot_sample_function`).
MAX_ROBOT_SUBSTEPS = 10_000


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.6g}"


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
            return failed_run(self.settings, exc, robot_summary)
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
        from .sampled_robot import sampled_robot_result, simulate_sampled_robot, unstable_eso_hint

        ctrl, loop = self.discrete, self.loop
        try:
            run = simulate_sampled_robot(
                loop, ctrl, self.duration, substeps=self.substeps, x0=loop.x0(self.initial_offset)
            )
        except DivergenceError as exc:
            hint = unstable_eso_hint(ctrl)
            if hint:
                exc = DivergenceError(f"{exc}{hint}", exc.t, exc.reason)
            return failed_run(self.settings, exc, robot_summary)
        result = sampled_robot_result(loop, ctrl, run, dict(self.settings))
        report: dict[str, Any] = dict(result.metrics.to_dict(), **self.settings, diverged=False)
        report["observer_stable"] = bool(ctrl.observer.is_stable)
        return TrackResult(report, robot_summary, result)


def _check_sampled_options(controller: str, options: Any, period: float) -> None:
    """Refuse what the discrete DME-DA does not model, instead of dropping it (the commands say so first)."""
    for what, bad, why in (
        (f"controller {controller!r}", controller != "dme-da", "the discrete controller is DME-DA"),
        ("noise", options.noise > 0, "the discrete run has no measurement noise"),
        ("delay", options.delay > 0, "model a computation delay with delay_samples"),
        ("use_eso=False", not options.use_eso, "the discrete DME-DA always compensates with its ESO"),
    ):
        if bad:
            raise ModelError(f"{what} is not an option of a sampled run (period {period:g} s): {why}")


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
        :data:`MAX_ROBOT_SUBSTEPS`; with *period*, options the discrete DME-DA does not model
        (another controller, noise, a continuous delay, no ESO).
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
    _check_sampled_options(controller, options, period)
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
