"""A DC motor as a user model for ``dmeda ... --model examples/dc_motor.py:motor``.

States: shaft angle ``theta`` [rad], speed ``omega`` [rad/s], armature current ``current``
[A]; input: the armature voltage ``V``; parameters with units, defaults and bounds::

    J θ̈ = K i − b ω,     L di/dt = V − R i − K ω

Nothing in the motor depends on ``theta``: closed on ``omega`` the angle is an uncontrolled
integrator (a pole at 0); closed on ``theta`` (relative degree 3 through V) it is held.
The input gain of ``omega`` (and ``theta``) through V is ``b0 = K/(J L)`` = 2 with the
defaults. See ``docs/your_system.rst``; ``python examples/dc_motor.py OUT_DIR`` runs both
loops through :func:`dmeda_ctrl.models.entry.resolve_model` and
:func:`dmeda_ctrl.analysis.model_loop.analyse_model_loop` and writes ``summary.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

__all__ = ["motor", "main"]


def motor() -> dict[str, Any]:
    """The DC motor as ``export_model`` arguments (ode Function + named signals).

    The same model is the built-in ``--model dcmotor``
    (:func:`dmeda_ctrl.models.builtin.dc_motor_model`); this file shows the form a model file
    of your own takes.

    Returns
    -------
    dict
        ``ode``, ``states``, ``inputs``, ``parameters`` (``(name, unit, description,
        default, minimum)`` tuples).
    """
    from dmeda_ctrl.models.builtin import dc_motor_model

    return dc_motor_model()


def main(out_dir: str | Path) -> dict[str, Any]:
    """Speed and angle loops of the motor: verdicts, reasons, margins; ``summary.json``.

    Parameters
    ----------
    out_dir : path
        Folder of ``summary.json`` (created).

    Returns
    -------
    dict
        ``{"speed": ..., "angle": ...}``: the :meth:`to_dict` of both analyses.
    """
    from dmeda_ctrl.analysis.model_loop import analyse_model_loop
    from dmeda_ctrl.io import atomic_write_text, dumps_json
    from dmeda_ctrl.models.entry import resolve_model
    from dmeda_ctrl.models.user_model import ControllerSpec

    ref = f"{Path(__file__).resolve()}:motor"
    out: dict[str, Any] = {}
    for name, output in (("speed", "omega"), ("angle", "theta")):
        spec = ControllerSpec(output=output, b0=2.0, controller_bandwidth=5.0)
        res = analyse_model_loop(resolve_model(ref, controller=spec))
        out[name] = res.to_dict()
        print(f"{name}: {res.reason}")
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "summary.json", dumps_json(out, indent=2) + "\n")
    return out


if __name__ == "__main__":  # pragma: no cover - command-line entry
    main(sys.argv[1] if len(sys.argv) > 1 else "dc_motor_out")
