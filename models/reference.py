"""Reference trajectories for tracking as named CasADi Functions of time.

A reference at time ``t`` is the vector (common brief, DESIGN.md §5)::

    ref = (x_r, y_r, theta_r, v_r, omega_r, dv_r, domega_r)      # 7 entries

Every :class:`Reference` carries ``function = Function('reference', [t], [ref])``
built from SX: analytic references (:func:`line_reference`, :func:`circle_reference`)
are closed-form SX expressions of ``t``; sampled references (:func:`table_reference`,
:func:`load_reference`) use a CasADi *linear interpolant* called from SX, so the
function embeds in SX graphs, ``mapaccum`` integrators and C code generation
(``Function.generate``).

Conventions
-----------
* Circle: counter-clockwise, the robot starts at the bottom of the circle,
  ``(cx, cy − R)``, i.e. at polar angle −π/2 about the centre, heading θ_r = 0 at t = 0.
* Tables: θ is unwrapped before interpolation (the output θ_r is continuous, not
  wrapped to (−π, π]); outside ``[t0, t_end]`` the reference holds the first/last pose with
  ``v_r = omega_r = dv_r = domega_r = 0``.
* Missing ``dv``/``domega`` are computed by finite differences (``numpy.gradient``,
  second order in the interior).

File format (JSON)::

    {"format": "dmeda-reference", "version": 1,
     "t": [...], "x": [...], "y": [...], "theta": [...], "v": [...], "omega": [...],
     "dv": [...], "domega": [...], "meta": {...}}

``t, x, y, theta, v, omega`` are required; ``dv, domega, meta, format, version`` optional
(if present, ``format`` must be ``"dmeda-reference"`` and ``version`` 1).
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

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ReferenceFileError
from dmeda_ctrl.options import require_finite
from dmeda_ctrl.io import atomic_write_text, dumps_json

__all__ = [
    "REFERENCE_NAMES",
    "TABLE_KEYS",
    "REFERENCE_FORMAT",
    "Reference",
    "line_reference",
    "circle_reference",
    "table_reference",
    "reference_from_table",
    "load_reference",
    "save_reference",
    "reference_from_spec",
]

REFERENCE_NAMES = ("x_r", "y_r", "theta_r", "v_r", "omega_r", "dv_r", "domega_r")
"""Names of the 7 entries of the reference vector."""
REFERENCE_FORMAT = "dmeda-reference"
_SERIES_KEYS = ("t", "x", "y", "theta", "v", "omega", "dv", "domega")
_REQUIRED_KEYS = ("t", "x", "y", "theta", "v", "omega")
_METHODS = ("interpolant", "pw_lin")
TABLE_KEYS = ("format", "version") + _SERIES_KEYS + ("meta",)
"""Accepted top-level keys of a reference file."""


@dataclass(frozen=True)
class Reference:
    """A reference trajectory ``t -> ref(t)`` (7 entries, :data:`REFERENCE_NAMES`).

    Attributes
    ----------
    function : casadi.Function
        ``reference(t) -> ref[7]`` (named input ``t``, output ``ref``), SX-callable.
    name : str
        Short human-readable name (``"line"``, ``"circle"``, file stem...).
    duration : float or None
        Length of a sampled reference [s]; ``None`` for unbounded analytic references.
    t0 : float
        Start time [s].
    meta : dict
        Free-form metadata (saved in the ``meta`` field of a file).
    table : dict or None
        The samples a table reference was built from (keys of the file format,
        NumPy arrays; θ unwrapped); ``None`` for analytic references.
    """

    function: ca.Function
    name: str
    duration: float | None = None
    t0: float = 0.0
    meta: Mapping[str, Any] | None = field(default=None, compare=False)
    table: Mapping[str, np.ndarray] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        fun = self.function
        if not isinstance(fun, ca.Function) or fun.n_in() != 1 or fun.n_out() != 1 \
                or fun.numel_in(0) != 1 or fun.numel_out(0) != len(REFERENCE_NAMES):
            raise ReferenceFileError(
                "Reference.function must be a casadi Function t[1] -> ref[7], got "
                f"{fun!r}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ReferenceFileError(f"reference duration must be > 0 or None, got {self.duration!r}")
        if not math.isfinite(self.t0):
            raise ReferenceFileError(f"reference t0 must be finite, got {self.t0!r}")

    @property
    def t_end(self) -> float | None:
        """End time ``t0 + duration`` or ``None`` when unbounded."""
        return None if self.duration is None else self.t0 + self.duration

    def expr(self, t):
        """The reference as a CasADi expression (7,) of a symbolic *t*."""
        return self.function(t)

    def evaluate(self, t: float) -> np.ndarray:
        """Reference vector (7,) at time *t*."""
        return np.asarray(self.function(float(t)), dtype=float).ravel()

    def sample(self, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """References at many times: array ``(N, 7)``."""
        times = np.atleast_1d(np.asarray(times, dtype=float)).ravel()
        if times.size == 0:
            return np.zeros((0, len(REFERENCE_NAMES)))
        out = self.function.map(times.size)(times.reshape(1, -1))
        return np.asarray(out, dtype=float).T

    def initial_pose(self) -> tuple[float, float, float]:
        """Pose ``(x_r, y_r, theta_r)`` at ``t0``."""
        r = self.evaluate(self.t0)
        return float(r[0]), float(r[1]), float(r[2])

    def to_table(self, times: Sequence[float] | np.ndarray | None = None) -> dict[str, Any]:
        """Sample into a mapping in the reference-file format.

        Parameters
        ----------
        times : array_like, optional
            Sample times (strictly increasing). Defaults to the original samples of a
            table reference; required for analytic references.
        """
        if times is None:
            if self.table is None:
                raise ReferenceFileError(
                    f"reference {self.name!r} is analytic: to_table needs explicit sample times")
            data = {k: np.array(v, dtype=float) for k, v in self.table.items()}
        else:
            times = np.asarray(times, dtype=float).ravel()
            vals = self.sample(times)
            data = {"t": times}
            for key, col in zip(_SERIES_KEYS[1:], vals.T):
                data[key] = col
        table = {"format": REFERENCE_FORMAT, "version": 1, **data}
        meta = dict(self.meta or {})
        meta.setdefault("source", self.name)
        table["meta"] = meta
        return table


def _analytic(name: str, t: ca.SX, ref: list, meta: dict) -> Reference:
    ref = [ca.SX(r) if not isinstance(r, ca.SX) else r for r in ref]
    fun = ca.Function("reference", [t], [ca.vertcat(*ref)], ["t"], ["ref"])
    return Reference(function=fun, name=name, duration=None, t0=0.0, meta=meta)


def _finite(name: str, value: Any) -> float:
    return require_finite(name, value, ReferenceFileError)


def line_reference(speed: float = 0.5, heading: float = 0.0,
                   start: tuple[float, float] = (0.0, 0.0)) -> Reference:
    """Straight line at constant *speed* [m/s] and *heading* [rad] from *start* at t = 0.

    ``x_r = x0 + speed·cos(heading)·t``, ``y_r = y0 + speed·sin(heading)·t``,
    ``theta_r = heading``, ``v_r = speed``, ``omega_r = dv_r = domega_r = 0``.
    """
    speed = _finite("speed", speed)
    heading = _finite("heading", heading)
    x0, y0 = (_finite("start", s) for s in start)
    t = ca.SX.sym("t")
    ref = [x0 + speed * math.cos(heading) * t, y0 + speed * math.sin(heading) * t,
           heading, speed, 0.0, 0.0, 0.0]
    meta = {"source": "line", "speed": speed, "heading": heading, "start": [x0, y0]}
    return _analytic("line", t, ref, meta)


def circle_reference(radius: float = 2.0, speed: float = 0.5,
                     center: tuple[float, float] = (0.0, 0.0)) -> Reference:
    """Counter-clockwise circle of *radius* [m] at constant *speed* [m/s] about *center*.

    At t = 0 the reference is at polar angle −π/2 about the centre, ``(cx, cy − R)``, with
    heading 0; ``omega_r = speed / radius`` so that ``omega_r / v_r = 1 / R``.
    """
    radius = _finite("radius", radius)
    if radius <= 0:
        raise ReferenceFileError(f"radius must be > 0, got {radius}")
    speed = _finite("speed", speed)
    cx, cy = (_finite("center", c) for c in center)
    t = ca.SX.sym("t")
    omega = speed / radius
    theta = omega * t
    ref = [cx + radius * ca.sin(theta), cy - radius * ca.cos(theta), theta,
           speed, omega, 0.0, 0.0]
    meta = {"source": "circle", "radius": radius, "speed": speed, "center": [cx, cy]}
    return _analytic("circle", t, ref, meta)


def _as_series(key: str, values: Any) -> np.ndarray:
    if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)):
        raise ReferenceFileError(f"reference field {key!r} must be an array of numbers")
    out = np.empty(len(values))
    for i, val in enumerate(values):
        if isinstance(val, bool) or val is None:
            raise ReferenceFileError(f"reference field {key!r}[{i}] is not a finite number: {val!r}")
        try:
            out[i] = float(val)
        except (TypeError, ValueError):
            raise ReferenceFileError(
                f"reference field {key!r}[{i}] is not a number: {val!r}") from None
        if not math.isfinite(out[i]):
            raise ReferenceFileError(f"reference field {key!r}[{i}] is not finite: {val!r}")
    return out


def _validate_series(series: dict[str, np.ndarray]) -> None:
    n = len(series["t"])
    for key, arr in series.items():
        if len(arr) != n:
            raise ReferenceFileError(
                f"reference field {key!r} has {len(arr)} samples but 't' has {n}")
    if n < 2:
        raise ReferenceFileError(f"a reference needs at least 2 samples, got {n}")
    steps = np.diff(series["t"])
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ReferenceFileError(
            f"reference time 't' must be strictly increasing: t[{i}] = {series['t'][i]!r} "
            f"<= t[{i - 1}] = {series['t'][i - 1]!r} (index {i})")


def table_reference(t, x, y, theta, v, omega, dv=None, domega=None,
                    meta: Mapping[str, Any] | None = None, name: str = "table",
                    method: str = "interpolant") -> Reference:
    """Reference interpolated linearly in time from samples.

    Parameters
    ----------
    t : array_like
        Strictly increasing sample times (any start), at least 2.
    x, y, theta, v, omega : array_like
        Samples of the same length as *t*; *theta* is unwrapped.
    dv, domega : array_like, optional
        Reference accelerations; finite differences of *v*, *omega* when omitted.
    meta : mapping, optional
        Free-form metadata.
    name : str
        Name of the reference.
    method : {"interpolant", "pw_lin"}
        ``"interpolant"`` (default): one CasADi linear interpolant called from SX (compact,
        code-generates; the SX graph holds a call node). ``"pw_lin"``: a pure SX
        piecewise-linear expression without call nodes (O(N) nodes; for tools that accept
        only elementary SX operations, e.g. symbolic FMU export).

    Raises
    ------
    ReferenceFileError
        Unequal lengths, fewer than 2 samples, non-finite values, non-increasing *t*.
    """
    series = {"t": _as_series("t", t)}
    for key, vals in zip(_SERIES_KEYS[1:6], (x, y, theta, v, omega)):
        series[key] = _as_series(key, vals)
    for key, vals in (("dv", dv), ("domega", domega)):
        if vals is not None:
            series[key] = _as_series(key, vals)
    _validate_series(series)
    tt = series["t"]
    series["theta"] = np.unwrap(series["theta"])
    if "dv" not in series:
        series["dv"] = np.gradient(series["v"], tt)
    if "domega" not in series:
        series["domega"] = np.gradient(series["omega"], tt)
    table = {k: series[k] for k in _SERIES_KEYS}
    values = np.column_stack([table[k] for k in _SERIES_KEYS[1:]])
    t0, t1 = float(tt[0]), float(tt[-1])
    ts = ca.SX.sym("t")
    clamped = ca.fmin(ca.fmax(ts, t0), t1)
    if method == "interpolant":
        lut = ca.interpolant("reference_table", "linear", [tt], values.ravel(order="C"))
        inside = lut(clamped)
    elif method == "pw_lin":
        grid = ca.DM(tt)
        inside = ca.vertcat(*[ca.pw_lin(clamped, grid, ca.DM(values[:, k])) for k in range(7)])
    else:
        raise ReferenceFileError(
            f"unknown interpolation method {method!r}{_suggest(str(method), _METHODS)} "
            f"valid: {', '.join(_METHODS)}")
    outside = ca.logic_or(ts < t0, ts > t1)
    ref = ca.vertcat(inside[0], inside[1], inside[2],
                     *[ca.if_else(outside, 0.0, inside[k]) for k in range(3, 7)])
    fun = ca.Function("reference", [ts], [ref], ["t"], ["ref"])
    return Reference(function=fun, name=name, duration=t1 - t0, t0=t0,
                     meta=dict(meta or {}), table=table)


def _suggest(key: str, valid: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def reference_from_table(data: Mapping[str, Any], where: str = "reference table",
                         method: str = "interpolant") -> Reference:
    """Build a :class:`Reference` from a mapping in the file format (validated).

    *method* is passed to :func:`table_reference`.
    """
    if not isinstance(data, Mapping):
        raise ReferenceFileError(f"{where}: top level must be a JSON object")
    for key in data:
        if key not in TABLE_KEYS:
            raise ReferenceFileError(
                f"{where}: unknown field {key!r}{_suggest(str(key), TABLE_KEYS)} "
                f"valid fields: {', '.join(TABLE_KEYS)}")
    missing = [k for k in _REQUIRED_KEYS if k not in data]
    if missing:
        raise ReferenceFileError(f"{where}: missing field(s) {', '.join(map(repr, missing))}")
    if "format" in data and data["format"] != REFERENCE_FORMAT:
        raise ReferenceFileError(
            f"{where}: field 'format' must be {REFERENCE_FORMAT!r}, got {data['format']!r}")
    if "version" in data and data["version"] != 1:
        raise ReferenceFileError(f"{where}: unsupported version {data['version']!r} (expected 1)")
    meta = data.get("meta")
    if meta is not None and not isinstance(meta, Mapping):
        raise ReferenceFileError(f"{where}: field 'meta' must be an object")
    try:
        return table_reference(*(data[k] for k in _REQUIRED_KEYS), dv=data.get("dv"),
                               domega=data.get("domega"), meta=meta,
                               name=str((meta or {}).get("name", "table")), method=method)
    except ReferenceFileError as exc:
        raise ReferenceFileError(f"{where}: {exc}") from None


def load_reference(path: str | os.PathLike[str], method: str = "interpolant") -> Reference:
    """Read a reference-trajectory JSON file (validated, see module docstring).

    *method* (``"interpolant"`` or ``"pw_lin"``) is passed to :func:`table_reference`.

    Raises
    ------
    ReferenceFileError
        Unreadable file, malformed JSON, unknown/missing fields, bad samples.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ReferenceFileError(f"cannot read reference file {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ReferenceFileError(f"reference file {str(path)!r} is not UTF-8 text") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ReferenceFileError(
            f"reference file {str(path)!r} is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    ref = reference_from_table(data, where=f"reference file {str(path)!r}", method=method)
    if ref.name == "table":
        ref = Reference(function=ref.function, name=path.stem, duration=ref.duration,
                        t0=ref.t0, meta=ref.meta, table=ref.table)
    return ref


def save_reference(reference_or_table: Reference | Mapping[str, Any],
                   path: str | os.PathLike[str],
                   times: Sequence[float] | np.ndarray | None = None) -> Path:
    """Write a reference (or a table mapping) as a JSON reference file, atomically.

    Parameters
    ----------
    reference_or_table : Reference or mapping
        A :class:`Reference` (sampled at *times*, or at its own samples for table
        references) or a mapping in the file format (validated before writing).
    path : path-like
        Target file.
    times : array_like, optional
        Sample times; required for analytic references.
    """
    if isinstance(reference_or_table, Reference):
        table = reference_or_table.to_table(times)
    else:
        ref = reference_from_table(reference_or_table)
        table = ref.to_table(times)
        if times is None:  # keep the given (not unwrapped) angles and meta verbatim
            table["theta"] = np.asarray(reference_or_table["theta"], dtype=float)
            table["meta"] = dict(reference_or_table.get("meta") or {})
    return atomic_write_text(path, dumps_json(table) + "\n")


def reference_from_spec(spec: str, method: str = "interpolant") -> Reference:
    """Map a CLI string to a reference: ``"line"``, ``"circle"`` or a ``.json`` file path.

    ``"line"`` is :func:`line_reference` and ``"circle"`` :func:`circle_reference` with
    their defaults; files are read with :func:`load_reference` (*method* as there).
    """
    spec = str(spec).strip()
    if spec == "line":
        return line_reference()
    if spec == "circle":
        return circle_reference()
    if spec.lower().endswith(".json") or os.path.exists(spec):
        return load_reference(spec, method=method)
    raise ReferenceFileError(
        f"unknown reference {spec!r}{_suggest(spec, ('line', 'circle'))} "
        "(expected 'line', 'circle' or a path to a .json reference file)")
