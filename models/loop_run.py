"""Simulate any closed loop: a set-point step and a disturbance on one named input.

:func:`simulate_loop` runs a resolved ``--model`` loop (:class:`~.entry.ModelLoop`, not the
robot) from its operating point with

* the loop's reference (its first input, ``<output>_ref`` of an ADRC loop) stepped to a
  set-point at t = 0, and
* optionally an :class:`InputDisturbance` ``NAME:step|square|sine:AMPLITUDE[:PERIOD]``
  added to one input, where it enters:

  - a **loop input** (the reference, or a plant input the controller does not drive):
    added to that input of ``f(x, u, p)``;
  - the **control input** (the channel the loop is cut at, ``F`` of a cart-pole loop):
    added to what the *plant* receives, ``u_plant = u_c + d``, while the controller (its
    ESO) is fed its own command ``u_c`` — an actuator disturbance the controller does not
    measure, which the ESO sees as part of the total disturbance.  The loop's states must
    then name the plant's rows (a ``plant`` group, as an ADRC loop's do).

Integration is the toolbox's fixed-step RK4 (:func:`~.integrators.rk4_step`, the time
varying input evaluated at the stages; a square edge on the grid is not seen inside the
step before it).  The run is checked before anything is reported: every state finite and
within ``state_bound × scale`` (``scale = max(1, |x0_i|, |r0|, |r|, |A|)``), and at a few
samples the RK4 stability region (eigenvalues of ``∂ẋ/∂x``) and the step-doubling error
(the same checks as :mod:`.monitor`); a failure raises
:class:`~dmeda_ctrl.errors.DivergenceError` with one line.  Metrics: :mod:`.loop_metrics`.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.io import atomic_path
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_finite, require_positive

from .adrc import ADRCLoop
from .adrc_parts import control_index
from .disturbance import DisturbancePart
from .integrators import rk4_step
from .loop_checks import Probe, check_run, fail
from .loop_metrics import StepMetrics, step_metrics
from .monitor import MonitorOptions

__all__ = [
    "DISTURBANCE_KINDS",
    "InputDisturbance",
    "LoopSimulation",
    "PreparedRun",
    "prepare_loop_run",
    "simulate_loop",
    "unique_names",
]

#: Waveforms of :class:`InputDisturbance`.
DISTURBANCE_KINDS = ("step", "square", "sine")


@dataclass(frozen=True)
class InputDisturbance:
    """A disturbance added to one input of a loop from t = 0.

    ``step``: A for t ≥ 0; ``square``: +A for the first half of each period, −A for the
    second (the convention of :func:`~.disturbance.square_wave`); ``sine``: A sin(2π t / T).

    Attributes
    ----------
    name : str
        The input (a loop input or the control input).
    kind : {"step", "square", "sine"}
        Waveform.
    amplitude : float
        A (units of the input).
    period : float or None
        T [s] (square and sine only).
    """

    name: str
    kind: str
    amplitude: float
    period: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            close = difflib.get_close_matches(str(self.kind), DISTURBANCE_KINDS, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ModelError(
                f"--disturbance: unknown kind {self.kind!r}; {hint}valid: {', '.join(DISTURBANCE_KINDS)}"
            )
        object.__setattr__(
            self, "amplitude", require_finite("--disturbance amplitude", self.amplitude, ModelError)
        )
        if self.kind == "step":
            if self.period is not None:
                raise ModelError("--disturbance: a step has no period (NAME:step:AMPLITUDE)")
        elif self.period is None:
            raise ModelError(
                f"--disturbance: a {self.kind} needs a period (NAME:{self.kind}:AMPLITUDE:PERIOD)"
            )
        else:
            period = require_positive("--disturbance period", self.period, ModelError)
            object.__setattr__(self, "period", period)

    @classmethod
    def parse(cls, spec: str) -> InputDisturbance:
        """Parse ``NAME:step|square|sine:AMPLITUDE[:PERIOD]``.

        Parameters
        ----------
        spec : str
            The ``--disturbance`` string.

        Returns
        -------
        InputDisturbance
            The disturbance; a malformed *spec* raises :class:`~dmeda_ctrl.errors.ModelError`.

        Raises
        ------
        ModelError
            Malformed string, unknown kind, non-finite amplitude, missing or bad period.
        """
        parts = [s.strip() for s in str(spec).split(":")]
        if len(parts) not in (3, 4) or not parts[0]:
            raise ModelError(f"--disturbance must be NAME:step|square|sine:AMPLITUDE[:PERIOD], got {spec!r}")
        numbers = []
        for what, text in zip(("amplitude", "period"), parts[2:]):
            try:
                numbers.append(float(text))
            except ValueError:
                raise ModelError(f"--disturbance {spec!r}: the {what} {text!r} is not a number") from None
        return cls(parts[0], parts[1], numbers[0], numbers[1] if len(numbers) > 1 else None)

    def part(self) -> DisturbancePart:
        """The waveform as a :class:`~.disturbance.DisturbancePart` (its channel unused).

        Returns
        -------
        DisturbancePart
            A step, square wave or sine of :attr:`amplitude` starting at t = 0.
        """
        if self.kind == "sine":
            return DisturbancePart("sine", 0, self.amplitude, frequency_hz=1.0 / float(self.period or 1.0))
        return DisturbancePart(self.kind, 0, self.amplitude, time=0.0, period=float(self.period or 0.0))

    def describe(self) -> str:
        """The disturbance as a ``--disturbance`` string.

        Returns
        -------
        str
            ``NAME:KIND:AMPLITUDE[:PERIOD]``.
        """
        tail = "" if self.period is None else f":{self.period:g}"
        return f"{self.name}:{self.kind}:{self.amplitude:g}{tail}"


def unique_names(taken: list[str] | tuple[str, ...], names: Any, suffix: str) -> list[str]:
    """*names* with ``_<suffix>`` (then a number) appended where one is already *taken*.

    Parameters
    ----------
    taken : sequence of str
        Names in use (not modified).
    names : iterable of str
        The new names.
    suffix : str
        What they are (``"output"``, ``"input"``).

    Returns
    -------
    list of str
        One unique name per entry of *names*.
    """
    used, out = set(taken), []
    for name in names:
        new, k = str(name), 1
        if new in used:
            new = f"{name}_{suffix}"
        while new in used:
            k += 1
            new = f"{name}_{suffix}{k}"
        used.add(new)
        out.append(new)
    return out


@dataclass(frozen=True, eq=False)
class LoopSimulation:
    """One run of :func:`simulate_loop`.

    Attributes
    ----------
    t : ndarray (N,)
        Times [s].
    states, outputs, inputs : ndarray (N, ·)
        Closed-loop states, outputs and the loop inputs applied (disturbance included).
    command : ndarray (N,)
        The controller's command on the (first) control input.
    disturbance : ndarray (N,) or None
        The disturbance signal.
    estimation : ndarray (N, 2) or None
        ``z_{ρ+1} − f`` and ``z_1 − y`` of an ADRC loop.
    columns_names : tuple of str
        CSV column names after ``time`` (states, outputs, inputs, disturbance; unique).
    metrics : StepMetrics
        :mod:`.loop_metrics`.
    meta : dict
        Settings and the checks' figures.
    """

    t: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    inputs: np.ndarray
    command: np.ndarray
    disturbance: np.ndarray | None
    estimation: np.ndarray | None
    columns_names: tuple[str, ...]
    metrics: StepMetrics
    meta: dict[str, Any] = field(default_factory=dict)

    def columns(self) -> dict[str, np.ndarray]:
        """``time`` and every state, output, input (and the disturbance) by name.

        Returns
        -------
        dict
            Arrays of one value per sample, ``time`` first.
        """
        blocks = [self.states, self.outputs, self.inputs]
        if self.disturbance is not None:
            blocks.append(self.disturbance[:, None])
        data = np.column_stack(blocks)
        return {"time": self.t, **{n: data[:, i] for i, n in enumerate(self.columns_names)}}

    def save_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` as CSV (header row), atomically.

        Parameters
        ----------
        path : path-like

        Returns
        -------
        Path
            *path*.
        """
        cols = self.columns()
        with atomic_path(path) as tmp:
            np.savetxt(
                tmp,
                np.column_stack(list(cols.values())),
                delimiter=",",
                header=",".join(cols),
                comments="",
                fmt="%.12g",
            )
        return Path(path)

    def plot(self, path: str | Path | None = None) -> Any:
        """Output against reference, the command, and the ESO estimate (ADRC loops).

        Parameters
        ----------
        path : path-like, optional
            Save the figure there (atomically; format from the suffix).

        Returns
        -------
        matplotlib.figure.Figure
            The figure (saved to *path* if given).
        """
        from .plots import _new_figure, save_figure  # matplotlib loads only when a figure is drawn

        rows = 3 if self.estimation is not None else 2
        fig = _new_figure(8.0, 2.4 * rows)
        axes = fig.subplots(rows, 1, sharex=True)
        names = self.columns_names
        y_name, r_name = self.meta["output"], self.meta["reference"]
        axes[0].plot(self.t, self.inputs[:, 0], "k--", lw=1.2, label=r_name)
        axes[0].plot(self.t, self.outputs[:, 0], lw=1.5, label=y_name)
        axes[1].plot(self.t, self.command, lw=1.2, label=f"{self.meta['control_input']} (command)")
        if self.disturbance is not None:
            axes[1].plot(self.t, self.disturbance, lw=1.0, label=names[-1])
        if self.estimation is not None:
            axes[2].plot(self.t, self.estimation[:, 0], lw=1.2, label="estimate − true total disturbance")
            axes[2].set_xlabel("t [s]")
        else:
            axes[1].set_xlabel("t [s]")
        for ax in axes:
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        sampled = self.meta.get("period")
        fig.suptitle(
            f"{self.meta['model']}: set-point {self.meta['setpoint']:g}, disturbance "
            f"{self.meta['disturbance'] or 'none'}"
            + ("" if sampled is None else f", {self.meta['discretisation']} controller at T = {sampled:g} s")
        )
        if path is not None:
            save_figure(fig, path)
        return fig

    def to_dict(self) -> dict[str, Any]:
        """Metrics, settings and the final state by name (JSON-ready).

        Returns
        -------
        dict
            The step metrics, the run's settings and ``final_state`` by name.
        """
        final = {n: float(v) for n, v in zip(self.meta["state_names"], self.states[-1])}
        meta = {k: v for k, v in self.meta.items() if k != "state_names"}
        return {**self.metrics.to_dict(), **meta, "final_state": final}


# --------------------------------------------------------------------------- the loop's pieces
def output_names(loop: Any) -> tuple[str, ...]:
    lay = getattr(loop, "output_layout", None)
    n = loop.outputs.numel_out(0)
    if lay is not None and getattr(lay, "size", None) == n:
        return tuple(lay.names)
    return tuple(f"y{i}" for i in range(n))


@dataclass(frozen=True)
class _Wiring:
    """Symbolic closed loop with the disturbance in place: ``rate(x, t, p, u)`` and helpers."""

    rate: ca.Function
    signals: ca.Function  # (x, t, p, u) -> (u applied, command, disturbance, y, estimation)


def disturbance_target(ml: Any, dist: InputDisturbance | None) -> tuple[str, int] | None:
    """("input" | "control", index) of the disturbed input."""
    if dist is None:
        return None
    loop = ml.loop
    if dist.name in loop.inputs.names:
        return "input", loop.inputs.index(dist.name)
    controls = ml.control_inputs
    if dist.name in controls:
        if "plant" not in getattr(loop.states, "groups", {}):
            raise ModelError(
                f"--disturbance {dist.name}: a disturbance on the control input needs the loop's "
                "states to have a 'plant' group (which rows are the plant's)"
            )
        return "control", controls.index(dist.name)
    valid = [*loop.inputs.names, *controls]
    close = difflib.get_close_matches(dist.name, valid, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise ModelError(f"--disturbance: the loop has no input {dist.name!r}; {hint}valid: {', '.join(valid)}")


def _estimation(loop: ADRCLoop, x: Any, u: Any, p: Any, command: Any, d_plant: Any) -> Any:
    """``(z_{ρ+1} − f, z_1 − y)``: f = y^(ρ) along the plant with its applied input − b0·u_c."""
    xp = loop.states.part(x, "plant")
    z = loop.states.part(x, "eso")
    uplant = loop.control(x, u, p)
    if d_plant is not None:
        uplant = uplant + d_plant
    j = loop.states.group("plant").index(loop.output)
    xs, us = ca.SX.sym("xp", xp.numel()), ca.SX.sym("up", uplant.numel())
    xdot = loop.plant(xs, us, p)
    deriv = xs[j]
    for _ in range(loop.relative_degree):  # the inputs held over the derivative
        deriv = ca.jtimes(deriv, xs, xdot)
    y_rho = ca.substitute([deriv], [xs, us], [xp, uplant])[0]
    f_true = y_rho - loop.b0 * command
    return ca.vertcat(z[z.numel() - 1] - f_true, z[0] - xp[j])


def _wire(ml: Any, dist: InputDisturbance | None, target: tuple[str, int] | None) -> _Wiring:
    loop = ml.loop
    nx, nu, npar = loop.states.size, loop.inputs.size, loop.parameters.size
    n_cut = loop.cut.numel_in(1)
    x, t, p, u = ca.SX.sym("x", nx), ca.SX.sym("t"), ca.SX.sym("p", npar), ca.SX.sym("u", nu)
    d = dist.part().expr(t) if dist is not None else ca.SX(0)
    ua = u
    if target is not None and target[0] == "input":
        ua = u + d * ca.DM.eye(nu)[:, target[1]]
    up_sym = ca.SX.sym("u_p", n_cut)
    command_all = loop.cut(x, up_sym, ua, p)[1]
    if ca.depends_on(command_all, up_sym):
        raise ModelError("the loop's cut: the controller's output u_c must not depend on u_p")
    command_all = ca.substitute(command_all, up_sym, ca.SX.zeros(n_cut))
    xdot = loop.f(x, ua, p)
    d_plant = None
    if target is not None and target[0] == "control":
        e = ca.DM.eye(n_cut)[:, target[1]]
        disturbed = loop.cut(x, command_all + d * e, ua, p)[0]
        a, b = loop.states.groups["plant"]
        xdot = ca.vertcat(xdot[:a], disturbed[a:b], xdot[b:])
        if isinstance(loop, ADRCLoop):
            d_plant = d * ca.DM.eye(loop.control(x, ua, p).numel())[:, control_index(loop)]
    command = command_all[0]
    y = loop.outputs(x, ua, p)
    est = _estimation(loop, x, ua, p, command, d_plant) if isinstance(loop, ADRCLoop) else ca.SX(0, 1)
    names = ["x", "t", "p", "u"]
    rate = ca.Function("loop_rate", [x, t, p, u], [xdot], names, ["xdot"])
    signals = ca.Function(
        "loop_signals", [x, t, p, u], [ua, command, d, y, est], names, ["ua", "command", "d", "y", "est"]
    )
    return _Wiring(rate, signals)


# --------------------------------------------------------------------------- the run
def simulate_loop(
    ml: Any,
    duration: float,
    dt: float,
    *,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
    options: MonitorOptions | None = None,
) -> LoopSimulation:
    """Run a resolved loop from its operating point (module docstring).

    Parameters
    ----------
    ml : ModelLoop
        :func:`~.entry.resolve_model` of a model other than the robot.
    duration, dt : float
        Simulated time and fixed RK4 step [s] (``dt < duration``).
    setpoint : float, optional
        The reference from t = 0 (default: its operating-point value — no step).
    disturbance : InputDisturbance, optional
        A disturbance on one input of the loop.
    options : MonitorOptions, optional
        ``state_bound`` and ``step_tolerance`` of the checks.

    Returns
    -------
    LoopSimulation
        The checked run's signals by name and its step metrics.

    Raises
    ------
    ModelError
        The robot, bad times, an unknown disturbance input, a set-point that is not finite.
    LimitError
        More samples than the ``samples`` limit.
    DivergenceError
        A non-finite or unbounded state, or a failed fixed-step check.
    """
    prep = prepare_loop_run(ml, duration, dt, setpoint=setpoint, disturbance=disturbance, options=options)
    p = np.asarray(ml.p0, dtype=float)
    traj = np.asarray(prep.run(prep.x0, prep.times[None, :-1], p, prep.u), dtype=float)
    return prep.finish(traj, p)


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """A loop's run compiled once, for any parameter vector (:func:`prepare_loop_run`).

    Attributes
    ----------
    ml : ModelLoop
        The loop.
    run : casadi.Function
        ``(x0, t, p, u) -> states`` after each of the steps (fixed-step RK4, ``mapaccum``).
    times : ndarray
        The sample times [s].
    x0, u : ndarray
        Initial state and the held inputs (the set-point in the reference).
    wiring : _Wiring
        The symbolic loop with the disturbance in place.
    bound : ndarray
        The states' bounds of the checks (``state_bound × scale``).
    disturbance : InputDisturbance or None
        The input disturbance.
    options : MonitorOptions
        The checks' settings.
    """

    ml: Any
    wiring: _Wiring
    run: ca.Function
    times: np.ndarray
    x0: np.ndarray
    u: np.ndarray
    bound: np.ndarray
    disturbance: InputDisturbance | None
    options: MonitorOptions

    def finish(self, traj: np.ndarray, p: np.ndarray) -> LoopSimulation:
        """Check one integrated run and compute its signals and metrics.

        Parameters
        ----------
        traj : ndarray (n_x, steps)
            The states after each step (:attr:`run`'s output for parameters *p*).
        p : ndarray (n_p,)
            Its parameter vector.

        Returns
        -------
        LoopSimulation
            The checked run's signals and metrics (a diverged run raises instead).

        Raises
        ------
        DivergenceError
            A non-finite or unbounded state, or a failed fixed-step check.
        """
        times, u, wiring = self.times, self.u, self.wiring
        states = np.vstack([self.x0, traj.T])
        names = self.ml.loop.states.names
        probe = check_run(wiring.rate, times, states, p, u, self.bound, names, self.options)
        return loop_result(self.ml, times, states, wiring.signals, p, u, self.disturbance, probe)


def prepare_loop_run(
    ml: Any,
    duration: float,
    dt: float,
    *,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
    options: MonitorOptions | None = None,
) -> PreparedRun:
    """The run of :func:`simulate_loop` built once, to integrate many parameter vectors.

    The checks' bounds do not depend on the parameters, so every run of a batch is checked
    as :func:`simulate_loop` checks it.

    Parameters
    ----------
    ml : ModelLoop
        A resolved loop other than the robot.
    duration, dt : float
        Simulated time and fixed RK4 step [s].
    setpoint : float, optional
        The reference from t = 0.
    disturbance : InputDisturbance, optional
        A disturbance on one input.
    options : MonitorOptions, optional
        The checks' settings.

    Returns
    -------
    PreparedRun
        The compiled integrator, time grid, initial state and checks of the run.
    """
    steps, h = check_times(ml, duration, dt)
    opts = options or MonitorOptions()
    u = np.array(ml.u0, dtype=float)
    r0 = float(u[0])
    if setpoint is not None:
        u[0] = require_finite("--setpoint", setpoint, ModelError)
    target = disturbance_target(ml, disturbance)
    wiring = _wire(ml, disturbance, target)
    x0 = np.asarray(ml.x0, dtype=float)
    times = np.arange(steps + 1) * h
    run = rk4_step(wiring.rate, h).mapaccum("loop_run", steps)
    amplitude = abs(disturbance.amplitude) if disturbance is not None else 0.0
    scale = np.maximum.reduce(
        [np.ones_like(x0), np.abs(x0), np.full_like(x0, max(abs(r0), abs(u[0]), amplitude))]
    )
    return PreparedRun(ml, wiring, run, times, x0, u, opts.state_bound * scale, disturbance, opts)


def check_times(ml: Any, duration: float, dt: float) -> tuple[int, float]:
    """(steps, dt) of a run, refused before any work: not the robot, bad times, the sample limit."""
    if getattr(ml, "is_robot", False) or getattr(ml, "loop", None) is None:
        raise ModelError("simulate_loop runs a --model loop; the robot has its own simulate()")
    T = require_positive("--duration", duration, ModelError)
    h = require_positive("--dt", dt, ModelError)
    if h >= T:
        raise ModelError(f"--dt {h:g} s must be smaller than the simulated time ({T:g} s)")
    loop = ml.loop
    if loop.inputs.size == 0:
        raise ModelError(f"{ml.name}: the loop has no inputs, so no reference to step (its first input)")
    steps = int(round(T / h))
    width = loop.states.size + loop.inputs.size + loop.outputs.numel_out(0) + 3
    check_limit("samples", (steps + 1) * width, f"the simulation of {T:g} s at --dt {h:g} s")
    return steps, h


def loop_result(
    ml: Any,
    times: np.ndarray,
    states: np.ndarray,
    signals: ca.Function,
    p: np.ndarray,
    inputs: np.ndarray,
    disturbance: InputDisturbance | None,
    probe: Probe,
    state_names: tuple[str, ...] | None = None,
    extra: dict[str, Any] | None = None,
) -> LoopSimulation:
    """The :class:`LoopSimulation` of a checked run, continuous or sampled.

    Parameters
    ----------
    ml : ModelLoop
        The loop run.
    times, states : ndarray
        The grid (N,) and the run's states (N, n).
    signals : casadi.Function
        ``(x, t, p, u) -> (u applied, command, disturbance, y, estimation)`` at one sample.
    p : ndarray
        Parameters.
    inputs : ndarray
        The loop inputs ``u`` of *signals*: one vector (the reference first), or one column
        per sample (n_u × N, the reference in row 0).
    disturbance : InputDisturbance or None
        The run's disturbance.
    probe : Probe
        The fixed-step checks made (:func:`~.loop_checks.check_run`).
    state_names : tuple of str, optional
        Names of the states' columns (default: the loop's).
    extra : dict, optional
        Further settings recorded in ``meta``.

    Returns
    -------
    LoopSimulation
        The run's signals by name and its step metrics.

    Raises
    ------
    DivergenceError
        A non-finite output or command.
    """
    sig = [
        np.asarray(v, dtype=float) for v in signals.map(states.shape[0])(states.T, times[None, :], p, inputs)
    ]
    ua, command, dsig, y, est = (s.T for s in sig)
    if not (np.isfinite(y).all() and np.isfinite(command).all()):
        k = int(np.argmax(~(np.isfinite(y).all(axis=1) & np.isfinite(command).all(axis=1))))
        fail(float(times[k]), "non-finite output", "check the model's output at this state")
    est_arr = est if est.shape[1] else None
    setpoint = float(np.asarray(inputs, dtype=float).reshape(inputs.shape[0], -1)[0, 0])
    metrics = step_metrics(
        times,
        y[:, 0],
        setpoint,
        command[:, 0],
        *((est_arr[:, 0], est_arr[:, 1]) if est_arr is not None else (None, None)),
    )
    return _simulation(
        ml,
        times,
        states,
        y,
        ua,
        command[:, 0],
        dsig[:, 0],
        est_arr,
        metrics,
        disturbance,
        probe,
        setpoint,
        state_names,
        extra,
    )


def _simulation(
    ml: Any,
    times: np.ndarray,
    states: np.ndarray,
    y: np.ndarray,
    ua: np.ndarray,
    command: np.ndarray,
    dsig: np.ndarray,
    est: np.ndarray | None,
    metrics: StepMetrics,
    disturbance: InputDisturbance | None,
    probe: Probe,
    setpoint: float,
    state_names: tuple[str, ...] | None,
    extra: dict[str, Any] | None,
) -> LoopSimulation:
    loop = ml.loop
    states_named: list[str] = list(loop.states.names if state_names is None else state_names)
    outs = unique_names(states_named, output_names(loop), "output")
    ins = unique_names(states_named + outs, loop.inputs.names, "input")
    names = states_named + outs + ins
    if disturbance is not None:
        names += unique_names(names, [f"{disturbance.name}_disturbance"], "signal")
    meta = {
        "model": ml.name,
        "output": output_names(loop)[0],
        "reference": loop.inputs.names[0],
        "control_input": ml.control_inputs[0],
        "setpoint": setpoint,
        "disturbance": None if disturbance is None else disturbance.describe(),
        "duration": float(times[-1]),
        "dt": float(times[1] - times[0]),
        "method": "rk4",
        "samples": int(times.size),
        "checks": probe.count,
        "max_dt_rho": probe.max_dt_rho,
        "max_step_error": probe.max_step_error,
        "state_names": tuple(states_named),
        **(extra or {}),
    }
    return LoopSimulation(
        t=times,
        states=states,
        outputs=y,
        inputs=ua,
        command=command,
        disturbance=dsig if disturbance is not None else None,
        estimation=est,
        columns_names=tuple(names),
        metrics=metrics,
        meta=meta,
    )
