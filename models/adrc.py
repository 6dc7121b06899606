"""Linear ADRC around any model: an ESO plus the bandwidth-parameterised control law.

:func:`adrc_controller` closes a loop around a user model ``ode(x, u, p) -> xdot`` (a
``casadi.Function`` or a :class:`~dmeda_ctrl.models.lagrange.MechanicalModel`) on one
output ``y = x[j]`` and one input channel ``u_c``. The relative degree ρ of ``y`` with
respect to ``u_c`` is found symbolically (the first Lie derivative of ``y`` that depends on
``u_c``); the channel is modelled as ``y^(ρ) = f + b0 u_c`` with the total disturbance f
(everything but ``b0 u_c``), which an ESO of order ρ + 1 (:func:`~.eso.design_eso`)
estimates. The control law (Gao 2003) for a set-point r is::

    u0  = k_1 (r − z_1) − k_2 z_2 − … − k_ρ z_ρ,    k_i = C(ρ, i−1) ω_c^(ρ−i+1)
    u_c = (u0 − z_{ρ+1}) / b0

so that, with f estimated exactly, ``y^(ρ) = u0`` and the tracking poles are ``−ω_c``
(ρ-fold). The closed loop is again an ``ode``-style Function::

    adrc_loop(x, u, p) -> xdot     x = (plant states, ESO states),  u = (r, other plant inputs)

with :class:`~dmeda_ctrl.layouts.Layout` names, so :func:`dmeda_ctrl.analysis.linearise`,
the stability/margin analysis and FMU export take it like any model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.layouts import Layout, layout
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_finite, require_int, require_positive

from .eso import ESODesign, design_eso
from .integrators import rk4_step

__all__ = ["ADRCLoop", "ADRCSimulation", "adrc_controller", "controller_gains", "DEFAULT_OBSERVER_FACTOR"]

#: Default observer bandwidth as a multiple of the controller bandwidth (ω_o = 5 ω_c).
DEFAULT_OBSERVER_FACTOR = 5.0


def controller_gains(relative_degree: int, bandwidth: float) -> tuple[float, ...]:
    """Gains ``k_i = C(ρ, i−1) ω_c^(ρ−i+1)``, i = 1 … ρ: tracking poles at ``−ω_c``.

    Parameters
    ----------
    relative_degree : int
        ρ ≥ 1.
    bandwidth : float
        Controller bandwidth ω_c > 0 [rad/s].

    Returns
    -------
    tuple of float
        ``(k_1, …, k_ρ)`` (``s^ρ + k_ρ s^(ρ−1) + … + k_1 = (s + ω_c)^ρ``).
    """
    rho = require_int("relative_degree", relative_degree, 1, None, ModelError)
    w = require_positive("controller_bandwidth", bandwidth, ModelError)
    return tuple(float(math.comb(rho, i - 1)) * w ** (rho - i + 1) for i in range(1, rho + 1))


@dataclass(frozen=True)
class ADRCSimulation:
    """A fixed-step RK4 run of an :class:`ADRCLoop`.

    Attributes
    ----------
    t : ndarray (N,)
        Times [s].
    states : ndarray (N, n)
        Closed-loop states (columns: :attr:`ADRCLoop.states`).
    outputs : ndarray (N, 3)
        Output, control input and disturbance estimate (:attr:`ADRCLoop.output_layout`).
    """

    t: np.ndarray
    states: np.ndarray
    outputs: np.ndarray


@dataclass(frozen=True, eq=False)
class ADRCLoop:
    """A model closed with linear ADRC on one channel (frozen Functions + layouts).

    Attributes
    ----------
    f : casadi.Function
        ``adrc_loop(x, u, p) -> xdot`` (``u = (r, other plant inputs)``).
    control : casadi.Function
        ``adrc_control(x, u, p) -> u_plant``: the full plant input vector.
    outputs : casadi.Function
        ``adrc_outputs(x, u, p) -> y[3]``: output, control input, disturbance estimate.
    cut : casadi.Function
        ``adrc_cut(x, u_p, u, p) -> (xdot, u_c)``: the loop broken at the controlled input
        (the plant gets ``u_p``; the controller computes ``u_c`` and its ESO is driven by
        that same ``u_c``, the controller's own signal, as on the controller's side of the
        break); the loop transfer function is ``L = −u_c/u_p``.
    plant : casadi.Function
        The plant ``ode``.
    states, inputs, parameters, output_layout : Layout
        Names of x (groups ``plant``, ``eso``), u, p and of the outputs.
    eso : ESODesign
        The observer.
    gains : tuple of float
        ``(k_1, …, k_ρ)``.
    b0, controller_bandwidth : float
        Input gain and ω_c.
    output, control_input : str
        The controlled state and the plant input it acts through.
    lie : casadi.Function
        ``adrc_output_derivatives(x_plant, p) -> (y, ẏ, …, y^(ρ−1))``.

    Examples
    --------
    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> x, v, F = ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("F")
    >>> plant = dc.LagrangianSystem(x, v, kinetic=v**2, inputs=F).derive()    # a 2 kg mass
    >>> loop = dc.adrc_controller(plant, "x", b0=0.5, controller_bandwidth=4.0)
    >>> loop.gains, loop.relative_degree                  # (ω_c², 2 ω_c)
    ((16.0, 8.0), 2)
    >>> loop.output_layout.names
    ('x', 'F', 'disturbance_estimate')
    >>> loop.f                                            # the closed loop's ODE
    Function(adrc_loop:(x[5],u,p[0])->(xdot[5]) SXFunction)
    """

    f: ca.Function
    control: ca.Function
    outputs: ca.Function
    cut: ca.Function
    plant: ca.Function
    states: Layout
    inputs: Layout
    parameters: Layout
    output_layout: Layout
    eso: ESODesign
    gains: tuple[float, ...]
    b0: float
    controller_bandwidth: float
    output: str
    control_input: str
    lie: ca.Function

    @property
    def relative_degree(self) -> int:
        """ρ of the controlled channel."""
        return len(self.gains)

    def ode(self) -> ca.Function:
        """The closed loop as an ``ode(x, u, p)`` Function (:attr:`f`).

        Returns
        -------
        casadi.Function
            What :func:`~dmeda_ctrl.analysis.linearisation.linearise` and
            :func:`~dmeda_ctrl.fmu.export.export_model` take.
        """
        return self.f

    def x0(self, plant_x0: Any = None, p: Any = None, disturbance: float = 0.0) -> np.ndarray:
        """Initial closed-loop state: the plant state and an ESO started on the true output.

        Parameters
        ----------
        plant_x0 : array_like, optional
            Plant state (default: its layout's defaults).
        p : array_like, optional
            Parameters (default :attr:`parameters` defaults).
        disturbance : float
            Initial estimate of the total disturbance.

        Returns
        -------
        ndarray
            ``(x_plant, y, ẏ, …, y^(ρ−1), disturbance)``.
        """
        plant_layout = self.states.group("plant")
        xp = plant_layout.defaults if plant_x0 is None else plant_layout.vector(base=plant_x0)
        pv = self.parameters.defaults if p is None else self.parameters.vector(base=p)
        derivs = np.asarray(self.lie(xp, pv), dtype=float).ravel()
        return np.concatenate([xp, derivs, [float(disturbance)]])

    def simulate(
        self, duration: float, dt: float, x0: Any = None, u: Any = None, p: Any = None
    ) -> ADRCSimulation:
        """Fixed-step RK4 simulation (the toolbox's one RK4) for constant loop inputs.

        Parameters
        ----------
        duration, dt : float
            Length and step [s] (``dt`` ≤ ``duration``).
        x0 : array_like, optional
            Initial state (default :meth:`x0`).
        u : array_like, optional
            Loop inputs ``(r, other plant inputs)`` (default: the layout's defaults).
        p : array_like, optional
            Parameters (default: the layout's defaults).

        Returns
        -------
        ADRCSimulation
            The sample times, the closed-loop states and the outputs (output, control
            input, disturbance estimate) at every step.

        Raises
        ------
        DivergenceError
            A state became NaN or infinite.
        """
        T = require_positive("duration", duration, ModelError)
        h = require_positive("dt", dt, ModelError)
        if h > T:
            raise ModelError(f"dt = {h:g} s must not exceed the duration {T:g} s")
        steps = int(round(T / h))
        check_limit(
            "samples", (steps + 1) * self.states.size, f"the ADRC simulation of {T:g} s at dt = {h:g} s"
        )
        xk = self.x0(p=p) if x0 is None else self.states.vector(base=x0)
        uv = self.inputs.defaults if u is None else self.inputs.vector(base=u)
        pv = self.parameters.defaults if p is None else self.parameters.vector(base=p)
        x, t = ca.SX.sym("x", self.states.size), ca.SX.sym("t")
        us, ps = ca.SX.sym("u", self.inputs.size), ca.SX.sym("p", self.parameters.size)
        timed = ca.Function("adrc_rate", [x, t, us, ps], [self.f(x, us, ps)], ["x", "t", "u", "p"], ["xdot"])
        run = rk4_step(timed, h).mapaccum("adrc_run", steps)
        traj = np.asarray(run(xk, 0.0, uv, pv), dtype=float)
        states = np.vstack([xk, traj.T])
        if not np.all(np.isfinite(states)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(states), axis=1))[0])
            raise DivergenceError(
                f"ADRC loop diverged at t = {bad * h:g} s: non-finite state", bad * h, "non-finite"
            )
        outs = np.asarray(self.outputs.map(states.shape[0])(states.T, uv, pv), dtype=float).T
        return ADRCSimulation(t=np.arange(states.shape[0]) * h, states=states, outputs=outs)


def _model_parts(model: Any) -> tuple[ca.Function, dict[str, Layout]]:
    fn = (
        model.ode() if callable(getattr(model, "ode", None)) and not isinstance(model, ca.Function) else model
    )
    if not isinstance(fn, ca.Function):
        raise ModelError(
            f"adrc_controller needs an ode Function or a model with ode(), got {type(model).__name__}"
        )
    if fn.name_in() != ["x", "u", "p"] or fn.n_out() != 1 or fn.numel_out(0) != fn.numel_in(0):
        raise ModelError(
            f"the model must be ode(x, u, p) -> xdot, got inputs {fn.name_in()} of {fn.name()!r}"
        )
    lays = {}
    for attr, key in (("states", "x"), ("inputs", "u"), ("parameters", "p")):
        lay = getattr(model, attr, None)
        if isinstance(lay, Layout) and lay.size == fn.numel_in(key):
            lays[key] = lay
    return fn, lays


def _layout_of(given: Any, found: Layout | None, key: str, size: int) -> Layout:
    if isinstance(given, Layout):
        lay = given
    elif given is not None:
        lay = layout(key, [str(n) for n in given])
    elif found is not None:
        lay = found
    else:
        lay = layout(key, [f"{key}{i}" for i in range(size)])
    if lay.size != size:
        raise ModelError(f"{key} names: {lay.size} given for {size} entries")
    return lay.renamed(key)


def _channel(lay: Layout, key: Any, what: str) -> int:
    if key is None:
        if lay.size != 1:
            raise ModelError(f"{what}: the model has {lay.size} ({', '.join(lay.names)}); name one")
        return 0
    if isinstance(key, str):
        return lay.index(key)
    i = require_int(what, key, 0, lay.size - 1, ModelError)
    return i


def _relative_degree(ode: ca.Function, j: int, c: int) -> int:
    """ρ: the first time derivative of ``y = x[j]`` along ``ode`` that depends on ``u[c]``."""
    nx = ode.numel_in(0)
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", ode.numel_in(1)), ca.SX.sym("p", ode.numel_in(2))
    xdot = ode(x, u, p)
    deriv = x[j]
    for k in range(1, nx + 1):
        deriv = ca.jtimes(deriv, x, xdot)
        if ca.depends_on(deriv, u[c]):
            return k
    raise ModelError(
        "the output does not depend on the control input through the dynamics (no relative degree)"
    )


def adrc_controller(
    ode: Any,
    output: str | int,
    b0: float,
    controller_bandwidth: float,
    observer_bandwidth: float | None = None,
    *,
    control_input: str | int | None = None,
    eso: ESODesign | None = None,
    nonlinear: Mapping[str, Any] | None = None,
    states: Any = None,
    inputs: Any = None,
    parameters: Any = None,
) -> ADRCLoop:
    """Close a linear-ADRC loop around ``ode(x, u, p)`` on one output/input channel.

    Parameters
    ----------
    ode : casadi.Function or model
        ``ode(x, u, p) -> xdot`` or an object with ``ode()`` and layouts
        (:class:`~dmeda_ctrl.models.lagrange.MechanicalModel`).
    output : str or int
        The controlled state (name or index).
    b0 : float
        Nominal gain of ``u_c`` in ``y^(ρ)``.
    controller_bandwidth : float
        ω_c: tracking poles at ``−ω_c``.
    observer_bandwidth : float, optional
        ω_o of the ESO (default :data:`DEFAULT_OBSERVER_FACTOR` · ω_c); ignored with *eso*.
    control_input : str or int, optional
        The plant input the controller drives (default: the only one); the other inputs
        stay inputs of the closed loop.
    eso : ESODesign, optional
        A ready observer (its order must be ρ + 1 and its b0 equal *b0*).
    nonlinear : mapping, optional
        ``fal`` settings for the ESO designed here (:func:`~.eso.design_eso`).
    states, inputs, parameters : Layout or sequence of str, optional
        Names of x, u, p (default: the model's layouts, else ``x0, x1, …``).

    Returns
    -------
    ADRCLoop
        The closed loop ``(plant, ESO)`` with the reference ``<output>_ref`` as its first
        input, and the Functions of its control law and outputs.

    Raises
    ------
    ModelError
        A Function that is not ``ode(x, u, p)``, unknown channels, no relative degree, an
        ESO of the wrong order, bad bandwidths.

    See Also
    --------
    dmeda_ctrl.models.eso.design_eso : The observer designed here.
    dmeda_ctrl.analysis.linearisation.linearise : Linearise the loop (``linearise(loop)``).
    dmeda_ctrl.analysis.stability_analysis.stability : Eigenvalues of the linearised loop.

    Examples
    --------
    Position control of a mass (2 kg) on a spring (8 N/m); the controller knows only the
    nominal gain b0 = 1/m, the ESO estimates the spring force:

    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> x, v, F = ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("F")
    >>> plant = dc.LagrangianSystem(x, v, kinetic=v**2, potential=4.0 * x**2, inputs=F).derive()
    >>> loop = dc.adrc_controller(plant, "x", b0=0.5, controller_bandwidth=5.0)
    >>> loop.states.names, loop.inputs.names
    (('x', 'v', 'eso_z1', 'eso_z2', 'eso_z3'), ('x_ref',))
    >>> run = loop.simulate(3.0, 0.01, u=[1.0])        # a unit step of the reference
    >>> print(f"x = {run.states[-1, 0]:.3f} m, spring term estimate = {run.states[-1, 4]:.2f}")
    x = 1.000 m, spring term estimate = -4.00
    """
    fn, found = _model_parts(ode)
    nx, nu, np_ = fn.numel_in(0), fn.numel_in(1), fn.numel_in(2)
    xs, us, ps = (
        _layout_of(g, found.get(k), k, n)
        for g, k, n in ((states, "x", nx), (inputs, "u", nu), (parameters, "p", np_))
    )
    j, c = _channel(xs, output, "output"), _channel(us, control_input, "control_input")
    gain = require_finite("b0", b0, ModelError)
    rho = _relative_degree(fn, j, c)
    k = controller_gains(rho, controller_bandwidth)
    if eso is None:
        w_o = (
            DEFAULT_OBSERVER_FACTOR * controller_bandwidth
            if observer_bandwidth is None
            else observer_bandwidth
        )
        eso = design_eso(rho + 1, gain, bandwidth=w_o, nonlinear=nonlinear, prefix="eso_z")
    elif not isinstance(eso, ESODesign) or eso.order != rho + 1 or eso.b0 != gain:
        raise ModelError(
            f"eso must be an ESODesign of order {rho + 1} with b0 = {gain:g} (relative degree {rho})"
        )
    eso_states = layout("eso", [(f"eso_z{i + 1}", "", s.description) for i, s in enumerate(eso.states)])
    x_layout = Layout.concat("x", plant=xs, eso=eso_states).titled("closed-loop state")
    others = [s for i, s in enumerate(us.signals) if i != c]
    ref = (f"{xs.names[j]}_ref", xs.units[j], f"set-point of {xs.names[j]}")
    u_layout = layout("u", [ref, *others]).titled("closed-loop input")
    return _assemble(fn, x_layout, u_layout, ps, eso, k, gain, float(controller_bandwidth), j, c, us)


def _assemble(
    fn: ca.Function,
    x_layout: Layout,
    u_layout: Layout,
    ps: Layout,
    eso: ESODesign,
    k: tuple[float, ...],
    b0: float,
    w_c: float,
    j: int,
    c: int,
    plant_inputs: Layout,
) -> ADRCLoop:
    """Build the closed-loop Functions of :func:`adrc_controller`."""
    nx = x_layout.group("plant").size
    x, u, p, u_p = x_layout.sym(), u_layout.sym(), ps.sym(), ca.SX.sym("u_p")
    xp, z = x_layout.part(x, "plant"), x_layout.part(x, "eso")
    rho = len(k)
    u0 = k[0] * (u[0] - z[0]) - sum((k[i] * z[i] for i in range(1, rho)), ca.SX(0))
    u_c = (u0 - z[rho]) / b0

    def plant_input(value: ca.SX) -> ca.SX:
        rest = [u[i] for i in range(1, u_layout.size)]
        return ca.vertcat(*rest[:c], value, *rest[c:])

    def rates(applied: ca.SX) -> ca.SX:
        # the ESO is part of the controller: it is driven by the controller's own u_c, never by
        # what reaches the plant (the break point of the loop-at-a-time margins lies between)
        return ca.vertcat(fn(xp, plant_input(applied), p), eso.function(z, xp[j], u_c))

    names = ["x", "u", "p"]
    f = ca.Function("adrc_loop", [x, u, p], [rates(u_c)], names, ["xdot"])
    control = ca.Function("adrc_control", [x, u, p], [plant_input(u_c)], names, ["u_plant"])
    y_layout = layout(
        "y",
        [
            (x_layout.names[j], x_layout.units[j], "controlled output"),
            (plant_inputs.names[c], plant_inputs.units[c], "control input"),
            ("disturbance_estimate", "", "ESO estimate of the total disturbance f"),
        ],
    )
    outputs = ca.Function("adrc_outputs", [x, u, p], [ca.vertcat(xp[j], u_c, z[rho])], names, ["y"])
    cut = ca.Function("adrc_cut", [x, u_p, u, p], [rates(u_p), u_c], ["x", "u_p", "u", "p"], ["xdot", "u_c"])
    lie = _lie_function(fn, j, nx, ps.size, rho)
    return ADRCLoop(
        f=f,
        control=control,
        outputs=outputs,
        cut=cut,
        plant=fn,
        states=x_layout,
        inputs=u_layout,
        parameters=ps,
        output_layout=y_layout,
        eso=eso,
        gains=k,
        b0=b0,
        controller_bandwidth=w_c,
        output=x_layout.names[j],
        control_input=plant_inputs.names[c],
        lie=lie,
    )


def _lie_function(fn: ca.Function, j: int, nx: int, np_: int, rho: int) -> ca.Function:
    """``(y, ẏ, …, y^(ρ−1))`` of the unforced plant (u = 0) as a Function of (x, p)."""
    x, p = ca.SX.sym("x", nx), ca.SX.sym("p", np_)
    xdot = fn(x, ca.SX.zeros(fn.numel_in(1)), p)
    derivs = [x[j]]
    for _ in range(1, rho):
        derivs.append(ca.jtimes(derivs[-1], x, xdot))
    return ca.Function("adrc_output_derivatives", [x, p], [ca.vertcat(*derivs)], ["x", "p"], ["y"])
