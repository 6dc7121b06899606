"""``dmeda bench model``: the targets of ``dmeda analyse loop --model`` (issue 24).

* the closed-loop poles and the margins equal python-control's on the same linearisation
  to 1e-9 relative (poles: ``control.poles`` of the linearised loop; margins:
  ``control.stability_margins`` of the full-order cut loop, without the minimal realisation
  the analysis uses);
* the linearisation equals a central finite difference of the loop Function to 1e-7
  (relative to the largest entry);
* the robot through ``--model robot`` (``robot_loop_analysis`` of ``resolve_model("robot")``,
  the common path with the robot's additions) gives the same JSON, byte for byte, as
  ``dmeda analyse loop`` (``loop_analysis`` on the default configuration).

Cases: the built-in cart-pole at the hanging equilibrium, the cart-pole with a heavier
pendulum at a trimmed cart position, and the robot (its velocity loops through the common
path, cut at the control accelerations: every channel against python-control, the closed
loop of that cut). The analysis time is a timing table.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .results import BenchContext, ExperimentResult, Table, targets_note
from .runner import call_task

__all__ = ["model_loop_targets", "model", "POLE_MARGIN_RTOL", "FD_RTOL"]

#: Poles and margins against python-control (relative).
POLE_MARGIN_RTOL = 1e-9

#: Exact linearisation against central differences (relative to the largest entry).
FD_RTOL = 1e-7

_CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "cartpole (hanging)": ("cartpole", {}),
    "cartpole (m = 0.5, trimmed at x = 0.5)": (
        "cartpole",
        {"parameters": {"m": 0.5}, "x0": {"x": 0.5}, "trim": True},
    ),
    "robot (v_r = 0.5 m/s, velocity loops, acceleration cut)": ("robot", {}),
}


def _rel(a: Any, b: Any) -> float:
    a, b = np.asarray(a, dtype=complex), np.asarray(b, dtype=complex)
    return float(np.abs(a - b).max(initial=0.0) / max(1.0, float(np.abs(b).max(initial=0.0))))


def _reference_cut(ml: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cut linearised independently of the analysis (``p`` symbolic, no binding), in
    the coordinates the analysis reads it (the robot: a = M τ)."""
    from dmeda_ctrl.analysis.linearisation import linearise_function

    cut = ml.loop.cut
    names = list(cut.name_in())
    u_c0 = np.asarray(cut(ml.x0, np.zeros(cut.numel_in(1)), ml.u0, ml.p0)[1], dtype=float).ravel()
    lin = linearise_function(
        cut,
        {names[0]: ml.x0, names[1]: u_c0, names[2]: ml.u0, names[3]: ml.p0},
        states=names[0],
        inputs=(names[1],),
        outputs=cut.name_out(1),
        derivative=cut.name_out(0),
    )
    A, B, C = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C))
    if ml.is_robot:
        M = ml.loop.input_matrix
        B, C = B @ np.linalg.inv(M), M @ C
    return A, B, C


def _margin_diff(channels: Any, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> float:
    """Largest relative difference of PM, crossover, delay and gain margin to python-control's
    on each channel's full-order loop L_i = −e_iᵀC(sI − A − B P_i C)⁻¹B e_i."""
    import control

    from dmeda_ctrl.analysis.stability_analysis_margins import MARGIN_EPSW

    worst = 0.0
    for i, c in enumerate(channels):
        e = np.zeros((B.shape[1], 1))
        e[i] = 1.0
        L = control.ss(A + B @ (np.eye(B.shape[1]) - e @ e.T) @ C, B @ e, -(e.T @ C), [[0.0]])
        gm, pm, _sm, _wpc, wgc, _ = control.stability_margins(L, epsw=MARGIN_EPSW)
        _, pms, _, _, wgcs, _ = control.stability_margins(L, epsw=MARGIN_EPSW, returnall=True)
        delay = min(math.radians(p % 360.0) / w for p, w in zip(pms, wgcs))  # every gain crossover
        pairs = [(c.phase_margin_deg, pm), (c.gain_crossover_rad_s, wgc), (c.delay_margin_s, delay)]
        if math.isfinite(c.gain_margin):
            pairs.append((c.gain_margin, gm))
        worst = max(worst, *(abs(a - b) / max(abs(b), 1e-300) for a, b in pairs))
    return float(worst)


def _analysis(ml: Any) -> Any:
    """What ``analyse loop --model`` runs (the robot: the common path with its additions)."""
    from dmeda_ctrl.analysis.loops import robot_loop_analysis
    from dmeda_ctrl.analysis.model_loop import analyse_model_loop
    from dmeda_ctrl.errors import AnalysisError

    if not ml.is_robot:
        return analyse_model_loop(ml)
    common = robot_loop_analysis(ml).common
    if common is None:
        raise AnalysisError("the robot's loop analysis kept no common analysis")
    return common


def _case(model: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    import control

    from dmeda_ctrl.analysis.linearisation import finite_difference_jacobians
    from dmeda_ctrl.models.entry import resolve_model

    ml = resolve_model(model, **kwargs)
    t0 = time.perf_counter()
    res = _analysis(ml)
    seconds = time.perf_counter() - t0
    lin = res.linear
    A_fd, B_fd = finite_difference_jacobians(ml.loop.f, ml.point())
    fd = max(
        float(np.abs(lin.A - A_fd).max() / max(1.0, np.abs(lin.A).max())),
        float(np.abs(lin.B - B_fd).max() / max(1.0, np.abs(lin.B).max())),
    )
    A, B, C = _reference_cut(ml)
    # the closed loop the analysis reports: of f (a model), of the cut read in its coordinates (the robot)
    closed = control.ss(A + B @ C, B, C, 0) if ml.is_robot else control.ss(lin.A, lin.B, lin.C, lin.D)
    poles = np.sort_complex(np.asarray(control.poles(closed)))
    return {
        "poles_rel_diff": _rel(np.sort_complex(res.closed_loop.eigenvalues), poles),
        "margins_rel_diff": _margin_diff(res.channels, A, B, C),
        "fd_rel_diff": fd,
        "verdict": res.closed_loop.verdict,
        "phase_margin_deg": res.channels[0].phase_margin_deg,
        "states": lin.n_states,
        "analyse_seconds": seconds,
    }


def model_loop_targets(quick: bool = False) -> dict[str, Any]:
    """Measure the targets on every case (the benchmark task).

    Parameters
    ----------
    quick : bool
        Unused (the cases are small); kept for the bench protocol.

    Returns
    -------
    dict
        ``cases`` (name -> numbers), ``robot_bitwise`` (bool), the tolerances.
    """
    del quick
    from dmeda_ctrl.analysis.loops import loop_analysis, robot_loop_analysis
    from dmeda_ctrl.config import default_config
    from dmeda_ctrl.io import dumps_json
    from dmeda_ctrl.models.entry import resolve_model

    cases = {name: _case(model, kwargs) for name, (model, kwargs) in _CASES.items()}
    through_model = robot_loop_analysis(resolve_model("robot")).to_dict()
    same = dumps_json(loop_analysis(default_config()).to_dict()) == dumps_json(through_model)
    return {
        "cases": cases,
        "robot_bitwise": bool(same),
        "pole_margin_rtol": POLE_MARGIN_RTOL,
        "fd_rtol": FD_RTOL,
    }


def model(ctx: BenchContext) -> ExperimentResult:
    """``dmeda bench model``: the accuracy targets of ``analyse loop --model``.

    Parameters
    ----------
    ctx : BenchContext
        Bench context.

    Returns
    -------
    ExperimentResult
        Its tables, raw rows and verdicts (``model``).
    """
    data = call_task(ctx.executor, "dmeda_ctrl.bench.model_loop:model_loop_targets", "model", quick=ctx.quick)
    rows, timing = [], []
    for name, case in data["cases"].items():
        ok = case["poles_rel_diff"] <= POLE_MARGIN_RTOL and case["margins_rel_diff"] <= POLE_MARGIN_RTOL
        ok = ok and case["fd_rel_diff"] <= FD_RTOL
        rows.append(
            {
                "case": name,
                "states": case["states"],
                "verdict": case["verdict"],
                "target: poles, margins vs python-control": f"<= {POLE_MARGIN_RTOL:g}",
                "target: A, B vs central differences": f"<= {FD_RTOL:g}",
                "targets": "met" if ok else "NOT met",
            }
        )
        # rounding-level differences may change in the last digits between runs: a *_timing table
        timing.append(
            {
                "case": name,
                "poles_rel_diff": case["poles_rel_diff"],
                "margins_rel_diff": case["margins_rel_diff"],
                "fd_rel_diff": case["fd_rel_diff"],
                "analyse_seconds": case["analyse_seconds"],
            }
        )
    rows.append(
        {
            "case": "robot: --model robot JSON == analyse loop",
            "targets": "met" if data["robot_bitwise"] else "NOT met",
        }
    )
    res = ExperimentResult(
        "model",
        "analyse loop --model: accuracy targets",
        [
            Table(
                "model",
                "Poles, margins and linearisation against independent paths",
                rows,
                note=f"targets: poles and margins <= {POLE_MARGIN_RTOL:g} relative to python-control on the "
                f"same linearisation; A, B <= {FD_RTOL:g} relative to central differences; the robot's "
                "JSON identical through --model robot.",
            ),
            Table(
                "model_timing",
                "Measured differences (rounding level) and analyse_model_loop wall time",
                timing,
                timing=True,
            ),
        ],
        data=data,
    )
    missed = [r["case"] for r in rows if r["targets"] != "met"]
    res.notes.append(targets_note("analyse loop --model targets", missed))
    return res
