"""Sampled-data analysis of the robot's DME-DA (``dmeda analyse loop --period T``, the robot).

The continuous analysis (:func:`~.loops.loop_analysis`) breaks the robot's velocity loops at
the plant input, one channel at a time.  :func:`analyse_sampled_robot_loop` does the same for
the sampled loop, per sample k (period T):

* the plant of the error loop (:func:`~.error_models.tracking_error_loop`: the velocities, and
  with ``outer_loop`` the robot-frame errors), linearised at the steady state on the straight
  line (or the arc) and driven through a zero-order hold: ``x[k+1] = Φ x[k] + Γ τ_p[k]``;
* the discrete DME-DA (:func:`~dmeda_ctrl.models.discrete_robot.discretise_dme_da`: the two
  discrete ESO channels, the DME-DA law, optional computation delay) linearised at the same
  point: ``s[k+1] = A_c s + B_y x``, ``τ_c[k] = C_c s + D_y x`` — without ``outer_loop`` the
  kinematic law open (the velocity command the reference's), the pose frozen, as the
  continuous default; with it the measured pose is the one whose frame errors are ``e``
  (the error coordinates are time-invariant along the reference).

The loop closes with ``τ_p = τ_c``; channel i is broken with the other closed,
``L_i(z) = −e_iᵀ C (zI − A − B P_i C)⁻¹ B e_i`` as in the continuous analysis, in
acceleration coordinates (``a = M̄⁻¹B̄ τ``, default) or in torques.  Its margins, peaks and
bandwidths are :func:`~.sampled_loop.discrete_channel`'s (python-control on the exact bilinear
image of ``L``); the poles are z-plane poles with their s-plane images ``ln(z)/T``.  The JSON
has the continuous analysis's keys, plus ``closed_loop_poles_z`` and ``sampling``; as T → 0
the margins tend to the continuous ones (the tests: 0.05° at T = 1e-5 s).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.robot_loops import pose_from_errors

from .error_models import tracking_error_loop
from .loops import _CHANNELS, ChannelLoop, _channel_named, _eso_json
from .sampled_loop import SampledPoles, _nyquist_grid, _outside_notes, _verdict, discrete_channel
from .sampled_margins import zoh_matrices

__all__ = ["SampledRobotLoop", "SampledRobotAnalysis", "sampled_robot_loop", "analyse_sampled_robot_loop"]


@dataclass(frozen=True, eq=False)
class SampledRobotLoop:
    """The robot's sampled loop cut at the plant input (:func:`sampled_robot_loop`).

    Attributes
    ----------
    period : float
        T [s].
    A, B, C : ndarray
        The loop ``ξ[k+1] = A ξ + B u_p``, ``u_c = C ξ`` in the cut coordinates (closes with
        ``u_p = u_c``); ``ξ`` = plant states, then controller states.
    Phi, Gamma : ndarray
        The ZOH plant (torque input).
    Ac, By, Cc, Dy : ndarray
        The linearised discrete controller (input: the plant state).
    state_names : tuple of str
        Names of ``ξ``.
    controller : DiscreteDmeDa
        The discrete controller.
    """

    period: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Ac: np.ndarray
    By: np.ndarray
    Cc: np.ndarray
    Dy: np.ndarray
    state_names: tuple[str, ...]
    controller: Any

    def channel_matrices(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C)`` of ``L_i``: channel *i* broken, the other closed.

        Parameters
        ----------
        i : int
            The channel.

        Returns
        -------
        (ndarray, ndarray, ndarray)
            ``A + B P_i C`` (n_ξ, n_ξ), ``B e_i`` (n_ξ, 1) and ``−e_iᵀ C`` (1, n_ξ): the state space
            of ``L_i(z)`` (negative feedback), *i* indexing the cut channels.
        """
        n = self.B.shape[1]
        e = np.zeros((n, 1))
        e[i, 0] = 1.0
        P = np.eye(n) - e @ e.T
        return self.A + self.B @ P @ self.C, self.B @ e, -(e.T @ self.C)


def _plant_rows(el: Any) -> np.ndarray:
    """Indices of the plant states of the error loop: all but the ESO's (errors, velocities)."""
    eso = el.states.slice("eso")
    return np.array([i for i in range(el.states.size) if not eso.start <= i < eso.stop])


def _plant(el: Any, rows: np.ndarray, tau0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous plant (the error-loop rows *rows*) at the steady state, torque input."""
    x, tau = el.states.sym(), ca.SX.sym("tau", 2)
    xdot = el.open_f(x, tau, ca.DM.zeros(5))[0]
    jac = ca.Function("robot_plant_jac", [x, tau], [ca.jacobian(xdot, x), ca.jacobian(xdot, tau)])
    Jx, Jt = (np.asarray(ca.densify(m), dtype=float) for m in jac(el.x0, tau0))
    if np.abs(Jx[rows, el.states.slice("eso")]).max() > 0:  # pragma: no cover - structural
        raise AnalysisError("the plant rows of the error loop depend on the observer")
    return Jx[np.ix_(rows, rows)], Jt[rows, :]


def _controller(ctrl: Any, el: Any, outer_loop: bool, tau0: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(Ac, By, Cc, Dy)`` of the discrete controller at the steady state (input: the plant state)."""
    ref = ca.DM([0.0, 0.0, el.heading, el.v_ref, el.omega_ref, 0.0, 0.0])
    s = ca.SX.sym("s", ctrl.n_state)
    xp = ca.SX.sym("xp", 5 if outer_loop else 2)
    if outer_loop:
        y = ca.vertcat(pose_from_errors(xp[0:3], ref), xp[3:5])
    else:
        y = ca.vertcat(ref[0:3], xp)
    u, s_next = ctrl.ctrl_step(s, y, ref)
    jac = ca.Function(
        "robot_controller_jac",
        [s, xp],
        [ca.jacobian(s_next, s), ca.jacobian(s_next, xp), ca.jacobian(u, s), ca.jacobian(u, xp)],
    )
    s0 = np.concatenate([el.states.part(el.x0, "eso"), np.tile(tau0, ctrl.delay_samples)])
    x0 = el.x0[_plant_rows(el)]
    return tuple(np.asarray(ca.densify(m), dtype=float) for m in jac(s0, x0))


def sampled_robot_loop(
    period: float,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
    *,
    config: Config | None = None,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    heading: float = 0.0,
    eso: ESOGains | None = None,
    outer_loop: bool = False,
    coordinates: str = "acceleration",
) -> SampledRobotLoop:
    """Build the robot's sampled loop (see the module text).

    Parameters
    ----------
    period : float
        T > 0 [s].
    method, form : str
        ESO discretisation.
    delay_samples : int
        Computation delay N.
    config : Config, optional
        Robot and gains (default configuration).
    v_ref, omega_ref, heading : float
        Operating point (straight line by default).
    eso : ESOGains, optional
        Observer gains (default ``config.eso``; linear only).
    outer_loop : bool
        Keep the kinematic loop closed.
    coordinates : {"acceleration", "torque"}
        Where to cut.

    Returns
    -------
    SampledRobotLoop
        The cut loop's matrices at the operating point (acceleration or torque coordinates), the
        ZOH plant, the linearised controller, the state names and the discrete controller.

    Raises
    ------
    AnalysisError
        Unknown coordinates.
    ModelError
        A ``fal`` ESO, bad period, method, form or delay.
    """
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da

    if coordinates not in _CHANNELS:
        raise AnalysisError(f"coordinates must be one of {sorted(_CHANNELS)}, got {coordinates!r}")
    cfg = config or default_config()
    if eso is not None:
        cfg = dataclasses.replace(cfg, eso=eso)
    el = tracking_error_loop(cfg, v_ref, omega_ref, heading, cfg.eso, outer_loop=outer_loop)
    ctrl = discretise_dme_da(
        period, method, form, config=cfg, delay_samples=delay_samples, kinematic_law=outer_loop
    )
    open_f = el.open_f
    if open_f is None:  # pragma: no cover - tracking_error_loop always builds it
        raise AnalysisError("the error loop has no open form to cut")
    tau0 = np.asarray(open_f(el.x0, ca.DM.zeros(2), ca.DM.zeros(5))[1], dtype=float).ravel()
    rows = _plant_rows(el)
    Ap, Bp = _plant(el, rows, tau0)
    Phi, Gamma = zoh_matrices(Ap, Bp, ctrl.period)
    Ac, By, Cc, Dy = _controller(ctrl, el, outer_loop, tau0)
    nx, ns = Phi.shape[0], Ac.shape[0]
    A = np.block([[Phi, np.zeros((nx, ns))], [By, Ac]])
    B = np.vstack([Gamma, np.zeros((ns, 2))])
    C = np.hstack([Dy, Cc])
    if coordinates == "acceleration":
        M = np.asarray(el.input_matrix, dtype=float)
        B, C = B @ np.linalg.inv(M), M @ C
    names = (*(el.state_names[k] for k in rows), *ctrl.states.names)
    return SampledRobotLoop(ctrl.period, A, B, C, Phi, Gamma, Ac, By, Cc, Dy, tuple(names), ctrl)


@dataclass(frozen=True)
class SampledRobotAnalysis(SampledPoles):
    """Margins and poles of the robot's sampled loop (:func:`analyse_sampled_robot_loop`).

    Attributes
    ----------
    period : float
        T [s].
    method, form : str
        ESO discretisation.
    delay_samples : int
        Computation delay N.
    verdict, reason : str
        ``"stable"``, ``"marginal"`` or ``"unstable"`` (pole moduli) and why.
    poles_z : ndarray of complex
        Closed-loop z-plane poles, by decreasing modulus.
    channels : tuple of ChannelLoop
        One per cut channel (``L`` discrete, ``dt = T``).
    coordinates : str
        ``"acceleration"`` or ``"torque"``.
    outer_loop : bool
        Whether the kinematic loop is closed.
    eso : ESOGains
        Observer gains.
    v_ref, omega_ref : float
        Operating point.
    observer_poles_z : ndarray of complex
        Error poles of one discrete ESO channel.
    observer_stable : bool
        Exact Schur–Cohn test of the observer.
    state_names : tuple of str
        Plant and controller states.
    notes : tuple of str
        Remarks.
    """

    period: float
    method: str
    form: str
    delay_samples: int
    verdict: str
    reason: str
    poles_z: np.ndarray
    channels: tuple[ChannelLoop, ...]
    coordinates: str
    outer_loop: bool
    eso: ESOGains
    v_ref: float
    omega_ref: float
    observer_poles_z: np.ndarray
    observer_stable: bool
    state_names: tuple[str, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    def channel(self, name: str) -> ChannelLoop:
        """The loop of one channel by name.

        Parameters
        ----------
        name : str
            ``"v"``, ``"omega"``, ``"tau_r"`` or ``"tau_l"``.

        Returns
        -------
        ChannelLoop
            The discrete loop ``L`` of channel *name* (``dt = T``) and its margins.
        """
        return _channel_named(self.channels, name)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: the keys of the continuous robot analysis, plus ``closed_loop_poles_z`` and ``sampling``.

        Returns
        -------
        dict
            JSON-ready (plain floats and lists): stability, poles (s-plane, ``None`` real part for
            z = 0, and z-plane), the operating point, ESO gains, states, the channels' margins,
            ``sampling`` (period [s], discretisation, Nyquist [rad/s], observer poles) and notes.
        """
        s = self.poles_s
        fin = np.isfinite(s.real)
        return {
            "stable": self.stable,
            "verdict": self.verdict,
            "reason": self.reason,
            "closed_loop_poles": [[float(p.real) if f else None, float(p.imag)] for p, f in zip(s, fin)],
            "closed_loop_poles_z": [[float(p.real), float(p.imag)] for p in self.poles_z],
            "coordinates": self.coordinates,
            "outer_loop": self.outer_loop,
            "eso": _eso_json(self.eso),
            "v_ref": self.v_ref,
            "omega_ref": self.omega_ref,
            "states": list(self.state_names),
            "channels": {c.channel: c.to_dict() for c in self.channels},
            "sampling": self.sampling_dict(),
            "notes": list(self.notes),
        }


def analyse_sampled_robot_loop(
    period: float,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
    *,
    config: Config | None = None,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    eso: ESOGains | None = None,
    outer_loop: bool = False,
    coordinates: str = "acceleration",
    omega: np.ndarray | None = None,
) -> SampledRobotAnalysis:
    """Poles, verdict and per-channel margins of the robot's sampled loop (see the module text).

    Parameters
    ----------
    period : float
        T > 0 [s].
    method, form : str
        ESO discretisation.
    delay_samples : int
        Computation delay N ≥ 0.
    config : Config, optional
        Robot and gains.
    v_ref, omega_ref : float
        Operating point.
    eso : ESOGains, optional
        Observer gains (default ``config.eso``).
    outer_loop : bool
        Keep the kinematic loop closed.
    coordinates : {"acceleration", "torque"}
        Where to cut.
    omega : ndarray, optional
        Grid of the peaks [rad/s] within (0, π/T] (default 3000 log-spaced points from
        ``min(1e-3, 1e-6 π/T)`` to π/T).

    Returns
    -------
    SampledRobotAnalysis
        An unstable loop (an Euler ESO beyond ω_o T = 2) is a result, not an error.

    Raises
    ------
    AnalysisError
        Unknown coordinates, a grid beyond Nyquist.
    ModelError
        A ``fal`` ESO, bad period, method, form or delay.

    Examples
    --------
    >>> from dmeda_ctrl.analysis.sampled_robot import analyse_sampled_robot_loop
    >>> res = analyse_sampled_robot_loop(1e-3)
    >>> [c.channel for c in res.channels], res.stable
    (['v', 'omega'], True)
    """
    sl = sampled_robot_loop(
        period,
        method,
        form,
        delay_samples,
        config=config,
        v_ref=v_ref,
        omega_ref=omega_ref,
        eso=eso,
        outer_loop=outer_loop,
        coordinates=coordinates,
    )
    T = sl.period
    grid = _nyquist_grid(T, omega)
    verdict, reason, poles = _verdict(sl.A + sl.B @ sl.C, sl.state_names, T)
    chans = tuple(
        discrete_channel(name, T, *sl.channel_matrices(i), grid)
        for i, name in enumerate(_CHANNELS[coordinates])
    )
    obs = sl.controller.observer
    notes = (
        []
        if obs.is_stable
        else [f"the {obs.method} ESO is unstable (pole modulus {obs.spectral_radius:.4g})"]
    )
    notes.extend(_outside_notes(chans))
    return SampledRobotAnalysis(
        period=T,
        method=obs.method,
        form=obs.form,
        delay_samples=sl.controller.delay_samples,
        verdict=verdict,
        reason=reason,
        poles_z=poles,
        channels=chans,
        coordinates=coordinates,
        outer_loop=bool(outer_loop),
        eso=sl.controller.config.eso,
        v_ref=float(v_ref),
        omega_ref=float(omega_ref),
        observer_poles_z=obs.poles(),
        observer_stable=bool(obs.is_stable),
        state_names=sl.state_names,
        notes=tuple(notes),
    )
