"""Two-link planar arm: the Lagrange derivation against the textbook closed form of M, C, G.

Joint angles q = (q1, q2) measured from the horizontal (q2 relative to link 1), gravity
along −y, link i with mass m_i, length l_i, centre of mass at lc_i from its joint and
inertia I_i about its centre of mass, joint torques τ = (tau1, tau2). The textbook form
(Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, §7.4) is::

    M11 = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos q2) + I1 + I2
    M12 = m2 (lc2² + l1 lc2 cos q2) + I2,       M22 = m2 lc2² + I2
    h   = −m2 l1 lc2 sin q2,  C = [[h q̇2, h (q̇1 + q̇2)], [−h q̇1, 0]]
    G   = ((m1 lc1 + m2 l1) g cos q1 + m2 lc2 g cos(q1 + q2),  m2 lc2 g cos(q1 + q2))

Only the positions of the two centres of mass are typed in; M, C and G are derived.
Run ``python examples/two_link_arm.py OUT_DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.io import atomic_write_text, dumps_json
from dmeda_ctrl.layouts import layout
from dmeda_ctrl.models.lagrange import LagrangianSystem

__all__ = ["main", "arm_system", "textbook_matrices", "ARM_PARAMETERS"]

#: Parameters of the arm (names, units, defaults).
ARM_PARAMETERS = layout(
    "p",
    [
        ("m1", "kg", "mass of link 1", 1.2),
        ("m2", "kg", "mass of link 2", 0.8),
        ("l1", "m", "length of link 1", 0.5),
        ("lc1", "m", "joint 1 to the centre of mass of link 1", 0.25),
        ("lc2", "m", "joint 2 to the centre of mass of link 2", 0.2),
        ("I1", "kg.m2", "inertia of link 1 about its centre of mass", 0.025),
        ("I2", "kg.m2", "inertia of link 2 about its centre of mass", 0.011),
        ("g", "m/s2", "gravitational acceleration", 9.81),
    ],
)


def arm_system() -> LagrangianSystem:
    """The arm as a :class:`~dmeda_ctrl.models.lagrange.LagrangianSystem`.

    Returns
    -------
    LagrangianSystem
        Coordinates ``q1, q2``, velocities ``dq1, dq2``, inputs ``tau1, tau2`` (joint
        torques, ``input_map`` the identity), parameters :data:`ARM_PARAMETERS`.
    """
    q1, q2, dq1, dq2 = (ca.SX.sym(n) for n in ("q1", "q2", "dq1", "dq2"))
    m1, m2, l1, lc1, lc2, i1, i2, g = (ca.SX.sym(n) for n in ARM_PARAMETERS.names)
    q, dq = ca.vertcat(q1, q2), ca.vertcat(dq1, dq2)
    c1 = ca.vertcat(lc1 * ca.cos(q1), lc1 * ca.sin(q1))
    c2 = ca.vertcat(l1 * ca.cos(q1) + lc2 * ca.cos(q1 + q2), l1 * ca.sin(q1) + lc2 * ca.sin(q1 + q2))
    v1, v2 = ca.jtimes(c1, q, dq), ca.jtimes(c2, q, dq)
    kinetic = 0.5 * m1 * ca.dot(v1, v1) + 0.5 * m2 * ca.dot(v2, v2)
    kinetic += 0.5 * i1 * dq1**2 + 0.5 * i2 * (dq1 + dq2) ** 2
    potential = g * (m1 * c1[1] + m2 * c2[1])
    tau = ca.vertcat(ca.SX.sym("tau1"), ca.SX.sym("tau2"))
    units = {"q1": "rad", "q2": "rad", "dq1": "rad/s", "dq2": "rad/s", "tau1": "N.m", "tau2": "N.m"}
    return LagrangianSystem(q, dq, kinetic, potential, inputs=tau, parameters=ARM_PARAMETERS, units=units)


def textbook_matrices(q: Any, dq: Any, p: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M(q), C(q, q̇), G(q) of the textbook closed form (NumPy).

    Parameters
    ----------
    q, dq : array_like (2,)
        Joint angles and rates.
    p : array_like (8,)
        Parameters in the order of :data:`ARM_PARAMETERS`.

    Returns
    -------
    (ndarray, ndarray, ndarray)
        The 2×2 mass matrix, the 2×2 Coriolis matrix and the gravity vector.
    """
    m1, m2, l1, lc1, lc2, i1, i2, g = (float(v) for v in np.asarray(p, dtype=float))
    q1, q2 = (float(v) for v in q)
    dq1, dq2 = (float(v) for v in dq)
    c2 = np.cos(q2)
    m11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2
    m12 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
    M = np.array([[m11, m12], [m12, m2 * lc2**2 + i2]])
    h = -m2 * l1 * lc2 * np.sin(q2)
    C = np.array([[h * dq2, h * (dq1 + dq2)], [-h * dq1, 0.0]])
    G = np.array(
        [
            (m1 * lc1 + m2 * l1) * g * np.cos(q1) + m2 * lc2 * g * np.cos(q1 + q2),
            m2 * lc2 * g * np.cos(q1 + q2),
        ]
    )
    return M, C, G


def main(out_dir: str | Path, show: bool = False, samples: int = 50, seed: int = 0) -> dict[str, Any]:
    """Compare the derived M, C, G with the textbook form at random states; write ``arm.json``.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (``arm.json``).
    show : bool
        Print the result.
    samples : int
        Number of random (q, q̇, p) points.
    seed : int
        Seed of the sample points.

    Returns
    -------
    dict
        Largest relative differences of M, C, G and the names of the model's signals.
    """
    model = arm_system().derive()
    mats = model.matrices()
    rng = np.random.default_rng(seed)
    worst = {"M": 0.0, "C": 0.0, "G": 0.0}
    for _ in range(samples):
        q, dq = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2)
        p = model.p0 * rng.uniform(0.5, 1.5, model.parameters.size)
        derived = [np.asarray(v, dtype=float) for v in mats(q, dq, np.zeros(2), p)[:3]]
        for key, got, ref in zip(("M", "C", "G"), derived, textbook_matrices(q, dq, p)):
            diff = np.abs(got.reshape(ref.shape) - ref).max() / max(1.0, np.abs(ref).max())
            worst[key] = max(worst[key], float(diff))
    out = {
        "max_relative_difference": worst,
        "samples": samples,
        "states": list(model.states.names),
        "inputs": list(model.inputs.names),
        "parameters": list(model.parameters.names),
    }
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(out_dir) / "arm.json", dumps_json(out, indent=2))
    if show:  # pragma: no cover
        print(dumps_json(out, indent=2))
    return out


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1] if len(sys.argv) > 1 else "example-out", show=True)
