"""Building blocks of the classical margins: thresholds, the gain margin's infinity, RHP poles, delay margin.

:func:`~.stability_analysis.stability_margins` (in :mod:`~.stability_analysis`) reads the
margins of a SISO loop with these parts: :class:`MarginResult` (the margins and their JSON
form), :func:`finite_gain_margin` and :func:`gain_margin_json` (a gain margin above
:data:`GAIN_MARGIN_INFINITE` is infinite), :func:`rhp_pole_count` (open right-half-plane
poles, with a tolerance relative to the pole scale), :func:`delay_margin` (PM/ω_gc) and the
choice of one channel of a MIMO loop.  The loop channels and the sampled margins use them too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import AnalysisError

__all__ = [
    "MarginResult",
    "delay_margin",
    "rhp_pole_count",
    "finite_gain_margin",
    "gain_margin_json",
    "GAIN_MARGIN_INFINITE",
]

#: Frequencies below this [rad/s] count as static gain in the margin computation: integral
#: action makes L ~ K/s² at low frequency (phase → −180° as ω → 0), which would otherwise be
#: reported as a spurious phase crossover at ω ≈ 0.
MARGIN_EPSW = 1e-3

#: Gain margins above this factor are infinite: ``|L(jω_pc)| <= 1e-12`` at a "phase
#: crossover" is below the relative rounding of the frequency response (a loop whose phase
#: only tends to −180°, such as a P-controlled mass-spring-damper, is reported by
#: python-control with a spurious crossing and a margin of ~1e15).
GAIN_MARGIN_INFINITE = 1e12


def finite_gain_margin(gm: float) -> float:
    """*gm*, or ``inf`` above :data:`GAIN_MARGIN_INFINITE` (no genuine phase crossover).

    Parameters
    ----------
    gm : float
        A gain margin (factor).

    Returns
    -------
    float
        The gain margin factor (``inf``: no phase crossover that limits the gain).
    """
    gm = float(gm)
    return math.inf if gm > GAIN_MARGIN_INFINITE else gm


def gain_margin_json(gm: float) -> float | None:
    """A gain margin for JSON: the number, or ``None`` (``null``) for infinity.

    Parameters
    ----------
    gm : float
        A gain margin (factor).

    Returns
    -------
    float or None
        The gain margin as JSON can write it.
    """
    gm = finite_gain_margin(gm)
    return None if math.isinf(gm) else gm


def rhp_pole_count(poles: Any, scale: float | None = None, rtol: float = 1e-7) -> int:
    """Number of poles with ``Re p > rtol · scale`` (open right half plane).

    Parameters
    ----------
    poles : array_like of complex
        The poles.
    scale : float, optional
        Magnitude scale (default ``max(1, max |p|)``), so that the tolerance follows the
        loop's time scales.
    rtol : float
        Relative tolerance.

    Returns
    -------
    int
        0 for a stable open loop (the Nyquist criterion's P).

    See Also
    --------
    dmeda_ctrl.analysis.stability_analysis.stability_margins : Uses it for the Nyquist criterion.
    """
    p = np.asarray(poles, dtype=complex).ravel()
    if p.size == 0:
        return 0
    ref = max(1.0, float(np.abs(p).max())) if scale is None else float(scale)
    return int(np.sum(p.real > rtol * ref))


def delay_margin(loop: Any, epsw: float = MARGIN_EPSW) -> float:
    """Smallest extra loop delay [s] that destabilises the loop: min over gain crossovers of PM/ω_gc.

    Parameters
    ----------
    loop : control.StateSpace or control.TransferFunction
        SISO loop transfer function (negative feedback).
    epsw : float
        Frequencies below this count as static gain.

    Returns
    -------
    float
        The delay margin (``inf`` without a gain crossover).
    """
    import control

    _gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(loop, returnall=True, epsw=epsw)
    best = math.inf
    for p, w in zip(np.atleast_1d(pm), np.atleast_1d(wgc)):
        if np.isfinite(p) and np.isfinite(w) and w > 0:
            best = min(best, math.radians(p % 360.0) / w)
    return float(best)


@dataclass(frozen=True)
class MarginResult:
    """Classical margins of one SISO loop.

    Attributes
    ----------
    gain_margin : float
        Factor (``inf`` if the phase never crosses −180° above ``epsw``, or crosses where
        the gain margin exceeds :data:`GAIN_MARGIN_INFINITE`; ``null`` in :meth:`to_dict`).
    phase_margin_deg : float
        Phase margin [deg] (``inf`` without a gain crossover).
    gain_crossover_rad_s, phase_crossover_rad_s : float
        Crossover frequencies (NaN if absent).
    delay_margin_s : float
        Extra pure delay the loop tolerates [s].
    stability_margin : float
        Smallest distance of L(jω) to −1 (= 1/Ms).
    open_loop_rhp_poles : int
        Poles of L in the open right half plane (then read the margins with the Nyquist
        criterion: a negative phase margin does not by itself mean instability).
    closed_loop_stable : bool
        Whether the loop closed with unit negative feedback is stable (its poles).
    input, output : str
        Names of the loop's input and output signal.
    closed_loop_reason : str
        Why (:func:`~.stability_analysis.stability_reason` of the closed loop, with the loop's state names): an
        uncontrolled integrator reads ``marginally stable: pole 0 from theta (not fed back)``.

    See Also
    --------
    dmeda_ctrl.analysis.stability_analysis.stability_margins : Builds it.

    Examples
    --------
    >>> import control as ct
    >>> import dmeda_ctrl as dc
    >>> margins = dc.stability_margins(ct.tf([4.0], [1.0, 3.0, 3.0, 1.0]))    # 4 / (s + 1)³
    >>> round(float(margins.gain_margin), 3), round(float(margins.phase_crossover_rad_s), 3)  # 8/4 at √3
    (2.0, 1.732)
    >>> margins.to_dict()["closed_loop_stable"]
    True
    """

    gain_margin: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    delay_margin_s: float
    stability_margin: float
    open_loop_rhp_poles: int
    closed_loop_stable: bool
    input: str = ""
    output: str = ""
    closed_loop_reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form.

        Returns
        -------
        dict
            The margins and frequencies (infinity as ``None``), the channel and the
            closed-loop verdict.
        """
        gm = self.gain_margin
        return {
            "input": self.input,
            "output": self.output,
            "gain_margin": gain_margin_json(gm),
            "gain_margin_db": 20 * math.log10(gm) if np.isfinite(gm) and gm > 0 else None,
            "phase_margin_deg": self.phase_margin_deg,
            "gain_crossover_rad_s": self.gain_crossover_rad_s,
            "phase_crossover_rad_s": self.phase_crossover_rad_s,
            "delay_margin_s": self.delay_margin_s,
            "stability_margin": self.stability_margin,
            "open_loop_rhp_poles": self.open_loop_rhp_poles,
            "closed_loop_stable": self.closed_loop_stable,
            "closed_loop_reason": self.closed_loop_reason,
        }


def _siso(loop: Any, input: str | int | None, output: str | int | None) -> Any:
    import control

    if not isinstance(loop, (control.StateSpace, control.TransferFunction)):
        raise AnalysisError(
            f"stability_margins needs a control.StateSpace or TransferFunction, got {type(loop).__name__}"
        )

    def pick(key: str | int | None, labels: list[str], what: str) -> int:
        if key is None:
            if len(labels) != 1:
                raise AnalysisError(f"the loop has {len(labels)} {what}s ({', '.join(labels)}): name one")
            return 0
        if isinstance(key, str):
            if key not in labels:
                raise AnalysisError(f"no {what} {key!r}; {what}s are {', '.join(labels)}")
            return labels.index(key)
        if not 0 <= int(key) < len(labels):
            raise AnalysisError(f"{what} index {key} out of range (0..{len(labels) - 1})")
        return int(key)

    i = pick(input, list(loop.input_labels), "input")
    o = pick(output, list(loop.output_labels), "output")
    return loop[o, i], loop.input_labels[i], loop.output_labels[o]
