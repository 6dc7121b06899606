"""``track --model --period``: a loop's set-point step with its ADRC controller run at a sample period.

:func:`simulate_sampled_loop` is :func:`~.loop_run.simulate_loop` with the controller of the
:class:`~.adrc.ADRCLoop` replaced by its discrete form (:func:`~.discrete_control.discretise`,
period T, ``method``, ``form``, ``delay_samples``).  Per sample k at ``t_k = kT``::

    y[k]         = x_plant(t_k)[output]          r[k] = reference (+ its disturbance) at t_k
    u[k], s[k+1] = ctrl_step(s[k], y[k], r[k])
    x_plant      = RK4 over the M = T / dt steps of [t_k, t_(k+1)) with u[k] held (ZOH)

The plant is the loop's own (``cut`` at the control input, as :mod:`.sampled`), integrated with
the same fixed ``dt`` as the continuous run (``dt`` must divide T); the disturbance enters
as in :mod:`.loop_run` (evaluated at the RK4 stages; on the control input it is added to
what the plant receives, ``u_plant = u[k] + d(t)``).  The result is a
:class:`~.loop_simulation.LoopSimulation` on the ``dt`` grid: the plant states, then the
controller's state held between samples (observer ``eso_z1 …``, command history), the
command held, and the same metrics, checks (:func:`~.loop_checks.check_run`), CSV and plot.
The estimation error is the held observer state against the true total disturbance.
An unstable discrete controller (a forward-Euler ESO at large ω_o·T) is a result: its
states cross their bound and the run raises :class:`~dmeda_ctrl.errors.DivergenceError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_finite, require_positive

from .adrc import ADRCLoop
from .discrete import DiscreteESO
from .discrete_control import DiscreteController, discretise
from .input_disturbance import InputDisturbance
from .integrators import rk4_step
from .loop_checks import check_run
from .loop_run import PreparedRun, check_times, disturbance_target, prepare_loop_run
from .loop_simulation import LoopSimulation, loop_result
from .monitor import MonitorOptions

__all__ = [
    "PreparedSampledRun",
    "prepare_loop_or_sampled_run",
    "prepare_sampled_loop_run",
    "simulate_sampled_loop",
    "samples_per_period",
]

#: Relative tolerance of ``period / dt`` being a whole number.
_DIVIDE_TOLERANCE = 1e-9


def samples_per_period(period: float, dt: float) -> int:
    """M = T / dt, refused unless *dt* divides *period*.

    Parameters
    ----------
    period, dt : float
        Sample period and integration step [s].

    Returns
    -------
    int
        Integration steps per sample (≥ 1).

    Raises
    ------
    ModelError
        A period or step that is not positive, or ``T / dt`` not a whole number.
    """
    T = require_positive("--period", period, ModelError)
    h = require_positive("--dt", dt, ModelError)
    m = round(T / h)
    if m < 1 or abs(m * h - T) > _DIVIDE_TOLERANCE * T:
        raise ModelError(
            f"--dt {h:g} s must divide --period {T:g} s (the plant's step within a sample; "
            f"T / dt = {T / h:.6g})"
        )
    return int(m)


def _functions(ml: Any, ctrl: DiscreteController, dist: InputDisturbance | None, m: int, dt: float):
    """``sample(x, s, t_k, p, u) -> (x_next, s_next, x_steps, u_c)``, the held rate and signals, r(t, u)."""
    loop: ADRCLoop = ml.loop
    target = disturbance_target(ml, dist)
    plant = loop.states.group("plant")
    nx, n_eso, nu = plant.size, loop.states.size - plant.size, loop.inputs.size
    j = plant.index(loop.output)
    x, t, uc = ca.SX.sym("x", nx), ca.SX.sym("t"), ca.SX.sym("u_c")
    u, p = ca.SX.sym("u", nu), ca.SX.sym("p", loop.parameters.size)
    d = dist.part().expr(t) if dist is not None else ca.SX(0)
    ua = u + d * ca.DM.eye(nu)[:, target[1]] if target is not None and target[0] == "input" else u
    up = uc + d if target is not None and target[0] == "control" else uc
    full = ca.vertcat(x, ca.SX.zeros(n_eso))
    xdot = loop.cut(full, up, ua, p)[0][:nx]
    rate = ca.Function("plant_rate", [x, t, uc, u, p], [xdot], ["x", "t", "u_c", "u", "p"], ["xdot"])
    steps = rk4_step(rate, dt).mapaccum("sample_steps", m, [0], [0])
    xm, sm, tk = ca.MX.sym("x", nx), ca.MX.sym("s", ctrl.n_state), ca.MX.sym("t_k")
    um, pm = ca.MX.sym("u", nu), ca.MX.sym("p", loop.parameters.size)
    ref = ca.Function("reference", [t, u], [ua[0]])
    u_c, s_next = ctrl.ctrl_step(sm, xm[j], ref(tk, um))
    x_steps = steps(xm, tk + dt * ca.DM(np.arange(m)).T, u_c, um, pm)
    sample = ca.Function(
        "sampled_loop_step",
        [xm, sm, tk, pm, um],
        [x_steps[:, m - 1], s_next, x_steps, u_c],
        ["x", "s", "t", "p", "u"],
        ["x_next", "s_next", "x_steps", "u_c"],
    )
    # the run as check_run and the signals see it: state (plant, controller), inputs (u, u_c)
    s, w = ca.SX.sym("s", ctrl.n_state), ca.vertcat(u, uc)
    xc = ca.vertcat(x, s)
    held = ca.Function("held_rate", [xc, t, p, w], [ca.vertcat(xdot, ca.SX.zeros(ctrl.n_state))])
    z = s[: ctrl.observer.order]
    y = ca.vertcat(x[j], uc, z[z.numel() - 1])  # output_layout: output, command, estimate
    est = ca.vertcat(z[z.numel() - 1] - (_y_rho(loop, x, xdot, j) - loop.b0 * uc), z[0] - x[j])
    signals = ca.Function("sampled_signals", [xc, t, p, w], [ua, uc, d, y, est])
    return sample, held, signals, ref


def _explained(exc: DivergenceError, obs: DiscreteESO) -> DivergenceError:
    """A failed check of a sampled run, its hint saying what the sample period may have done.

    Whether the observer is to blame is the exact Schur–Cohn verdict (:attr:`DiscreteESO.is_stable`,
    the one the analyses report), not the eigenvalue modulus, which near ``|z| = 1`` can round
    to either side of the circle."""
    reason, hint = exc.reason, str(exc).split(f"{exc.reason}; ", 1)[-1]
    if not obs.is_stable:
        hint = (
            f"the discrete observer is unstable (a pole on or outside the unit circle, largest |pole| "
            f"{obs.spectral_radius:.4g}, with {obs.method} at --period {obs.period:g} s): "
            "try --method zoh or a shorter --period"
        )
    else:
        hint = f"{hint}; or the sampled loop is unstable at --period {obs.period:g} s (try a shorter one)"
    t = float(exc.t if exc.t is not None else 0.0)
    return DivergenceError(f"diverged at t = {t:.6g} s: {reason}; {hint}", t=t, reason=reason)


def _y_rho(loop: ADRCLoop, x: Any, xdot: Any, j: int) -> Any:
    """y^(ρ) along the plant with its inputs held (the Lie derivatives of x_j)."""
    deriv = x[j]
    for _ in range(loop.relative_degree):
        deriv = ca.jtimes(deriv, x, xdot)
    return deriv


def simulate_sampled_loop(
    ml: Any,
    duration: float,
    dt: float,
    period: float,
    *,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
    options: MonitorOptions | None = None,
) -> LoopSimulation:
    """Run a resolved ADRC loop with its discrete controller (module docstring).

    Parameters
    ----------
    ml : ModelLoop
        :func:`~.entry.resolve_model` of a model closed with an ADRC controller (not the robot).
    duration, dt : float
        Simulated time and the plant's fixed RK4 step [s]; ``K = round(duration / T)`` samples.
    period : float
        Sample period T [s] (a whole multiple of *dt*).
    method, form : str
        Discretisation of the observer (:func:`~.discrete.discretise_eso`).
    delay_samples : int
        Computation delay N [samples].
    setpoint, disturbance, options
        As :func:`~.loop_run.simulate_loop`.

    Returns
    -------
    LoopSimulation
        ``meta`` adds ``period``, ``discretisation``, ``form``, ``delay_samples`` and
        ``observer_poles_max`` (the largest |pole| of the discrete observer).

    Raises
    ------
    ModelError
        The robot or a loop that is not an ADRC loop, bad times, *dt* not dividing *period*,
        fewer than one sample, a bad method/form/delay, an unknown disturbance input.
    LimitError
        More samples than the ``samples`` limit.
    DivergenceError
        A non-finite or unbounded state (plant or controller), or a failed fixed-step check.
    """
    prep = prepare_sampled_loop_run(
        ml,
        duration,
        dt,
        period,
        method=method,
        form=form,
        delay_samples=delay_samples,
        setpoint=setpoint,
        disturbance=disturbance,
        options=options,
    )
    return prep.simulate(np.asarray(ml.p0, dtype=float))


@dataclass(frozen=True, eq=False)
class PreparedSampledRun:
    """A sampled loop's run built once, for any parameter vector (:func:`prepare_sampled_loop_run`).

    The discrete controller keeps its nominal design (it does not depend on the parameters);
    only the plant's parameters change from one :meth:`simulate` to the next.

    Attributes
    ----------
    ml : ModelLoop
        The loop.
    controller : DiscreteController
        Its discrete controller.
    run : casadi.Function
        ``(x_plant0, s0, t_k, p, u) -> (x, s, x_steps, u_c)`` over the K samples (``mapaccum``).
    held, signals, reference : casadi.Function
        The held rate and the signals of the checks and the result, ``r(t, u)``.
    u : ndarray
        The held loop inputs (the set-point in the reference).
    r0 : float
        The operating point's reference (the scale of the checks).
    samples, steps : int
        K samples of M integration steps.
    dt : float
        The plant's step [s].
    disturbance : InputDisturbance or None
        The input disturbance.
    options : MonitorOptions
        The checks' settings.
    """

    ml: Any
    controller: DiscreteController
    run: ca.Function
    held: ca.Function
    signals: ca.Function
    reference: ca.Function
    u: np.ndarray
    r0: float
    samples: int
    steps: int
    dt: float
    disturbance: InputDisturbance | None
    options: MonitorOptions

    def simulate(self, p: np.ndarray) -> LoopSimulation:
        """One run with the plant's parameters *p*, checked as :func:`simulate_sampled_loop` checks it.

        Parameters
        ----------
        p : ndarray (n_p,)
            The parameter vector.

        Returns
        -------
        LoopSimulation
            The run on the *dt* grid (the controller's state and command held between samples), as
            :func:`simulate_sampled_loop` returns it: ``meta`` adds ``period``, ``discretisation``,
            ``form``, ``delay_samples`` and ``observer_poles_max``.

        Raises
        ------
        DivergenceError
            A non-finite or unbounded state (plant or controller), or a failed fixed-step check.
        """
        ml, ctrl, u, K, m = self.ml, self.controller, self.u, self.samples, self.steps
        loop = ml.loop
        plant = loop.states.group("plant")
        p = np.asarray(p, dtype=float)
        x0 = np.asarray(ml.x0, dtype=float)
        xp0, s0 = x0[: plant.size], ctrl.state_from_observer(x0[plant.size :])
        t_k = np.arange(K) * float(ctrl.period)
        _, s_all, x_all, uc = (np.asarray(v, dtype=float) for v in self.run(xp0, s0, t_k[None, :], p, u))
        n = K * m
        times = np.arange(n + 1) * self.dt
        ctrl_states = np.vstack([s0, s_all.T])  # s[k], k = 0 … K
        cmd = np.append(uc.ravel(), np.nan)
        y_end, r_end = x_all[plant.index(loop.output), -1], self.reference(times[-1], u)
        cmd[-1] = float(ctrl.ctrl_step(ctrl_states[-1], y_end, r_end)[0])  # the next sample's command
        hold = np.minimum(np.arange(n + 1) // m, K)
        states = np.hstack([np.vstack([xp0, x_all.T]), ctrl_states[hold]])
        w = np.column_stack([np.tile(u, (n + 1, 1)), cmd[hold]])
        amplitude = abs(self.disturbance.amplitude) if self.disturbance is not None else 0.0
        both0 = states[0]
        scale = np.maximum.reduce(
            [np.ones_like(both0), np.abs(both0), np.full_like(both0, max(abs(self.r0), abs(u[0]), amplitude))]
        )
        names = (*plant.names, *ctrl.states.names)
        opts = self.options
        try:
            probe = check_run(self.held, times, states, p, w, opts.state_bound * scale, names, opts)
        except DivergenceError as exc:
            raise _explained(exc, ctrl.observer) from None
        extra = {
            "period": float(ctrl.period),
            "discretisation": ctrl.observer.method,
            "form": ctrl.observer.form,
            "delay_samples": ctrl.options.delay_samples,
            "observer_poles_max": float(np.max(np.abs(ctrl.observer.poles()))),
        }
        return loop_result(
            ml, times, states, self.signals, p, w.T, self.disturbance, probe, state_names=names, extra=extra
        )


def prepare_sampled_loop_run(
    ml: Any,
    duration: float,
    dt: float,
    period: float,
    *,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
    options: MonitorOptions | None = None,
) -> PreparedSampledRun:
    """The run of :func:`simulate_sampled_loop` built once, to simulate many parameter vectors.

    Every check that needs no integration is made here (the same as
    :func:`simulate_sampled_loop`'s), so a batch refuses bad settings before any run.

    Parameters
    ----------
    ml, duration, dt, period, method, form, delay_samples, setpoint, disturbance, options
        As :func:`simulate_sampled_loop`.

    Returns
    -------
    PreparedSampledRun
        Everything of the run but the parameters (the discrete controller, the K-sample run
        Function, the held inputs, the checks' settings); its :meth:`~PreparedSampledRun.simulate` runs one parameter vector.

    Raises
    ------
    ModelError
        As :func:`simulate_sampled_loop`.
    LimitError
        More samples than the ``samples`` limit.
    """
    check_times(ml, duration, dt)
    if not isinstance(ml.loop, ADRCLoop):
        raise ModelError(f"{ml.name}: --period discretises an ADRC loop's controller; this loop is not one")
    m = samples_per_period(period, dt)
    K = int(round(float(duration) / float(period)))
    if K < 1:
        raise ModelError(f"--duration {duration:g} s is shorter than one sample (--period {period:g} s)")
    loop, opts = ml.loop, options or MonitorOptions()
    ctrl = discretise(loop, float(period), method, form, delay_samples=delay_samples)
    plant = loop.states.group("plant")
    width = plant.size + ctrl.n_state + loop.inputs.size + loop.outputs.numel_out(0) + 3
    check_limit("samples", (K * m + 1) * width, f"the sampled simulation of {K} samples of {m} steps")
    u = np.array(ml.u0, dtype=float)
    r0 = float(u[0])
    if setpoint is not None:
        u[0] = require_finite("--setpoint", setpoint, ModelError)
    sample, held, signals, ref = _functions(ml, ctrl, disturbance, m, dt)
    run = sample.mapaccum("sampled_loop_run", K, [0, 1], [0, 1])
    return PreparedSampledRun(ml, ctrl, run, held, signals, ref, u, r0, K, m, float(dt), disturbance, opts)


def prepare_loop_or_sampled_run(
    ml: Any,
    duration: float,
    dt: float,
    period: float | None = None,
    *,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
) -> PreparedRun | PreparedSampledRun:
    """The run of a resolved loop built once: continuous without *period*, else sampled.

    Parameters
    ----------
    ml, duration, dt, setpoint, disturbance
        As :func:`~.loop_run.prepare_loop_run`.
    period : float, optional
        Run the loop's ADRC controller discretely at this sample period [s]
        (:func:`prepare_sampled_loop_run`, with *method*, *form* and *delay_samples*).
    method, form : str
        The discrete observer's method and form (with *period*).
    delay_samples : int
        Computation delay [samples] (with *period*).

    Returns
    -------
    PreparedRun or PreparedSampledRun
        Either way ``simulate(p)`` runs one parameter vector.

    Raises
    ------
    ModelError
        As :func:`~.loop_run.prepare_loop_run` or :func:`prepare_sampled_loop_run`.
    LimitError
        More samples than the ``samples`` limit.
    """
    if period is None:
        return prepare_loop_run(ml, duration, dt, setpoint=setpoint, disturbance=disturbance)
    return prepare_sampled_loop_run(
        ml,
        duration,
        dt,
        period,
        method=method,
        form=form,
        delay_samples=delay_samples,
        setpoint=setpoint,
        disturbance=disturbance,
    )
