"""dmeda_ctrl.optim.pso: the two coefficient schedules, the bounded move, bad options."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim import Termination, optimizer, problem
from dmeda_ctrl.optim.base import Run
from dmeda_ctrl.optim.pso import PSOOptions, init_swarm, progress_of, pso_step


def test_constriction_and_inertia_coefficients():
    """Clerc–Kennedy χ = 0.7298, c = 2.05 χ; Shi–Eberhart w linear from 0.9 to 0.4, c = 2,
    the progress clamped to [0, 1]; given c1/c2 replace the standard values."""
    assert PSOOptions().coefficients(0.3) == (0.7298, 0.7298 * 2.05, 0.7298 * 2.05)
    assert PSOOptions(c1=1.0, c2=0.5).coefficients(0.0) == (0.7298, 1.0, 0.5)
    inertia = PSOOptions(variant="inertia")
    for progress, w in ((0.0, 0.9), (0.5, 0.65), (1.0, 0.4), (2.0, 0.4), (-1.0, 0.9)):
        got = inertia.coefficients(progress)
        assert got[0] == pytest.approx(w, abs=1e-15) and got[1:] == (2.0, 2.0)


def test_a_particle_leaving_the_box_is_put_on_the_face_with_its_velocity_zeroed():
    prob = problem("sphere", 2)  # box [-100, 100]^2
    run = Run(prob, Termination(max_evaluations=100), np.random.default_rng(0))
    s = init_swarm(run, 6, 0.2)
    assert progress_of(run) == pytest.approx(6 / 100)
    s.X[0] = s.P[0] = prob.upper - 1.0
    s.fP[0] = -np.inf  # the global best: its own pulls vanish, only w·v moves it
    s.V[0] = 0.2 * (prob.upper - prob.lower)  # the clamp, 40 per axis
    before = s.fP.copy()
    pso_step(s, run, PSOOptions(), 0.0)
    np.testing.assert_array_equal(s.X[0], prob.upper)
    np.testing.assert_array_equal(s.V[0], 0.0)
    positions = s.X
    assert np.all(positions >= prob.lower) and np.all(positions <= prob.upper)
    assert np.all(np.abs(s.V) <= 40.0) and np.all(s.fP <= before)  # personal bests never worsen
    assert run.evaluations == 12


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"particles": 1}, "particles must be an integer >= 2, got 1"),
        ({"variant": "ring"}, "variant must be 'constriction' or 'inertia', got 'ring'"),
        ({"v_max": 0}, r"v_max must be in \(0.0, 1.0\], got 0"),
        ({"c1": -1}, "c1 must be >= 0, got -1"),
        ({"w_end": -0.1}, "w_end must be >= 0, got -0.1"),
    ],
)
def test_bad_options(options, message):
    with pytest.raises(ConfigError, match=message):
        optimizer("pso", **options)
