"""``dmeda demo`` stage: export FMUs, validate them, simulate with FMPy, compare with native."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.fmu.compare import plant_solution, relative_difference
from dmeda_ctrl.fmu.export import build_closed_loop, export_closed_loop_fmu, export_plant_fmu
from dmeda_ctrl.fmu.master import cosimulate
from dmeda_ctrl.fmu.reader import inspect_fmu
from dmeda_ctrl.fmu.simulate import input_table, simulate_with_fmpy
from dmeda_ctrl.io import atomic_write_text, dumps_json
from dmeda_ctrl.models.simulation import simulate

from .context import DemoContext

__all__ = ["fmu_stage", "planned_reference"]


def planned_reference(ctx: DemoContext) -> str:
    """A reference JSON file written by an earlier stage, else ``"circle"``.

    Parameters
    ----------
    ctx : DemoContext
        The demo's context (the earlier stages' results and the output folder).

    Returns
    -------
    str
        The reference file's path, or ``"circle"``.
    """
    for summary in (ctx.results or {}).values():
        if not isinstance(summary, dict):
            continue
        for key in ("reference", "reference_file", "trajectory", "trajectory_file"):
            value = summary.get(key)
            if isinstance(value, str) and value.endswith(".json"):
                path = Path(value)
                path = path if path.is_absolute() else Path(ctx.out) / path
                if path.is_file():
                    return str(path)
    return "circle"


def fmu_stage(ctx: DemoContext) -> dict[str, Any]:
    """Export the plant (FMI 3.0 ME) and the closed loop (FMI 2.0 CS) into ``fmu/``.

    Both FMUs are validated (``fmpy.validation.validate_fmu``), simulated with FMPy and
    compared with the native CasADi simulation; the co-simulation master also drives the
    plant FMU.

    Parameters
    ----------
    ctx : DemoContext
        The demo's context (configuration, output folder, ``quick``, earlier results).

    Returns
    -------
    dict
        The files written and the maximum differences.
    """
    out = Path(ctx.out) / "fmu"
    out.mkdir(parents=True, exist_ok=True)
    reference = planned_reference(ctx)
    loop = build_closed_loop(reference, ctx.config)
    step = 1e-3
    t_plant = 2.0 if ctx.quick else 10.0
    t_end = loop.reference.t_end
    t_loop = 3.0 if ctx.quick else (float(t_end - loop.t0) if t_end is not None else 20.0)
    # whole communication steps: FMPy and the native simulator then share one time grid
    t_loop = step * np.floor(t_loop / step + 1e-9)

    plant = export_plant_fmu(out / "robot_plant_me.fmu", ctx.config.robot, fmi=3)
    closed = export_closed_loop_fmu(out / "closed_loop_cs.fmu", loop=loop, fmi=2, fixed_step=step)
    problems = {p.path.name: inspect_fmu(p.path)["problems"] for p in (plant, closed)}

    # plant FMU (CVode in FMPy) vs CasADi cvodes, piecewise-constant torques with jumps
    edges = np.arange(0.0, t_plant + 1e-9, 0.5)
    vals = np.column_stack([1.2 * np.sin(edges[:-1]), 0.8 * np.cos(0.7 * edges[:-1])])
    tab_t, tab_u = np.repeat(edges, 2)[1:-1], np.repeat(vals, 2, axis=0)
    res = simulate_with_fmpy(
        plant.path,
        duration=t_plant,
        step=0.01,
        tolerance=1e-10,
        start_values={"v": 0.1},
        input=input_table(tab_t, tau_r=tab_u[:, 0], tau_l=tab_u[:, 1]),
    )
    keep = np.r_[0, np.flatnonzero(np.diff(res["time"]) > 0) + 1]
    fmu_states = np.column_stack([res[n][keep] for n in ("x", "y", "theta", "v", "omega")])
    native_plant = plant_solution(res["time"][keep], tab_t, tab_u, ctx.config.robot, x0=[0, 0, 0, 0.1, 0])
    plant_diff = relative_difference(fmu_states, native_plant)

    # closed-loop CS FMU (RK4 inside, h = step) vs native RK4 at the same step
    cl = simulate_with_fmpy(closed.path, duration=t_loop, step=step)
    native = simulate(loop, t_loop, step, method="rk4")
    names = loop.state_names
    cl_states = np.column_stack([cl[n] for n in names])
    n = min(cl_states.shape[0], native.states.shape[0])
    cl_diff = float(np.max(np.abs(cl_states[:n] - native.states[:n])))

    # master with the plant FMU (ME, zero-order hold at h = step) vs native closed loop
    cos = cosimulate(plant.path, loop, duration=t_loop, step=step)
    cos_diff = float(
        np.max(np.hypot(cos.states[:n, 0] - native.states[:n, 0], cos.states[:n, 1] - native.states[:n, 1]))
    )
    summary = {
        "reference": reference if reference in ("line", "circle") else Path(reference).name,
        "plant_fmu": plant.path.name,
        "closed_loop_fmu": closed.path.name,
        "validation_problems": problems,
        "plant_fmpy_cvode_vs_casadi_cvodes_max_relative_difference": plant_diff,
        "closed_loop_cs_vs_native_rk4_max_state_difference": cl_diff,
        "cosim_master_vs_native_max_position_difference_m": cos_diff,
        "cosim_steps_per_second": cos.meta["steps_per_second"],
        "native_position_error_max_m": native.metrics.position_error_max,
        "fmu_position_error_max_m": float(np.max(cl["position_error"])),
        "durations_s": {"plant": t_plant, "closed_loop": t_loop},
        "step_s": step,
    }
    atomic_write_text(out / "fmu_summary.json", dumps_json(summary, indent=2) + "\n")
    files = [f"fmu/{plant.path.name}", f"fmu/{closed.path.name}", "fmu/fmu_summary.json"]
    return {"files": files, **summary}
