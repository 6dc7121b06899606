"""Time-varying disturbance profiles: the plant's exogenous input ``w(t)``.

``w`` has the 5 entries of :data:`~dmeda_ctrl.models.plant.PLANT_DISTURBANCES`:
``(force_x, force_y, force_theta, accel_v, accel_omega)``, i.e. a generalised force
[N, N, N·m] added to the constant paper disturbance ε_d (which lives in the plant
parameter vector ``p``) and an acceleration [m/s², rad/s²] added to each velocity
channel. Profiles are *added on top* of ε_d; composing profiles with ``+`` sums them.

Every part is an exact function of ``t`` in SX — the square wave is built with
``floor``/``if_else``, not smoothed, so it jumps exactly at its edges.

Square-wave convention
----------------------
:func:`square_wave` is **symmetric, ±A**: ``+A`` during the first half of each period
after ``start``, ``−A`` during the second half, and 0 before ``start``. Its edges are
``start + k·period/2`` (k = 0, 1, ...; the edge at ``start`` is the switch-on 0 → +A).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from dmeda_ctrl.config import ROBOT_PARAMETER_LAYOUT, RobotParameters
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import require_finite, require_positive

from .plant import PLANT_DISTURBANCES

__all__ = [
    "DEFAULT_EDGE_HORIZON",
    "DISTURBANCE_SPECS",
    "DisturbancePart",
    "DisturbanceProfile",
    "DisturbanceSpec",
    "zero",
    "step",
    "square_wave",
    "sine",
    "acceleration",
    "channel_index",
    "disturbance_from_spec",
]

DEFAULT_EDGE_HORIZON = 3600.0
"""Edges of unbounded periodic parts listed by :attr:`DisturbanceProfile.edges` [s]."""
DISTURBANCE_SPECS = ("none", "constant", "square")
"""Accepted CLI strings of :func:`disturbance_from_spec`."""
_KINDS = ("step", "square", "sine", "constant")
#: Names of the 5 entries of ``w``.
_CHANNELS = PLANT_DISTURBANCES.names
#: The paper's constant disturbance ε_d: the plant parameters a ``constant=False`` spec zeroes.
_CONSTANT_DISTURBANCE = ("disturbance_x", "disturbance_y", "disturbance_theta")


def channel_index(channel: str | int) -> int:
    """Index of a channel of ``w`` given by name (or by index 0..4).

    Parameters
    ----------
    channel : str or int
        A name of :data:`~dmeda_ctrl.models.plant.PLANT_DISTURBANCES` or an index.

    Returns
    -------
    int
        The position of the channel in ``w`` (0 … 4).

    Raises
    ------
    ConfigError
        Unknown channel name (with a "did you mean" suggestion) or index out of range.
    """
    names = _CHANNELS
    if isinstance(channel, (int, np.integer)) and not isinstance(channel, bool):
        if 0 <= int(channel) < len(names):
            return int(channel)
        raise ConfigError(f"disturbance channel index {channel} out of range 0..{len(names) - 1}")
    if isinstance(channel, str) and channel in names:
        return names.index(channel)
    close = difflib.get_close_matches(str(channel), names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ConfigError(f"unknown disturbance channel {channel!r}{hint} valid: {', '.join(names)}")


@dataclass(frozen=True)
class DisturbancePart:
    """One additive term of a profile on one channel.

    Attributes
    ----------
    kind : str
        ``"step"`` (A for t ≥ time), ``"square"`` (±A, see module docstring),
        ``"sine"`` (A sin(2π f t + phase)) or ``"constant"`` (A always).
    channel : int
        Index into ``w``.
    amplitude : float
        A.
    time : float
        Step time / square-wave start [s] (unused otherwise).
    period : float
        Square-wave period [s] (unused otherwise).
    frequency_hz, phase : float
        Sine frequency [Hz] and phase [rad].
    """

    kind: str
    channel: int
    amplitude: float
    time: float = 0.0
    period: float = 0.0
    frequency_hz: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ConfigError(f"unknown disturbance part kind {self.kind!r}; valid: {', '.join(_KINDS)}")
        object.__setattr__(self, "channel", channel_index(self.channel))
        for name in ("amplitude", "time", "period", "frequency_hz", "phase"):
            object.__setattr__(self, name, require_finite(name, getattr(self, name)))
        if self.kind == "square":
            require_positive("square-wave period", self.period)

    def expr(self, t: Any) -> Any:
        """Scalar CasADi expression of this term.

        Parameters
        ----------
        t : casadi scalar or float
            Time [s] (symbolic or numeric).

        Returns
        -------
        casadi scalar
            This term of ``w`` at the symbolic time *t*.
        """
        a = self.amplitude
        if self.kind == "constant":
            return a + 0 * t
        if self.kind == "step":
            return ca.if_else(t >= self.time, a, 0.0)
        if self.kind == "sine":
            return a * ca.sin(2.0 * math.pi * self.frequency_hz * t + self.phase)
        tau = t - self.time
        phase = tau - self.period * ca.floor(tau / self.period)  # in [0, period)
        wave = ca.if_else(phase < 0.5 * self.period, a, -a)
        return ca.if_else(tau >= 0, wave, 0.0)

    def edges_until(self, t_end: float) -> tuple[float, ...]:
        """Times ≤ *t_end* at which this term jumps.

        Parameters
        ----------
        t_end : float
            Last time of interest [s].

        Returns
        -------
        tuple of float
            Sorted jump times.
        """
        if self.kind == "step":
            return (self.time,) if self.time <= t_end and self.amplitude != 0 else ()
        if self.kind != "square" or self.amplitude == 0 or t_end < self.time:
            return ()
        # + 1e-12: an edge at t_end (up to the rounding of the division) is still counted
        count = int(math.floor((t_end - self.time) / (0.5 * self.period) + 1e-12))
        return tuple(self.time + 0.5 * self.period * k for k in range(count + 1))


@dataclass(frozen=True)
class DisturbanceProfile:
    """A sum of :class:`DisturbancePart` terms producing ``w(t)`` (5,).

    Attributes
    ----------
    parts : tuple of DisturbancePart
        The additive terms (empty for :func:`zero`).
    name : str
        Human-readable description.
    """

    parts: tuple[DisturbancePart, ...] = ()
    name: str = "zero"

    def expr(self, t: Any) -> Any:
        """``w(t)`` as a CasADi expression (5,).

        Parameters
        ----------
        t : casadi scalar or float
            Time [s] (symbolic or numeric).

        Returns
        -------
        casadi expression (5,)
            MX when *t* is MX, else SX.
        """
        terms: list[Any] = [ca.SX(0.0) if not isinstance(t, ca.MX) else ca.MX(0.0) for _ in _CHANNELS]
        for part in self.parts:
            terms[part.channel] = terms[part.channel] + part.expr(t)
        return ca.vertcat(*terms)

    @cached_property
    def function(self) -> ca.Function:
        """``disturbance(t) -> w[5]`` (SX, named input ``t`` and output ``w``)."""
        t = ca.SX.sym("t")
        return ca.Function("disturbance", [t], [self.expr(t)], ["t"], ["w"])

    def evaluate(self, t: float) -> np.ndarray:
        """``w(t)`` as an array.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        ndarray (5,)
            The five channels of ``w`` at *t* (``force_x``, ``force_y``, ``force_theta``,
            ``accel_v``, ``accel_omega``).
        """
        return np.asarray(self.function(float(t)), dtype=float).ravel()

    def sample(self, times: ArrayLike) -> np.ndarray:
        """``w`` at many times.

        Parameters
        ----------
        times : array_like (N,)
            Times [s].

        Returns
        -------
        ndarray (N, 5)
            One row per time, the channels of ``w`` as columns.
        """
        times = np.atleast_1d(np.asarray(times, dtype=float)).ravel()
        if times.size == 0:
            return np.zeros((0, len(_CHANNELS)))
        return np.asarray(self.function.map(times.size)(times.reshape(1, -1)), dtype=float).T

    def edges_until(self, t_end: float) -> tuple[float, ...]:
        """Sorted distinct times ≤ *t_end* where the profile jumps.

        Parameters
        ----------
        t_end : float
            Last time of interest [s].

        Returns
        -------
        tuple of float
            The jump times a fixed-step integrator must not step across.
        """
        out = sorted({e for part in self.parts for e in part.edges_until(t_end)})
        return tuple(out)

    @property
    def edges(self) -> tuple[float, ...]:
        """Jump times up to :data:`DEFAULT_EDGE_HORIZON` (use :meth:`edges_until` beyond)."""
        return self.edges_until(DEFAULT_EDGE_HORIZON)

    @property
    def is_zero(self) -> bool:
        """True when the profile has no non-zero term."""
        return all(p.amplitude == 0 for p in self.parts)

    def __add__(self, other: DisturbanceProfile) -> DisturbanceProfile:
        if not isinstance(other, DisturbanceProfile):
            return NotImplemented
        names = [n for n in (self.name, other.name) if n != "zero"]
        return DisturbanceProfile(self.parts + other.parts, " + ".join(names) or "zero")

    def __radd__(self, other: object) -> DisturbanceProfile:
        if other == 0:  # allows sum(profiles)
            return self
        return NotImplemented


def zero() -> DisturbanceProfile:
    """The zero profile ``w(t) = 0``.

    Returns
    -------
    DisturbanceProfile
        The profile without any term.

    See Also
    --------
    step : A step on one channel.
    square_wave : A square wave on one channel.
    sine : A sinusoid on one channel.
    acceleration : A constant added acceleration.
    disturbance_from_spec : The named disturbances of the closed loop.
    """
    return DisturbanceProfile()


def _single(part: DisturbancePart, name: str) -> DisturbanceProfile:
    return DisturbanceProfile((part,), name)


def step(amplitude: float, time: float, channel: str | int) -> DisturbanceProfile:
    """Step of *amplitude* on *channel* switching on at *time* (value A for t ≥ time).

    Parameters
    ----------
    amplitude : float
        A (units of the channel).
    time : float
        Switch-on time [s].
    channel : str or int
        Channel of ``w`` (see :func:`channel_index`).

    Returns
    -------
    DisturbanceProfile
        A profile of one term (combine profiles with ``+``).

    See Also
    --------
    zero : No disturbance.
    square_wave : A square wave on one channel.
    sine : A sinusoid on one channel.
    acceleration : A constant added acceleration.
    disturbance_from_spec : The named disturbances of the closed loop.
    """
    part = DisturbancePart("step", channel_index(channel), amplitude, time=time)
    return _single(part, f"step({part.amplitude:g} at {part.time:g} s on {_CHANNELS[part.channel]})")


def square_wave(
    amplitude: float = 10.0, period: float = 100.0, channel: str | int = "accel_v", start: float = 0.0
) -> DisturbanceProfile:
    """Symmetric square wave ±*amplitude* with *period* [s] on *channel* from *start*.

    ``+A`` for ``(t − start) mod period < period/2``, ``−A`` otherwise, 0 before *start*.
    The default is the paper's Fig. 10 test: 10 m/s² on the v channel, period 100 s.

    Parameters
    ----------
    amplitude : float
        A (units of the channel).
    period : float
        Period [s] (> 0).
    channel : str or int
        Channel of ``w`` (see :func:`channel_index`).
    start : float
        Switch-on time [s].

    Returns
    -------
    DisturbanceProfile
        A profile of one term (combine profiles with ``+``).

    See Also
    --------
    zero : No disturbance.
    step : A step on one channel.
    sine : A sinusoid on one channel.
    acceleration : A constant added acceleration.
    disturbance_from_spec : The named disturbances of the closed loop.
    """
    part = DisturbancePart("square", channel_index(channel), amplitude, time=start, period=period)
    return _single(part, f"square(±{part.amplitude:g}, {part.period:g} s on {_CHANNELS[part.channel]})")


def sine(amplitude: float, frequency_hz: float, channel: str | int, phase: float = 0.0) -> DisturbanceProfile:
    """Sinusoid ``A sin(2π f t + phase)`` on *channel*.

    Parameters
    ----------
    amplitude : float
        A (units of the channel).
    frequency_hz : float
        f [Hz].
    channel : str or int
        Channel of ``w`` (see :func:`channel_index`).
    phase : float
        Phase [rad].

    Returns
    -------
    DisturbanceProfile
        A profile of one term (combine profiles with ``+``).

    See Also
    --------
    zero : No disturbance.
    step : A step on one channel.
    square_wave : A square wave on one channel.
    acceleration : A constant added acceleration.
    disturbance_from_spec : The named disturbances of the closed loop.
    """
    part = DisturbancePart("sine", channel_index(channel), amplitude, frequency_hz=frequency_hz, phase=phase)
    return _single(part, f"sine({part.amplitude:g}, {part.frequency_hz:g} Hz on {_CHANNELS[part.channel]})")


def acceleration(value: float, channel: str | int = "accel_v") -> DisturbanceProfile:
    """Constant added term *value* on *channel* (an acceleration on accel_v/accel_omega).

    Parameters
    ----------
    value : float
        The constant (units of the channel).
    channel : str or int
        Channel of ``w`` (see :func:`channel_index`).

    Returns
    -------
    DisturbanceProfile
        A profile of one term (combine profiles with ``+``).

    See Also
    --------
    zero : No disturbance.
    step : A step on one channel.
    square_wave : A square wave on one channel.
    sine : A sinusoid on one channel.
    disturbance_from_spec : The named disturbances of the closed loop.
    """
    part = DisturbancePart("constant", channel_index(channel), require_finite("value", value))
    return _single(part, f"constant({part.amplitude:g} on {_CHANNELS[part.channel]})")


@dataclass(frozen=True)
class DisturbanceSpec:
    """What a CLI ``--disturbance`` string means.

    Attributes
    ----------
    name : str
        The spec string (``"none"``, ``"constant"``, ``"square"``).
    profile : DisturbanceProfile
        Exogenous input ``w(t)`` added on top.
    constant : bool
        Whether the paper's constant ε_d of :class:`RobotParameters` acts; when False the
        closed loop must set the ``disturbance_*`` entries of ``p`` to 0
        (see :meth:`parameter_vector`).
    """

    name: str
    profile: DisturbanceProfile
    constant: bool

    def parameter_vector(self, params: RobotParameters | None = None) -> np.ndarray:
        """Plant ``p`` of *params* with ε_d zeroed unless :attr:`constant`.

        Parameters
        ----------
        params : RobotParameters, optional
            Default: the paper's parameters.

        Returns
        -------
        ndarray
            In the order of :data:`~dmeda_ctrl.config.ROBOT_PARAMETER_LAYOUT`.
        """
        params = params or RobotParameters()
        p = np.asarray(params.as_vector(), dtype=float)
        if not self.constant:
            p = ROBOT_PARAMETER_LAYOUT.vector(dict.fromkeys(_CONSTANT_DISTURBANCE, 0.0), base=p)
        return p


def disturbance_from_spec(spec: str) -> DisturbanceSpec:
    """Map the CLI strings ``none | constant | square`` to a :class:`DisturbanceSpec`.

    ``none``: no ε_d and zero profile; ``constant``: the paper's ε_d; ``square``: ε_d plus
    :func:`square_wave` (±10 m/s², period 100 s) on ``accel_v``.

    Parameters
    ----------
    spec : str
        One of :data:`DISTURBANCE_SPECS` (case and surrounding space ignored).

    Returns
    -------
    DisturbanceSpec
        The disturbance the closed loop adds to the plant.

    Raises
    ------
    ConfigError
        Unknown spec (with a "did you mean").
    """
    key = str(spec).strip().lower()
    if key == "none":
        return DisturbanceSpec("none", zero(), False)
    if key == "constant":
        return DisturbanceSpec("constant", zero(), True)
    if key == "square":
        return DisturbanceSpec("square", square_wave(), True)
    close = difflib.get_close_matches(key, DISTURBANCE_SPECS, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ConfigError(f"unknown disturbance {spec!r}{hint} valid: {', '.join(DISTURBANCE_SPECS)}")
