"""Lagrangian mechanics of any system: from T, V, D and constraints to a named ODE Function.

Bring your own model: write the kinetic energy ``T(q, q̇)``, the potential ``V(q)``, a
Rayleigh dissipation function ``D(q, q̇)`` and the generalised forces of the inputs in
CasADi SX, and :class:`LagrangianSystem` derives the equations of motion::

    M(q) q̈ + C(q, q̇) q̇ + G(q) + ∂D/∂q̇ = Q(q, q̇, u) + A(q)ᵀ λ,      A(q) q̇ = 0

* ``M = ∂²T/∂q̇²`` (T must be the quadratic form ½ q̇ᵀ M(q) q̇; M positive definite);
* ``C`` from the Christoffel symbols of M (so ``Ṁ − 2C`` is skew);
* ``G = ∂V/∂q``;
* ``Q = B(q) u + forces`` with ``B = input_map`` (a matrix) or ``Q = input_map(q, u)``
  (a callable) and optional non-conservative ``forces(q, q̇, u, p)``;
* Pfaffian constraints ``A(q) q̇ = 0`` with multipliers λ. With constraints the velocities
  are ``q̇ = S(q) ν`` for a null-space basis S (``A S = 0``, given or computed by
  coordinate partitioning) and the reduced dynamics are
  ``M̄ ν̇ + C̄ ν = Sᵀ(Q − G − ∂D/∂q̇)`` with ``M̄ = SᵀMS``, ``C̄ = Sᵀ(MṠ + CS)``.

:meth:`LagrangianSystem.derive` returns a frozen :class:`MechanicalModel` with all of these
as SX expressions, named CasADi Functions, state/input/parameter
:class:`~dmeda_ctrl.layouts.Layout` objects, and :meth:`MechanicalModel.ode`::

    casadi.Function('ode', [x, u, p], [xdot], ['x', 'u', 'p'], ['xdot'])

with ``x = (q, q̇)`` (``x = (q, ν)`` for a constrained system). Signal names are the names
of the SX symbols (``ca.SX.sym("theta")`` is the state ``theta``), so they must be C/FMI
identifiers and must not collide.

Example (a pendulum)::

    th, dth, tau = ca.SX.sym("theta"), ca.SX.sym("dtheta"), ca.SX.sym("tau")
    m, l, g = ca.SX.sym("m"), ca.SX.sym("l"), ca.SX.sym("g")
    model = LagrangianSystem(th, dth, kinetic=0.5 * m * l**2 * dth**2,
                             potential=-m * g * l * ca.cos(th), inputs=tau,
                             input_map=ca.SX(1), parameters={"m": 1.0, "l": 0.5, "g": 9.81}).derive()
    ode = model.ode()          # ode(x=[theta, dtheta], u=[tau], p=[m, l, g])
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import NAME_PATTERN, Layout, Signal, layout

from .mechanics import STATE_GROUPS, MechanicalModel, christoffel_matrix, kkt_solution, lagrange_terms

__all__ = [
    "LagrangianSystem",
    "MechanicalModel",
    "christoffel_matrix",
    "lagrange_terms",
    "STATE_GROUPS",
]

#: Relative tolerance of the numerical structure checks (quadratic T, A S = 0, ranks).
_CHECK_TOL = 1e-9


# --------------------------------------------------------------------------- validation
def _symbol_vector(arg: str, value: Any, allow_empty: bool = False) -> ca.SX:
    """A dense SX column of distinct symbolic primitives (scalars become 1-vectors)."""
    if not isinstance(value, ca.SX):
        raise ModelError(f"{arg} must be a casadi.SX vector of symbols, got {type(value).__name__}")
    if value.size2() != 1 and value.size1() == 1 and value.numel() > 0:
        value = value.T
    if value.size2() != 1 or not value.is_dense() or (value.numel() == 0 and not allow_empty):
        raise ModelError(f"{arg} must be a dense n x 1 casadi.SX vector of symbols, got shape {value.shape}")
    for i in range(value.numel()):
        if not value[i].is_symbolic():
            raise ModelError(f"{arg}: entry {i} is an expression ({value[i]}), not a symbol")
    return value


def _names(arg: str, vec: ca.SX) -> list[str]:
    names = [vec[i].name() for i in range(vec.numel())]
    for n in names:
        if not NAME_PATTERN.match(n):
            raise ModelError(f"{arg}: symbol name {n!r} is not an identifier (letters, digits, _)")
    return names


def _expression(arg: str, value: Any, shape: tuple[int, int] | None = None) -> ca.SX:
    """*value* (number, array, DM or SX) as SX, optionally of a required shape."""
    if isinstance(value, bool) or value is None:
        raise ModelError(f"{arg} must be a casadi.SX expression or a number, got {value!r}")
    try:
        expr = value if isinstance(value, ca.SX) else ca.SX(ca.DM(value))
    except (NotImplementedError, TypeError, ValueError, RuntimeError):
        raise ModelError(
            f"{arg} must be a casadi.SX expression or numbers, got {type(value).__name__}"
        ) from None
    if expr.is_constant() and not np.all(np.isfinite(np.asarray(ca.DM(expr), dtype=float))):
        raise ModelError(f"{arg} has non-finite entries")
    if shape is not None and expr.shape != shape:
        if shape[1] == 1 and expr.shape == (1, shape[0]):
            return expr.T
        raise ModelError(
            f"{arg} must have shape {shape[0]} x {shape[1]}, got {expr.shape[0]} x {expr.shape[1]}"
        )
    return ca.densify(expr)


def _free_symbols(exprs: Mapping[str, ca.SX]) -> dict[str, list[ca.SX]]:
    """For each argument name, its free symbols."""
    return {arg: list(ca.symvar(e)) if e.numel() else [] for arg, e in exprs.items()}


def _contains(vec: ca.SX, sym: ca.SX) -> bool:
    return any(ca.is_equal(vec[i], sym) for i in range(vec.numel()))


def _parameter_layout(value: Any, names: Sequence[str] | None) -> Layout:
    """A parameter Layout from a Layout, a name -> default mapping or (with *names*) defaults."""
    if isinstance(value, Layout):
        return value.renamed("p", "parameter")
    if isinstance(value, Mapping):
        if names is not None:
            missing = [n for n in names if n not in value]
            unknown = [str(k) for k in value if k not in names]
            if missing:
                raise ModelError(f"parameters: no default for {', '.join(map(repr, missing))}")
            if unknown:
                raise ModelError(f"parameters: {', '.join(map(repr, unknown))} not in the parameter vector")
        pairs = [(str(k), v) for k, v in value.items()] if names is None else [(n, value[n]) for n in names]
    elif names is not None and not isinstance(value, (str, bytes)):
        try:
            defaults = np.asarray(value, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ModelError("parameters: defaults must be numbers") from None
        if defaults.size != len(names):
            raise ModelError(f"parameters: {len(names)} symbols but {defaults.size} defaults")
        pairs = list(zip(names, defaults))
    else:
        raise ModelError(
            "parameters must be a Layout, a mapping name -> default, or (SX vector, Layout | mapping | "
            f"defaults); got {type(value).__name__}"
        )
    try:
        return layout("p", [Signal(n, "", "", float(v)) for n, v in pairs]).titled("parameter")
    except (TypeError, ValueError) as exc:  # ModelError is a ValueError
        raise ModelError(f"parameters: {exc}") from None


def _parameters(value: Any, free: Mapping[str, list[ca.SX]]) -> tuple[ca.SX, Layout]:
    """The parameter symbols and their Layout (symbols matched by name when not given)."""
    if value is None:
        return ca.SX(0, 1), Layout("p", (), title="parameter")
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], ca.SX):
        p = _symbol_vector("parameters", value[0], allow_empty=True)
        spec = value[1]
        lay = _parameter_layout(spec, None if isinstance(spec, Layout) else _names("parameters", p))
        if lay.size != p.numel():
            raise ModelError(f"parameters: the Layout has {lay.size} entries but the vector {p.numel()}")
        return p, lay
    lay = _parameter_layout(value, None)
    by_name: dict[str, ca.SX] = {}
    for syms in free.values():
        for s in syms:
            other = by_name.setdefault(s.name(), s)
            if not ca.is_equal(other, s):
                raise ModelError(f"parameters: two different symbols are both named {s.name()!r}")
    p = ca.vertcat(*[by_name.get(n, ca.SX.sym(n)) for n in lay.names]) if lay.size else ca.SX(0, 1)
    return p, lay


def _signal_layout(name: str, names: Sequence[str], units: Mapping[str, str]) -> Layout:
    return layout(name, [Signal(n, str(units.get(n, ""))) for n in names])


# --------------------------------------------------------------------------- the system
class LagrangianSystem:
    """A mechanical system given by its energies, input map and constraints.

    Parameters
    ----------
    q, dq : casadi.SX
        Generalised coordinates and velocities: n distinct SX symbols each (their names
        become the state names).
    kinetic : casadi.SX
        Kinetic energy T(q, q̇, p), a positive-definite quadratic form in q̇.
    potential : casadi.SX or float
        Potential energy V(q, p) (default 0).
    dissipation : casadi.SX or float
        Rayleigh dissipation function D(q, q̇, p); its force ``∂D/∂q̇`` opposes the motion.
    inputs : casadi.SX, optional
        Input symbols u (m); their names become the input names.
    input_map : matrix, casadi.SX or callable, optional
        ``B(q, p)`` (n×m, generalised force ``B u``) or ``input_map(q, u) -> Q`` (n). Default:
        the identity when m = n.
    constraints : matrix or casadi.SX, optional
        Pfaffian constraint matrix A(q, p) (k×n, ``A q̇ = 0``, full row rank).
    parameters : Layout, mapping or (casadi.SX, Layout | mapping | defaults), optional
        Parameters p with names and defaults. A Layout or a ``name -> default`` mapping
        picks the symbols of that name used in the expressions; with an explicit SX vector
        the Layout gives the names, a mapping (by symbol name) or a sequence the defaults.
        Every free symbol of the expressions must be a coordinate, velocity, input or
        parameter.
    forces : casadi.SX, optional
        Further generalised forces (n) in ``(q, q̇, u, p)``, e.g. smooth Coulomb friction.
    null_space : casadi.SX, optional
        Basis S(q) (n×(n−k)) of the null space of A, used for the reduced dynamics
        (checked: ``A S = 0`` and full rank). Default: coordinate partitioning, where the
        velocities of the k coordinates with the best-conditioned columns of A at the
        check point are eliminated (valid near that point).
    reduced_velocities : casadi.SX, optional
        Symbols ν (n−k) with ``q̇ = S ν`` (names of the reduced velocity states). Default:
        the independent entries of ``dq`` (partitioning) or ``nu_1, …`` (given S).
    units : mapping of str to str, optional
        Units of the signals by name (states, inputs, parameters), e.g. ``{"x": "m"}``.

    See Also
    --------
    dmeda_ctrl.models.mechanics.MechanicalModel : The derived equations (:meth:`derive`).
    dmeda_ctrl.models.adrc.adrc_controller : Close a loop around the derived model.
    dmeda_ctrl.analysis.linearisation.linearise : Linearise it at an operating point.
    dmeda_ctrl.fmu.export.export_model : Export it as an FMU.

    Examples
    --------
    A mass of 2 kg on a spring of 8 N/m, pushed by a force F:

    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> x, v, F = ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("F")
    >>> system = dc.LagrangianSystem(x, v, kinetic=0.5 * 2.0 * v**2, potential=0.5 * 8.0 * x**2, inputs=F)
    >>> model = system.derive()
    >>> model.states.names, model.inputs.names
    (('x', 'v'), ('F',))
    >>> model.ode()([1.0, 0.0], [0.0], []).full().ravel().tolist()   # at x = 1 m: a = -k x / m
    [0.0, -4.0]
    """

    def __init__(
        self,
        q: ca.SX,
        dq: ca.SX,
        kinetic: ca.SX,
        potential: ca.SX | float = 0,
        dissipation: ca.SX | float = 0,
        inputs: ca.SX | None = None,
        input_map: Any = None,
        constraints: Any = None,
        parameters: Any = None,
        *,
        forces: ca.SX | None = None,
        null_space: ca.SX | None = None,
        reduced_velocities: ca.SX | None = None,
        units: Mapping[str, str] | None = None,
    ) -> None:
        self.q = _symbol_vector("q", q)
        self.dq = _symbol_vector("dq", dq)
        n = self.q.numel()
        if self.dq.numel() != n:
            raise ModelError(f"dq must have as many entries as q ({n}), got {self.dq.numel()}")
        self.u = ca.SX(0, 1) if inputs is None else _symbol_vector("inputs", inputs)
        self.kinetic = _expression("kinetic", kinetic, (1, 1))
        self.potential = _expression("potential", potential, (1, 1))
        self.dissipation = _expression("dissipation", dissipation, (1, 1))
        self.Q_u = self._input_force(input_map)
        self.forces = ca.SX.zeros(n) if forces is None else _expression("forces", forces, (n, 1))
        self.A = ca.SX(0, n) if constraints is None else self._constraints(constraints)
        self.null_space = None if null_space is None else self._null_space(null_space)
        self.nu_given = (
            None if reduced_velocities is None else _symbol_vector("reduced_velocities", reduced_velocities)
        )
        if self.nu_given is not None and self.A.size1() == 0:
            raise ModelError("reduced_velocities needs constraints")
        if self.nu_given is not None and self.nu_given.numel() != n - self.A.size1():
            raise ModelError(
                f"reduced_velocities must have n - k = {n - self.A.size1()} entries, got {self.nu_given.numel()}"
            )
        exprs = {
            "kinetic": self.kinetic,
            "potential": self.potential,
            "dissipation": self.dissipation,
            "input_map": self.Q_u,
            "forces": self.forces,
            "constraints": self.A,
            "null_space": ca.SX(0, 1) if self.null_space is None else self.null_space,
        }
        known = ca.vertcat(self.q, self.dq, self.u)
        free = {a: [s for s in syms if not _contains(known, s)] for a, syms in _free_symbols(exprs).items()}
        self.p, self.parameter_layout = _parameters(parameters, free)
        self._check_names()
        self._check_symbols(exprs)
        self.units = dict(units or {})

    # ------------------------------------------------------------------ pieces
    def _input_force(self, input_map: Any) -> ca.SX:
        n, m = self.q.numel(), self.u.numel()
        if input_map is None:
            if m == 0:
                return ca.SX.zeros(n)
            if m != n:
                raise ModelError(f"input_map is needed: {m} inputs for {n} coordinates")
            return self.u
        if m == 0:
            raise ModelError("input_map given without inputs")
        if callable(input_map):
            try:
                out = input_map(self.q, self.u)
            except Exception as exc:  # the user's callable failed: say where
                raise ModelError(f"input_map(q, u) failed: {exc}") from exc
            return _expression("input_map(q, u)", out, (n, 1))
        return _expression("input_map", input_map, (n, m)) @ self.u

    def _constraints(self, constraints: Any) -> ca.SX:
        n = self.q.numel()
        A = _expression("constraints", constraints)
        if A.size2() != n:
            raise ModelError(f"constraints must have n = {n} columns (one per coordinate), got {A.size2()}")
        if not 0 < A.size1() < n:
            raise ModelError(f"constraints must have between 1 and {n - 1} rows, got {A.size1()}")
        return A

    def _null_space(self, null_space: Any) -> ca.SX:
        n, k = self.q.numel(), self.A.size1()
        if k == 0:
            raise ModelError("null_space needs constraints")
        return _expression("null_space", null_space, (n, n - k))

    def _check_symbols(self, exprs: Mapping[str, ca.SX]) -> None:
        allowed = {
            "kinetic": (self.q, self.dq, self.p),
            "potential": (self.q, self.p),
            "dissipation": (self.q, self.dq, self.p),
            "input_map": (self.q, self.dq, self.u, self.p),
            "forces": (self.q, self.dq, self.u, self.p),
            "constraints": (self.q, self.p),
            "null_space": (self.q, self.p),
        }
        roles = {"q": self.q, "dq": self.dq, "inputs": self.u, "parameters": self.p}
        for arg, syms in _free_symbols(exprs).items():
            ok = ca.vertcat(*allowed[arg])
            for s in syms:
                if _contains(ok, s):
                    continue
                role = next((r for r, v in roles.items() if _contains(v, s)), None)
                if role is None:
                    raise ModelError(
                        f"{arg} uses the symbol {s.name()!r}, which is not in q, dq, inputs or parameters "
                        "(declare it with a default in parameters)"
                    )
                raise ModelError(f"{arg} must not depend on {role} (it uses {s.name()!r})")

    def _check_names(self) -> None:
        groups = {"q": _names("q", self.q), "dq": _names("dq", self.dq), "inputs": _names("inputs", self.u)}
        if self.nu_given is not None:
            groups["reduced_velocities"] = _names("reduced_velocities", self.nu_given)
        groups["parameters"] = list(self.parameter_layout.names)
        seen: dict[str, str] = {}
        for arg, names in groups.items():
            for name in names:
                if name in STATE_GROUPS:
                    raise ModelError(f"{arg}: the name {name!r} is reserved for a state group")
                if name in seen:
                    raise ModelError(f"names collide: {name!r} is in {seen[name]} and in {arg}")
                seen.setdefault(name, arg)

    # ------------------------------------------------------------------ derivation
    def derive(self, q0: Sequence[float] | None = None) -> MechanicalModel:
        """Derive M, C, G, B, A, S, the reduced dynamics and the ODE.

        Parameters
        ----------
        q0 : sequence of float, optional
            Point (with the parameter defaults) where M is checked to be positive definite,
            A to have full rank and the null-space partition is chosen (default q = 0).

        Returns
        -------
        MechanicalModel
            The mass, Coriolis and gravity terms, the reduced dynamics and the ODE
            (:meth:`MechanicalModel.ode`) with the state/input/parameter names.

        Raises
        ------
        ModelError
            T not quadratic in q̇ or M singular at the check point, A rank deficient, or a
            given null space with ``A S ≠ 0``.
        """
        n = self.q.numel()
        point = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float).ravel()
        if point.size != n or not np.all(np.isfinite(point)):
            raise ModelError(f"q0 must be {n} finite numbers")
        M, _h = lagrange_terms(self.kinetic, self.q, self.dq)
        self._check_kinetic(M, point)
        C = christoffel_matrix(M, self.q, self.dq)
        G = ca.gradient(self.potential, self.q)
        dforce = ca.gradient(self.dissipation, self.dq)
        Q = self.Q_u + self.forces
        B = ca.jacobian(Q, self.u) if self.u.numel() else ca.SX(n, 0)
        S, nu = self._reduction(point)
        qdd, lam = kkt_solution(M, self.A, Q - C @ self.dq - G - dforce, self.q, self.dq)
        dq_nu = S @ nu
        S_dot = ca.reshape(ca.jtimes(ca.vec(S), self.q, dq_nu), S.size1(), S.size2())

        def sub(expr: ca.SX) -> ca.SX:
            return ca.substitute(expr, self.dq, dq_nu)

        M_bar = S.T @ M @ S
        C_bar = S.T @ (M @ S_dot + sub(C) @ S)
        rhs = S.T @ sub(Q - G - dforce) - C_bar @ nu
        self._check_spd("reduced mass matrix S'MS", M_bar, point)
        velocities = _signal_layout("velocities", _names("velocities", nu), self.units)
        coords = _signal_layout("coordinates", _names("q", self.q), self.units)
        return MechanicalModel(
            q=self.q,
            dq=self.dq,
            nu=nu,
            u=self.u,
            p=self.p,
            kinetic=self.kinetic,
            potential=self.potential,
            dissipation=self.dissipation,
            M=M,
            C=C,
            G=G,
            dissipative_force=dforce,
            Q=Q,
            B=B,
            A=self.A,
            S=S,
            S_dot=S_dot,
            M_bar=M_bar,
            C_bar=C_bar,
            B_bar=S.T @ sub(B),
            qddot=qdd,
            multipliers=lam,
            nu_dot=ca.solve(M_bar, rhs),
            states=Layout.concat("x", coordinates=coords, velocities=velocities).titled("state"),
            inputs=_signal_layout("u", _names("inputs", self.u), self.units).titled("input"),
            parameters=self._unit_parameters(),
        )

    def _unit_parameters(self) -> Layout:
        sig = [dataclasses.replace(s, unit=self.units.get(s.name, s.unit)) for s in self.parameter_layout]
        return Layout("p", tuple(sig), title="parameter")

    def _evaluator(self, exprs: Sequence[ca.SX]) -> ca.Function:
        return ca.Function("check", [self.q, self.dq, self.u, self.p], list(exprs))

    def _sample_points(self, point: np.ndarray, count: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
        rng = np.random.default_rng(20240531)  # fixed: the checks are deterministic
        n = self.q.numel()
        return [(point + 0.3 * rng.standard_normal(n), rng.standard_normal(n)) for _ in range(count)]

    def _check_kinetic(self, M: ca.SX, point: np.ndarray) -> None:
        if ca.depends_on(M, self.dq):
            raise ModelError("kinetic must be quadratic in dq: its Hessian in dq depends on dq")
        grad = ca.gradient(self.kinetic, self.dq)
        at_rest = ca.substitute(self.kinetic, self.dq, ca.SX.zeros(self.dq.numel()))
        check = self._evaluator([grad - M @ self.dq, grad, at_rest, self.kinetic])
        p0, u0 = self.parameter_layout.defaults, np.zeros(self.u.numel())
        for qs, dqs in self._sample_points(point):
            lin, full, t0, t = (np.asarray(v, dtype=float).ravel() for v in check(qs, dqs, u0, p0))
            if not np.all(np.isfinite(np.concatenate([full, t]))):
                raise ModelError(f"kinetic is not finite at q = {np.round(qs, 4).tolist()}")
            scale = 1.0 + np.abs(full).max(initial=0.0) + abs(float(t[0]))
            if max(np.abs(lin).max(initial=0.0), abs(float(t0[0]))) > _CHECK_TOL * scale:
                raise ModelError(
                    "kinetic must be a quadratic form 1/2 dq' M(q) dq: it has terms of order 0 or 1 in dq"
                )
        self._check_spd("mass matrix M", M, point)

    def _check_spd(self, what: str, matrix: ca.SX, point: np.ndarray) -> None:
        value = self._numeric(matrix, point)
        sym = 0.5 * (value + value.T)
        eig = np.linalg.eigvalsh(sym) if sym.size else np.ones(1)
        # relative to the largest eigenvalue: one at the rounding level of the others makes
        # the matrix numerically singular (M⁻¹ would amplify rounding errors by 1e12)
        if not np.all(np.isfinite(eig)) or eig.min() <= 1e-12 * max(1.0, float(np.abs(eig).max())):
            raise ModelError(
                f"kinetic: the {what} is singular or not positive definite at q = {point.tolist()} "
                f"(eigenvalues {np.round(eig, 6).tolist()}); T must be positive definite in dq"
            )

    def _numeric(self, expr: ca.SX, point: np.ndarray, dq: np.ndarray | None = None) -> np.ndarray:
        f = self._evaluator([expr])
        dqv = np.zeros(self.dq.numel()) if dq is None else dq
        val = f(point, dqv, np.zeros(self.u.numel()), self.parameter_layout.defaults)
        return np.asarray(ca.densify(val), dtype=float).reshape(expr.shape)

    def _reduction(self, point: np.ndarray) -> tuple[ca.SX, ca.SX]:
        """Null-space basis S and the reduced velocity symbols ν."""
        n, k = self.q.numel(), self.A.size1()
        if k == 0:
            return ca.SX.eye(n), self.dq
        a0 = self._numeric(self.A, point)
        if np.linalg.matrix_rank(a0, tol=_CHECK_TOL * max(1.0, float(np.abs(a0).max()))) < k:
            raise ModelError(f"constraints: A(q) is rank deficient at q = {point.tolist()}")
        if self.null_space is not None:
            S = self.null_space
            for qs, _dqs in [(point, None), *self._sample_points(point)]:
                a_s, s_v = self._numeric(self.A @ S, qs), self._numeric(S, qs)
                scale = max(1.0, float(np.abs(self._numeric(self.A, qs)).max()) * float(np.abs(s_v).max()))
                if np.abs(a_s).max() > _CHECK_TOL * scale:
                    raise ModelError(f"null_space: A(q) S(q) != 0 at q = {np.round(qs, 4).tolist()}")
            if np.linalg.matrix_rank(self._numeric(S, point)) < n - k:
                raise ModelError("null_space: S(q) does not have full column rank")
            if self.nu_given is not None:
                return S, self.nu_given
            return S, ca.vertcat(*[ca.SX.sym(f"nu_{i + 1}") for i in range(n - k)])
        return self._partition(a0)

    def _partition(self, a0: np.ndarray) -> tuple[ca.SX, ca.SX]:
        import scipy.linalg

        n, k = self.q.numel(), self.A.size1()
        _q, _r, piv = scipy.linalg.qr(a0, pivoting=True)
        dep, ind = sorted(int(i) for i in piv[:k]), sorted(int(i) for i in piv[k:])
        A_dep = ca.horzcat(*[self.A[:, i] for i in dep])
        A_ind = ca.horzcat(*[self.A[:, i] for i in ind])
        elim = -ca.solve(A_dep, A_ind)  # q̇_dep = elim q̇_ind
        S = ca.SX.zeros(n, n - k)
        for c, i in enumerate(ind):
            S[i, c] = 1
        for r, i in enumerate(dep):
            S[i, :] = elim[r, :]
        nu = self.nu_given if self.nu_given is not None else ca.vertcat(*[self.dq[i] for i in ind])
        return S, nu
