"""The results of a linearisation (``analysis/linearisation_result.py``), built directly from
their matrices: the read-only default residual, the eigenvalues of a model without states,
and how a :class:`TimeVaryingLinearisation` measures its variation and decides it is time
invariant (tests written against mutation-run survivors of ``analysis/linearisation.py``,
where the classes were defined; the results of real linearisations are checked in
``test_analysis_linearisation.py``)."""

from __future__ import annotations

import numpy as np

from dmeda_ctrl.analysis.linearisation_result import LinearisationResult, TimeVaryingLinearisation


def _result(a: float | np.ndarray, b: float | np.ndarray) -> LinearisationResult:
    """A 1-state, 1-input result with the given A and B (no Function involved)."""
    a, b = np.atleast_2d(a).astype(float), np.atleast_2d(b).astype(float)
    return LinearisationResult(
        A=a, B=b, C=np.eye(1), D=np.zeros((1, 1)), point={}, state_names=("s",), input_names=("i",),
        output_names=("s",),
    )  # fmt: skip


def _along(a_values, b_values) -> TimeVaryingLinearisation:
    models = tuple(_result(a, b) for a, b in zip(a_values, b_values))
    return TimeVaryingLinearisation(t=np.arange(len(models), dtype=float), models=models)


def test_default_residual_is_empty_and_a_stateless_model_has_no_eigenvalues():
    """Kills ``np.zeros(0)`` -> ``zeros(1)`` in the residual default and in ``eigenvalues``.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    r = _result(1.0, 1.0)
    assert r.residual.shape == (0,)
    assert r.n_states == 1
    empty = LinearisationResult(
        A=np.zeros((0, 0)), B=np.zeros((0, 1)), C=np.zeros((0, 0)), D=np.zeros((0, 1)), point={},
        state_names=(), input_names=("i",), output_names=(),
    )  # fmt: skip
    assert empty.eigenvalues.shape == (0,)
    assert empty.n_states == 0


def test_max_variation_is_measured_from_the_first_sample():
    """Kills ``A[0]``/``B[0]`` -> ``[1]`` and ``B - B[0]`` -> ``B + B[0]`` in ``max_variation``:
    A = 0, 1, 2 with constant B = 3 varies by exactly 2, as does A = 5 with B = 0, 1, 2.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    assert _along([0.0, 1.0, 2.0], [3.0, 3.0, 3.0]).max_variation() == 2.0
    assert _along([5.0, 5.0, 5.0], [0.0, 1.0, 2.0]).max_variation() == 2.0
    assert _along([5.0, 5.0], [-3.0, -3.0]).max_variation() == 0.0


def test_is_time_invariant_threshold_is_tol_times_the_first_sample_size():
    """Kills the default tolerance 1e-9 changed, ``max(1.0, ...)`` -> ``max(2.0, ...)``, the scale
    taken from the second sample, ``<=`` -> ``<`` and ``tol * scale`` -> ``tol / scale``.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    # default tol 1e-9 with scale 1 (entries <= 0.5): 1.5e-9 is too much, 0.5e-9 is not
    assert not _along([0.5, 0.5 + 1.5e-9], [0.5, 0.5]).is_time_invariant()
    assert _along([0.5, 0.5 + 0.5e-9], [0.5, 0.5]).is_time_invariant()
    assert not _along([0.5, 0.5 + 1e-6], [0.5, 0.5]).is_time_invariant()
    # scale = the first sample's largest entry (100), not the second's (1000)
    assert not _along([100.0, 1000.0], [0.0, 0.0]).is_time_invariant(tol=5.0)
    assert not _along([0.0, 0.0], [100.0, 1000.0]).is_time_invariant(tol=5.0)
    assert _along([100.0, 1000.0], [0.0, 0.0]).is_time_invariant(tol=10.0)
    # relative: 5e-8 on entries of 10 is within 1e-8 x 10
    assert _along([10.0, 10.0 + 5e-8], [1.0, 1.0]).is_time_invariant(tol=1e-8)
    # a constant trajectory is time-invariant even with tol = 0
    assert _along([2.0, 2.0, 2.0], [1.0, 1.0, 1.0]).is_time_invariant(tol=0.0)
