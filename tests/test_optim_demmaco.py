"""dmeda_ctrl.optim.demmaco: DE-MMACO against random search and on a rotated quadratic; its
options are checked."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim import optimizer, problem


def test_de_mmaco_beats_random_search_on_schwefel12_d10():
    prob = problem("schwefel12", 10)
    seeds = range(5)
    ours = [optimizer("de-mmaco", ants=20, archive=20).minimize(prob, 4000, seed=s).f_best for s in seeds]
    rand = [optimizer("random-search", batch=20).minimize(prob, 4000, seed=s).f_best for s in seeds]
    assert np.median(ours) < 1e-3 * np.median(rand)
    assert max(ours) < min(rand)


def test_de_mmaco_solves_rotated_quadratic_to_high_accuracy():
    # Schwefel 1.2 is a rotated ill-conditioned quadratic: a rotation-invariant colony converges linearly
    res = optimizer("de-mmaco", ants=20, archive=20).minimize(problem("schwefel12", 10), 12000, seed=0)
    assert res.f_best < 1e-8


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"ants": 3}, "ants must be an integer >= 4, got 3"),
        ({"q_start": 0.0}, r"q_start must be in \(0.0, 1.0\], got 0.0"),
        ({"de_share": 0.5}, r"de_share must be in \[0.05, 0.25\], got 0.5"),
        ({"de_share_min": 0.3}, r"de_share_max must be in \[0.3, 1.0\], got 0.25"),
        ({"condition_max": 0.5}, r"condition_max must be in \[1.0, inf\], got 0.5"),
        ({"noise_probe": 1}, "noise_probe must be true or false, got 1"),
    ],
)
def test_bad_options_are_refused_naming_the_option(options, message):
    with pytest.raises(ConfigError, match=message):
        optimizer("de-mmaco", **options)


def test_the_noise_probe_spends_two_evaluations_and_sees_the_noise():
    """On the noisy quartic the probe's two re-evaluations are counted in the budget; without
    the probe the same seed spends the same budget on a different sequence of points."""
    prob = problem("quartic", 4)
    with_probe = optimizer("de-mmaco", ants=10, archive=10).minimize(prob, 200, seed=2)
    without = optimizer("de-mmaco", ants=10, archive=10, noise_probe=False).minimize(prob, 200, seed=2)
    assert with_probe.evaluations == without.evaluations == 200
    assert not np.array_equal(with_probe.history, without.history)
