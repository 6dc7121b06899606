"""The whole ADRC controller as one discrete step: ``ctrl_step(state, y, r) -> (u, state)``.

:func:`discretise` takes an :class:`~.adrc.ADRCLoop` (its ESO, gains and b0) and a sample
period T and returns a :class:`DiscreteController`.  One call of its step at sample k:

1. estimate ``ẑ`` from the observer state and y[k] (:func:`~.discrete.observer_estimate`:
   ``ẑ = z`` in the predictive form, corrected by y[k] in the current form);
2. control law of the continuous loop on ``ẑ``:
   ``u0 = k_1 (r − ẑ_1) − k_2 ẑ_2 − … − k_ρ ẑ_ρ``, ``u_c = (u0 − ẑ_(ρ+1)) / b0``;
3. optional limits: saturation ``u_min ≤ u ≤ u_max``, then the rate limit
   ``|u − u_prev| ≤ rate_limit · T`` (``u_prev``: the previous limited command);
4. computation delay of N samples (``delay_samples``): the command computed at k is the
   output at k + N (the first N outputs are 0);
5. observer update with the input applied at this sample (the limited, delayed command:
   the ESO's anti-windup; ``anti_windup=False`` feeds the raw ``u_c`` instead, the naive
   implementation whose observer winds up under saturation).

The state vector is ``(z_1 … z_n, history)``: the observer state and, when a rate limit or a
delay is set, the last ``max(N, 1)`` limited commands (oldest first).  The step is built with
the same sums as :mod:`.discrete`, in a fixed order, so the generated C
(:mod:`.codegen_c`) computes it to the last bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, layout
from dmeda_ctrl.options import require_bool, require_finite, require_int, require_positive

from .adrc import ADRCLoop
from .discrete import DiscreteESO, discretise_eso, observer_advance, observer_estimate

__all__ = ["DiscreteController", "ControllerOptions", "discretise", "run_step", "MAX_DELAY_SAMPLES"]

#: Largest computation delay :func:`discretise` accepts (samples).
MAX_DELAY_SAMPLES = 64


@dataclass(frozen=True)
class ControllerOptions:
    """Limits, delay and anti-windup of a :class:`DiscreteController`.

    Attributes
    ----------
    u_min, u_max : float or None
        Saturation of the command (None: unlimited on that side).
    rate_limit : float or None
        Largest ``|du/dt|`` [units of u per second] (None: unlimited).
    anti_windup : bool
        Feed the observer the applied (limited, delayed) input (True) or the raw command.
    delay_samples : int
        Computation delay N ≥ 0 [samples].
    """

    u_min: float | None = None
    u_max: float | None = None
    rate_limit: float | None = None
    anti_windup: bool = True
    delay_samples: int = 0

    def __post_init__(self) -> None:
        for name in ("u_min", "u_max"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, require_finite(name, value, ModelError))
        if self.u_min is not None and self.u_max is not None and not self.u_min < self.u_max:
            raise ModelError(f"u_min = {self.u_min:g} must be below u_max = {self.u_max:g}")
        if self.rate_limit is not None:
            object.__setattr__(
                self, "rate_limit", require_positive("rate_limit", self.rate_limit, ModelError)
            )
        object.__setattr__(self, "anti_windup", require_bool("anti_windup", self.anti_windup, ModelError))
        delay = require_int("delay_samples", self.delay_samples, 0, MAX_DELAY_SAMPLES, ModelError)
        object.__setattr__(self, "delay_samples", delay)

    @property
    def history(self) -> int:
        """Number of past commands kept in the state."""
        if self.delay_samples > 0:
            return self.delay_samples
        return 1 if self.rate_limit is not None else 0


@dataclass(frozen=True, eq=False)
class DiscreteController:
    """A sampled ADRC controller (:func:`discretise`).

    Attributes
    ----------
    ctrl_step : casadi.Function
        ``ctrl_step(state, y, r) -> (u, state_next)`` (y, r, u scalars).
    observer : DiscreteESO
        The discrete observer.
    gains : tuple of float
        ``(k_1, …, k_ρ)`` of the control law.
    b0 : float
        Input gain.
    options : ControllerOptions
        Limits, delay, anti-windup.
    states : Layout
        Names of the state vector (groups ``observer`` and, if any, ``history``).
    initial_state : ndarray
        The state ``ctrl_init`` writes (zeros unless given to :func:`discretise`).
    output, control_input, reference : str
        Names of y, u and r (from the loop).
    """

    ctrl_step: ca.Function
    observer: DiscreteESO
    gains: tuple[float, ...]
    b0: float
    options: ControllerOptions
    states: Layout
    initial_state: np.ndarray
    output: str
    control_input: str
    reference: str

    @property
    def period(self) -> float:
        """Sample period T [s]."""
        return self.observer.period

    @property
    def n_state(self) -> int:
        """Length of the state vector."""
        return self.states.size

    def state_from_observer(self, z: Any) -> np.ndarray:
        """A controller state with observer state *z* and an empty command history.

        Parameters
        ----------
        z : array_like (n,)
            Observer state.

        Returns
        -------
        ndarray
            The full controller state vector (length :attr:`n_state`).
        """
        zv = np.asarray(z, dtype=float).ravel()
        if zv.size != self.observer.order:
            raise ModelError(f"observer state needs {self.observer.order} entries, got {zv.size}")
        return np.concatenate([zv, np.zeros(self.n_state - zv.size)])

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The controller as a discrete linear system (for sampled-data analysis).

        ``s[k+1] = A s[k] + B [y[k]; r[k]]``, ``u[k] = C s[k] + D [y[k]; r[k]]``: the
        Jacobians of :attr:`ctrl_step` (CasADi AD), exact for a controller without limits
        (the delay is linear).

        Returns
        -------
        (ndarray, ndarray, ndarray, ndarray)
            A (n×n), B (n×2), C (1×n), D (1×2).

        Raises
        ------
        ModelError
            The controller has a saturation or a rate limit (piecewise linear).
        """
        o = self.options
        if o.u_min is not None or o.u_max is not None or o.rate_limit is not None:
            raise ModelError("state_space needs a controller without saturation or rate limit")
        s, y, r = ca.SX.sym("s", self.n_state), ca.SX.sym("y"), ca.SX.sym("r")
        u, nxt = self.ctrl_step(s, y, r)
        w = ca.vertcat(y, r)
        jac = ca.Function(
            "ctrl_jac",
            [s, y, r],
            [ca.jacobian(nxt, s), ca.jacobian(nxt, w), ca.jacobian(u, s), ca.jacobian(u, w)],
        )
        zero = np.zeros(self.n_state)
        A, B, C, D = (np.asarray(m, dtype=float) for m in jac(zero, 0.0, 0.0))
        return A, B, C, D

    def describe(self) -> list[str]:
        """Lines describing the design (the generated header's comment).

        Returns
        -------
        list of str
            Plain text lines: the design, gains and limits.
        """
        obs, o = self.observer, self.options
        limits = ", ".join(
            f"{k} = {v:g}"
            for k, v in (("u_min", o.u_min), ("u_max", o.u_max), ("rate_limit", o.rate_limit))
            if v is not None
        )
        return [
            f"ADRC, ESO order {obs.order}, {obs.method} discretisation, {obs.form} form, period {obs.period!r} s;",
            f"control gains {', '.join(f'{g:.6g}' for g in self.gains)}, b0 = {self.b0:g};",
            f"limits: {limits or 'none'}; anti-windup: {'on' if o.anti_windup else 'off'}; "
            f"delay: {o.delay_samples} samples.",
            f"y = {self.output}, r = {self.reference}, u = {self.control_input}.",
        ]

    def run(self, y: Any, r: Any, state: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Step the controller over given measurement and set-point sequences.

        Parameters
        ----------
        y, r : array_like (K,)
            Measurements and set-points per sample.
        state : array_like, optional
            Initial state (default :attr:`initial_state`).

        Returns
        -------
        (ndarray, ndarray)
            Commands u (K,) and the states (K + 1, n_state), the first being the initial one.
        """
        u, states = run_step(self.ctrl_step, self.initial_state if state is None else state, y, r)
        return u.ravel(), states


def run_step(step: ca.Function, state: Any, y: Any, r: Any) -> tuple[np.ndarray, np.ndarray]:
    """Iterate a ``ctrl_step(state, y, r) -> (u, state_next)`` Function over sequences.

    Parameters
    ----------
    step : casadi.Function
        The step.
    state : array_like
        Initial state.
    y, r : array_like (K,) or (K, n)
        Measurements and set-points, one row per sample.

    Returns
    -------
    (ndarray, ndarray)
        Commands (K, n_u) and the states (K + 1, n_state).

    Raises
    ------
    ModelError
        Sequences of different or zero length, or of the wrong width.
    """
    ny, nr = step.numel_in(1), step.numel_in(2)
    yv = np.asarray(y, dtype=float).reshape(-1, ny) if np.size(y) % ny == 0 else None
    rv = np.asarray(r, dtype=float).reshape(-1, nr) if np.size(r) % nr == 0 else None
    if yv is None or rv is None or yv.shape[0] != rv.shape[0] or yv.shape[0] == 0:
        raise ModelError(
            f"y and r need the same nonzero length (rows of {ny} and {nr}), got {np.shape(y)} and {np.shape(r)}"
        )
    s0 = np.asarray(state, dtype=float).ravel()
    run = step.mapaccum("ctrl_run", yv.shape[0], [0], [1])
    u, states = run(s0, yv.T, rv.T)
    return np.asarray(u, dtype=float).T, np.vstack([s0, np.asarray(states, dtype=float).T])


def _limited(u_c: Any, prev: Any, opts: ControllerOptions, period: float) -> Any:
    u = u_c
    if opts.u_min is not None:
        u = ca.fmax(u, opts.u_min)
    if opts.u_max is not None:
        u = ca.fmin(u, opts.u_max)
    if opts.rate_limit is not None:
        step = opts.rate_limit * period
        u = ca.fmin(ca.fmax(u, prev - step), prev + step)
    return u


def discretise(
    loop: ADRCLoop,
    period: float,
    method: str = "zoh",
    form: str = "predictive",
    *,
    u_min: float | None = None,
    u_max: float | None = None,
    rate_limit: float | None = None,
    anti_windup: bool = True,
    delay_samples: int = 0,
    initial_state: Any = None,
) -> DiscreteController:
    """The ADRC controller of *loop* as one discrete step at period T (see the module text).

    Parameters
    ----------
    loop : ADRCLoop
        A loop of :func:`~.adrc.adrc_controller` with a linear ESO.
    period : float
        Sample period T > 0 [s].
    method, form : str
        Observer discretisation (:func:`~.discrete.discretise_eso`).
    u_min, u_max : float, optional
        Saturation of the command.
    rate_limit : float, optional
        Largest ``|du/dt|`` [per second].
    anti_windup : bool
        Observer fed the applied input (default) rather than the raw command.
    delay_samples : int
        Computation delay N (0 … :data:`MAX_DELAY_SAMPLES`).
    initial_state : array_like, optional
        State written by ``ctrl_init`` (default zeros).

    Returns
    -------
    DiscreteController
        The step function ``ctrl_step``, its observer, gains, limits and initial state.

    Raises
    ------
    ModelError
        Not an ADRCLoop, a ``fal`` ESO, bad period/method/form/limits/delay or initial state.
    """
    if not isinstance(loop, ADRCLoop):
        raise ModelError(f"discretise needs an ADRCLoop, got {type(loop).__name__}")
    opts = ControllerOptions(u_min, u_max, rate_limit, anti_windup, delay_samples)
    obs = discretise_eso(loop.eso, period, method, form)
    n, H = obs.order, opts.history
    names = [(f"eso_z{i + 1}", "", f"discrete ESO state {i + 1} of {n}") for i in range(n)]
    obs_layout = layout("observer", names)
    parts = {"observer": obs_layout}
    if H:
        parts["history"] = layout("history", [(f"u_hist{i}", "", "past limited command") for i in range(H)])
    states = Layout.concat("state", **parts).titled("controller state")
    step = _step_function(loop, obs, opts, states)
    init = np.zeros(states.size) if initial_state is None else states.vector(base=initial_state)
    return DiscreteController(
        ctrl_step=step,
        observer=obs,
        gains=tuple(loop.gains),
        b0=loop.b0,
        options=opts,
        states=states,
        initial_state=np.asarray(init, dtype=float),
        output=loop.output,
        control_input=loop.control_input,
        reference=loop.inputs.names[0],
    )


def _step_function(loop: ADRCLoop, obs: DiscreteESO, opts: ControllerOptions, states: Layout) -> ca.Function:
    """``ctrl_step(state, y, r) -> (u, state_next)`` of :func:`discretise` (steps 1–5 of the module text)."""
    n, rho, H = obs.order, loop.relative_degree, opts.history
    s, y, r = ca.SX.sym("state", states.size), ca.SX.sym("y"), ca.SX.sym("r")
    z = [s[i] for i in range(n)]
    hist = [s[n + i] for i in range(H)]
    zhat, e = observer_estimate(z, y, obs.L, obs.form)
    k = loop.gains
    u0 = k[0] * (r - zhat[0])
    for i in range(1, rho):
        u0 = u0 - k[i] * zhat[i]
    u_c = (u0 - zhat[rho]) / loop.b0
    u_lim = _limited(u_c, hist[-1] if H else None, opts, obs.period)
    seq = [*hist, u_lim]
    u_out = seq[-(opts.delay_samples + 1)]
    z_next = observer_advance(
        z, zhat, e, u_out if opts.anti_windup else u_c, obs.Phi, obs.Gamma, obs.L, obs.form
    )
    s_next = ca.vertcat(*z_next, *seq[len(seq) - H :]) if H else ca.vertcat(*z_next)
    return ca.Function("ctrl_step", [s, y, r], [u_out, s_next], ["state", "y", "r"], ["u", "state_next"])
