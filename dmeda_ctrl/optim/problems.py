"""Bounded continuous test problems (paper Table 1 / Fig. 7 and a few standard extras).

A :class:`Problem` is a frozen description of a box-bounded minimisation problem whose
objective is vectorised over a population: ``objective(X, rng) -> f`` with ``X`` of shape
``(N, D)`` and ``f`` of shape ``(N,)``.  Noisy problems draw their noise from the
:class:`numpy.random.Generator` passed in, so one seed fixes a whole run.

The four functions of the paper are implemented in their classical, *unshifted* forms
(:ref:`model-optimisation`):

* ``schwefel12``  f = Σ_i (Σ_{j≤i} x_j)², x ∈ [−100, 100]^D (every one of the D terms —
  opfunu 1.0.4 drops the last one);
* ``quartic``     f = Σ_i i·x_i⁴ + U[0, 1), x ∈ [−1.28, 1.28]^D (i counts from 1);
* ``bent_cigar``  f = x_1² + 10⁶ Σ_{i≥2} x_i², x ∈ [−100, 100]^D;
* ``discus``      f = 10⁶ x_1² + Σ_{i≥2} x_i², x ∈ [−100, 100]^D.

Extras: ``sphere``, ``rastrigin``, ``rosenbrock``, ``ackley`` (standard forms and bounds).
Every optimum is f = 0 (for ``quartic`` the noise-free part).
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.limits import check_limit

__all__ = [
    "Problem",
    "problem",
    "custom_problem",
    "PROBLEMS",
    "schwefel12",
    "quartic_noiseless",
    "bent_cigar",
    "discus",
    "sphere",
    "rastrigin",
    "rosenbrock",
    "ackley",
]

Objective = Callable[[np.ndarray, np.random.Generator], np.ndarray]


# --------------------------------------------------------------------------- functions
def schwefel12(X: np.ndarray) -> np.ndarray:
    """Schwefel 1.2 (double sum) Σ_i (Σ_{j≤i} x_j)².

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    return np.sum(np.cumsum(X, axis=1) ** 2, axis=1)


def quartic_noiseless(X: np.ndarray) -> np.ndarray:
    """Noise-free part of De Jong's quartic: Σ_i i·x_i⁴ (i = 1..D).

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    i = np.arange(1, X.shape[1] + 1, dtype=float)
    return np.sum(i * X**4, axis=1)


def bent_cigar(X: np.ndarray) -> np.ndarray:
    """Bent Cigar x_1² + 10⁶ Σ_{i≥2} x_i².

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    return X[:, 0] ** 2 + 1e6 * np.sum(X[:, 1:] ** 2, axis=1)


def discus(X: np.ndarray) -> np.ndarray:
    """Discus 10⁶ x_1² + Σ_{i≥2} x_i².

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    return 1e6 * X[:, 0] ** 2 + np.sum(X[:, 1:] ** 2, axis=1)


def sphere(X: np.ndarray) -> np.ndarray:
    """Sphere Σ x_i².

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    return np.sum(X**2, axis=1)


def rastrigin(X: np.ndarray) -> np.ndarray:
    """Rastrigin 10 D + Σ (x_i² − 10 cos 2πx_i).

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    return 10.0 * X.shape[1] + np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X), axis=1)


def rosenbrock(X: np.ndarray) -> np.ndarray:
    """Rosenbrock Σ_{i<D} 100 (x_{i+1} − x_i²)² + (1 − x_i)² (minimum at ones).

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


def ackley(X: np.ndarray) -> np.ndarray:
    """Ackley −20 exp(−0.2 √(mean x²)) − exp(mean cos 2πx) + 20 + e.

    Parameters
    ----------
    X : ndarray
        Points as rows, shape (N, D).

    Returns
    -------
    ndarray
        Values, shape (N,).
    """
    d = X.shape[1]
    a = -20.0 * np.exp(-0.2 * np.sqrt(np.sum(X**2, axis=1) / d))
    b = -np.exp(np.sum(np.cos(2.0 * np.pi * X), axis=1) / d)
    return a + b + 20.0 + np.e


def _deterministic(fn: Callable[[np.ndarray], np.ndarray]) -> Objective:
    def objective(X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return fn(X)

    objective.__name__ = fn.__name__
    return objective


def _quartic(X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return quartic_noiseless(X) + rng.random(X.shape[0])


# --------------------------------------------------------------------------- Problem
@dataclass(frozen=True, eq=False)
class Problem:
    """A box-bounded minimisation problem with a population-vectorised objective.

    Parameters
    ----------
    name : str
        Identifier (e.g. ``"schwefel12"``).
    dim : int
        Number of decision variables D >= 1.
    lower, upper : ndarray, shape (D,)
        Finite bounds with ``lower < upper``.
    objective : callable
        ``objective(X, rng) -> f``: X of shape (N, D), f of shape (N,).
    noisy : bool
        True if the objective adds random noise (drawn from ``rng``).
    noiseless : callable or None
        ``noiseless(X) -> f``: the deterministic part (for noisy problems), used to report
        the true quality of a returned point.  Defaults to the objective itself.
    optimum : float
        Known optimal (noise-free) value, ``nan`` if unknown.
    """

    name: str
    dim: int
    lower: np.ndarray
    upper: np.ndarray
    objective: Objective = field(repr=False)
    noisy: bool = False
    noiseless: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    optimum: float = float("nan")

    def __post_init__(self) -> None:
        _check_dim(self.dim, f"problem {self.name!r}")
        lower = np.broadcast_to(np.asarray(self.lower, dtype=float), (int(self.dim),)).copy()
        upper = np.broadcast_to(np.asarray(self.upper, dtype=float), (int(self.dim),)).copy()
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ConfigError(f"problem {self.name!r}: bounds must be finite")
        if np.any(lower >= upper):
            raise ConfigError(f"problem {self.name!r}: every lower bound must be < its upper bound")
        lower.setflags(write=False)
        upper.setflags(write=False)
        object.__setattr__(self, "dim", int(self.dim))
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        if not callable(self.objective):
            raise ConfigError(f"problem {self.name!r}: objective must be callable")

    @property
    def width(self) -> np.ndarray:
        """``upper − lower``."""
        return self.upper - self.lower

    def evaluate(self, X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Objective values of the rows of *X* (shape (N, D) -> (N,)), as float array.

        Parameters
        ----------
        X : ndarray
            Points as rows.
        rng : numpy.random.Generator
            Generator of the run (used by noisy objectives).

        Returns
        -------
        ndarray
            One value per row (noise included for a noisy problem).
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        f = np.asarray(self.objective(X, rng), dtype=float).reshape(-1)
        if f.shape[0] != X.shape[0]:
            raise ConfigError(
                f"problem {self.name!r}: objective returned {f.shape[0]} values for {X.shape[0]} points"
            )
        return f

    def true_value(self, x: np.ndarray) -> float:
        """Noise-free objective value of one point *x* (shape (D,)).

        Parameters
        ----------
        x : ndarray
            The point.

        Returns
        -------
        float
            The value without the problem's noise.
        """
        X = np.asarray(x, dtype=float).reshape(1, -1)
        if self.noiseless is not None:
            return float(np.asarray(self.noiseless(X)).reshape(-1)[0])
        if self.noisy:
            raise ConfigError(f"problem {self.name!r} is noisy and has no noise-free part")
        return float(self.evaluate(X, np.random.default_rng(0))[0])

    def clip(self, X: np.ndarray) -> np.ndarray:
        """Project the rows of *X* onto the box.

        Parameters
        ----------
        X : ndarray
            Points as rows.

        Returns
        -------
        ndarray
            The same shape as *X*, every row inside the box.
        """
        return np.clip(X, self.lower, self.upper)


def _check_dim(dim: Any, where: str) -> None:
    """Refuse a dimension that is not an integer >= 1 or exceeds the ``population`` limit."""
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise ConfigError(f"{where}: dim must be an integer >= 1, got {dim!r}")
    check_limit("population", int(dim), f"{where} in {int(dim)} dimensions")


@dataclass(frozen=True)
class _Spec:
    fn: Callable[[np.ndarray], np.ndarray]
    lower: float
    upper: float
    noisy: bool = False


#: Registered test problems: name -> (noise-free function, bounds, noisy flag).
PROBLEMS: dict[str, _Spec] = {
    "schwefel12": _Spec(schwefel12, -100.0, 100.0),
    "quartic": _Spec(quartic_noiseless, -1.28, 1.28, noisy=True),
    "bent_cigar": _Spec(bent_cigar, -100.0, 100.0),
    "discus": _Spec(discus, -100.0, 100.0),
    "sphere": _Spec(sphere, -100.0, 100.0),
    "rastrigin": _Spec(rastrigin, -5.12, 5.12),
    "rosenbrock": _Spec(rosenbrock, -30.0, 30.0),
    "ackley": _Spec(ackley, -32.768, 32.768),
}


def problem(name: str, dim: int) -> Problem:
    """Build registered test problem *name* in *dim* dimensions.

    Parameters
    ----------
    name : str
        One of :data:`PROBLEMS` (``schwefel12``, ``quartic``, ``bent_cigar``, ``discus``,
        ``sphere``, ``rastrigin``, ``rosenbrock``, ``ackley``).
    dim : int
        Dimension D >= 1 (``rosenbrock`` needs D >= 2).

    Returns
    -------
    Problem
        The objective with its box, optimum (when known) and noise.

    Raises
    ------
    ConfigError
        Unknown name (with a "did you mean" suggestion) or bad dimension.
    LimitError
        *dim* over the ``population`` limit.
    """
    key = str(name).strip().lower().replace("-", "_")
    if key not in PROBLEMS:
        close = difflib.get_close_matches(key, list(PROBLEMS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown function {name!r}{hint} valid names: {', '.join(PROBLEMS)}")
    _check_dim(dim, f"problem {key!r}")
    if key == "rosenbrock" and dim < 2:
        raise ConfigError("rosenbrock needs dim >= 2")
    spec = PROBLEMS[key]
    objective = _quartic if key == "quartic" else _deterministic(spec.fn)
    return Problem(
        name=key,
        dim=int(dim),
        lower=np.full(dim, spec.lower),
        upper=np.full(dim, spec.upper),
        objective=objective,
        noisy=spec.noisy,
        noiseless=spec.fn,
        optimum=0.0,
    )


def custom_problem(
    fn: Callable[..., float],
    lower: Any,
    upper: Any,
    name: str = "custom",
    vectorized: bool = False,
    noisy: bool = False,
) -> Problem:
    """Wrap a user objective (e.g. a controller-tuning cost) as a :class:`Problem`.

    Parameters
    ----------
    fn : callable
        ``fn(x) -> float`` on one vector of shape (D,) (``vectorized=False``, the default),
        or ``fn(X) -> f`` on a population (``vectorized=True``).  The objective takes no
        random generator; a noisy user objective manages its own randomness.
    lower, upper : array_like
        Box bounds (same length D).
    name : str
        Label used in results.
    vectorized : bool
        Whether *fn* already works on a population.
    noisy : bool
        Flag only (informational).

    Returns
    -------
    Problem
        What :meth:`Optimizer.minimize` takes.
    """
    lower = np.atleast_1d(np.asarray(lower, dtype=float))
    upper = np.atleast_1d(np.asarray(upper, dtype=float))
    if lower.shape != upper.shape or lower.ndim != 1:
        raise ConfigError(f"lower and upper must be 1-D of equal length, got {lower.shape} and {upper.shape}")
    if not callable(fn):
        raise ConfigError("objective must be callable")
    if vectorized:

        def objective(X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            return np.asarray(fn(X), dtype=float).reshape(-1)
    else:

        def objective(X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            return np.array([float(fn(x)) for x in X], dtype=float)

    noiseless = None if noisy else (lambda X: objective(X, None))  # type: ignore[arg-type]
    return Problem(
        name=name,
        dim=lower.size,
        lower=lower,
        upper=upper,
        objective=objective,
        noisy=noisy,
        noiseless=noiseless,
    )
