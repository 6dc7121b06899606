"""Loop-at-a-time analysis of the robot's velocity loops, broken at the plant input.

The robot is analysed by the common path of every ``--model`` loop
(:func:`~.model_loop.analyse_model_loop` on its :class:`~dmeda_ctrl.models.robot_loops.RobotLoop`,
cut at the wheel torques): ẋ = A x + B τ_p, τ_c = C x — the plant is driven by τ_p, the
velocity controller (with the ESO, which sees the *commanded* τ_c) produces τ_c; the loop
closes with τ_p = τ_c.  Breaking channel i with the other channel closed gives the SISO
loop transfer function (:func:`~.loop_channels.channel_loop`)::

    L_i(s) = −e_iᵀ C (sI − A − B P_i C)⁻¹ B e_i

What is the robot's own is added to that path (:func:`loop_analysis`): two cut
coordinates — ``"acceleration"`` (default), the decoupled control accelerations
a = M̄⁻¹B̄τ on the (v, ω) channels in which the ESO and the controller are designed, and
``"torque"``, the physical wheel torques (τ_r, τ_l); the pose frozen on the reference
(the velocity loops alone) or the kinematic loop closed (``outer_loop``); the note on the
linearised yaw friction.

For the DME-DA law with a linear ESO and no friction, the (v or ω) velocity loop is
L(s) = (K_f s² + (K_f β1 + β2) s + K_f β2) / (s² (s + β1)) and the closed loop factors
as (s + K_f)(s² + β1 s + β2) (separation): :func:`analytic_velocity_loop` gives it for
cross-checks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.config import Config, ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.entry import ModelLoop, robot_model_loop
from dmeda_ctrl.options import require_finite

from .loop_channels import ChannelLoop, channel_loop, peak_gain, rhp_pole_count
from .model_loop import LoopCut, ModelLoopAnalysis, analyse_model_loop
from .stability_analysis import StabilityResult
from .stability_analysis_margins import delay_margin

__all__ = [
    "ChannelLoop",
    "channel_loop",
    "LoopAnalysis",
    "loop_analysis",
    "robot_loop_analysis",
    "friction_notes",
    "analytic_velocity_loop",
    "peak_gain",
    "delay_margin",
    "rhp_pole_count",
]

#: The cut channels of each coordinate system.
_CHANNELS = {"acceleration": ("v", "omega"), "torque": ("tau_r", "tau_l")}


def analytic_velocity_loop(kf: float, beta1: float, beta2: float) -> Any:
    """Closed-form L(s) of one DME-DA velocity channel (no friction).

    Parameters
    ----------
    kf : float
        Velocity-loop gain K_f [1/s].
    beta1, beta2 : float
        ESO gains.

    Returns
    -------
    control.TransferFunction
        The independent cross-check of the numerically cut loop.
    """
    import control

    return control.tf([kf, kf * beta1 + beta2, kf * beta2], [1.0, beta1, 0.0, 0.0], name="L")


def _channel_named(channels: tuple[ChannelLoop, ...], name: str) -> ChannelLoop:
    """The channel *name* of *channels* (the robot's continuous and sampled analyses)."""
    for c in channels:
        if c.channel == name:
            return c
    raise AnalysisError(f"no channel {name!r}; channels are {[c.channel for c in channels]}")


def _eso_json(eso: ESOGains) -> dict[str, float]:
    """The ``eso`` entry of the robot's loop JSON (continuous and sampled)."""
    return {"beta1": eso.beta1, "beta2": eso.beta2, "alpha": eso.alpha, "delta": eso.delta}


@dataclass(frozen=True)
class LoopAnalysis:
    """Loop-at-a-time analysis of the (velocity or full tracking) loop.

    Attributes
    ----------
    channels : tuple of ChannelLoop
        One per cut channel.
    closed_loop : StabilityResult
        Eigenvalue analysis of the unbroken loop.
    coordinates : str
        ``"acceleration"`` or ``"torque"``.
    outer_loop : bool
        True if the kinematic (position) loop is closed while the velocity loop is cut.
    eso : ESOGains
        Observer gains used.
    v_ref, omega_ref : float
        Operating point.
    notes : tuple of str
        The robot's remarks (the linearised friction).
    common : ModelLoopAnalysis or None, default None
        The common analysis it extends (:func:`~.model_loop.analyse_model_loop`).
    """

    channels: tuple[ChannelLoop, ...]
    closed_loop: StabilityResult
    coordinates: str
    outer_loop: bool
    eso: ESOGains
    v_ref: float
    omega_ref: float
    notes: tuple[str, ...] = field(default_factory=tuple)
    common: ModelLoopAnalysis | None = None

    @property
    def stable(self) -> bool:
        """Verdict of the closed loop."""
        return self.closed_loop.stable

    def channel(self, name: str) -> ChannelLoop:
        """The loop of one channel by name.

        Parameters
        ----------
        name : str
            ``"v"``, ``"omega"``, ``"tau_r"`` or ``"tau_l"``.

        Returns
        -------
        ChannelLoop
            The channel's loop transfer function and its margins.
        """
        return _channel_named(self.channels, name)

    def to_dict(self) -> dict[str, Any]:
        """JSON form used by ``dmeda analyse loop``.

        Returns
        -------
        dict
            Every channel's numbers, the closed-loop poles and verdict, and the settings.
        """
        return {
            "stable": self.stable,
            "verdict": self.closed_loop.verdict,
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in self.closed_loop.eigenvalues],
            "coordinates": self.coordinates,
            "outer_loop": self.outer_loop,
            "eso": _eso_json(self.eso),
            "v_ref": self.v_ref,
            "omega_ref": self.omega_ref,
            "channels": {c.channel: c.to_dict() for c in self.channels},
            "notes": list(self.notes),
        }


def loop_analysis(
    config: Config | None = None,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    heading: float = 0.0,
    eso: ESOGains | None = None,
    outer_loop: bool = False,
    coordinates: str = "acceleration",
    omega: np.ndarray | None = None,
) -> LoopAnalysis:
    """Break the velocity loops at the plant input, one channel at a time.

    Parameters
    ----------
    config : Config, optional
        Robot, gains (K_f from ``config.dynamic``); default configuration if omitted.
    v_ref, omega_ref, heading : float
        Operating point (straight line by default).
    eso : ESOGains, optional
        Observer gains (default ``config.eso``).
    outer_loop : bool
        Keep the kinematic loop closed (full tracking loop) while cutting; default: the
        velocity loops alone with the pose frozen.
    coordinates : {"acceleration", "torque"}
        Where to cut (see module notes).
    omega : array, optional
        Frequency grid [rad/s] for the peaks; default ``np.logspace(-3, 5, 3000)``
        (1e-3 ... 1e5 rad/s, 3000 points).

    Returns
    -------
    LoopAnalysis
        One :class:`ChannelLoop` per cut channel (loop transfer function, margins,
        sensitivity peaks and bandwidths), the closed loop and whether it is stable.

    See Also
    --------
    dmeda_ctrl.analysis.stability_analysis.stability_margins : The margins of one loop.
    dmeda_ctrl.analysis.observer.analyse_observer : The observer alone.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> analysis = dc.loop_analysis(v_ref=0.5)         # the paper's robot and gains
    >>> [loop.channel for loop in analysis.channels], analysis.stable
    (['v', 'omega'], True)
    >>> v = analysis.channel("v")
    >>> print(f"PM {v.phase_margin_deg:.0f} deg, Ms {v.Ms:.2f}")
    PM 80 deg, Ms 1.00
    """
    for name, value in (("v_ref", v_ref), ("omega_ref", omega_ref), ("heading", heading)):
        require_finite(name, value, AnalysisError)
    _check_coordinates(coordinates)
    config = config or default_config()
    ml = robot_model_loop(
        config, v_ref=v_ref, omega_ref=omega_ref, heading=heading, eso=eso, outer_loop=outer_loop
    )
    return robot_loop_analysis(ml, coordinates, omega)


def _check_coordinates(coordinates: str) -> None:
    if coordinates not in _CHANNELS:
        raise AnalysisError(f"coordinates must be one of {sorted(_CHANNELS)}, got {coordinates!r}")


def friction_notes(config: Config, omega_ref: float) -> tuple[str, ...]:
    """The note on the linearised yaw friction at ω_r (none above its smoothing scale).

    Parameters
    ----------
    config : Config
        The robot (friction level and smoothing scale v_s).
    omega_ref : float
        The reference yaw rate [rad/s].

    Returns
    -------
    tuple of str
        At |ω_r| < v_s the tanh friction linearises to a viscous term F_θ/(I v_s): the
        margins hold only that close to ω_r.
    """
    fr, vs = config.robot.friction[2], config.robot.friction_smoothing
    if not (fr > 0 and abs(omega_ref) < vs):
        return ()
    return (
        f"at omega = {omega_ref:g} the smoothed yaw friction linearises to a viscous term "
        f"F_theta/(I v_s) = {fr / (config.robot.inertia * vs):.4g} 1/s "
        f"(valid only for |omega| < v_s = {vs:g} rad/s)",
    )


def robot_loop_analysis(
    ml: ModelLoop, coordinates: str = "acceleration", omega: np.ndarray | None = None
) -> LoopAnalysis:
    """The common loop analysis of the robot's loop plus the robot's additions.

    :func:`~.model_loop.analyse_model_loop` on ``ml`` (its
    :class:`~dmeda_ctrl.models.robot_loops.RobotLoop`, cut at the wheel torques) with the
    robot's reading of the cut: the channels ``v``/``omega`` at the decoupled control
    accelerations a = M̄⁻¹B̄τ (``coordinates="acceleration"``) or ``tau_r``/``tau_l``; the
    closed loop of that cut; the friction note.

    Parameters
    ----------
    ml : ModelLoop
        The robot (:func:`~dmeda_ctrl.models.entry.robot_model_loop`, or
        ``resolve_model("robot")``).
    coordinates : {"acceleration", "torque"}
        Where to cut.
    omega : array, optional
        Frequency grid [rad/s] of the peaks (default ``np.logspace(-3, 5, 3000)``).

    Returns
    -------
    LoopAnalysis
        The robot's result; :attr:`LoopAnalysis.common` holds the common one (named A, B,
        C, D of the loop, the verdict's reason, the operating point).

    Raises
    ------
    AnalysisError
        Not the robot's loop, unknown coordinates, or an acceleration cut of a loop
        without an input matrix.
    """
    _check_coordinates(coordinates)
    loop = ml.loop
    if not ml.is_robot or loop is None or ml.config is None:
        raise AnalysisError(f"{ml.name}: not the robot's loop (use analyse_model_loop)")
    matrix = None
    if coordinates == "acceleration":
        matrix = getattr(loop, "input_matrix", None)
        if matrix is None:
            raise AnalysisError("the loop has no input matrix: cut it in torque coordinates")
    common = analyse_model_loop(ml, omega, cut=LoopCut(_CHANNELS[coordinates], matrix))
    return LoopAnalysis(
        channels=common.channels,
        closed_loop=common.closed_loop,
        coordinates=coordinates,
        outer_loop=loop.outer_loop,
        eso=loop.eso,
        v_ref=loop.v_ref,
        omega_ref=loop.omega_ref,
        notes=friction_notes(ml.config, loop.omega_ref),
        common=common,
    )
