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

from dmeda_ctrl.errors import CodegenError, ModelError

from .codegen_c import C_FLAGS, CCode, emulate
from .compiled import compile_source
from .discrete_control import run_step

__all__ = [
    "CompiledController",
    "load_c",
    "Verification",
    "verify_c",
    "ulp_distance",
    "excitation",
    "FLOAT_BOUND",
]

_DRIVER = """
typedef void (*{pfx}_step_fn)(void *, const {t} *, const {t} *, {t} *);

void {pfx}_drive(void *state, long n, const {t} *y, const {t} *r, {t} *u) {{
    long k;
    for (k = 0; k < n; ++k) {{
        {pfx}_step(state, y + k * {up}_NY, r + k * {up}_NR, u + k * {up}_NU);
    }}
}}

double {pfx}_timed(void *state, long n, const {t} *y, const {t} *r) {{
    {pfx}_step_fn volatile step = {pfx}_step;
    double acc = 0.0;
    {t} u[{up}_NU] = {{0}};
    long k;
    for (k = 0; k < n; ++k) {{
        step(state, y + (k & 1023) * {up}_NY, r + (k & 1023) * {up}_NR, u);
        acc += (double)u[0];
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
    def dtype(self) -> Any:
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
            raise CodegenError(f"{self.code.prefix}_state_size() = {size}, expected {state.nbytes} bytes")
        getattr(self.library, f"{self.code.prefix}_init")(state.ctypes.data)
        return state

    def run(self, y: Any, r: Any, state: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Call ``<prefix>_step`` once per sample.

        Parameters
        ----------
        y, r : array_like (K,) or (K, n)
            Measurements and set-points, one row per sample.
        state : array_like, optional
            Initial state (default :meth:`init`).

        Returns
        -------
        (ndarray, ndarray)
            Commands (K,) for one command, else (K, n_u), and the final state.
        """
        c = self.code
        yv = np.ascontiguousarray(np.asarray(y, dtype=float).reshape(-1, c.ny), dtype=self.dtype)
        rv = np.ascontiguousarray(np.asarray(r, dtype=float).reshape(-1, c.nr), dtype=self.dtype)
        if yv.shape[0] != rv.shape[0]:
            raise ModelError(f"y and r need the same number of samples, got {yv.shape[0]} and {rv.shape[0]}")
        st = self.init() if state is None else np.array(state, dtype=self.dtype).ravel()
        u = np.zeros((yv.shape[0], c.nu), dtype=self.dtype)
        drive = getattr(self.library, f"{c.prefix}_drive")
        drive(st.ctypes.data, ctypes.c_long(yv.shape[0]), yv.ctypes.data, rv.ctypes.data, u.ctypes.data)
        return (u.ravel() if c.nu == 1 else u), st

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
        y_, r_ = excitation(1024, self.code.ny, self.code.nr)
        y = np.ascontiguousarray(y_, dtype=self.dtype)
        r = np.ascontiguousarray(r_, dtype=self.dtype)
        timed = getattr(self.library, f"{self.code.prefix}_timed")
        best = float("inf")
        for _ in range(max(1, int(repeats))):
            st = self.init()
            t0 = time.perf_counter()
            acc = timed(st.ctypes.data, ctypes.c_long(int(calls)), y.ctypes.data, r.ctypes.data)
            best = min(best, time.perf_counter() - t0)
            if not np.isfinite(acc):
                raise CodegenError("the timed controller loop produced a non-finite command")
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
    CodegenError
        No C compiler, or the code does not compile warning-free (the compiler's first line).
    """
    ctype = code.precision
    source = code.source.replace(f'#include "{code.prefix}.h"', code.header, 1)
    source += _DRIVER.format(pfx=code.prefix, up=code.prefix.upper(), t=ctype)
    digest = hashlib.sha256(source.encode()).hexdigest()
    built = compile_source(f"{code.prefix}_{ctype}", digest, lambda: source, C_FLAGS, directory)
    if isinstance(built, str):
        raise CodegenError(f"generated C for {code.prefix!r} does not build: {built}")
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


#: Documented bound of the float code against the double design over the verification run:
#: ``max |u_float − u_double| ≤ FLOAT_BOUND · max |u_double|`` (measured ≤ 1e-5 on the
#: examples at ω_o·T ≥ 0.02; single precision loses accuracy as ω_o·T shrinks).
FLOAT_BOUND = 1e-4


@dataclass(frozen=True)
class Verification:
    """The generated code against the toolbox's own step (:func:`verify_c`).

    Attributes
    ----------
    steps : int
        Samples compared.
    precision : str
        ``"double"`` or ``"float"``.
    bitwise : bool or None
        The C equals its reference bit for bit: the CasADi step (double) or the float32
        emulation of the same instructions (float; None when the code calls libm, whose
        float functions have no exact reference here: the bound alone applies).
    max_ulp : float or None
        Largest distance to that reference in units in the last place.
    max_abs_error : float
        Largest ``|u_C − u_design|`` against the double design.
    relative_error : float
        ``max_abs_error / max |u_design|``.
    bound : float or None
        The bound *relative_error* must meet (float: :data:`FLOAT_BOUND`; double: 0 ulp).
    """

    steps: int
    precision: str
    bitwise: bool | None
    max_ulp: float | None
    max_abs_error: float
    relative_error: float
    bound: float | None

    @property
    def passed(self) -> bool:
        """Double: bitwise; float: bitwise to the emulation (if any) and within :attr:`bound`."""
        if self.precision == "double":
            return bool(self.bitwise)
        return self.bitwise is not False and self.relative_error <= float(self.bound or 0.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON form.

        Returns
        -------
        dict
        """
        return {
            "steps": self.steps,
            "precision": self.precision,
            "bitwise": self.bitwise,
            "max_ulp": self.max_ulp,
            "max_abs_error": self.max_abs_error,
            "relative_error": self.relative_error,
            "bound": self.bound,
            "passed": self.passed,
        }


def _ordered(x: np.ndarray) -> np.ndarray:
    bits = x.view(np.int64 if x.dtype == np.float64 else np.int32).astype(np.int64)
    low = np.int64(-(2**63)) if x.dtype == np.float64 else np.int64(-(2**31))
    return np.where(bits < 0, low - bits, bits)


def ulp_distance(a: Any, b: Any) -> np.ndarray:
    """Distance of two float arrays of one precision in units in the last place.

    Parameters
    ----------
    a, b : ndarray
        float64 or float32 arrays of one shape and type.

    Returns
    -------
    ndarray of float
    """
    x, y = np.asarray(a), np.asarray(b)
    gap = _ordered(x).astype(object) - _ordered(y).astype(object)  # exact integers, no overflow
    return np.abs(gap).astype(float)


def excitation(steps: int, ny: int = 1, nr: int = 1, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The verification signals: random-walk measurements and square-wave set-points.

    Parameters
    ----------
    steps : int
        Samples.
    ny, nr : int
        Widths of y and r (one column per entry; r's columns are square waves of
        different periods and levels).
    seed : int
        Seed of the random walk.

    Returns
    -------
    (ndarray, ndarray)
        y and r: (steps,) for width 1, else (steps, width).
    """
    rng = np.random.default_rng(seed)
    k = np.arange(int(steps))
    y = np.cumsum(rng.normal(0.0, 0.01, (k.size, ny)), axis=0)
    r = np.column_stack([np.where(k % (3000 + 500 * j) < 1500, 1.0 + 0.1 * j, -0.5) for j in range(nr)])
    return (y[:, 0] if ny == 1 else y), (r[:, 0] if nr == 1 else r)


def verify_c(
    controller: Any, compiled: CompiledController, steps: int = 10_000, seed: int = 0
) -> Verification:
    """Run the compiled code and the toolbox's step on the same signals and compare.

    Parameters
    ----------
    controller : DiscreteController or DiscreteDmeDa
        The design the code was generated from (its ``ctrl_step`` and ``initial_state``).
    compiled : CompiledController
        From :func:`load_c`.
    steps : int
        Samples (:func:`excitation`).
    seed : int
        Seed of the measurement.

    Returns
    -------
    Verification
    """
    c = compiled.code
    y, r = excitation(steps, c.ny, c.nr, seed)
    u_design, _ = run_step(controller.ctrl_step, controller.initial_state, y, r)
    u_c, _ = compiled.run(y, r)
    u_c = u_c.reshape(u_design.shape)
    exact: bool | None = None
    max_ulp: float | None = None
    bound: float | None = FLOAT_BOUND if c.precision == "float" else 0.0
    if c.precision == "double" or not c.libm:
        if c.precision == "float":
            ys, rs = np.reshape(y, (steps, -1)), np.reshape(r, (steps, -1))
            reference = emulate(controller.ctrl_step, [controller.initial_state, ys, rs], np.float32, steps)[
                0
            ]
        else:
            reference = u_design
        ref = reference.astype(u_c.dtype).reshape(u_c.shape)
        exact, max_ulp = bool(np.array_equal(u_c, ref)), float(np.max(ulp_distance(u_c, ref)))
    err = np.abs(u_c.astype(float) - u_design)
    scale = float(np.max(np.abs(u_design))) or 1.0
    return Verification(
        steps=int(steps),
        precision=c.precision,
        bitwise=exact,
        max_ulp=max_ulp,
        max_abs_error=float(np.max(err)),
        relative_error=float(np.max(err)) / scale,
        bound=bound,
    )
