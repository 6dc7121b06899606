"""FMU export (FMI 3.0 / 2.0, ME / CS), safe reading, FMPy simulation and the co-simulation master.

Public API (imported lazily, so ``import dmeda_ctrl.fmu`` stays cheap):

- :func:`export_model` (any CasADi ``ode(x, u, p)`` with names), :func:`export_plant_fmu`,
  :func:`export_closed_loop_fmu`, :func:`export_controller_fmu` (:mod:`.export`)
- :func:`open_fmu`, :func:`inspect_fmu` (:mod:`.reader`)
- :func:`simulate_with_fmpy`, :func:`input_table` (:mod:`.simulate`)
- :func:`cosimulate` (:mod:`.master`), :func:`cosim_benchmark` (:mod:`.benchmark`)
"""

from __future__ import annotations

from dmeda_ctrl._lazy import lazy_exports

_WHERE = {
    "export_model": "export",
    "export_controller_fmu": "export",
    "export_plant_fmu": "export",
    "export_closed_loop_fmu": "export",
    "open_fmu": "reader",
    "inspect_fmu": "reader",
    "simulate_with_fmpy": "simulate",
    "input_table": "simulate",
    "cosimulate": "master",
    "cosim_benchmark": "benchmark",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _WHERE)
