"""The derived equations of motion of a mechanical system (the result of the Lagrange module).

:class:`MechanicalModel` holds, as CasADi SX expressions, ``M(q)``, the Coriolis matrix
``C(q, q̇)`` (from the Christoffel symbols of M, :func:`christoffel_matrix`), the gravity
vector, the input matrix, the Pfaffian constraints and their null space, the reduced
(null-space) dynamics and the constrained (KKT) accelerations, plus the named CasADi
Functions built from them (``ode``, ``matrices``, ...) and the state/input/parameter
layouts. It is produced by :meth:`dmeda_ctrl.models.lagrange.LagrangianSystem.derive`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from dmeda_ctrl.layouts import Layout

__all__ = ["MechanicalModel", "christoffel_matrix", "lagrange_terms", "kkt_solution", "STATE_GROUPS"]

STATE_GROUPS = ("coordinates", "velocities")


def christoffel_matrix(mass_matrix: ca.SX, q: ca.SX, qdot: ca.SX) -> ca.SX:
    """Coriolis/centrifugal matrix ``C`` of *mass_matrix* from its Christoffel symbols.

    ``C[k, j] = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i``, so that ``C q̇`` are
    the velocity-product terms of the Euler–Lagrange equations and ``Ṁ − 2C`` is skew.

    Parameters
    ----------
    mass_matrix : casadi.SX
        Symmetric n×n mass matrix M(q).
    q, qdot : casadi.SX
        Coordinates and velocities (n symbols each).

    Returns
    -------
    casadi.SX
        The n×n matrix C(q, q̇).
    """
    n = q.numel()
    dm = [ca.jacobian(mass_matrix[:, j], q) for j in range(n)]  # dm[j][k, i] = ∂M_kj/∂q_i
    cm = ca.SX.zeros(n, n)
    for k in range(n):
        for j in range(n):
            acc: ca.SX = ca.SX(0)
            for i in range(n):
                acc += 0.5 * (dm[j][k, i] + dm[i][k, j] - dm[j][i, k]) * qdot[i]
            cm[k, j] = acc
    return cm


def lagrange_terms(kinetic_energy: ca.SX, q: ca.SX, qdot: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(M, h)`` with ``d/dt ∂T/∂q̇ − ∂T/∂q = M q̈ + h`` (h: the velocity-product terms).

    Parameters
    ----------
    kinetic_energy : casadi.SX
        Scalar T(q, q̇).
    q, qdot : casadi.SX
        Coordinates and velocities.

    Returns
    -------
    (casadi.SX, casadi.SX)
        ``M = ∂²T/∂q̇²`` and ``h = (∂²T/∂q̇∂q) q̇ − ∂T/∂q``.
    """
    dT_dqdot = ca.gradient(kinetic_energy, qdot)
    mass = ca.jacobian(dT_dqdot, qdot)
    h = ca.mtimes(ca.jacobian(dT_dqdot, q), qdot) - ca.gradient(kinetic_energy, q)
    return mass, h


# --------------------------------------------------------------------------- the model
@dataclass(frozen=True, eq=False)
class MechanicalModel:
    """The derived equations of a :class:`LagrangianSystem` (SX expressions + Functions).

    Attributes
    ----------
    q, dq, u, p : casadi.SX
        Coordinates, velocities, inputs and parameters (symbols).
    nu : casadi.SX
        Independent velocities ν with ``q̇ = S ν`` (``dq`` itself without constraints).
    kinetic, potential, dissipation : casadi.SX
        T(q, q̇), V(q), D(q, q̇).
    M, C, G : casadi.SX
        Mass matrix, Coriolis/centrifugal matrix (Christoffel; ``C q̇`` is the term),
        gravity vector ``∂V/∂q``.
    dissipative_force : casadi.SX
        ``∂D/∂q̇``.
    Q, B : casadi.SX
        Generalised force of the inputs and the extra forces, and ``B = ∂Q/∂u``.
    A, S, S_dot : casadi.SX
        Constraint matrix (0×n without constraints), null-space basis (identity without
        constraints) and its time derivative along ``q̇ = S ν``.
    M_bar, C_bar, B_bar : casadi.SX
        Reduced ``SᵀMS``, ``Sᵀ(MṠ + CS)`` and ``SᵀB`` in terms of ``(q, ν)``.
    qddot, multipliers : casadi.SX
        Accelerations and constraint multipliers λ of the full model in terms of
        ``(q, q̇, u, p)`` (the KKT system solved directly for a constrained system).
    nu_dot : casadi.SX
        Reduced accelerations ν̇ in terms of ``(q, ν, u, p)``.
    states, inputs, parameters : Layout
        Names (and parameter defaults) of ``x = (q, q̇)`` or ``(q, ν)`` (groups
        :data:`STATE_GROUPS`), ``u`` and ``p``.

    See Also
    --------
    dmeda_ctrl.models.lagrange.LagrangianSystem : Builds it (``LagrangianSystem.derive``).

    Examples
    --------
    A pendulum of length 1 m, mass 1 kg and a torque input:

    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> th, w, tau = ca.SX.sym("theta"), ca.SX.sym("omega"), ca.SX.sym("tau")
    >>> model = dc.LagrangianSystem(th, w, kinetic=0.5 * w**2, potential=-9.81 * ca.cos(th), inputs=tau).derive()
    >>> model.states.names
    ('theta', 'omega')
    >>> matrices = ca.Function("m", [th], [model.M, model.G])
    >>> [float(value) for value in matrices(0.1)]        # M = m l², G = ∂V/∂θ = g sin θ
    [1.0, 0.979...]
    >>> float(model.ode()([0.1, 0.0], [0.0], [])[1])    # released at rest: θ̈ = -g sin θ
    -0.979...
    """

    q: ca.SX
    dq: ca.SX
    nu: ca.SX
    u: ca.SX
    p: ca.SX
    kinetic: ca.SX
    potential: ca.SX
    dissipation: ca.SX
    M: ca.SX
    C: ca.SX
    G: ca.SX
    dissipative_force: ca.SX
    Q: ca.SX
    B: ca.SX
    A: ca.SX
    S: ca.SX
    S_dot: ca.SX
    M_bar: ca.SX
    C_bar: ca.SX
    B_bar: ca.SX
    qddot: ca.SX
    multipliers: ca.SX
    nu_dot: ca.SX
    states: Layout
    inputs: Layout
    parameters: Layout

    @property
    def constrained(self) -> bool:
        """True when the system has Pfaffian constraints (the ODE is then in ``(q, ν)``)."""
        return self.A.size1() > 0

    @property
    def n(self) -> int:
        """Number of generalised coordinates."""
        return int(self.q.numel())

    @property
    def p0(self) -> np.ndarray:
        """Default parameter vector."""
        return self.parameters.defaults

    def ode(self) -> ca.Function:
        """The equations of motion as ``ode(x, u, p) -> xdot``.

        Returns
        -------
        casadi.Function
            ``casadi.Function('ode', [x, u, p], [xdot], ['x', 'u', 'p'], ['xdot'])`` with
            ``x = (q, q̇)``, or ``x = (q, ν)`` and ``q̇ = S ν`` for a constrained system.
        """
        x = ca.vertcat(self.q, self.nu)
        xdot = ca.vertcat(self.S @ self.nu, self.nu_dot)
        return ca.Function("ode", [x, self.u, self.p], [xdot], ["x", "u", "p"], ["xdot"])

    def matrices(self) -> ca.Function:
        """``mechanical_matrices(q, dq, u, p) -> (M, C, G, B, A, S)``.

        Returns
        -------
        casadi.Function
            The matrices of the full model (``u`` only matters for a nonlinear input map).
        """
        outs = [self.M, self.C, self.G, self.B, self.A, self.S]
        return ca.Function(
            "mechanical_matrices",
            [self.q, self.dq, self.u, self.p],
            outs,
            ["q", "dq", "u", "p"],
            ["M", "C", "G", "B", "A", "S"],
        )

    def reduced_matrices(self) -> ca.Function:
        """``reduced_matrices(q, nu, u, p) -> (M_bar, C_bar, B_bar)``.

        Returns
        -------
        casadi.Function
            The reduced (null-space) matrices; without constraints they equal M, C, B.
        """
        return ca.Function(
            "reduced_matrices",
            [self.q, self.nu, self.u, self.p],
            [self.M_bar, self.C_bar, self.B_bar],
            ["q", "nu", "u", "p"],
            ["M_bar", "C_bar", "B_bar"],
        )

    def constrained_dynamics(self) -> ca.Function:
        """``constrained_dynamics(q, dq, u, p) -> (qddot, lam)`` of the full model.

        Returns
        -------
        casadi.Function
            The KKT solution (an independent path to the reduced ODE).
        """
        return ca.Function(
            "constrained_dynamics",
            [self.q, self.dq, self.u, self.p],
            [self.qddot, self.multipliers],
            ["q", "dq", "u", "p"],
            ["qddot", "lam"],
        )

    def energy(self) -> ca.Function:
        """``energy(q, dq, p) -> (T, V)``.

        Returns
        -------
        casadi.Function
            Kinetic and potential energy (for conservation checks).
        """
        return ca.Function(
            "energy", [self.q, self.dq, self.p], [self.kinetic, self.potential], ["q", "dq", "p"], ["T", "V"]
        )

    def constrained_solution(self, extra_force: ca.SX | None = None) -> tuple[ca.SX, ca.SX]:
        """KKT solution ``(q̈, λ)`` with an extra generalised force added to the right-hand side.

        Parameters
        ----------
        extra_force : casadi.SX, optional
            n-vector added to ``Q`` (e.g. a disturbance written in other symbols).

        Returns
        -------
        (casadi.SX, casadi.SX)
            Accelerations and multipliers.
        """
        extra = ca.SX.zeros(self.n) if extra_force is None else extra_force
        rhs = self.Q + extra - self.C @ self.dq - self.G - self.dissipative_force
        return kkt_solution(self.M, self.A, rhs, self.q, self.dq)


def kkt_solution(M: ca.SX, A: ca.SX, rhs: ca.SX, q: ca.SX, dq: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Solve ``[M −Aᵀ; A 0] [q̈; λ] = [rhs; −Ȧ q̇]`` (plain ``M q̈ = rhs`` without constraints).

    Parameters
    ----------
    M : casadi.SX
        Mass matrix (n×n).
    A : casadi.SX
        Constraint matrix (k×n, k may be 0).
    rhs : casadi.SX
        Generalised forces (n).
    q, dq : casadi.SX
        Coordinates and velocities (for Ȧ q̇).

    Returns
    -------
    (casadi.SX, casadi.SX)
        Accelerations q̈ and multipliers λ (k).
    """
    k = A.size1()
    if k == 0:
        return ca.solve(M, rhs), ca.SX(0, 1)
    a_dot_dq = ca.jtimes(A @ dq, q, dq)
    kkt = ca.blockcat([[M, -A.T], [A, ca.SX.zeros(k, k)]])
    sol = ca.solve(kkt, ca.vertcat(rhs, -a_dot_dq))
    return sol[: M.size1()], sol[M.size1() :]
