"""Zero-copy evaluation of CasADi Functions on NumPy buffers.

Calling a ``casadi.Function`` with NumPy arguments converts every argument and result to
``DM`` — microseconds per call, which dominates hot loops (simulation chunks, the
co-simulation master's controller calls).  :func:`call_into` and :class:`BufferedFunction`
instead hand CasADi memory views of contiguous ``float64`` arrays through
``Function.buffer()``: no conversion, no allocation.

Arrays are read and written as column-major nonzeros: a dense ``(n, m)`` CasADi matrix is a
C-contiguous NumPy array of shape ``(m, n)`` (or any contiguous array of ``n·m`` doubles).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError

__all__ = ["call_into", "BufferedFunction", "point"]


def point(setter: Callable[..., Any], i: int, array: np.ndarray) -> None:
    """Point argument / result *i* of a ``Function.buffer()`` at the contiguous *array* (no copy).

    Parameters
    ----------
    setter : callable
        ``buffer.set_arg`` or ``buffer.set_res``.
    i : int
        Index of the argument or result.
    array : ndarray
        Contiguous float64 data (kept alive by the caller until the evaluation).
    """
    # CasADi's SWIG wrapper takes the buffer as (pointer, size) from one memoryview; its stub
    # declares both, so the call is typed loosely here, in this one place
    setter(i, memoryview(array))  # type: ignore[arg-type]


def call_into(fun: ca.Function, args: Sequence[np.ndarray], results: Sequence[np.ndarray]) -> None:
    """Evaluate *fun* reading *args* and writing *results* in place.

    Parameters
    ----------
    fun : casadi.Function
        The Function.
    args, results : sequence of ndarray
        Contiguous ``float64`` arrays with ``fun.nnz_in(i)`` / ``fun.nnz_out(i)`` entries.
    """
    buf, evaluate = fun.buffer()
    for i, a in enumerate(args):
        point(buf.set_arg, i, a)
    for i, r in enumerate(results):
        point(buf.set_res, i, r)
    evaluate()


class BufferedFunction:
    """A CasADi Function bound once to persistent argument and result arrays.

    Write the inputs into :attr:`args` (in place), call the object, read :attr:`res`.

    Parameters
    ----------
    fun : casadi.Function
        The Function.

    Attributes
    ----------
    args : list of ndarray
        One flat array per input (``fun.nnz_in(i)`` entries).
    res : list of ndarray
        One flat array per output.
    """

    def __init__(self, fun: ca.Function) -> None:
        self.function = fun
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self.res = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        self._buf, self._eval = fun.buffer()
        for i, a in enumerate(self.args):
            point(self._buf.set_arg, i, a)
        for i, r in enumerate(self.res):
            point(self._buf.set_res, i, r)

    def rebind(self, fun: ca.Function) -> None:
        """Evaluate *fun* from now on, on the same :attr:`args` and :attr:`res` arrays.

        Parameters
        ----------
        fun : casadi.Function
            A Function with the same input and output sizes.

        Raises
        ------
        ModelError
            Other sizes.
        """
        sizes = [fun.nnz_in(i) for i in range(fun.n_in())], [fun.nnz_out(i) for i in range(fun.n_out())]
        if sizes != ([a.size for a in self.args], [r.size for r in self.res]):
            raise ModelError(f"rebind: {fun.name()} has other input/output sizes than {self.function.name()}")
        buf, evaluate = fun.buffer()
        for i, a in enumerate(self.args):
            point(buf.set_arg, i, a)
        for i, r in enumerate(self.res):
            point(buf.set_res, i, r)
        self.function, self._buf, self._eval = fun, buf, evaluate

    def __call__(self) -> list[np.ndarray]:
        """Evaluate on the current :attr:`args`; returns :attr:`res`.

        Returns
        -------
        list of ndarray
            The output buffers, overwritten by the next call.
        """
        self._eval()
        return self.res
