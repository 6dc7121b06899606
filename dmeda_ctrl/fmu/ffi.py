"""The FMU binary bound with the C signatures of the FMI 2.0 / 3.0 standards (own ``ctypes`` handle).

Loading the shared library a second time with ``ctypes.CDLL`` gives this module its own
function pointers (the dynamic loader shares the one loaded image with FMPy), so the
argument types set here never touch FMPy's objects and no private FMPy attribute is used.
"""

from __future__ import annotations

import contextlib
import ctypes
from dataclasses import dataclass
from typing import Any

from dmeda_ctrl.errors import FMUError

from .values import TYPES

__all__ = ["FMILibrary", "EventStruct", "EventInfo", "FMUStop", "STATUS_NAMES", "signatures"]

#: FMI status codes (FMI 2 and 3 share them).
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

_c_bool = ctypes.c_bool
_c_int = ctypes.c_int
_c_double = ctypes.c_double
_c_size = ctypes.c_size_t
_P = ctypes.POINTER
_VR = ctypes.c_uint32


class FMUStop(FMUError):
    """The FMU asked to end the run (terminate request) or could not complete a step (discard).

    Attributes
    ----------
    kind : str
        ``"terminate"`` or ``"discard"``.
    t : float
        Last time up to which the FMU's results are valid [s].
    instance : str
        Instance name.
    """

    def __init__(self, message: str, kind: str, t: float, instance: str) -> None:
        super().__init__(message)
        self.kind = kind
        self.t = t
        self.instance = instance


@dataclass(frozen=True)
class EventInfo:
    """Result of an event iteration.

    Attributes
    ----------
    terminate : bool
        The FMU asked to terminate.
    values_changed, nominals_changed : bool
        Continuous state values / nominals changed (re-read them).
    next_time : float or None
        Next time event.
    """

    terminate: bool
    values_changed: bool
    nominals_changed: bool
    next_time: float | None


class EventStruct(ctypes.Structure):
    _fields_ = [
        ("newDiscreteStatesNeeded", _c_int),
        ("terminateSimulation", _c_int),
        ("nominalsOfContinuousStatesChanged", _c_int),
        ("valuesOfContinuousStatesChanged", _c_int),
        ("nextEventTimeDefined", _c_int),
        ("nextEventTime", _c_double),
    ]


def signatures(fmi3: bool) -> dict[str, list[Any]]:
    """C argument types of the FMI functions called through the own binding.

    Parameters
    ----------
    fmi3 : bool
        FMI 3.0 (else FMI 2.0).

    Returns
    -------
    dict
        Function name -> list of ctypes argument types.
    """
    vr, pv, pd = _P(_VR), ctypes.c_void_p, _P(_c_double)
    if fmi3:
        sig: dict[str, list[Any]] = {
            "fmi3DoStep": [pv, _c_double, _c_double, _c_bool] + [_P(_c_bool)] * 3 + [pd],
            "fmi3SetTime": [pv, _c_double],
            "fmi3SetContinuousStates": [pv, pd, _c_size],
            "fmi3GetContinuousStates": [pv, pd, _c_size],
            "fmi3GetContinuousStateDerivatives": [pv, pd, _c_size],
            "fmi3GetEventIndicators": [pv, pd, _c_size],
            "fmi3GetNominalsOfContinuousStates": [pv, pd, _c_size],
            "fmi3CompletedIntegratorStep": [pv, _c_bool, _P(_c_bool), _P(_c_bool)],
            "fmi3EnterEventMode": [pv],
            "fmi3EnterContinuousTimeMode": [pv],
            "fmi3UpdateDiscreteStates": [pv] + [_P(_c_bool)] * 5 + [pd],
            "fmi3EnterInitializationMode": [pv, _c_bool, _c_double, _c_double, _c_bool, _c_double],
            "fmi3ExitInitializationMode": [pv],
            "fmi3GetBinary": [pv, vr, _c_size, _P(_c_size), _P(ctypes.c_void_p), _c_size],
            "fmi3SetBinary": [pv, vr, _c_size, _P(_c_size), _P(ctypes.c_void_p), _c_size],
            "fmi3GetDirectionalDerivative": [pv, vr, _c_size, vr, _c_size, pd, _c_size, pd, _c_size],
        }
        for name, (ctype, _, n3, _) in TYPES.items():
            if name != "Binary":
                sig[f"fmi3Get{n3}"] = [pv, vr, _c_size, _P(ctype), _c_size]
                sig[f"fmi3Set{n3}"] = [pv, vr, _c_size, _P(ctype), _c_size]
        return sig
    sig = {
        "fmi2DoStep": [pv, _c_double, _c_double, _c_int],
        "fmi2GetBooleanStatus": [pv, _c_int, _P(_c_int)],
        "fmi2GetRealStatus": [pv, _c_int, pd],
        "fmi2SetTime": [pv, _c_double],
        "fmi2SetContinuousStates": [pv, pd, _c_size],
        "fmi2GetContinuousStates": [pv, pd, _c_size],
        "fmi2GetDerivatives": [pv, pd, _c_size],
        "fmi2GetEventIndicators": [pv, pd, _c_size],
        "fmi2GetNominalsOfContinuousStates": [pv, pd, _c_size],
        "fmi2CompletedIntegratorStep": [pv, _c_int, _P(_c_int), _P(_c_int)],
        "fmi2EnterEventMode": [pv],
        "fmi2EnterContinuousTimeMode": [pv],
        "fmi2NewDiscreteStates": [pv, _P(EventStruct)],
        "fmi2SetupExperiment": [pv, _c_int, _c_double, _c_double, _c_int, _c_double],
        "fmi2EnterInitializationMode": [pv],
        "fmi2ExitInitializationMode": [pv],
        "fmi2GetReal": [pv, vr, _c_size, pd],
        "fmi2SetReal": [pv, vr, _c_size, pd],
        "fmi2GetInteger": [pv, vr, _c_size, _P(_c_int)],
        "fmi2SetInteger": [pv, vr, _c_size, _P(_c_int)],
        "fmi2GetBoolean": [pv, vr, _c_size, _P(_c_int)],
        "fmi2SetBoolean": [pv, vr, _c_size, _P(_c_int)],
        "fmi2GetString": [pv, vr, _c_size, _P(ctypes.c_char_p)],
        "fmi2GetDirectionalDerivative": [pv, vr, _c_size, vr, _c_size, pd, pd],
        "fmi2SetString": [pv, vr, _c_size, _P(ctypes.c_char_p)],
    }
    return sig


class FMILibrary:
    """The FMU's shared library bound with the standard's C signatures (own handle).

    Parameters
    ----------
    path : str
        The shared library.
    fmi3 : bool
        FMI 3.0 (else FMI 2.0).
    """

    def __init__(self, path: str, fmi3: bool) -> None:
        self.dll = ctypes.CDLL(path)
        self.functions: dict[str, Any] = {}
        for name, argtypes in signatures(fmi3).items():
            try:
                fn = self.dll[name]
            except AttributeError:
                continue  # optional for this interface (checked where used)
            fn.argtypes = argtypes
            fn.restype = _c_int
            self.functions[name] = fn

    def __getitem__(self, name: str) -> Any:
        try:
            return self.functions[name]
        except KeyError:
            raise FMUError(f"the FMU's binary does not export {name}") from None

    def close(self) -> None:
        """Release the own handle of the library (best effort)."""
        import fmpy

        with contextlib.suppress(Exception):  # best-effort unload of the own handle
            fmpy.freeLibrary(self.dll._handle)
