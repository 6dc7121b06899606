"""``dmeda analyse loop|observer --model ...`` for a loop that is not the robot.

Thin: maps the resolved :class:`~dmeda_ctrl.models.entry.ModelLoop` onto
:func:`dmeda_ctrl.analysis.model_loop.analyse_model_loop` and the observer study
(:func:`dmeda_ctrl.analysis.observer.analyse_observer` / ``observer_sweep`` of the loop's ESO),
and formats the text form.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..cli import emit
from ..errors import AnalysisError
from ..models.entry import ModelLoop, with_observer_bandwidth

__all__ = ["model_loop", "model_observer"]


def _num(v: Any, digits: int = 4) -> str:
    if v is None:
        return "inf"
    v = float(v)
    return "-" if math.isnan(v) else f"{v:.{digits}g}"


def model_loop(args: argparse.Namespace, ml: ModelLoop) -> None:
    """Analyse and report the closed loop of *ml*.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (``--json``).
    ml : ModelLoop
        The resolved model.
    """
    from ..analysis.model_loop import analyse_model_loop

    res = analyse_model_loop(ml)
    payload = res.to_dict()

    def text() -> str:
        poles = ", ".join(
            f"{p.real:.6g}{p.imag:+.6g}j" if p.imag else f"{p.real:.6g}" for p in res.closed_loop.eigenvalues
        )
        rows = [
            f"{ml.name}: {res.reason}",
            f"operating point{' (trimmed)' if res.trimmed else ''}: "
            + ", ".join(f"{k}={v:.6g}" for k, v in res.point["x"].items()),
            f"closed-loop poles: {poles}",
            f"min damping {res.closed_loop.min_damping:.4g}",
            "input     GM        PM [deg]  w_gc [rad/s]  delay margin [ms]  Ms      Mt      BW(T) [rad/s]",
        ]
        for c in res.channels:
            d = c.to_dict()
            rows.append(
                f"{c.channel:8s}  {_num(d['gain_margin']):<8s}  {_num(d['phase_margin_deg']):<8s}  "
                f"{_num(d['gain_crossover_rad_s']):<12s}  {_num(d['delay_margin_s'] * 1e3):<17s}  "
                f"{_num(d['Ms']):<6s}  {_num(d['Mt']):<6s}  {_num(d['bandwidth_rad_s'])}"
            )
        rows.extend(f"note: {n}" for n in res.notes)
        return "\n".join(rows)

    emit(args, payload, text)


def _eso(ml: ModelLoop) -> Any:
    from ..models.eso import ESODesign

    eso = getattr(ml.loop, "eso", None)
    if not isinstance(eso, ESODesign):
        raise AnalysisError(f"{ml.name}: the loop has no ESO (an 'eso' ESODesign attribute) to analyse")
    return eso


def model_observer(args: argparse.Namespace, ml: ModelLoop) -> None:
    """The ESO of *ml*'s loop: one design (``--bandwidth`` re-closes it) or a bandwidth sweep.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (``--bandwidth``, ``--sweep-bandwidth``, ``--sample-time``, ``--json``).
    ml : ModelLoop
        The resolved model.
    """
    from ..analysis.model_loop import analyse_model_loop
    from ..analysis.observer import analyse_observer, parse_sweep_range

    if args.sweep_bandwidth is not None:
        if args.bandwidth is not None:
            raise AnalysisError("--sweep-bandwidth cannot be combined with --bandwidth")
        _eso(ml)
        if ml.model is None:
            raise AnalysisError(f"{ml.name}: a loop returned by the model file cannot change its observer")
        rows = []
        for w in (float(v) for v in parse_sweep_range(args.sweep_bandwidth)):
            sub = with_observer_bandwidth(ml, w)
            a = analyse_observer(_eso(sub), sample_time=args.sample_time).to_dict()
            loop = analyse_model_loop(sub)
            rows.append(
                {
                    "bandwidth_rad_s": w,
                    **a,
                    "loop_stable": loop.stable,
                    "loop_min_damping": loop.closed_loop.min_damping,
                }
            )
        payload = {"model": ml.name, "sweep": rows, "bandwidths_rad_s": [r["bandwidth_rad_s"] for r in rows]}

        def table() -> str:
            out = [
                f"{ml.name}: ESO of order {rows[0]['order']} on {ml.loop.output}",
                "w_o [rad/s]  w_b [rad/s]  noise peak  noise H2  loop stable  loop min damping",
            ]
            out.extend(
                f"{r['bandwidth_rad_s']:11.4g}  {r['disturbance_bandwidth_rad_s']:11.4g}  {r['noise_gain_peak']:10.4g}  "
                f"{r['noise_gain_h2']:8.4g}  {str(r['loop_stable']):11s}  {r['loop_min_damping']:.4g}"
                for r in rows
            )
            return "\n".join(out)

        emit(args, payload, table)
        return
    sub = ml if args.bandwidth is None else with_observer_bandwidth(ml, args.bandwidth)
    analysis = analyse_observer(_eso(sub), sample_time=args.sample_time)
    payload = {"model": ml.name, **analysis.to_dict()}

    def text() -> str:
        d = payload
        poles = ", ".join(f"{re:.6g}{im:+.6g}j" if im else f"{re:.6g}" for re, im in d["poles"])
        lines = [
            f"{ml.name}: ESO of order {d['order']} on {sub.loop.output}, beta = "
            + ", ".join(f"{b:.6g}" for b in d["beta"]),
            f"poles: {poles}  ->  {'stable' if d['stable'] else 'UNSTABLE'}",
            f"disturbance bandwidth {d['disturbance_bandwidth_rad_s']:.6g} rad/s, slowest time constant "
            f"{d['slowest_time_constant_s']:.4g} s",
            f"noise gain y -> disturbance estimate: peak {d['noise_gain_peak']:.4g} at "
            f"{d['noise_gain_peak_frequency_rad_s']:.4g} rad/s, H2 {d['noise_gain_h2']:.4g}",
        ]
        lines.extend(f"note: {n}" for n in d.get("notes", []))
        return "\n".join(lines)

    emit(args, payload, text)
