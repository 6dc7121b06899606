"""Extended State Observer (ESO) on the two velocity channels (paper Eq. 9-11, :ref:`model-eso`).

Each velocity channel ``i ∈ {v, ω}`` is modelled as ``v̇_i = x_t,i + u_i`` with the known
control acceleration ``u = M̄⁻¹ B̄ τ`` and the unknown lumped disturbance ``x_t``.  The
second-order ESO per channel is::

    e   = z1 − y_i                      (y_i = measured velocity)
    ż1 = z2 − β1 e + u_i
    ż2 = −β2 fal(e, α, δ)

with ``fal(e, α, δ) = |e|^α sign(e)`` for ``|e| > δ`` and ``e / δ^(1−α)`` inside the linear
zone.  ``α = 1`` is the linear ESO, whose estimation error obeys ``s² + β1 s + β2``.

The observer state is ordered ``z = (z1_v, z1_omega, z2_v, z2_omega)``: ``z[0:2]`` estimate
the velocities, ``z[2:4]`` the lumped disturbance.

ESO of any order for any channel
--------------------------------
:func:`design_eso` designs the observer of one channel ``y^(ρ) = f + b0 u`` of relative
degree ρ: ``order = ρ + 1`` states estimate ``(y, ẏ, …, y^(ρ−1), f)``::

    e = z1 − y
    ż_i = z_{i+1} − β_i fal(e, α_i, δ)            i = 1 … n−1   (+ b0 u for i = ρ)
    ż_n = −β_n fal(e, α_n, δ)

The linear bandwidth parameterisation (Gao 2003) is ``β_i = C(n, i) ω_o^i``: every error
pole at ``−ω_o``, characteristic polynomial ``(s + ω_o)^n``. For order 2 it is
:meth:`~dmeda_ctrl.config.ESOGains.from_bandwidth` (β1 = 2ω_o, β2 = ω_o²) and the robot's
ESO above is two such channels with ``b0 = 1`` (``u`` is already an acceleration).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, layout
from dmeda_ctrl.options import check_unknown, require_finite, require_int, require_positive

__all__ = [
    "ESO_STATES",
    "ESO_STATE_NAMES",
    "ESOModel",
    "eso_model",
    "eso_rhs",
    "fal",
    "eso_error_poles",
    "ESODesign",
    "design_eso",
    "bandwidth_gains",
    "MAX_ESO_ORDER",
]

#: Largest observer order :func:`design_eso` accepts (β_n = ω_o^n grows fast).
MAX_ESO_ORDER = 8

#: The 4 observer states (estimates of the velocities and of the lumped disturbances).
ESO_STATES = Layout.concat(
    "z",
    z1=layout(
        "z1",
        [
            ("z1_v", "m/s", "ESO estimate of v"),
            ("z1_omega", "rad/s", "ESO estimate of omega"),
        ],
    ),
    z2=layout(
        "z2",
        [
            ("z2_v", "m/s2", "ESO estimate of the lumped disturbance on v"),
            ("z2_omega", "rad/s2", "ESO estimate of the lumped disturbance on omega"),
        ],
    ),
)
#: Names of the 4 observer states.
ESO_STATE_NAMES = ESO_STATES.names


def fal(e: Any, alpha: float, delta: float) -> Any:
    """Han's nonlinear gain ``fal(e, α, δ)`` as a CasADi expression (or a float).

    Parameters
    ----------
    e : casadi SX/MX/DM or float
        Estimation error.
    alpha : float
        Exponent in (0, 1]; ``alpha == 1`` returns *e* unchanged (linear ESO).
    delta : float
        Half width δ > 0 of the linear zone.

    Returns
    -------
    Same kind as *e*
        ``|e|^α sign(e)`` if ``|e| > δ`` else ``e / δ^(1−α)``.
    """
    if alpha == 1.0:
        return e
    if isinstance(e, (int, float, np.floating)):
        mag = abs(float(e))
        if mag > delta:
            return float(np.sign(e)) * mag**alpha
        return float(e) / delta ** (1.0 - alpha)
    linear = e / delta ** (1.0 - alpha)
    power = ca.power(ca.fabs(e), alpha) * ca.sign(e)
    return ca.if_else(ca.fabs(e) > delta, power, linear)


def eso_rhs(z: Any, y: Any, u: Any, beta1: Any, beta2: Any, alpha: float = 1.0, delta: float = 0.01) -> Any:
    """Observer dynamics ``ż`` (4,) as a CasADi expression.

    Parameters
    ----------
    z : casadi expression (4,)
        Observer state ``(z1_v, z1_omega, z2_v, z2_omega)``.
    y : casadi expression (2,)
        Measured velocities ``(v, ω)``.
    u : casadi expression (2,)
        Known control acceleration ``M̄⁻¹ B̄ τ``.
    beta1, beta2 : float or casadi scalar
        Observer gains (may be symbolic, e.g. closed-loop parameters).
    alpha, delta : float
        ``fal`` shape (structural, numeric).

    Returns
    -------
    casadi expression (4,)
        ``ż``.
    """
    z1, z2 = z[0:2], z[2:4]
    e = z1 - y
    dz1 = z2 - beta1 * e + u
    dz2 = ca.vertcat(*[-beta2 * fal(e[i], alpha, delta) for i in range(2)])
    return ca.vertcat(dz1, dz2)


def eso_error_poles(beta1: float, beta2: float) -> np.ndarray:
    """Poles of the linear ESO error dynamics: roots of ``s² + β1 s + β2`` (sorted).

    Parameters
    ----------
    beta1, beta2 : float
        Observer gains.

    Returns
    -------
    ndarray of complex
        Sorted by real part.
    """
    roots = np.roots([1.0, float(beta1), float(beta2)])
    return roots[np.argsort(roots.real)]


@dataclass(frozen=True)
class ESOModel:
    """The ESO of both velocity channels as a frozen named CasADi Function.

    Attributes
    ----------
    f : casadi.Function
        ``eso(z[4], y[2], u[2]) -> zdot[4]`` with the gains baked in.
    gains : ESOGains
        The gains used.
    state_names : tuple of str
        :data:`ESO_STATE_NAMES`.
    """

    f: ca.Function
    gains: ESOGains
    state_names: tuple[str, ...] = ESO_STATE_NAMES

    @property
    def n_states(self) -> int:
        """Number of observer states (4)."""
        return len(self.state_names)

    def poles(self) -> np.ndarray:
        """Poles of the error dynamics in the linear zone (per channel, both equal).

        For ``α < 1`` the effective ``β2·δ^(α−1)`` of the linear zone is used.

        Returns
        -------
        ndarray of complex
            ``−β1/2 ± √(β1²/4 − β2)``: a double pole at −ω_o for bandwidth gains.
        """
        return eso_error_poles(self.gains.beta1, self.gains.linear_zone_beta2)

    def x0(
        self, velocity: Sequence[float] = (0.0, 0.0), disturbance: Sequence[float] = (0.0, 0.0)
    ) -> np.ndarray:
        """Initial observer state from a velocity and a disturbance guess.

        Parameters
        ----------
        velocity : sequence of 2 float
            Estimate of (v, ω).
        disturbance : sequence of 2 float
            Estimate of the lumped disturbance on (v, ω).

        Returns
        -------
        ndarray (4,)
            ``(z1_v, z1_ω, z2_v, z2_ω)``: the velocity estimates, then the disturbance
            estimates.
        """
        return np.array([*velocity, *disturbance], dtype=float)


def eso_model(gains: ESOGains | None = None) -> ESOModel:
    """Build the two-channel ESO (linear if ``gains.alpha == 1``, else ``fal``).

    Parameters
    ----------
    gains : ESOGains, optional
        Observer gains; default :class:`~dmeda_ctrl.config.ESOGains` (recommended
        bandwidth). Use :meth:`ESOGains.paper` or :meth:`ESOGains.from_bandwidth`.

    Returns
    -------
    ESOModel
        The observer of both velocity channels as CasADi Functions, with its state layout.

    See Also
    --------
    design_eso : An observer of one channel and any order.
    dmeda_ctrl.analysis.observer.analyse_observer : Poles, bandwidth and noise gain of the gains.
    """
    gains = gains or ESOGains()
    if not isinstance(gains, ESOGains):
        raise TypeError(f"gains must be ESOGains, got {type(gains).__name__}")
    z = ca.SX.sym("z", 4)
    y = ca.SX.sym("y", 2)
    u = ca.SX.sym("u", 2)
    alpha = 1.0 if gains.is_linear else gains.alpha
    zdot = eso_rhs(z, y, u, gains.beta1, gains.beta2, alpha, gains.delta)
    f = ca.Function("eso", [z, y, u], [zdot], ["z", "y", "u"], ["zdot"])
    return ESOModel(f=f, gains=gains)


def bandwidth_gains(order: int, bandwidth: float) -> tuple[float, ...]:
    """Linear bandwidth parameterisation ``β_i = C(n, i) ω_o^i``, i = 1 … n.

    Parameters
    ----------
    order : int
        Observer order n.
    bandwidth : float
        ω_o > 0 [rad/s].

    Returns
    -------
    tuple of float
        ``(β_1, …, β_n)``; the error dynamics have the n-fold pole ``−ω_o``.

    See Also
    --------
    design_eso : An observer with these gains.
    """
    n = require_int("order", order, 2, MAX_ESO_ORDER, ModelError)
    w = require_positive("bandwidth", bandwidth, ModelError)
    return tuple(float(math.comb(n, i)) * w**i for i in range(1, n + 1))


@dataclass(frozen=True, eq=False)
class ESODesign:
    """An extended state observer of one channel (any order; linear or ``fal``).

    Attributes
    ----------
    order : int
        Number of observer states n = relative degree + 1.
    b0 : float
        Nominal input gain of ``y^(ρ) = f + b0 u``.
    beta : tuple of float
        Gains ``(β_1, …, β_n)``.
    bandwidth : float or None
        ω_o when the gains come from the bandwidth parameterisation.
    alpha : tuple of float
        ``fal`` exponent per state (all 1: linear ESO).
    delta : float
        ``fal`` linear-zone half width δ.
    function : casadi.Function
        ``eso(z[n], y, u) -> zdot[n]``.
    states : Layout
        Names of ``z`` (``<prefix>1 … <prefix>n``; the last estimates the total
        disturbance f).

    See Also
    --------
    design_eso : Builds it.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> eso = dc.design_eso(2, b0=1.0, bandwidth=40.0)
    >>> eso.relative_degree, eso.gains
    (1, (80.0, 1600.0))
    >>> eso.to_gains()                             # the robot's ESO form of an order-2 design
    ESOGains(beta1=80.0, beta2=1600.0, alpha=1.0, delta=0.01)
    >>> eso.function([0.0, 0.0], 1.0, 0.0).full().ravel().tolist()   # ż for an output error of 1
    [80.0, 1600.0]
    """

    order: int
    b0: float
    beta: tuple[float, ...]
    bandwidth: float | None
    alpha: tuple[float, ...]
    delta: float
    function: ca.Function
    states: Layout

    @property
    def relative_degree(self) -> int:
        """ρ = order − 1: the derivative of y the input acts on."""
        return self.order - 1

    @property
    def gains(self) -> tuple[float, ...]:
        """The gains ``(β_1, …, β_n)`` (same as :attr:`beta`)."""
        return self.beta

    @property
    def is_linear(self) -> bool:
        """True when every ``fal`` exponent is 1."""
        return all(a == 1.0 for a in self.alpha)

    @property
    def linear_zone_beta(self) -> tuple[float, ...]:
        """Effective gains ``β_i δ^(α_i − 1)`` of the ``fal`` ESO inside its linear zone."""
        return tuple(b * self.delta ** (a - 1.0) for b, a in zip(self.beta, self.alpha))

    def characteristic_polynomial(self) -> np.ndarray:
        """Coefficients of ``s^n + β_1 s^(n−1) + … + β_n`` (linear-zone gains).

        Returns
        -------
        ndarray (n + 1,)
            Leading coefficient 1; its roots are the observer poles (:meth:`poles`).
        """
        return np.array([1.0, *self.linear_zone_beta])

    def poles(self) -> np.ndarray:
        """Poles of the (linear-zone) estimation-error dynamics, sorted by real part.

        Returns
        -------
        ndarray of complex
            Roots of :meth:`characteristic_polynomial` (``−ω_o`` n times for the bandwidth
            parameterisation, up to the root-finding accuracy of a multiple root).
        """
        roots = np.roots(self.characteristic_polynomial()).astype(complex)
        return roots[np.lexsort((roots.imag, roots.real))]

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The linear(-zone) observer ``ż = A z + B [y; u]``, estimates ``z = C z``.

        Returns
        -------
        (ndarray, ndarray, ndarray)
            ``A`` (n×n, companion form ``shift − β e_1ᵀ``), ``B`` (n×2: β and ``b0 e_ρ``),
            ``C = I``.
        """
        n, beta = self.order, np.array(self.linear_zone_beta)
        A = np.eye(n, k=1)
        A[:, 0] -= beta
        B = np.zeros((n, 2))
        B[:, 0] = beta
        B[self.relative_degree - 1, 1] = self.b0
        return A, B, np.eye(n)

    def to_gains(self) -> ESOGains:
        """The order-2 design as :class:`~dmeda_ctrl.config.ESOGains` (the robot's ESO).

        Returns
        -------
        ESOGains
            ``β1``, ``β2`` and the ``fal`` settings of the last state.

        Raises
        ------
        ModelError
            The order is not 2, or the first state uses ``fal``.
        """
        if self.order != 2 or self.alpha[0] != 1.0:
            raise ModelError(
                f"only an order-2 ESO with a linear first gain is an ESOGains (order {self.order})"
            )
        return ESOGains(beta1=self.beta[0], beta2=self.beta[1], alpha=self.alpha[1], delta=self.delta)

    def x0(self, y0: float = 0.0, derivatives: Sequence[float] = (), disturbance: float = 0.0) -> np.ndarray:
        """An initial observer state.

        Parameters
        ----------
        y0 : float
            Initial output estimate.
        derivatives : sequence of float
            Estimates of ``ẏ, …, y^(ρ−1)`` (missing ones are 0).
        disturbance : float
            Initial estimate of f.

        Returns
        -------
        ndarray (n,)
            ``(y0, derivatives…, disturbance)``: the output, its derivatives (zero when not
            given) and the total disturbance.
        """
        z = np.zeros(self.order)
        z[0] = float(y0)
        d = np.asarray(derivatives, dtype=float).ravel()[: self.order - 2]
        z[1 : 1 + d.size] = d
        z[-1] = float(disturbance)
        return z


def _fal_exponents(nonlinear: Mapping[str, Any] | None, order: int) -> tuple[tuple[float, ...], float]:
    if nonlinear is None:
        return (1.0,) * order, 0.01
    if not isinstance(nonlinear, Mapping):
        raise ModelError(
            f"nonlinear must be a mapping with 'alpha' and 'delta', got {type(nonlinear).__name__}"
        )
    check_unknown(nonlinear, ("alpha", "delta"), "nonlinear ESO")
    delta = require_positive("nonlinear delta", nonlinear.get("delta", 0.01), ModelError)
    alpha = nonlinear.get("alpha", 0.5)
    if isinstance(alpha, (int, float, np.floating)) and not isinstance(alpha, bool):
        exps = (1.0,) * (order - 1) + (float(alpha),)
    else:
        exps = tuple(float(a) for a in alpha)
        if len(exps) != order:
            raise ModelError(f"nonlinear alpha needs {order} exponents (one per state), got {len(exps)}")
    for a in exps:
        if not (math.isfinite(a) and 0.0 < a <= 1.0):
            raise ModelError(f"nonlinear alpha exponents must be in (0, 1], got {a!r}")
    return exps, delta


def design_eso(
    order: int,
    b0: float,
    bandwidth: float | None = None,
    beta: Sequence[float] | None = None,
    nonlinear: Mapping[str, Any] | None = None,
    *,
    prefix: str = "z",
) -> ESODesign:
    """Design an ESO of one channel ``y^(ρ) = f + b0 u`` (order = ρ + 1).

    Parameters
    ----------
    order : int
        Number of observer states n = relative degree + 1 (2 … :data:`MAX_ESO_ORDER`).
    b0 : float
        Nominal input gain (nonzero, finite).
    bandwidth : float, optional
        Observer bandwidth ω_o: ``β_i = C(n, i) ω_o^i`` (:func:`bandwidth_gains`).
    beta : sequence of float, optional
        Explicit gains ``(β_1, …, β_n)`` (positive). Exactly one of *bandwidth*, *beta*.
    nonlinear : mapping, optional
        Han's ``fal`` gains: ``{"alpha": a, "delta": δ}`` with one exponent for the last
        state (the others linear) or a sequence of n exponents in (0, 1]; δ > 0
        (default 0.01). ``None``: the linear ESO.
    prefix : str
        Name prefix of the observer states (``z1 … zn``).

    Returns
    -------
    ESODesign
        The gains, the observer ``eso(z, y, u) -> zdot`` and the names of its states (the
        last one estimates the total disturbance f).

    Raises
    ------
    ModelError
        Order out of range, b0 zero or not finite, neither or both of bandwidth/beta,
        gains of the wrong count or not positive, bad ``fal`` settings.

    See Also
    --------
    bandwidth_gains : The gains of one bandwidth ω_o.
    dmeda_ctrl.models.adrc.adrc_controller : A loop that designs its ESO with this function.
    dmeda_ctrl.analysis.observer.analyse_observer : Poles, margins and square-wave test of a design.

    Examples
    --------
    A third-order ESO (a second-order channel) with all poles at −ω_o = −10 rad/s:

    >>> import dmeda_ctrl as dc
    >>> eso = dc.design_eso(3, b0=2.0, bandwidth=10.0)
    >>> eso.beta                                     # C(3, i) ω_o^i
    (30.0, 300.0, 1000.0)
    >>> eso.states.names
    ('z1', 'z2', 'z3')
    >>> eso.characteristic_polynomial().tolist()      # (s + 10)³
    [1.0, 30.0, 300.0, 1000.0]
    """
    n = require_int("order", order, 2, MAX_ESO_ORDER, ModelError)
    gain = require_finite("b0", b0, ModelError)
    if gain == 0.0:
        raise ModelError("b0 must be nonzero")
    if (bandwidth is None) == (beta is None):
        raise ModelError("give exactly one of bandwidth and beta")
    if beta is None:
        gains = bandwidth_gains(n, bandwidth)  # type: ignore[arg-type]
    else:
        gains = tuple(require_positive(f"beta[{i}]", b, ModelError) for i, b in enumerate(beta))
        if len(gains) != n:
            raise ModelError(f"beta needs {n} gains for an order-{n} ESO, got {len(gains)}")
    alpha, delta = _fal_exponents(nonlinear, n)
    states = layout("z", [(f"{prefix}{i + 1}", "", f"ESO estimate {i + 1} of {n}") for i in range(n)])
    z, y, u = ca.SX.sym("z", n), ca.SX.sym("y"), ca.SX.sym("u")
    e = z[0] - y
    rates = []
    for i in range(n):
        nxt = z[i + 1] if i + 1 < n else 0
        rate = nxt - gains[i] * fal(e, alpha[i], delta)
        rates.append(rate + gain * u if i == n - 2 else rate)
    f = ca.Function("eso", [z, y, u], [ca.vertcat(*rates)], ["z", "y", "u"], ["zdot"])
    return ESODesign(
        order=n,
        b0=gain,
        beta=gains,
        bandwidth=None if bandwidth is None else float(bandwidth),
        alpha=alpha,
        delta=delta,
        function=f,
        states=states,
    )
