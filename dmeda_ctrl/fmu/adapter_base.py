"""The part of every FMU adapter that depends on neither the FMI version nor the interface.

:class:`AdapterBase` holds one FMU instance's state (the extracted FMU, its variables, the
FMPy object and the ``ctypes`` binding of its library, the current time), collects its log
messages, turns failed statuses into :class:`~dmeda_ctrl.errors.FMUError`, builds value
buffers and their fast getters/setters, and terminates and frees the instance. What differs
is left to hooks: the FMI version classes (:mod:`.adapter_fmi2`, :mod:`.adapter_fmi3`) say
how a call is named and made, the interface classes (:mod:`.adapter_cs`, :mod:`.adapter_me`)
what the instance does between initialisation and the end. :class:`~dmeda_ctrl.fmu.adapter.FMUAdapter`
picks the class of an FMU.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable
from typing import Any

from dmeda_ctrl.errors import FMUError

from .ffi import STATUS_NAMES, EventInfo, FMILibrary, FMUStop
from .reader import FMUHandle
from .values import ValueBuffer, VariableInfo, describe_variables

__all__ = ["AdapterBase", "adapter_kind"]


def adapter_kind(handle: FMUHandle) -> tuple[str, str]:
    """``(FMI major version, interface)`` of *handle*, e.g. ``("3", "ME")``: the adapter class's key.

    Parameters
    ----------
    handle : FMUHandle
        The extracted FMU.

    Returns
    -------
    tuple of str
        ``"2"`` or ``"3"`` (every version before 3 is read as 2, as the binding does) and
        ``"ME"`` or ``"CS"``.
    """
    return ("3" if handle.fmi_version.startswith("3") else "2"), handle.interface


class AdapterBase:
    """Shared state and calls of one FMU instance (see the module docstring).

    Parameters
    ----------
    handle : FMUHandle
        The extracted FMU (see :func:`~dmeda_ctrl.fmu.reader.open_fmu`).
    instance_name : str
        Instance name (used in messages and given to the FMU).

    Attributes
    ----------
    variables : dict
        Name -> :class:`~dmeda_ctrl.fmu.values.VariableInfo`.
    messages : list of str
        FMU log messages.
    time : float
        The instance's current time [s].
    """

    #: FMI major version and interface of the class (set by the version and interface classes).
    fmi_major: str = ""
    interface: str = ""
    #: Whether the FMU is an FMI 3 one (the binding's signatures; the compiled loop reads it).
    fmi3: bool = False
    #: Prefix of the C functions (``"fmi2"``, ``"fmi3"``).
    prefix: str = ""
    #: Continuous states and event indicators (Model Exchange; 0 for Co-Simulation).
    n_states: int = 0
    n_indicators: int = 0

    def __init__(self, handle: FMUHandle, instance_name: str = "plant") -> None:
        if adapter_kind(handle) != (self.fmi_major, self.interface):
            major, iface = adapter_kind(handle)
            raise FMUError(
                f"{instance_name} ({handle.path.name}): {type(self).__name__} runs FMI {self.fmi_major} "
                f"{self.interface} FMUs, not FMI {major} {iface} (FMUAdapter picks the class)"
            )
        self.handle = handle
        self.name = instance_name
        self.variables = describe_variables(handle.model_description)
        self.messages: list[str] = []
        self._fmu: Any = None
        self._lib: FMILibrary | None = None
        self._c: Any = None
        self.time = 0.0

    # ---- hooks of the version and interface classes ------------------------------------
    def _instantiate_fmpy(self, common: dict[str, Any]) -> Any:
        """The instantiated FMPy object (version: callbacks; interface: FMPy's class)."""
        raise NotImplementedError

    def _platform_folder(self) -> str:
        """The folder under ``binaries/`` of this platform (version)."""
        raise NotImplementedError

    def _bind_calls(self) -> None:
        """Look up the interface's hot C functions once, after instantiation (interface)."""
        raise NotImplementedError

    def _enter_initialization(
        self, tol_def: bool, tol: float, start: float, stop_def: bool, stop: float
    ) -> None:
        """Set up the experiment and enter Initialization Mode (version)."""
        raise NotImplementedError

    def _after_initialization(self) -> EventInfo | None:
        """What follows ``ExitInitializationMode`` (interface); its result is returned."""
        raise NotImplementedError

    def _accessor(self, buf: ValueBuffer, get: bool) -> tuple[Any, str]:
        """The C get/set function of *buf*'s type and its name (version)."""
        raise NotImplementedError

    def _bind_typed(self, buf: ValueBuffer, fn: Any, what: str, get: bool) -> Callable[[], None]:
        """The fast get/set closure of a numeric or Boolean buffer (version)."""
        raise NotImplementedError

    def _size_args(self, buf: ValueBuffer) -> tuple[int, ...]:
        """The array-size arguments after the values (version: FMI 3 passes the value count)."""
        raise NotImplementedError

    # ---- life cycle -------------------------------------------------------------------
    @property
    def instantiated(self) -> bool:
        """Whether an FMU instance exists (between :meth:`instantiate` and :meth:`close`)."""
        return self._fmu is not None

    def _log(self, message: bytes | str) -> None:
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        self.messages.append(" ".join(text.split()))

    def _last(self) -> str:
        return f": {self.messages[-1]}" if self.messages else ""

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            name = STATUS_NAMES.get(status, str(status))
            raise FMUError(f"{self.name} ({self.handle.path.name}): {what} returned {name}{self._last()}")

    def _terminated(self, reached: float) -> FMUStop:
        """The stop of a terminate request at *reached* [s]."""
        return FMUStop(
            f"{self.name} requested termination at t = {reached:.6g} s{self._last()}",
            "terminate",
            reached,
            self.name,
        )

    def _discarded(self, t: float, reached: float) -> FMUStop:
        """The stop of a step from *t* the FMU discarded (it got to *reached*)."""
        return FMUStop(
            f"{self.name} discarded the step at t = {t:.6g} s{self._last()}", "discard", reached, self.name
        )

    def _require_lib(self) -> FMILibrary:
        if self._lib is None:
            raise FMUError(f"{self.name}: the FMU is not instantiated")
        return self._lib

    def _call(self, name: str) -> Any:
        """The C function ``<prefix><name>`` of the loaded library."""
        return self._require_lib()[self.prefix + name]

    def instantiate(self) -> None:
        """Load the binary and instantiate the FMU (Instantiated state).

        Raises
        ------
        FMUError
            When loading or instantiation fails (with the FMU's last log message).
        """
        md = self.handle.model_description
        common = dict(
            guid=md.guid,
            unzipDirectory=str(self.handle.directory),
            modelIdentifier=self.handle.model_identifier,
            instanceName=self.name,
        )
        try:
            self._fmu = self._instantiate_fmpy(common)
            self._lib = FMILibrary(self._library_path(), self.fmi3)
        except FMUError:
            raise
        except Exception as exc:  # noqa: BLE001 - FMPy raises bare Exceptions / OSError
            raise FMUError(
                f"{self.name} ({self.handle.path.name}): instantiation failed ({exc}){self._last()}"
            ) from None
        self._c = self._fmu.component
        self._bind_calls()

    def _library_path(self) -> str:
        import fmpy

        name = self.handle.model_identifier + fmpy.sharedLibraryExtension
        return str(self.handle.directory / "binaries" / self._platform_folder() / name)

    def enter_initialization(
        self, start_time: float, stop_time: float | None, tolerance: float | None
    ) -> None:
        """Set up the experiment and enter Initialization Mode.

        Parameters
        ----------
        start_time : float
            Start time [s].
        stop_time : float or None
            Stop time [s] (None: undefined).
        tolerance : float or None
            Relative tolerance the FMU may use internally (None: undefined).
        """
        self._require_lib()
        self.time = float(start_time)
        self._enter_initialization(
            tolerance is not None,
            float(tolerance or 0.0),
            start_time,
            stop_time is not None,
            float(stop_time or 0.0),
        )

    def exit_initialization(self) -> EventInfo | None:
        """Exit Initialization Mode; for ME also run the initial event iteration.

        Returns
        -------
        EventInfo or None
            The initial event iteration's result (Model Exchange), else None.
        """
        what = f"{self.prefix}ExitInitializationMode"
        self._check(self._call("ExitInitializationMode")(self._c), what)
        return self._after_initialization()

    def close(self) -> None:
        """Terminate and free the instance, unload the binary (errors ignored)."""
        if self._fmu is not None:
            for call in (self._fmu.terminate, self._fmu.freeInstance):
                with contextlib.suppress(Exception):  # best-effort clean-up
                    call()
            self._fmu = None
        if self._lib is not None:
            self._lib.close()
            self._lib = None

    # ---- values -----------------------------------------------------------------------
    def buffers(self, names: Iterable[str]) -> list[ValueBuffer]:
        """Value buffers for the variables *names*, one per type (order of first appearance).

        Parameters
        ----------
        names : iterable of str
            Variable names of this FMU.

        Returns
        -------
        list of ValueBuffer
            Each buffer holds the values and value references of one variable type.
        """
        groups: dict[str, list[VariableInfo]] = {}
        for n in names:
            v = self.variables[n]
            groups.setdefault(v.type, []).append(v)
        return [ValueBuffer(vs) for vs in groups.values()]

    def buffer(self, names: Iterable[str]) -> ValueBuffer:
        """One value buffer for variables of one type.

        Parameters
        ----------
        names : iterable of str
            Variable names of this FMU (all of one type).

        Returns
        -------
        ValueBuffer
            The values and value references, ready for the fast getter/setter.
        """
        return ValueBuffer([self.variables[n] for n in names])

    def getter(self, buf: ValueBuffer) -> Callable[[], None]:
        """A fast, argument-free function that reads *buf* from the FMU.

        Parameters
        ----------
        buf : ValueBuffer
            The buffer to fill.

        Returns
        -------
        callable
            ``f()``: one FMI get call that fills *buf* in place.
        """
        return self._bind(buf, get=True)

    def setter(self, buf: ValueBuffer) -> Callable[[], None]:
        """A fast, argument-free function that writes *buf* to the FMU.

        Parameters
        ----------
        buf : ValueBuffer
            The buffer to send.

        Returns
        -------
        callable
            ``f()``: one FMI set call from *buf*.
        """
        return self._bind(buf, get=False)

    def _bind(self, buf: ValueBuffer, get: bool) -> Callable[[], None]:
        if buf.n_vr == 0:
            return _noop
        fn, what = self._accessor(buf, get)
        if buf.type == "String":
            return self._bind_strings(buf, fn, what, get)
        if buf.type == "Binary":
            raise FMUError(f"{self.name}: Binary variables are not exchanged by the master")
        return self._bind_typed(buf, fn, what, get)

    def _bind_strings(self, buf: ValueBuffer, fn: Any, what: str, get: bool) -> Callable[[], None]:
        sizes = self._size_args(buf)

        def call() -> None:
            if not get:
                for i, s in enumerate(buf.view):
                    buf.values[i] = str(s if s is not None else "").encode("utf-8")
            self._check(fn(self._c, buf.vr, buf.n_vr, buf.values, *sizes), what)
            if get:
                for i in range(buf.n_values):
                    raw = buf.values[i]
                    buf.view[i] = raw.decode("utf-8", "replace") if raw is not None else ""

        return call

    def set_values(self, values: dict[str, Any]) -> None:
        """Set checked values by name (any type; arrays as lists).

        Parameters
        ----------
        values : dict
            Variable name -> value (converted with :func:`~dmeda_ctrl.fmu.values.check_value` beforehand).
        """
        for buf in self.buffers(values):
            for v in buf.variables:
                value = values[v.name]
                sl = buf.offsets[v.name]
                buf.view[sl] = value if isinstance(value, list) else [value]
            self.setter(buf)()


def _noop() -> None:
    return None
