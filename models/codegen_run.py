"""Compile generated controller C (:mod:`.codegen_c`) and call it through :mod:`ctypes`.

:func:`load_c` compiles ``<prefix>.c`` (header inlined) with :data:`~.codegen_c.C_FLAGS`
plus two driver functions into a shared library and returns a :class:`CompiledController`:

``run(y, r)``
    ``<prefix>_step`` once per sample, the commands and the final state back (the check
    against the toolbox's own step);
``ns_per_call(n)``
    a timed loop of n calls made in C through a ``volatile`` function pointer (no inlining
    into the loop: the cost of a real call), measured with :func:`time.perf_counter` around
    the one ctypes call.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ModelError

from .codegen_c import C_FLAGS, CCode
from .compiled import compile_source

__all__ = ["CompiledController", "load_c"]

_DRIVER = """
typedef void (*{pfx}_step_fn)(void *, const {t} *, const {t} *, {t} *);

void {pfx}_drive(void *state, long n, const {t} *y, const {t} *r, {t} *u) {{
    long k;
    for (k = 0; k < n; ++k) {{
        {pfx}_step(state, y + k, r + k, u + k);
    }}
}}

double {pfx}_timed(void *state, long n, const {t} *y, const {t} *r) {{
    {pfx}_step_fn volatile step = {pfx}_step;
    double acc = 0.0;
    {t} u = 0;
    long k;
    for (k = 0; k < n; ++k) {{
        step(state, y + (k & 1023), r + (k & 1023), &u);
        acc += (double)u;
    }}
    return acc;
}}
"""


@dataclass(frozen=True, eq=False)
class CompiledController:
    """Generated controller code loaded with :mod:`ctypes` (:func:`load_c`).

    Attributes
    ----------
    code : CCode
        The source it was built from.
    library : ctypes.CDLL
        The loaded library.
    path : str
        Its file.
    """

    code: CCode
    library: Any
    path: str

    @property
    def dtype(self) -> type:
        """NumPy type of the interface (float64 or float32)."""
        return np.float32 if self.code.precision == "float" else np.float64

    def init(self) -> np.ndarray:
        """A state written by ``<prefix>_init``.

        Returns
        -------
        ndarray
        """
        size = int(getattr(self.library, f"{self.code.prefix}_state_size")())
        state = np.zeros(self.code.n_state, dtype=self.dtype)
        if size != state.nbytes:
            raise ModelError(f"{self.code.prefix}_state_size() = {size}, expected {state.nbytes} bytes")
        getattr(self.library, f"{self.code.prefix}_init")(state.ctypes.data)
        return state

    def run(self, y: Any, r: Any, state: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Call ``<prefix>_step`` once per sample.

        Parameters
        ----------
        y, r : array_like (K,)
            Measurements and set-points.
        state : array_like, optional
            Initial state (default :meth:`init`).

        Returns
        -------
        (ndarray, ndarray)
            Commands (K,) and the final state.
        """
        yv = np.ascontiguousarray(np.asarray(y, dtype=float).ravel(), dtype=self.dtype)
        rv = np.ascontiguousarray(np.asarray(r, dtype=float).ravel(), dtype=self.dtype)
        if yv.size != rv.size:
            raise ModelError(f"y and r need the same length, got {yv.size} and {rv.size}")
        st = self.init() if state is None else np.array(state, dtype=self.dtype).ravel()
        u = np.zeros(yv.size, dtype=self.dtype)
        drive = getattr(self.library, f"{self.code.prefix}_drive")
        drive(st.ctypes.data, ctypes.c_long(yv.size), yv.ctypes.data, rv.ctypes.data, u.ctypes.data)
        return u, st

    def ns_per_call(self, calls: int, repeats: int = 3) -> float:
        """Nanoseconds per ``<prefix>_step`` call: the minimum over *repeats* timed C loops.

        Parameters
        ----------
        calls : int
            Calls per loop.
        repeats : int
            Loops.

        Returns
        -------
        float
        """
        rng = np.random.default_rng(0)
        y = np.ascontiguousarray(rng.normal(0.0, 0.01, 1024), dtype=self.dtype)
        r = np.ones(1024, dtype=self.dtype)
        timed = getattr(self.library, f"{self.code.prefix}_timed")
        best = float("inf")
        for _ in range(max(1, int(repeats))):
            st = self.init()
            t0 = time.perf_counter()
            acc = timed(st.ctypes.data, ctypes.c_long(int(calls)), y.ctypes.data, r.ctypes.data)
            best = min(best, time.perf_counter() - t0)
            if not np.isfinite(acc):
                raise ModelError("the timed controller loop produced a non-finite command")
        return best / int(calls) * 1e9


def load_c(code: CCode, directory: str | os.PathLike[str]) -> CompiledController:
    """Compile *code* with :data:`~.codegen_c.C_FLAGS` (warnings are errors) and load it.

    Parameters
    ----------
    code : CCode
        From :func:`~.codegen_c.generate_c`.
    directory : path-like
        Where the library is built (and cached under a digest of the source).

    Returns
    -------
    CompiledController

    Raises
    ------
    ModelError
        No C compiler, or the code does not compile warning-free (the compiler's first line).
    """
    ctype = code.precision
    source = code.source.replace(f'#include "{code.prefix}.h"', code.header, 1)
    source += _DRIVER.format(pfx=code.prefix, t=ctype)
    digest = hashlib.sha256(source.encode()).hexdigest()
    built = compile_source(f"{code.prefix}_{ctype}", digest, lambda: source, C_FLAGS, directory)
    if isinstance(built, str):
        raise ModelError(f"generated C for {code.prefix!r} does not build: {built}")
    path = built[0]
    lib = ctypes.CDLL(str(path))
    ptr, pfx = ctypes.c_void_p, code.prefix
    getattr(lib, f"{pfx}_state_size").restype = ctypes.c_size_t
    getattr(lib, f"{pfx}_state_size").argtypes = []
    getattr(lib, f"{pfx}_init").argtypes = [ptr]
    getattr(lib, f"{pfx}_init").restype = None
    getattr(lib, f"{pfx}_drive").argtypes = [ptr, ctypes.c_long, ptr, ptr, ptr]
    getattr(lib, f"{pfx}_drive").restype = None
    getattr(lib, f"{pfx}_timed").argtypes = [ptr, ctypes.c_long, ptr, ptr]
    getattr(lib, f"{pfx}_timed").restype = ctypes.c_double
    return CompiledController(code, lib, str(path))
