"""The blocks of a co-simulation :class:`~dmeda_ctrl.fmu.system.System`.

- :class:`FMUBlock`: one FMU instance (FMI 2.0 / 3.0, ME or CS, scalar and array variables).
- :class:`NativeBlock`: a CasADi block ``f(x, u, t, p) -> (y, ẋ)`` — e.g. the toolbox's
  DME-DA controller cut out of a closed loop (:func:`controller_block`). Over a
  communication step its inputs are held and its states advance by one RK4 step (the
  toolbox's one RK4, built symbolically once into a fused ``step`` Function that also
  returns the outputs, so a communication step costs one CasADi call).
- :class:`SignalBlock`: outputs that are functions of time only (a disturbance profile),
  evaluated once over the whole time grid before the first step.

Each block declares its ports (:class:`Port`) and its direct feedthrough (which inputs an
output depends on without delay); the system uses these for its checks and its evaluation
order. At run time a block exposes the NumPy arrays its outputs live in and the arrays its
inputs are written to, so connections are plain array copies.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import FMUInputError, ModelError
from dmeda_ctrl.models.evaluate import BufferedFunction
from dmeda_ctrl.models.integrators import rk4_expr

from .adapter import FMUAdapter, FMUStop, ValueBuffer, VariableInfo, check_value
from .events import FMUPart, MEIntegrator
from .reader import FMUHandle, open_fmu

__all__ = ["Port", "Block", "FMUBlock", "NativeBlock", "SignalBlock", "controller_block"]


@dataclass(frozen=True)
class Port:
    """One input or output of a block.

    Attributes
    ----------
    name : str
    type : str
        ``Float64``, ``Int32``, ``Boolean``, ... (see :class:`~dmeda_ctrl.fmu.adapter.VariableInfo`).
    shape : tuple of int
        ``()`` for scalars.
    causality : str
        ``input``, ``output``, ``parameter``, ``local``, ...
    variability : str
    """

    name: str
    type: str = "Float64"
    shape: tuple[int, ...] = ()
    causality: str = "output"
    variability: str = "continuous"

    @property
    def size(self) -> int:
        """Number of scalar values."""
        return int(np.prod(self.shape)) if self.shape else 1


class Block:
    """Base class: ports, feedthrough and the run-time hooks the system calls.

    Parameters
    ----------
    name : str
        Instance name (``"plant"``, ``"ctrl"``).
    """

    kind = "block"

    def __init__(self, name: str) -> None:
        if not name or not name.replace("_", "a").isalnum() or name[0].isdigit():
            raise FMUInputError(f"instance name must be an identifier, got {name!r}")
        self.name = name
        self.variables: dict[str, Port] = {}
        self.stop_time: float | None = None

    # ---- description -------------------------------------------------------------------
    @property
    def inputs(self) -> list[str]:
        """Input names.

        Returns
        -------
        list of str
        """
        return [n for n, p in self.variables.items() if p.causality == "input"]

    @property
    def outputs(self) -> list[str]:
        """Output names.

        Returns
        -------
        list of str
        """
        return [n for n, p in self.variables.items() if p.causality == "output"]

    def depends(self, output: str) -> set[str]:
        """Inputs that *output* depends on without delay (direct feedthrough).

        Parameters
        ----------
        output : str
            Output name.

        Returns
        -------
        set of str
        """
        return set()

    @property
    def feedthrough(self) -> bool:
        """Whether any output depends directly on an input."""
        return any(self.depends(o) for o in self.outputs)

    # ---- run time ----------------------------------------------------------------------
    def prepare(
        self, t0: float, t_end: float, h: float, grid: np.ndarray, options: Mapping[str, Any]
    ) -> None:
        """Allocate buffers, instantiate, set parameters/start values, enter initialisation.

        Parameters
        ----------
        t0, t_end, h : float
            Start, stop and communication step [s].
        grid : ndarray
            Communication points.
        options : mapping
            System options (solver, tolerance, ...).
        """

    def output_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The array (and slice) holding output *name* at run time.

        Parameters
        ----------
        name : str
            Output name.

        Returns
        -------
        tuple
            ``(array, slice)``.
        """
        raise NotImplementedError

    def input_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The array (and slice) input *name* is written to at run time.

        Parameters
        ----------
        name : str
            Input name.

        Returns
        -------
        tuple
            ``(array, slice)``.
        """
        raise NotImplementedError

    def send(self) -> Callable[[int, float], None]:
        """A function ``f(k, t)`` pushing the written inputs to the block (after the copies).

        Returns
        -------
        callable
        """
        return _noop2

    def refresh(self) -> Callable[[int, float], None]:
        """A function ``f(k, t)`` updating the output arrays from the current inputs.

        Returns
        -------
        callable
        """
        return _noop2

    def advance(self) -> Callable[[int, float, float], None]:
        """A function ``f(k, t, h)`` advancing the block from *t* by *h* (outputs updated).

        Returns
        -------
        callable
        """
        return _noop3

    def finish_initialization(self) -> None:
        """Leave Initialization Mode (FMUs)."""

    def records(self) -> list[tuple[str, np.ndarray]]:
        """Arrays recorded at each communication point, by column prefix.

        Returns
        -------
        list of (str, ndarray)
        """
        return []

    def summary(self) -> dict[str, Any]:
        """Facts for the run summary.

        Returns
        -------
        dict
        """
        return {"kind": self.kind}

    def close(self) -> None:
        """Release resources (idempotent)."""


def _noop2(k: int, t: float) -> None:
    return None


def _noop3(k: int, t: float, h: float) -> None:
    return None


class FMUBlock(Block):
    """One FMU instance in a system.

    Parameters
    ----------
    name : str
        Instance name.
    path : path
        The ``.fmu`` file.
    interface : {"auto", "ME", "CS"}
        Interface to use (``auto`` prefers CS).
    handle : FMUHandle, optional
        An already opened FMU (then *path* is only used for messages).
    """

    kind = "fmu"

    def __init__(
        self, name: str, path: Any, interface: str = "auto", handle: FMUHandle | None = None
    ) -> None:
        super().__init__(name)
        self.handle = (
            handle
            if handle is not None
            else open_fmu(path, interface=interface.upper() if interface != "auto" else "auto")
        )
        self._own_handle = handle is None
        self.adapter = FMUAdapter(self.handle, name)
        self.info: dict[str, VariableInfo] = self.adapter.variables
        self.interface = self.handle.interface
        self.kind = f"fmu-{self.interface}"
        md = self.handle.model_description
        for v in self.info.values():
            self.variables[v.name] = Port(v.name, v.type, v.shape, v.causality, v.variability)
        self._deps, self.undeclared_dependencies = _output_dependencies(md, self.info)
        self.parameters: dict[str, Any] = {}
        self.starts: dict[str, Any] = {}
        self.integrator: MEIntegrator | None = None
        self.init_info: Any = None
        self._finished = False
        self._connected_inputs: list[str] = []
        exp = md.defaultExperiment
        self.default_step = float(exp.stepSize) if exp is not None and exp.stepSize else None

    def depends(self, output: str) -> set[str]:
        """Direct-feedthrough inputs of *output* (from the model structure).

        Parameters
        ----------
        output : str
            Output name.

        Returns
        -------
        set of str
        """
        return self._deps.get(output, set())

    def set_parameter(self, name: str, value: Any) -> None:
        """Set a parameter before initialisation (checked: causality, type, range).

        Parameters
        ----------
        name : str
            Parameter name.
        value : object
            Value (list for arrays).
        """
        v = self.info[name]
        what = f"parameter {self.name}.{name}"
        if v.causality == "structuralParameter":
            raise FMUInputError(f"{what}: structural parameters (array sizes) cannot be changed here")
        if v.causality != "parameter" or v.variability not in ("fixed", "tunable"):
            raise FMUInputError(
                f"{what}: not a parameter (causality {v.causality}, variability {v.variability})"
            )
        self.parameters[name] = check_value(v, value, what)

    def set_start(self, name: str, value: Any) -> None:
        """Set a start value before initialisation (only where FMI allows one).

        Parameters
        ----------
        name : str
            Variable name.
        value : object
            Value (list for arrays).
        """
        v = self.info[name]
        what = f"start value of {self.name}.{name}"
        if not v.settable_start:
            raise FMUInputError(
                f"{what}: cannot be set ({v.causality}, initial={v.initial or 'calculated'}); "
                "only inputs, parameters and variables with initial exact/approx have start values"
            )
        self.starts[name] = check_value(v, value, what)

    # ---- run time ----------------------------------------------------------------------
    def prepare(
        self, t0: float, t_end: float, h: float, grid: np.ndarray, options: Mapping[str, Any]
    ) -> None:
        """Instantiate, set parameters/start values, enter Initialization Mode, bind buffers.

        Parameters
        ----------
        t0, t_end, h : float
            Start, stop and communication step [s].
        grid : ndarray
            Communication points.
        options : mapping
            ``tolerance``, ``solver``, ``me_step``, ``event_tolerance``.
        """
        if self.adapter.instantiated or self._finished:
            self.adapter.close()  # a second run: a fresh instance of the same extracted FMU
            self.adapter = FMUAdapter(self.handle, self.name)
            self.integrator, self.init_info, self._finished = None, None, False
        fmu = self.adapter
        fmu.instantiate()
        values = {**self.parameters, **self.starts}
        if values:
            fmu.set_values(values)
        fmu.enter_initialization(t0, t_end, options.get("fmu_tolerance"))
        self._options = dict(options)
        self._t0, self._h = t0, h
        self._in = {n: b for b in fmu.buffers(self._connected_inputs) for n in b.offsets}
        out_names = [o for o in self.outputs if self.info[o].type not in ("Clock", "Binary")]
        self._out_bufs = fmu.buffers(out_names)
        self._out = {n: b for b in self._out_bufs for n in b.offsets}
        self._getters = [fmu.getter(b) for b in self._out_bufs]
        in_bufs = list({id(b): b for b in self._in.values()}.values())
        cont = [b for b in in_bufs if all(v.variability == "continuous" for v in b.variables)]
        self._setters = [fmu.setter(b) for b in in_bufs]
        self._discrete_inputs = self.interface == "ME" and len(cont) < len(in_bufs)
        for b in in_bufs:
            for v in b.variables:
                if v.start is not None:
                    b.view[b.offsets[v.name]] = v.start if isinstance(v.start, list) else [v.start]
        self._read()

    def connect_inputs(self, names: Sequence[str]) -> None:
        """Declare which inputs the system drives (before :meth:`prepare`).

        Parameters
        ----------
        names : sequence of str
            Connected input names.
        """
        self._connected_inputs = list(names)

    def _read(self) -> None:
        for g in self._getters:
            g()

    def finish_initialization(self) -> None:
        """Exit Initialization Mode (ME: initial event iteration, Continuous-Time Mode)."""
        for s in self._setters:
            s()
        info = self.adapter.exit_initialization()
        self.init_info = info
        self._finished = True
        if info is not None and info.terminate:
            raise FMUStop(
                f"{self.name} requested termination at initialisation", "terminate", self._t0, self.name
            )
        if self.interface == "ME" and self._options.get("coupling") != "stage":
            o = self._options
            self.integrator = MEIntegrator(
                FMUPart(self.adapter),
                self._t0,
                solver=o.get("solver", "rk4"),
                max_step=min(float(o.get("me_step") or self._h), self._h),
                tolerance=float(o.get("tolerance", 1e-6)),
                event_tolerance=float(o.get("event_tolerance", 1e-12)),
                next_event_time=info.next_time if info is not None else None,
                name=self.name,
            )
        self._read()

    def output_array(self, name: str) -> tuple[np.ndarray, slice]:
        """Output *name*'s value buffer view and slice.

        Parameters
        ----------
        name : str
            Output name.

        Returns
        -------
        tuple
        """
        b = self._out[name]
        return b.view, b.offsets[name]

    def input_array(self, name: str) -> tuple[np.ndarray, slice]:
        """Input *name*'s value buffer view and slice.

        Parameters
        ----------
        name : str
            Input name.

        Returns
        -------
        tuple
        """
        b = self._in[name]
        return b.view, b.offsets[name]

    def send(self) -> Callable[[int, float], None]:
        """Set the input buffers on the FMU (ME discrete inputs through an event).

        Returns
        -------
        callable
        """
        setters = self._setters
        if not setters:
            return _noop2
        if self._discrete_inputs and self._finished and self._options.get("coupling") != "stage":
            fmu = self.adapter

            def send_event(k: int, t: float) -> None:
                fmu.enter_event_mode()
                for s in setters:
                    s()
                info = fmu.event_iteration()
                if info.terminate:
                    raise FMUStop(
                        f"{self.name} requested termination at t = {t:.6g} s", "terminate", t, self.name
                    )
                fmu.enter_continuous_time_mode()
                integ = self.integrator
                if integ is not None:
                    integ.next_event_time = info.next_time
                    integ.inputs_changed()

            return send_event
        if len(setters) == 1:
            s0 = setters[0]
            integ = self.integrator
            if integ is None:
                return lambda k, t: s0()

            def send_one(k: int, t: float) -> None:
                s0()
                integ.inputs_changed()

            return send_one

        def send_all(k: int, t: float) -> None:
            for s in setters:
                s()
            if self.integrator is not None:
                self.integrator.inputs_changed()

        return send_all

    def refresh(self) -> Callable[[int, float], None]:
        """Read the outputs (after inputs were set: direct feedthrough).

        Returns
        -------
        callable
        """
        getters = self._getters

        def read(k: int, t: float) -> None:
            for g in getters:
                g()

        return read

    def advance(self) -> Callable[[int, float, float], None]:
        """``doStep`` (CS) or the master-side ME integration with events, then read the outputs.

        Returns
        -------
        callable
        """
        getters = self._getters
        if self.interface == "CS":
            do_step = self.adapter.do_step
            if len(getters) == 1:
                return self.adapter.cs_stepper(self._out_bufs[0])

            def step_cs(k: int, t: float, h: float) -> None:
                do_step(t, h)
                for g in getters:
                    g()

            return step_cs
        integ = self.integrator
        if integ is None:
            raise FMUInputError(f"{self.name}: not initialised")

        def step_me(k: int, t: float, h: float) -> None:
            integ.advance(t + h)
            for g in getters:
                g()

        return step_me

    def records(self) -> list[tuple[str, np.ndarray]]:
        """Output buffer views (one per type).

        Returns
        -------
        list of (str, ndarray)
        """
        return [(f"{self.name}:{i}", b.view) for i, b in enumerate(self._out_bufs)]

    def record_columns(self) -> list[tuple[str, ValueBuffer]]:
        """Output buffers with their variables, for naming recorded columns.

        Returns
        -------
        list of (str, ValueBuffer)
        """
        return [(f"{self.name}:{i}", b) for i, b in enumerate(self._out_bufs)]

    def summary(self) -> dict[str, Any]:
        """FMU facts and, for ME, the events handled.

        Returns
        -------
        dict
        """
        out: dict[str, Any] = {
            "kind": self.kind,
            "fmu": str(self.handle.path),
            "fmi_version": self.handle.fmi_version,
            "interface": self.interface,
            "messages": self.adapter.messages[-5:],
        }
        if self.undeclared_dependencies:
            out["outputs_without_declared_dependencies"] = list(self.undeclared_dependencies)
        if self.integrator is not None:
            out["events"] = dict(self.integrator.events)
            out["event_times"] = list(self.integrator.event_times[:1000])
            out["solver"] = self.integrator.solver
        return out

    def close(self) -> None:
        """Free the instance and (if opened here) remove the extraction folder."""
        self.adapter.close()
        if self._own_handle:
            self.handle.close()


def _output_dependencies(md: Any, info: Mapping[str, VariableInfo]) -> tuple[dict[str, set[str]], list[str]]:
    """Output -> inputs it depends on directly (FMI model structure), and the undeclared outputs.

    An output without a declared ``dependencies`` attribute may, by the standard, depend
    on every input. The master treats it as sampled (no direct feedthrough: its value
    after the last step is used, the usual zero-order-hold co-simulation) and lists it in
    the block summary, rather than refusing every feedback loop through such an FMU.
    """
    inputs = {n for n, v in info.items() if v.causality == "input"}
    deps: dict[str, set[str]] = {n: set() for n, v in info.items() if v.causality == "output"}
    declared: set[str] = set()
    for unknown in getattr(md, "outputs", None) or []:
        var = unknown.variable
        if var is None or var.name not in deps or unknown.dependencies is None:
            continue
        declared.add(var.name)
        deps[var.name] = {d.name for d in unknown.dependencies if d.name in inputs}
    undeclared = [n for n in deps if n not in declared and not info[n].is_state and inputs]
    return deps, undeclared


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
    discretization : {"rk4", "euler"}
        How the states advance over a communication step with the inputs held: one RK4
        step (the ODE with held inputs, accurately) or one forward-Euler step (the
        sampled-data controller a digital implementation runs).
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
        if discretization not in ("rk4", "euler"):
            raise ModelError(f"{name}: discretization must be rk4 or euler, got {discretization!r}")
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

    def depends(self, output: str) -> set[str]:
        """Inputs *output* depends on (from CasADi's Jacobian sparsity).

        Parameters
        ----------
        output : str
            Output name.

        Returns
        -------
        set of str
        """
        return self._deps.get(output, set())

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
        fn = BufferedFunction(
            self.function if self.stage else _fused_step(self.function, h, self.discretization)
        )
        self.stepper = fn
        fn.args[0][:] = self.x0
        fn.args[3][:] = self.p
        self.x, self.u, self.y = fn.args[0], fn.args[1], fn.res[0]
        self.xdot = fn.res[1]  # stage coupling: ẋ; zoh: the state after the RK4 step

    def output_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The stepper's output array and the slice of *name*.

        Parameters
        ----------
        name : str
            Output name.

        Returns
        -------
        tuple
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
        """
        i = self.input_names.index(name)
        return self.u, slice(i, i + 1)

    def refresh(self) -> Callable[[int, float], None]:
        """Evaluate outputs (and the RK4 step with the inputs now held).

        Returns
        -------
        callable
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
        """
        return [(f"{self.name}:y", self.y), (f"{self.name}:x", self.x)]

    def summary(self) -> dict[str, Any]:
        """Block facts.

        Returns
        -------
        dict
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
        """
        i = self.output_names.index(name)
        return self.y, slice(i, i + 1)

    def advance(self) -> Callable[[int, float, float], None]:
        """Nothing to do: consumers copy from the table row of each step.

        Returns
        -------
        callable
        """
        return _noop3

    def records(self) -> list[tuple[str, np.ndarray]]:
        """The signal values.

        Returns
        -------
        list of (str, ndarray)
        """
        return [(f"{self.name}:y", self.y)]


def controller_block(loop: Any, name: str = "ctrl", p: Any = None, x0: Any = None) -> NativeBlock:
    """The closed loop's controller (kinematic law, dynamic controller, ESO) as a native block.

    Inputs are the measured plant states ``x, y, theta, v, omega``; outputs the wheel torques
    ``tau_r, tau_l``; states the closed loop's states after the plant's (ESO, controller
    states); parameters the closed loop's parameter vector (named by its layout).

    Between communication points the controller states advance by forward Euler — the
    sampled-data controller a digital implementation runs. Measured on the circle
    reference at h = 1 ms against the continuous loop (CVODES): 2.0e-6 m position
    difference with Euler, 2.5e-4 m with an RK4 step on the held measurement (the ESO's
    high gains integrate the held innovation too far); both O(h).

    Parameters
    ----------
    loop : ClosedLoop
        Closed loop without actuation delay.
    name : str
        Instance name.
    p : array-like, optional
        Parameter vector (default ``loop.p0``).
    x0 : array-like, optional
        Closed-loop initial state (default ``loop.x0()``); entries after the plant's are used.

    Returns
    -------
    NativeBlock
    """
    from dmeda_ctrl.models.plant import PLANT_INPUTS, PLANT_STATES

    from .master import controller_function

    fun = controller_function(loop)
    n_plant = PLANT_STATES.size
    x_full = loop.x0() if x0 is None else np.asarray(x0, dtype=float).ravel()
    states = list(loop.state_names[n_plant : loop.n_core])
    adapted = _as_block_function(fun)
    return NativeBlock(
        name,
        adapted,
        inputs=PLANT_STATES.names,
        outputs=PLANT_INPUTS.names,
        states=states,
        parameters=loop.parameters.names,
        x0=x_full[n_plant : loop.n_core],
        p0=loop.p0 if p is None else p,
        discretization="euler",
    )


def _as_block_function(fun: ca.Function) -> ca.Function:
    """``(xc, meas, t, p) -> (tau, xc_dot)`` already has the block signature; name its ports."""
    ins = [ca.SX.sym(n, fun.sparsity_in(i)) for i, n in enumerate(("x", "u", "t", "p"))]
    outs = fun(*ins)
    return ca.Function(fun.name(), ins, list(outs), ["x", "u", "t", "p"], ["y", "xdot"])
