"""The metrics' per-chunk sums: the compiled kernel against the NumPy reference."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models import _chunk_sums as chunk_sums
from dmeda_ctrl.models._chunk_sums import SUMS, native_sums, numpy_sums, sums_kernel
from dmeda_ctrl.models.metrics import MetricsAccumulator
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop

PEAKS = [i for i, name in enumerate(SUMS) if name.startswith(("peak_", "max_"))]

kernel = sums_kernel()
needs_kernel = pytest.mark.skipif(kernel is None, reason="no C compiler: the kernel cannot be built")


def _chunk(rng: np.random.Generator, n: int) -> dict:
    """Signals as the simulator records them: each group a (n, width) block of a wider
    record, so every column the sums read is strided."""
    record = rng.normal(size=(n, 30))
    return {
        "t": 3.0 + 1e-3 * np.arange(n),
        "states": record[:, 0:9],
        "refs": record[:, 9:16],
        "errors": record[:, 16:19],
        "commands": record[:, 20:22],
        "z2": record[:, 22:24],
        "xt": record[:, 26:28],
    }


def _both(c: dict, k_ss: int, kept: list[slice], **drop: None) -> tuple[np.ndarray, np.ndarray]:
    args = {**c, **drop}
    order = ("t", "states", "refs", "errors", "commands", "z2", "xt")
    t, *rest = (args[name] for name in order)
    ref = numpy_sums(t, 1.5, *rest, k_ss, kept)
    got = native_sums(kernel, t, 1.5, *rest, k_ss, kept)
    return ref, got


def _assert_same(ref: np.ndarray, got: np.ndarray) -> None:
    """Peaks bit for bit (a maximum is exact), sums to 1e-12 relative (summation order)."""
    for i, name in enumerate(SUMS):
        if i in PEAKS or name == "n_est":
            assert got[i] == ref[i] or (math.isnan(got[i]) and math.isnan(ref[i])), name
        else:
            assert got[i] == pytest.approx(ref[i], rel=1e-12, abs=1e-300, nan_ok=True), name


@needs_kernel
@pytest.mark.parametrize("n", [1, 2, 17, 8100])
def test_kernel_equals_numpy_on_strided_blocks(n):
    rng = np.random.default_rng(n)
    c = _chunk(rng, n)
    k_ss = n // 3
    kept = [slice(0, n // 4), slice(n // 2, n)] if n > 3 else [slice(0, n)]
    _assert_same(*_both(c, k_ss, kept))


@needs_kernel
def test_kernel_equals_numpy_without_commands_estimates_or_windows():
    c = _chunk(np.random.default_rng(1), 500)
    ref, got = _both(c, 500, [], commands=None, z2=None, xt=None)
    _assert_same(ref, got)
    at = {name: i for i, name in enumerate(SUMS)}
    for name in ("sq_cv", "sq_cw", "sq_ep_ss", "sq_est", "n_est"):
        assert got[at[name]] == 0.0, name
    for name in ("peak_ep_ss", "peak_ey_ss", "peak_est", "peak_est_w"):
        assert got[at[name]] == -math.inf, name


@needs_kernel
@pytest.mark.parametrize(
    "column", ["errors0", "errors1", "errors2", "states3", "refs4", "z20", "xt1", "commands0"]
)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_samples_enter_the_same_entries(column, value):
    """A NaN or ±inf in one column gives the NumPy reference's pattern, entry by entry: the
    kernel's branch-free maxima skip a NaN and restore it from the sums of squares."""
    c = _chunk(np.random.default_rng(7), 300)
    name, j = column[:-1], int(column[-1])
    c[name][150, j] = value
    _assert_same(*_both(c, 100, [slice(120, 300)]))


@needs_kernel
def test_bad_arrays_are_refused_before_the_kernel_reads_them():
    c = _chunk(np.random.default_rng(2), 50)

    def call(k_ss=0, kept=(), **over):
        a = {**c, **over}
        return native_sums(
            kernel, a["t"], 0.0, a["states"], a["refs"], a["errors"], None, a["z2"], a["xt"], k_ss, kept
        )

    with pytest.raises(ValueError, match=r"errors must be float64 of shape \(50, >= 3\)"):
        call(errors=c["errors"][:, :2])
    with pytest.raises(ValueError, match="states must be float64"):
        call(states=c["states"][:40])
    with pytest.raises(ValueError, match="refs must be float64"):
        call(refs=c["refs"].astype(np.float32))
    with pytest.raises(ValueError, match="z2 must be float64"):
        call(z2=c["z2"][:, :1])
    with pytest.raises(ValueError, match="outside the chunk"):
        call(kept=[slice(0, 51)])
    with pytest.raises(ValueError, match="outside the chunk"):
        call(k_ss=51)
    assert call(kept=[slice(0, 50)])[SUMS.index("n_est")] == 50
    # the limits themselves are fine: an empty window, the steady state starting at the end,
    # and states/refs of exactly the five columns read
    assert call(kept=[slice(5, 5), slice(50, 50)])[SUMS.index("n_est")] == 0
    assert call(k_ss=50)[SUMS.index("sq_ep_ss")] == 0.0
    narrow = call(
        states=np.ascontiguousarray(c["states"][:, :5]), refs=np.ascontiguousarray(c["refs"][:, :5])
    )
    np.testing.assert_array_equal(narrow, call())
    # a view whose rows are not a whole number of float64 entries apart
    raw = np.zeros(50 * 76 + 8, dtype=np.uint8)
    skewed = np.lib.stride_tricks.as_strided(raw.view(np.float64)[:1], shape=(50, 9), strides=(76, 8))
    with pytest.raises(ValueError, match="states is not aligned on float64 entries"):
        call(states=skewed)


def test_numpy_sums_without_estimates_ignore_the_estimation_windows():
    c = _chunk(np.random.default_rng(4), 30)
    args = (c["t"], 1.5, c["states"], c["refs"], c["errors"], None)
    with_windows = numpy_sums(*args, None, None, 0, [slice(0, 30)])
    np.testing.assert_array_equal(with_windows, numpy_sums(*args, None, None, 0, []))
    assert with_windows[SUMS.index("n_est")] == 0.0
    half = numpy_sums(*args, c["z2"], None, 0, [slice(0, 30)])  # no true value: no estimate
    np.testing.assert_array_equal(half, with_windows)


def test_the_kernel_is_built_wherever_there_is_a_compiler():
    """The NumPy path is the fallback, not the default: with a C compiler the kernel loads
    (a broken loader would silently skip every kernel test above)."""
    from dmeda_ctrl.models.compiled import _compiler

    if _compiler() is None:
        pytest.skip("no C compiler")
    fun = sums_kernel()
    assert fun is not None and fun.restype is ctypes.c_int
    acc = MetricsAccumulator(3.0, native=True)
    c = _chunk(np.random.default_rng(6), 20)
    acc.add(c["t"], c["states"], c["refs"], c["errors"])
    assert acc.result().position_error_max > 0


def test_a_library_that_cannot_be_loaded_warns_and_the_metrics_run_in_numpy(monkeypatch, tmp_path):
    monkeypatch.setattr(chunk_sums, "_KERNEL", [])
    monkeypatch.setattr(chunk_sums, "compile_source", lambda *a, **k: (tmp_path / "missing.so", True))
    with pytest.warns(RuntimeWarning, match="chunk sums: cannot load .*the metrics run in NumPy"):
        assert sums_kernel() is None


@needs_kernel
def test_native_and_numpy_accumulators_give_the_same_metrics():
    """A whole run reduced both ways (the simulator's chunks, windows crossing them)."""
    loop = closed_loop()
    res = simulate(loop, 20.0, dt=1e-3)
    rows = [res.states, res.refs, res.errors, res.z2, res.xt]
    cv = res.commands
    out = []
    for native in (True, False):
        acc = MetricsAccumulator(loop.t0, (4.7, 11.0), native=native)
        for lo in range(0, res.t.size, 3000):
            part = slice(lo, lo + 3000)
            acc.add(res.t[part], *(r[part] for r in rows[:3]), rows[3][part], rows[4][part], cv[part])
        out.append(acc.result())
    native, plain = out
    for field, value in vars(plain).items():
        assert getattr(native, field) == pytest.approx(value, rel=1e-12, abs=1e-15), field
    assert native.disturbance_estimate_error_max > 0  # the estimation windows were used


def test_native_true_without_a_kernel_is_an_error_and_none_falls_back(monkeypatch):
    monkeypatch.setattr("dmeda_ctrl.models.metrics.sums_kernel", lambda: None)
    n = 40
    c = _chunk(np.random.default_rng(3), n)
    acc = MetricsAccumulator(3.0, native=True)
    with pytest.raises(AnalysisError, match="native=True: the chunk-sums kernel cannot be compiled"):
        acc.add(c["t"], c["states"], c["refs"], c["errors"])
    auto = MetricsAccumulator(3.0)
    auto.add(c["t"], c["states"], c["refs"], c["errors"])
    plain = MetricsAccumulator(3.0, native=False)
    plain.add(c["t"], c["states"], c["refs"], c["errors"])
    assert auto.result() == plain.result()


def test_a_failed_build_warns_once_and_the_metrics_run_in_numpy(monkeypatch):
    monkeypatch.setattr(chunk_sums, "_KERNEL", [])
    monkeypatch.setattr(chunk_sums, "compile_source", lambda *a, **k: "compiler failed (exit 1)")
    with pytest.warns(RuntimeWarning, match="chunk sums: compiler failed"):
        assert sums_kernel() is None
    assert sums_kernel() is None  # remembered: no second build, no second warning
    monkeypatch.setattr(chunk_sums, "_KERNEL", [])
    monkeypatch.setattr(chunk_sums, "compile_source", lambda *a, **k: "no C compiler found")
    assert sums_kernel() is None  # silent: the simulator's own fallback already says so
