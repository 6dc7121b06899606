"""DME-DA dynamic (velocity) controller with ESO compensation (DESIGN.md §5, Eq. 13).

Standard ADRC reading of the paper's Eq. 13::

    e_c = V_c − V
    u   = V̇_c + K_f e_c − z2          (z2 = ESO disturbance estimate; 0 without the ESO)
    τ   = B̄⁻¹ M̄ u                     (nominal M̄, B̄ from the Config)

``K_f = diag(kv, komega)`` are the controller's tunable parameters ``k``.  Stateless.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, default_config

from .velocity import (
    VelocityControllerModel,
    nominal_input_matrix,
    velocity_controller_model,
)

__all__ = ["DME_DA_PARAM_NAMES", "dme_da_controller", "dme_da_torque"]

#: Tunable parameters of the DME-DA velocity controller.
DME_DA_PARAM_NAMES = ("kv", "komega")


def dme_da_torque(y, vc, dvc, z2, kf, mbar: np.ndarray, bbar: np.ndarray):
    """Torque ``τ = B̄⁻¹ M̄ (V̇_c + K_f (V_c − y) − z2)`` as a CasADi expression (2,).

    Parameters
    ----------
    y, vc, dvc, z2 : casadi expressions (2,)
        Measured velocities, command, its derivative, disturbance estimate.
    kf : casadi expression (2,)
        Diagonal of ``K_f``.
    mbar, bbar : ndarray (2, 2)
        Nominal inertia and input matrices.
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
    """
    config = config or default_config()
    mbar, bbar = nominal_input_matrix(config)

    def build(xc, y, vc, dvc, z, k):
        z2 = z[2:4] if compensate else ca.SX.zeros(2)
        return dme_da_torque(y, vc, dvc, z2, k, mbar, bbar), None

    return velocity_controller_model(
        "dme-da" if compensate else "dme-da-no-eso",
        build,
        param_names=DME_DA_PARAM_NAMES,
        p0=(config.dynamic.kv, config.dynamic.komega),
        uses_eso=compensate,
        meta={"law": "tau = B^-1 M (dVc + Kf (Vc - V) - z2)"},
    )
