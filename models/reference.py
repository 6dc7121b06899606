"""Reference trajectories for tracking as named CasADi Functions of time.

A reference at time ``t`` is the vector of
:data:`~dmeda_ctrl.reference_table.REFERENCE_LAYOUT` (what the kinematic controller reads)::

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

The samples and their JSON file format are :class:`~dmeda_ctrl.reference_table.ReferenceTable`
(the core type the planners write); this module turns them into CasADi Functions.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from dmeda_ctrl.errors import ReferenceFileError
from dmeda_ctrl.options import require_finite, require_positive
from dmeda_ctrl.reference_table import (
    REFERENCE_FORMAT,
    REFERENCE_LAYOUT,
    REFERENCE_NAMES,
    TABLE_KEYS,
    ReferenceTable,
    suggest,
)

__all__ = [
    "REFERENCE_LAYOUT",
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
    "needed_window",
    "SPAN_MARGIN",
]

_METHODS = ("interpolant", "pw_lin")
#: Margin of :func:`needed_window` past a simulated span: (relative, absolute [s]).
SPAN_MARGIN = (0.1, 1.0)
#: Entries that hold their end values outside a table's time span (the pose); the others
#: (velocities, accelerations) are 0 there.
_HELD = ("x_r", "y_r", "theta_r")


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
    table : ReferenceTable or None
        The samples a table reference was built from (θ unwrapped); ``None`` for analytic
        references.

    See Also
    --------
    line_reference, circle_reference, load_reference : The ways to make one.

    Examples
    --------
    >>> import numpy as np
    >>> import dmeda_ctrl as dc
    >>> ref = dc.circle_reference(radius=2.0, speed=0.5)
    >>> ref.sample(np.array([0.0, 1.0, 2.0])).shape        # one row (x, y, θ, v, ω, v̇, ω̇) per time
    (3, 7)
    >>> table = ref.to_table(np.linspace(0.0, 4.0, 5))      # samples to save as a file
    >>> table.duration, table.name
    (4.0, 'circle')
    """

    function: ca.Function
    name: str
    duration: float | None = None
    t0: float = 0.0
    meta: Mapping[str, Any] | None = field(default=None, compare=False)
    table: ReferenceTable | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        fun = self.function
        if (
            not isinstance(fun, ca.Function)
            or fun.n_in() != 1
            or fun.n_out() != 1
            or fun.numel_in(0) != 1
            or fun.numel_out(0) != len(REFERENCE_NAMES)
        ):
            raise ReferenceFileError(
                f"Reference.function must be a casadi Function t[1] -> ref[7], got {fun!r}"
            )
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ReferenceFileError(f"reference duration must be > 0 or None, got {self.duration!r}")
        if not math.isfinite(self.t0):
            raise ReferenceFileError(f"reference t0 must be finite, got {self.t0!r}")

    @property
    def t_end(self) -> float | None:
        """End time ``t0 + duration`` or ``None`` when unbounded."""
        return None if self.duration is None else self.t0 + self.duration

    def expr(self, t: ca.SX | ca.MX) -> ca.SX | ca.MX:
        """The reference as a CasADi expression.

        Parameters
        ----------
        t : casadi scalar
            Symbolic time [s].

        Returns
        -------
        casadi expression (7,)
            ``(x_r, y_r, θ_r, v_r, ω_r, v̇_r, ω̇_r)`` in terms of *t*.
        """
        return self.function(t)

    def evaluate(self, t: float) -> np.ndarray:
        """Reference vector at time *t*.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        ndarray (7,)
            ``(x_r, y_r, θ_r, v_r, ω_r, v̇_r, ω̇_r)`` at *t*.
        """
        return np.asarray(self.function(float(t)), dtype=float).ravel()

    def sample(self, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """References at many times.

        Parameters
        ----------
        times : array_like (N,)
            Times [s].

        Returns
        -------
        ndarray (N, 7)
            One row ``(x_r, y_r, θ_r, v_r, ω_r, v̇_r, ω̇_r)`` per time.
        """
        times = np.atleast_1d(np.asarray(times, dtype=float)).ravel()
        if times.size == 0:
            return np.zeros((0, len(REFERENCE_NAMES)))
        out = self.function.map(times.size)(times.reshape(1, -1))
        return np.asarray(out, dtype=float).T

    def initial_pose(self) -> tuple[float, float, float]:
        """Pose at the start time.

        Returns
        -------
        tuple of float
            ``(x_r, y_r, theta_r)`` at ``t0``.
        """
        r = REFERENCE_LAYOUT.as_dict(self.evaluate(self.t0))
        return r["x_r"], r["y_r"], r["theta_r"]

    def to_table(self, times: Sequence[float] | np.ndarray | None = None) -> ReferenceTable:
        """Sample into a :class:`~dmeda_ctrl.reference_table.ReferenceTable`.

        Parameters
        ----------
        times : array_like, optional
            Sample times (strictly increasing). Defaults to the original samples of a
            table reference; required for analytic references.

        Returns
        -------
        ReferenceTable
            The samples, ready to be saved as a reference file.
        """
        meta = dict(self.meta or {})
        meta.setdefault("source", self.name)
        if times is None:
            if self.table is None:
                raise ReferenceFileError(
                    f"reference {self.name!r} is analytic: to_table needs explicit sample times"
                )
            return dataclasses.replace(self.table, meta=meta)
        times = np.asarray(times, dtype=float).ravel()
        x, y, theta, v, omega, dv, domega = self.sample(times).T
        return ReferenceTable(times, x, y, theta, v, omega, dv=dv, domega=domega, meta=meta, name=self.name)


def _analytic(name: str, t: ca.SX, ref: list[Any], meta: dict[str, Any]) -> Reference:
    ref = [ca.SX(r) if not isinstance(r, ca.SX) else r for r in ref]
    fun = ca.Function("reference", [t], [ca.vertcat(*ref)], ["t"], ["ref"])
    return Reference(function=fun, name=name, duration=None, t0=0.0, meta=meta)


def _finite(name: str, value: Any) -> float:
    return require_finite(name, value, ReferenceFileError)


def line_reference(
    speed: float = 0.5, heading: float = 0.0, start: tuple[float, float] = (0.0, 0.0)
) -> Reference:
    """Straight line at constant *speed* [m/s] and *heading* [rad] from *start* at t = 0.

    ``x_r = x0 + speed·cos(heading)·t``, ``y_r = y0 + speed·sin(heading)·t``,
    ``theta_r = heading``, ``v_r = speed``, ``omega_r = dv_r = domega_r = 0``.

    Parameters
    ----------
    speed : float
        Forward speed [m/s].
    heading : float
        Direction [rad].
    start : tuple of float
        Position ``(x0, y0)`` [m] at t = 0.

    Returns
    -------
    Reference
        The reference trajectory: its CasADi Function of t (pose, velocities and their
        derivatives), its start time and duration.

    See Also
    --------
    line_reference, circle_reference, load_reference

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> ref = dc.line_reference(speed=0.5, heading=0.0)
    >>> ref.evaluate(2.0)[:4].tolist()             # x, y, θ, v at t = 2 s
    [1.0, 0.0, 0.0, 0.5]
    """
    speed = _finite("speed", speed)
    heading = _finite("heading", heading)
    x0, y0 = (_finite("start", s) for s in start)
    t = ca.SX.sym("t")
    ref = [
        x0 + speed * math.cos(heading) * t,
        y0 + speed * math.sin(heading) * t,
        heading,
        speed,
        0.0,
        0.0,
        0.0,
    ]
    meta = {"source": "line", "speed": speed, "heading": heading, "start": [x0, y0]}
    return _analytic("line", t, ref, meta)


def circle_reference(
    radius: float = 2.0, speed: float = 0.5, center: tuple[float, float] = (0.0, 0.0)
) -> Reference:
    """Counter-clockwise circle of *radius* [m] at constant *speed* [m/s] about *center*.

    At t = 0 the reference is at polar angle −π/2 about the centre, ``(cx, cy − R)``, with
    heading 0; ``omega_r = speed / radius`` so that ``omega_r / v_r = 1 / R``.

    Parameters
    ----------
    radius : float
        R [m] (> 0).
    speed : float
        Forward speed [m/s].
    center : tuple of float
        Centre ``(cx, cy)`` [m].

    Returns
    -------
    Reference
        The reference trajectory: its CasADi Function of t (pose, velocities and their
        derivatives), its start time and duration.

    See Also
    --------
    line_reference, circle_reference, load_reference

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> ref = dc.circle_reference(radius=2.0, speed=0.5)
    >>> ref.evaluate(0.0)[:3].tolist()             # starts at (0, -R), heading 0
    [0.0, -2.0, 0.0]
    >>> float(ref.evaluate(0.0)[4])                # ω_r = v / R
    0.25
    """
    radius = require_positive("radius", radius, ReferenceFileError)
    speed = _finite("speed", speed)
    cx, cy = (_finite("center", c) for c in center)
    t = ca.SX.sym("t")
    omega = speed / radius
    theta = omega * t
    ref = [cx + radius * ca.sin(theta), cy - radius * ca.cos(theta), theta, speed, omega, 0.0, 0.0]
    meta = {"source": "circle", "radius": radius, "speed": speed, "center": [cx, cy]}
    return _analytic("circle", t, ref, meta)


def table_reference(
    t: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    theta: ArrayLike,
    v: ArrayLike,
    omega: ArrayLike,
    dv: ArrayLike | None = None,
    domega: ArrayLike | None = None,
    meta: Mapping[str, Any] | None = None,
    name: str = "table",
    method: str = "interpolant",
) -> Reference:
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

    Returns
    -------
    Reference
        The samples joined by straight lines in time.

    Raises
    ------
    ReferenceFileError
        Unequal lengths, fewer than 2 samples, non-finite values, non-increasing *t*.

    See Also
    --------
    reference_from_table : From a :class:`~dmeda_ctrl.reference_table.ReferenceTable`.
    load_reference : From a file.
    """
    table = ReferenceTable(t, x, y, theta, v, omega, dv=dv, domega=domega, meta=meta or {}, name=name)  # type: ignore[arg-type]
    return reference_from_table(table, method=method)


def _interpolated(table: ReferenceTable, method: str) -> ca.Function:
    tt, values = table.t, table.values()
    t0, t1 = table.t0, float(tt[-1])
    ts = ca.SX.sym("t")
    clamped = ca.fmin(ca.fmax(ts, t0), t1)
    if method == "interpolant":
        lut = ca.interpolant("reference_table", "linear", [tt], values.ravel(order="C"))
        inside = lut(clamped)
    elif method == "pw_lin":
        grid = ca.DM(tt)
        inside = ca.vertcat(*[ca.pw_lin(clamped, grid, ca.DM(col)) for col in values.T])
    else:
        raise ReferenceFileError(
            f"unknown interpolation method {method!r}{suggest(str(method), _METHODS)} "
            f"valid: {', '.join(_METHODS)}"
        )
    outside = ca.logic_or(ts < t0, ts > t1)
    entries = REFERENCE_LAYOUT.split(inside)
    ref = ca.vertcat(
        *(value if name in _HELD else ca.if_else(outside, 0.0, value) for name, value in entries.items())
    )
    return ca.Function("reference", [ts], [ref], ["t"], ["ref"])


def reference_from_table(
    data: ReferenceTable | Mapping[str, Any], where: str = "reference table", method: str = "interpolant"
) -> Reference:
    """Build a :class:`Reference` from a table (or a mapping in the file format, validated).

    Parameters
    ----------
    data : ReferenceTable or mapping
        The samples.
    where : str
        Origin of a mapping (prefix of error messages).
    method : {"interpolant", "pw_lin"}
        See :func:`table_reference`.

    Returns
    -------
    Reference
        The table's trajectory, interpolated between its samples.

    See Also
    --------
    table_reference : From the sample arrays.
    load_reference : From a file.
    """
    table = data if isinstance(data, ReferenceTable) else ReferenceTable.from_mapping(data, where)
    return Reference(
        function=_interpolated(table, method),
        name=table.name,
        duration=table.duration,
        t0=table.t0,
        meta=dict(table.meta),
        table=table,
    )


def needed_window(t0: float, span: float) -> tuple[float, float]:
    """The time window of a table a run of *span* seconds from *t0* interpolates.

    The span plus :data:`SPAN_MARGIN` (a last fixed step that ends past the span, an
    adaptive integrator stepping beyond its output time see the table's own values).

    Parameters
    ----------
    t0 : float
        Start of the run [s].
    span : float
        Simulated time [s].

    Returns
    -------
    tuple of float
        ``(start, end)`` [s] of the samples the run reads.
    """
    span = require_positive("span", span)
    rel, absolute = SPAN_MARGIN
    return t0, t0 + span * (1.0 + rel) + absolute


def load_reference(
    path: str | os.PathLike[str], method: str = "interpolant", span: float | None = None
) -> Reference:
    """Read a reference-trajectory JSON file (validated, see :mod:`dmeda_ctrl.reference_table`).

    Parameters
    ----------
    path : path-like
        The file.
    method : {"interpolant", "pw_lin"}
        See :func:`table_reference`.
    span : float, optional
        Seconds from the reference's start a simulation needs: only the samples of that
        window (:func:`needed_window`) are interpolated, so a short run on a long file
        builds (and compiles) a table of its own length.  Default: the whole file.

    Returns
    -------
    Reference
        The trajectory of the file, interpolated between its samples.

    Raises
    ------
    ReferenceFileError
        Unreadable file, malformed JSON, unknown/missing fields, bad samples.

    See Also
    --------
    dmeda_ctrl.reference_table.ReferenceTable : The file's samples (``ReferenceTable.save``).
    line_reference, circle_reference

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import dmeda_ctrl as dc
    >>> table = dc.ReferenceTable(t=[0, 1, 2], x=[0, 0.5, 1], y=[0, 0, 0], theta=[0, 0, 0],
    ...                           v=[0.5, 0.5, 0.5], omega=[0, 0, 0])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = pathlib.Path(folder) / "line.json"
    ...     _ = table.save(path)
    ...     ref = dc.load_reference(path)
    >>> round(float(ref.evaluate(1.5)[0]), 6)      # x between the samples
    0.75
    """
    table = ReferenceTable.load(path)
    if span is not None:
        table = table.window(*needed_window(table.t0, span))
    return reference_from_table(table, method=method)


def save_reference(
    reference_or_table: Reference | ReferenceTable | Mapping[str, Any],
    path: str | os.PathLike[str],
    times: Sequence[float] | np.ndarray | None = None,
) -> Path:
    """Write a reference (or a table) as a JSON reference file, atomically.

    Parameters
    ----------
    reference_or_table : Reference, ReferenceTable or mapping
        A :class:`Reference` (sampled at *times*, or at its own samples for table
        references), a table, or a mapping in the file format (validated before writing).
    path : path-like
        Target file.
    times : array_like, optional
        Sample times; required for analytic references.

    Returns
    -------
    Path
        The file written.

    See Also
    --------
    load_reference : Reads the file back.
    """
    if isinstance(reference_or_table, Reference):
        table = reference_or_table.to_table(times)
    elif isinstance(reference_or_table, ReferenceTable):
        table = (
            reference_or_table if times is None else reference_from_table(reference_or_table).to_table(times)
        )
    else:
        table = ReferenceTable.from_mapping(reference_or_table)
        if times is not None:
            table = reference_from_table(table).to_table(times)
    return table.save(path)


def reference_from_spec(spec: str, method: str = "interpolant", span: float | None = None) -> Reference:
    """Map a CLI string to a reference: ``"line"``, ``"circle"`` or a ``.json`` file path.

    ``"line"`` is :func:`line_reference` and ``"circle"`` :func:`circle_reference` with
    their defaults; files are read with :func:`load_reference` (*method* as there).

    Parameters
    ----------
    spec : str
        ``"line"``, ``"circle"`` or a path.
    method : {"interpolant", "pw_lin"}
        Interpolation of a file's samples.
    span : float, optional
        Seconds of a file's reference a simulation needs (:func:`load_reference`).

    Returns
    -------
    Reference
        The named or file trajectory.

    Raises
    ------
    ReferenceFileError
        Unknown spec (with a "did you mean") or a bad file.

    See Also
    --------
    line_reference, circle_reference, load_reference : What the names map to.
    """
    spec = str(spec).strip()
    if spec == "line":
        return line_reference()
    if spec == "circle":
        return circle_reference()
    if spec.lower().endswith(".json") or os.path.exists(spec):
        return load_reference(spec, method=method, span=span)
    raise ReferenceFileError(
        f"unknown reference {spec!r}{suggest(spec, ('line', 'circle'))} "
        "(expected 'line', 'circle' or a path to a .json reference file)"
    )
