"""The sampled reference trajectory that planners write and the models read.

A :class:`ReferenceTable` is plain data — sample times and the reference signals — shared by
the planners (:mod:`dmeda_ctrl.planners.trajectory` produces one from a grid path) and the
models (:func:`dmeda_ctrl.models.reference.reference_from_table` turns one into a CasADi
interpolant the closed loop tracks).  Neither package imports the other; both use this type.

The reference vector at time ``t`` has the 7 entries of :data:`REFERENCE_LAYOUT`::

    ref = (x_r, y_r, theta_r, v_r, omega_r, dv_r, domega_r)

File format (JSON, ``format`` and ``version`` optional on reading)::

    {"format": "dmeda-reference", "version": 1,
     "t": [...], "x": [...], "y": [...], "theta": [...], "v": [...], "omega": [...],
     "dv": [...], "domega": [...], "meta": {...}}

``t, x, y, theta, v, omega`` are required.  On construction ``theta`` is unwrapped and
missing ``dv``/``domega`` are computed by finite differences (``numpy.gradient``).
"""

from __future__ import annotations

import difflib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ReferenceFileError
from .io import atomic_write_text, dumps_json, read_text_file
from .layouts import layout

__all__ = [
    "REFERENCE_LAYOUT",
    "REFERENCE_NAMES",
    "REFERENCE_FORMAT",
    "SERIES_KEYS",
    "REQUIRED_KEYS",
    "TABLE_KEYS",
    "ReferenceTable",
    "suggest",
]

#: The reference vector: names, units, meaning.
REFERENCE_LAYOUT = layout(
    "ref",
    [
        ("x_r", "m", "reference x"),
        ("y_r", "m", "reference y"),
        ("theta_r", "rad", "reference heading"),
        ("v_r", "m/s", "reference forward velocity"),
        ("omega_r", "rad/s", "reference yaw rate"),
        ("dv_r", "m/s2", "reference forward acceleration"),
        ("domega_r", "rad/s2", "reference yaw acceleration"),
    ],
)
#: Names of the 7 entries of the reference vector.
REFERENCE_NAMES = REFERENCE_LAYOUT.names
REFERENCE_FORMAT = "dmeda-reference"
#: Sample series of a table, in reference-vector order after ``t``.
SERIES_KEYS = ("t", "x", "y", "theta", "v", "omega", "dv", "domega")
#: Series a file must contain.
REQUIRED_KEYS = ("t", "x", "y", "theta", "v", "omega")
#: Accepted top-level keys of a reference file.
TABLE_KEYS = ("format", "version") + SERIES_KEYS + ("meta",)


def suggest(key: str, valid: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest of *valid*, or ``""``.

    Parameters
    ----------
    key : str
        What the user wrote.
    valid : sequence of str
        Accepted names.

    Returns
    -------
    str
        The text to append to an error message.
    """
    close = difflib.get_close_matches(key, list(valid), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _as_series(key: str, values: Any) -> np.ndarray:
    if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)):
        raise ReferenceFileError(f"reference field {key!r} must be an array of numbers")
    fast = _numeric_array(values)
    if fast is not None:
        bad = np.flatnonzero(~np.isfinite(fast))
        if not bad.size:
            return fast
        i = int(bad[0])
        raise ReferenceFileError(f"reference field {key!r}[{i}] is not finite: {values[i]!r}")
    out = np.empty(len(values))
    for i, val in enumerate(values):
        if isinstance(val, bool) or val is None:
            raise ReferenceFileError(f"reference field {key!r}[{i}] is not a finite number: {val!r}")
        try:
            out[i] = float(val)
        except OverflowError:  # an integer beyond the float range
            raise ReferenceFileError(
                f"reference field {key!r}[{i}] is not a finite number: {val!r}"
            ) from None
        except (TypeError, ValueError):
            # float()'s own message repeats the value; the cause adds nothing to this one
            raise ReferenceFileError(f"reference field {key!r}[{i}] is not a number: {val!r}") from None
        if not math.isfinite(out[i]):
            raise ReferenceFileError(f"reference field {key!r}[{i}] is not finite: {val!r}")
    return out


def _numeric_array(values: Any) -> np.ndarray | None:
    """*values* as floats when every entry is a plain int or float (or a numeric array), in
    vectorised time; None otherwise (bools, None, strings...: the per-entry check names the
    first bad entry)."""
    if isinstance(values, np.ndarray):
        if values.dtype.kind in "iuf" and values.ndim == 1:
            return values.astype(float)
        return None
    if not set(map(type, values)) <= {float, int}:
        return None
    try:
        return np.asarray(values, dtype=float)
    except (OverflowError, ValueError):  # an int beyond float range: the loop reports it
        return None


def _check_series(series: Mapping[str, np.ndarray]) -> None:
    n = len(series["t"])
    for key, arr in series.items():
        if len(arr) != n:
            raise ReferenceFileError(f"reference field {key!r} has {len(arr)} samples but 't' has {n}")
    if n < 2:
        raise ReferenceFileError(f"a reference needs at least 2 samples, got {n}")
    bad = np.flatnonzero(np.diff(series["t"]) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ReferenceFileError(
            f"reference time 't' must be strictly increasing: t[{i}] = {float(series['t'][i])!r} "
            f"<= t[{i - 1}] = {float(series['t'][i - 1])!r} (index {i})"
        )


@dataclass(frozen=True, eq=False)
class ReferenceTable:
    """Samples of a reference trajectory (validated on construction).

    Parameters
    ----------
    t, x, y, theta, v, omega : array_like
        Strictly increasing times [s] (at least 2) and the pose/velocity samples of the
        same length; *theta* is unwrapped.
    dv, domega : array_like, optional
        Reference accelerations; finite differences of *v*, *omega* when omitted.
    meta : mapping, optional
        Free-form metadata (limits, source path, planner...).
    name : str
        Short name of the reference.

    See Also
    --------
    dmeda_ctrl.models.reference.load_reference : A file as a reference of the closed loop.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> table = dc.ReferenceTable(t=[0, 1, 2], x=[0, 0.5, 1], y=[0, 0, 0], theta=[0, 0, 0],
    ...                           v=[0.5, 0.5, 0.5], omega=[0, 0, 0])
    >>> table.duration, table.dv.tolist()                 # dv from finite differences of v
    (2.0, [0.0, 0.0, 0.0])
    >>> table.values().shape
    (3, 7)
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    dv: np.ndarray | None = None
    domega: np.ndarray | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    name: str = "table"

    def __post_init__(self) -> None:
        series = {k: _as_series(k, getattr(self, k)) for k in REQUIRED_KEYS}
        for key in ("dv", "domega"):
            if getattr(self, key) is not None:
                series[key] = _as_series(key, getattr(self, key))
        _check_series(series)
        series["theta"] = np.unwrap(series["theta"])
        series.setdefault("dv", np.gradient(series["v"], series["t"]))
        series.setdefault("domega", np.gradient(series["omega"], series["t"]))
        for key, arr in series.items():
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        if not isinstance(self.meta, Mapping):
            raise ReferenceFileError("reference field 'meta' must be an object")
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def t0(self) -> float:
        """First sample time [s]."""
        return float(self.t[0])

    @property
    def duration(self) -> float:
        """Time span of the samples [s]."""
        return float(self.t[-1] - self.t[0])

    def values(self) -> np.ndarray:
        """Samples as an ``(N, 7)`` array in :data:`REFERENCE_LAYOUT` order.

        Returns
        -------
        ndarray
            One row per sample time: x, y, θ, v, ω, v̇, ω̇.
        """
        return np.column_stack([getattr(self, k) for k in SERIES_KEYS[1:]])

    def window(self, start: float, end: float) -> ReferenceTable:
        """The samples needed to interpolate the table on ``[start, end]``.

        The last sample at or before *start* and the first at or after *end* are kept, so
        the linear interpolation inside ``[start, end]`` is that of the whole table; the
        accelerations are kept as computed on the whole table.

        Parameters
        ----------
        start, end : float
            The time span [s] (``start < end``).

        Returns
        -------
        ReferenceTable
            At least 2 samples; the table itself when the span covers it.
        """
        t, n = self.t, self.t.size
        i0 = min(max(0, int(np.searchsorted(t, start, side="right")) - 1), n - 2)
        i1 = max(min(n - 1, int(np.searchsorted(t, end, side="left"))), i0 + 1)
        if i0 == 0 and i1 == n - 1:
            return self
        part = {k: v[i0 : i1 + 1] for k, v in self.series().items()}
        return ReferenceTable(**part, meta=self.meta, name=self.name)  # type: ignore[arg-type]

    def series(self) -> dict[str, np.ndarray]:
        """The series by file key (``t``, ``x``, ... ``domega``).

        Returns
        -------
        dict
            File key -> ndarray (N,).
        """
        return {k: getattr(self, k) for k in SERIES_KEYS}

    def to_mapping(self) -> dict[str, Any]:
        """The table in the file format (a plain dict, JSON-ready).

        Returns
        -------
        dict
            The ``format``/``version`` header, the series as lists, ``meta`` and ``name``.
        """
        return {
            "format": REFERENCE_FORMAT,
            "version": 1,
            **{k: v.tolist() for k, v in self.series().items()},
            "meta": dict(self.meta),
        }

    @classmethod
    def from_mapping(cls, data: Any, where: str = "reference table") -> ReferenceTable:
        """Validate a mapping in the file format and build the table.

        Parameters
        ----------
        data : mapping
            Parsed JSON object.
        where : str
            Where the data came from (prefix of error messages).

        Returns
        -------
        ReferenceTable
            The validated table; a malformed mapping raises
            :class:`~dmeda_ctrl.errors.ReferenceFileError` naming *where*.

        Raises
        ------
        ReferenceFileError
            Unknown or missing fields, wrong format/version, bad samples.
        """
        if not isinstance(data, Mapping):
            raise ReferenceFileError(f"{where}: top level must be a JSON object")
        for key in data:
            if key not in TABLE_KEYS:
                raise ReferenceFileError(
                    f"{where}: unknown field {key!r}{suggest(str(key), TABLE_KEYS)} "
                    f"valid fields: {', '.join(TABLE_KEYS)}"
                )
        missing = [k for k in REQUIRED_KEYS if k not in data]
        if missing:
            raise ReferenceFileError(f"{where}: missing field(s) {', '.join(map(repr, missing))}")
        if "format" in data and data["format"] != REFERENCE_FORMAT:
            raise ReferenceFileError(
                f"{where}: field 'format' must be {REFERENCE_FORMAT!r}, got {data['format']!r}"
            )
        if "version" in data and data["version"] != 1:
            raise ReferenceFileError(f"{where}: unsupported version {data['version']!r} (expected 1)")
        meta = data.get("meta")
        if meta is not None and not isinstance(meta, Mapping):
            raise ReferenceFileError(f"{where}: field 'meta' must be an object")
        try:
            return cls(
                t=data["t"],
                x=data["x"],
                y=data["y"],
                theta=data["theta"],
                v=data["v"],
                omega=data["omega"],
                dv=data.get("dv"),
                domega=data.get("domega"),
                meta=meta or {},
                name=str((meta or {}).get("name", "table")),
            )
        except ReferenceFileError as exc:
            raise ReferenceFileError(f"{where}: {exc}") from exc

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ReferenceTable:
        """Read and validate a reference JSON file.

        Parameters
        ----------
        path : path-like
            The file.

        Returns
        -------
        ReferenceTable
            Named after the file's stem unless its ``meta`` has a ``name``.
        """
        path = Path(path)
        text = read_text_file(path, "reference file", error=ReferenceFileError)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ReferenceFileError(
                f"reference file {str(path)!r} is not valid JSON: {exc.msg} at line {exc.lineno}"
            ) from exc
        except RecursionError as exc:
            raise ReferenceFileError(
                f"reference file {str(path)!r} is not valid JSON: nested too deeply"
            ) from exc
        table = cls.from_mapping(data, where=f"reference file {str(path)!r}")
        if table.name == "table":
            object.__setattr__(table, "name", path.stem)
        return table

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the table as a reference JSON file, atomically.

        Parameters
        ----------
        path : path-like
            Target file.

        Returns
        -------
        Path
            The file written.
        """
        return atomic_write_text(path, dumps_json(self.to_mapping()) + "\n")
