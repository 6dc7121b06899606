"""DME-DA dynamic (velocity) controller with ESO compensation (the paper's Eq. 13).

The paper's Eq. 13 read as standard active disturbance rejection control (ADRC)::

    e_c = V_c − V
    u   = V̇_c + K_f e_c − z2          (z2 = ESO disturbance estimate; 0 without the ESO)
    τ   = B̄⁻¹ M̄ u                     (nominal M̄, B̄ from the Config)

``V_c`` is the Kanayama command of :mod:`.kinematic` and ``V̇_c`` its exact symbolic time
derivative (not a finite difference).  ``K_f = diag(kv, komega)`` (default ``diag(100,
100)``) are the controller's tunable parameters ``k``.  The controller is stateless.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, DynamicGains, default_config
from dmeda_ctrl.layouts import SymT, layout

from .eso import ESO_STATES
from .velocity import (
    VelocityControllerModel,
    nominal_input_matrix,
    velocity_controller_model,
)

__all__ = ["DME_DA_PARAMETERS", "DME_DA_PARAM_NAMES", "dme_da_controller", "dme_da_torque"]

#: Tunable parameters of the DME-DA velocity controller: the diagonal of ``K_f``.
DME_DA_PARAMETERS = layout(
    "dme_da",
    [
        ("kv", "1/s", "velocity-loop gain K_f on v", DynamicGains().kv),
        ("komega", "1/s", "velocity-loop gain K_f on omega", DynamicGains().komega),
    ],
)
DME_DA_PARAM_NAMES = DME_DA_PARAMETERS.names


def dme_da_torque(
    y: SymT,
    vc: SymT,
    dvc: SymT,
    z2: SymT,
    kf: SymT,
    mbar: np.ndarray,
    bbar: np.ndarray,
) -> SymT:
    """Torque ``τ = B̄⁻¹ M̄ (V̇_c + K_f (V_c − y) − z2)`` as a CasADi expression (2,).

    Parameters
    ----------
    y, vc, dvc, z2 : casadi expressions (2,)
        Measured velocities, command, its derivative, disturbance estimate.
    kf : casadi expression (2,)
        Diagonal of ``K_f``.
    mbar, bbar : ndarray (2, 2)
        Nominal inertia and input matrices.

    Returns
    -------
    casadi expression (2,)
        Wheel torques ``(τ_r, τ_l)`` [N·m].
    """
    u = dvc + kf * (vc - y) - z2
    gain = ca.DM(np.linalg.solve(bbar, mbar))
    return ca.mtimes(gain, u)


def dme_da_controller(config: Config | None = None, compensate: bool = True) -> VelocityControllerModel:
    """The DME-DA velocity controller as a :class:`VelocityControllerModel`.

    Parameters
    ----------
    config : Config, optional
        Nominal robot parameters and ``K_f`` defaults (``config.dynamic``).
    compensate : bool
        Subtract the ESO estimate ``z2`` (True, DME-DA) or not (plain feed-forward + P).

    Returns
    -------
    VelocityControllerModel
        Named ``"dme-da"`` (or ``"dme-da-no-eso"`` without compensation).
    """
    config = config or default_config()
    mbar, bbar = nominal_input_matrix(config)

    def build(xc: ca.SX, y: ca.SX, vc: ca.SX, dvc: ca.SX, z: ca.SX, k: ca.SX) -> tuple[ca.SX, None]:
        z2 = ESO_STATES.part(z, "z2") if compensate else ca.SX.zeros(2)
        return dme_da_torque(y, vc, dvc, z2, k, mbar, bbar), None

    return velocity_controller_model(
        "dme-da" if compensate else "dme-da-no-eso",
        build,
        param_names=DME_DA_PARAM_NAMES,
        p0=tuple(DME_DA_PARAMETERS.vector(kv=config.dynamic.kv, komega=config.dynamic.komega)),
        uses_eso=compensate,
        meta={"law": "tau = B^-1 M (dVc + Kf (Vc - V) - z2)"},
    )
