"""The sample period of the robot's DME-DA: :func:`robot_sampling_sweep` (``dmeda analyse sampling``).

The sweep of :func:`~.sampling.sampling_sweep` for the robot: at each period and ESO
discretisation the sampled loop of :func:`~.sampled_robot.analyse_sampled_robot_loop`, the
same rows, rule and recommendation (:class:`~.sampling.SamplingSweep`).  The robot has two
channels; the rows report the one with the fastest continuous gain crossover (named in the
sweep's ``channel``): the hold's loss is about ``ω_gc T/2``, so that channel binds the rule —
the v channel in acceleration coordinates (≈ 100 rad/s against ≈ 9 rad/s for ω).  ω_o is
β1/2 when the gains are the bandwidth parameterisation (β2 = β1²/4), else NaN (the default
periods then use the ESO's fastest pole).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dmeda_ctrl.config import Config, ESOGains, default_config

from .loops import loop_analysis
from .sampled_robot import analyse_sampled_robot_loop
from .sampling import DEFAULT_MAX_PHASE_LOSS_DEG, SamplingSweep, _checked_periods, _sweep_row

__all__ = ["robot_sampling_sweep", "robot_observer_bandwidth"]


def robot_observer_bandwidth(eso: ESOGains) -> float:
    """ω_o = β1/2 of bandwidth gains (β2 = β1²/4 to 1e-12), else NaN.

    Parameters
    ----------
    eso : ESOGains
        The observer gains.

    Returns
    -------
    float
        The observer bandwidth ω_o [rad/s]; NaN when β2 ≠ β1²/4 (not the bandwidth
        parameterisation).
    """
    w = eso.beta1 / 2.0
    return float(w) if abs(eso.beta2 - w * w) <= 1e-12 * w * w else math.nan


def robot_sampling_sweep(
    periods: Sequence[float] | None = None,
    methods: Sequence[str] = ("zoh", "tustin", "euler"),
    form: str = "predictive",
    delay_samples: int = 0,
    max_phase_loss_deg: float = DEFAULT_MAX_PHASE_LOSS_DEG,
    *,
    config: Config | None = None,
    v_ref: float = 0.5,
    omega_ref: float = 0.0,
    eso: ESOGains | None = None,
    outer_loop: bool = False,
    coordinates: str = "acceleration",
) -> SamplingSweep:
    """Analyse the robot's sampled loop at every period and method; recommend a period.

    Parameters
    ----------
    periods : sequence of float, optional
        Periods [s] (default: 13 log-spaced from ω_o T = 0.01 to 3); sorted increasing.
    methods : sequence of str
        ESO discretisations.
    form : str
        ESO form.
    delay_samples : int
        Computation delay N.
    max_phase_loss_deg : float
        The rule's allowed phase-margin loss [deg] (> 0).
    config : Config, optional
        Robot and gains.
    v_ref, omega_ref : float
        Operating point.
    eso : ESOGains, optional
        Observer gains (default ``config.eso``).
    outer_loop : bool
        Keep the kinematic loop closed.
    coordinates : {"acceleration", "torque"}
        Where to cut.

    Returns
    -------
    SamplingSweep
        ``name`` ``"robot"``, ``channel`` the reported channel.

    Raises
    ------
    AnalysisError
        No periods or methods, a non-positive period or loss.
    LimitError
        More analyses than the ``batch`` limit.
    """
    from dmeda_ctrl.models.discrete import discretise_eso
    from dmeda_ctrl.models.eso import design_eso

    cfg = config or default_config()
    gains = eso or cfg.eso
    design = design_eso(2, 1.0, beta=(gains.beta1, gains.beta2))
    w_o = robot_observer_bandwidth(gains)
    w = w_o if math.isfinite(w_o) else float(np.abs(design.poles()).max())
    swept = np.logspace(math.log10(0.01 / w), math.log10(3.0 / w), 13) if periods is None else periods
    Ts = _checked_periods(swept, methods, max_phase_loss_deg)
    cont_loop = loop_analysis(
        cfg, v_ref, omega_ref, eso=gains, outer_loop=outer_loop, coordinates=coordinates
    )
    cont = max(cont_loop.channels, key=lambda c: c.gain_crossover_rad_s)
    rows = []
    for m in methods:
        for T in Ts:
            res = analyse_sampled_robot_loop(
                float(T),
                m,
                form,
                delay_samples,
                config=cfg,
                v_ref=v_ref,
                omega_ref=omega_ref,
                eso=gains,
                outer_loop=outer_loop,
                coordinates=coordinates,
            )
            observer = discretise_eso(design, res.period, res.method, form)
            rows.append(_sweep_row(res, res.channel(cont.channel), cont, w_o, observer))
    return SamplingSweep(
        name="robot",
        form=form,
        delay_samples=int(delay_samples),
        periods=tuple(float(t) for t in Ts),
        rows=tuple(rows),
        continuous_phase_margin_deg=cont.phase_margin_deg,
        continuous_gain_crossover_rad_s=cont.gain_crossover_rad_s,
        observer_bandwidth=w_o,
        max_phase_loss_deg=float(max_phase_loss_deg),
        channel=cont.channel,
    )
