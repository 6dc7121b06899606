"""Parameter distributions of a robustness study, written ``NAME=KIND(A,B)``.

=============  =====================  ==================================================
kind           arguments              value
=============  =====================  ==================================================
normal         mean, std              ``mean + std·Φ⁻¹(u)``
uniform        low, high              ``low + (high − low)·u``
scale          low, high              nominal × ``(low + (high − low)·u)``
loguniform     low, high (> 0)        ``exp(ln low + (ln high − ln low)·u)``
=============  =====================  ==================================================

Each maps uniform design points ``u`` (Latin hypercube, Sobol, random) through its quantile
function; :meth:`Distribution.bounds` gives the box of the worst-case search (normal:
mean ± 3 std).  Malformed specifications raise one-line
:class:`~dmeda_ctrl.errors.ConfigError` s with "did you mean".
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError

__all__ = ["DISTRIBUTIONS", "Distribution", "parse_distribution", "parse_distribution_list"]

#: Distribution kinds and their arguments.
DISTRIBUTIONS = {
    "normal": ("mean", "std"),
    "uniform": ("low", "high"),
    "scale": ("low", "high"),
    "loguniform": ("low", "high"),
}
_SPEC = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([A-Za-z_]+)\s*\(([^()]*)\)\s*$")


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution.

    Parameters
    ----------
    kind : str
        A key of :data:`DISTRIBUTIONS`.
    a, b : float
        Its two arguments (mean/std, or low/high; ``scale``: factors on the nominal value).
    """

    kind: str
    a: float
    b: float

    def __post_init__(self) -> None:
        if self.kind not in DISTRIBUTIONS:
            close = difflib.get_close_matches(self.kind, list(DISTRIBUTIONS), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown distribution {self.kind!r}{hint} valid: {', '.join(DISTRIBUTIONS)}")
        for name, v in zip(DISTRIBUTIONS[self.kind], (self.a, self.b)):
            if not math.isfinite(v):
                raise ConfigError(f"{self.kind}: {name} must be finite, got {v!r}")
        if self.kind == "normal" and not self.b > 0:
            raise ConfigError(f"normal: std must be > 0, got {self.b:g}")
        if self.kind != "normal" and not self.a < self.b:
            raise ConfigError(f"{self.kind}: low must be < high, got ({self.a:g}, {self.b:g})")
        if self.kind == "loguniform" and not self.a > 0:
            raise ConfigError(f"loguniform: low must be > 0, got {self.a:g}")

    def __str__(self) -> str:
        return f"{self.kind}({self.a:g}, {self.b:g})"

    def values(self, u: np.ndarray, nominal: float) -> np.ndarray:
        """Quantile transform of uniform samples *u* in (0, 1).

        Parameters
        ----------
        u : ndarray
            Uniform samples.
        nominal : float
            The parameter's nominal value (``scale``).

        Returns
        -------
        ndarray
            Samples of the distribution, one per entry of *u*.
        """
        # kept off 0 and 1, where the quantile functions are -inf / +inf
        u = np.clip(np.asarray(u, dtype=float), 1e-12, 1.0 - 1e-12)
        if self.kind == "normal":
            from scipy.special import ndtri

            return self.a + self.b * ndtri(u)
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        if self.kind == "scale":
            return nominal * (self.a + (self.b - self.a) * u)
        return np.exp(math.log(self.a) + (math.log(self.b) - math.log(self.a)) * u)

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The box of the worst-case search (normal: mean ± 3 std).

        Parameters
        ----------
        nominal : float
            The parameter's nominal value (``scale``).

        Returns
        -------
        tuple of float
            ``(low, high)``.
        """
        if self.kind == "normal":
            return self.a - 3 * self.b, self.a + 3 * self.b
        if self.kind == "scale":
            lo, hi = sorted((nominal * self.a, nominal * self.b))
            return lo, hi
        return self.a, self.b


def parse_distribution(text: str) -> tuple[str, Distribution]:
    """Parse ``NAME=KIND(A,B)`` (e.g. ``mass=normal(20,2)``).

    Parameters
    ----------
    text : str
        The specification.

    Returns
    -------
    tuple
        ``(name, Distribution)``.
    """
    match = _SPEC.match(str(text))
    if match is None:
        raise ConfigError(
            f"parameter distribution must look like NAME=KIND(A,B), e.g. mass=normal(20,2); got {text!r}"
        )
    name, kind, args = match.groups()
    parts = [a.strip() for a in args.split(",")]
    if kind in DISTRIBUTIONS and len(parts) != 2:
        raise ConfigError(
            f"{kind} takes 2 arguments ({', '.join(DISTRIBUTIONS[kind])}), got {args!r} in {text!r}"
        )
    try:
        a, b = (float(p) for p in parts[:2]) if len(parts) >= 2 else (math.nan, math.nan)
    except ValueError:
        raise ConfigError(f"distribution arguments must be numbers, got {args!r} in {text!r}") from None
    return name, Distribution(kind, a, b)


def parse_distribution_list(specs: Sequence[str]) -> dict[str, Distribution]:
    """Parse several specifications (each name once).

    Parameters
    ----------
    specs : sequence of str
        ``NAME=KIND(A,B)`` strings.

    Returns
    -------
    dict
        Name -> Distribution (in the given order).
    """
    out: dict[str, Distribution] = {}
    for text in specs:
        name, dist = parse_distribution(text)
        if name in out:
            raise ConfigError(f"parameter {name!r} is given twice")
        out[name] = dist
    if not out:
        raise ConfigError("give at least one parameter distribution, e.g. mass=normal(20,2)")
    return out
