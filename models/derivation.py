"""Symbolic Lagrange derivation of the differential-drive robot (DESIGN.md §3).

Everything here is *derived* with CasADi SX from the kinetic energy, the wheel geometry
and the no-slip condition; nothing of the known result is typed in except the velocity
parametrisation ``S(q)`` (whose correctness is checked: ``A S = 0``).

Geometry and coordinates
------------------------
The body axis points forward; the wheel axle midpoint is ``P_0``; the centre of mass
``P_c`` lies ``d = com_offset`` ahead of ``P_0`` on the body axis. The generalised
coordinates ``q = (x, y, θ)`` locate a reference point ``P`` at distance ``a`` ahead of
``P_0`` (``a = reference_offset``, by default ``a = d``: the centre of mass).

Only with ``a = d`` are the constraint row ``A(q) = [−sin θ, cos θ, −d]`` and
``S(q) = [[cos θ, −d sin θ], [sin θ, d cos θ], [0, 1]]`` of DESIGN §3 consistent: the
no-slip condition holds at the axle midpoint, and a point ``a`` ahead of it has the
lateral velocity ``a θ̇``. (DESIGN calls q "the axle midpoint"; that is right for d = 0,
where all choices coincide. For d ≠ 0 with q at the axle midpoint use
``reference_offset=0``: then ``A = [−sin θ, cos θ, 0]``, ``M`` is not diagonal and ``V_m ≠ 0``.)

Equations
---------
Kinetic energy ``T = ½ m |ṗ_c|² + ½ I_c θ̇²`` (wheel inertia neglected, as in the paper),

* ``M(q) = ∂²T/∂q̇²``; ``V_m(q, q̇)`` from the Christoffel symbols of ``M`` so that
  ``V_m q̇ = d/dt(∂T/∂q̇) − ∂T/∂q − M q̈`` (and ``Ṁ − 2 V_m`` is skew);
* ``B(q)``: generalised forces of the wheel traction forces ``τ/r`` acting forward at the
  wheel contact points ``P_0 ± R·(sin θ, −cos θ)`` (right wheel on the right), via the
  Jacobians of those points;
* ``A(q)``: the lateral velocity of ``P_0`` is zero;
* full model ``M q̈ + V_m q̇ + F + ε = B τ + Aᵀ λ``, ``A q̇ = 0``;
* reduced (``q̇ = S V``, ``V = (v, ω)``, v = forward speed):
  ``M̄ V̇ + V̄_m V + F̄ + ε̄ = B̄ τ`` with ``M̄ = SᵀMS``, ``V̄_m = Sᵀ(MṠ + V_m S)``,
  ``B̄ = SᵀB``, ``F̄ = SᵀF``, ``ε̄ = Sᵀε``.

Friction ``F = F_c ⊙ tanh(q̇ / v_s)`` and the disturbance ``ε = ε_d + w[0:3]`` are
generalised forces in q-space (at ``P``); the added accelerations ``w[3:5]`` act on
``V̇`` directly, exactly as in :mod:`dmeda_ctrl.models.plant`.

Which inertia is which
----------------------
The ``inertia`` entry of ``p`` is **I_c, the yaw inertia about the centre of mass**.
The reduced model's yaw inertia is ``M̄[1,1] = I_c + m d²`` (about the axle midpoint),
and ``V̄_m = m d ω [[0, −1], [1, 0]]``. For d = 0 both inertias are the ``I`` of §3 and
the reduced model is exactly the plant of :mod:`dmeda_ctrl.models.plant`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.plant import DISTURBANCE_INPUT_NAMES, PARAMETER_NAMES
from dmeda_ctrl.options import require_finite

__all__ = [
    "DerivedRobotModel",
    "derive_robot",
    "christoffel_matrix",
    "lagrange_terms",
]


def christoffel_matrix(mass_matrix, q, qdot):
    """Coriolis/centripetal matrix ``V_m`` of *mass_matrix* (n×n SX in *q*).

    ``V_m[k, j] = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i``.
    """
    n = q.numel()
    dm = [ca.jacobian(mass_matrix[:, j], q) for j in range(n)]  # dm[j][k, i] = ∂M_kj/∂q_i
    vm = ca.SX.zeros(n, n)
    for k in range(n):
        for j in range(n):
            acc = 0
            for i in range(n):
                acc += 0.5 * (dm[j][k, i] + dm[i][k, j] - dm[j][i, k]) * qdot[i]
            vm[k, j] = acc
    return vm


def lagrange_terms(kinetic_energy, q, qdot):
    """``(M, h)`` with ``d/dt ∂T/∂q̇ − ∂T/∂q = M q̈ + h`` (h = velocity-product terms)."""
    dT_dqdot = ca.gradient(kinetic_energy, qdot)
    mass = ca.jacobian(dT_dqdot, qdot)
    h = ca.mtimes(ca.jacobian(dT_dqdot, q), qdot) - ca.gradient(kinetic_energy, q)
    return mass, h


@dataclass(frozen=True)
class DerivedRobotModel:
    """Symbolic robot model: SX expressions plus named CasADi Functions.

    Attributes
    ----------
    com_offset : float or None
        d (``None``: symbolic, then every Function has an extra input ``d``).
    reference_offset : float or None
        a, the offset of the coordinate point ahead of the axle (``None``: equal to d).
    symbolic_parameters : bool
        Whether ``p`` (11, :data:`PARAMETER_NAMES`) is a Function input; if False the
        parameter values are baked in and ``p`` is not an input.
    q, qdot, V, tau, p, w, d : casadi.SX
        Symbols (``p`` is numeric DM-valued SX when not symbolic; ``d`` likewise).
    kinetic_energy, M, V_m, B, A, S, S_dot, F, eps : casadi.SX
        The general model (``V_m`` in terms of ``qdot``).
    M_bar, V_bar, B_bar, F_bar, eps_bar : casadi.SX
        The reduced model in terms of ``V`` (``q̇ = S V`` substituted).
    matrices : casadi.Function
        ``robot_matrices(q, qdot, [p], [d]) -> (M, V_m, B, A, S)``.
    reduced_matrices : casadi.Function
        ``reduced_matrices(q, V, [p], [d]) -> (M_bar, V_bar, B_bar, F_bar, eps_bar)``
        (``eps_bar`` from ε_d only).
    reduced : casadi.Function
        ``reduced_dynamics(q, V, tau, [p], [d], w) -> Vdot`` (``w`` defaults to 0 by name).
    constrained : casadi.Function
        ``constrained_dynamics(q, qdot, tau, [p], [d], w) -> (qddot, lam)``: the full
        model with the constraint multiplier, solved directly (an independent path).
    f : casadi.Function
        ``derived_plant(x, u, [p], [d], w) -> xdot`` with ``x = (x, y, θ, v, ω)``, the
        same layout as ``plant_model().f``.
    """

    com_offset: float | None
    reference_offset: float | None
    symbolic_parameters: bool
    q: ca.SX
    qdot: ca.SX
    V: ca.SX
    tau: ca.SX
    p: ca.SX
    w: ca.SX
    d: ca.SX
    kinetic_energy: ca.SX
    M: ca.SX
    V_m: ca.SX
    B: ca.SX
    A: ca.SX
    S: ca.SX
    S_dot: ca.SX
    F: ca.SX
    eps: ca.SX
    M_bar: ca.SX
    V_bar: ca.SX
    B_bar: ca.SX
    F_bar: ca.SX
    eps_bar: ca.SX
    matrices: ca.Function
    reduced_matrices: ca.Function
    reduced: ca.Function
    constrained: ca.Function
    f: ca.Function


def _offset(name: str, value):
    return None if value is None else require_finite(name, value, ModelError)


def _geometry(q, d, a, half_track):
    """Points of the body as functions of q: axle midpoint, CoM, right/left contacts."""
    theta = q[2]
    fwd = ca.vertcat(ca.cos(theta), ca.sin(theta))
    right = ca.vertcat(ca.sin(theta), -ca.cos(theta))
    axle = q[0:2] - a * fwd
    com = axle + d * fwd
    return axle, com, axle + half_track * right, axle - half_track * right, fwd


def derive_robot(
    com_offset: float | None = 0.0,
    symbolic_parameters: bool = True,
    params: RobotParameters | None = None,
    reference_offset: float | None = None,
) -> DerivedRobotModel:
    """Derive the general and the reduced robot model symbolically (Lagrange).

    Parameters
    ----------
    com_offset : float or None
        Centre-of-mass offset d ahead of the axle [m]; ``None`` keeps d symbolic (an
        extra Function input ``d``).
    symbolic_parameters : bool
        Keep the parameter vector ``p`` symbolic (a Function input) or bake in *params*.
    params : RobotParameters, optional
        Values used when ``symbolic_parameters`` is False (default parameters otherwise).
    reference_offset : float or None
        Offset a of the coordinate point ahead of the axle; ``None`` means a = d (the
        DESIGN §3 constraint ``[−sin θ, cos θ, −d]``); ``0`` puts q at the axle midpoint.

    Returns
    -------
    DerivedRobotModel
    """
    d_val = _offset("com_offset", com_offset)
    a_val = _offset("reference_offset", reference_offset)
    q, qdot = ca.SX.sym("q", 3), ca.SX.sym("qdot", 3)
    V, tau = ca.SX.sym("V", 2), ca.SX.sym("tau", 2)
    w = ca.SX.sym("w", len(DISTURBANCE_INPUT_NAMES))
    p_sym = ca.SX.sym("p", len(PARAMETER_NAMES))
    if symbolic_parameters:
        p = p_sym
    else:
        p = ca.SX(np.asarray((params or RobotParameters()).as_vector(), dtype=float))
    d_sym = ca.SX.sym("d")
    d = d_sym if d_val is None else ca.SX(d_val)
    a = d if a_val is None else ca.SX(a_val)
    m, inertia, r, b = p[0], p[1], p[2], p[3]
    fc, eps_d, vs = p[4:7], p[7:10], p[10]
    theta = q[2]

    # kinetic energy and the Lagrange terms
    axle, com, right_c, left_c, fwd = _geometry(q, d, a, 0.5 * b)
    com_vel = ca.mtimes(ca.jacobian(com, q), qdot)
    T = 0.5 * m * ca.dot(com_vel, com_vel) + 0.5 * inertia * qdot[2] ** 2
    M, _h = lagrange_terms(T, q, qdot)
    V_m = christoffel_matrix(M, q, qdot)

    # generalised input forces: wheel traction τ/r forward at the contact points
    B = ca.horzcat(
        ca.mtimes(ca.jacobian(right_c, q).T, fwd) / r, ca.mtimes(ca.jacobian(left_c, q).T, fwd) / r
    )
    # no lateral slip of the axle midpoint: n · ṗ_0 = 0 with n = (−sin θ, cos θ)
    normal = ca.vertcat(-ca.sin(theta), ca.cos(theta))
    A = ca.mtimes(normal.T, ca.jacobian(axle, q))
    S = ca.vertcat(
        ca.horzcat(ca.cos(theta), -a * ca.sin(theta)),
        ca.horzcat(ca.sin(theta), a * ca.cos(theta)),
        ca.horzcat(0, 1),
    )
    S_dot = ca.jacobian(ca.vec(S), q) @ ca.mtimes(S, V)
    S_dot = ca.reshape(S_dot, 3, 2)

    F = fc * ca.tanh(qdot / vs)
    eps = eps_d + w[0:3]

    # reduced model: substitute q̇ = S V
    qdot_v = ca.mtimes(S, V)
    Mv = ca.substitute(M, qdot, qdot_v)
    V_m_v = ca.substitute(V_m, qdot, qdot_v)
    F_v = ca.substitute(F, qdot, qdot_v)
    M_bar = S.T @ Mv @ S
    V_bar = S.T @ (Mv @ S_dot + V_m_v @ S)
    B_bar = S.T @ B
    F_bar = S.T @ F_v
    eps_bar = S.T @ eps
    rhs = B_bar @ tau - V_bar @ V - F_bar - eps_bar
    Vdot = ca.solve(M_bar, rhs) + w[3:5]

    # full constrained model: [M −Aᵀ; A 0] [q̈; λ] = [Bτ − V_m q̇ − F − ε; −Ȧ q̇]
    A_dot_qdot = ca.mtimes(ca.jacobian(ca.mtimes(A, qdot), q), qdot)
    kkt = ca.blockcat([[M, -A.T], [A, ca.SX.zeros(1, 1)]])
    # added accelerations a_v, a_ω enter as the generalised force M S a (Sᵀ M S a = M̄ a)
    accel_force = M @ S @ w[3:5]
    kkt_rhs = ca.vertcat(B @ tau - V_m @ qdot - F - eps + accel_force, -A_dot_qdot)
    sol = ca.solve(kkt, kkt_rhs)
    qddot, lam = sol[0:3], sol[3]

    x = ca.SX.sym("x", 5)
    xdot = ca.vertcat(
        ca.mtimes(ca.substitute(S, q, x[0:3]), x[3:5]),
        ca.substitute(ca.substitute(Vdot, q, x[0:3]), V, x[3:5]),
    )
    extra = ([p_sym] if symbolic_parameters else []) + ([d_sym] if d_val is None else [])
    extra_names = (["p"] if symbolic_parameters else []) + (["d"] if d_val is None else [])

    def fn(name, ins, in_names, outs, out_names, with_w=False):
        ins = list(ins) + extra + ([w] if with_w else [])
        in_names = in_names + extra_names + (["w"] if with_w else [])
        opts = {"default_in": [0.0] * len(ins)} if with_w else {}
        return ca.Function(name, ins, outs, in_names, out_names, opts)

    return DerivedRobotModel(
        com_offset=d_val,
        reference_offset=a_val,
        symbolic_parameters=bool(symbolic_parameters),
        q=q,
        qdot=qdot,
        V=V,
        tau=tau,
        p=p,
        w=w,
        d=d,
        kinetic_energy=T,
        M=M,
        V_m=V_m,
        B=B,
        A=A,
        S=S,
        S_dot=S_dot,
        F=F,
        eps=eps,
        M_bar=M_bar,
        V_bar=V_bar,
        B_bar=B_bar,
        F_bar=F_bar,
        eps_bar=eps_bar,
        matrices=fn(
            "robot_matrices", [q, qdot], ["q", "qdot"], [M, V_m, B, A, S], ["M", "V_m", "B", "A", "S"]
        ),
        reduced_matrices=fn(
            "reduced_matrices",
            [q, V],
            ["q", "V"],
            [M_bar, V_bar, B_bar, F_bar, ca.substitute(eps_bar, w, ca.SX.zeros(5))],
            ["M_bar", "V_bar", "B_bar", "F_bar", "eps_bar"],
        ),
        reduced=fn("reduced_dynamics", [q, V, tau], ["q", "V", "tau"], [Vdot], ["Vdot"], True),
        constrained=fn(
            "constrained_dynamics", [q, qdot, tau], ["q", "qdot", "tau"], [qddot, lam], ["qddot", "lam"], True
        ),
        f=fn("derived_plant", [x, tau], ["x", "u"], [xdot], ["xdot"], True),
    )
