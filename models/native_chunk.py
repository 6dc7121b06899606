"""A chunk of fixed steps as a native loop around the generated C code of one step.

CasADi's ``mapaccum`` runs a step Function M times, but it copies every output of the
step at every level of its nesting: recording a closed loop's outputs that way costs about
a quarter of the integration.  Here the loop itself is C: CasADi's code generator writes
the step (``(x, t, p, noise) -> (x_next[, y])``), and a driver calls it M times, writing
each sample's record straight into the caller's arrays — no copies between levels and no
Python between steps.  The arithmetic of a step is the generated code, the same as in the
``mapaccum`` chunk, so both give the same numbers (tested to the last bit).

The driver has the interface of the ``mapaccum`` chunk mapped over R runs (the runs side
by side, times shared)::

    dmeda_chunk(R, K, M, x0[n_x·R], t[K], p[n_p·R], noise[2·M·R],
                x_last[n_x·R], records[n_groups] -> [width·M·R], extremes[3·n_record·R] or NULL)

It runs K ≤ M steps of each run (the number of steps is a run-time argument, so the last
chunk of a run stops at its end); M is the stride of the runs in ``noise`` and the records.
Record group g of sample k of run r is at ``records[g] + (r·M + k)·width_g``: a state
group is a slice of the sample's state ``x_k`` (the state at the *start* of step k), an
output group a slice of the step's stacked output ``y``.  ``extremes`` holds per run the
maximum, minimum and sum over the chunk of each of the first ``n_record`` states (as the
``mapaccum`` chunk's ``fmax``/``fmin`` folds and sum).  The call releases the GIL
(:mod:`ctypes`), so worker threads run chunks in parallel.
"""

from __future__ import annotations

import ctypes
import hashlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError

__all__ = ["NativeChunk", "ChunkGroup", "chunk_source", "load_chunk", "NATIVE_FLAGS", "DRIVER_DIGEST"]

#: Compiler flags of the driver.  On Linux ``-Bsymbolic`` binds the driver's call to the
#: library's own step, whatever other libraries of the process export under the same name
#: (macOS's two-level namespace does so by itself).
NATIVE_FLAGS = ("-O2", "-Wl,-Bsymbolic") if sys.platform.startswith("linux") else ("-O2",)


@dataclass(frozen=True)
class ChunkGroup:
    """One record group: *width* consecutive entries of the state (``source="x"``) or of the
    step's stacked output (``source="y"``), from *offset*."""

    name: str
    source: str
    offset: int
    width: int


_DRIVER = r"""
#include <stdlib.h>
#include <string.h>
#include <math.h>

static const int X_OFF[] = {@X_OFF@}, X_W[] = {@X_W@};
static const int Y_OFF[] = {@Y_OFF@}, Y_W[] = {@Y_W@};

int dmeda_chunk(int runs, int steps, int m, const casadi_real* x0, const casadi_real* t, const casadi_real* p,
                const casadi_real* noise, casadi_real* x_last, casadi_real** rec, casadi_real* ext) {
  const int n_x = @N_X@, n_p = @N_P@, n_y = @N_Y@, n_rec = @N_REC@, n_xg = @N_XG@, n_yg = @N_YG@;
  const casadi_real* arg[@SZ_ARG@ + 1];
  casadi_real* res[@SZ_RES@ + 1];
  casadi_int* iw = (casadi_int*)malloc(sizeof(casadi_int) * (@SZ_IW@ + 1));
  casadi_real* mem = (casadi_real*)malloc(sizeof(casadi_real) * (@SZ_W@ + 2 * n_x + n_y + 1));
  casadi_real *w = mem, *xa = mem + @SZ_W@, *xb = xa + n_x, *y = xb + n_x;
  int r, k, g, i, flag = 0;
  if (!iw || !mem) { free(iw); free(mem); return 2; }
  for (i = 0; i <= @SZ_ARG@; ++i) arg[i] = 0;
  for (i = 0; i <= @SZ_RES@; ++i) res[i] = 0;
  for (r = 0; r < runs && !flag; ++r) {
    const casadi_real* xk = x0 + (long)r * n_x;
    casadi_real* xn = xa;
    casadi_real* er = ext ? ext + (long)r * 3 * n_rec : 0;
    if (er) for (i = 0; i < n_rec; ++i) { er[i] = -INFINITY; er[n_rec + i] = INFINITY; er[2 * n_rec + i] = 0; }
    for (k = 0; k < steps; ++k) {
      long at = (long)r * m + k;
      for (g = 0; g < n_xg; ++g) memcpy(rec[g] + at * X_W[g], xk + X_OFF[g], sizeof(casadi_real) * X_W[g]);
      if (er) for (i = 0; i < n_rec; ++i) {
        if (xk[i] > er[i]) er[i] = xk[i];  /* fmax / fmin without a libm call: NaN is skipped alike */
        if (xk[i] < er[n_rec + i]) er[n_rec + i] = xk[i];
        er[2 * n_rec + i] += xk[i];
      }
      arg[0] = xk; arg[1] = t + k; arg[2] = p + (long)r * n_p; arg[3] = noise + 2 * at;
      res[0] = xn; res[1] = n_y ? y : 0;
      if (@STEP@(arg, res, iw, w, 0)) { flag = 1; break; }
      for (g = 0; g < n_yg; ++g)
        memcpy(rec[n_xg + g] + at * Y_W[g], y + Y_OFF[g], sizeof(casadi_real) * Y_W[g]);
      xk = xn;
      xn = (xn == xa) ? xb : xa;
    }
    memcpy(x_last + (long)r * n_x, xk, sizeof(casadi_real) * n_x);
  }
  free(iw);
  free(mem);
  return flag;
}
"""


#: Digest of the driver's C text (its calling convention included) and flags: part of every
#: recipe of a driver library, so a library built by another version is never loaded.
DRIVER_DIGEST = hashlib.sha256((_DRIVER + repr(NATIVE_FLAGS)).encode()).hexdigest()[:16]


def _ints(values: Sequence[int]) -> str:
    return ", ".join(str(int(v)) for v in values) or "0"


def chunk_source(step: ca.Function, groups: Sequence[ChunkGroup], n_record: int) -> str:
    """The C source of the driver around *step*'s generated code.

    Parameters
    ----------
    step : casadi.Function
        ``(x, t, p, noise) -> (x_next[, y])`` with dense inputs and outputs.
    groups : sequence of ChunkGroup
        The record groups: first every state group, then every output group.
    n_record : int
        States covered by the extremes (the first ones).

    Returns
    -------
    str
        C99 source, compiled by :func:`load_chunk`.
    """
    xg = [g for g in groups if g.source == "x"]
    yg = [g for g in groups if g.source == "y"]
    if list(groups) != xg + yg:
        raise ModelError("native chunk: the state groups come before the output groups")
    gen = ca.CodeGenerator(f"{step.name()}.c", {"with_header": False})
    gen.add(step)
    fill = {
        "X_OFF": _ints([g.offset for g in xg]),
        "X_W": _ints([g.width for g in xg]),
        "Y_OFF": _ints([g.offset for g in yg]),
        "Y_W": _ints([g.width for g in yg]),
        "N_X": step.nnz_in(0),
        "N_P": step.nnz_in(2),
        "N_Y": step.nnz_out(1) if step.n_out() > 1 else 0,
        "N_REC": n_record,
        "N_XG": len(xg),
        "N_YG": len(yg),
        "SZ_ARG": step.sz_arg(),
        "SZ_RES": step.sz_res(),
        "SZ_IW": step.sz_iw(),
        "SZ_W": step.sz_w(),
        "STEP": step.name(),
    }
    code = _DRIVER
    for key, value in fill.items():
        code = code.replace(f"@{key}@", str(value))
    return str(gen.dump()) + code


_POINTER = ctypes.c_void_p


@dataclass(frozen=True, eq=False)
class NativeChunk:
    """The loaded driver of one step (see the module docstring).

    Attributes
    ----------
    path : Path
        The shared library.
    n_state, n_p, steps : int
        Integrator state size, parameter count, steps per call (M).
    widths : tuple of int
        Width of each record group, in record order.
    n_record : int
        States covered by the extremes.
    """

    path: Path
    n_state: int
    n_p: int
    steps: int
    widths: tuple[int, ...]
    n_record: int
    _function: Callable[..., int] = field(repr=False)

    def __call__(
        self,
        runs: int,
        x0: np.ndarray,
        times: np.ndarray,
        p: np.ndarray,
        noise: np.ndarray,
        x_last: np.ndarray,
        records: Sequence[np.ndarray],
        extremes: np.ndarray | None,
        steps: int | None = None,
    ) -> None:
        """Run *runs* chunks side by side on contiguous float64 arrays (checked: the driver
        writes through raw pointers).

        Parameters
        ----------
        runs : int
            R.
        x0, times, p, noise : ndarray
            ``n_x·R``, ``M``, ``n_p·R`` and ``2·M·R`` numbers.
        x_last : ndarray
            ``n_x·R`` numbers, written.
        records : sequence of ndarray
            One per group, ``width·M·R`` numbers each, written.
        extremes : ndarray or None
            ``3·n_record·R`` numbers, written (None: not computed).
        steps : int, optional
            Steps to run, at most M (default M); the arrays keep the stride M.

        Raises
        ------
        ModelError
            An array is not contiguous float64 or smaller than the driver reads or writes,
            *steps* is not in 1..M, or the step failed.
        """
        r, k = self.check(runs, x0, times, p, noise, x_last, records, extremes, steps)
        pointers = self.pointers(len(records))
        for i, rec in enumerate(records):
            pointers[i] = rec.ctypes.data
        self.at(
            r,
            k,
            x0.ctypes.data,
            times.ctypes.data,
            p.ctypes.data,
            noise.ctypes.data,
            x_last.ctypes.data,
            pointers,
            None if extremes is None else extremes.ctypes.data,
        )

    def check(
        self,
        runs: int,
        x0: np.ndarray,
        times: np.ndarray,
        p: np.ndarray,
        noise: np.ndarray,
        x_last: np.ndarray,
        records: Sequence[np.ndarray],
        extremes: np.ndarray | None,
        steps: int | None = None,
    ) -> tuple[int, int]:
        """Check the arrays of :meth:`__call__` (a hot loop that calls :meth:`at` on offsets
        into arrays checked once calls this first).

        Parameters
        ----------
        runs, x0, times, p, noise, x_last, records, extremes, steps
            As for :meth:`__call__`.

        Returns
        -------
        (int, int)
            R and the steps to run.

        Raises
        ------
        ModelError
            An array is not contiguous float64 or smaller than the driver reads or writes,
            or *steps* is not in 1..M.
        """
        k = self.steps if steps is None else int(steps)
        m, r = self.steps, int(runs)
        if r < 1 or not 1 <= k <= m or len(records) != len(self.widths):
            raise ModelError(f"native chunk: runs={runs}, steps={steps}, {len(records)} records do not fit")
        need = [
            (x0, self.n_state * r),
            (times, k),
            (p, self.n_p * r),
            (noise, 2 * m * r),
            (x_last, self.n_state * r),
        ]
        need += [(rec, w * m * r) for rec, w in zip(records, self.widths)]
        if extremes is not None:
            need.append((extremes, 3 * self.n_record * r))
        for i, (a, size) in enumerate(need):
            if a.dtype != np.float64 or not a.flags.c_contiguous or a.size < size:
                raise ModelError(f"native chunk: array {i} must be contiguous float64 with >= {size} entries")
        return r, k

    @staticmethod
    def pointers(n: int) -> ctypes.Array[ctypes.c_void_p]:
        """An array of *n* record addresses for :meth:`at`.

        Parameters
        ----------
        n : int
            Record groups.

        Returns
        -------
        ctypes array
            Zero-filled, at least one element long.
        """
        return (_POINTER * max(1, n))()

    def at(
        self,
        runs: int,
        steps: int,
        x0: int,
        times: int,
        p: int,
        noise: int,
        x_last: int,
        records: ctypes.Array[ctypes.c_void_p],
        extremes: int | None,
    ) -> None:
        """:meth:`__call__` on raw addresses (a hot loop computes them by offsets once).

        Parameters
        ----------
        runs : int
            R.
        steps : int
            Steps to run (at most M; not checked).
        x0, times, p, noise, x_last : int
            Addresses of the arrays of :meth:`__call__`.
        records : ctypes array
            Addresses of the record groups (:meth:`pointers`).
        extremes : int or None
            Address of the extremes (None: not computed).

        Raises
        ------
        ModelError
            The step failed (its generated code returned an error).
        """
        flag = self._function(runs, steps, self.steps, x0, times, p, noise, x_last, records, extremes)
        if flag:
            raise ModelError(f"native chunk {self.path.name} failed (code {flag})")


def load_chunk(
    path: Path, n_state: int, n_p: int, groups: Sequence[ChunkGroup], n_record: int, steps: int
) -> NativeChunk:
    """Load a driver compiled from :func:`chunk_source`.

    Parameters
    ----------
    path : Path
        The shared library.
    n_state, n_p : int
        Sizes of the step's state and parameter inputs.
    groups : sequence of ChunkGroup
        Its record groups.
    n_record : int
        States covered by the extremes.
    steps : int
        Steps per call (M).

    Returns
    -------
    NativeChunk
        The loaded driver, called like the CasADi chunk it replaces.

    Raises
    ------
    OSError
        The library cannot be loaded.
    """
    fun = ctypes.CDLL(str(path)).dmeda_chunk
    fun.restype = ctypes.c_int
    fun.argtypes = [ctypes.c_int] * 3 + [_POINTER] * 5 + [ctypes.POINTER(_POINTER), _POINTER]
    return NativeChunk(
        path=path,
        n_state=int(n_state),
        n_p=int(n_p),
        steps=int(steps),
        widths=tuple(g.width for g in groups),
        n_record=int(n_record),
        _function=fun,
    )
