"""``dmeda analyse loop --period T`` of the robot: its sampled DME-DA loops, the continuous beside.

Thin: :func:`dmeda_ctrl.analysis.sampled_robot.analyse_sampled_robot_loop` with the robot's
``analyse loop`` options, each channel's continuous phase margin
(:func:`dmeda_ctrl.analysis.loops.loop_analysis`) and the loss beside it, and the text form.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..cli import emit
from .analyse_sampled import channel_rows
from .model_options import period_settings

__all__ = ["sampled_robot_loop"]


def sampled_robot_loop(args: argparse.Namespace, config: Any, gains: Any) -> None:
    """Analyse and report the robot's sampled loop (``analyse loop --period``, the robot).

    Parameters
    ----------
    args : argparse.Namespace
    config : Config
        The robot's configuration.
    gains : ESOGains
        The observer gains chosen by ``--eso`` / ``--eso-beta1`` …
    """
    from ..analysis.loops import loop_analysis
    from ..analysis.sampled_robot import analyse_sampled_robot_loop

    common = dict(
        config=config,
        v_ref=args.v_ref,
        omega_ref=args.omega_ref,
        eso=gains,
        outer_loop=args.outer_loop,
        coordinates=args.coordinates,
    )
    opts = period_settings(args)
    res = analyse_sampled_robot_loop(
        args.period, opts["discretisation"], opts["form"], opts["delay_samples"], **common
    )
    cont = loop_analysis(**common)
    payload = res.to_dict()
    payload["notes"].extend(n for n in cont.notes if n not in payload["notes"])
    for c in cont.channels:
        d = payload["channels"][c.channel]
        d["continuous_phase_margin_deg"] = c.phase_margin_deg
        d["phase_margin_loss_deg"] = c.phase_margin_deg - d["phase_margin_deg"]

    def text() -> str:
        smp = payload["sampling"]
        rows = [
            f"robot: sampled at T = {res.period:g} s ({smp['method']} {smp['form']} ESO, delay "
            f"{smp['delay_samples']} samples; Nyquist {smp['nyquist_rad_s']:.4g} rad/s); ESO beta1="
            f"{gains.beta1:g} beta2={gains.beta2:g}; cut at {res.coordinates}"
            f"{' (kinematic loop closed)' if res.outer_loop else ''}",
            res.reason,
            f"ESO {'stable' if res.observer_stable else 'UNSTABLE'}",
            "channel   GM        PM [deg]  (cont.)   w_gc [rad/s]  delay margin [ms]  Ms      Mt",
        ]
        rows.extend(channel_rows(res.channels, payload))
        rows.extend(f"note: {n}" for n in payload["notes"])
        return "\n".join(rows)

    emit(args, payload, text)
