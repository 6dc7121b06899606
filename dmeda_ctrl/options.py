"""Helpers for frozen option dataclasses: unknown-key rejection and value checks.

Every option set of the toolbox is a frozen :func:`dataclasses.dataclass`.  Build one
from a mapping (a TOML table, CLI ``key=value`` pairs, keyword arguments) with
:func:`from_mapping`; unknown names raise :class:`~dmeda_ctrl.errors.ConfigError` that
lists the valid names and a "did you mean" suggestion.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

from .errors import ConfigError

__all__ = [
    "from_mapping",
    "replace",
    "field_names",
    "check_unknown",
    "require_finite",
    "require_positive",
    "require_nonnegative",
    "require_in_range",
    "as_float_tuple",
]

T = TypeVar("T")


def field_names(cls: type) -> list[str]:
    """Names of the init fields of dataclass *cls*."""
    return [f.name for f in dataclasses.fields(cls) if f.init]


def check_unknown(given: Iterable[str], valid: Iterable[str], where: str) -> None:
    """Raise :class:`ConfigError` if any name in *given* is not in *valid*.

    Parameters
    ----------
    given : iterable of str
        Names supplied by the user.
    valid : iterable of str
        Accepted names.
    where : str
        Human-readable place (e.g. ``"[robot]"``) used in the message.
    """
    valid = list(valid)
    for name in given:
        if name not in valid:
            close = difflib.get_close_matches(name, valid, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(
                f"unknown option {name!r} in {where}{hint} valid names: {', '.join(valid)}"
            )


def from_mapping(cls: type[T], mapping: Mapping[str, Any] | None = None, where: str | None = None,
                 **overrides: Any) -> T:
    """Build dataclass *cls* from *mapping* plus keyword *overrides*.

    Unknown keys raise :class:`ConfigError` naming the valid fields.
    """
    data = dict(mapping or {})
    data.update(overrides)
    check_unknown(data, field_names(cls), where or cls.__name__)
    try:
        return cls(**data)
    except TypeError as exc:  # wrong value types surface as a config problem
        raise ConfigError(f"{where or cls.__name__}: {exc}") from None


def replace(obj: T, **changes: Any) -> T:
    """Like :func:`dataclasses.replace` but with the unknown-name check."""
    check_unknown(changes, field_names(type(obj)), type(obj).__name__)
    return dataclasses.replace(obj, **changes)


def _as_float(name: str, value: Any, error: type[Exception] = ConfigError) -> float:
    if isinstance(value, bool):
        raise error(f"{name} must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise error(f"{name} must be finite, got {value!r}")
    return out


def require_finite(name: str, value: Any, error: type[Exception] = ConfigError) -> float:
    """Return *value* as a finite float or raise *error* (default :class:`ConfigError`)."""
    return _as_float(name, value, error)


def require_positive(name: str, value: Any) -> float:
    """Return *value* as a finite float > 0 or raise :class:`ConfigError`."""
    out = _as_float(name, value)
    if out <= 0.0:
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return out


def require_nonnegative(name: str, value: Any) -> float:
    """Return *value* as a finite float >= 0 or raise :class:`ConfigError`."""
    out = _as_float(name, value)
    if out < 0.0:
        raise ConfigError(f"{name} must be >= 0, got {value!r}")
    return out


def require_in_range(name: str, value: Any, low: float, high: float,
                     low_open: bool = False, high_open: bool = False) -> float:
    """Return *value* as a float inside [low, high] (ends optionally open)."""
    out = _as_float(name, value)
    too_low = out <= low if low_open else out < low
    too_high = out >= high if high_open else out > high
    if too_low or too_high:
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise ConfigError(f"{name} must be in {lb}{low}, {high}{hb}, got {value!r}")
    return out


def as_float_tuple(name: str, value: Any, length: int, nonnegative: bool = False) -> tuple[float, ...]:
    """Return *value* as a tuple of *length* finite floats."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = (value,) * length
    try:
        items = list(value)
    except TypeError:
        raise ConfigError(f"{name} must be a list of {length} numbers, got {value!r}") from None
    if len(items) != length:
        raise ConfigError(f"{name} must have {length} entries, got {len(items)}")
    check = require_nonnegative if nonnegative else require_finite
    return tuple(check(f"{name}[{i}]", v) for i, v in enumerate(items))
