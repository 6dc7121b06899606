"""Linear analysis of any closed loop at its operating point (``dmeda analyse loop --model``).

:func:`analyse_model_loop` takes a :class:`~dmeda_ctrl.models.entry.ModelLoop` (a loop
with ``f``, ``cut``, ``outputs`` and layouts, at an equilibrium) and computes

* the exact linearisation (:func:`~.linearisation.linearise_function`): named A, B, C, D
  of ``ẋ = f(x, u, p)``, ``y = outputs(x, u, p)``;
* the closed-loop poles and damping (:func:`~.stability_analysis.stability`) and the verdict with
  its reason (:func:`stability_reason`): the least stable pole and the state its
  eigenvector lives on — an uncontrolled integrator reads
  ``marginally stable: pole 0 from theta (not fed back)``;
* per control input, the loop broken there with the other inputs closed
  (:func:`~.loops.channel_loop` on the linearised ``cut``): gain, phase and delay
  margins, crossovers, Ms, Mt and bandwidths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import ModelLoop

from .linearisation import LinearisationResult, linearise_function
from .loops import ChannelLoop, channel_loop
from .stability_analysis import StabilityResult, stability, stability_reason

__all__ = ["ModelLoopAnalysis", "analyse_model_loop", "stability_reason", "loop_linearisation"]


@dataclass(frozen=True)
class ModelLoopAnalysis:
    """Linear analysis of a closed loop at its operating point.

    Attributes
    ----------
    name : str
        The model (``--model``).
    linear : LinearisationResult
        Named A, B, C, D of the closed loop (inputs: the loop's, outputs: ``outputs``).
    closed_loop : StabilityResult
        Poles, damping, verdict.
    reason : str
        Why the verdict (:func:`stability_reason`).
    channels : tuple of ChannelLoop
        One broken loop per control input.
    point : dict
        ``{"x": {name: value}, "u": ..., "p": ...}``.
    trimmed : bool
        Whether the control input was solved for.
    notes : tuple of str
        Remarks (open-loop RHP poles of a channel).
    """

    name: str
    linear: LinearisationResult
    closed_loop: StabilityResult
    reason: str
    channels: tuple[ChannelLoop, ...]
    point: dict[str, dict[str, float]]
    trimmed: bool = False
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def stable(self) -> bool:
        """Verdict of the closed loop."""
        return self.closed_loop.stable

    def to_dict(self) -> dict[str, Any]:
        """JSON form of ``dmeda analyse loop --model`` (keys as the robot's output).

        Returns
        -------
        dict
            The point, the poles, the verdict and the margins of each channel (JSON-ready).
        """
        lin = self.linear
        return {
            "model": self.name,
            "stable": self.stable,
            "verdict": self.closed_loop.verdict,
            "reason": self.reason,
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in self.closed_loop.eigenvalues],
            "damping": self.closed_loop.damping_ratios,
            "natural_frequencies_rad_s": self.closed_loop.natural_frequencies,
            "states": list(lin.state_names),
            "inputs": list(lin.input_names),
            "outputs": list(lin.output_names),
            "A": lin.A,
            "B": lin.B,
            "C": lin.C,
            "D": lin.D,
            "operating_point": self.point,
            "trimmed": self.trimmed,
            "channels": {c.channel: c.to_dict() for c in self.channels},
            "notes": list(self.notes),
        }


def loop_linearisation(ml: ModelLoop) -> LinearisationResult:
    """Named linearisation of the closed loop of *ml* at its operating point.

    Parameters
    ----------
    ml : ModelLoop
        A resolved model (not the robot).

    Returns
    -------
    LinearisationResult
        States, inputs of the loop; outputs of ``loop.outputs`` (names of its
        ``output_layout`` when it has one).
    """
    loop = ml.loop
    out_lay = getattr(loop, "output_layout", None)
    return linearise_function(
        loop.f,
        ml.point(),
        states="x",
        inputs=("u",),
        outputs=loop.outputs,
        state_names=loop.states,
        input_names=loop.inputs,
        output_names=out_lay if out_lay is not None and out_lay.size == loop.outputs.numel_out(0) else None,
    )


def _cut(ml: ModelLoop) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    loop = ml.loop
    n = loop.cut.numel_in(1)
    names = list(loop.cut.name_in())
    # the break carries the operating command u_c0 (u_c does not depend on u_p: checked below),
    # so the plant is linearised where the loop runs, not at u = 0
    u_c0 = np.asarray(loop.cut(ml.x0, np.zeros(n), ml.u0, ml.p0)[1], dtype=float).ravel()
    point = {names[0]: ml.x0, names[1]: u_c0, names[2]: ml.u0, names[3]: ml.p0}
    lin = linearise_function(
        loop.cut,
        point,
        states=names[0],
        inputs=(names[1],),
        outputs=loop.cut.name_out(1),
        derivative=loop.cut.name_out(0),
    )
    if np.abs(lin.D).max(initial=0.0) > 0:
        raise AnalysisError("the controller output depends directly on the cut input; cannot cut there")
    return np.array(lin.A), np.array(lin.B), np.array(lin.C)


def analyse_model_loop(ml: ModelLoop, omega: np.ndarray | None = None) -> ModelLoopAnalysis:
    """Linearisation, poles, verdict with its reason and loop-at-a-time margins of *ml*.

    Parameters
    ----------
    ml : ModelLoop
        A resolved model (:func:`~dmeda_ctrl.models.entry.resolve_model`), not the robot.
    omega : ndarray, optional
        Frequency grid of the peaks [rad/s] (default ``np.logspace(-3, 5, 3000)``).

    Returns
    -------
    ModelLoopAnalysis
        The stability of the linearised loop and the margins of each control channel.

    Raises
    ------
    AnalysisError
        The robot (use :func:`~.loops.loop_analysis`), or a loop whose controller output
        depends directly on the cut input.
    """
    if ml.is_robot or ml.loop is None:
        raise AnalysisError("the robot's loops are analysed by dmeda_ctrl.analysis.loops.loop_analysis")
    lin = loop_linearisation(ml)
    closed = stability(lin)
    reason = stability_reason(lin.A, closed)
    A, B, C = _cut(ml)
    grid = np.logspace(-3, 5, 3000) if omega is None else np.asarray(omega, dtype=float)
    chans = tuple(channel_loop(name, A, B, C, i, grid) for i, name in enumerate(ml.control_inputs))
    notes = tuple(
        f"L_{c.channel} has {c.open_loop_rhp_poles} open-loop RHP pole(s): read PM/GM with the Nyquist plot"
        for c in chans
        if c.open_loop_rhp_poles
    )
    loop = ml.loop
    point = {
        "x": loop.states.as_dict(ml.x0),
        "u": loop.inputs.as_dict(ml.u0),
        "p": loop.parameters.as_dict(ml.p0),
    }
    if not all(math.isfinite(v) for part in point.values() for v in part.values()):
        raise AnalysisError("the operating point is not finite")
    return ModelLoopAnalysis(
        name=ml.name,
        linear=lin,
        closed_loop=closed,
        reason=reason,
        channels=chans,
        point=point,
        trimmed=ml.trimmed,
        notes=notes,
    )
