"""The robustness study of a ``--model`` loop: its picklable recipe (:class:`ModelLoopSpec`).

A study (:func:`~.robustness.robustness_study`, :func:`~.robustness.worst_case_search`) takes
any :class:`~.robustness_tasks.LoopRecipe`.  :class:`ModelLoopSpec` is the recipe of a loop
resolved by :func:`~dmeda_ctrl.models.entry.resolve_model`: the model reference (a built-in
name or ``FILE.py:FUNC``, re-resolved in every worker process), the ADRC settings, the
``--set`` values and the operating point, plus what every run does (the set-point step and
the input disturbance of ``dmeda track --model``).  Its :meth:`~ModelLoopSpec.build` gives a
:class:`SweepLoop` (the parameter layout and nominal vector a study samples around); its runs
are :func:`~dmeda_ctrl.models.loop_batch.simulate_loop_batch` (RK4 mapped over the sets),
so a study's numbers do not depend on the executor nor on the split into tasks.  With a
sample ``period`` every run is ``dmeda track --model … --period T``'s: the loop's ADRC
controller discretised (``method``, ``form``, ``delay_samples``) and held between samples on
the continuous plant (:func:`~dmeda_ctrl.models.sampled_loop.simulate_sampled_loop`).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dmeda_ctrl.errors import DivergenceError
from dmeda_ctrl.models.batch import BatchResult
from dmeda_ctrl.models.entry import ModelLoop, resolve_model
from dmeda_ctrl.models.loop_batch import LOOP_METRIC_NAMES, simulate_loop_batch
from dmeda_ctrl.models.loop_run import InputDisturbance, PreparedRun
from dmeda_ctrl.models.sampled_loop import PreparedSampledRun, prepare_loop_or_sampled_run
from dmeda_ctrl.models.user_model import ControllerSpec

from .robustness_tasks import built_once

__all__ = ["ModelLoopSpec", "SweepLoop"]

Pairs = tuple[tuple[str, float], ...]


@dataclass(frozen=True, eq=False)
class SweepLoop:
    """What a study needs of a resolved loop.

    Attributes
    ----------
    ml : ModelLoop
        The resolved loop.
    parameters : Layout
        The loop's parameter layout (names, bounds, units).
    p0 : ndarray
        Its nominal parameter vector (``--set`` applied).
    """

    ml: ModelLoop
    parameters: Any
    p0: np.ndarray

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The parameter names, in vector order."""
        return tuple(self.parameters.names)


_LOOPS: dict[ModelLoopSpec, SweepLoop] = {}


@dataclass(frozen=True)
class ModelLoopSpec:
    """A picklable recipe of a ``--model`` loop and its runs.

    Parameters
    ----------
    model : str
        A built-in name or ``FILE.py:FUNC`` (an absolute path, so that a worker elsewhere finds it).
    controller : ControllerSpec, optional
        ADRC settings (merged ``--config`` table and options).
    parameters, x0, u0 : tuple of (name, value)
        ``--set`` values and the operating point.
    trim : bool
        Solve the control input holding *x0*.
    setpoint : float, optional
        The reference from t = 0 of every run.
    disturbance : str, optional
        ``NAME:step|square|sine:AMPLITUDE[:PERIOD]`` on an input of every run.
    period : float, optional
        Run the ADRC controller discretely at this sample period [s] (``dt`` must divide it).
    method, form : str
        With *period*: the observer's discretisation (zoh, tustin, euler) and form
        (predictive, current).
    delay_samples : int
        With *period*: the computation delay [samples].
    """

    model: str
    controller: ControllerSpec | None = None
    parameters: Pairs = ()
    x0: Pairs = ()
    u0: Pairs = ()
    trim: bool = False
    setpoint: float | None = None
    disturbance: str | None = None
    period: float | None = None
    method: str = "zoh"
    form: str = "predictive"
    delay_samples: int = 0

    #: Metrics of the runs, and those drawn as histograms.
    metric_names: ClassVar[tuple[str, ...]] = LOOP_METRIC_NAMES
    histogram_metrics: ClassVar[tuple[str, ...]] = (
        "iae",
        "overshoot_percent",
        "control_effort",
        "estimation_error_max",
    )
    default_metric: ClassVar[str] = "iae"
    #: The metrics of the study's text summary (besides ``--metric``).
    summary_metrics: ClassVar[tuple[str, ...]] = ("iae", "overshoot_percent", "settling_time_s")

    def input_disturbance(self) -> InputDisturbance | None:
        """The parsed :attr:`disturbance`.

        Returns
        -------
        InputDisturbance or None
            None without a disturbance.
        """
        return InputDisturbance.from_option(self.disturbance)

    def sampled(self) -> dict[str, Any]:
        """The discrete controller's keywords (empty without a :attr:`period`).

        Returns
        -------
        dict
            ``period``, ``method``, ``form``, ``delay_samples``.
        """
        if self.period is None:
            return {}
        return {
            "period": self.period,
            "method": self.method,
            "form": self.form,
            "delay_samples": self.delay_samples,
        }

    def build(self) -> SweepLoop:
        """The resolved loop (once per process and recipe).

        Returns
        -------
        SweepLoop
            The resolved loop, its parameter layout and nominal vector, cached per recipe.
        """
        return built_once(_LOOPS, self, self._build)

    def _build(self) -> SweepLoop:
        ml = resolve_model(
            self.model,
            controller=self.controller,
            parameters=dict(self.parameters),
            x0=dict(self.x0),
            u0=dict(self.u0),
            trim=self.trim,
        )
        return SweepLoop(ml, ml.loop.parameters, np.asarray(ml.p0, dtype=float))

    def run_batch(
        self,
        params: np.ndarray,
        settings: dict[str, Any],
        seeds: list[int | None] | None = None,
        stop: threading.Event | None = None,
    ) -> BatchResult:
        """The runs of *params* (:func:`~dmeda_ctrl.models.loop_batch.simulate_loop_batch`).

        Parameters
        ----------
        params : ndarray (k, n_p)
            Parameter sets.
        settings : dict
            ``duration`` and ``dt`` [s] (the others are the robot's and unused).
        seeds : list, optional
            Unused (a model loop's runs have no noise).
        stop : threading.Event, optional
            Ends the batch between two runs.

        Returns
        -------
        BatchResult
            One entry per row of *params*: metrics, divergence flag and reason, seeds.
        """
        return simulate_loop_batch(
            self.build().ml,
            params,
            settings["duration"],
            settings["dt"],
            setpoint=self.setpoint,
            disturbance=self.input_disturbance(),
            stop=stop,
            **self.sampled(),
        )

    def check_runs(self, duration: float, dt: float, varied: Sequence[str] = ()) -> None:
        """Refuse runs that cannot start, before any work: bad times, the ``samples`` limit,
        a disturbance on an input the loop does not have (the run is built, not integrated).

        Parameters
        ----------
        duration, dt : float
            The study's times [s].
        varied : sequence of str
            The varied parameters (:meth:`~dmeda_ctrl.analysis.robustness_tasks.LoopRecipe.check_runs`): any of a model loop's may
            vary, also with a period (its discrete controller has no parameters of its own).

        Raises
        ------
        ModelError
            Naming the problem.
        """
        self._prepared(duration, dt)

    def _prepared(self, duration: float, dt: float) -> PreparedRun | PreparedSampledRun:
        """The loop's run built once (continuous, or at :attr:`period`), for any parameter vector."""
        return prepare_loop_or_sampled_run(
            self.build().ml,
            duration,
            dt,
            setpoint=self.setpoint,
            disturbance=self.input_disturbance(),
            **self.sampled(),
        )

    def describe(self) -> dict[str, Any]:
        """The study's settings of this loop (``meta`` of the summary).

        Returns
        -------
        dict
            ``model``, ``setpoint`` and ``disturbance`` of the recipe.
        """
        out = {"model": self.build().ml.name, "setpoint": self.setpoint, "disturbance": self.disturbance}
        sampled = self.sampled()
        if sampled:
            sampled["discretisation"] = sampled.pop("method")
        return {**out, **sampled}

    def worst_runs(
        self, batch: BatchResult, order: list[int], duration: float, dt: float
    ) -> list[tuple[int, Any]]:
        """Re-simulate the runs *order* with their traces (those that diverge are left out).

        Parameters
        ----------
        batch : BatchResult
            The study's runs.
        order : list of int
            Run indices.
        duration, dt : float
            The study's times [s].

        Returns
        -------
        list of (int, LoopSimulation)
            ``(index, run)`` for each index of *order* whose run does not diverge, in *order*.
        """
        if not order:
            return []
        prep = self._prepared(duration, dt)  # compiled once for all the runs
        out = []
        for i in order:
            try:
                res = prep.simulate(batch.parameters[i].copy())
            except DivergenceError:
                continue
            out.append((i, res))
        return out
