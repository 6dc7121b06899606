"""A DC drive's position loop from continuous ADRC to verified C: sample rate, simulation, code.

The drive ``J θ̈ = −b θ̇ + K i`` (J = 0.01 kg·m², b = 0.1 N·m·s, K = 0.5 N·m/A) is closed with
linear ADRC on θ (relative degree 2, order-3 ESO) in continuous time (ω_c = 20, ω_o = 100 rad/s).
Then:

1. the discrete observer at T = 25 ms: the forward-Euler ESO (ω_o·T = 2.5 > 2) is unstable, the
   zoh ESO stable (exact Schur–Cohn test);
2. the sampled loop (zoh ESO, plant integrated between samples with the current held) against
   the continuous loop at T = 1 ms and 0.5 ms: the difference is first order in T;
3. the controller at T = 1 ms with a ±2 A current limit as C99, compiled and compared with the
   toolbox's step over 10⁴ samples (bit for bit), and its time per call.

Run ``python examples/discrete_drive.py OUT_DIR``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.io import atomic_write_text, dumps_json
from dmeda_ctrl.models.adrc import ADRCLoop, adrc_controller
from dmeda_ctrl.models.codegen_c import generate_c, write_c
from dmeda_ctrl.models.codegen_run import load_c, verify_c
from dmeda_ctrl.models.discrete_control import discretise
from dmeda_ctrl.models.sampled import simulate_sampled

__all__ = ["main", "drive_loop"]

J, B, K = 0.01, 0.1, 0.5


def drive_loop() -> ADRCLoop:
    """The DC drive closed with continuous ADRC on the angle (b0 = K/J).

    Returns
    -------
    ADRCLoop
    """
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    rhs = ca.vertcat(x[1], (-B * x[1] + K * u) / J)
    f = ca.Function("drive", [x, u, p], [rhs], ["x", "u", "p"], ["xdot"])
    return adrc_controller(f, "theta", K / J, 20.0, 100.0, states=["theta", "omega"], inputs=["current"])


def _difference(loop: ADRCLoop, period: float) -> np.ndarray:
    """Largest |sampled − continuous| of (θ, ω) over a 0.5 s unit step."""
    sampled = simulate_sampled(loop, discretise(loop, period), 0.5, u=[1.0], substeps=1)
    continuous = loop.simulate(0.5, period, u=[1.0])
    return np.max(np.abs(sampled.plant_states - continuous.states[:, :2]), axis=0)


def main(out_dir: str | Path, show: bool = False) -> dict[str, Any]:
    """Run the three steps of the module text; write ``drive.json`` and the C in ``drive-c/``.

    Parameters
    ----------
    out_dir : path-like
        Output folder (``drive-c`` inside it must be new or earlier dmeda output).
    show : bool
        Print the results.

    Returns
    -------
    dict
        ``observer_25ms`` (euler/zoh spectral radius and stability), ``angle_difference_1ms_rad``
        and ``speed_difference_1ms_rad_s`` (sampled vs continuous, unit step), ``ratio_1ms_0_5ms``
        (of the angle differences), ``verification``, ``ns_per_call``, ``final_angle_rad``,
        ``max_current_a``.
    """
    out = Path(out_dir)
    loop = drive_loop()
    observers = {}
    for method in ("euler", "zoh"):
        obs = discretise(loop, 0.025, method).observer
        observers[method] = {"spectral_radius": obs.spectral_radius, "stable": obs.is_stable}
    d1, d2 = _difference(loop, 1e-3), _difference(loop, 5e-4)
    ctrl = discretise(loop, 1e-3, u_min=-2.0, u_max=2.0)
    run = simulate_sampled(loop, ctrl, 1.0, u=[1.0])
    code = generate_c(ctrl, "double", "drive")
    with tempfile.TemporaryDirectory(prefix="dmeda_example_") as tmp:
        compiled = load_c(code, tmp)
        verification = verify_c(ctrl, compiled).to_dict()
        ns = compiled.ns_per_call(200_000, repeats=1)
    write_c(code, out / "drive-c", force=True)
    result = {
        "observer_25ms": observers,
        "angle_difference_1ms_rad": float(d1[0]),
        "speed_difference_1ms_rad_s": float(d1[1]),
        "ratio_1ms_0_5ms": float(d1[0] / d2[0]),
        "verification": verification,
        "ns_per_call": ns,
        "final_angle_rad": float(run.plant_states[-1, 0]),
        "max_current_a": float(np.max(np.abs(run.u))),
    }
    atomic_write_text(out / "drive.json", dumps_json(result, indent=2))
    if show:  # pragma: no cover
        print(dumps_json(result, indent=2))
    return result


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1] if len(sys.argv) > 1 else "example-out", show=True)
