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
from typing import Any, TypeVar, cast

import numpy as np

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
    "require_int",
    "require_bool",
    "require_choice",
    "as_float_tuple",
]

T = TypeVar("T")


def field_names(cls: type) -> list[str]:
    """Names of the init fields of dataclass *cls*.

    Parameters
    ----------
    cls : type
        A dataclass.

    Returns
    -------
    list of str
        In declaration order.
    """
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
            raise ConfigError(f"unknown option {name!r} in {where}{hint} valid names: {', '.join(valid)}")


def from_mapping(
    cls: type[T], mapping: Mapping[str, Any] | None = None, where: str | None = None, **overrides: Any
) -> T:
    """Build dataclass *cls* from *mapping* plus keyword *overrides*.

    Unknown keys raise :class:`ConfigError` naming the valid fields (with a "did you mean").

    Parameters
    ----------
    cls : type
        The option dataclass.
    mapping : mapping, optional
        Values by field name (a TOML table, CLI ``key=value`` pairs...).
    where : str, optional
        Where the values come from, for messages (default: the class name).
    **overrides
        More values; they win over *mapping*.

    Returns
    -------
    object
        An instance of *cls*.
    """
    data = dict(mapping or {})
    data.update(overrides)
    check_unknown(data, field_names(cls), where or cls.__name__)
    try:
        return cls(**data)
    except TypeError as exc:  # wrong value types surface as a config problem
        raise ConfigError(f"{where or cls.__name__}: {exc}") from None


def replace(obj: T, **changes: Any) -> T:
    """Like :func:`dataclasses.replace` but with the unknown-name check.

    Parameters
    ----------
    obj : dataclass instance
        The options to change.
    **changes
        New field values.

    Returns
    -------
    object
        A new instance of the same class.
    """
    check_unknown(changes, field_names(type(obj)), type(obj).__name__)
    return cast(T, dataclasses.replace(cast(Any, obj), **changes))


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
    """Return *value* as a finite float.

    Parameters
    ----------
    name : str
        Name of the value in the message (an option, a field, ``--flag``).
    value : object
        The value to check.
    error : type of Exception
        Raised when the check fails (default :class:`ConfigError`).

    Returns
    -------
    float
        *value* as a float.
    """
    return _as_float(name, value, error)


def require_positive(name: str, value: Any, error: type[Exception] = ConfigError) -> float:
    """Return *value* as a finite float > 0 (see :func:`require_finite` for the arguments).

    Parameters
    ----------
    name : str
        Name in the message.
    value : object
        The value.
    error : type of Exception
        Raised when the check fails.

    Returns
    -------
    float
        *value* as a float.
    """
    out = _as_float(name, value, error)
    if out <= 0.0:
        raise error(f"{name} must be > 0, got {value!r}")
    return out


def require_nonnegative(name: str, value: Any, error: type[Exception] = ConfigError) -> float:
    """Return *value* as a finite float >= 0.

    Parameters
    ----------
    name : str
        Name in the message.
    value : object
        The value.
    error : type of Exception
        Raised when the check fails.

    Returns
    -------
    float
        *value* as a float.
    """
    out = _as_float(name, value, error)
    if out < 0.0:
        raise error(f"{name} must be >= 0, got {value!r}")
    return out


def require_in_range(
    name: str,
    value: Any,
    low: float,
    high: float,
    low_open: bool = False,
    high_open: bool = False,
    error: type[Exception] = ConfigError,
) -> float:
    """Return *value* as a float inside [low, high] (ends optionally open).

    Parameters
    ----------
    name : str
        Name in the message.
    value : object
        The value.
    low, high : float
        Bounds.
    low_open, high_open : bool
        Exclude the bound itself.
    error : type of Exception
        Raised when the check fails.

    Returns
    -------
    float
        *value* as a float.
    """
    out = _as_float(name, value, error)
    too_low = out <= low if low_open else out < low
    too_high = out >= high if high_open else out > high
    if too_low or too_high:
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise error(f"{name} must be in {lb}{low}, {high}{hb}, got {value!r}")
    return out


def require_int(
    name: str,
    value: Any,
    low: int | None = None,
    high: int | None = None,
    error: type[Exception] = ConfigError,
) -> int:
    """Return *value* as an int inside [low, high] (either bound optional).

    Booleans and non-integral numbers are refused.

    Parameters
    ----------
    name : str
        Name in the message.
    value : object
        The value (``int`` or a NumPy integer).
    low, high : int, optional
        Inclusive bounds.
    error : type of Exception
        Raised when the check fails.

    Returns
    -------
    int
        *value* as an int.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be an integer, got {value!r}")
    out = int(value)
    if low is not None and out < low:
        raise error(f"{name} must be an integer >= {low}, got {value!r}")
    if high is not None and out > high:
        raise error(f"{name} must be an integer <= {high}, got {value!r}")
    return out


def require_bool(name: str, value: Any, error: type[Exception] = ConfigError) -> bool:
    """Return *value* if it is a boolean (Python or NumPy).

    Parameters
    ----------
    name : str
        Name in the message.
    value : object
        The value.
    error : type of Exception
        Raised when the check fails.

    Returns
    -------
    bool
        *value* as a Python bool.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be true or false, got {value!r}")
    return bool(value)


def require_choice(
    name: str, value: Any, choices: Iterable[str], error: type[Exception] = ConfigError
) -> str:
    """Return *value* if it is one of *choices*, else raise with a "did you mean".

    Parameters
    ----------
    name : str
        Name in the message.
    value : object
        The value.
    choices : iterable of str
        Accepted values.
    error : type of Exception
        Raised when the check fails.

    Returns
    -------
    str
        *value* itself.
    """
    valid = [str(c) for c in choices]
    if isinstance(value, str) and value in valid:
        return value
    close = difflib.get_close_matches(str(value), valid, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise error(f"{name} must be one of {', '.join(valid)}, got {value!r}{hint}")


def as_float_tuple(
    name: str, value: Any, length: int, nonnegative: bool = False, error: type[Exception] = ConfigError
) -> tuple[float, ...]:
    """Return *value* as a tuple of *length* finite floats (a scalar is repeated).

    Parameters
    ----------
    name : str
        Name in the message.
    value : number or sequence
        The value(s).
    length : int
        Required number of entries.
    nonnegative : bool
        Also require every entry >= 0.
    error : type of Exception
        Raised when the check fails.

    Returns
    -------
    tuple of float
        *length* floats.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = (value,) * length
    try:
        items = list(value)
    except TypeError:
        raise error(f"{name} must be a list of {length} numbers, got {value!r}") from None
    if len(items) != length:
        raise error(f"{name} must have {length} entries, got {len(items)}")
    check = require_nonnegative if nonnegative else require_finite
    return tuple(check(f"{name}[{i}]", v, error) for i, v in enumerate(items))
