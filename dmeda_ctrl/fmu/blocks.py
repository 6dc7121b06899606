"""The blocks of a co-simulation :class:`~dmeda_ctrl.fmu.system.System`.

- :class:`FMUBlock`: one FMU instance (FMI 2.0 / 3.0, ME or CS, scalar and array variables).
- :class:`~dmeda_ctrl.fmu.native.NativeBlock` (:mod:`.native`): a CasADi block ``f(x, u, t, p) -> (y, ẋ)`` — e.g. the toolbox's
  DME-DA controller cut out of a closed loop (:func:`~dmeda_ctrl.fmu.master.controller_block`). Over a
  communication step its inputs are held and its states advance by one step of its
  ``discretization``: RK4 (the toolbox's one RK4) by default, forward Euler for the DME-DA
  controller block (the sampled-data controller a digital implementation runs); either is
  built symbolically once into a fused ``step`` Function that also returns the outputs, so
  a communication step costs one CasADi call.
- :class:`~dmeda_ctrl.fmu.native.SignalBlock` (:mod:`.native`): outputs that are functions of time only (a disturbance profile),
  evaluated once over the whole time grid before the first step.

Each block declares its ports (:class:`~dmeda_ctrl.fmu.block_base.Port`) and its direct
feedthrough (which inputs an output depends on without delay), the interface of
:class:`~dmeda_ctrl.fmu.block_base.Block`; the system uses these for its checks and its
evaluation order. At run time a block exposes the NumPy arrays its outputs live in and the arrays its
inputs are written to, so connections are plain array copies.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.reference_table import suggest

from .adapter import FMUAdapter, FMUStop, ValueBuffer, VariableInfo, check_value
from .block_base import Block as Block  # the interface, importable from here as before
from .block_base import Port as Port
from .block_base import _noop2
from .events import FMUPart, MEIntegrator
from .reader import FMUHandle, open_fmu

__all__ = ["FMUBlock"]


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

    See Also
    --------
    dmeda_ctrl.fmu.system.System : Where blocks are connected and run.
    dmeda_ctrl.fmu.native.NativeBlock : A CasADi Function as a block.

    Examples
    --------
    (Skipped by the doctest run, it needs an FMU; see :func:`~dmeda_ctrl.fmu.export.export_model`.)

    >>> import dmeda_ctrl as dc
    >>> plant = dc.FMUBlock("plant", "plant.fmu")                              # doctest: +SKIP
    >>> plant.inputs[:2]                                                      # doctest: +SKIP
    ['tau_r', 'tau_l']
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
        self._read_outputs: list[str] | None = None
        exp = md.defaultExperiment
        self.default_step = float(exp.stepSize) if exp is not None and exp.stepSize else None

    def _variable(self, name: str, what: str) -> VariableInfo:
        """The FMU's variable *name*, or a typed error naming the closest one."""
        if name not in self.info:
            raise FMUInputError(
                f"{what}: {self.name} has no variable {name!r}{suggest(name, list(self.info))}"
            )
        return self.info[name]

    def set_parameter(self, name: str, value: Any) -> None:
        """Set a parameter before initialisation (checked: causality, type, range).

        Parameters
        ----------
        name : str
            Parameter name.
        value : object
            Value (list for arrays).
        """
        what = f"parameter {self.name}.{name}"
        v = self._variable(name, what)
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
        v = self._variable(name, f"start value {self.name}.{name}")
        what = f"start value of {self.name}.{name}"
        if not v.settable_start:
            raise FMUInputError(
                f"{what}: cannot be set ({v.causality}, initial={v.initial or 'calculated'}); "
                "only inputs, parameters and variables with initial exact/approx have start values"
            )
        self.starts[name] = check_value(v, value, what)

    @property
    def variable_step(self) -> bool:
        """False for a Co-Simulation FMU without ``canHandleVariableCommunicationStepSize``.

        Returns
        -------
        bool
            True for a Model-Exchange FMU or a CS FMU that may shorten its step.
        """
        cs = self.handle.model_description.coSimulation
        return self.interface != "CS" or cs is None or bool(cs.canHandleVariableCommunicationStepSize)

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
        chosen = self.outputs if self._read_outputs is None else self._read_outputs
        out_names = [o for o in chosen if self.info[o].type not in ("Clock", "Binary")]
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

    def exchange_buffers(self) -> tuple[list[ValueBuffer], list[ValueBuffer]]:
        """The value buffers :meth:`send` sets (in order) and :meth:`refresh` reads (after :meth:`prepare`).

        Returns
        -------
        tuple
            ``(input buffers, output buffers)``.
        """
        return list({id(b): b for b in self._in.values()}.values()), list(self._out_bufs)

    def connect_inputs(self, names: Sequence[str]) -> None:
        """Declare which inputs the system drives (before :meth:`prepare`).

        Parameters
        ----------
        names : sequence of str
            Connected input names.
        """
        self._connected_inputs = list(names)

    def select_outputs(self, names: Sequence[str] | None) -> None:
        """Read (and record) only the outputs *names* at each step (before :meth:`prepare`).

        Parameters
        ----------
        names : sequence of str or None
            Outputs the system needs (connected or recorded); None: every output.
        """
        self._read_outputs = None if names is None else [o for o in self.outputs if o in set(names)]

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
            ``(buffer, slice)``: the values of *name* are ``buffer[slice]``, read in place
            by the master.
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
            ``(buffer, slice)``: the master writes the values of *name* into
            ``buffer[slice]``.
        """
        b = self._in[name]
        return b.view, b.offsets[name]

    def send(self) -> Callable[[int, float], None]:
        """Set the input buffers on the FMU (ME discrete inputs through an event).

        Returns
        -------
        callable
            ``f(k, t)``, called before the FMU is read or stepped.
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
            ``f(k, t)`` updating the output buffers.
        """
        getters = self._getters

        def read(k: int, t: float) -> None:
            for g in getters:
                g()

        return read

    def advance(self, read: bool = True) -> Callable[[int, float, float], None]:
        """``doStep`` (CS) or the master-side ME integration with events, then read the outputs.

        Parameters
        ----------
        read : bool
            Read the outputs after the step. A Jacobi master skips it for a CS FMU with
            direct feedthrough: the exchange at the next point reads them after setting
            the inputs anyway.

        Returns
        -------
        callable
            ``f(k, t, h)``; raises when the FMU refuses the step.
        """
        getters = self._getters
        if self.interface == "CS":
            do_step = self.adapter.do_step
            if not read:
                return lambda k, t, h: do_step(t, h)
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
            Column prefix and buffer for each value type with outputs.
        """
        return [(f"{self.name}:{i}", b.view) for i, b in enumerate(self._out_bufs)]

    def record_columns(self) -> list[tuple[str, ValueBuffer]]:
        """Output buffers with their variables, for naming recorded columns.

        Returns
        -------
        list of (str, ValueBuffer)
            The buffer and the variables whose values it holds, in column order.
        """
        return [(f"{self.name}:{i}", b) for i, b in enumerate(self._out_bufs)]

    def summary(self) -> dict[str, Any]:
        """FMU facts and, for ME, the events handled.

        Returns
        -------
        dict
            JSON-ready: the FMU's identifier, FMI version, interface and (ME) the event
            counts.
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
