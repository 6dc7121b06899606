"""dmeda_ctrl.rng: one seed -> one generator; bad seeds are refused."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.rng import make_rng


def test_make_rng_one_seed_one_stream():
    a, b = make_rng(7), make_rng(np.int64(7))
    assert np.array_equal(a.random(5), b.random(5))
    gen = np.random.default_rng(1)
    assert make_rng(gen) is gen
    assert isinstance(make_rng(None), np.random.Generator)


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_make_rng_refuses_bad_seeds(seed):
    with pytest.raises(ConfigError, match="seed must be a non-negative integer"):
        make_rng(seed)
