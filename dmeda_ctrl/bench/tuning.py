"""Offline, reproducible gain tuning of the paper's baseline controllers (PSO-GA-PID, ACO-NN, GA-SMC).

Run ``python -m dmeda_ctrl.bench.tuning --out FILE [--budget N] [--seed S]`` to re-tune all
three baselines and write the gains to FILE (atomically); the shipped gains are
``models/data/tuned_gains.json`` of the source tree.  The tuned gains are stored in the
package, with this script, rather than re-tuned on every run.  An existing FILE is only
replaced if it is a tuned-gains file (``--controller`` keeps its other records).

Tuning cost (documented scenario, :class:`TuningScenario`)
    Two closed-loop runs on the plant with the paper's parameters and constant disturbance
    ε_d plus a step of ``step_amplitude`` = 10 m/s² on the v-channel acceleration at
    ``step_time`` = 5 s (the size of the Fig. 10 square wave): the straight line (0.5 m/s,
    starting ``line_offset`` = 0.3 m to the left) and the circle (R = 2 m, 0.5 m/s, on the
    reference), each ``duration`` = 10 s at the fixed RK4 step ``dt`` = 2 ms.  Per run the
    ITAE ``∫ t (‖p − p_r‖ + w_v |v_c − v| + w_ω |ω_c − ω|) dt`` (w_v = 0.1 s, w_ω = 0.05 m·s/rad);
    the cost is the sum of both runs.  A run that diverges costs :data:`DIVERGED_COST`.
    Fairness constraint: the baselines get the same velocity-loop bandwidth budget as
    DME-DA (K_f = 100 s⁻¹): gains whose high-frequency loop gain
    (:func:`~dmeda_ctrl.models.baselines.high_frequency_gain`) exceeds ``max_loop_gain`` = 100 s⁻¹ in either
    channel are infeasible (cost :data:`CONSTRAINT_COST` × (1 + relative excess)).  Without
    it ITAE drives every gain to its upper bound.

Search spaces (:data:`SEARCH_SPACES`) are boxes, log-scaled for positive gains; the
optimisers work on the unit-free (log) coordinates.  Algorithms, as the paper names the
baselines: PSO–GA hybrid for the PID, continuous ACO (ACO_R) for the RBF network, GA for
the SMC (all from :mod:`dmeda_ctrl.optim`).  The compiled fixed-step
simulator is built once per run and the gains are passed as closed-loop parameters, so no
candidate recompiles anything.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ConfigError, DmedaError, SimulationError
from dmeda_ctrl.io import atomic_write_text, read_text_file, to_jsonable
from dmeda_ctrl.models.baselines import (
    BASELINE_NAMES,
    TUNED_GAINS_FORMAT,
    UNTUNED_GAINS,
    baseline_controller,
    high_frequency_gain,
)
from dmeda_ctrl.models.disturbance import DisturbanceSpec, step
from dmeda_ctrl.models.simulation import fixed_step_simulator, simulate
from dmeda_ctrl.models.tracking_loop import closed_loop
from dmeda_ctrl.optim import minimize
from dmeda_ctrl.options import require_nonnegative, require_positive

__all__ = [
    "TuningScenario",
    "SEARCH_SPACES",
    "TUNING_ALGORITHMS",
    "DIVERGED_COST",
    "CONSTRAINT_COST",
    "TuningProblem",
    "TuningRecord",
    "tune",
    "tune_all",
    "main",
]

#: Cost of a diverging run (finite so the optimisers can rank it).
DIVERGED_COST = 1e6
#: Base cost of gains violating the loop-gain budget (scaled by 1 + relative excess).
CONSTRAINT_COST = 1e3

#: Optimiser per baseline (names of :func:`dmeda_ctrl.optim.optimizer`).
TUNING_ALGORITHMS = {"pso-ga-pid": "pso-ga", "aco-nn": "acor", "ga-smc": "ga"}

#: (parameter, lower, upper, log-scaled) per baseline.
SEARCH_SPACES: dict[str, tuple[tuple[str, float, float, bool], ...]] = {
    "pso-ga-pid": (
        ("pid_kp_v", 0.5, 200.0, True),
        ("pid_ki_v", 0.1, 500.0, True),
        ("pid_kd_v", 1e-3, 2.0, True),
        ("pid_kp_omega", 0.5, 200.0, True),
        ("pid_ki_omega", 0.1, 500.0, True),
        ("pid_kd_omega", 1e-3, 2.0, True),
        ("pid_n", 10.0, 200.0, True),
        ("pid_windup", 5.0, 100.0, True),
    ),
    "aco-nn": (
        ("nn_k_v", 0.5, 200.0, True),
        ("nn_k_omega", 0.5, 200.0, True),
        ("nn_gamma_v", 0.1, 2000.0, True),
        ("nn_gamma_omega", 0.1, 2000.0, True),
        ("nn_sigma", 1e-4, 1.0, True),
        ("nn_width", 0.2, 3.0, True),
    ),
    "ga-smc": (
        ("smc_lambda_v", 0.1, 50.0, True),
        ("smc_k_v", 0.1, 50.0, True),
        ("smc_phi_v", 0.01, 2.0, True),
        ("smc_eta_v", 0.1, 200.0, True),
        ("smc_lambda_omega", 0.1, 50.0, True),
        ("smc_k_omega", 0.1, 50.0, True),
        ("smc_phi_omega", 0.01, 2.0, True),
        ("smc_eta_omega", 0.1, 200.0, True),
    ),
}


@dataclass(frozen=True)
class TuningScenario:
    """The documented tuning scenario (module docstring).

    Parameters
    ----------
    duration : float
        Length of each run [s].
    dt : float
        Fixed RK4 step [s].
    line_offset : float
        Initial lateral offset on the line [m].
    step_amplitude : float
        Acceleration step on the v channel [m/s²].
    step_time : float
        Time of the step [s].
    weight_v : float
        Weight of ``|v_c − v|`` in the ITAE integrand [s].
    weight_omega : float
        Weight of ``|ω_c − ω|`` [m·s/rad].
    max_loop_gain : float
        Velocity-loop bandwidth budget [1/s] (DME-DA's K_f).
    references : tuple of str
        The runs: ``"line"`` and/or ``"circle"``.
    """

    duration: float = 10.0
    dt: float = 2e-3
    line_offset: float = 0.3
    step_amplitude: float = 10.0
    step_time: float = 5.0
    weight_v: float = 0.1
    weight_omega: float = 0.05
    max_loop_gain: float = 100.0
    references: tuple[str, ...] = ("line", "circle")

    def __post_init__(self) -> None:
        require_positive("duration", self.duration)
        require_positive("dt", self.dt)
        require_positive("max_loop_gain", self.max_loop_gain)
        for name in ("line_offset", "weight_v", "weight_omega", "step_time"):
            require_nonnegative(name, getattr(self, name))
        if not self.references or any(r not in ("line", "circle") for r in self.references):
            raise ConfigError(f"references must be 'line'/'circle', got {self.references!r}")


@dataclass(frozen=True)
class TuningRecord:
    """Result of one tuning run (what goes into ``tuned_gains.json``).

    Attributes
    ----------
    controller, algorithm : str
        Baseline and optimiser.
    param_names : tuple of str
        Gain names, the order of *untuned* and *tuned*.
    untuned, tuned : tuple of float
        Starting and tuned gains.
    cost_untuned, cost_tuned : float
        Their tuning costs.
    seed, budget, evaluations : int
        Optimiser seed, evaluation budget, evaluations spent.
    seconds : float
        Wall time.
    date : str
        UTC time stamp (ISO 8601).
    scenario : dict
        The :class:`TuningScenario` fields.
    bounds : dict
        ``name -> [lower, upper, "log"|"linear"]``.
    """

    controller: str
    algorithm: str
    param_names: tuple[str, ...]
    untuned: tuple[float, ...]
    tuned: tuple[float, ...]
    cost_untuned: float
    cost_tuned: float
    seed: int
    budget: int
    evaluations: int
    seconds: float
    date: str
    scenario: dict[str, Any] = field(default_factory=dict)
    bounds: dict[str, list[Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary.

        Returns
        -------
        dict
            Every field, converted by :func:`~dmeda_ctrl.io.to_jsonable` (arrays as lists).
        """
        out: dict[str, Any] = to_jsonable(asdict(self))
        return out


class TuningProblem:
    """The tuning cost of one baseline: compiled simulators built once, gains passed in ``p``.

    Parameters
    ----------
    controller : str
        One of :data:`~dmeda_ctrl.models.baselines.BASELINE_NAMES`.
    scenario : TuningScenario, optional
        Default :class:`TuningScenario` ().
    config : Config, optional
        Plant and nominal parameters (default: the paper's).
    """

    def __init__(
        self, controller: str, scenario: TuningScenario | None = None, config: Config | None = None
    ) -> None:
        if controller not in SEARCH_SPACES:
            raise ConfigError(f"unknown baseline {controller!r}; baselines: {', '.join(BASELINE_NAMES)}")
        self.controller = controller
        self.scenario = scenario or TuningScenario()
        self.config = config or default_config()
        space = SEARCH_SPACES[controller]
        self.param_names = tuple(s[0] for s in space)
        self._lo = np.array([s[1] for s in space])
        self._hi = np.array([s[2] for s in space])
        self._log = np.array([s[3] for s in space])
        model = baseline_controller(controller, self.config, gains=UNTUNED_GAINS[controller])
        sc = self.scenario
        dist = DisturbanceSpec("tuning", step(sc.step_amplitude, sc.step_time, "accel_v"), True)
        self._runs = []
        for ref in sc.references:
            loop = closed_loop(self.config, ref, dist, model)
            sim = fixed_step_simulator(loop, sc.dt)
            offset = sc.line_offset if ref == "line" else 0.0
            idx = [loop.parameter_names.index(n) for n in self.param_names]
            self._runs.append((loop, sim, loop.x0(offset), idx))

    # -- coordinates ---------------------------------------------------------------
    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of the search coordinates."""
        return np.where(self._log, np.log10(self._lo), self._lo)

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of the search coordinates."""
        return np.where(self._log, np.log10(self._hi), self._hi)

    def to_gains(self, u: np.ndarray) -> np.ndarray:
        """Search coordinates -> gains.

        Parameters
        ----------
        u : ndarray
            Search coordinates (log10 of the log-scaled gains).

        Returns
        -------
        ndarray
            Gains in :attr:`param_names` order.
        """
        u = np.asarray(u, dtype=float)
        return np.where(self._log, 10.0**u, u)

    def to_coordinates(self, gains: np.ndarray) -> np.ndarray:
        """Gains -> search coordinates (clipped into the box).

        Parameters
        ----------
        gains : ndarray
            Gains in :attr:`param_names` order.

        Returns
        -------
        ndarray
            Same shape as *gains*: log10 of the log-scaled gains, the others as they are
            (after clipping).
        """
        g = np.clip(np.asarray(gains, dtype=float), self._lo, self._hi)
        return np.where(self._log, np.log10(g), g)

    # -- cost --------------------------------------------------------------------
    def run_cost(self, gains: np.ndarray, run: int) -> float:
        """ITAE cost of one scenario run.

        Parameters
        ----------
        gains : ndarray
            Gains in :attr:`param_names` order.
        run : int
            Index into the scenario's references.

        Returns
        -------
        float
            ``∫ t (‖p − p_r‖ + w_v |v_c − v| + w_ω |ω_c − ω|) dt``, or :data:`DIVERGED_COST`.
        """
        loop, sim, x0, idx = self._runs[run]
        p = np.array(loop.p0, dtype=float)
        p[idx] = gains
        sc = self.scenario
        try:
            res = simulate(loop, sc.duration, dt=sc.dt, simulator=sim, x0=x0, p=p)
        except SimulationError:
            return DIVERGED_COST
        t = res.t - res.t[0]
        ep = res.position_error
        ev = np.abs(res.commands[:, 0] - res.state("v"))
        ew = np.abs(res.commands[:, 1] - res.state("omega"))
        integrand = t * (ep + sc.weight_v * ev + sc.weight_omega * ew)
        value = float(np.trapezoid(integrand, t))
        return value if math.isfinite(value) else DIVERGED_COST

    def cost(self, gains: np.ndarray) -> float:
        """Total tuning cost of *gains* (sum over the scenario's runs).

        Gains whose velocity-loop gain exceeds ``scenario.max_loop_gain`` are infeasible:
        they cost ``CONSTRAINT_COST`` plus the relative excess, without simulating.

        Parameters
        ----------
        gains : ndarray
            Gains in :attr:`param_names` order.

        Returns
        -------
        float
            The sum of the runs' costs, capped at ``DIVERGED_COST``; infeasible gains cost
            ``CONSTRAINT_COST · (1 + relative excess)``.
        """
        gains = np.asarray(gains, dtype=float).ravel()
        hf = high_frequency_gain(self.controller, dict(zip(self.param_names, gains)))
        excess = max(hf.values()) / self.scenario.max_loop_gain - 1.0
        if excess > 0:
            return CONSTRAINT_COST * (1.0 + excess)
        return min(DIVERGED_COST, sum(self.run_cost(gains, i) for i in range(len(self._runs))))

    def cost_of_coordinates(self, u: np.ndarray) -> float:
        """Cost at search coordinates *u* (what the optimisers minimise).

        Parameters
        ----------
        u : ndarray
            Search coordinates.

        Returns
        -------
        float
            ``cost(to_gains(u))``.
        """
        return self.cost(self.to_gains(u))


def _algorithm_options(algorithm: str, budget: int) -> dict[str, Any]:
    pop = int(max(8, min(30, budget // 10)))
    if algorithm == "pso-ga":
        return {"pso": {"particles": pop}}
    if algorithm == "acor":
        return {"archive": pop, "ants": max(4, pop // 2)}
    if algorithm == "ga":
        return {"population": pop}
    return {}


def tune(
    controller: str,
    budget: int = 300,
    seed: int = 0,
    scenario: TuningScenario | None = None,
    config: Config | None = None,
    algorithm: str | None = None,
) -> TuningRecord:
    """Tune baseline *controller* and return the record (does not write anything).

    Parameters
    ----------
    controller : str
        One of :data:`~dmeda_ctrl.models.baselines.BASELINE_NAMES`.
    budget : int
        Cost evaluations (each = one simulation per scenario run).
    seed : int
        Seed of the optimiser's Generator.
    scenario : TuningScenario, optional
        Default :class:`TuningScenario` ().
    config : Config, optional
        Plant and nominal parameters.
    algorithm : str, optional
        Optimiser (default :data:`TUNING_ALGORITHMS`).

    Returns
    -------
    TuningRecord
        The better of the tuned and the starting gains, with both costs.
    """
    start = time.perf_counter()
    prob = TuningProblem(controller, scenario, config)
    algorithm = algorithm or TUNING_ALGORITHMS[controller]
    untuned = np.array([UNTUNED_GAINS[controller][n] for n in prob.param_names])
    cost0 = prob.cost(untuned)
    res = minimize(
        prob.cost_of_coordinates,
        prob.lower,
        prob.upper,
        algorithm=algorithm,
        max_evaluations=int(budget),
        seed=int(seed),
        options=_algorithm_options(algorithm, int(budget)),
    )
    gains = prob.to_gains(res.x_best)
    cost1 = prob.cost(gains)
    if cost1 > cost0:  # the optimiser never saw the start point; keep the better one honestly
        gains, cost1 = untuned, cost0
    return TuningRecord(
        controller=controller,
        algorithm=algorithm,
        param_names=prob.param_names,
        untuned=tuple(float(v) for v in untuned),
        tuned=tuple(float(v) for v in gains),
        cost_untuned=float(cost0),
        cost_tuned=float(cost1),
        seed=int(seed),
        budget=int(budget),
        evaluations=int(res.evaluations),
        seconds=time.perf_counter() - start,
        date=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        scenario=asdict(prob.scenario),
        bounds={s[0]: [s[1], s[2], "log" if s[3] else "linear"] for s in SEARCH_SPACES[controller]},
    )


def tune_all(
    budget: int = 300,
    seed: int = 0,
    out: str | Path | None = None,
    controllers: tuple[str, ...] = BASELINE_NAMES,
    progress: Callable[[TuningRecord], None] | None = None,
) -> dict[str, Any]:
    """Tune several baselines and (optionally) write the tuned-gains file.

    Parameters
    ----------
    budget : int
        Cost evaluations per baseline.
    seed : int
        Master seed: baseline ``i`` of :data:`~dmeda_ctrl.models.baselines.BASELINE_NAMES`
        uses ``seed + i``.
    out : path-like, optional
        Where to write the JSON file (atomically); ``None``: do not write.
    controllers : tuple of str
        The baselines to tune.
    progress : callable, optional
        Called with each :class:`TuningRecord` as it is done.

    Returns
    -------
    dict
        The file's content (``format``, ``version``, ``generator``, ``controllers``).
    """
    records = {}
    for name in controllers:
        rec = tune(name, budget=budget, seed=seed + BASELINE_NAMES.index(name))
        records[name] = rec.to_dict()
        if progress is not None:
            progress(rec)
    data = {
        "format": TUNED_GAINS_FORMAT,
        "version": 1,
        "generator": "python -m dmeda_ctrl.bench.tuning",
        "controllers": records,
    }
    if out is not None:
        atomic_write_text(out, json.dumps(data, indent=2) + "\n")
    return data


def _existing_records(path: Path) -> dict[str, Any] | None:
    """The records of an existing tuned-gains file (``None`` if there is no file).

    Anything else at *path* is refused: the script never overwrites a file it did not write.
    """
    if not path.exists():
        return None
    text = read_text_file(path, "tuned-gains file")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"--out {str(path)!r} exists and is not a tuned-gains file ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != TUNED_GAINS_FORMAT:
        raise ConfigError(
            f"--out {str(path)!r} exists and is not a {TUNED_GAINS_FORMAT} file; refusing to replace it"
        )
    records = data.get("controllers", {})
    return dict(records) if isinstance(records, dict) else {}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point (``python -m dmeda_ctrl.bench.tuning``).

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0, or 2 for bad input (a one-line message on stderr).
    """
    ap = argparse.ArgumentParser(prog="python -m dmeda_ctrl.bench.tuning", description=__doc__.split("\n")[0])
    ap.add_argument("--budget", type=int, default=300, help="cost evaluations per controller (default 300)")
    ap.add_argument("--seed", type=int, default=0, help="master seed (controller i uses seed + i)")
    ap.add_argument(
        "--out",
        required=True,
        help="output JSON (to update the shipped gains, pass models/data/tuned_gains.json "
        "of a source checkout)",
    )
    ap.add_argument(
        "--controller", action="append", choices=BASELINE_NAMES, help="tune only this baseline (repeatable)"
    )
    args = ap.parse_args(argv)

    def report(rec: TuningRecord) -> None:
        print(
            f"{rec.controller}: {rec.algorithm} cost {rec.cost_untuned:.4g} -> {rec.cost_tuned:.4g} "
            f"({rec.evaluations} evaluations, {rec.seconds:.1f} s)",
            file=sys.stderr,
        )

    controllers = tuple(args.controller) if args.controller else BASELINE_NAMES
    try:
        old = _existing_records(Path(args.out))
        data = tune_all(args.budget, args.seed, None, controllers, report)
    except DmedaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    if args.controller and old:  # keep the records of the controllers not re-tuned
        data["controllers"] = {**old, **data["controllers"]}
    atomic_write_text(args.out, json.dumps(data, indent=2) + "\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
