"""dmeda_ctrl.optim.acor: ACO_R's rank kernel against its closed form; bad options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim import optimizer, problem
from dmeda_ctrl.optim.acor import kernel_weights


@pytest.mark.parametrize(("k", "q"), [(10, 0.1), (50, 0.5), (5, 2.0)])
def test_kernel_weights_are_the_normalised_gaussian_of_the_rank(k, q):
    w = kernel_weights(k, q)
    assert w.shape == (k,) and w.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.diff(w) < 0)  # the better the rank, the larger the weight
    for rank in range(1, k):  # ω_l / ω_0 = exp(−l² / (2 (q k)²))
        assert w[rank] / w[0] == pytest.approx(math.exp(-(rank**2) / (2 * (q * k) ** 2)), rel=1e-12)


def test_a_tiny_locality_puts_all_weight_on_the_best():
    np.testing.assert_array_equal(kernel_weights(4, 1e-10), [1.0, 0.0, 0.0, 0.0])


def test_acor_converges_on_the_sphere():
    res = optimizer("acor", archive=10, ants=10).minimize(problem("sphere", 3), 2000, seed=0)
    assert res.f_best < 1e-6 and res.evaluations == 2000


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"archive": 1}, "archive must be an integer >= 2, got 1"),
        ({"ants": 0}, "ants must be an integer >= 1, got 0"),
        ({"q": 0}, "q must be > 0, got 0"),
        ({"xi": -1.0}, "xi must be > 0, got -1.0"),
    ],
)
def test_bad_options(options, message):
    with pytest.raises(ConfigError, match=message):
        optimizer("acor", **options)
