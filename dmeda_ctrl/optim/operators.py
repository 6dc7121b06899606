"""Real-coded variation operators shared by the GA and the PSO–GA hybrid.

* :func:`tournament` — k-tournament selection on objective values (minimisation);
* :func:`sbx` — simulated binary crossover (Deb & Agrawal 1995), bounded form;
* :func:`polynomial_mutation` — Deb's bounded polynomial mutation.

All take the caller's :class:`numpy.random.Generator` and return new arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tournament", "sbx", "polynomial_mutation"]


def tournament(f: np.ndarray, n: int, rng: np.random.Generator, size: int = 2) -> np.ndarray:
    """Indices of *n* winners of *size*-tournaments drawn with replacement from ``f``.

    Parameters
    ----------
    f : ndarray
        Objective values (lower wins).
    n : int
        Number of winners.
    rng : numpy.random.Generator
        Random generator.
    size : int
        Tournament size.

    Returns
    -------
    ndarray of int
        *n* indices into ``f``; the smallest value of each tournament wins.
    """
    cand = rng.integers(0, f.size, size=(n, size))
    return cand[np.arange(n), np.argmin(f[cand], axis=1)]


def sbx(
    P1: np.ndarray,
    P2: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
    eta: float = 15.0,
    prob: float = 0.9,
    prob_var: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Bounded simulated binary crossover of parent rows *P1*, *P2*.

    Each pair crosses with probability *prob*; each variable with *prob_var*.

    Parameters
    ----------
    P1, P2 : ndarray
        Parents as rows (same shape).
    lower, upper : ndarray
        Box bounds.
    rng : numpy.random.Generator
        Random generator.
    eta : float
        Distribution index (large: children near the parents).
    prob : float
        Crossover probability of a pair.
    prob_var : float
        Crossover probability of a variable.

    Returns
    -------
    (ndarray, ndarray)
        Two children arrays inside the bounds.
    """
    n, d = P1.shape
    C1, C2 = P1.copy(), P2.copy()
    y1 = np.minimum(P1, P2)
    y2 = np.maximum(P1, P2)
    diff = y2 - y1
    do = (rng.random((n, 1)) < prob) & (rng.random((n, d)) < prob_var) & (diff > 1e-14)
    u = rng.random((n, d))
    safe = np.where(diff > 1e-14, diff, 1.0)

    def beta_q(beta: np.ndarray) -> np.ndarray:
        alpha = 2.0 - beta ** (-(eta + 1.0))
        return np.where(
            u <= 1.0 / alpha,
            (u * alpha) ** (1.0 / (eta + 1.0)),
            (1.0 / np.maximum(2.0 - u * alpha, 1e-300)) ** (1.0 / (eta + 1.0)),
        )

    b1 = 1.0 + 2.0 * (y1 - lower) / safe
    b2 = 1.0 + 2.0 * (upper - y2) / safe
    c1 = 0.5 * ((y1 + y2) - beta_q(b1) * diff)
    c2 = 0.5 * ((y1 + y2) + beta_q(b2) * diff)
    c1 = np.clip(c1, lower, upper)
    c2 = np.clip(c2, lower, upper)
    swap = rng.random((n, d)) < 0.5
    c1, c2 = np.where(swap, c2, c1), np.where(swap, c1, c2)
    C1[do] = c1[do]
    C2[do] = c2[do]
    return C1, C2


def polynomial_mutation(
    X: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
    eta: float = 20.0,
    prob: float | None = None,
) -> np.ndarray:
    """Deb's bounded polynomial mutation; each variable mutates with *prob* (default 1/D).

    Parameters
    ----------
    X : ndarray
        Points as rows.
    lower, upper : ndarray
        Box bounds.
    rng : numpy.random.Generator
        Random generator.
    eta : float
        Distribution index.
    prob : float, optional
        Mutation probability of a variable (default 1/D).

    Returns
    -------
    ndarray
        Mutated points inside the bounds.
    """
    n, d = X.shape
    prob = 1.0 / d if prob is None else prob
    width = upper - lower
    do = rng.random((n, d)) < prob
    u = rng.random((n, d))
    d1 = (X - lower) / width
    d2 = (upper - X) / width
    mp = 1.0 / (eta + 1.0)
    left = 2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1) ** (eta + 1.0)
    right = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2) ** (eta + 1.0)
    dq = np.where(u < 0.5, left**mp - 1.0, 1.0 - right**mp)
    Y = X.copy()
    Y[do] = (X + dq * width)[do]
    return np.clip(Y, lower, upper)
