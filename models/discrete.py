"""Discrete-time ESO: the observer of :func:`~.eso.design_eso` at a fixed sample period.

:func:`discretise_eso` turns a linear :class:`~.eso.ESODesign` (the channel model
``y^(ρ) = f + b0 u`` as a chain of n = ρ + 1 integrators, ``z' = A0 z + b0 e_ρ u``,
``y = C z`` with ``C = e_1ᵀ``) into the discrete observer::

    predictive:  z[k+1] = Φ z[k] + Γ u[k] + L (y[k] − C z[k])
    current:     ẑ[k]   = z[k] + L (y[k] − C z[k])          (corrected before u[k] is computed)
                 z[k+1] = Φ ẑ[k] + Γ u[k]

Plant model, per *method* (closed forms, exact for the nilpotent ``A0``):

``zoh``
    ``Φ = exp(A0 T)`` (``Φ_ij = T^(j−i)/(j−i)!``), ``Γ = ∫_0^T exp(A0 s) ds · b0 e_ρ``.
``tustin``
    ``Φ = (I − A0 T/2)⁻¹ (I + A0 T/2)``, ``Γ = (I − A0 T/2)⁻¹ b0 e_ρ T`` (input held over the
    sample).
``euler``
    ``Φ = I + A0 T``, ``Γ = b0 e_ρ T``.

Gain L:

* ``zoh`` and ``tustin`` place the error poles at the method's image of the continuous
  error poles: ``exp(s_i T)`` (zoh) and ``(1 + s_i T/2)/(1 − s_i T/2)`` (tustin).  For the
  bandwidth parameterisation every ``s_i = −ω_o``, so the zoh observer's characteristic
  polynomial is ``(z − e^(−ω_o T))^n`` for any order.  L comes from Ackermann's formula on
  the discrete pair, computed in the scaled coordinates ``z' = D z``, ``D = diag(1, T, …,
  T^(n−1))``, where Φ no longer depends on T (``Φ'_ij = c_(j−i)``), so the observability matrix
  is well conditioned at any sample period: ``L = D⁻¹ p(Φ') O'⁻¹ e_n``, with ``p(Φ')`` the
  product of the factors ``Φ' − p_i I`` (accurate at any ω_o T).
* ``euler`` is the forward-Euler image of the continuous observer, ``L = T β``: error poles
  at ``1 + s_i T`` (``1 − ω_o T``), unstable once ``ω_o T > 2``.

The current form uses ``L_c = Φ⁻¹ L_p`` (its error ``Φ (I − L_c C)`` has the eigenvalues of
the predictive ``Φ − L_p C``): the same poles, one sample less delay.

The step is computed in increment form, ``z_i + (Σ_j (Φ − I)_ij z_j + Γ_i u + L_i e)`` with the
innovation ``e = y − C z`` first (Φ has a unit diagonal): the increments are small beside
``z_i``, which keeps single precision usable at small ``ω_o T``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.options import require_choice, require_positive

from .choices import FORMS, METHODS
from .eso import ESODesign

__all__ = [
    "METHODS",
    "FORMS",
    "DiscreteESO",
    "discretise_eso",
    "discrete_plant",
    "map_poles",
    "exact_characteristic_polynomial",
    "schur_stable",
    "linear_combination",
    "observer_estimate",
    "observer_advance",
]

# METHODS, FORMS: the discretisation methods of discretise_eso and the observer forms (.choices)


def linear_combination(terms: Sequence[tuple[float, Any]]) -> Any:
    """``Σ c_k v_k`` summed left to right, zero coefficients skipped (CasADi or floats).

    The one place the discrete steps build their sums, so the order of the operations —
    which the generated C repeats — is fixed.

    Parameters
    ----------
    terms : sequence of (float, expression)
        Coefficients and values.

    Returns
    -------
    expression
        The sum (``0`` when every coefficient is 0).
    """
    total: Any = None
    for c, v in terms:
        c = float(c)
        if c == 0.0:
            continue
        term = v if c == 1.0 else c * v
        total = term if total is None else total + term
    return ca.SX(0) if total is None else total


def _toeplitz_coefficients(method: str, n: int) -> np.ndarray:
    """``c_k`` with ``Φ_ij = c_(j−i) T^(j−i)`` (unit diagonal, upper triangular)."""
    if method == "zoh":
        return np.array([1.0 / math.factorial(k) for k in range(n)])
    if method == "tustin":
        return np.array([1.0] + [2.0 ** (1 - k) for k in range(1, n)])
    c = np.zeros(n)
    c[0] = 1.0
    if n > 1:
        c[1] = 1.0
    return c


def discrete_plant(order: int, b0: float, period: float, method: str) -> tuple[np.ndarray, np.ndarray]:
    """Φ and Γ of the ESO's channel model (chain of integrators) at period T.

    Parameters
    ----------
    order : int
        n ≥ 2 (states ``y, ẏ, …, f``); the input enters state ρ = n − 1 (1-based).
    b0 : float
        Input gain.
    period : float
        Sample period T > 0 [s].
    method : str
        One of :data:`METHODS`.

    Returns
    -------
    (ndarray, ndarray)
        ``Φ`` (n×n) and ``Γ`` (n,).
    """
    method = require_choice("method", method, METHODS, ModelError)
    T = require_positive("period", period, ModelError)
    n = int(order)
    c = _toeplitz_coefficients(method, n)
    Phi = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            Phi[i, j] = c[j - i] * T ** (j - i)
    Gamma = np.zeros(n)
    for i in range(n - 1):
        k = n - 2 - i  # distance from the input's row
        if method == "zoh":
            Gamma[i] = b0 * T ** (k + 1) / math.factorial(k + 1)
        elif method == "tustin":
            Gamma[i] = b0 * T * (T / 2.0) ** k
        elif k == 0:
            Gamma[i] = b0 * T
    return Phi, Gamma


def map_poles(poles: np.ndarray, period: float, method: str) -> np.ndarray:
    """Discrete image of continuous poles: ``exp(sT)``, ``(1 + sT/2)/(1 − sT/2)`` or ``1 + sT``.

    Parameters
    ----------
    poles : array_like of complex
        Continuous poles s_i.
    period : float
        T [s].
    method : str
        One of :data:`METHODS`.

    Returns
    -------
    ndarray of complex
        The discrete poles, same shape as *poles*.
    """
    s = np.asarray(poles, dtype=complex) * float(period)
    if method == "zoh":
        return np.exp(s)
    if method == "tustin":
        return (1.0 + s / 2.0) / (1.0 - s / 2.0)
    return 1.0 + s


def exact_characteristic_polynomial(matrix: np.ndarray) -> np.ndarray:
    """Characteristic polynomial of a float matrix in exact rational arithmetic.

    Faddeev–LeVerrier on :class:`fractions.Fraction` copies of the entries: the result is
    the exact polynomial of the stored matrix, rounded once to float (an independent check
    of pole placement, free of eigenvalue round-off at multiple roots).

    Parameters
    ----------
    matrix : ndarray (n, n)
        A real matrix (n ≤ 8).

    Returns
    -------
    ndarray (n + 1,)
        Monic coefficients, highest power first.
    """
    return np.array([float(c) for c in _rational_polynomial(matrix)])


def _rational_polynomial(matrix: np.ndarray) -> list[Fraction]:
    A = [[Fraction(float(v)) for v in row] for row in np.asarray(matrix, dtype=float)]
    n = len(A)
    coeffs = [Fraction(1)]
    M = [[Fraction(0)] * n for _ in range(n)]
    for k in range(1, n + 1):
        # M_k = A M_(k-1) + c_(k-1) I ; c_k = -tr(A M_k) / k
        zero = Fraction(0)
        AM = [[sum((A[i][m] * M[m][j] for m in range(n)), zero) for j in range(n)] for i in range(n)]
        M = [[AM[i][j] + (coeffs[-1] if i == j else zero) for j in range(n)] for i in range(n)]
        trace = sum((sum((A[i][m] * M[m][i] for m in range(n)), zero) for i in range(n)), zero)
        coeffs.append(-trace / Fraction(k))
    return coeffs


def schur_stable(matrix: np.ndarray) -> bool:
    """Exact test that every eigenvalue of a float matrix lies strictly inside the unit circle.

    The Schur–Cohn recursion on the exact rational characteristic polynomial
    (:func:`exact_characteristic_polynomial`): no eigenvalue round-off, which near ``z = 1``
    and at multiple poles (``≈ eps^(1/n)``) could misplace a pole across the circle.

    Parameters
    ----------
    matrix : ndarray (n, n)
        A real matrix.

    Returns
    -------
    bool
        True if the spectral radius is below 1 (exactly), False otherwise.
    """
    a = _rational_polynomial(matrix)
    while len(a) > 1:
        lead, last = a[0], a[-1]
        if abs(last) >= abs(lead):
            return False
        rev = a[::-1]
        a = [lead * a[i] - last * rev[i] for i in range(len(a) - 1)]
    return True


@dataclass(frozen=True, eq=False)
class DiscreteESO:
    """A discrete-time ESO (:func:`discretise_eso`).

    Attributes
    ----------
    Phi, Gamma, L, C : ndarray
        ``Φ`` (n×n), ``Γ`` (n,), the gain ``L`` (n,) and the measurement row ``C`` (1×n).
    period : float
        Sample period T [s].
    method, form : str
        :data:`METHODS` / :data:`FORMS`.
    design : ESODesign
        The continuous observer.
    target_poles : ndarray of complex
        Where the error poles are placed (the method's image of the continuous ones).
    step : casadi.Function
        ``eso_step(z, y, u) -> (z_next, z_hat)``: the state update and the estimate the control
        law uses at this sample (``z`` itself in the predictive form, the corrected ``ẑ`` in
        the current form).
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    L: np.ndarray
    C: np.ndarray
    period: float
    method: str
    form: str
    design: ESODesign
    target_poles: np.ndarray
    step: ca.Function

    @property
    def order(self) -> int:
        """Number of observer states n."""
        return int(self.Phi.shape[0])

    def error_matrix(self) -> np.ndarray:
        """Matrix of the estimation-error recursion: ``Φ − L C`` or ``Φ (I − L C)`` (current).

        Returns
        -------
        ndarray (n, n)
            Square of the observer's order; the error converges iff it is Schur stable.
        """
        LC = np.outer(self.L, self.C[0])
        if self.form == "current":
            return self.Phi @ (np.eye(self.order) - LC)
        return self.Phi - LC

    def poles(self) -> np.ndarray:
        """Error poles (eigenvalues of :meth:`error_matrix`), sorted by modulus then angle.

        Returns
        -------
        ndarray of complex
            ``e^(−ω_o T)`` n times for a zoh bandwidth design, up to the accuracy of a multiple
            eigenvalue (≈ eps^(1/n)); :meth:`characteristic_polynomial` is exact to rounding.
        """
        p = np.linalg.eigvals(self.error_matrix()).astype(complex)
        return p[np.lexsort((np.angle(p), np.abs(p)))]

    def characteristic_polynomial(self) -> np.ndarray:
        """Characteristic polynomial of :meth:`error_matrix` (exact rational evaluation).

        Returns
        -------
        ndarray (n + 1,)
            Monic coefficients, highest power first.
        """
        return exact_characteristic_polynomial(self.error_matrix())

    def target_polynomial(self) -> np.ndarray:
        """``Π (z − p_i)`` of :attr:`target_poles` (binomial closed form for a repeated pole).

        Returns
        -------
        ndarray (n + 1,)
            Monic coefficients, highest power first.
        """
        return _target_polynomial(self.target_poles)

    @property
    def spectral_radius(self) -> float:
        """Largest pole modulus of :meth:`poles` (eigenvalue accuracy; see :attr:`is_stable`)."""
        return float(np.max(np.abs(self.poles())))

    @property
    def is_stable(self) -> bool:
        """True when every error pole lies strictly inside the unit circle (exact test,
        :func:`schur_stable`)."""
        return schur_stable(self.error_matrix())


def _target_polynomial(poles: np.ndarray) -> np.ndarray:
    p = np.asarray(poles, dtype=complex)
    if np.all(p == p[0]) and p[0].imag == 0.0:
        n, r = p.size, p[0].real
        return np.array([math.comb(n, i) * (-r) ** i for i in range(n + 1)])
    return np.real(np.poly(p))


def _continuous_poles(design: ESODesign) -> np.ndarray:
    if design.bandwidth is not None:
        return np.full(design.order, -design.bandwidth, dtype=complex)
    return design.poles()


def _one_minus_poles(continuous: np.ndarray, period: float, method: str) -> np.ndarray:
    """``1 − p_i`` of the discrete target poles, without the cancellation of ``1 − fl(p_i)``."""
    s = np.asarray(continuous, dtype=complex) * float(period)
    if method == "zoh":
        return -np.expm1(s)
    return -s / (1.0 - s / 2.0)  # tustin: 1 − (1 + s/2)/(1 − s/2)


def _ackermann_scaled(method: str, n: int, period: float, continuous: np.ndarray) -> np.ndarray:
    """Predictive gain L by Ackermann in the T-scaled coordinates (see the module text).

    ``p(Φ') = Π (Φ' − p_i I) = Π (N' + (1 − p_i) I)`` with ``N' = Φ' − I`` (strictly upper
    triangular): the product of factors, not the expanded polynomial, whose O(1) coefficients
    would cancel down to the O((ω_o T)^n) entries of ``p(Φ')`` (at ω_o T = 2.5e-4 the last
    gain of an order-4 observer came out 23 % low).
    """
    c = _toeplitz_coefficients(method, n)
    N = np.zeros((n, n))
    for i in range(n):
        N[i, i + 1 :] = c[1 : n - i]
    Phi_s = N + np.eye(n)
    O = np.zeros((n, n))
    row = np.eye(n)[0]
    for k in range(n):
        O[k] = row
        row = row @ Phi_s
    poly_at = np.eye(n, dtype=complex)
    for mu in _one_minus_poles(continuous, period, method):
        poly_at = poly_at @ (N + mu * np.eye(n))
    gain_s = poly_at.real @ np.linalg.solve(O, np.eye(n)[-1])
    return gain_s / period ** np.arange(n)


def discretise_eso(
    eso: ESODesign, period: float, method: str = "zoh", form: str = "predictive"
) -> DiscreteESO:
    """Discretise a linear ESO at sample period T (see the module text for the formulas).

    Parameters
    ----------
    eso : ESODesign
        A linear observer (:func:`~.eso.design_eso`, every ``fal`` exponent 1).
    period : float
        Sample period T > 0 [s].
    method : {"zoh", "tustin", "euler"}
        Discretisation of the channel model and placement of the poles.
    form : {"predictive", "current"}
        Whether the measurement y[k] corrects the estimate before u[k] is computed (current)
        or only the next sample's (predictive).

    Returns
    -------
    DiscreteESO
        Φ, Γ, the observer gain, C, the period and settings, and the target error poles.

    Raises
    ------
    ModelError
        Not an ESODesign, a ``fal`` observer, bad period, method or form.
    """
    if not isinstance(eso, ESODesign):
        raise ModelError(f"discretise_eso needs an ESODesign, got {type(eso).__name__}")
    if not eso.is_linear:
        raise ModelError(
            "discretise_eso needs a linear ESO (every fal exponent 1): a fal observer has no "
            "zoh/tustin discretisation"
        )
    T = require_positive("period", period, ModelError)
    method = require_choice("method", method, METHODS, ModelError)
    form = require_choice("form", form, FORMS, ModelError)
    n = eso.order
    Phi, Gamma = discrete_plant(n, eso.b0, T, method)
    target = map_poles(_continuous_poles(eso), T, method)
    if method == "euler":
        gain = T * np.array(eso.linear_zone_beta)
    else:
        gain = _ackermann_scaled(method, n, T, _continuous_poles(eso))
    if form == "current":
        gain = np.linalg.solve(Phi, gain)
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    step = _step_function(Phi, Gamma, gain, form)
    return DiscreteESO(Phi, Gamma, gain, C, T, method, form, eso, target, step)


def _step_function(Phi: np.ndarray, Gamma: np.ndarray, L: np.ndarray, form: str) -> ca.Function:
    n = Phi.shape[0]
    z, y, u = ca.SX.sym("z", n), ca.SX.sym("y"), ca.SX.sym("u")
    zs = [z[i] for i in range(n)]
    zhat, e = observer_estimate(zs, y, L, form)
    nxt = observer_advance(zs, zhat, e, u, Phi, Gamma, L, form)
    return ca.Function(
        "eso_step",
        [z, y, u],
        [ca.vertcat(*nxt), ca.vertcat(*zhat)],
        ["z", "y", "u"],
        ["z_next", "z_hat"],
    )


def observer_estimate(z: Sequence[Any], y: Any, L: np.ndarray, form: str) -> tuple[list[Any], Any]:
    """The estimate the control law uses at this sample, and the innovation ``e = y − z_1``.

    Parameters
    ----------
    z : sequence of scalar expressions
        Observer state z[k] (n entries).
    y : scalar expression
        Measurement y[k].
    L : ndarray (n,)
        Observer gain.
    form : str
        ``"predictive"`` (ẑ = z) or ``"current"`` (ẑ = z + L e).

    Returns
    -------
    (list, expression)
        ``ẑ`` (n entries) and ``e``.
    """
    e = y - z[0]
    if form == "current":
        return [z[i] + L[i] * e if L[i] != 0.0 else z[i] for i in range(len(z))], e
    return list(z), e


def observer_advance(
    z: Sequence[Any],
    zhat: Sequence[Any],
    e: Any,
    u: Any,
    Phi: np.ndarray,
    Gamma: np.ndarray,
    L: np.ndarray,
    form: str,
) -> list[Any]:
    """``z[k+1]`` in increment form (the order of operations the generated C repeats).

    Parameters
    ----------
    z, zhat : sequence of scalar expressions
        State and estimate of :func:`observer_estimate`.
    e : scalar expression
        Innovation ``y − z_1``.
    u : scalar expression
        The input the observer is told was applied over the sample.
    Phi, Gamma, L : ndarray
        Discrete observer matrices.
    form : str
        ``"predictive"``: ``z_i + (Σ (Φ−I)_ij z_j + Γ_i u + L_i e)``; ``"current"``:
        ``ẑ_i + (Σ (Φ−I)_ij ẑ_j + Γ_i u)``.

    Returns
    -------
    list
        ``z[k+1]`` (n entries).
    """
    n = len(z)
    inc = Phi - np.eye(n)
    if form == "current":
        return [zhat[i] + linear_combination([*zip(inc[i], zhat), (Gamma[i], u)]) for i in range(n)]
    return [z[i] + linear_combination([*zip(inc[i], z), (Gamma[i], u), (L[i], e)]) for i in range(n)]
