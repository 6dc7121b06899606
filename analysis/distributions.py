"""Parameter distributions of a robustness study, written ``NAME=KIND(A,B)``.

=============  ========================  ==================================================
kind           arguments                 value
=============  ========================  ==================================================
normal         mean, std                 ``mean + std·Φ⁻¹(u)``
truncnormal    mean, std[, low, high]    the normal truncated to [low, high] (default: the
                                         parameter's physical bounds)
uniform        low, high                 ``low + (high − low)·u``
scale          low, high                 nominal × ``(low + (high − low)·u)``
loguniform     low, high (> 0)           ``exp(ln low + (ln high − ln low)·u)``
=============  ========================  ==================================================

Each maps uniform design points ``u`` (Latin hypercube, Sobol, random) through its quantile
function; :meth:`Distribution.bounds` gives the box of the worst-case search (normal:
mean ± 3 std, within the truncation).  Malformed specifications raise one-line
:class:`~dmeda_ctrl.errors.ConfigError` s with "did you mean".

A parameter may have physical bounds (the ``minimum``/``maximum`` of its
:class:`~dmeda_ctrl.layouts.Signal`, the ones configurations are checked against: a mass
is positive, a friction level non-negative).  :meth:`Distribution.bounded` refuses a
distribution whose support leaves them.  A normal's support is its reach, mean ±
:data:`NORMAL_REACH` std (the quantiles the designs use, ``u`` in [1e-12, 1 − 1e-12]):
``mass=normal(20,2)`` reaches [5.9, 34.1] kg and is taken, ``mass=normal(20,100)`` is
refused.  A ``truncnormal`` is truncated to the bounds; nothing is clipped or truncated
unless asked.  A truncation that keeps less than :data:`MIN_KEPT_PROBABILITY` of the
normal's probability is refused (its samples would all sit at a bound).
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from dmeda_ctrl.errors import ConfigError

__all__ = [
    "DISTRIBUTIONS",
    "MIN_KEPT_PROBABILITY",
    "NORMAL_REACH",
    "U_MARGIN",
    "Distribution",
    "parse_distribution",
    "parse_distribution_list",
]

#: Distribution kinds and their arguments (``truncnormal`` also takes ``low, high``).
DISTRIBUTIONS = {
    "normal": ("mean", "std"),
    "truncnormal": ("mean", "std"),
    "uniform": ("low", "high"),
    "scale": ("low", "high"),
    "loguniform": ("low", "high"),
}
#: Design points are kept in [U_MARGIN, 1 - U_MARGIN] before the quantile transform.
U_MARGIN = 1e-12

#: A normal's samples lie within mean ± NORMAL_REACH std (Φ⁻¹(1 − U_MARGIN) ≈ 7.03).
NORMAL_REACH = 7.0344869100478356

#: Smallest share of the normal's probability a ``truncnormal`` may keep.
MIN_KEPT_PROBABILITY = 0.01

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
    low, high : float
        The truncation of a ``truncnormal`` (infinite: none; :meth:`bounded` narrows it to
        the parameter's bounds).
    """

    kind: str
    a: float
    b: float
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in DISTRIBUTIONS:
            close = difflib.get_close_matches(self.kind, list(DISTRIBUTIONS), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown distribution {self.kind!r}{hint} valid: {', '.join(DISTRIBUTIONS)}")
        for name, v in zip(DISTRIBUTIONS[self.kind], (self.a, self.b)):
            if not math.isfinite(v):
                raise ConfigError(f"{self.kind}: {name} must be finite, got {v!r}")
        normal = self.kind in ("normal", "truncnormal")
        if normal and not self.b > 0:
            raise ConfigError(f"{self.kind}: std must be > 0, got {self.b:g}")
        if not normal and not self.a < self.b:
            raise ConfigError(f"{self.kind}: low must be < high, got ({self.a:g}, {self.b:g})")
        if self.kind == "loguniform" and not self.a > 0:
            raise ConfigError(f"loguniform: low must be > 0, got {self.a:g}")
        if (self.low, self.high) != (-math.inf, math.inf):
            if self.kind != "truncnormal":
                raise ConfigError(f"{self.kind} takes no truncation; use truncnormal(mean,std,low,high)")
            if math.isnan(self.low) or math.isnan(self.high) or not self.low < self.high:
                raise ConfigError(f"truncnormal: low must be < high, got ({self.low:g}, {self.high:g})")

    def __str__(self) -> str:
        if self.kind == "truncnormal" and (self.low, self.high) != (-math.inf, math.inf):
            return f"truncnormal({self.a:g}, {self.b:g}, {self.low:g}, {self.high:g})"
        return f"{self.kind}({self.a:g}, {self.b:g})"

    def support(self, nominal: float) -> tuple[float, float]:
        """The smallest and largest value the distribution can give.

        Parameters
        ----------
        nominal : float
            The parameter's nominal value (``scale``).

        Returns
        -------
        tuple of float
            A normal's: mean ± :data:`NORMAL_REACH` std, the reach of its quantiles.
        """
        if self.kind == "normal":
            return self.a - NORMAL_REACH * self.b, self.a + NORMAL_REACH * self.b
        if self.kind == "truncnormal":
            return self.low, self.high
        if self.kind == "scale":
            lo, hi = sorted((nominal * self.a, nominal * self.b))
            return lo, hi
        return self.a, self.b

    def kept_probability(self) -> float:
        """The share of the normal's probability a ``truncnormal`` keeps (1 for the others).

        Returns
        -------
        float
            In (0, 1]: the normal's mass between the truncation bounds; 1.0 for the other kinds.
        """
        if self.kind != "truncnormal":
            return 1.0
        from scipy.special import ndtr

        lo, hi = (self.low - self.a) / self.b, (self.high - self.a) / self.b
        if lo > 0:  # the upper tail: 1 - Φ(x) = Φ(-x) keeps its precision
            return float(ndtr(-lo) - ndtr(-hi))
        return float(ndtr(hi) - ndtr(lo))

    def bounded(
        self, name: str, minimum: float | None, maximum: float | None, nominal: float, unit: str = ""
    ) -> Distribution:
        """This distribution for a parameter that must lie in ``[minimum, maximum]``.

        Parameters
        ----------
        name : str
            The parameter (for messages).
        minimum, maximum : float or None
            Its physical bounds (None: unbounded on that side).
        nominal : float
            Its nominal value (``scale``).
        unit : str
            Its unit (for messages).

        Returns
        -------
        Distribution
            Itself, or a ``truncnormal`` truncated to the bounds.

        Raises
        ------
        ConfigError
            The support leaves the bounds (a normal reaching past them), or a
            truncation keeps less than :data:`MIN_KEPT_PROBABILITY` of the probability.
        """
        lo = -math.inf if minimum is None else float(minimum)
        hi = math.inf if maximum is None else float(maximum)
        where = f"[{lo:g}, {hi:g}]{' ' + unit if unit else ''}".replace("[-inf", "(-inf").replace(
            "inf]", "inf)"
        )
        dist = self
        if self.kind == "truncnormal":
            if not (lo <= self.low and self.high <= hi) and (self.low, self.high) != (-math.inf, math.inf):
                raise ConfigError(
                    f"{name}={self}: the truncation leaves the physical range of {name}, {where}"
                )
            dist = replace(self, low=max(self.low, lo), high=min(self.high, hi))
            kept = dist.kept_probability()
            if not kept >= MIN_KEPT_PROBABILITY:
                raise ConfigError(
                    f"{name}={self}: truncated to {where} it keeps {kept:.2g} of the normal's probability "
                    f"(less than {MIN_KEPT_PROBABILITY:g}); its samples would all sit at a bound"
                )
            return dist
        s_lo, s_hi = self.support(nominal)
        if s_lo >= lo and s_hi <= hi:
            return dist
        if self.kind == "normal":
            raise ConfigError(
                f"{name}={self} reaches [{s_lo:.3g}, {s_hi:.3g}] (mean ± {NORMAL_REACH:.3g} std), outside "
                f"the physical range of {name}, {where}; use truncnormal({self.a:g},{self.b:g}) to "
                "truncate it there, a smaller std, or uniform(low,high)"
            )
        raise ConfigError(
            f"{name}={self} gives values in [{s_lo:g}, {s_hi:g}], outside the physical range of {name}, "
            f"{where}"
        )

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
        u = np.clip(np.asarray(u, dtype=float), U_MARGIN, 1.0 - U_MARGIN)
        if self.kind == "normal":
            from scipy.special import ndtri

            return self.a + self.b * ndtri(u)
        if self.kind == "truncnormal":
            from scipy.stats import truncnorm

            lo, hi = (self.low - self.a) / self.b, (self.high - self.a) / self.b
            x = truncnorm.ppf(u, lo, hi, loc=self.a, scale=self.b)
            return np.clip(x, self.low, self.high)
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        if self.kind == "scale":
            return nominal * (self.a + (self.b - self.a) * u)
        return np.exp(math.log(self.a) + (math.log(self.b) - math.log(self.a)) * u)

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The box of the worst-case search (normal: mean ± 3 std, within a truncation).

        Parameters
        ----------
        nominal : float
            The parameter's nominal value (``scale``).

        Returns
        -------
        tuple of float
            ``(low, high)``.
        """
        if self.kind in ("normal", "truncnormal"):
            return max(self.a - 3 * self.b, self.low), min(self.a + 3 * self.b, self.high)
        return self.support(nominal)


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
    if kind == "truncnormal" and len(parts) not in (2, 4):
        raise ConfigError(
            f"truncnormal takes 2 or 4 arguments (mean, std[, low, high]), got {args!r} in {text!r}"
        )
    if kind in DISTRIBUTIONS and kind != "truncnormal" and len(parts) != 2:
        raise ConfigError(
            f"{kind} takes 2 arguments ({', '.join(DISTRIBUTIONS[kind])}), got {args!r} in {text!r}"
        )
    try:
        values = [float(p) for p in parts] if len(parts) >= 2 else [math.nan, math.nan]
    except ValueError:
        raise ConfigError(f"distribution arguments must be numbers, got {args!r} in {text!r}") from None
    return name, Distribution(kind, *values[:4])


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
