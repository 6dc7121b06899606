"""Nonlinear step and disturbance responses of any closed loop against the linear prediction.

:func:`loop_responses` runs, from the operating point of a
:class:`~dmeda_ctrl.models.entry.ModelLoop`,

* a **reference step**: the loop's set-point (:func:`reference_input`: its ``references``,
  else its first input — the set-point ``<output>_ref`` of an ADRC loop) steps by ``step``
  at t = 0; a loop whose inputs are all disturbances (``references = ()``, the robot's)
  has no such step;
* a **disturbance step** on each control input: the plant receives ``u_c + d`` (through
  the loop's ``cut`` Function, so any loop of the protocol works), ``d`` stepping at t = 0;

each twice: the nonlinear loop (fixed-step RK4, :func:`dmeda_ctrl.models.integrators.rk4_step`)
and the linearisation at the operating point (exact: the matrix exponential of the
augmented system with the step held). The signals compared are the loop's ``outputs`` and
the plant states that are not among them (the group ``plant`` of the states, else every
state outside the group ``eso``).

A run is **diverged** when its state becomes non-finite or its deviation from the
operating point exceeds :data:`DIVERGENCE_FACTOR` times the linear prediction's largest
deviation (plus one); an unstable linearised loop is not simulated at all (its prediction
grows without bound): both are reported with ``status="diverged"`` and no series, so that
nothing is plotted from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.models.entry import ModelLoop
from dmeda_ctrl.models.integrators import rk4_step

from .linearisation import LinearisationResult, linearise_function

__all__ = [
    "ResponseComparison",
    "loop_responses",
    "reference_input",
    "response_grid",
    "check_amplitudes",
    "DIVERGENCE_FACTOR",
]

#: A run whose deviation from the operating point exceeds this many times the linear
#: prediction's (plus one) has left every region the linearisation describes: diverged.
DIVERGENCE_FACTOR = 1e3


@dataclass(frozen=True)
class ResponseComparison:
    """One response, nonlinear and linear.

    Attributes
    ----------
    name : str
        ``"step"`` or ``"disturbance <input>"``.
    title : str
        What was applied (amplitude and unit).
    amplitude : float
        Height of the step.
    status : str
        ``"ok"`` or ``"diverged"``.
    reason : str
        Why diverged (empty when ok).
    t : ndarray
        Times [s] (empty when diverged).
    output_names : tuple of str
        The loop's outputs, then the plant states that are not outputs.
    nonlinear, linear : ndarray (N, n_y)
        Those signals (empty when diverged).
    max_difference : dict of str to float
        Per output, max |nonlinear − linear| over the run.
    peak_deviation : dict of str to float
        Per output, max |linear − operating value| (the scale of the difference).
    """

    name: str
    title: str
    amplitude: float
    status: str
    reason: str = ""
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    output_names: tuple[str, ...] = ()
    nonlinear: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    linear: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    max_difference: dict[str, float] = field(default_factory=dict)
    peak_deviation: dict[str, float] = field(default_factory=dict)

    @property
    def diverged(self) -> bool:
        """True when the run is not to be shown."""
        return self.status == "diverged"

    def to_dict(self) -> dict[str, Any]:
        """Summary numbers (no series).

        Returns
        -------
        dict
            Name, title, amplitude, status, reason, duration [s], sample count, the largest
            difference to the linear prediction and the peak deviation.
        """
        return {
            "name": self.name,
            "title": self.title,
            "amplitude": self.amplitude,
            "status": self.status,
            "reason": self.reason,
            "duration_s": float(self.t[-1]) if self.t.size else None,
            "samples": int(self.t.size),
            "max_difference": self.max_difference,
            "peak_deviation": self.peak_deviation,
        }


def check_amplitudes(step: float, disturbance: float | None) -> None:
    """Refuse a zero or non-finite step or disturbance height.

    Parameters
    ----------
    step : float
        Height of the reference step.
    disturbance : float or None
        Height of the disturbance steps (None: the default).

    Raises
    ------
    AnalysisError
        Naming the bad amplitude.
    """
    for label, v in (("step", step), ("disturbance", disturbance)):
        if v is not None and not (math.isfinite(v) and v != 0.0):
            raise AnalysisError(f"the {label} amplitude must be finite and nonzero, got {v!r}")


def response_grid(poles: np.ndarray, quick: bool) -> tuple[float, float]:
    """Duration and step of the responses from the closed-loop poles.

    The run lasts 8 slowest time constants (poles on the axis ignored; 10 s without any),
    the step is 0.1/max|λ| (RK4 well inside its stability region), both capped so that the
    run has at most 4 000 (quick) or 20 000 samples.

    Parameters
    ----------
    poles : ndarray
        Closed-loop poles.
    quick : bool
        Fewer samples.

    Returns
    -------
    (float, float)
        ``(duration, dt)`` [s].
    """
    p = np.asarray(poles, dtype=complex)
    scale = max(1e-9, float(np.abs(p).max(initial=0.0)))
    decaying = -p.real[p.real < -1e-6 * scale]
    duration = 8.0 / float(decaying.min()) if decaying.size else 10.0
    dt = 0.1 / scale
    n_max = 4000 if quick else 20000
    if duration / dt > n_max:
        duration = n_max * dt
    return float(duration), float(dt)


def _linear_run(A: np.ndarray, b: np.ndarray, dt: float, steps: int) -> np.ndarray:
    """δx(k dt) of ``δẋ = A δx + b`` from 0 (exact for the held step)."""
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = A, b
    phi = scipy.linalg.expm(aug * dt)
    out = np.zeros((steps + 1, n))
    x = np.zeros(n + 1)
    x[n] = 1.0
    for k in range(1, steps + 1):
        x = phi @ x
        out[k] = x[:n]
    return out


def _disturbed(loop: Any) -> ca.Function:
    """``disturbed(x, u, d, p) -> xdot``: the loop with ``d`` added to the plant's control input(s).

    Through ``cut``: ``cut(x, u_c + d, u, p)`` — the plant gets ``u_c + d`` while the
    controller, its ESO included, keeps its own ``u_c``, so an ADRC loop must estimate ``d``
    (a load disturbance).
    """
    x, u, p = loop.states.sym(), loop.inputs.sym(), loop.parameters.sym()
    n = loop.cut.numel_in(1)
    d = ca.SX.sym("d", n)
    up = ca.SX.sym("u_p", n)
    u_c = loop.cut(x, up, u, p)[1]
    if ca.depends_on(u_c, up):
        raise AnalysisError("the controller output depends directly on the cut input; cannot cut there")
    u_c = ca.substitute(u_c, up, ca.SX.zeros(n))
    xdot = loop.cut(x, u_c + d, u, p)[0]
    return ca.Function("disturbed", [x, u, d, p], [xdot], ["x", "u", "d", "p"], ["xdot"])


def _rate(disturbed: ca.Function) -> ca.Function:
    """``rate(x, t, u, d, p)`` for the RK4 step."""
    x, t = ca.SX.sym("x", disturbed.numel_in(0)), ca.SX.sym("t")
    u, d, p = (ca.SX.sym(n, disturbed.numel_in(n)) for n in ("u", "d", "p"))
    return ca.Function("rate", [x, t, u, d, p], [disturbed(x, u, d, p)], ["x", "t", "u", "d", "p"], ["xdot"])


def _point(ml: ModelLoop) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The operating point of *ml* (x0, u0, p0)."""
    if ml.x0 is None or ml.u0 is None or ml.p0 is None:
        raise AnalysisError(f"{ml.name} has no operating point")
    return ml.x0, ml.u0, ml.p0


def _nonlinear_run(
    ml: ModelLoop, rate: ca.Function, u: np.ndarray, d: np.ndarray, dt: float, steps: int
) -> tuple[np.ndarray, str]:
    """States of the nonlinear run, or an empty array and why it is not finite."""
    x0, u0, p0 = _point(ml)
    run = rk4_step(rate, dt).mapaccum("response", steps)
    traj = np.asarray(run(x0, 0.0, u, d, p0), dtype=float)
    states = np.vstack([x0, traj.T])
    bad = ~np.all(np.isfinite(states), axis=1)
    if bad.any():
        return np.zeros((0, 0)), f"non-finite state at t = {np.flatnonzero(bad)[0] * dt:.4g} s"
    return states, ""


def _compare(
    ml: ModelLoop,
    lin: LinearisationResult,
    name: str,
    title: str,
    amplitude: float,
    runs: tuple[np.ndarray, np.ndarray, np.ndarray],
    grid: tuple[float, int],
) -> ResponseComparison:
    """Nonlinear against linear outputs of one run (*runs*: δu, nonlinear states, linear δx)."""
    x0, u0, p0 = _point(ml)
    du, states, dx_lin = runs
    dt, steps = grid
    names = tuple(lin.output_names)
    u = u0 + du
    y0 = np.asarray(ml.loop.outputs(x0, u0, p0), dtype=float).ravel()
    lin_y = y0 + dx_lin @ np.asarray(lin.C).T + np.asarray(lin.D) @ du
    scale = 1.0 + float(np.abs(dx_lin).max(initial=0.0))
    dev = np.abs(states - x0).max(axis=1) if states.size else np.zeros(0)
    far = np.flatnonzero(dev > DIVERGENCE_FACTOR * scale)
    if far.size:
        return ResponseComparison(
            name, title, amplitude, "diverged",
            f"left the operating point by {dev[far[0]]:.3g} (> {DIVERGENCE_FACTOR:g} x the linear prediction) "
            f"at t = {far[0] * dt:.4g} s",
        )  # fmt: skip
    nl_y = np.asarray(ml.loop.outputs.map(states.shape[0])(states.T, u, p0), dtype=float).T
    extra = _plant_states(ml.loop, names)
    if extra:  # the plant's states that are not outputs (e.g. a pendulum angle) are shown too
        cols = [ml.loop.states.index(n) for n in extra]
        names = (*names, *extra)
        nl_y = np.hstack([nl_y, states[:, cols]])
        lin_y = np.hstack([lin_y, x0[cols] + dx_lin[:, cols]])
        y0 = np.concatenate([y0, x0[cols]])
    diff = np.abs(nl_y - lin_y).max(axis=0)
    peak = np.abs(lin_y - y0).max(axis=0)
    return ResponseComparison(
        name=name,
        title=title,
        amplitude=amplitude,
        status="ok",
        t=np.arange(steps + 1) * dt,
        output_names=names,
        nonlinear=nl_y,
        linear=lin_y,
        max_difference=dict(zip(names, map(float, diff))),
        peak_deviation=dict(zip(names, map(float, peak))),
    )


def _plant_states(loop: Any, outputs: tuple[str, ...]) -> tuple[str, ...]:
    """Names of the plant states (group ``plant``, else every state but the ``eso`` group) that are not outputs."""
    lay = loop.states
    groups = getattr(lay, "groups", {})
    if "plant" in groups:
        names = lay.group("plant").names
    else:
        eso = set(lay.group("eso").names) if "eso" in groups else set()
        names = tuple(n for n in lay.names if n not in eso)
    return tuple(n for n in names if n not in outputs)


def reference_input(loop: Any) -> Any:
    """The loop's set-point input, or None when its inputs are all disturbances.

    Parameters
    ----------
    loop : object
        A loop of the protocol (:data:`~dmeda_ctrl.models.entry.LOOP_PROTOCOL`).

    Returns
    -------
    Signal or None
        The first of ``loop.references`` (a tuple of input names) when the loop names its
        set-points; its first input when it does not (an ADRC loop's ``<output>_ref``);
        None for ``references = ()`` (the robot's loop: its inputs are disturbances).

    Raises
    ------
    AnalysisError
        A reference that is not one of the loop's inputs.
    """
    names = getattr(loop, "references", None)
    inputs = loop.inputs
    if names is None:
        return inputs.signals[0] if inputs.size else None
    if not names:
        return None
    if names[0] not in inputs.names:
        raise AnalysisError(
            f"the loop's reference {names[0]!r} is not one of its inputs {list(inputs.names)}"
        )
    return inputs.signals[inputs.index(names[0])]


def _disturbance_matrix(ml: ModelLoop, disturbed: ca.Function) -> np.ndarray:
    """∂ẋ/∂d at the operating point (the linear prediction's disturbance input)."""
    x0, u0, p0 = _point(ml)
    n = disturbed.numel_in(2)
    point = {"x": x0, "u": u0, "d": np.zeros(n), "p": p0}
    return np.asarray(linearise_function(disturbed, point, states="x", inputs=("d",)).B, dtype=float)


def _step_response(
    ml: ModelLoop,
    lin: LinearisationResult,
    ref: str,
    title: str,
    step: float,
    run: tuple[ca.Function, int, float, int],
) -> ResponseComparison:
    """The step of the set-point *ref* of *ml* by *step*, nonlinear and linear (*run*: rate, nd, dt, steps)."""
    name = "step"
    rate, nd, dt, steps = run
    du = np.zeros(ml.loop.inputs.size)
    du[ml.loop.inputs.index(ref)] = step
    dx = _linear_run(np.asarray(lin.A, dtype=float), np.asarray(lin.B, dtype=float) @ du, dt, steps)
    states, bad = _nonlinear_run(ml, rate, _point(ml)[1] + du, np.zeros(nd), dt, steps)
    if bad:
        return ResponseComparison(name, title, float(step), "diverged", bad)
    return _compare(ml, lin, name, title, float(step), (du, states, dx), (dt, steps))


def loop_responses(
    ml: ModelLoop,
    lin: LinearisationResult,
    verdict: str,
    *,
    step: float = 0.1,
    disturbance: float | None = None,
    quick: bool = False,
    reason: str = "",
) -> tuple[ResponseComparison, ...]:
    """The reference step and the control-input disturbance steps, nonlinear vs linear.

    Parameters
    ----------
    ml : ModelLoop
        The loop at its operating point (the robot's included: no reference step).
    lin : LinearisationResult
        Its linearisation (:func:`~.model_loop.loop_linearisation`).
    verdict : str
        Its stability verdict: an ``"unstable"`` loop is not simulated.
    step : float
        Height of the reference step (unit of the loop's set-point, :func:`reference_input`).
    disturbance : float, optional
        Height of the disturbance steps (unit of the control input); default: the largest
        control-input deviation of the linear step response (the effort the step needs), or
        ``step`` without such an output or without a reference step.
    quick : bool
        At most 4 000 samples per run (else 20 000).
    reason : str
        The verdict's reason (quoted when not simulated).

    Returns
    -------
    tuple of ResponseComparison
        The step first (a loop with a set-point, :func:`reference_input`), then one
        disturbance per control input.

    Raises
    ------
    AnalysisError
        A model without a loop, or a bad amplitude.
    """
    if ml.loop is None:
        raise AnalysisError(f"{ml.name}: no closed loop to simulate")
    check_amplitudes(step, disturbance)
    u0 = _point(ml)[1]
    loop = ml.loop
    inputs = list(ml.control_inputs)
    ref = reference_input(loop)
    items: list[tuple[str, str, float | None, int | None]] = []
    if ref is not None:
        items.append(("step", f"step of {ref.name} by {step:g} {ref.unit}".rstrip(), float(step), None))
    items += [(f"disturbance {n}", n, None, i) for i, n in enumerate(inputs)]
    if verdict == "unstable":
        why = f"not simulated: the linearised loop is unstable ({reason or 'a pole in the right half plane'})"
        return tuple(
            ResponseComparison(n, t, a if a is not None else math.nan, "diverged", why)
            for n, t, a, _ in items
        )
    duration, dt = response_grid(np.linalg.eigvals(np.asarray(lin.A)), quick)
    steps = max(1, int(round(duration / dt)))
    check_limit("samples", (steps + 1) * loop.states.size, f"the responses of {ml.name} ({steps} steps)")
    disturbed = _disturbed(loop)
    rate = _rate(disturbed)
    A = np.asarray(lin.A, dtype=float)
    Bd = _disturbance_matrix(ml, disturbed)
    nd = Bd.shape[1]
    out: list[ResponseComparison] = []
    if ref is not None:
        out.append(_step_response(ml, lin, ref.name, items[0][1], float(step), (rate, nd, dt, steps)))
    if disturbance is None:
        effort = max((out[0].peak_deviation.get(n, 0.0) for n in inputs), default=0.0) if out else 0.0
        disturbance = effort if effort > 0 and math.isfinite(effort) else float(step)
    for name, channel, _, i in items[len(out) :]:
        d = np.zeros(nd)
        d[i] = disturbance
        title = f"disturbance step of {disturbance:.4g} on {channel}"
        dx = _linear_run(A, Bd @ d, dt, steps)
        states, bad = _nonlinear_run(ml, rate, u0, d, dt, steps)
        zero = np.zeros(loop.inputs.size)
        out.append(
            ResponseComparison(name, title, float(disturbance), "diverged", bad)
            if bad
            else _compare(ml, lin, name, title, float(disturbance), (zero, states, dx), (dt, steps))
        )
    return tuple(out)
