"""The per-chunk sums of the streaming tracking metrics, in NumPy and as one native loop.

:class:`~.metrics.MetricsAccumulator` reduces every chunk of recorded samples to a
short vector of sums (:data:`SUMS`): peaks of |e|, sums of squares, the steady-state and
estimation windows' peaks, the ITAE trapezoid of the chunk.  :func:`numpy_sums` computes
them with NumPy — the reference, and the path when there is no C compiler — and
:func:`native_sums` with one C loop over the samples, compiled once per machine (cached like
the simulator's chunks).  The NumPy version makes about forty passes over strided columns
and their temporaries; the C loop reads each sample once, which takes the metrics from
about 15 % of the integration's time to about 1 %.

Both follow the same definitions (see :mod:`.metrics`), sample for sample: peaks are
exact, sums differ only in summation order (tested to 1e-12).  A NaN sample makes every
peak it enters NaN, as NumPy's ``max`` does.
"""

from __future__ import annotations

import ctypes
import hashlib
import threading
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from dmeda_ctrl.errors import CompilerWarning

from .compiled import compile_source

__all__ = ["SUMS", "numpy_sums", "native_sums", "sums_kernel"]

#: Names of the entries of a chunk's sum vector, in order.  ``peak_*`` are max |x|,
#: ``sq_*`` sums of squares; ``ss`` is the steady-state window, ``est`` the estimation
#: samples (outside the start-up and edge windows); ``max_ey``/``max_neg_ey`` are the
#: largest e_y and −e_y (the overshoot's swing); ``itae`` is the trapezoid sum of
#: g = (t − t0)·e_p inside the chunk, ``g_first``/``g_last`` its end values; ``n_est`` counts
#: the estimation samples.
SUMS = (
    "peak_ex",
    "peak_ey",
    "peak_eth",
    "peak_ep",
    "sq_ey",
    "sq_eth",
    "sq_ep",
    "sq_dv",
    "sq_dw",
    "sq_cv",
    "sq_cw",
    "peak_ep_ss",
    "sq_ep_ss",
    "peak_ey_ss",
    "max_ey",
    "max_neg_ey",
    "itae",
    "g_first",
    "g_last",
    "ep_last",
    "ey_first",
    "peak_est",
    "sq_est",
    "peak_est_w",
    "n_est",
)
_AT = {name: i for i, name in enumerate(SUMS)}

_SOURCE = r"""
#include <math.h>

/* a maximum that compiles to maxsd (no branch): a NaN sample is skipped here, and the
   NaN is restored at the end from the sums of squares, which every NaN sample enters */
#define UPMAX(m, a) do { const double a_ = (a); (m) = a_ > (m) ? a_ : (m); } while (0)

int dmeda_chunk_sums(long n, const double* t, double t0, const double* const* ptr, const long* stride,
                     long k_ss, long n_kept, const long* kept, double* out) {
  const double *e = ptr[0], *st = ptr[1], *rf = ptr[2], *vc = ptr[3], *z2 = ptr[4], *xt = ptr[5];
  const long e_r = stride[0], e_c = stride[1], s_r = stride[2], s_c = stride[3], r_r = stride[4], r_c = stride[5];
  const long c_r = stride[6], c_c = stride[7], z_r = stride[8], z_c = stride[9], x_r = stride[10], x_c = stride[11];
  double pex = -INFINITY, pey = -INFINITY, peth = -INFINITY, pep = -INFINITY;
  double qex = 0, qey = 0, qeth = 0, qep = 0, qdv = 0, qdw = 0, qcv = 0, qcw = 0;
  double pep_ss = -INFINITY, qep_ss = 0, pey_ss = -INFINITY, qey_ss = 0, mey = -INFINITY, mney = -INFINITY;
  double s1 = 0, s2 = 0, g_prev = 0, ep = 0;
  double pest = -INFINITY, qest = 0, pest_w = -INFINITY, qest_w = 0;
  long k, j, count = 0;
  if (n < 1) return 1;
  for (k = 0; k < n; ++k) {
    const double ex = e[k * e_r], ey = e[k * e_r + e_c], eth = e[k * e_r + 2 * e_c];
    const double v = st[k * s_r + 3 * s_c], w = st[k * s_r + 4 * s_c];
    const double dv = v - rf[k * r_r + 3 * r_c], dw = w - rf[k * r_r + 4 * r_c];
    double g;
    ep = sqrt(ex * ex + ey * ey);
    UPMAX(pex, fabs(ex));
    UPMAX(pey, fabs(ey));
    UPMAX(peth, fabs(eth));
    UPMAX(pep, ep);
    UPMAX(mey, ey);
    UPMAX(mney, -ey);
    qex += ex * ex; qey += ey * ey; qeth += eth * eth; qep += ep * ep; qdv += dv * dv; qdw += dw * dw;
    if (vc) {
      const double cv = vc[k * c_r] - v, cw = vc[k * c_r + c_c] - w;
      qcv += cv * cv; qcw += cw * cw;
    }
    if (k >= k_ss) { UPMAX(pep_ss, ep); qep_ss += ep * ep; UPMAX(pey_ss, fabs(ey)); qey_ss += ey * ey; }
    g = (t[k] - t0) * ep;
    if (k == 0) out[17] = g;
    else { const double h = t[k] - t[k - 1]; s1 += h * g; s2 += h * g_prev; }
    g_prev = g;
  }
  if (z2 && xt) for (j = 0; j < n_kept; ++j) for (k = kept[2 * j]; k < kept[2 * j + 1]; ++k) {
    const double a = z2[k * z_r] - xt[k * x_r], b = z2[k * z_r + z_c] - xt[k * x_r + x_c];
    UPMAX(pest, fabs(a)); qest += a * a; UPMAX(pest_w, fabs(b)); qest_w += b * b; ++count;
  }
  /* a sum of squares is NaN exactly when a sample it adds is NaN (x² >= 0: no inf - inf) */
  if (isnan(qex)) pex = NAN;
  if (isnan(qey)) pey = mey = mney = NAN;
  if (isnan(qeth)) peth = NAN;
  if (isnan(qep)) pep = NAN;
  if (isnan(qep_ss)) pep_ss = NAN;
  if (isnan(qey_ss)) pey_ss = NAN;
  if (isnan(qest)) pest = NAN;
  if (isnan(qest_w)) pest_w = NAN;
  out[0] = pex; out[1] = pey; out[2] = peth; out[3] = pep;
  out[4] = qey; out[5] = qeth; out[6] = qep; out[7] = qdv; out[8] = qdw; out[9] = qcv; out[10] = qcw;
  out[11] = pep_ss; out[12] = qep_ss; out[13] = pey_ss; out[14] = mey; out[15] = mney;
  out[16] = 0.5 * (s1 + s2); out[18] = g_prev; out[19] = ep; out[20] = e[e_c];
  out[21] = pest; out[22] = qest; out[23] = pest_w; out[24] = (double)count;
  return 0;
}
"""

#: Compiler flags of the kernel: -O3, and no errno for ``sqrt`` (its argument is never
#: negative), which takes it from 60 to 25 ns per sample here.  Neither reassociates
#: floating-point sums: results are those of the source as written.
SUMS_FLAGS = ("-O3", "-fno-math-errno")

#: Digest of the kernel's source and flags (part of the cached library's recipe).
SUMS_DIGEST = hashlib.sha256((_SOURCE + repr(SUMS_FLAGS)).encode()).hexdigest()[:16]

_LOCK = threading.Lock()
_KERNEL: list[Callable[..., int] | None] = []  # loaded once per process ([] : not tried yet)


def sums_kernel() -> Callable[..., int] | None:
    """The compiled kernel, built or loaded from the cache on first use (None: no compiler,
    or it could not be built or loaded — :func:`numpy_sums` is used instead, with a warning
    unless there is simply no compiler).

    Returns
    -------
    ctypes function or None
        The kernel (cached for the process), or None if it is unavailable.
    """
    with _LOCK:
        if not _KERNEL:
            _KERNEL.append(_load())
        return _KERNEL[0]


def _load() -> Callable[..., int] | None:
    found = compile_source("chunk_sums", f"chunk_sums|{SUMS_DIGEST}", lambda: _SOURCE, SUMS_FLAGS)
    if isinstance(found, str):
        if found != "no C compiler found":
            warnings.warn(
                CompilerWarning(f"chunk sums: {found}; the metrics run in NumPy", found), stacklevel=4
            )
        return None
    try:
        fun = ctypes.CDLL(str(found[0])).dmeda_chunk_sums
    except OSError as exc:
        warnings.warn(
            CompilerWarning(
                f"chunk sums: cannot load ({exc}); the metrics run in NumPy", f"cannot load ({exc})"
            ),
            stacklevel=4,
        )
        return None
    fun.restype = ctypes.c_int
    ptr = ctypes.c_void_p
    fun.argtypes = [ctypes.c_long, ptr, ctypes.c_double, ptr, ptr, ctypes.c_long, ctypes.c_long, ptr, ptr]
    return fun


def _columns(a: np.ndarray | None, n: int, width: int, name: str) -> tuple[int, int, int]:
    """Address and (row, column) strides in float64 entries of an (n, >= width) array."""
    if a is None:
        return 0, 0, 0
    if a.dtype != np.float64 or a.ndim != 2 or a.shape[0] != n or a.shape[1] < width:
        raise ValueError(
            f"chunk sums: {name} must be float64 of shape ({n}, >= {width}), not {a.dtype} {a.shape}"
        )
    rs, cs = a.strides
    if rs % 8 or cs % 8:
        raise ValueError(f"chunk sums: {name} is not aligned on float64 entries")
    return a.ctypes.data, rs // 8, cs // 8


def native_sums(
    kernel: Callable[..., int],
    t: np.ndarray,
    t0: float,
    states: np.ndarray,
    refs: np.ndarray,
    errors: np.ndarray,
    commands: np.ndarray | None,
    z2: np.ndarray | None,
    xt: np.ndarray | None,
    k_ss: int,
    kept: Sequence[slice],
) -> np.ndarray:
    """The sums of one chunk by the compiled kernel (arguments as :func:`numpy_sums`).

    Parameters
    ----------
    kernel : ctypes function
        From :func:`sums_kernel`.
    t, t0, states, refs, errors, commands, z2, xt, k_ss, kept
        As for :func:`numpy_sums`.

    Returns
    -------
    ndarray (len(SUMS),)
        The sums in :data:`SUMS` order, equal to :func:`numpy_sums`' up to rounding.

    Raises
    ------
    ValueError
        An array is not float64 of the expected shape (the kernel reads through raw
        addresses, so every shape is checked first).
    """
    t = np.ascontiguousarray(t, dtype=np.float64)
    n = t.size
    estimation = z2 is not None and xt is not None
    parts = [
        _columns(errors, n, 3, "errors"),
        _columns(states, n, 5, "states"),
        _columns(refs, n, 5, "refs"),
        _columns(commands, n, 2, "commands"),
        _columns(z2 if estimation else None, n, 2, "z2"),
        _columns(xt if estimation else None, n, 2, "xt"),
    ]
    ptr = (ctypes.c_void_p * 6)(*[p[0] or None for p in parts])
    stride = np.array([s for p in parts for s in p[1:]], dtype=np.int64)
    bounds = [(s.start, s.stop) for s in kept]
    if not 0 <= k_ss <= n or any(not 0 <= a <= b <= n for a, b in bounds):
        raise ValueError("chunk sums: a window lies outside the chunk")
    ranges = np.array(bounds or [(0, 0)], dtype=np.int64)
    out = np.empty(len(SUMS))
    kernel(
        n,
        t.ctypes.data,
        float(t0),
        ptr,
        stride.ctypes.data,
        int(k_ss),
        len(kept),
        ranges.ctypes.data,
        out.ctypes.data,
    )
    return out


def _peak(values: np.ndarray) -> float:
    """max |values| without a temporary array (NaN propagates; -inf when empty)."""
    return float(max(values.max(), -values.min())) if values.size else -np.inf


def numpy_sums(
    t: np.ndarray,
    t0: float,
    states: np.ndarray,
    refs: np.ndarray,
    errors: np.ndarray,
    commands: np.ndarray | None,
    z2: np.ndarray | None,
    xt: np.ndarray | None,
    k_ss: int,
    kept: Sequence[slice],
) -> np.ndarray:
    """The sums of one chunk (:data:`SUMS`) in NumPy.

    Parameters
    ----------
    t : ndarray (k,)
        Sample times, k >= 1.
    t0 : float
        The run's first time (the ITAE's origin).
    states, refs : ndarray (k, >= 5)
        ``(x, y, θ, v, ω, ...)`` and the references (v, ω and v_r, ω_r are read).
    errors : ndarray (k, >= 3)
        ``(e_x, e_y, e_θ)``.
    commands : ndarray (k, >= 2) or None
        ``(v_c, ω_c)`` (None: the command sums are 0).
    z2, xt : ndarray (k, >= 2) or None
        Disturbance estimate and true value (None: the estimation sums are empty).
    k_ss : int
        First sample of the steady-state window (k: none in this chunk).
    kept : sequence of slice
        The estimation samples.

    Returns
    -------
    ndarray (len(SUMS),)
        The sums in :data:`SUMS` order.
    """
    out = np.zeros(len(SUMS))
    ex, ey, eth = errors[:, 0], errors[:, 1], errors[:, 2]
    ep = np.sqrt(ex * ex + ey * ey)
    dv, dw = states[:, 3] - refs[:, 3], states[:, 4] - refs[:, 4]
    for name, x in (("ex", ex), ("ey", ey), ("eth", eth), ("ep", ep)):
        out[_AT[f"peak_{name}"]] = _peak(x)
    for name, x in (("ey", ey), ("eth", eth), ("ep", ep), ("dv", dv), ("dw", dw)):
        out[_AT[f"sq_{name}"]] = float(x @ x)
    if commands is not None:
        cv, cw = commands[:, 0] - states[:, 3], commands[:, 1] - states[:, 4]
        out[_AT["sq_cv"]], out[_AT["sq_cw"]] = float(cv @ cv), float(cw @ cw)
    tail, ey_tail = ep[k_ss:], ey[k_ss:]
    out[_AT["peak_ep_ss"]], out[_AT["peak_ey_ss"]] = _peak(tail), _peak(ey_tail)
    out[_AT["sq_ep_ss"]] = float(tail @ tail)
    out[_AT["max_ey"]], out[_AT["max_neg_ey"]] = float(ey.max()), float((-ey).max())
    g = (t - t0) * ep
    h = np.diff(t)
    out[_AT["itae"]] = 0.5 * float(h @ g[1:] + h @ g[:-1])
    out[_AT["g_first"]], out[_AT["g_last"]] = float(g[0]), float(g[-1])
    out[_AT["ep_last"]], out[_AT["ey_first"]] = float(ep[-1]), float(ey[0])
    peaks = {"est": -np.inf, "est_w": -np.inf}
    if z2 is not None and xt is not None and kept:
        a = np.concatenate([z2[s, 0] - xt[s, 0] for s in kept])
        b = np.concatenate([z2[s, 1] - xt[s, 1] for s in kept])
        peaks = {"est": _peak(a), "est_w": _peak(b)}
        out[_AT["sq_est"]], out[_AT["n_est"]] = float(a @ a), float(a.size)
    out[_AT["peak_est"]], out[_AT["peak_est_w"]] = peaks["est"], peaks["est_w"]
    return out
