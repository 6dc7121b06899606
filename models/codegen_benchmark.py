"""The numbers behind ``dmeda bench codegen``: discrete pole placement and the generated step's speed.

:func:`codegen_benchmark` measures

* **pole placement** — for ESO orders 2–4, several periods and bandwidths, both forms: the
  largest coefficient error of the exact characteristic polynomial of the zoh observer's
  error matrix against ``(z − e^(−ω_o T))^n`` (target ≤ 1e-9);
* **speed** — nanoseconds per ``ctrl_step`` call of an order-3 ADRC (a mass-spring-damper,
  relative degree 2, at T = 1 ms), double and float, timed in a C loop (target ≤ 100 ns);
  beside it, for scale, the robot's DME-DA controller (kinematic law with sin/cos, two ESO
  channels) in double;
* **equality** — the compiled double step against the toolbox's over 10⁴ steps (ulp) and
  the float step's relative error.
"""

from __future__ import annotations

import math
import tempfile
from typing import Any

import casadi as ca

from .adrc import ADRCLoop, adrc_controller
from .codegen_c import generate_c
from .codegen_run import load_c, verify_c
from .discrete import discretise_eso
from .discrete_control import discretise
from .discrete_robot import discretise_dme_da
from .eso import design_eso

__all__ = ["codegen_benchmark", "benchmark_loop", "POLE_TARGET", "NS_TARGET"]

#: Target of the characteristic-polynomial coefficient error.
POLE_TARGET = 1e-9
#: Target of one ctrl_step call of the order-3 ADRC [ns].
NS_TARGET = 100.0


def benchmark_loop() -> ADRCLoop:
    """The order-3 ADRC of the benchmark: ``ẍ = −4x − 0.8ẋ + 2u``, ω_c = 5, ω_o = 25 rad/s.

    Returns
    -------
    ADRCLoop
    """
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    f = ca.Function(
        "msd", [x, u, p], [ca.vertcat(x[1], -4.0 * x[0] - 0.8 * x[1] + 2.0 * u)], ["x", "u", "p"], ["xdot"]
    )
    return adrc_controller(f, "pos", 2.0, 5.0, 25.0, states=["pos", "vel"], inputs=["force"])


def _pole_rows(quick: bool) -> list[dict[str, Any]]:
    periods = (1e-3, 1e-2) if quick else (1e-5, 1e-4, 1e-3, 1e-2)
    bandwidths = (50.0,) if quick else (10.0, 100.0, 1000.0)
    rows = []
    for order in (2, 3, 4):
        for w in bandwidths:
            design = design_eso(order, 1.0, bandwidth=w)
            for T in periods:
                for form in ("predictive", "current"):
                    d = discretise_eso(design, T, "zoh", form)
                    p = math.exp(-w * T)
                    target = [math.comb(order, i) * (-p) ** i for i in range(order + 1)]
                    err = float(max(abs(a - b) for a, b in zip(d.characteristic_polynomial(), target)))
                    rows.append(
                        {"order": order, "bandwidth": w, "period": T, "form": form, "pole": p, "error": err}
                    )
    return rows


def codegen_benchmark(quick: bool = False) -> dict[str, Any]:
    """Run the measurements of the module text.

    Parameters
    ----------
    quick : bool
        Fewer pole cases, 2·10⁵ timed calls once (else 10⁷, best of 5).

    Returns
    -------
    dict
        ``poles`` (rows), ``pole_error_max``, ``pole_target``, ``timing`` (per precision:
        ``ns_per_call``, ``calls``), ``ns_target``, ``verification`` (per precision) and the
        verdicts ``poles_pass``, ``speed_pass``.

    Raises
    ------
    CodegenError
        No C compiler, or the generated code does not build.
    """
    rows = _pole_rows(quick)
    loop = benchmark_loop()
    ctrl = discretise(loop, 1e-3)
    calls, repeats = (200_000, 1) if quick else (10_000_000, 5)
    timing, verification = {}, {}
    with tempfile.TemporaryDirectory(prefix="dmeda_codegen_bench_") as tmp:
        for precision in ("double", "float"):
            compiled = load_c(generate_c(ctrl, precision), tmp)
            verification[precision] = verify_c(ctrl, compiled).to_dict()
            timing[precision] = {"ns_per_call": compiled.ns_per_call(calls, repeats), "calls": calls}
        robot = discretise_dme_da(1e-3)
        compiled = load_c(generate_c(robot, "double"), tmp)
        verification["dme-da double"] = verify_c(robot, compiled).to_dict()
        timing["dme-da double"] = {"ns_per_call": compiled.ns_per_call(calls, repeats), "calls": calls}
    worst = max(r["error"] for r in rows)
    return {
        "poles": rows,
        "pole_error_max": worst,
        "pole_target": POLE_TARGET,
        "poles_pass": worst <= POLE_TARGET,
        "timing": timing,
        "ns_target": NS_TARGET,
        "speed_pass": timing["double"]["ns_per_call"] <= NS_TARGET,
        "verification": verification,
        "controller": {
            "eso_order": ctrl.observer.order,
            "period": ctrl.period,
            "method": ctrl.observer.method,
            "form": ctrl.observer.form,
        },
    }
