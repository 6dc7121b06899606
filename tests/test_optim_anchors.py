"""dmeda_ctrl.optim.anchors: the SciPy DE and CMA-ES anchors — their options and limits."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim import optimizer, problem
from dmeda_ctrl.optim.anchors import CMAESOptions, ScipyDEOptions


def test_scipy_de_mutation_from_a_list_is_a_tuple_and_the_budget_is_exact():
    assert ScipyDEOptions(mutation=[0.4, 0.9]).mutation == (0.4, 0.9)  # hashable, from TOML
    res = optimizer("scipy-de", population=10).minimize(problem("sphere", 2), 333, seed=0)
    assert res.evaluations == 333 and np.all(np.abs(res.x_best) <= 100.0)


def test_cma_es_refuses_one_dimensional_problems():
    pytest.importorskip("cma")
    with pytest.raises(ConfigError, match=r"cma-es needs dim >= 2 \(pycma does not support 1-D problems\)"):
        optimizer("cma-es").minimize(problem("sphere", 1), 100, seed=0)


def test_cma_es_passes_its_extra_options_to_pycma():
    """tolfun = 1e3 makes pycma stop each start early: the three starts spend less of the budget
    and get less far than with pycma's defaults (measured: 924 vs 3913 evaluations)."""
    pytest.importorskip("cma")
    res = optimizer("cma-es", cma_options={"tolfun": 1e3}, restarts=2).minimize(
        problem("sphere", 3), 5000, seed=0
    )
    quiet = optimizer("cma-es", restarts=2).minimize(problem("sphere", 3), 5000, seed=0)
    assert res.evaluations < 0.5 * quiet.evaluations and res.f_best > 1e6 * quiet.f_best


@pytest.mark.parametrize(
    ("cls", "options", "message"),
    [
        (ScipyDEOptions, {"tol": -1}, "tol must be >= 0, got -1"),
        (ScipyDEOptions, {"population": 4}, "population must be an integer >= 5, got 4"),
        (ScipyDEOptions, {"recombination": 2.0}, r"recombination must be in \[0.0, 1.0\], got 2.0"),
        (CMAESOptions, {"cma_options": 3}, "cma_options must be a mapping of pycma option names"),
        (CMAESOptions, {"sigma0": 0}, "sigma0 must be > 0, got 0"),
        (CMAESOptions, {"restarts": -1}, "restarts must be an integer >= 0, got -1"),
    ],
)
def test_bad_options(cls, options, message):
    with pytest.raises(ConfigError, match=message):
        cls(**options)
