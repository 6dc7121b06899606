"""The input disturbance of a loop's run (``--disturbance NAME:step|square|sine:AMPLITUDE[:PERIOD]``).

:class:`InputDisturbance` is the disturbance :func:`~.loop_run.simulate_loop` (and the
sampled run of :mod:`.sampled_loop`) adds to one input of a ``--model`` loop from t = 0; its
waveform is a :class:`~.disturbance.DisturbancePart`.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.options import require_finite, require_positive

from .disturbance import DisturbancePart

__all__ = ["DISTURBANCE_KINDS", "InputDisturbance"]

#: Waveforms of :class:`InputDisturbance`.
DISTURBANCE_KINDS = ("step", "square", "sine")


@dataclass(frozen=True)
class InputDisturbance:
    """A disturbance added to one input of a loop from t = 0.

    ``step``: A for t ≥ 0; ``square``: +A for the first half of each period, −A for the
    second (the convention of :func:`~.disturbance.square_wave`); ``sine``: A sin(2π t / T).

    Attributes
    ----------
    name : str
        The input (a loop input or the control input).
    kind : {"step", "square", "sine"}
        Waveform.
    amplitude : float
        A (units of the input).
    period : float or None
        T [s] (square and sine only).
    """

    name: str
    kind: str
    amplitude: float
    period: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            close = difflib.get_close_matches(str(self.kind), DISTURBANCE_KINDS, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ModelError(
                f"--disturbance: unknown kind {self.kind!r}; {hint}valid: {', '.join(DISTURBANCE_KINDS)}"
            )
        object.__setattr__(
            self, "amplitude", require_finite("--disturbance amplitude", self.amplitude, ModelError)
        )
        if self.kind == "step":
            if self.period is not None:
                raise ModelError("--disturbance: a step has no period (NAME:step:AMPLITUDE)")
        elif self.period is None:
            raise ModelError(
                f"--disturbance: a {self.kind} needs a period (NAME:{self.kind}:AMPLITUDE:PERIOD)"
            )
        else:
            period = require_positive("--disturbance period", self.period, ModelError)
            object.__setattr__(self, "period", period)

    @classmethod
    def from_option(cls, spec: str | None) -> InputDisturbance | None:
        """The ``--disturbance`` option's disturbance: None for None or ``"none"``, else :meth:`parse`.

        Parameters
        ----------
        spec : str or None
            The option's value.

        Returns
        -------
        InputDisturbance or None
            None without a disturbance.

        Raises
        ------
        ModelError
            As :meth:`parse`.
        """
        return None if spec in (None, "none") else cls.parse(str(spec))

    @classmethod
    def parse(cls, spec: str) -> InputDisturbance:
        """Parse ``NAME:step|square|sine:AMPLITUDE[:PERIOD]``.

        Parameters
        ----------
        spec : str
            The ``--disturbance`` string.

        Returns
        -------
        InputDisturbance
            The disturbance on input NAME (checked as the constructor checks it).

        Raises
        ------
        ModelError
            Malformed string, unknown kind, non-finite amplitude, missing or bad period.
        """
        parts = [s.strip() for s in str(spec).split(":")]
        if len(parts) not in (3, 4) or not parts[0]:
            raise ModelError(f"--disturbance must be NAME:step|square|sine:AMPLITUDE[:PERIOD], got {spec!r}")
        numbers = []
        for what, text in zip(("amplitude", "period"), parts[2:]):
            try:
                numbers.append(float(text))
            except ValueError:
                raise ModelError(f"--disturbance {spec!r}: the {what} {text!r} is not a number") from None
        return cls(parts[0], parts[1], numbers[0], numbers[1] if len(numbers) > 1 else None)

    def part(self) -> DisturbancePart:
        """The waveform as a :class:`~.disturbance.DisturbancePart` (its channel unused).

        Returns
        -------
        DisturbancePart
            The same waveform starting at t = 0 on channel 0: amplitude A, square period T, sine
            frequency 1/T [Hz] with zero phase.
        """
        if self.kind == "sine":
            return DisturbancePart("sine", 0, self.amplitude, frequency_hz=1.0 / float(self.period or 1.0))
        return DisturbancePart(self.kind, 0, self.amplitude, time=0.0, period=float(self.period or 0.0))

    def describe(self) -> str:
        """The disturbance as a ``--disturbance`` string.

        Returns
        -------
        str
            ``NAME:KIND:AMPLITUDE[:PERIOD]``.
        """
        tail = "" if self.period is None else f":{self.period:g}"
        return f"{self.name}:{self.kind}:{self.amplitude:g}{tail}"
