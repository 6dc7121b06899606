"""The robustness study of the robot: its picklable recipe (:class:`LoopSpec`).

A study (:func:`~.robustness.robustness_study`, :func:`~.robustness.worst_case_search`) takes
any :class:`~.robustness_tasks.LoopRecipe`; :class:`LoopSpec` is the robot's (the ``--model``
loop's is :class:`~.model_sweep.ModelLoopSpec`): the configuration, reference, velocity
controller, disturbance and options a worker process rebuilds the
:class:`~dmeda_ctrl.models.tracking_loop.ClosedLoop` from.  Its runs are the mapped
:func:`~dmeda_ctrl.models.batch.simulate_batch`, or with a sample ``period`` the discrete
DME-DA of ``dmeda track --period`` (:func:`~dmeda_ctrl.models.sampled_robot.sampled_robot_batch`).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.batch import METRIC_NAMES, BatchResult, simulate_batch
from dmeda_ctrl.models.discrete_robot import discretise_dme_da
from dmeda_ctrl.models.reference import Reference, reference_from_spec
from dmeda_ctrl.models.sampled_loop import samples_per_period
from dmeda_ctrl.models.sampled_robot import sampled_robot_batch, sampled_robot_result, simulate_sampled_robot
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoop, ClosedLoopOptions, closed_loop

from .robustness_tasks import built_once

__all__ = ["LoopSpec"]


_LOOPS: dict[LoopSpec, ClosedLoop] = {}
_CONTROLLERS: dict[LoopSpec, Any] = {}


@dataclass(frozen=True)
class LoopSpec:
    """A picklable recipe of a closed loop (what a worker process rebuilds).

    Parameters
    ----------
    config : Config
        Robot, kinematic, dynamic and ESO configuration.
    reference : str
        ``"line"``, ``"circle"`` or a reference file.
    controller : str
        Velocity controller name.
    disturbance : str
        ``"none"``, ``"constant"`` or ``"square"``.
    options : ClosedLoopOptions
        Torque limit, delay, noise, ...
    reference_span : float, optional
        Seconds of a file reference the runs need: only those samples are interpolated
        (:func:`~dmeda_ctrl.models.reference.load_reference`); a study may not run longer.
        Default: the whole file.
    period : float, optional
        Run the discrete DME-DA at this sample period [s] instead of the continuous
        controller: every run is ``dmeda track --period``'s
        (:func:`~dmeda_ctrl.models.sampled_robot.sampled_robot_batch`; ``dt`` must divide it,
        only the plant's parameters may vary, no noise, delay or other controller).
    method, form : str
        With *period*: the ESO's discretisation and form.
    delay_samples : int
        With *period*: the computation delay [samples].
    """

    config: Config = field(default_factory=default_config)
    reference: str = "circle"
    controller: str = "dme-da"
    disturbance: str = "constant"
    options: ClosedLoopOptions = field(default_factory=ClosedLoopOptions)
    reference_span: float | None = None
    period: float | None = None
    method: str = "zoh"
    form: str = "predictive"
    delay_samples: int = 0

    #: Metrics of the runs, and those drawn as histograms.
    metric_names: ClassVar[tuple[str, ...]] = METRIC_NAMES
    histogram_metrics: ClassVar[tuple[str, ...]] = (
        "position_error_max",
        "steady_position_error_max",
        "disturbance_estimate_error_max",
        "overshoot_percent",
    )
    default_metric: ClassVar[str] = "position_error_max"
    #: The metrics of the study's text summary (besides ``--metric``).
    summary_metrics: ClassVar[tuple[str, ...]] = ("position_error_max", "steady_position_error_max")

    def run_batch(
        self,
        params: np.ndarray,
        settings: dict[str, Any],
        seeds: list[int | None] | None = None,
        stop: threading.Event | None = None,
    ) -> BatchResult:
        """The runs of *params* (:func:`~dmeda_ctrl.models.batch.simulate_batch`).

        Parameters
        ----------
        params : ndarray (k, n_p)
            Parameter sets.
        settings : dict
            ``duration``, ``dt``, ``initial_offset``, ``threads`` (and ``runs_per_call``).
        seeds : list, optional
            Noise seeds per run (used when the loop has noise).
        stop : threading.Event, optional
            Ends the batch early.

        Returns
        -------
        BatchResult
            One run per row of *params*: its metrics (:attr:`metric_names`, NaN where it diverged),
            divergence flag and message, and noise seed (none with :attr:`period`, whose runs are the
            sampled ones).
        """
        loop = self.build()
        if self.period is not None:
            return sampled_robot_batch(
                loop,
                self.discrete_controller(),
                params,
                settings["duration"],
                substeps=samples_per_period(self.period, settings["dt"]),
                initial_offset=settings["initial_offset"],
                stop=stop,
            )
        noisy = loop.options.noise > 0
        return simulate_batch(
            loop,
            params,
            settings["duration"],
            settings["dt"],
            initial_offset=settings["initial_offset"],
            seeds=[int(s) for s in seeds if s is not None] if noisy and seeds is not None else None,
            threads=settings["threads"],
            runs_per_call=settings.get("runs_per_call"),
            stop=stop,
        )

    def describe(self) -> dict[str, Any]:
        """The study's settings of this loop (``meta`` of the summary).

        Returns
        -------
        dict
            ``controller``, ``reference`` and ``disturbance`` names; with :attr:`period` also
            ``period`` [s], ``discretisation``, ``form`` and ``delay_samples``.
        """
        out: dict[str, Any] = {
            "controller": self.controller,
            "reference": self.reference,
            "disturbance": self.disturbance,
        }
        if self.period is not None:
            out.update(
                period=self.period,
                discretisation=self.method,
                form=self.form,
                delay_samples=self.delay_samples,
            )
        return out

    def discrete_controller(self) -> Any:
        """The discrete DME-DA of :attr:`period` (built once per process and spec).

        Returns
        -------
        DiscreteDmeDa
            The step function, its two observers (v, ω), limits and initial state at :attr:`period`
            (the same object for an equal spec in one process).

        Raises
        ------
        ModelError
            No period, a controller other than DME-DA, noise or an actuation delay (what the
            discrete controller does not model), bad method, form or delay.
        """
        return built_once(_CONTROLLERS, self, self._discretise)

    def _discretise(self) -> Any:
        if self.period is None:
            raise ModelError("the loop has no sample period: its controller is continuous")
        o = self.options
        for what, bad, why in (
            (
                f"--controller {self.controller}",
                self.controller != "dme-da",
                "the discrete controller is DME-DA",
            ),
            ("--noise", o.noise > 0, "the discrete run has no measurement noise"),
            ("--delay", o.delay > 0, "use --delay-samples N"),
        ):
            if bad:
                raise ModelError(f"{what} is not an option of --period ({why})")
        return discretise_dme_da(
            self.period,
            self.method,
            self.form,
            config=self.config,
            torque_limit=o.torque_limit,
            delay_samples=self.delay_samples,
        )

    def check_runs(self, duration: float, dt: float, varied: Sequence[str] = ()) -> None:
        """Refuse sampled runs that cannot start, before any work (nothing to check without :attr:`period`).

        Parameters
        ----------
        duration, dt : float
            The study's times [s] (*dt* must divide the period).
        varied : sequence of str
            The varied parameters: with a period only the plant's.

        Raises
        ------
        ModelError
            Naming the problem.
        """
        if self.period is None:
            return
        self.discrete_controller()
        samples_per_period(self.period, dt)
        if duration < self.period:
            raise ModelError(
                f"--duration {duration:g} s is shorter than one sample (--period {self.period:g} s)"
            )
        plant = self.build().parameters.group("plant").names
        other = [n for n in varied if n not in plant]
        if other:
            raise ModelError(
                f"{other[0]}: the discrete controller keeps the design of its configuration, so with "
                f"--period only the plant's parameters can vary ({', '.join(plant)})"
            )

    def rerun(
        self, p: np.ndarray, seed: int | None, duration: float, dt: float, initial_offset: float
    ) -> Any:
        """One run with its traces (the report's worst runs): continuous, or at :attr:`period`.

        Parameters
        ----------
        p : ndarray (n_p,)
            The run's parameter vector.
        seed : int or None
            Its noise seed.
        duration, dt : float
            The study's times [s].
        initial_offset : float
            Lateral initial offset [m].

        Returns
        -------
        SimulationResult
            The run's time series, tracking metrics and metadata; with :attr:`period` sampled at the
            controller's instants, with :meth:`describe` as metadata.

        Raises
        ------
        DivergenceError
            The run diverges.
        """
        loop = self.build()
        if self.period is None:
            return simulate(loop, duration, dt, p=p, seed=seed, initial_offset=initial_offset)
        ctrl = self.discrete_controller()
        steps = samples_per_period(self.period, dt)
        run = simulate_sampled_robot(loop, ctrl, duration, substeps=steps, x0=loop.x0(initial_offset), p=p)
        return sampled_robot_result(loop, ctrl, run, self.describe(), p=p)

    def build(self) -> ClosedLoop:
        """The closed loop (built once per process and spec).

        Returns
        -------
        ClosedLoop
            The loop of this recipe (the same object for an equal spec in one process).
        """
        return built_once(_LOOPS, self, self._build)

    def _build(self) -> ClosedLoop:
        ref: str | Reference = self.reference
        if self.reference_span is not None:
            ref = reference_from_spec(self.reference, span=self.reference_span)
        return closed_loop(self.config, ref, self.disturbance, self.controller, self.options)
