"""The robot's DME-DA controller as one discrete step (kinematic law + dynamic law + discrete ESO).

:func:`discretise_dme_da` samples the controller of :func:`~.tracking_loop.closed_loop` (the
Kanayama kinematic law, the DME-DA velocity law and the two-channel ESO of
:mod:`.eso`) at period T::

    ctrl_step(state, y, r) -> (u, state_next)
    y = (x, y, θ, v, ω)                          measured pose and velocities (5)
    r = (x_r, y_r, θ_r, v_r, ω_r, v̇_r, ω̇_r)      reference sample (7, REFERENCE_LAYOUT)
    u = (τ_r, τ_l)                               wheel torques (2)

One step: each velocity channel's ESO (order 2, b0 = 1, the robot's β1, β2) is discretised with
:func:`~.discrete.discretise_eso`; the estimate ``ẑ`` (the predictive state, or corrected by
the measured velocity in the current form) replaces the continuous observer state in the
unchanged kinematic and DME-DA laws (the same CasADi expressions as the continuous loop);
with ``kinematic_law=False`` the kinematic law is left open — the velocity command is the
reference's ``V_c = (v_r, ω_r)`` and its rate ``(v̇_r, ω̇_r)`` (the velocity loops alone, as the
default cut of ``dmeda analyse loop``); the torque is optionally clipped to ``±torque_limit``
and delayed by N samples; the observer
is advanced with the control acceleration ``M̄⁻¹ B̄ τ`` of the applied torque (nominal
parameters).  The ``fal`` ESO (α < 1) has no sampled form here: :class:`ModelError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, layout
from dmeda_ctrl.options import require_int, require_positive

from .discrete import DiscreteESO, discretise_eso, observer_advance, observer_estimate
from .discrete_control import MAX_DELAY_SAMPLES, run_step
from .dme_da import dme_da_controller
from .eso import ESO_STATES, design_eso
from .kinematic import kinematic_law as _kinematic_law
from .kinematic import kinematic_rate
from .plant import control_acceleration

__all__ = ["DiscreteDmeDa", "discretise_dme_da"]


@dataclass(frozen=True, eq=False)
class DiscreteDmeDa:
    """The sampled DME-DA controller (:func:`discretise_dme_da`).

    Attributes
    ----------
    ctrl_step : casadi.Function
        ``ctrl_step(state, y[5], r[7]) -> (u[2], state_next)``.
    observers : tuple of DiscreteESO
        The discrete ESO of the v and ω channels.
    config : Config
        Gains and nominal parameters.
    torque_limit : float or None
        Symmetric torque clip [N·m].
    delay_samples : int
        Computation delay N.
    states : Layout
        Names of the state (``z1_v, z1_omega, z2_v, z2_omega`` then the torque history).
    initial_state : ndarray
        The state ``ctrl_init`` writes (zeros).
    kinematic_law : bool
        Whether the kinematic law is closed (``False``: the velocity command from the reference).
    """

    ctrl_step: ca.Function
    observers: tuple[DiscreteESO, DiscreteESO]
    config: Config
    torque_limit: float | None
    delay_samples: int
    states: Layout
    initial_state: np.ndarray
    kinematic_law: bool = True

    @property
    def period(self) -> float:
        """Sample period T [s]."""
        return self.observers[0].period

    @property
    def observer(self) -> DiscreteESO:
        """The discrete ESO of one channel (both channels share the design)."""
        return self.observers[0]

    @property
    def n_state(self) -> int:
        """Length of the state vector."""
        return self.states.size

    def start_state(self, eso: Any) -> np.ndarray:
        """The controller state whose observer starts at *eso*, the torque history zero.

        Parameters
        ----------
        eso : array_like
            The observer's start, in the order of the closed loop's ``eso`` group
            (:data:`~.eso.ESO_STATES`, the ``observer`` group of :attr:`states`).

        Returns
        -------
        ndarray
            :attr:`n_state` values: *eso* at the ``observer`` group, zeros elsewhere.

        Raises
        ------
        ModelError
            *eso* is not one value per observer state.
        """
        z = np.asarray(eso, dtype=float).ravel()
        obs = self.states.slice("observer")
        if z.size != obs.stop - obs.start:
            raise ModelError(
                f"the observer starts from {obs.stop - obs.start} values ({', '.join(ESO_STATES.names)}), got {z.size}"
            )
        start = np.zeros(self.n_state)
        start[obs] = z
        return start

    def describe(self) -> list[str]:
        """Lines describing the design (the generated header's comment).

        Returns
        -------
        list of str
            Plain text lines: the design, gains and limits.
        """
        o, c = self.observers[0], self.config
        return [
            f"DME-DA ({'Kanayama' if self.kinematic_law else 'reference velocity command'} + ADRC "
            f"velocity law), ESO beta1 = {c.eso.beta1:g}, beta2 = {c.eso.beta2:g},",
            f"{o.method} discretisation, {o.form} form, period {o.period!r} s; torque limit "
            f"{'none' if self.torque_limit is None else f'{self.torque_limit:g} N*m'}; delay: "
            f"{self.delay_samples} samples.",
            "y = (x, y, theta, v, omega), r = (x_r, y_r, theta_r, v_r, omega_r, dv_r, domega_r), "
            "u = (tau_r, tau_l).",
        ]

    def run(self, y: Any, r: Any, state: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Step the controller over measurement (K, 5) and reference (K, 7) rows.

        Parameters
        ----------
        y, r : array_like
            One row per sample.
        state : array_like, optional
            Initial state (default :attr:`initial_state`).

        Returns
        -------
        (ndarray, ndarray)
            Torques (K, 2) and states (K + 1, n_state).
        """
        return run_step(self.ctrl_step, self.initial_state if state is None else state, y, r)


def discretise_dme_da(
    period: float,
    method: str = "zoh",
    form: str = "predictive",
    *,
    config: Config | None = None,
    torque_limit: float | None = None,
    delay_samples: int = 0,
    kinematic_law: bool = True,
) -> DiscreteDmeDa:
    """The robot's DME-DA controller as one discrete step (see the module text).

    Parameters
    ----------
    period : float
        Sample period T > 0 [s].
    method, form : str
        ESO discretisation (:func:`~.discrete.discretise_eso`).
    config : Config, optional
        Gains and nominal robot parameters (default configuration).
    torque_limit : float, optional
        Symmetric torque clip [N·m].
    delay_samples : int
        Computation delay N (0 … :data:`~.discrete_control.MAX_DELAY_SAMPLES`).
    kinematic_law : bool
        Close the kinematic loop (default); ``False``: the velocity command from the
        reference (``r[3:5]``, rate ``r[5:7]``), the measured pose unused.

    Returns
    -------
    DiscreteDmeDa
        The step function, its two observers (v, ω), limits and initial state.

    Raises
    ------
    ModelError
        A ``fal`` ESO in the configuration, bad period, method, form, limit or delay.
    """
    cfg = config or default_config()
    if not cfg.eso.is_linear:
        raise ModelError(
            "discretise_dme_da needs the linear ESO (eso alpha = 1); a fal ESO has no sampled form"
        )
    lim = None if torque_limit is None else require_positive("torque_limit", torque_limit, ModelError)
    N = require_int("delay_samples", delay_samples, 0, MAX_DELAY_SAMPLES, ModelError)
    design = design_eso(2, 1.0, beta=(cfg.eso.beta1, cfg.eso.beta2))
    obs = discretise_eso(design, period, method, form)
    parts = {"observer": layout("observer", ESO_STATES.names)}  # the closed loop's ESO order
    if N:
        parts["history"] = layout("history", [f"tau_{w}_hist{i}" for i in range(N) for w in ("r", "l")])
    states = Layout.concat("state", **parts).titled("controller state")
    s, y, r = ca.SX.sym("state", states.size), ca.SX.sym("y", 5), ca.SX.sym("r", 7)
    q, vel = y[0:3], y[3:5]
    channels = [[s[ch], s[ch + 2]] for ch in (0, 1)]  # (z1, z2) of v and of ω
    est = [observer_estimate(channels[ch], vel[ch], obs.L, obs.form) for ch in (0, 1)]
    zhat = ca.vertcat(est[0][0][0], est[1][0][0], est[0][0][1], est[1][0][1])
    k = cfg.kinematic
    kin = (k.kx, k.ky, k.ktheta)
    if kinematic_law:
        vc, dvc = _kinematic_law(q, r, *kin), kinematic_rate(q, vel, r, *kin)
    else:
        vc, dvc = r[3:5], r[5:7]
    ctrl = dme_da_controller(cfg)
    kf = ca.DM([cfg.dynamic.kv, cfg.dynamic.komega])
    tau, _ = ctrl.function(ca.SX.zeros(ctrl.function.numel_in(0)), vel, vc, dvc, zhat, kf)
    if lim is not None:
        tau = ca.fmin(ca.fmax(tau, -lim), lim)
    hist = [s[4 + 2 * i : 6 + 2 * i] for i in range(N)]
    seq = [*hist, tau]
    applied = seq[0]
    acc = control_acceleration(applied, ca.DM(cfg.robot.as_vector()))
    nxt = [
        observer_advance(channels[ch], est[ch][0], est[ch][1], acc[ch], obs.Phi, obs.Gamma, obs.L, obs.form)
        for ch in (0, 1)
    ]
    z_next = [nxt[0][0], nxt[1][0], nxt[0][1], nxt[1][1]]
    s_next = ca.vertcat(*z_next, *seq[1:]) if N else ca.vertcat(*z_next)
    step = ca.Function("ctrl_step", [s, y, r], [applied, s_next], ["state", "y", "r"], ["u", "state_next"])
    return DiscreteDmeDa(step, (obs, obs), cfg, lim, N, states, np.zeros(states.size), bool(kinematic_law))
