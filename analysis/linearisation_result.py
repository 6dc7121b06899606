"""The results of a linearisation: one linear model about a point, and models along a trajectory.

* :class:`LinearisationResult` — ``ẋ = A δx + B δu``, ``y = C δx + D δu`` about an operating
  point, with its signal names, the point and the residual ``f``; as a python-control
  ``StateSpace`` (:meth:`~LinearisationResult.to_statespace`), restricted to some inputs and
  outputs (:meth:`~LinearisationResult.submodel`) or as a plain dict;
* :class:`TimeVaryingLinearisation` — such models sampled along a trajectory, with how much
  they vary.

:func:`~dmeda_ctrl.analysis.linearisation.linearise_function` and
:func:`~dmeda_ctrl.analysis.linearisation.linearise_along` build them; both classes are also
importable from :mod:`dmeda_ctrl.analysis.linearisation`.  Their arrays are read-only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import AnalysisError

__all__ = ["LinearisationResult", "TimeVaryingLinearisation"]


def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class LinearisationResult:
    """Linear model ``ẋ = A δx + B δu``, ``y = C δx + D δu`` about an operating point.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        State-space matrices (read-only).
    point : dict
        The operating point: every input of the Function by name (numpy arrays).
    state_names, input_names, output_names : tuple of str
        Signal names (used by :meth:`to_statespace`).
    function_name : str
        Name of the linearised :class:`casadi.Function`.
    residual : numpy.ndarray
        ``f`` evaluated at the point (zero at an equilibrium; along a trajectory it is the
        nominal motion).

    See Also
    --------
    dmeda_ctrl.analysis.linearisation.linearise_function : Builds it.
    dmeda_ctrl.analysis.linearisation.linearise : The same as a python-control ``StateSpace``.

    Examples
    --------
    >>> from dmeda_ctrl.analysis.linearisation import linearise_function
    >>> from dmeda_ctrl.models.plant import plant_model
    >>> plant = plant_model()
    >>> point = {"x": [0, 0, 0, 0.5, 0], "u": [0, 0], "p": plant.p0, "w": [0] * 5}
    >>> lin = linearise_function(plant, point, states="x", inputs=("u",))
    >>> lin.A.shape, lin.input_names
    ((5, 5), ('tau_r', 'tau_l'))
    >>> lin.to_statespace().nstates
    5
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    point: dict[str, np.ndarray]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    function_name: str = ""
    residual: np.ndarray = field(default_factory=lambda: _freeze(np.zeros(0)))

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A (sorted by real part, then imaginary part)."""
        ev = np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)
        return ev[np.lexsort((ev.imag, ev.real))]

    def to_statespace(self) -> Any:
        """The model as a :class:`control.StateSpace` with named states, inputs, outputs.

        Returns
        -------
        control.StateSpace
            Signal names from :attr:`state_names` etc. (the model's layouts when a model
            object was linearised).
        """
        import control

        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=list(self.state_names),
            inputs=list(self.input_names),
            outputs=list(self.output_names),
            name=self.function_name or None,
        )

    def submodel(
        self, inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None
    ) -> LinearisationResult:
        """Keep only the named inputs / outputs (states are kept).

        Parameters
        ----------
        inputs, outputs : sequence of str, optional
            Names to keep (default: all).

        Returns
        -------
        LinearisationResult
            The same point with fewer columns of B/D and rows of C/D.
        """
        iin = _indices(self.input_names, inputs, "input")
        iout = _indices(self.output_names, outputs, "output")
        return LinearisationResult(
            A=self.A,
            B=_freeze(self.B[:, iin]),
            C=_freeze(self.C[iout, :]),
            D=_freeze(self.D[np.ix_(iout, iin)]),
            point=self.point,
            state_names=self.state_names,
            input_names=tuple(self.input_names[i] for i in iin),
            output_names=tuple(self.output_names[i] for i in iout),
            function_name=self.function_name,
            residual=self.residual,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for JSON).

        Returns
        -------
        dict
            The matrices as lists, the names and the operating point (JSON-ready).
        """
        return {
            "function": self.function_name,
            "A": self.A,
            "B": self.B,
            "C": self.C,
            "D": self.D,
            "states": list(self.state_names),
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "eigenvalues": self.eigenvalues,
            "point": dict(self.point.items()),
        }


def _indices(names: Sequence[str], wanted: Sequence[str] | None, kind: str) -> list[int]:
    if wanted is None:
        return list(range(len(names)))
    out = []
    for w in wanted:
        if w not in names:
            raise AnalysisError(f"unknown {kind} {w!r}; available: {', '.join(names)}")
        out.append(list(names).index(w))
    return out


@dataclass(frozen=True)
class TimeVaryingLinearisation:
    """Linearisations sampled along a trajectory.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times.
    models : tuple of LinearisationResult
        One linear model per sample.
    """

    t: np.ndarray
    models: tuple[LinearisationResult, ...]

    @property
    def A(self) -> np.ndarray:
        """Stack of A matrices, shape (len(t), n, n)."""
        return np.stack([m.A for m in self.models])

    @property
    def B(self) -> np.ndarray:
        """Stack of B matrices, shape (len(t), n, m)."""
        return np.stack([m.B for m in self.models])

    def max_variation(self) -> float:
        """Largest entry-wise deviation of A and B from their first sample.

        Returns
        -------
        float
            0 for a time-invariant linearisation; compare with the size of A and B.
        """
        dA = np.abs(self.A - self.A[0]).max(initial=0.0)
        dB = np.abs(self.B - self.B[0]).max(initial=0.0)
        return float(max(dA, dB))

    def is_time_invariant(self, tol: float = 1e-9) -> bool:
        """True when A and B are constant along the trajectory (relative to their size).

        Parameters
        ----------
        tol : float
            Relative tolerance.

        Returns
        -------
        bool
            When True, one LTI model describes the whole trajectory.
        """
        scale = max(1.0, float(np.abs(self.A[0]).max(initial=0.0)), float(np.abs(self.B[0]).max(initial=0.0)))
        return self.max_variation() <= tol * scale
