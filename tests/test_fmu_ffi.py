"""dmeda_ctrl.fmu.ffi: the C signatures of the own FMI binding against the standard's headers
(the ``fmi2FunctionTypes.h`` / ``fmi3FunctionTypes.h`` FMPy ships), argument by argument."""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import fmpy
import pytest

from dmeda_ctrl.errors import FMUError
from dmeda_ctrl.fmu.ffi import EventStruct, FMUStop, signatures

HEADERS = Path(fmpy.__file__).parent / "c-code"
_TYPEDEF = re.compile(r"typedef\s+fmi[23]Status\s+(fmi[23]\w+)TYPE\s*\(([^)]*)\)", re.S)


def _header_arguments(version: int) -> dict[str, list[str]]:
    text = (HEADERS / f"fmi{version}FunctionTypes.h").read_text(encoding="utf-8")
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return {name: [a.strip() for a in args.split(",")] for name, args in _TYPEDEF.findall(text)}


def _is_pointer(ctype) -> bool:
    return ctype is ctypes.c_void_p or isinstance(ctype, type(ctypes.POINTER(ctypes.c_int)))


@pytest.mark.parametrize("version", [2, 3])
def test_every_bound_function_matches_the_standard_header(version):
    """Same number of arguments; pointers (``*``, ``[]``, the instance handle) where the header
    has them, and a double where the header has an fmiXReal/fmi3Float64 by value."""
    declared = _header_arguments(version)
    bound = signatures(version == 3)
    assert len(bound) > 20
    for name, ctypes_args in bound.items():
        assert name in declared, name
        header = declared[name]
        assert len(ctypes_args) == len(header), (name, header)
        for i, (arg, text) in enumerate(zip(ctypes_args, header)):
            pointer = i == 0 or "*" in text or text.endswith("]")
            assert _is_pointer(arg) is pointer, (name, i, text)
            if not pointer and re.match(r"(const\s+)?fmi[23](Real|Float64)\b", text):
                assert arg is ctypes.c_double, (name, i, text)


def test_the_fmi2_event_info_struct_has_the_standards_field_order():
    header = (HEADERS / "fmi2FunctionTypes.h").read_text(encoding="utf-8")
    body = re.search(r"typedef struct\s*\{([^{}]*)\}\s*fmi2EventInfo;", header).group(1)
    fields = re.findall(r"fmi2\w+\s+(\w+);", body)
    assert [f for f, _ in EventStruct._fields_] == fields
    assert EventStruct._fields_[-1][1] is ctypes.c_double


def test_an_fmu_stop_is_an_fmu_error_with_its_details():
    stop = FMUStop("plant asked to terminate at t = 1.5 s", "terminate", 1.5, "plant")
    assert isinstance(stop, FMUError) and (stop.kind, stop.t, stop.instance) == ("terminate", 1.5, "plant")
