"""Named signal layouts: names <-> indices/slices <-> units of one model vector.

Every vector a model passes around — the plant's states ``x``, inputs ``u``, parameters
``p``, exogenous inputs ``w``, the closed loop's states and parameters, output bundles —
has one :class:`Layout` carried by the frozen model.  Everything that needs the names is
generated from it: the FMU modelDescription, the co-simulation master's mapping, the
columns of a simulation result, config <-> parameter vectors and the signal names of
python-control systems.  No hand-kept name tuples, no positional slices::

    PLANT_STATES = layout("x", [("x", "m"), ("y", "m"), ("theta", "rad"),
                                ("v", "m/s"), ("omega", "rad/s")])
    s = PLANT_STATES.split(ca.SX.sym("x", 5))      # {"x": SX, "y": SX, ...}
    PLANT_STATES.index("theta")                      # 2
    P = Layout.concat("p", plant=ROBOT, kinematic=KIN)
    P.slice("kinematic")                             # slice(11, 14)

A layout may consist of named *groups* (the parts it was concatenated from); a group is
addressed by :meth:`Layout.slice`/:meth:`Layout.group` like a signal.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from .errors import ModelError
from .options import require_finite

__all__ = ["Signal", "Layout", "layout", "NAME_PATTERN", "SymT"]

if TYPE_CHECKING:
    import casadi as ca

    #: A CasADi symbolic expression type, SX or MX: a function taking one returns the same kind.
    SymT = TypeVar("SymT", ca.SX, ca.MX)
else:  # the core stays importable without loading CasADi (``import dmeda_ctrl`` is the CLI's start-up)
    SymT = TypeVar("SymT")

#: Valid signal names: C/FMI identifiers (letters, digits, underscores, not starting with a digit).
NAME_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Signal:
    """One scalar entry of a model vector.

    Parameters
    ----------
    name : str
        Identifier (letters, digits, ``_``; not starting with a digit).
    unit : str
        SI unit in FMI notation (``"m"``, ``"rad/s"``, ``"N.m"``, ``"kg.m2"``; ``""`` for none).
    description : str
        One line for humans (FMU descriptions, report tables).
    default : float
        Default (start/nominal) value.
    minimum, maximum : float, optional
        Physical bounds (inclusive; ``None``: unbounded), declared as ``min``/``max`` in
        exported FMUs so that FMU tools range-check values; the default must lie within.
    """

    name: str
    unit: str = ""
    description: str = ""
    default: float = 0.0
    minimum: float | None = None
    maximum: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME_PATTERN.match(self.name):
            raise ModelError(f"signal name must be an identifier (letters, digits, _), got {self.name!r}")
        value = float(self.default)
        if not math.isfinite(value):
            raise ModelError(f"default of signal {self.name!r} must be finite, got {self.default!r}")
        object.__setattr__(self, "default", value)
        for bound in ("minimum", "maximum"):
            b = getattr(self, bound)
            if b is not None:
                if not math.isfinite(float(b)):
                    raise ModelError(f"{bound} of signal {self.name!r} must be finite, got {b!r}")
                object.__setattr__(self, bound, float(b))
        lo, hi = self.minimum, self.maximum
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise ModelError(
                f"default {value:g} of signal {self.name!r} lies outside its bounds [{lo}, {hi}]"
            )


def _as_signal(entry: Signal | str | Sequence[Any]) -> Signal:
    if isinstance(entry, Signal):
        return entry
    if isinstance(entry, str):
        return Signal(entry)
    return Signal(*entry)


@dataclass(frozen=True)
class Layout:
    """An ordered, named vector layout.

    Parameters
    ----------
    name : str
        Name of the vector (``"x"``, ``"u"``, ``"p"``...), used for CasADi symbols.
    signals : tuple of Signal
        The entries in order.
    groups : mapping of str to (int, int)
        Named contiguous parts ``name -> (start, stop)`` (e.g. ``"plant"``, ``"eso"``).
    title : str
        What an entry is, for messages (``"closed-loop parameter"``; default
        ``"<name> entry"``).
    """

    name: str
    signals: tuple[Signal, ...]
    groups: Mapping[str, tuple[int, int]] = field(default_factory=dict)
    title: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "signals", tuple(_as_signal(s) for s in self.signals))
        names = [s.name for s in self.signals]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ModelError(f"layout {self.name!r}: duplicate signal names {', '.join(dupes)}")
        for group, (a, b) in self.groups.items():
            if group in names:
                raise ModelError(f"layout {self.name!r}: group {group!r} has the name of a signal")
            if not 0 <= a <= b <= len(names):
                raise ModelError(f"layout {self.name!r}: group {group!r} = [{a}, {b}) is out of range")
        object.__setattr__(self, "groups", dict(self.groups))
        object.__setattr__(self, "title", self.title or f"{self.name} entry")
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(names)})

    # ----------------------------------------------------------------- construction
    @classmethod
    def concat(cls, name: str, *parts: Layout, **named: Layout) -> Layout:
        """Concatenate layouts into one whose groups are the parts.

        Parameters
        ----------
        name : str
            Name of the new vector.
        *parts : Layout
            Parts grouped under their own :attr:`name`.
        **named : Layout
            Parts grouped under the keyword.

        Returns
        -------
        Layout
            The signals of the positional parts, then of the keyword ones; each part is a
            group, named by its own name (positional) or its keyword.
        """
        items = [(p.name, p) for p in parts] + list(named.items())
        signals: list[Signal] = []
        groups: dict[str, tuple[int, int]] = {}
        for group, part in items:
            if group in groups:
                raise ModelError(f"layout {name!r}: duplicate group {group!r}")
            start = len(signals)
            signals.extend(part.signals)
            groups[group] = (start, len(signals))
        return cls(name, tuple(signals), groups)

    def renamed(self, name: str, title: str = "") -> Layout:
        """The same entries under another vector name (and message title).

        Parameters
        ----------
        name : str
            New vector name.
        title : str
            What an entry is, for messages (default: kept unless the name changes).

        Returns
        -------
        Layout
            A new layout; the signals are shared.
        """
        return Layout(name, self.signals, self.groups, title or (self.title if name == self.name else ""))

    def with_defaults(self, values: Mapping[str, float] | Sequence[float] | np.ndarray) -> Layout:
        """A copy whose defaults are *values* (by name, or a full vector).

        Parameters
        ----------
        values : mapping or sequence
            New defaults.

        Returns
        -------
        Layout
            A new layout; only the signals' defaults change.
        """
        vec = self.vector(values) if isinstance(values, Mapping) else self._full(values, "defaults")
        signals = tuple(replace(s, default=float(v)) for s, v in zip(self.signals, vec))
        return Layout(self.name, signals, self.groups, self.title)

    # ----------------------------------------------------------------- look-up
    @property
    def names(self) -> tuple[str, ...]:
        """Signal names in order."""
        return tuple(s.name for s in self.signals)

    @property
    def units(self) -> tuple[str, ...]:
        """Units in order."""
        return tuple(s.unit for s in self.signals)

    @property
    def defaults(self) -> np.ndarray:
        """Default values as a float vector."""
        return np.array([s.default for s in self.signals], dtype=float)

    @property
    def size(self) -> int:
        """Number of entries."""
        return len(self.signals)

    def __len__(self) -> int:
        return len(self.signals)

    def __iter__(self) -> Iterator[Signal]:
        return iter(self.signals)

    def __contains__(self, name: object) -> bool:
        return name in self._index or name in self.groups  # type: ignore[attr-defined]

    def _unknown(self, name: str, groups: bool = False) -> ModelError:
        valid = list(self.names) + (list(self.groups) if groups else [])
        close = difflib.get_close_matches(str(name), valid, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ";"
        return ModelError(f"unknown {self.title} {name!r}{hint} valid: {', '.join(valid)}")

    def index(self, name: str) -> int:
        """Index of signal *name*.

        Parameters
        ----------
        name : str
            Signal name.

        Returns
        -------
        int
            The position of *name* in the vector.
        """
        try:
            return self._index[name]  # type: ignore[attr-defined, no-any-return]
        except KeyError:
            raise self._unknown(name) from None  # the KeyError is the same name, without the hint

    def slice(self, name: str) -> slice:
        """Slice of a group or of one signal.

        Parameters
        ----------
        name : str
            Group or signal name.

        Returns
        -------
        slice
            The positions of the group's (or the signal's) entries, for ``vec[slice]``.
        """
        if name in self.groups:
            a, b = self.groups[name]
            return slice(a, b)
        if name not in self._index:  # type: ignore[attr-defined]
            raise self._unknown(name, groups=True)
        i = self.index(name)
        return slice(i, i + 1)

    def group(self, name: str) -> Layout:
        """The sub-layout of group *name* (its signals, named after the group).

        Parameters
        ----------
        name : str
            Group name.

        Returns
        -------
        Layout
            Its signals in vector order.
        """
        if name not in self.groups:
            raise self._unknown(name, groups=True)
        a, b = self.groups[name]
        return Layout(name, self.signals[a:b])

    def signal(self, name: str) -> Signal:
        """The :class:`Signal` called *name*.

        Parameters
        ----------
        name : str
            Signal name.

        Returns
        -------
        Signal
            Name, unit, description, default and bounds of the entry.
        """
        return self.signals[self.index(name)]

    # ----------------------------------------------------------------- vectors
    def sym(self, kind: Any = None, name: str | None = None) -> Any:
        """A CasADi symbol of this size (``casadi.SX`` unless *kind* says otherwise).

        Parameters
        ----------
        kind : casadi.SX or casadi.MX, optional
            Symbol class.
        name : str, optional
            Symbol name (default :attr:`name`).

        Returns
        -------
        casadi.SX or casadi.MX
            A column vector of :attr:`size` entries, named *name* (default: the layout's
            name).
        """
        if kind is None:
            import casadi  # deferred: the only use of CasADi in the core, see SymT above

            kind = casadi.SX
        return kind.sym(name or self.name, self.size)

    def split(self, vec: Any) -> dict[str, Any]:
        """Entries of *vec* by signal name (works on CasADi expressions and arrays).

        Parameters
        ----------
        vec : casadi expression or array_like
            A vector of this layout's size.

        Returns
        -------
        dict
            Signal name -> its entry of *vec* (scalar or expression).
        """
        self._check_size(vec)
        return {n: vec[i] for i, n in enumerate(self.names)}

    def part(self, vec: Any, name: str) -> Any:
        """The entries of group (or signal) *name* of *vec*.

        Parameters
        ----------
        vec : casadi expression or array_like
            A vector of this layout's size.
        name : str
            Group or signal name.

        Returns
        -------
        casadi expression or ndarray
            The same type as *vec*.
        """
        self._check_size(vec)
        return vec[self.slice(name)]

    def _check_size(self, vec: Any) -> None:
        n = vec.numel() if hasattr(vec, "numel") else np.size(vec)
        if n != self.size:
            raise ModelError(f"{self.name} must have {self.size} entries ({', '.join(self.names)}), got {n}")

    def titled(self, title: str) -> Layout:
        """A copy whose entries are called *title* in messages.

        Parameters
        ----------
        title : str
            E.g. ``"closed-loop parameter"``.

        Returns
        -------
        Layout
            A new layout; only the messages change.
        """
        return Layout(self.name, self.signals, self.groups, title)

    def _full(self, values: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
        vec = np.asarray(values, dtype=float).ravel()
        if vec.size != self.size:
            raise ModelError(
                f"{self.name} {what} must have {self.size} entries ({', '.join(self.names)}), got {vec.size}"
            )
        if not np.all(np.isfinite(vec)):
            bad = self.names[int(np.flatnonzero(~np.isfinite(vec))[0])]
            raise ModelError(f"{self.title} {bad!r} must be finite")
        return vec

    def vector(
        self,
        values: Mapping[str, float] | None = None,
        base: Sequence[float] | np.ndarray | None = None,
        **named: float,
    ) -> np.ndarray:
        """A float vector: *base* (default :attr:`defaults`) with named entries replaced.

        Parameters
        ----------
        values : mapping, optional
            ``name -> value`` (unknown names raise with "did you mean").
        base : sequence of float, optional
            Starting vector.
        **named : float
            More ``name=value`` pairs.

        Returns
        -------
        ndarray
            A new array of the layout's size.
        """
        out = self.defaults if base is None else self._full(base, "base").copy()
        for name, value in {**dict(values or {}), **named}.items():
            i = self.index(name)
            out[i] = require_finite(f"{self.title} {name!r}", value, ModelError)
        return out

    def as_dict(self, vec: Sequence[float] | np.ndarray) -> dict[str, float]:
        """``name -> value`` of a numeric vector.

        Parameters
        ----------
        vec : array_like
            A vector of this layout's size.

        Returns
        -------
        dict
            Signal name -> float, in vector order.
        """
        arr = np.asarray(vec, dtype=float).ravel()
        if arr.size != self.size:
            raise ModelError(f"{self.name} must have {self.size} entries, got {arr.size}")
        return {n: float(v) for n, v in zip(self.names, arr)}

    def labels(self, unit: bool = True) -> list[str]:
        """Axis/table labels ``"name [unit]"`` (``"name"`` without a unit).

        Parameters
        ----------
        unit : bool
            Append the unit.

        Returns
        -------
        list of str
            One label per entry, in vector order.
        """
        return [f"{s.name} [{s.unit}]" if unit and s.unit else s.name for s in self.signals]


def layout(name: str, entries: Iterable[Signal | str | Sequence[Any]]) -> Layout:
    """Build a :class:`Layout` from signals, names or ``(name, unit, description, default)`` tuples.

    Parameters
    ----------
    name : str
        Name of the vector.
    entries : iterable
        :class:`Signal` objects, bare names or tuples of :class:`Signal` arguments.

    Returns
    -------
    Layout
        The named entries of a vector, with their groups.
    """
    return Layout(name, tuple(_as_signal(e) for e in entries))
