"""FMU export (FMI 3.0 / 2.0, ME / CS), safe reading, FMPy simulation and the co-simulation master.

Public API (imported lazily, so ``import dmeda_ctrl.fmu`` stays cheap):

- :func:`export_model` (any CasADi ``ode(x, u, p)`` with names), :func:`export_plant_fmu`,
  :func:`export_closed_loop_fmu`, :func:`export_controller_fmu` (:mod:`.export`), and
  :func:`export_loop_fmu`, the one entry point of ``dmeda fmu export`` for any resolved
  model, the robot included (:mod:`.loop_export`)
- :func:`open_fmu`, :func:`inspect_fmu` (:mod:`.reader`)
- :func:`simulate_with_fmpy`, :func:`input_table` (:mod:`.simulate`)
- :class:`System`, :class:`SystemOptions` (:mod:`.system`): FMUs and native blocks
  co-simulated; :class:`FMUBlock` (:mod:`.blocks`), :class:`NativeBlock`,
  :class:`SignalBlock` (:mod:`.native`); :func:`load_system` (:mod:`.systemfile`: TOML
  system files, SSP ``.ssd``/``.ssp`` via :mod:`.ssp`)
- the robot's co-simulation: :func:`cosimulate` and :func:`controller_block` (:mod:`.master`),
  :func:`cosim_benchmark` (:mod:`.benchmark`)

Layers of the co-simulation side, bottom to top (each module imports only lower ones; the
import-linter contract in ``pyproject.toml`` keeps it so): FMI values and binding
(:mod:`.values`, :mod:`.ffi`), archive reading (:mod:`.reader`), adapters (the base
:mod:`.adapter_base`, the interfaces :mod:`.adapter_cs` and :mod:`.adapter_me`, the FMI versions
:mod:`.adapter_fmi2` and :mod:`.adapter_fmi3`, their combinations in :mod:`.adapter`), the ME integrator (:mod:`.events`), blocks (:mod:`.blocks`, :mod:`.native`),
the prepared run (:mod:`.plan` with the algebraic-loop solvers of :mod:`.algebraic` and :mod:`.loopjac`,
:mod:`.results`), the couplings, parallel stepping and the run loop (:mod:`.stage`,
:mod:`.parallel`, :mod:`.runner`), the system (:mod:`.system`), the robot's master
(:mod:`.master`), system files (:mod:`.systemspec`, :mod:`.ssp`, :mod:`.systemfile`) and the
benchmark.  The export side: units and the model spec (:mod:`.units`, :mod:`.spec`), the
specs of any ODE and of the robot (:mod:`.ode`, :mod:`.robot`), the model description and
the build (:mod:`.description`, :mod:`.build`), :mod:`.export`, the discrete controller
(:mod:`.discrete_controller`) and the entry point of every loop (:mod:`.loop_export`).
"""

from __future__ import annotations

from dmeda_ctrl._lazy import lazy_exports

_WHERE = {
    "export_model": "export",
    "export_controller_fmu": "export",
    "export_plant_fmu": "export",
    "export_closed_loop_fmu": "export",
    "export_loop_fmu": "loop_export",
    "open_fmu": "reader",
    "inspect_fmu": "reader",
    "simulate_with_fmpy": "simulate",
    "input_table": "simulate",
    "cosimulate": "master",
    "System": "system",
    "SystemOptions": "system",
    "FMUBlock": "blocks",
    "NativeBlock": "native",
    "SignalBlock": "native",
    "controller_block": "master",
    "load_system": "systemfile",
    "cosim_benchmark": "benchmark",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _WHERE)
