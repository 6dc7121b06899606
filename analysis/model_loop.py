"""Linear analysis of any closed loop at its operating point (``dmeda analyse loop --model``).

:func:`analyse_model_loop` takes a :class:`~dmeda_ctrl.models.entry.ModelLoop` (a loop
with ``f``, ``cut``, ``outputs`` and layouts, at an equilibrium) and computes

* the exact linearisation (:func:`~.linearisation.linearise_function`): named A, B, C, D
  of ``ẋ = f(x, u, p)``, ``y = outputs(x, u, p)``;
* the closed-loop poles and damping (:func:`~.stability_analysis.stability_analysis`) and the verdict with
  its reason (:func:`stability_reason`): the least stable pole and the state its
  eigenvector lives on — an uncontrolled integrator reads
  ``marginally stable: pole 0 from theta (not fed back)``;
* per control input, the loop broken there with the other inputs closed
  (:func:`~.loop_channels.channel_loop` on the linearised ``cut``): gain, phase and delay
  margins, crossovers, Ms, Mt and bandwidths.

A built-in model may read its cut in other coordinates (:class:`LoopCut`): the robot
(:func:`~.loops.loop_analysis`) cuts its velocity loops at the decoupled control
accelerations a = M τ, names the channels ``v``/``omega`` and takes the closed loop as the
cut loop closed again, A + B C — the same code path with these additions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import ModelLoop

from .linearisation import LinearisationResult, linearise_function
from .loop_channels import ChannelLoop, channel_loop
from .stability_analysis import StabilityResult, stability, stability_reason

__all__ = [
    "ModelLoopAnalysis",
    "LoopCut",
    "analyse_model_loop",
    "stability_reason",
    "loop_linearisation",
    "cut_matrices",
    "operating_command",
]


@dataclass(frozen=True, eq=False)
class LoopCut:
    """How a model reads the cut of its loop (the additions of a built-in model).

    Without one, the channels are the loop's control inputs and the closed loop is the
    linearisation of ``f``.  With one, the margins are those of the cut in the coordinates
    ``a = M u_p`` and the closed loop reported is the cut loop closed again, ``A + B C``
    in these coordinates: the poles and the channel loops come from one matrix triple.

    Attributes
    ----------
    channels : tuple of str
        Names of the cut channels (one per entry of ``u_p``).
    input_matrix : numpy.ndarray, optional
        ``M`` (square, invertible): cut at ``a = M u_p``, i.e. ``B → B M⁻¹``, ``C → M C``
        (the robot's decoupled control accelerations, ``M = M̄⁻¹B̄``); ``None``: at ``u_p``.
    """

    channels: tuple[str, ...]
    input_matrix: np.ndarray | None = None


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


def _with_parameters(cut: ca.Function, p: np.ndarray) -> ca.Function:
    """*cut* with its parameters bound to *p* before it is differentiated (SX Functions).

    The constant subexpressions are folded as in a loop built at these parameters, so the
    Jacobians are bitwise those of such a loop.  The robot's margins were always computed
    on a loop built at its parameters; differentiating with ``p`` symbolic rounds one entry
    of its outer loop's A one ulp differently, which moves the gain margin by 7e-10 and the
    Ms frequency by 7e-8 (relative): ill-conditioned numbers, kept bitwise this way.
    """
    if not cut.is_a("SXFunction"):
        return cut
    names = list(cut.name_in())
    syms = [ca.SX.sym(names[i], cut.sparsity_in(i)) for i in range(3)]
    return ca.Function(cut.name(), syms, list(cut(*syms, ca.DM(p))), names[:3], list(cut.name_out()))


def operating_command(ml: ModelLoop) -> np.ndarray:
    """The controller's command ``u_c0`` at the operating point: what the cut plant inputs receive.

    Parameters
    ----------
    ml : ModelLoop
        A resolved model with its loop.

    Returns
    -------
    ndarray
        One value per control input (:attr:`~dmeda_ctrl.models.entry.ModelLoop.control_inputs`),
        the controller output of ``loop.cut`` at ``(x0, u0, p0)``; it is the command of the
        linearisation when the controller output does not depend on the cut input, which
        :func:`cut_matrices` checks.
    """
    loop, pt = ml.loop, ml.point()
    n = loop.cut.numel_in(1)
    return np.asarray(loop.cut(pt["x"], np.zeros(n), pt["u"], pt["p"])[1], dtype=float).ravel()


def cut_matrices(ml: ModelLoop) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loop of *ml* cut at its control inputs: ``ẋ = A x + B u_p``, ``u_c = C x``.

    Linearised at the operating point with the break carrying the operating command
    ``u_c0`` (the plant is linearised where the loop runs, not at ``u_p = 0``).

    Parameters
    ----------
    ml : ModelLoop
        A resolved model with its loop.

    Returns
    -------
    (ndarray, ndarray, ndarray)
        A, B, C; the loop closes with ``u_p = u_c``.

    Raises
    ------
    AnalysisError
        The controller output depends directly on the cut input (``D ≠ 0``).
    """
    loop, pt = ml.loop, ml.point()
    names = list(loop.cut.name_in())
    u_c0 = operating_command(ml)  # u_c does not depend on u_p (checked below)
    lin = linearise_function(
        _with_parameters(loop.cut, pt["p"]),
        {names[0]: pt["x"], names[1]: u_c0, names[2]: pt["u"]},
        states=names[0],
        inputs=(names[1],),
        outputs=loop.cut.name_out(1),
        derivative=loop.cut.name_out(0),
    )
    if np.abs(lin.D).max(initial=0.0) > 0:
        raise AnalysisError("the controller output depends directly on the cut input; cannot cut there")
    return np.array(lin.A), np.array(lin.B), np.array(lin.C)


def _read_cut(
    ml: ModelLoop, cut: LoopCut, A: np.ndarray, B: np.ndarray, C: np.ndarray
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, StabilityResult, str]:
    """(channels, B, C in the cut's coordinates, closed loop A + B C and its reason)."""
    channels = tuple(cut.channels)
    if len(channels) != B.shape[1]:
        raise AnalysisError(f"the cut has {B.shape[1]} channel(s), {len(channels)} names given")
    if cut.input_matrix is not None:
        M = np.asarray(cut.input_matrix, dtype=float)
        if M.shape != (B.shape[1],) * 2:
            raise AnalysisError(f"the input matrix must be {B.shape[1]}x{B.shape[1]}, is {M.shape}")
        try:
            B, C = B @ np.linalg.inv(M), M @ C
        except np.linalg.LinAlgError:
            raise AnalysisError("the input matrix of the cut is singular") from None
    A_cl = A + B @ C
    closed = replace(stability(A_cl), state_names=tuple(ml.loop.states.names))
    return channels, B, C, closed, stability_reason(A_cl, closed)


def analyse_model_loop(
    ml: ModelLoop, omega: np.ndarray | None = None, *, cut: LoopCut | None = None
) -> ModelLoopAnalysis:
    """Linearisation, poles, verdict with its reason and loop-at-a-time margins of *ml*.

    Parameters
    ----------
    ml : ModelLoop
        A resolved model (:func:`~dmeda_ctrl.models.entry.resolve_model`), the robot's
        included.
    omega : ndarray, optional
        Frequency grid of the peaks [rad/s] (default ``np.logspace(-3, 5, 3000)``).
    cut : LoopCut, optional
        The model's own reading of the cut (channel names, coordinates; the closed loop
        from the cut): the robot's :func:`~.loops.loop_analysis` passes it.

    Returns
    -------
    ModelLoopAnalysis
        The stability of the linearised loop and the margins of each control channel.

    Raises
    ------
    AnalysisError
        A model without a loop, a loop whose controller output depends directly on the cut
        input, or a *cut* whose channels or input matrix do not fit the cut.
    """
    if ml.loop is None:
        raise AnalysisError(f"{ml.name}: no closed loop to analyse")
    lin = loop_linearisation(ml)
    A, B, C = cut_matrices(ml)
    if cut is None:
        channels, closed = ml.control_inputs, stability(lin)
        reason = stability_reason(lin.A, closed)
    else:
        channels, B, C, closed, reason = _read_cut(ml, cut, A, B, C)
    grid = np.logspace(-3, 5, 3000) if omega is None else np.asarray(omega, dtype=float)
    chans = tuple(channel_loop(name, A, B, C, i, grid) for i, name in enumerate(channels))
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
