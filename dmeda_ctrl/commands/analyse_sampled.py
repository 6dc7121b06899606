"""``dmeda analyse loop --model … --period T`` and ``dmeda analyse sampling --model …``.

Thin: the sampled-data options, their checks (one line, exit 2) and the text forms of
:func:`dmeda_ctrl.analysis.sampled_loop.analyse_sampled_loop` and
:func:`dmeda_ctrl.analysis.sampling.sampling_sweep`.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

from ..cli import add_output_file, emit
from ..errors import AnalysisError
from .argtypes import positive_float
from .model_options import DISCRETISATIONS, add_period_arguments, period_settings

if TYPE_CHECKING:  # models.entry loads CasADi: not for the parser
    from ..models.entry import ModelLoop

__all__ = [
    "add_sampled_arguments",
    "channel_rows",
    "check_sampled_arguments",
    "sampled_loop",
    "add_sampling_parser",
]


def _num(v: Any, digits: int = 4) -> str:
    if v is None:
        return "inf"
    v = float(v)
    return "-" if math.isnan(v) else f"{v:.{digits}g}"


def channel_rows(channels: Any, payload: dict[str, Any]) -> list[str]:
    """The text table's rows of a sampled loop's channels (``analyse loop --period``).

    Parameters
    ----------
    channels : sequence
        The result's channels (their ``channel`` names, in order).
    payload : dict
        The report: ``payload["channels"][name]`` with the margins and
        ``continuous_phase_margin_deg``.

    Returns
    -------
    list of str
        One row per channel: GM, PM, continuous PM, crossover, delay margin [ms], Ms, Mt.
    """
    rows = []
    for c in channels:
        d = payload["channels"][c.channel]
        rows.append(
            f"{c.channel:8s}  {_num(d['gain_margin']):<8s}  {_num(d['phase_margin_deg']):<8s}  "
            f"{_num(d['continuous_phase_margin_deg']):<8s}  {_num(d['gain_crossover_rad_s']):<12s}  "
            f"{_num(d['delay_margin_s'] * 1e3):<17s}  {_num(d['Ms']):<6s}  {_num(d['Mt'])}"
        )
    return rows


def add_sampled_arguments(parser: argparse.ArgumentParser) -> None:
    """``--period``, ``--method``, ``--form``, ``--delay-samples`` of ``analyse loop``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    """
    g = parser.add_argument_group("sampled-data analysis (a model closed with ADRC, or the robot's DME-DA)")
    add_period_arguments(g, "analyse the sampled loop: discrete controller, ZOH plant, period T [s]", True)


def check_sampled_arguments(args: argparse.Namespace) -> bool:
    """Whether the sampled loop is asked for; refuse the options without ``--period``.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    bool
        True with ``--period`` (on a model closed by ADRC), False without it.

    Raises
    ------
    AnalysisError
        ``--method``/``--form``/``--delay-samples`` without ``--period``.
    """
    given = [
        f"--{n.replace('_', '-')}"
        for n in ("method", "form", "delay_samples")
        if getattr(args, n) is not None
    ]
    if args.period is None:
        if given:
            raise AnalysisError(f"{given[0]} needs --period (the sampled-data analysis)")
        return False
    return True


def sampled_loop(args: argparse.Namespace, ml: ModelLoop) -> None:
    """Analyse and report the sampled loop of *ml* (``analyse loop --period``).

    Parameters
    ----------
    args : argparse.Namespace
    ml : ModelLoop
    """
    from ..analysis.model_loop import analyse_model_loop
    from ..analysis.sampled_loop import analyse_sampled_loop

    opts = period_settings(args)
    res = analyse_sampled_loop(ml, args.period, opts["discretisation"], opts["form"], opts["delay_samples"])
    cont = {c.channel: c for c in analyse_model_loop(ml).channels}
    payload = res.to_dict()
    for name, d in payload["channels"].items():
        d["continuous_phase_margin_deg"] = cont[name].phase_margin_deg
        d["phase_margin_loss_deg"] = cont[name].phase_margin_deg - d["phase_margin_deg"]

    def text() -> str:
        smp = payload["sampling"]
        rows = [
            f"{ml.name}: sampled at T = {res.period:g} s ({smp['method']} {smp['form']} observer, "
            f"delay {smp['delay_samples']} samples; Nyquist {smp['nyquist_rad_s']:.4g} rad/s)",
            f"{res.reason}",
            f"observer {'stable' if res.observer_stable else 'UNSTABLE'}; min damping {res.min_damping:.4g}",
            "input     GM        PM [deg]  (cont.)   w_gc [rad/s]  delay margin [ms]  Ms      Mt",
        ]
        rows.extend(channel_rows(res.channels, payload))
        rows.extend(f"note: {n}" for n in res.notes)
        return "\n".join(rows)

    emit(args, payload, text)


def add_sampling_parser(sub: Any, common: Any, add_model_arguments: Any) -> None:
    """``dmeda analyse sampling``: the sample-period sweep.

    Parameters
    ----------
    sub : argparse subparsers
    common : callable
        Adds ``--json``, ``-v``, ``-q``, ``--config``.
    add_model_arguments : callable
        Adds the shared model options.
    """
    p = sub.add_parser(
        "sampling",
        help="sweep the sample period of a model's ADRC (or the robot's DME-DA): margins, damping, a recommended rate",
        description="Analyse the sampled loop (discrete controller, ZOH plant) of --model (default: the robot) at a range of "
        "periods per observer discretisation; report phase margin, damping, the largest stable w_o T and "
        "a recommended period by a stated rule.",
    )
    p.add_argument(
        "--periods",
        metavar="LO:HI:N",
        help="N log-spaced periods [s] (default: w_o T from 0.01 to 3, 13 points)",
    )
    add_period_arguments(p, None, True, repeat_method=True)
    p.add_argument(
        "--max-phase-loss",
        type=positive_float,
        default=None,
        metavar="DEG",
        help="the rule's allowed phase-margin loss [deg] (default 5)",
    )
    add_output_file(p, "--figure", metavar="FILE", default=None, help="write the phase margin vs T figure")
    common(p)
    add_model_arguments(p)
    p.set_defaults(_analysis=_sampling)


def _sampling(args: argparse.Namespace, config: Any) -> None:
    from ..analysis.observer import parse_sweep_range
    from ..analysis.sampling import DEFAULT_MAX_PHASE_LOSS_DEG, sampling_figure, sampling_sweep
    from .model_options import is_robot_args, model_from_args

    del config
    if args.figure:
        _check_figure_format(args.figure)
    periods = None if args.periods is None else [float(t) for t in parse_sweep_range(args.periods)]
    opts = period_settings(args)
    ml = model_from_args(args)
    options = (
        periods,
        tuple(dict.fromkeys(args.method or DISCRETISATIONS)),
        opts["form"],
        opts["delay_samples"],
        DEFAULT_MAX_PHASE_LOSS_DEG if args.max_phase_loss is None else args.max_phase_loss,
    )
    if is_robot_args(args):
        from ..analysis.sampling_robot import robot_sampling_sweep

        sweep = robot_sampling_sweep(*options, config=ml.config)
    else:
        sweep = sampling_sweep(ml, *options)
    payload = sweep.to_dict()
    if args.figure:
        from ..models.plots import save_figure

        save_figure(sampling_figure(sweep), args.figure)
        payload["figure"] = str(args.figure)
    emit(args, payload, lambda: _sampling_text(sweep, payload))


def _check_figure_format(path: str) -> None:
    """Refuse an unsupported figure format before the sweep runs."""
    from pathlib import Path

    from matplotlib.figure import Figure

    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    supported = Figure().canvas.get_supported_filetypes()
    if fmt not in supported:
        raise AnalysisError(
            f"--figure: unsupported format {fmt!r}; use one of {', '.join(sorted(supported))}"
        )


def _sampling_text(sweep: Any, payload: dict[str, Any]) -> str:
    c = payload["continuous"]
    lines = [
        f"{sweep.name}{'' if sweep.channel is None else f' (channel {sweep.channel})'}: continuous PM "
        f"{c['phase_margin_deg']:.4g} deg at w_gc {c['gain_crossover_rad_s']:.4g} "
        f"rad/s, w_o {c['observer_bandwidth_rad_s']:.4g} rad/s; {sweep.form} observer, delay "
        f"{sweep.delay_samples} samples",
    ]
    for m, d in payload["methods"].items():
        lines.append(f"{m}:")
        lines.append("  T [s]       w_o T    stable  PM [deg]  loss [deg]  min damping  observer")
        for r in d["rows"]:
            obs = "ok" if r["observer_margin"] else ("slow" if r["observer_stable"] else "UNSTABLE")
            lines.append(
                f"  {r['period_s']:<10.4g}  {_num(r['omega_o_T']):<7s}  {str(r['stable']):<6s}  "
                f"{_num(r['phase_margin_deg']):<8s}  {_num(r['phase_loss_deg']):<10s}  {_num(r['min_damping']):<11s}  {obs}"
            )
        T = d["recommended_period_s"]
        lines.append(
            f"  largest stable w_o T: {_num(d['largest_stable_omega_o_T'])}; recommended T: "
            + ("none of the swept periods" if T is None else f"{T:.4g} s ({1.0 / T:.4g} Hz)")
        )
    rec = payload["recommended"]
    lines.append(
        "recommended: "
        + (
            "no swept period meets the rule"
            if rec is None
            else f"{rec['method']} at T = {rec['period_s']:.4g} s ({rec['rate_hz']:.4g} Hz, w_o T = {rec['omega_o_T']:.3g})"
        )
    )
    lines.append(f"rule: {payload['rule']}")
    if payload.get("figure"):
        lines.append(f"figure: {payload['figure']}")
    return "\n".join(lines)
