"""The design of a robustness study: its distributions checked against the loop, and the samples.

A study (:mod:`.robustness`) varies parameters of a loop by name, one distribution each
(:mod:`.distributions`).  :func:`parse_distributions` checks every name against the loop's
parameter layout ("did you mean") and each distribution against its parameter's physical
bounds (a ``truncnormal`` is truncated to them, one leaving them is refused);
:func:`sample_parameters` draws the ``runs × n_p`` parameter matrix: a Latin hypercube, a
scrambled Sobol sequence (:mod:`scipy.stats.qmc`) or plain random uniforms mapped through
each distribution's quantile function, the other parameters at their nominal values.
:func:`check_metric` refuses a metric the recipe's runs do not have.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.stats import qmc

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.rng import make_rng

from .distributions import Distribution, parse_distribution_list
from .robustness_tasks import LoopRecipe

__all__ = ["SAMPLINGS", "check_metric", "parameter_bounds", "parse_distributions", "sample_parameters"]

#: Designs of the uniform samples.
SAMPLINGS = ("lhs", "sobol", "random")


def parse_distributions(specs: Sequence[str], loop: Any = None) -> dict[str, Distribution]:
    """Parse ``NAME=KIND(A,B)`` specifications; names are checked against *loop*'s parameters.

    Parameters
    ----------
    specs : sequence of str
        The specifications (:mod:`.distributions`).
    loop : ClosedLoop or SweepLoop, optional
        Closed loop whose ``parameters`` layout must contain each name; each distribution
        must stay within its parameter's physical bounds (a ``truncnormal`` is truncated
        to them).

    Returns
    -------
    dict
        Name -> Distribution (in the given order).
    """
    out = parse_distribution_list(specs)
    if loop is not None:
        out = _check_names(loop, out)
    return out


def _check_names(loop: Any, dists: Mapping[str, Distribution]) -> dict[str, Distribution]:
    """The distributions for *loop*: every name is one of its parameters, no ``scale``
    multiplies a nominal value of 0 (it would vary nothing: every run would get 0), and each
    stays within its parameter's physical bounds (:meth:`Distribution.bounded`: a
    ``truncnormal`` is truncated to them, a distribution leaving them is refused)."""
    valid = list(loop.parameter_names)
    out: dict[str, Distribution] = {}
    for name, dist in dists.items():
        if name not in valid:
            close = difflib.get_close_matches(name, valid, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown parameter {name!r}{hint} valid: {', '.join(valid)}")
        nominal = float(loop.p0[loop.parameters.index(name)])
        if dist.kind == "scale" and nominal == 0.0:
            raise ConfigError(
                f"{name}={dist}: the nominal {name} of this loop is 0, so a scale varies nothing; "
                "give its values, e.g. uniform(low,high)"
            )
        sig = loop.parameters.signal(name)
        out[name] = dist.bounded(name, sig.minimum, sig.maximum, nominal, sig.unit)
    return out


def parameter_bounds(loop: Any, names: Sequence[str]) -> dict[str, tuple[float | None, float | None]]:
    """The physical bounds ``(minimum, maximum)`` of parameters of *loop* (None: unbounded).

    Parameters
    ----------
    loop : ClosedLoop or SweepLoop
        The closed loop.
    names : sequence of str
        Parameter names.

    Returns
    -------
    dict
        Name -> ``(minimum, maximum)``.
    """
    return {n: (loop.parameters.signal(n).minimum, loop.parameters.signal(n).maximum) for n in names}


def check_metric(spec: LoopRecipe, metric: str) -> None:
    """Refuse a metric the runs of *spec* do not have ("did you mean").

    Parameters
    ----------
    spec : LoopRecipe
        The study's recipe (its ``metric_names``).
    metric : str
        The ranking / worst-case metric.

    Raises
    ------
    ConfigError
        An unknown metric.
    """
    names = tuple(spec.metric_names)
    if metric not in names:
        close = difflib.get_close_matches(metric, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown metric {metric!r}{hint} valid: {', '.join(names)}")


def sample_parameters(
    loop: Any,
    distributions: Mapping[str, Distribution],
    runs: int,
    sampling: str = "lhs",
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Parameter matrix ``runs × n_p``: the nominal values with the varied ones sampled.

    Parameters
    ----------
    loop : ClosedLoop or SweepLoop
        The closed loop (nominal values and names).
    distributions : mapping
        Name -> Distribution.
    runs : int
        Number of parameter sets.
    sampling : {"lhs", "sobol", "random"}
        Design of the uniform samples (``"sobol"``: *runs* a power of 2).
    rng : Generator or int, optional
        The study's generator.

    Returns
    -------
    ndarray (runs, n_p)
        One row per run, columns in the loop's parameter order.

    Raises
    ------
    ConfigError
        Unknown names or sampling, or ``"sobol"`` with *runs* not a power of 2.

    See Also
    --------
    robustness_study : Runs the samples.
    """
    if sampling not in SAMPLINGS:
        close = difflib.get_close_matches(str(sampling), SAMPLINGS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown sampling {sampling!r}{hint} valid: {', '.join(SAMPLINGS)}")
    distributions = _check_names(loop, distributions)
    gen = make_rng(rng)
    d = len(distributions)
    if sampling == "lhs":
        u = qmc.LatinHypercube(d, rng=gen).random(runs)
    elif sampling == "sobol":
        if runs & (runs - 1):  # scipy would warn that the design loses its balance properties
            lo = 1 << (runs.bit_length() - 1)
            raise ConfigError(
                f"sampling 'sobol' needs a power of 2 runs (its balance properties hold only then), "
                f"got {runs}: use {lo} or {2 * lo} runs, or sampling 'lhs'"
            )
        u = qmc.Sobol(d, scramble=True, rng=gen).random(runs)
    else:
        u = gen.random((runs, d))
    p = np.tile(loop.p0, (runs, 1))
    for j, (name, dist) in enumerate(distributions.items()):
        i = loop.parameters.index(name)
        p[:, i] = dist.values(u[:, j], float(loop.p0[i]))
    return p
