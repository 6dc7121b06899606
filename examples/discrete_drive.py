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

:func:`deploy` is the deployment itself: the sample rate chosen by ``dmeda analyse sampling``
(:func:`~dmeda_ctrl.analysis.sampling.sampling_sweep`, zoh observer), the plant exported as a
Co-Simulation FMU (``dmeda fmu export --kind plant``, RK4 at T/4 inside), the controller as C99
compiled and called through ctypes, and the loop closed sample by sample: FMPy steps the plant
FMU over T with the command held (zero-order hold), ``drive_step`` computes the next command
from the FMU's angle.  That run is compared with ``dmeda track --model … --period T --dt T/4``
(:func:`~dmeda_ctrl.models.sampled_loop.simulate_sampled_loop`): the same RK4 at the same
step on both sides, so they agree to rounding (angle, speed and current ≤ 1e-12 asserted by
``tests/test_examples.py``).

Run ``python examples/discrete_drive.py OUT_DIR``.
"""

from __future__ import annotations

import shutil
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

#: ``--model`` name of this file's loop (the toolbox resolves FILE.py:FUNC).
MODEL = f"{Path(__file__).resolve()}:drive_loop"

#: RK4 steps per sample inside the plant FMU and in the toolbox's run (--dt = T / SUBSTEPS).
SUBSTEPS = 4

__all__ = ["main", "drive_loop", "deploy", "run_on_fmu"]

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


def run_on_fmu(
    fmu: str | Path, compiled: Any, period: float, samples: int, setpoint: float
) -> dict[str, Any]:
    """Close the loop of the compiled controller around the plant FMU (FMI 2 CS, FMPy).

    Per sample: read θ from the FMU, call ``<prefix>_step`` (ctypes) with (θ, set-point), set
    the current, ``doStep(T)`` with it held.

    Parameters
    ----------
    fmu : path-like
        The drive's plant FMU (inputs ``current``; states ``theta``, ``omega``).
    compiled : CompiledController
        :func:`~dmeda_ctrl.models.codegen_run.load_c` of the generated controller.
    period : float
        Sample period T [s] (the FMU's communication step).
    samples : int
        Number of samples K.
    setpoint : float
        The angle set-point [rad].

    Returns
    -------
    dict
        ``states`` (K + 1, 2) of (θ, ω) at the samples and ``current`` (K,) the held commands.
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="drive",
    )
    read = [vr["theta"], vr["omega"]]
    states, current = [], []
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        state = compiled.init()
        for k in range(samples):
            x = slave.getReal(read)
            states.append(x)
            u, state = compiled.run([x[0]], [setpoint], state)
            slave.setReal([vr["current"]], [float(u[0])])
            current.append(float(u[0]))
            slave.doStep(currentCommunicationPoint=k * period, communicationStepSize=period)
        states.append(slave.getReal(read))
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return {"states": np.asarray(states, dtype=float), "current": np.asarray(current, dtype=float)}


def deploy(out_dir: str | Path, show: bool = False, duration: float = 0.5) -> dict[str, Any]:
    """Sample rate from the sweep, plant FMU, C controller, the closed loop (module text).

    Writes ``drive_plant.fmu``, ``drive-deploy-c/`` (the C at the chosen period) and
    ``deploy.json`` in *out_dir*.

    Parameters
    ----------
    out_dir : path-like
        Output folder (``drive-deploy-c`` inside it must be new or earlier dmeda output).
    show : bool
        Print the results.
    duration : float
        Length of the closed-loop run [s] (a 1 rad set-point step).

    Returns
    -------
    dict
        ``period_s`` and ``rule`` (the recommendation of the sweep), ``phase_margin_deg`` and
        ``continuous_phase_margin_deg`` at that period, ``samples``, ``max_angle_difference_rad``
        / ``max_speed_difference_rad_s`` / ``max_current_difference_a`` (FMU + C against the
        toolbox's sampled run), ``final_angle_rad``.
    """
    from dmeda_ctrl.analysis.sampling import sampling_sweep
    from dmeda_ctrl.fmu.export import export_model_loop
    from dmeda_ctrl.models.entry import resolve_model
    from dmeda_ctrl.models.sampled_loop import simulate_sampled_loop

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ml = resolve_model(MODEL)
    sweep = sampling_sweep(ml, methods=("zoh",))
    if sweep.recommendation is None:  # pragma: no cover - the drive's sweep has one
        raise RuntimeError("no swept period meets the rule")
    _, T = sweep.recommendation
    row = next(r for r in sweep.method_rows("zoh") if r.period == T)
    dt = T / SUBSTEPS
    fmu = export_model_loop(MODEL, "plant", out / "drive_plant.fmu", fmi="2.0", interface="cs", step=dt)
    ctrl = discretise(ml.loop, T)
    code = generate_c(ctrl, "double", "drive")
    K = int(round(duration / T))
    with tempfile.TemporaryDirectory(prefix="dmeda_example_") as tmp:
        closed = run_on_fmu(fmu.path, load_c(code, tmp), T, K, 1.0)
    write_c(code, out / "drive-deploy-c", force=True)
    track = simulate_sampled_loop(ml, K * T, dt, T, setpoint=1.0)
    at_samples = track.states[::SUBSTEPS, :2]
    diff = np.max(np.abs(closed["states"] - at_samples), axis=0)
    result = {
        "period_s": T,
        "rule": sweep.rule,
        "phase_margin_deg": row.phase_margin_deg,
        "continuous_phase_margin_deg": sweep.continuous_phase_margin_deg,
        "samples": K,
        "max_angle_difference_rad": float(diff[0]),
        "max_speed_difference_rad_s": float(diff[1]),
        "max_current_difference_a": float(
            np.max(np.abs(closed["current"] - track.command[: K * SUBSTEPS : SUBSTEPS]))
        ),
        "final_angle_rad": float(closed["states"][-1, 0]),
        "fmu": str(fmu.path),
    }
    atomic_write_text(out / "deploy.json", dumps_json(result, indent=2))
    if show:  # pragma: no cover
        print(dumps_json(result, indent=2))
    return result


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1] if len(sys.argv) > 1 else "example-out", show=True)
    deploy(sys.argv[1] if len(sys.argv) > 1 else "example-out", show=True)
