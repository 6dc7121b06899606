"""The closed loop's layouts and options: what :func:`~.tracking_loop.closed_loop` names.

The parameter groups of the kinematic law and of the ESO (:data:`KINEMATIC_PARAMETERS`,
:data:`ESO_PARAMETERS`), the signals of :attr:`~.tracking_loop.ClosedLoop.outputs`
(:data:`CLOSED_LOOP_OUTPUTS`, :data:`OUTPUT_NAMES`), the channels an actuation delay can act
on (:data:`DELAYED_SIGNALS`), the loop's options (:class:`ClosedLoopOptions`, validated
against those channels) and the state and parameter layouts that follow from a
configuration, a controller and the options (``_layouts``).  Every name here is also
importable from :mod:`.tracking_loop`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.config import POSITIVE_MINIMUM, Config, ESOGains, KinematicGains
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, layout
from dmeda_ctrl.options import require_nonnegative, require_positive
from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

from .disturbance import DisturbanceSpec
from .eso import ESO_STATES
from .plant import PlantModel
from .velocity import VelocityControllerModel

__all__ = [
    "ClosedLoopOptions",
    "KINEMATIC_PARAM_NAMES",
    "ESO_PARAM_NAMES",
    "KINEMATIC_PARAMETERS",
    "ESO_PARAMETERS",
    "CLOSED_LOOP_OUTPUTS",
    "OUTPUT_NAMES",
    "DELAYED_SIGNALS",
]

#: Gains of the kinematic law (closed-loop parameters; positive, as a configuration's).
KINEMATIC_PARAMETERS = layout(
    "kinematic",
    [
        ("kx", "1/s", "kinematic gain k_x", KinematicGains().kx, POSITIVE_MINIMUM),
        ("ky", "1/m2", "kinematic gain k_y", KinematicGains().ky, POSITIVE_MINIMUM),
        ("ktheta", "1/m", "kinematic gain k_theta", KinematicGains().ktheta, POSITIVE_MINIMUM),
    ],
)
#: Gains of the ESO (both channels; closed-loop parameters; positive, as a configuration's).
ESO_PARAMETERS = layout(
    "eso",
    [
        ("eso_beta1", "1/s", "ESO gain beta1", ESOGains().beta1, POSITIVE_MINIMUM),
        ("eso_beta2", "1/s2", "ESO gain beta2", ESOGains().beta2, POSITIVE_MINIMUM),
    ],
)
KINEMATIC_PARAM_NAMES = KINEMATIC_PARAMETERS.names
ESO_PARAM_NAMES = ESO_PARAMETERS.names
#: Channels of the signal an actuation delay acts on (ClosedLoopOptions.delay_signal).
DELAYED_SIGNALS = {"torque": ("tau_r", "tau_l"), "command": ("vc_v", "vc_omega", "dvc_v", "dvc_omega")}
#: The signals of :attr:`~.tracking_loop.ClosedLoop.outputs`: one group per output of the Function.
CLOSED_LOOP_OUTPUTS = Layout.concat(
    "y",
    ref=REFERENCE_LAYOUT,
    vc=layout(
        "vc",
        [("v_c", "m/s", "kinematic velocity command"), ("omega_c", "rad/s", "kinematic yaw-rate command")],
    ),
    dvc=layout(
        "dvc",
        [
            ("dv_c", "m/s2", "rate of the velocity command"),
            ("domega_c", "rad/s2", "rate of the yaw-rate command"),
        ],
    ),
    tau=layout(
        "tau",
        [
            ("tau_r_cmd", "N.m", "commanded right wheel torque"),
            ("tau_l_cmd", "N.m", "commanded left wheel torque"),
        ],
    ),
    tau_applied=layout(
        "tau_applied",
        [("tau_r", "N.m", "applied right wheel torque"), ("tau_l", "N.m", "applied left wheel torque")],
    ),
    z2=layout(
        "z2",
        [
            ("z2_v_est", "m/s2", "ESO estimate of the lumped disturbance on v"),
            ("z2_omega_est", "rad/s2", "ESO estimate of the lumped disturbance on omega"),
        ],
    ),
    xt=layout(
        "xt",
        [
            ("xt_v", "m/s2", "true lumped disturbance on v"),
            ("xt_omega", "rad/s2", "true lumped disturbance on omega"),
        ],
    ),
    e=layout(
        "e",
        [
            ("e_x", "m", "longitudinal tracking error in the robot frame"),
            ("e_y", "m", "lateral tracking error in the robot frame"),
            ("e_theta", "rad", "heading error"),
        ],
    ),
)
#: Outputs of :attr:`~.tracking_loop.ClosedLoop.outputs` (in order).
OUTPUT_NAMES = tuple(CLOSED_LOOP_OUTPUTS.groups)


@dataclass(frozen=True)
class ClosedLoopOptions:
    """Options of the closed loop (all off by default).

    Parameters
    ----------
    torque_limit : float or None
        Symmetric wheel-torque saturation |τ_i| ≤ limit [N·m] (applied to the command,
        before the delay; the ESO sees the saturated torque). ``None``: no limit.
    delay : float
        Actuation delay T ≥ 0 [s] between the commanded and the applied torque.
    pade_order : int
        Order (1 or 2) of the Padé approximant representing the delay in the continuous
        model :attr:`~.tracking_loop.ClosedLoop.f`.
    noise : float
        Multiplicative uniform measurement noise on (v, ω): ``y = V ⊙ (1 + n)``,
        ``n ~ U(−noise, noise)`` per channel, drawn once per fixed step (fixed-step only).
    use_eso : bool
        Feed the ESO state to the velocity controller (True) or zeros (no compensation;
        the observer still runs so its estimate can be inspected).
    eso_input : {"commanded", "applied"}
        Torque the ESO's known-input term ``M̄⁻¹B̄τ`` uses: the commanded one (default;
        the controller ignores the delay) or the applied, delayed one (the controller
        knows its actuator delay and replays its own past commands — a delayed-input ESO).
        Identical without delay.
    delay_signal : {"torque", "command"}
        What the delay acts on: the wheel torques (actuation delay, default) or the
        kinematic command ``(V_c, V̇_c)`` on its way to the velocity controller (a drive
        that receives velocity set-points late).

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> options = dc.ClosedLoopOptions(torque_limit=5.0, delay=0.01, pade_order=1)
    >>> loop = dc.closed_loop(options=options)
    >>> loop.states.names[-2:]                    # one Padé state per delayed torque
    ('delay_tau_r_1', 'delay_tau_l_1')
    """

    torque_limit: float | None = None
    delay: float = 0.0
    pade_order: int = 2
    noise: float = 0.0
    use_eso: bool = True
    eso_input: str = "commanded"
    delay_signal: str = "torque"

    def __post_init__(self) -> None:
        if self.torque_limit is not None:
            object.__setattr__(self, "torque_limit", require_positive("torque_limit", self.torque_limit))
        object.__setattr__(self, "delay", require_nonnegative("delay", self.delay))
        object.__setattr__(self, "noise", require_nonnegative("noise", self.noise))
        if self.pade_order not in (1, 2):
            raise ModelError(f"pade_order must be 1 or 2, got {self.pade_order!r}")
        if self.delay_signal not in DELAYED_SIGNALS:
            raise ModelError(f"delay_signal must be 'torque' or 'command', got {self.delay_signal!r}")
        if self.eso_input not in ("commanded", "applied"):
            raise ModelError(f"eso_input must be 'commanded' or 'applied', got {self.eso_input!r}")
        if not isinstance(self.use_eso, bool):
            raise ModelError(f"use_eso must be True or False, got {self.use_eso!r}")


def _layouts(
    config: Config,
    dist: DisturbanceSpec,
    ctrl: VelocityControllerModel,
    options: ClosedLoopOptions,
    plant: PlantModel,
) -> tuple[Layout, Layout]:
    """State and parameter layouts of the closed loop (defaults of the parameters = p0)."""
    channels = DELAYED_SIGNALS[options.delay_signal]
    order = options.pade_order if options.delay > 0 else 0
    delay = layout("delay", [f"delay_{ch}_{k + 1}" for ch in channels for k in range(order)])
    try:
        states = Layout.concat(
            "x",
            plant=plant.states,
            eso=ESO_STATES,
            controller=layout("controller", ctrl.state_names),
            delay=delay,
        ).titled("closed-loop state")
        parameters = Layout.concat(
            "p",
            plant=plant.parameters.with_defaults(dist.parameter_vector(config.robot)),
            kinematic=KINEMATIC_PARAMETERS.with_defaults(
                [config.kinematic.kx, config.kinematic.ky, config.kinematic.ktheta]
            ),
            eso=ESO_PARAMETERS.with_defaults([config.eso.beta1, config.eso.beta2]),
            controller=layout("controller", ctrl.param_names).with_defaults(np.asarray(ctrl.p0, dtype=float)),
        ).titled("closed-loop parameter")
    except ModelError as exc:
        raise ModelError(
            f"controller {ctrl.name!r}: its state or parameter names clash with the closed loop's ({exc})"
        ) from exc
    return states, parameters
