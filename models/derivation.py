"""Symbolic Lagrange derivation of the differential-drive robot (:ref:`model-robot`).

Everything here is *derived* with CasADi SX by the general
:class:`~dmeda_ctrl.models.lagrange.LagrangianSystem` from the kinetic energy, the wheel
geometry and the no-slip condition; nothing of the known result is typed in except the
velocity parametrisation ``S(q)`` (whose correctness the Lagrange module checks: ``A S = 0``).

Geometry and coordinates
------------------------
The body axis points forward; the wheel axle midpoint is ``P_0``; the centre of mass
``P_c`` lies ``d = com_offset`` ahead of ``P_0`` on the body axis. The generalised
coordinates ``q = (x, y, θ)`` locate a reference point ``P`` at distance ``a`` ahead of
``P_0`` (``a = reference_offset``).

The default ``a = 0`` puts q at the axle midpoint, the point the plant
(:mod:`dmeda_ctrl.models.plant`) uses for every d: then ``A = [−sin θ, cos θ, 0]``,
``S = [[cos θ, 0], [sin θ, 0], [0, 1]]``, ``M`` is not diagonal for d ≠ 0 and ``V_m ≠ 0``.
``reference_offset=None`` (a = d) puts q at the centre of mass: only then are the
constraint row ``A(q) = [−sin θ, cos θ, −d]`` and
``S(q) = [[cos θ, −d sin θ], [sin θ, d cos θ], [0, 1]]`` the paper prints consistent (the
no-slip condition holds at the axle midpoint, and a point ``a`` ahead of it has the lateral
velocity ``a θ̇``). The reduced M̄, V̄_m, B̄ are the same for both points; F̄ and ε̄ differ,
because friction and ε are generalised forces on whichever point q denotes.

``d`` is the ``com_offset`` entry of the parameter vector ``p`` (12 entries,
:data:`~dmeda_ctrl.models.plant.PARAMETER_NAMES`), so it stays symbolic with ``p``.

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
and ``V̄_m = m d ω [[0, −1], [1, 0]]``. For d = 0 both inertias are the paper's ``I`` and
the reduced model is exactly the plant of :mod:`dmeda_ctrl.models.plant`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.lagrange import LagrangianSystem
from dmeda_ctrl.models.mechanics import MechanicalModel, christoffel_matrix, lagrange_terms
from dmeda_ctrl.models.plant import PLANT_DISTURBANCES, PLANT_PARAMETERS
from dmeda_ctrl.options import require_finite

__all__ = [
    "DerivedRobotModel",
    "derive_robot",
    "christoffel_matrix",
    "lagrange_terms",
]


@dataclass(frozen=True, eq=False)
class DerivedRobotModel:
    """Symbolic robot model: SX expressions plus named CasADi Functions.

    Attributes
    ----------
    reference_offset : float or None
        a, the offset of the coordinate point ahead of the axle (``None``: equal to d).
    symbolic_parameters : bool
        Whether ``p`` (12, :data:`~dmeda_ctrl.models.plant.PARAMETER_NAMES`) is a Function
        input; if False the parameter values are baked in and ``p`` is not an input.
    q, qdot, V, tau, p, w, d : casadi.SX
        Symbols (``d`` is the ``com_offset`` entry of ``p``; ``p`` is numeric when not
        symbolic).
    kinetic_energy, M, V_m, B, A, S, S_dot, F, eps : casadi.SX
        The general model (``V_m`` in terms of ``qdot``; ``eps = ε_d + w[0:3]``).
    M_bar, V_bar, B_bar, F_bar, eps_bar : casadi.SX
        The reduced model in terms of ``V`` (``q̇ = S V`` substituted).
    matrices : casadi.Function
        ``robot_matrices(q, qdot, [p]) -> (M, V_m, B, A, S)``.
    reduced_matrices : casadi.Function
        ``reduced_matrices(q, V, [p]) -> (M_bar, V_bar, B_bar, F_bar, eps_bar)``
        (``eps_bar`` from ε_d only).
    reduced : casadi.Function
        ``reduced_dynamics(q, V, tau, [p], w) -> Vdot`` (``w`` defaults to 0 by name).
    constrained : casadi.Function
        ``constrained_dynamics(q, qdot, tau, [p], w) -> (qddot, lam)``: the full model
        with the constraint multiplier, solved directly (an independent path).
    f : casadi.Function
        ``derived_plant(x, u, [p], w) -> xdot`` with ``x = (x, y, θ, v, ω)``, the same
        layout as ``plant_model().f`` (and, for ``reference_offset=0``, the same model).
    mechanical : MechanicalModel
        The general Lagrange model it was derived with (inputs ``(τ, f_x, f_y, f_θ)``).
    """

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
    mechanical: MechanicalModel


def _symbols(names: Sequence[str]) -> ca.SX:
    return ca.vertcat(*[ca.SX.sym(n) for n in names])


def _friction_and_disturbance(p: ca.SX, qdot: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Smooth Coulomb friction ``F_c ⊙ tanh(q̇/v_s)`` and the constant disturbance ε_d."""
    ps = PLANT_PARAMETERS.split(p)
    fc = ca.vertcat(ps["friction_x"], ps["friction_y"], ps["friction_theta"])
    eps_d = ca.vertcat(ps["disturbance_x"], ps["disturbance_y"], ps["disturbance_theta"])
    return fc * ca.tanh(qdot / ps["friction_smoothing"]), eps_d


def _robot_system(q: ca.SX, qdot: ca.SX, V: ca.SX, u: ca.SX, p: ca.SX, a: Any) -> LagrangianSystem:
    """The robot as a :class:`LagrangianSystem`: T, wheel forces, no-slip constraint, S(q)."""
    ps = PLANT_PARAMETERS.split(p)
    d, theta = ps["com_offset"], q[2]
    fwd = ca.vertcat(ca.cos(theta), ca.sin(theta))
    right = ca.vertcat(ca.sin(theta), -ca.cos(theta))
    axle = q[0:2] - a * fwd
    com = axle + d * fwd
    half = 0.5 * ps["track_width"]
    com_vel = ca.jtimes(com, q, qdot)
    T = 0.5 * ps["mass"] * ca.dot(com_vel, com_vel) + 0.5 * ps["inertia"] * qdot[2] ** 2
    # generalised forces of the wheel traction τ/r acting forward at the contact points
    contacts = (axle + half * right, axle - half * right)
    B = ca.horzcat(*[ca.jacobian(c, q).T @ fwd / ps["wheel_radius"] for c in contacts])
    # no lateral slip of the axle midpoint: n · ṗ_0 = 0 with n = (−sin θ, cos θ)
    A = ca.vertcat(-ca.sin(theta), ca.cos(theta)).T @ ca.jacobian(axle, q)
    S = ca.vertcat(
        ca.horzcat(ca.cos(theta), -a * ca.sin(theta)),
        ca.horzcat(ca.sin(theta), a * ca.cos(theta)),
        ca.horzcat(0, 1),
    )
    F, eps_d = _friction_and_disturbance(p, qdot)
    return LagrangianSystem(
        q,
        qdot,
        T,
        inputs=u,
        input_map=ca.horzcat(B, -ca.SX.eye(3)),  # (τ, extra generalised disturbance force)
        constraints=A,
        parameters=(p, PLANT_PARAMETERS),
        forces=-(F + eps_d),
        null_space=S,
        reduced_velocities=V,
    )


def derive_robot(
    params: RobotParameters | None = None,
    symbolic_parameters: bool = True,
    reference_offset: float | None = 0.0,
) -> DerivedRobotModel:
    """Derive the general and the reduced robot model symbolically (Lagrange).

    Parameters
    ----------
    params : RobotParameters, optional
        Values baked in when ``symbolic_parameters`` is False (default parameters).
    symbolic_parameters : bool
        Keep the parameter vector ``p`` (with ``com_offset``) a Function input.
    reference_offset : float or None
        Offset a of the coordinate point ahead of the axle midpoint: ``0`` (default) is
        the axle midpoint, as in the plant; ``None`` means a = d (the centre of mass, the
        paper's A and S).

    Returns
    -------
    DerivedRobotModel
        The symbolic matrices of the general and the reduced model (M, B, A, S, …) and the
        Functions evaluating them and the dynamics.
    """
    a_val = (
        None if reference_offset is None else require_finite("reference_offset", reference_offset, ModelError)
    )
    values = np.asarray((params or RobotParameters()).as_vector(), dtype=float)
    q, qdot = _symbols(("x", "y", "theta")), _symbols(("dx", "dy", "dtheta"))
    V, tau = _symbols(("v", "omega")), _symbols(("tau_r", "tau_l"))
    w, p = _symbols(PLANT_DISTURBANCES.names), _symbols(PLANT_PARAMETERS.names)
    d = PLANT_PARAMETERS.split(p)["com_offset"]
    mech = _robot_system(q, qdot, V, ca.vertcat(tau, w[0:3]), p, d if a_val is None else a_val).derive()
    F, eps_d = _friction_and_disturbance(p, qdot)
    S = mech.S
    F_bar = S.T @ ca.substitute(F, qdot, S @ V)
    Vdot = mech.nu_dot + w[3:5]  # added accelerations act on V̇ directly
    # ... and enter the full model as the generalised force M S a (Sᵀ M S a = M̄ a)
    qddot, lam = mech.constrained_solution(mech.M @ S @ w[3:5])
    fn = _function_factory(p, None if symbolic_parameters else values, w)
    x = ca.vertcat(q, V)
    return DerivedRobotModel(
        reference_offset=a_val,
        symbolic_parameters=bool(symbolic_parameters),
        q=q,
        qdot=qdot,
        V=V,
        tau=tau,
        p=p if symbolic_parameters else ca.SX(values),
        w=w,
        d=d if symbolic_parameters else ca.SX(values[PLANT_PARAMETERS.index("com_offset")]),
        kinetic_energy=mech.kinetic,
        M=mech.M,
        V_m=mech.C,
        B=mech.B[:, 0:2],
        A=mech.A,
        S=S,
        S_dot=mech.S_dot,
        F=F,
        eps=eps_d + w[0:3],
        M_bar=mech.M_bar,
        V_bar=mech.C_bar,
        B_bar=mech.B_bar[:, 0:2],
        F_bar=F_bar,
        eps_bar=S.T @ (eps_d + w[0:3]),
        matrices=fn(
            "robot_matrices", [q, qdot], [mech.M, mech.C, mech.B[:, 0:2], mech.A, S], "q qdot -> M V_m B A S"
        ),
        reduced_matrices=fn(
            "reduced_matrices",
            [q, V],
            [mech.M_bar, mech.C_bar, mech.B_bar[:, 0:2], F_bar, S.T @ eps_d],
            "q V -> M_bar V_bar B_bar F_bar eps_bar",
        ),
        reduced=fn("reduced_dynamics", [q, V, tau], [Vdot], "q V tau -> Vdot", with_w=True),
        constrained=fn(
            "constrained_dynamics", [q, qdot, tau], [qddot, lam], "q qdot tau -> qddot lam", with_w=True
        ),
        f=fn("derived_plant", [x, tau], [ca.vertcat(S @ V, Vdot)], "x u -> xdot", with_w=True),
        mechanical=mech,
    )


def _function_factory(p: ca.SX, values: np.ndarray | None, w: ca.SX) -> Any:
    """``fn(name, ins, outs, names, with_w)``: a named Function with ``p`` (or its values) and ``w``.

    *names* is ``"in1 in2 -> out1 out2"``; ``p`` (symbolic parameters) and ``w`` (with a
    default of 0) are appended to the inputs.
    """

    def fn(name: str, ins: list[ca.SX], outs: list[ca.SX], names: str, with_w: bool = False) -> ca.Function:
        in_part, out_part = names.split("->")
        in_names = in_part.split()
        if values is None:
            ins, in_names = [*ins, p], [*in_names, "p"]
        else:
            outs = [ca.substitute(o, p, ca.SX(values)) for o in outs]
        if with_w:
            ins, in_names = [*ins, w], [*in_names, "w"]
        opts = {"default_in": [0.0] * len(ins)} if with_w else {}
        return ca.Function(name, ins, outs, in_names, out_part.split(), opts)

    return fn
