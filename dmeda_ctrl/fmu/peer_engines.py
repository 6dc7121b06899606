"""The peer benchmark's systems and its outside engines: a hand-written FMPy loop and libcosim.

Systems (FMI 2.0 Co-Simulation FMUs only, so every engine runs the same binaries):

- ``robot``: the toolbox's plant FMU and DME-DA controller FMU (both exported with the
  communication step as their fixed step), start y = −2 m, v = 0.5 m/s, ω = 0.25 rad/s;
- ``chain``: VanDerPol → Feedthrough → Feedthrough of the Modelica Reference FMUs (built
  FMI 2 FMUs in the folder *reference_fmus* or ``$DMEDA_BENCH_REFERENCE_FMUS``; without
  them the case is left out with the reason).

Engines beside the toolbox's own (:func:`dmeda_ctrl.fmu.peers.run_dmeda`):

- ``fmpy_loop`` (:func:`run_fmpy`): the same algorithm written by hand over FMPy's
  ``FMU2Slave`` low-level calls: per FMU and step one ``fmi2SetReal`` of its connected inputs,
  one ``fmi2GetReal`` of the outputs the master reads (connected + Real), one ``fmi2DoStep``;
  ctypes arrays prepared once;
- ``libcosim`` (:func:`run_libcosim`): DNV's libcosim through ``libcosimpy`` (its fixed-step
  algorithm, worker threads on, no observer) when importable, else left out with the reason.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PeerSystem", "robot_system", "chain_system", "run_fmpy", "run_libcosim", "libcosim_missing"]


@dataclass(frozen=True)
class PeerSystem:
    """FMUs (in dependency order), connections and start values of one benchmark system.

    Attributes
    ----------
    name : str
    fmus : dict
        Instance name -> FMI 2 CS ``.fmu`` path.
    connections : tuple of (str, str)
        ``("instance.output", "instance.input")``.
    start : dict
        ``"instance.variable"`` -> start value (Real).
    """

    name: str
    fmus: Mapping[str, Path]
    connections: tuple[tuple[str, str], ...]
    start: Mapping[str, float] = field(default_factory=dict)


def robot_system(folder: Path, step: float, reference: str = "circle") -> PeerSystem:
    """Export the plant and DME-DA controller as FMI 2 CS FMUs into *folder* and connect them.

    Parameters
    ----------
    folder : path
        Where the FMUs are written.
    step : float
        Communication step = the FMUs' fixed step [s].
    reference : str
        Reference of the controller.

    Returns
    -------
    PeerSystem
        The two FMUs, their connections and start values.
    """
    from .export import export_controller_fmu, export_plant_fmu

    plant = export_plant_fmu(Path(folder) / "plant.fmu", fmi=2, interface="cs", fixed_step=step).path
    ctrl = export_controller_fmu(
        Path(folder) / "ctrl.fmu", reference=reference, fmi=2, interface="cs", fixed_step=step
    ).path
    states = ("x", "y", "theta", "v", "omega")
    conns = tuple((f"plant.{n}", f"ctrl.{n}") for n in states)
    conns += tuple((f"ctrl.{n}", f"plant.{n}") for n in ("tau_r", "tau_l"))
    start = {"plant.y": -2.0, "plant.v": 0.5, "plant.omega": 0.25}
    return PeerSystem("robot", {"plant": Path(plant), "ctrl": Path(ctrl)}, conns, start)


def chain_system(reference_fmus: str | os.PathLike[str] | None = None) -> PeerSystem | str:
    """VanDerPol → Feedthrough → Feedthrough, or the reason it cannot be built.

    Parameters
    ----------
    reference_fmus : path, optional
        Folder with the built FMI 2 ``VanDerPol.fmu`` and ``Feedthrough.fmu`` (default
        ``$DMEDA_BENCH_REFERENCE_FMUS``).

    Returns
    -------
    PeerSystem or str
        The system, or why it is left out.
    """
    where = reference_fmus or os.environ.get("DMEDA_BENCH_REFERENCE_FMUS")
    if not where:
        return "no Reference FMUs: set DMEDA_BENCH_REFERENCE_FMUS to a folder of built FMI 2 Reference FMUs"
    folder = Path(where)
    vdp, ft = folder / "VanDerPol.fmu", folder / "Feedthrough.fmu"
    missing = [p.name for p in (vdp, ft) if not p.is_file()]
    if missing:
        return f"no Reference FMUs: {', '.join(missing)} not in {folder}"
    conns = (
        ("vdp.x0", "ft1.Float64_continuous_input"),
        ("ft1.Float64_continuous_output", "ft2.Float64_continuous_input"),
    )
    return PeerSystem("chain", {"vdp": vdp, "ft1": ft, "ft2": ft}, conns)


def _timed(fn: Any, steps: int) -> dict[str, Any]:
    began, cpu = time.perf_counter(), time.process_time()
    out = fn()
    cpu, wall = time.process_time() - cpu, time.perf_counter() - began
    return {"cpu_seconds": cpu, "wall_seconds": wall, "steps": steps, "values": out}


class _HandFMU:
    """One FMPy ``FMU2Slave`` with its value references and ctypes buffers prepared once."""

    def __init__(self, name: str, path: Path, inputs: list[str], t0: float, start: dict[str, float]) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=t0)
        for n, value in start.items():
            self.fmu.setReal([self.vars[n].valueReference], [value])
        self.inputs = inputs
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        # as the master: an output without declared dependencies is sampled (no feedthrough)
        self.feedthrough = any(
            u.dependencies is not None and any(d.name in inputs for d in u.dependencies) for u in md.outputs
        )
        self.vr_in = (ctypes.c_uint32 * len(inputs))(*[self.vars[n].valueReference for n in inputs])
        self.vr_out = (ctypes.c_uint32 * len(self.outputs))(
            *[self.vars[n].valueReference for n in self.outputs]
        )
        self.val_in, self.val_out = (ctypes.c_double * len(inputs))(), (ctypes.c_double * len(self.outputs))()
        self.inp, self.out = np.ctypeslib.as_array(self.val_in), np.ctypeslib.as_array(self.val_out)

    def close(self) -> None:
        import shutil

        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def run_fmpy(spec: PeerSystem, duration: float, step: float) -> dict[str, Any]:
    """The same algorithm as the master, by hand over FMPy's ``FMU2Slave`` calls.

    Per step: the direct-feedthrough FMUs in dependency order (inputs copied in, set, outputs
    read), the others' inputs set, every FMU ``doStep`` and the non-feedthrough ones read.

    Parameters
    ----------
    spec : PeerSystem
    duration, step : float
        Simulated time and communication step [s].

    Returns
    -------
    dict
        ``cpu_seconds``, ``wall_seconds``, ``steps``, ``values`` (connected sources' histories).
    """
    n = int(math.ceil(duration / step - 1e-9))
    inputs: dict[str, list[str]] = {name: [] for name in spec.fmus}
    for _, dst in spec.connections:
        inst, var = dst.split(".", 1)
        inputs[inst].append(var)
    starts: dict[str, dict[str, float]] = {name: {} for name in spec.fmus}
    for key, value in spec.start.items():
        inst, var = key.split(".", 1)
        starts[inst][var] = value
    fmus = {name: _HandFMU(name, p, inputs[name], 0.0, starts[name]) for name, p in spec.fmus.items()}
    try:
        return _hand_run(spec, fmus, n, step)
    finally:
        for f in fmus.values():
            f.close()


def _hand_run(spec: PeerSystem, fmus: dict[str, _HandFMU], n: int, step: float) -> dict[str, Any]:
    copies: dict[str, list[tuple[np.ndarray, int, np.ndarray, int]]] = {name: [] for name in fmus}
    for src, dst in spec.connections:
        si, sv = src.split(".", 1)
        ti, tv = dst.split(".", 1)
        s, d = fmus[si], fmus[ti]
        copies[ti].append((d.inp, d.inputs.index(tv), s.out, s.outputs.index(sv)))
    for f in fmus.values():
        f.fmu.enterInitializationMode()
        f.fmu.exitInitializationMode()
        f.fmu.fmi2GetReal(f.fmu.component, f.vr_out, len(f.outputs), f.val_out)

    def calls(f: _HandFMU) -> tuple[Any, ...]:
        c, m = f.fmu.component, f.fmu
        return (
            c,
            m.fmi2SetReal,
            f.vr_in,
            len(f.inputs),
            f.val_in,
            m.fmi2GetReal,
            f.vr_out,
            len(f.outputs),
            f.val_out,
        )

    ft = [(calls(f), copies[k]) for k, f in fmus.items() if f.feedthrough]
    rest = [(calls(f), copies[k]) for k, f in fmus.items() if not f.feedthrough and f.inputs]
    steppers = [(calls(f), f.fmu.fmi2DoStep, not f.feedthrough) for f in fmus.values()]
    sources = sorted({src for src, _ in spec.connections})
    cols = []
    for src in sources:
        inst, var = src.split(".", 1)
        cols.append((fmus[inst].out, fmus[inst].outputs.index(var)))
    rec = np.empty((n + 1, len(cols)))

    def loop() -> None:
        for k in range(n + 1):
            for (c, set_real, vi, ni, xi, get_real, vo, no, xo), cps in ft:
                for d, di, src, si in cps:
                    d[di] = src[si]
                set_real(c, vi, ni, xi)
                get_real(c, vo, no, xo)
            for (c, set_real, vi, ni, xi, _, _, _, _), cps in rest:
                for d, di, src, si in cps:
                    d[di] = src[si]
                set_real(c, vi, ni, xi)
            for j, (arr, i) in enumerate(cols):
                rec[k, j] = arr[i]
            if k == n:
                break
            t = k * step
            for (c, _, _, _, _, get_real, vo, no, xo), do_step, read in steppers:
                do_step(c, t, step, 1)
                if read:
                    get_real(c, vo, no, xo)

    out = _timed(loop, n)
    out["values"] = {s: rec[:, j].copy() for j, s in enumerate(sources)}
    return out


def run_libcosim(spec: PeerSystem, duration: float, step: float) -> dict[str, Any]:
    """The system in libcosim (``libcosimpy``): its fixed-step algorithm, no observer.

    Parameters
    ----------
    spec : PeerSystem
    duration, step : float
        Simulated time and communication step [s].

    Returns
    -------
    dict
        ``cpu_seconds``, ``wall_seconds``, ``steps``.

    Raises
    ------
    ImportError
        ``libcosimpy`` is not installed.
    """
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.FATAL)
    with _native_stdout_to_stderr():  # libcosim logs on stdout: keep `--json` one object
        return _libcosim_run(spec, duration, step, CosimExecution, CosimLocalSlave, read_model_description)


@contextlib.contextmanager
def _native_stdout_to_stderr() -> Iterator[None]:
    """Within the block, what native code writes on file descriptor 1 goes to descriptor 2."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _libcosim_run(
    spec: PeerSystem, duration: float, step: float, execution: Any, local_slave: Any, model_description: Any
) -> dict[str, Any]:
    """The body of :func:`run_libcosim` (libcosimpy's classes passed in)."""
    CosimExecution, CosimLocalSlave, read_model_description = execution, local_slave, model_description
    n = int(math.ceil(duration / step - 1e-9))
    ex = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
    index, slaves, vrs = {}, [], {}
    for name, path in spec.fmus.items():
        slave = CosimLocalSlave(fmu_path=str(path), instance_name=name)
        slaves.append(slave)
        index[name] = ex.add_local_slave(local_slave=slave)
        vrs[name] = {v.name: v.valueReference for v in read_model_description(str(path)).modelVariables}
    for src, dst in spec.connections:
        si, sv = src.split(".", 1)
        ti, tv = dst.split(".", 1)
        ex.connect_real_variables(index[si], vrs[si][sv], index[ti], vrs[ti][tv])
    for key, value in spec.start.items():
        inst, var = key.split(".", 1)
        ex.real_initial_value(index[inst], vrs[inst][var], float(value))
    ok = _timed(lambda: ex.step(step_count=n), n)
    if not ok["values"]:
        raise RuntimeError(f"libcosim failed to step the {spec.name} system")
    ok["values"] = None
    del slaves
    return ok


def libcosim_missing() -> str | None:
    """Why libcosim cannot be run here, or None when ``libcosimpy`` imports.

    Returns
    -------
    str or None
        The import error and the command that installs it (``pip install libcosimpy``), or None.
    """
    try:
        import libcosimpy  # noqa: F401
    except ImportError as exc:
        return f"libcosimpy is not importable ({exc}); pip install libcosimpy"
    return None
