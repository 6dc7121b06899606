"""codegen_benchmark (quick): pole-placement rows against their own closed form, timing and
verification present and plausible."""

from __future__ import annotations

import math
import shutil

import pytest

from dmeda_ctrl.models.codegen_benchmark import NS_TARGET, POLE_TARGET, benchmark_loop, codegen_benchmark

pytestmark = pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler"
)


def test_quick_benchmark():
    data = codegen_benchmark(quick=True)
    assert {r["order"] for r in data["poles"]} == {2, 3, 4}
    assert {r["form"] for r in data["poles"]} == {"predictive", "current"}
    for r in data["poles"]:
        assert r["pole"] == math.exp(-r["bandwidth"] * r["period"])
        assert 0.0 <= r["error"] <= POLE_TARGET
    assert data["poles_pass"] and data["pole_error_max"] == max(r["error"] for r in data["poles"])
    for precision in ("double", "float", "dme-da double"):
        assert 0.0 < data["timing"][precision]["ns_per_call"] < 1e5
        assert data["verification"][precision]["passed"]
    assert data["verification"]["double"]["max_ulp"] == 0.0
    assert data["speed_pass"] == (data["timing"]["double"]["ns_per_call"] <= NS_TARGET)
    assert data["controller"]["eso_order"] == 3 == benchmark_loop().eso.order
