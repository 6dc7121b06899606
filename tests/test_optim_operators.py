"""dmeda_ctrl.optim.operators: tournament selection, bounded SBX and polynomial mutation."""

from __future__ import annotations

import numpy as np

from dmeda_ctrl.optim.operators import polynomial_mutation, sbx, tournament


def test_tournament_winner_is_the_best_of_the_drawn_candidates():
    """Replaying the generator's draws by hand gives the same winners."""
    f = np.array([5.0, 1.0, 3.0, 0.5, 4.0, 2.0])
    winners = tournament(f, 200, np.random.default_rng(4), size=3)
    cand = np.random.default_rng(4).integers(0, f.size, size=(200, 3))
    np.testing.assert_array_equal(winners, [c[np.argmin(f[c])] for c in cand])
    assert (
        tournament(f, 50, np.random.default_rng(0), size=f.size * 20).tolist().count(3) > 45
    )  # big tournaments: the best
    assert set(tournament(f, 100, np.random.default_rng(0), size=1)) > {3}  # size 1: random choice


def test_sbx_children_keep_the_parents_mean_and_the_bounds():
    """Away from the bounds the two children are symmetric about the parents' mean (before the
    random swap, which keeps the sum): c1 + c2 = p1 + p2 to rounding."""
    rng = np.random.default_rng(1)
    P1, P2 = rng.random((40, 5)), rng.random((40, 5))
    lower, upper = np.full(5, -1e3), np.full(5, 1e3)
    C1, C2 = sbx(P1, P2, lower, upper, np.random.default_rng(2), eta=15.0, prob=1.0, prob_var=1.0)
    np.testing.assert_allclose(C1 + C2, P1 + P2, rtol=0, atol=1e-12)
    assert not np.allclose(C1, P1)
    # tight bounds: children stay inside
    lo, hi = np.zeros(5), np.ones(5)
    d1, d2 = sbx(P1, P2, lo, hi, np.random.default_rng(3), eta=0.5, prob=1.0, prob_var=1.0)
    assert np.all(d1 >= lo) and np.all(d1 <= hi) and np.all(d2 >= lo) and np.all(d2 <= hi)
    # no crossover: copies of the parents (new arrays)
    E1, E2 = sbx(P1, P2, lo, hi, np.random.default_rng(3), prob=0.0)
    np.testing.assert_array_equal(E1, P1)
    np.testing.assert_array_equal(E2, P2)
    assert E1 is not P1


def test_polynomial_mutation_stays_in_the_box_and_honours_its_probability():
    rng = np.random.default_rng(5)
    X = rng.random((100, 4))
    lo, hi = np.zeros(4), np.ones(4)
    y = polynomial_mutation(X, lo, hi, np.random.default_rng(6), eta=1.0, prob=1.0)
    assert np.all(y >= lo) and np.all(y <= hi) and np.mean(y != X) > 0.99
    np.testing.assert_array_equal(polynomial_mutation(X, lo, hi, np.random.default_rng(6), prob=0.0), X)
    changed = np.mean(polynomial_mutation(X, lo, hi, np.random.default_rng(7)) != X)  # default 1/D
    assert 0.15 < changed < 0.35
