"""Sampled-data analysis of an ADRC loop (``dmeda analyse loop --model … --period T``).

The loop of :func:`analyse_sampled_loop`, per sample k (period T):

* the plant, linearised at the operating point (``ẋ = A_p x + B_p u``, ``y = C_p x``), driven
  through a zero-order hold: ``x[k+1] = Φ x[k] + Γ u[k]`` (``Φ = e^(A_p T)``,
  ``Γ = ∫_0^T e^(A_p s) ds B_p``, one matrix exponential);
* the discrete controller of :func:`~dmeda_ctrl.models.discrete_control.discretise` (ESO
  discretised by *method*, *form*, a computation delay of N samples) as its linear
  ``state_space()``: ``s[k+1] = A s + B [y; r]``, ``u_c[k] = C s + D [y; r]``.

The loop is broken at the plant input as in the continuous analysis: ``u_p[k]`` drives the
plant; the controller, its observer included, runs on its own command (the observer is on the
controller's side of the break), computes ``u_c[k]``, and ``L(z) = −u_c/u_p`` (negative
feedback, closing with ``u_p = u_c``).  Its frequency response
``L(e^(jωT))`` runs up to the Nyquist frequency ``π/T``.

Margins: :attr:`~.loops.ChannelLoop.L` is a python-control ``StateSpace`` with ``dt = T``.
python-control's discrete margins work on the polynomial in z, whose roots cluster at z = 1
when ω T ≪ 1 (at T = 1e-5 s it returns a phase margin of 0.0006° for the cart-pole's 75.5°);
so the margins are python-control's on the exact bilinear image of L (``w = (2/T)(z − 1)/(z + 1)``
maps the unit circle onto the imaginary axis, ``L_w(jν) = L(e^(jωT))`` with
``ν = (2/T) tan(ωT/2)``: gains and phases are the same, the frequencies are mapped back).
:func:`~.sampled_margins.unit_circle_margins` evaluates ``L(e^(jωT))`` directly from the plant and controller
blocks (no python-control, no bilinear map) and finds the crossovers by root finding: the
independent check (they agree to 1e-9).

Closed-loop poles are z-plane poles (``closed_loop_poles_z``) and their s-plane equivalents
``s = ln(z)/T`` (``closed_loop_poles``, principal branch; a pole at z = 0 has
``Re s = −∞``, written ``null``): stable when every ``|z| < 1``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import ModelLoop

from .loop_channels import ChannelLoop, _crossing_bandwidth, _reduce, peak_gain, rhp_pole_count
from .sampled_margins import discrete_margins, w_plane, zoh_matrices

__all__ = [
    "SampledLoop",
    "SampledLoopAnalysis",
    "SampledPoles",
    "sampled_loop",
    "analyse_sampled_loop",
    "discrete_channel",
]

#: A pole counts as on the unit circle when ``|ln|z|/T|`` is below this times ``max(1, max|s|)``.
_POLE_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class SampledLoop:
    """The blocks of a sampled loop broken at the plant input (:func:`sampled_loop`).

    Attributes
    ----------
    period : float
        T [s].
    Phi, Gamma, Cp : ndarray
        ZOH plant (nx×nx, nx×1) and its output row (1×nx).
    Ac, By, Cc, Dy : ndarray
        The controller: ``s+ = Ac s + By y``, ``u_c = Cc s + Dy y`` (the set-point held at its
        operating value; the observer is fed the controller's own command, not the signal at
        the break, so the controller has no input from ``u_p``).
    Ap, Bp : ndarray
        The continuous plant (for comparisons).
    state_names : tuple of str
        Plant states, then controller states.
    controller : DiscreteController
        The discrete controller.
    """

    period: float
    Phi: np.ndarray
    Gamma: np.ndarray
    Cp: np.ndarray
    Ac: np.ndarray
    By: np.ndarray
    Cc: np.ndarray
    Dy: np.ndarray
    Ap: np.ndarray
    Bp: np.ndarray
    state_names: tuple[str, ...]
    controller: Any

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C)`` of ``L``: state ``(x, s)``, input u_p, output ``−u_c``.

        Returns
        -------
        (ndarray, ndarray, ndarray)
            Discrete state-space matrices of ``L`` over one period (``x[k+1] = A x[k] + B u_p[k]``).
        """
        nx, ns = self.Phi.shape[0], self.Ac.shape[0]
        A = np.block([[self.Phi, np.zeros((nx, ns))], [self.By @ self.Cp, self.Ac]])
        B = np.vstack([self.Gamma, np.zeros((ns, 1))])
        C = -np.hstack([self.Dy @ self.Cp, self.Cc])
        return A, B, C

    def closed_loop_matrix(self) -> np.ndarray:
        """State matrix of the loop closed with ``u_p = u_c``.

        Returns
        -------
        ndarray
            ``A − B C``; the sampled loop is stable iff its eigenvalues lie inside the unit
            circle.
        """
        A, B, C = self.matrices()
        return A - B @ C

    def response(self, omega: Any) -> np.ndarray:
        """``L(e^(jωT))`` from the blocks: ``−C_y(z) P(z)`` (no python-control).

        Parameters
        ----------
        omega : array_like
            Frequencies [rad/s].

        Returns
        -------
        ndarray of complex
            ``L`` at each frequency of *omega* [rad/s], same shape as *omega*.
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        z = np.exp(1j * w * self.period)[:, None, None]
        nx, ns = self.Phi.shape[0], self.Ac.shape[0]
        xp = np.linalg.solve(z * np.eye(nx) - self.Phi, np.broadcast_to(self.Gamma + 0j, (w.size, nx, 1)))
        P = (self.Cp[None] @ xp)[:, 0, 0]
        xs = np.linalg.solve(z * np.eye(ns) - self.Ac, np.broadcast_to(self.By + 0j, (w.size, ns, 1)))
        cy = (self.Cc[None] @ xs)[:, 0, 0] + self.Dy[0, 0]
        return -(cy * P)


def _plant(ml: ModelLoop) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous plant of the loop at its operating point (input at the operating command)."""
    loop = ml.loop
    plant = loop.states.group("plant")
    nx = plant.size
    x0 = np.asarray(ml.x0, dtype=float)
    u_c0 = float(np.asarray(loop.cut(x0, 0.0, ml.u0, ml.p0)[1]).ravel()[0])
    x, up = ca.SX.sym("x", nx), ca.SX.sym("u_p")
    xdot = loop.cut(ca.vertcat(x, x0[nx:]), up, ml.u0, ml.p0)[0][:nx]
    jac = ca.Function("plant_jac", [x, up], [ca.jacobian(xdot, x), ca.jacobian(xdot, up)])
    A, B = (np.asarray(m, dtype=float) for m in jac(x0[:nx], u_c0))
    C = np.zeros((1, nx))
    C[0, plant.index(loop.output)] = 1.0
    return A, B, C


def sampled_loop(
    ml: ModelLoop, period: float, method: str = "zoh", form: str = "predictive", delay_samples: int = 0
) -> SampledLoop:
    """Build the sampled loop of *ml* (see the module text).

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC (not the robot).
    period : float
        T > 0 [s].
    method, form : str
        Observer discretisation (:func:`~dmeda_ctrl.models.discrete.discretise_eso`).
    delay_samples : int
        Computation delay N.

    Returns
    -------
    SampledLoop
        The plant's zero-order-hold model ``(Φ, Γ)``, the discrete controller's matrices
        and the state names.

    Raises
    ------
    AnalysisError
        The robot.
    ModelError
        Not an ADRCLoop, a ``fal`` ESO, a bad period, method, form or delay.
    """
    from dmeda_ctrl.models.discrete_control import discretise

    if ml.is_robot or ml.loop is None:
        raise AnalysisError(
            "sampled_loop needs an ADRC loop (--model cartpole or FILE.py:FUNC); the robot's DME-DA is "
            "analysed by analysis.sampled_robot.analyse_sampled_robot_loop"
        )
    ctrl = discretise(ml.loop, period, method, form, delay_samples=delay_samples)
    Ap, Bp, Cp = _plant(ml)
    Phi, Gamma = zoh_matrices(Ap, Bp, ctrl.period)
    A, B, C, D = ctrl.state_space()
    # the observer is part of the controller: it keeps its own command u_out = C s + D w (as
    # in the continuous cut); the signal at the break reaches the plant only
    names = (*ml.loop.states.group("plant").names, *ctrl.states.names)
    return SampledLoop(
        period=ctrl.period,
        Phi=Phi,
        Gamma=Gamma,
        Cp=Cp,
        Ac=A,
        By=B[:, :1],
        Cc=C,
        Dy=D[:, :1],
        Ap=Ap,
        Bp=Bp,
        state_names=tuple(names),
        controller=ctrl,
    )


def _channel(name: str, sl: SampledLoop, omega: np.ndarray) -> ChannelLoop:
    return discrete_channel(name, sl.period, *sl.matrices(), omega)


def discrete_channel(name: str, period: float, A: Any, B: Any, C: Any, omega: np.ndarray) -> ChannelLoop:
    """The numbers of a discrete SISO loop ``L(z) = C (zI − A)⁻¹ B`` (period T, negative feedback).

    Parameters
    ----------
    name : str
        The channel.
    period : float
        T [s].
    A, B, C : array_like
        The loop (n×n, n×1, 1×n); closing it is ``u = −y``.
    omega : ndarray
        Grid of the peaks [rad/s], within (0, π/T].

    Returns
    -------
    ChannelLoop
        ``L`` (minimal realisation, ``dt = T``), margins on its bilinear image, peaks, bandwidths.
    """
    import control

    T = period
    red = _reduce(control.ss(A, B, C, np.zeros((1, 1))))
    L = control.ss(
        red.A, red.B, red.C, red.D, dt=T, inputs=[f"w_{name}"], outputs=[f"L_{name}"], name=f"L_{name}"
    )
    S = control.feedback(control.ss([], [], [], [[1.0]], dt=T), L)
    Tc = control.feedback(L, 1)
    gm, pm, wpc, wgc, delay = discrete_margins(L)

    def on_circle(sys: Any) -> Callable[[np.ndarray], np.ndarray]:
        from .frequency import evaluate

        w_sys = w_plane(sys)
        return lambda s: evaluate(w_sys, 2.0 / T * np.tan(np.imag(np.asarray(s)) * T / 2.0))

    ms, wms = peak_gain(on_circle(S), omega)
    mt, wmt = peak_gain(on_circle(Tc), omega)
    closed_ok = bool(np.all(np.abs(np.linalg.eigvals(np.asarray(Tc.A))) < 1.0)) if Tc.nstates else True
    dc = abs(complex(Tc.dcgain())) if closed_ok else math.nan
    bw = (
        _crossing_bandwidth(on_circle(Tc), omega, dc * 10 ** (-3 / 20), False)
        if math.isfinite(dc)
        else math.nan
    )
    return ChannelLoop(
        channel=name,
        L=L,
        S=S,
        T=Tc,
        gain_margin=gm,
        phase_margin_deg=pm,
        stability_margin=1.0 / ms,
        gain_crossover_rad_s=wgc,
        phase_crossover_rad_s=wpc,
        delay_margin_s=delay,
        Ms=ms,
        Ms_frequency=wms,
        Mt=mt,
        Mt_frequency=wmt,
        sensitivity_bandwidth_rad_s=_crossing_bandwidth(on_circle(S), omega, 1 / math.sqrt(2), True),
        bandwidth_rad_s=bw,
        open_loop_rhp_poles=rhp_pole_count(w_plane(L).A),
    )


def _s_plane(z: np.ndarray, period: float) -> np.ndarray:
    z = np.asarray(z, dtype=complex)
    out = np.empty(z.shape, dtype=complex)
    with np.errstate(divide="ignore"):
        out.real = np.log(np.abs(z)) / period  # -inf at z = 0, without a NaN imaginary part
    out.imag = np.angle(z) / period
    return out


def _pole_text(z: complex, s: complex) -> str:
    zt = f"{z.real:.6g}{z.imag:+.3g}j" if abs(z.imag) > 1e-15 else f"{z.real:.6g}"
    if not np.isfinite(s.real):
        return f"z = {zt} (s = -inf)"
    st = f"{s.real:.4g}±{abs(s.imag):.4g}j" if abs(s.imag) > 1e-9 * max(1.0, abs(s)) else f"{s.real:.4g}"
    return f"z = {zt} (s = {st})"


def _verdict(A: np.ndarray, names: tuple[str, ...], period: float) -> tuple[str, str, np.ndarray]:
    """Verdict, reason and the z-poles (sorted by decreasing modulus) of the closed sampled loop."""
    ev, vecs = np.linalg.eig(A)
    order = np.lexsort((-ev.imag, -np.abs(ev)))
    ev, vecs = ev[order], vecs[:, order]
    s = _s_plane(ev, period)
    finite = s[np.isfinite(s.real)]
    tol = max(
        _POLE_TOL * max(1.0, float(np.abs(finite).max(initial=0.0))), 100 * np.finfo(float).eps / period
    )
    sigma = np.log(np.maximum(np.abs(ev), np.finfo(float).tiny)) / period
    verdict = "stable" if sigma.max() < -tol else ("marginal" if sigma.max() <= tol else "unstable")
    if verdict == "stable":
        k = int(np.argmax(sigma))
        return (
            verdict,
            f"stable: slowest pole {_pole_text(ev[k], s[k])} (time constant {-1.0 / sigma[k]:.4g} s)",
            ev,
        )
    scale = max(1.0, float(np.abs(A).max(initial=0.0)))
    parts = []
    for i in np.flatnonzero((sigma > -tol) & (ev.imag >= -1e-12)):
        j = int(np.argmax(np.abs(vecs[:, i])))
        col = np.abs(np.delete(A[:, j], j)).max(initial=0.0)
        free = " (not fed back)" if col <= 1e-12 * scale else ""
        parts.append(f"pole {_pole_text(ev[i], s[i])} from {names[j]}{free}")
    label = "marginally stable" if verdict == "marginal" else "unstable"
    return verdict, f"{label}: " + "; ".join(parts), ev


class SampledPoles:
    """What a sampled loop's verdict and closed-loop poles z give: stability, s-plane poles, damping.

    The base of the sampled analyses' results (:class:`SampledLoopAnalysis` and the robot's
    :class:`~.sampled_robot.SampledRobotAnalysis`), which hold the fields annotated here.
    """

    verdict: str
    poles_z: np.ndarray
    period: float
    method: str
    form: str
    delay_samples: int
    observer_poles_z: np.ndarray
    observer_stable: bool

    @property
    def stable(self) -> bool:
        """Every closed-loop pole strictly inside the unit circle."""
        return self.verdict == "stable"

    @property
    def poles_s(self) -> np.ndarray:
        """s-plane equivalents ``ln(z)/T`` (principal branch; ``−inf`` for z = 0)."""
        return _s_plane(self.poles_z, self.period)

    @property
    def min_damping(self) -> float:
        """Smallest damping ratio ``−Re s/|s|`` of the oscillatory s-equivalent poles (1 if none)."""
        s = self.poles_s
        s = s[np.isfinite(s.real) & (np.abs(s.imag) > 1e-9 * np.maximum(1.0, np.abs(s)))]
        return float((-s.real / np.abs(s)).min()) + 0.0 if s.size else 1.0

    def sampling_dict(self) -> dict[str, Any]:
        """The ``sampling`` entry of the JSON: period, discretisation, Nyquist, the observer's poles.

        Returns
        -------
        dict
            ``period_s``, ``method``, ``form``, ``delay_samples``, ``nyquist_rad_s`` (π/T),
            ``pole_planes`` (which pole list is in which plane), ``observer_poles_z`` as
            [re, im] pairs and ``observer_stable``.
        """
        return {
            "period_s": self.period,
            "method": self.method,
            "form": self.form,
            "delay_samples": self.delay_samples,
            "nyquist_rad_s": math.pi / self.period,
            "pole_planes": {"closed_loop_poles": "s = ln(z)/T", "closed_loop_poles_z": "z"},
            "observer_poles_z": [[float(p.real), float(p.imag)] for p in self.observer_poles_z],
            "observer_stable": self.observer_stable,
        }


@dataclass(frozen=True)
class SampledLoopAnalysis(SampledPoles):
    """Margins and poles of a sampled loop (:func:`analyse_sampled_loop`).

    Attributes
    ----------
    name : str
        The model.
    period : float
        T [s].
    method, form : str
        Observer discretisation.
    delay_samples : int
        Computation delay N.
    verdict, reason : str
        ``"stable"``, ``"marginal"`` or ``"unstable"`` (pole moduli) and why.
    poles_z : ndarray of complex
        Closed-loop z-plane poles, by decreasing modulus.
    channels : tuple of ChannelLoop
        The loop broken at the control input (``L`` is discrete, ``dt = T``).
    observer_poles_z : ndarray of complex
        Error poles of the discrete ESO.
    observer_stable : bool
        Exact Schur–Cohn test of the observer.
    state_names : tuple of str
        Plant and controller states.
    point : dict
        The operating point (as the continuous analysis).
    trimmed : bool
        Whether the control was solved for.
    notes : tuple of str
        Remarks.
    """

    name: str
    period: float
    method: str
    form: str
    delay_samples: int
    verdict: str
    reason: str
    poles_z: np.ndarray
    channels: tuple[ChannelLoop, ...]
    observer_poles_z: np.ndarray
    observer_stable: bool
    state_names: tuple[str, ...]
    point: dict[str, dict[str, float]]
    trimmed: bool = False
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """JSON form of ``dmeda analyse loop --model … --period T`` (the continuous keys, plus ``sampling``).

        Returns
        -------
        dict
            The keys of the continuous analysis (poles, verdict, margins) plus ``sampling``.
        """
        s = self.poles_s
        fin = np.isfinite(s.real)
        with np.errstate(divide="ignore", invalid="ignore"):
            zeta = np.where(fin & (np.abs(s) > 0), -s.real / np.abs(s), 1.0)
        return {
            "model": self.name,
            "stable": self.stable,
            "verdict": self.verdict,
            "reason": self.reason,
            "closed_loop_poles": [[float(p.real) if f else None, float(p.imag)] for p, f in zip(s, fin)],
            "closed_loop_poles_z": [[float(p.real), float(p.imag)] for p in self.poles_z],
            "damping": [float(v) for v in zeta],
            "natural_frequencies_rad_s": [float(abs(p)) if f else None for p, f in zip(s, fin)],
            "min_damping": self.min_damping,
            "states": list(self.state_names),
            "operating_point": self.point,
            "trimmed": self.trimmed,
            "channels": {c.channel: c.to_dict() for c in self.channels},
            "sampling": self.sampling_dict(),
            "notes": list(self.notes),
        }


def _nyquist_grid(T: float, omega: np.ndarray | None) -> np.ndarray:
    """The grid of a sampled loop's peaks [rad/s]: *omega* checked within (0, π/T], or the default."""
    nyq = math.pi / T
    if omega is None:
        return np.logspace(math.log10(min(1e-3, 1e-6 * nyq)), math.log10(nyq), 3000)
    grid = np.asarray(omega, dtype=float)
    if grid.size == 0 or not np.all((grid > 0) & (grid <= nyq * (1 + 1e-12))):
        raise AnalysisError(f"the frequency grid must lie in (0, pi/T = {nyq:.6g}] rad/s")
    return grid


def _outside_notes(chans: tuple[ChannelLoop, ...]) -> list[str]:
    """A note per channel whose open loop has poles outside the unit circle."""
    return [
        f"L_{c.channel} has {c.open_loop_rhp_poles} open-loop pole(s) outside the unit circle: read PM/GM "
        "with the Nyquist plot"
        for c in chans
        if c.open_loop_rhp_poles
    ]


def analyse_sampled_loop(
    ml: ModelLoop,
    period: float,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
    omega: np.ndarray | None = None,
) -> SampledLoopAnalysis:
    """Poles, verdict and margins of the sampled loop of *ml* (see the module text).

    Parameters
    ----------
    ml : ModelLoop
        A model closed with ADRC (:func:`~dmeda_ctrl.models.entry.resolve_model`).
    period : float
        T > 0 [s].
    method, form : str
        Observer discretisation.
    delay_samples : int
        Computation delay N ≥ 0.
    omega : ndarray, optional
        Grid of the peaks [rad/s], within (0, π/T] (default 3000 log-spaced points from
        ``min(1e-3, 1e-6 π/T)`` to π/T).

    Returns
    -------
    SampledLoopAnalysis
        An unstable loop (an Euler observer beyond ω_o T = 2) is a result, not an error.

    Raises
    ------
    AnalysisError
        The robot (see :func:`~.sampled_robot.analyse_sampled_robot_loop`), a grid beyond Nyquist.
    ModelError
        Bad period, method, form, delay; not an ADRC loop.
    """
    sl = sampled_loop(ml, period, method, form, delay_samples)
    T = sl.period
    grid = _nyquist_grid(T, omega)
    verdict, reason, poles = _verdict(sl.closed_loop_matrix(), sl.state_names, T)
    chans = tuple(_channel(name, sl, grid) for name in ml.control_inputs)
    obs = sl.controller.observer
    notes = (
        []
        if obs.is_stable
        else [
            f"the {obs.method} observer is unstable at w_o T = {obs.design.bandwidth * T:.4g} "
            f"(pole modulus {obs.spectral_radius:.4g})"
            if obs.design.bandwidth
            else f"the {obs.method} observer is unstable"
        ]
    )
    notes.extend(_outside_notes(chans))
    loop = ml.loop
    point = {
        "x": loop.states.as_dict(ml.x0),
        "u": loop.inputs.as_dict(ml.u0),
        "p": loop.parameters.as_dict(ml.p0),
    }
    return SampledLoopAnalysis(
        name=ml.name,
        period=T,
        method=obs.method,
        form=obs.form,
        delay_samples=sl.controller.options.delay_samples,
        verdict=verdict,
        reason=reason,
        poles_z=poles,
        channels=chans,
        observer_poles_z=obs.poles(),
        observer_stable=bool(obs.is_stable),
        state_names=sl.state_names,
        point=point,
        trimmed=ml.trimmed,
        notes=tuple(notes),
    )
