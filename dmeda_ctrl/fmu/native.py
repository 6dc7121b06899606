"""Native blocks of a co-simulation system: CasADi blocks and time signals.

- :class:`NativeBlock`: ``f(x, u, t, p) -> (y, ẋ)``; over a communication step its inputs
  are held and its states advance by one RK4 (or forward-Euler) step, built symbolically
  once into a fused ``step`` Function that also returns the outputs, so a communication
  step costs one CasADi call. Direct feedthrough comes from CasADi's Jacobian sparsity.
- :class:`SignalBlock`: outputs that are functions of time only, tabulated once over the
  time grid before the first step.

The toolbox's own controller as a native block is the robot's:
:func:`dmeda_ctrl.fmu.master.controller_block`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl._lazy import moved_names
from dmeda_ctrl.errors import FMUInputError, ModelError
from dmeda_ctrl.models.evaluate import BufferedFunction
from dmeda_ctrl.models.integrators import rk4_expr

from .block_base import Block, Port, _noop3
from .values import VariableInfo, check_value

__all__ = ["DISCRETIZATIONS", "NativeBlock", "SignalBlock"]

#: How a native block's states advance over a communication step (:class:`NativeBlock`).
DISCRETIZATIONS = ("rk4", "euler", "discrete")


class NativeBlock(Block):
    """A CasADi block ``f(x, u, t, p) -> (y, ẋ)`` in a system.

    Parameters
    ----------
    name : str
        Instance name.
    function : casadi.Function
        Four inputs (states, stacked inputs, time, parameters), two outputs (stacked
        outputs, state derivative).
    inputs, outputs : sequence of str
        Names of the scalar entries of ``u`` and ``y``.
    states : sequence of str
        Names of the entries of ``x`` (may be empty).
    parameters : sequence of str
        Names of the entries of ``p``.
    x0, p0 : array-like
        Initial states and parameter values.
    discretization : {"rk4", "euler", "discrete"}
        How the states advance over a communication step with the inputs held: one RK4
        step (the ODE with held inputs, accurately), one forward-Euler step (the
        sampled-data controller a digital implementation runs), or ``"discrete"``: the
        Function's second output is the next state itself, ``x_next = f(x, u, t, p)[1]``
        (a discrete-time block, e.g. :func:`~dmeda_ctrl.fmu.sampled_block.sampled_controller_block`;
        not in stage coupling).

    See Also
    --------
    dmeda_ctrl.fmu.system.System : Where blocks are connected and run.

    Examples
    --------
    The spring-mass ``ẍ = (F − 8x)/2`` released at x = 1 m, alone in a system:

    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> x, u, t, p = ca.SX.sym("x", 2), ca.SX.sym("F"), ca.SX.sym("t"), ca.SX.sym("p", 0)
    >>> spring = ca.Function("spring", [x, u, t, p], [x[0], ca.vertcat(x[1], (u - 8 * x[0]) / 2)])
    >>> plant = dc.NativeBlock("plant", spring, inputs=["F"], outputs=["x"], states=["x", "v"],
    ...                        x0=[1.0, 0.0])
    >>> with dc.System([plant], []) as system:
    ...     result = system.run(1.0, 0.01)
    >>> round(float(result.outputs["plant.x"][-1]), 6)    # cos(2 t) at t = 1 s
    -0.416147
    """

    kind = "native"

    def __init__(
        self,
        name: str,
        function: ca.Function,
        inputs: Sequence[str],
        outputs: Sequence[str],
        states: Sequence[str] = (),
        parameters: Sequence[str] = (),
        x0: Any = None,
        p0: Any = None,
        discretization: str = "rk4",
    ) -> None:
        super().__init__(name)
        if discretization not in DISCRETIZATIONS:
            raise ModelError(
                f"{name}: discretization must be {', '.join(DISCRETIZATIONS)}, got {discretization!r}"
            )
        self.discretization = discretization
        if function.n_in() != 4 or function.n_out() != 2:
            raise ModelError(f"{name}: a native block needs f(x, u, t, p) -> (y, xdot), got {function}")
        sizes = [function.nnz_in(i) for i in range(4)]
        if sizes[0] != len(states) or sizes[1] != len(inputs) or function.nnz_out(0) != len(outputs):
            raise ModelError(f"{name}: names do not match the Function's sizes {sizes}/{function.nnz_out(0)}")
        if sizes[3] != len(parameters):
            raise ModelError(f"{name}: {sizes[3]} parameters, {len(parameters)} names")
        self.function = function
        self.state_names, self.parameter_names = tuple(states), tuple(parameters)
        self.input_names, self.output_names = tuple(inputs), tuple(outputs)
        for n in inputs:
            self.variables[n] = Port(n, causality="input")
        for n in outputs:
            self.variables[n] = Port(n, causality="output")
        for n in parameters:
            self.variables[n] = Port(n, causality="parameter", variability="tunable")
        for n in states:
            self.variables.setdefault(n, Port(n, causality="local"))
        self.x0 = np.zeros(len(states)) if x0 is None else np.asarray(x0, dtype=float).ravel().copy()
        self.p = np.zeros(len(parameters)) if p0 is None else np.asarray(p0, dtype=float).ravel().copy()
        if self.x0.size != len(states) or self.p.size != len(parameters):
            raise ModelError(f"{name}: x0 needs {len(states)} and p {len(parameters)} values")
        self._deps = _casadi_dependencies(function, self.input_names, self.output_names)

    def set_parameter(self, name: str, value: Any) -> None:
        """Set parameter *name*.

        Parameters
        ----------
        name : str
            Parameter name.
        value : float
            Value (finite).
        """
        self.p[self.parameter_names.index(name)] = check_value(
            _float_var(name, "parameter"), value, f"parameter {self.name}.{name}"
        )

    def set_start(self, name: str, value: Any) -> None:
        """Set the initial value of state *name*.

        Parameters
        ----------
        name : str
            State name.
        value : float
            Value (finite).
        """
        if name not in self.state_names:
            raise FMUInputError(f"start value of {self.name}.{name}: not a state of the native block")
        self.x0[self.state_names.index(name)] = check_value(
            _float_var(name, "local"), value, f"start value of {self.name}.{name}"
        )

    def prepare(
        self, t0: float, t_end: float, h: float, grid: np.ndarray, options: Mapping[str, Any]
    ) -> None:
        """Build the fused RK4 step for the communication step *h* and bind its buffers.

        Parameters
        ----------
        t0, t_end, h : float
            Start, stop and communication step [s].
        grid : ndarray
            Communication points.
        options : mapping
            Unused.
        """
        self.stage = options.get("coupling") == "stage"
        if self.stage and self.discretization == "discrete":
            raise FMUInputError(
                f"{self.name}: a discrete block advances once per communication step; "
                "stage coupling integrates every block at the RK4 stages (use coupling 'zoh')"
            )
        fn = BufferedFunction(
            self.function if self.stage else _fused_step(self.function, h, self.discretization)
        )
        self.stepper = fn
        fn.args[0][:] = self.x0
        fn.args[3][:] = self.p
        self.x, self.u, self.y = fn.args[0], fn.args[1], fn.res[0]
        self.xdot = fn.res[1]  # stage coupling: ẋ; zoh: the state after the RK4 step
        # the outputs at the start: a block without feedthrough is never refreshed before its
        # first step, so y(x0) would otherwise be recorded and sent as 0 at t0 (a feedthrough
        # block is evaluated again with its inputs by the initial exchange)
        fn.args[2][0] = t0
        fn()

    def last_step(self, h: float) -> None:
        """Take the coming (last) communication steps with the length *h*: rebuild the fused step.

        Parameters
        ----------
        h : float
            The shortened step [s].
        """
        if not self.stage:
            self.stepper.rebind(_fused_step(self.function, h, self.discretization))

    def output_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The stepper's output array and the slice of *name*.

        Parameters
        ----------
        name : str
            Output name.

        Returns
        -------
        tuple
            ``(array, slice)``: the values of *name* are ``array[slice]``, read in place by
            the master.
        """
        i = self.output_names.index(name)
        return self.y, slice(i, i + 1)

    def input_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The stepper's input array and the slice of *name*.

        Parameters
        ----------
        name : str
            Input name.

        Returns
        -------
        tuple
            ``(array, slice)``: the master writes the values of *name* into
            ``array[slice]``.
        """
        i = self.input_names.index(name)
        return self.u, slice(i, i + 1)

    def refresh(self) -> Callable[[int, float], None]:
        """Evaluate outputs (and the RK4 step with the inputs now held).

        Returns
        -------
        callable
            ``f(k, t)``, called by the master once the inputs of step k are set.
        """
        tbuf, call = self.stepper.args[2], self.stepper

        def evaluate(k: int, t: float) -> None:
            tbuf[0] = t
            call()

        return evaluate

    def advance(self) -> Callable[[int, float, float], None]:
        """Take the RK4 step computed with the held inputs.

        Returns
        -------
        callable
            ``f(k, t, h)``, called by the master to move the block from *t* to *t + h*.
        """
        if self.stage:
            raise FMUInputError(f"{self.name}: a native block in stage coupling is advanced by the system")
        x, x_next, tbuf, call = self.x, self.stepper.res[1], self.stepper.args[2], self.stepper

        def step(k: int, t: float, h: float) -> None:
            tbuf[0] = t
            call()
            x[:] = x_next
            tbuf[0] = t + h
            call()

        if not self.feedthrough:
            return step

        def step_ft(k: int, t: float, h: float) -> None:
            x[:] = x_next  # computed by refresh at (x_k, u_k, t_k)

        return step_ft

    def records(self) -> list[tuple[str, np.ndarray]]:
        """Outputs and states.

        Returns
        -------
        list of (str, ndarray)
            Column prefix and array of the outputs and of the states, copied into the result
            at each communication point.
        """
        return [(f"{self.name}:y", self.y), (f"{self.name}:x", self.x)]

    def summary(self) -> dict[str, Any]:
        """Block facts.

        Returns
        -------
        dict
            JSON-ready: kind, state/input/output counts and the discretisation.
        """
        return {"kind": self.kind, "function": self.function.name(), "states": list(self.state_names)}


def _float_var(name: str, causality: str) -> VariableInfo:
    return VariableInfo(name, 0, "Float64", causality, "tunable", None, (), None, None, None)


def _fused_step(f: ca.Function, h: float, discretization: str = "rk4") -> ca.Function:
    """``step(x, u, t, p) -> (y(x, u, t), x_next)``: outputs and one RK4 (or Euler) step with u held."""
    x, u = ca.SX.sym("x", f.nnz_in(0)), ca.SX.sym("u", f.nnz_in(1))
    t, p = ca.SX.sym("t"), ca.SX.sym("p", f.nnz_in(3))
    y, _ = f(x, u, t, p)

    def rate(xx: Any, tt: Any) -> Any:
        return f(xx, u, tt, p)[1]

    if not f.nnz_in(0):
        x_next = x
    elif discretization == "discrete":
        x_next = f(x, u, t, p)[1]
    elif discretization == "euler":
        x_next = x + h * rate(x, t)
    else:
        x_next = rk4_expr(rate, x, t, h)
    return ca.Function(
        f"{f.name()}_step", [x, u, t, p], [y, x_next], ["x", "u", "t", "p"], ["y", "x_next"], {"cse": True}
    )


def _casadi_dependencies(
    f: ca.Function, inputs: Sequence[str], outputs: Sequence[str]
) -> dict[str, set[str]]:
    x, u = ca.SX.sym("x", f.nnz_in(0)), ca.SX.sym("u", f.nnz_in(1))
    t, p = ca.SX.sym("t"), ca.SX.sym("p", f.nnz_in(3))
    y, _ = f(x, u, t, p)
    sp = ca.jacobian(y, u).sparsity()
    rows, cols = sp.get_triplet()
    out: dict[str, set[str]] = {o: set() for o in outputs}
    for r, c in zip(rows, cols):
        out[outputs[r]].add(inputs[c])
    return out


class SignalBlock(Block):
    """Outputs that are functions of time only, tabulated once over the time grid.

    Parameters
    ----------
    name : str
        Instance name.
    outputs : sequence of str
        Output names.
    sample : callable
        ``sample(times) -> array (len(times), len(outputs))``.
    """

    kind = "signal"

    def __init__(self, name: str, outputs: Sequence[str], sample: Callable[[np.ndarray], np.ndarray]) -> None:
        super().__init__(name)
        self.output_names = tuple(outputs)
        self.sample = sample
        for n in outputs:
            self.variables[n] = Port(n, causality="output")

    def prepare(
        self, t0: float, t_end: float, h: float, grid: np.ndarray, options: Mapping[str, Any]
    ) -> None:
        """Tabulate the outputs over the communication points.

        Parameters
        ----------
        t0, t_end, h : float
            Start, stop and communication step [s].
        grid : ndarray
            Communication points.
        options : mapping
            Unused.
        """
        table = np.asarray(self.sample(grid), dtype=float).reshape(grid.size, len(self.output_names))
        if not np.all(np.isfinite(table)):
            raise FMUInputError(f"{self.name}: the signal has non-finite values on the time grid")
        self.table = np.ascontiguousarray(table)
        self.y = self.table[0].copy()

    def output_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The current row and the slice of *name*.

        Parameters
        ----------
        name : str
            Output name.

        Returns
        -------
        tuple
            ``(row, slice)``: the values of *name* at the current step are ``row[slice]``.
        """
        i = self.output_names.index(name)
        return self.y, slice(i, i + 1)

    def advance(self) -> Callable[[int, float, float], None]:
        """Nothing to do: consumers copy from the table row of each step.

        Returns
        -------
        callable
            ``f(k, t, h)`` that does nothing (the table is indexed by step).
        """
        return _noop3

    def records(self) -> list[tuple[str, np.ndarray]]:
        """The signal values.

        Returns
        -------
        list of (str, ndarray)
            Column prefix and array of the tabulated signal values.
        """
        return [(f"{self.name}:y", self.y)]


#: Names that moved to the robot's co-simulation module :mod:`.master` (importable from here
#: for one more release).
__getattr__ = moved_names(__name__, {"controller_block": "dmeda_ctrl.fmu.master"})
