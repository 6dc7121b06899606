"""The Jacobian of a torn algebraic loop from the blocks' own derivatives (forward mode).

Where every block of a loop can say how its outputs move with its inputs — an FMU declaring
directional derivatives (FMI 2 ``providesDirectionalDerivative``, FMI 3
``providesDirectionalDerivatives``: ``fmi2/3GetDirectionalDerivative``), a native
CasADi block (its symbolic Jacobian ``∂y/∂u``) — the derivative of the loop's map
``g(x)`` is propagated through the evaluation order instead of being approximated by
finite differences: the tearing variables are seeded with the identity, each block maps the
derivatives arriving at its Real inputs to those of its Real outputs, and ``g'(x)`` is read
at the torn connections' sources. Values from outside the loop do not depend on ``x``.
:class:`~dmeda_ctrl.fmu.algebraic.LoopSolver` uses it (one evaluation and one directional
derivative per block and tearing variable, no perturbed evaluations) when
:func:`chain_jacobian` returns one, finite differences otherwise.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping, Sequence
from typing import Any
from xml.etree import ElementTree

import casadi as ca
import numpy as np

from .block_base import Block
from .blocks import FMUBlock
from .native import NativeBlock

__all__ = ["ChainJacobian", "chain_jacobian"]

_REAL = ("Float64", "Float32")


class _Ports:
    """A block's Real input and output arrays as one input and one output vector."""

    def __init__(self, inputs: list[np.ndarray], outputs: list[np.ndarray]) -> None:
        self.inputs, self.outputs = inputs, outputs
        self.in_base = _bases(inputs)
        self.out_base = _bases(outputs)
        self.n_in = sum(a.size for a in inputs)
        self.n_out = sum(a.size for a in outputs)

    def rows(self, arr: np.ndarray, sl: slice, output: bool) -> np.ndarray | None:
        """Positions of ``arr[sl]`` in the vector (None: not a Real port of the block)."""
        base = (self.out_base if output else self.in_base).get(id(arr))
        if base is None:
            return None
        return base + np.arange(arr.size)[sl]


def _bases(arrays: list[np.ndarray]) -> dict[int, int]:
    out, pos = {}, 0
    for a in arrays:
        out[id(a)] = pos
        pos += a.size
    return out


class _FMUDerivative:
    """``fmi2/3GetDirectionalDerivative`` of the FMU's Real outputs with respect to its Real inputs."""

    def __init__(self, block: FMUBlock, fn: Any) -> None:
        self._fn, self._fmi3 = fn, block.adapter.fmi3
        ins, outs = block.exchange_buffers()
        self.ins = [b for b in ins if b.type in _REAL]
        self.outs = [b for b in outs if b.type in _REAL]
        self.ports = _Ports([b.view for b in self.ins], [b.view for b in self.outs])
        known = [v for b in self.ins for v in b.vr[: b.n_vr]]
        unknown = [v for b in self.outs for v in b.vr[: b.n_vr]]
        self._known = (ctypes.c_uint32 * max(len(known), 1))(*known)
        self._unknown = (ctypes.c_uint32 * max(len(unknown), 1))(*unknown)
        self._nk, self._nu = len(known), len(unknown)
        # values (FMI 3 arrays: more values than value references)
        self._n_seed, self._n_sens = self.ports.n_in, self.ports.n_out
        self._seed = (ctypes.c_double * max(self._n_seed, 1))()
        self._out = (ctypes.c_double * max(self._n_sens, 1))()
        self.block = block

    def apply(self, seeds: np.ndarray) -> np.ndarray:
        adapter, fn = self.block.adapter, self._fn
        out = np.zeros((self._n_sens, seeds.shape[1]))
        seed = np.ctypeslib.as_array(self._seed)[: self._n_seed]
        res = np.ctypeslib.as_array(self._out)[: self._n_sens]
        known, unknown = (self._known, self._nk), (self._unknown, self._nu)
        for j in range(seeds.shape[1]):
            seed[:] = seeds[:, j]
            if self._fmi3:
                status = fn(adapter._c, *unknown, *known, self._seed, self._n_seed, self._out, self._n_sens)
            else:
                status = fn(adapter._c, *unknown, *known, self._seed, self._out)
            adapter._check(status, "GetDirectionalDerivative")
            out[:, j] = res
        return out


class _NativeDerivative:
    """The symbolic ``∂y/∂u`` of a native block, evaluated at its current x, u, t, p."""

    def __init__(self, block: NativeBlock) -> None:
        f = block.function
        args = [ca.MX.sym(f"a{i}", f.sparsity_in(i)) for i in range(f.n_in())]
        self._jac = ca.Function(f"{f.name()}_dydu", args, [ca.jacobian(f(*args)[0], args[1])])
        self.block = block
        self.ports = _Ports([block.u], [block.y])

    def apply(self, seeds: np.ndarray) -> np.ndarray:
        b = self.block
        jac = np.asarray(self._jac(b.x, b.u, b.stepper.args[2], b.stepper.args[3]), dtype=float)
        return jac.reshape(self.ports.n_out, self.ports.n_in) @ seeds


def _derivative(block: Block) -> _FMUDerivative | _NativeDerivative | None:
    if isinstance(block, NativeBlock):
        return _NativeDerivative(block)
    if isinstance(block, FMUBlock):
        lib, fmi3 = block.adapter._lib, block.adapter.fmi3
        name = "fmi3GetDirectionalDerivative" if fmi3 else "fmi2GetDirectionalDerivative"
        fn = None if lib is None else lib.functions.get(name)
        if fn is not None and _provides(block):
            return _FMUDerivative(block, fn)
    return None


def _provides(block: FMUBlock) -> bool:
    """Whether the FMU declares directional derivatives for the interface in use."""
    md = block.handle.model_description
    part = md.coSimulation if block.interface == "CS" else md.modelExchange
    if part is None:
        return False
    if not block.adapter.fmi3:
        return bool(part.providesDirectionalDerivative)
    # FMPy does not read FMI 3's providesDirectionalDerivatives: the attribute itself
    tag = "CoSimulation" if block.interface == "CS" else "ModelExchange"
    root = ElementTree.parse(block.handle.directory / "modelDescription.xml").getroot()
    element = root.find(tag)
    return element is not None and element.get("providesDirectionalDerivatives") in ("true", "1")


class ChainJacobian:
    """``g'(x)`` of a torn loop by the chain rule through its evaluation order.

    Parameters
    ----------
    derivatives : list
        Per block of the loop in evaluation order: its derivative map.
    links : list
        Per block: ``(target rows, source block index or -1 for a tearing variable, source
        rows or the columns of x)`` for the Real connections into it from the loop.
    outputs : list
        Per torn connection: ``(source block index, source rows)``.
    n : int
        Number of tearing variables.
    """

    def __init__(
        self, derivatives: list[Any], links: list[list[tuple[Any, ...]]], outputs: list[Any], n: int
    ):
        self.derivatives, self.links, self.outputs, self.n = derivatives, links, outputs, n

    def __call__(self) -> np.ndarray:
        """``dg/dx`` at the blocks' current values (evaluate the loop at x first).

        Returns
        -------
        ndarray
            ``(n, n)``.
        """
        eye = np.eye(self.n)
        d_out: list[np.ndarray] = []
        for deriv, links in zip(self.derivatives, self.links):
            seeds = np.zeros((deriv.ports.n_in, self.n))
            for rows, src, src_rows in links:
                seeds[rows] = eye[src_rows] if src < 0 else d_out[src][src_rows]
            d_out.append(deriv.apply(seeds))
        return np.vstack([d_out[i][rows] for i, rows in self.outputs]) if self.outputs else np.zeros((0, 0))


def chain_jacobian(
    order: Sequence[Block],
    rest: Sequence[Any],
    torn: Sequence[Any],
    slices: Sequence[slice],
    by_name: Mapping[str, Block],
) -> ChainJacobian | None:
    """The :class:`ChainJacobian` of a loop, or None when a block cannot give its derivatives.

    Parameters
    ----------
    order : sequence of Block
        The loop's blocks in evaluation order.
    rest : sequence of Connection
        The connections without the torn ones.
    torn : sequence of Connection
        The torn connections (their targets are the tearing variables).
    slices : sequence of slice
        Per torn connection: its components in x.
    by_name : mapping
        Instance name -> block.

    Returns
    -------
    ChainJacobian or None
        Callable giving the loop's ``dg/dx`` (n, n) by directional derivatives, n the total size
        of *slices*; None when a block of *order* has no directional derivatives (an FMU that
        does not provide them) or a torn connection's source is not a Real output (the caller
        then uses finite differences).
    """
    derivs = [_derivative(b) for b in order]
    if any(d is None for d in derivs):
        return None
    index = {b.name: i for i, b in enumerate(order)}
    links: list[list[tuple[Any, ...]]] = [[] for _ in order]
    cols = dict(zip((c.target for c in torn), slices))
    for c in [*rest, *torn]:
        (si, sv), (ti, tv) = c.source.split(".", 1), c.target.split(".", 1)
        if ti not in index or (c.target not in cols and si not in index):
            continue  # a value from outside the loop: constant in x
        rows = derivs[index[ti]].ports.rows(*by_name[ti].input_array(tv), output=False)  # type: ignore[union-attr]
        if rows is None:
            continue  # not a Real input: no derivative flows through it
        if c.target in cols:
            links[index[ti]].append((rows, -1, np.arange(cols[c.target].start, cols[c.target].stop)))
            continue
        if index[si] >= index[ti]:
            # a source evaluated at or after its target: an input without feedthrough (the
            # order puts a feedthrough input's source first) that holds the previous
            # evaluation's value, constant in x within g(x)
            continue
        src_rows = derivs[index[si]].ports.rows(*by_name[si].output_array(sv), output=True)  # type: ignore[union-attr]
        if src_rows is not None:
            links[index[ti]].append((rows, index[si], src_rows))
    outputs = []
    for c in torn:
        si, sv = c.source.split(".", 1)
        src_rows = derivs[index[si]].ports.rows(*by_name[si].output_array(sv), output=True)  # type: ignore[union-attr]
        if src_rows is None:
            return None
        outputs.append((index[si], src_rows))
    return ChainJacobian(derivs, links, outputs, sum(s.stop - s.start for s in slices))
