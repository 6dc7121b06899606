"""Export the plant as an FMI 3.0 FMU and drive it with the DME-DA controller in Python.

Run ``python examples/fmu_cosim.py OUT_DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.fmu import cosimulate, export_plant_fmu
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop

__all__ = ["main"]


def main(out_dir: str | Path, show: bool = False, duration: float = 5.0) -> dict[str, Any]:
    """Co-simulate the circle reference on the plant FMU and compare with native simulation.

    Parameters
    ----------
    out_dir : path-like
        Folder for ``robot.fmu`` (created).
    show : bool
        Print the numbers.
    duration : float
        Simulated time [s].

    Returns
    -------
    dict
        ``fmu`` (its path), ``max_position_difference_m`` (co-simulation vs native RK4)
        and the co-simulation's ``position_error_max``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmu = export_plant_fmu(out / "robot.fmu").path
    loop = closed_loop(reference="circle")
    cosim = cosimulate(fmu, loop=loop, duration=duration, step=1e-3, coupling="stage")
    native = simulate(loop, duration=duration, dt=1e-3)
    diff = max(float(np.max(np.abs(cosim.state(k) - native.state(k)))) for k in ("x", "y"))
    numbers = {
        "fmu": str(fmu),
        "max_position_difference_m": diff,
        "position_error_max": cosim.metrics.position_error_max,
    }
    if show:  # pragma: no cover
        print(numbers)
    return numbers


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1] if len(sys.argv) > 1 else "example-out", show=True)
