"""A system of FMUs and native blocks, co-simulated at a fixed communication step.

:class:`System` couples blocks (:mod:`.blocks`: FMUs of FMI 2.0/3.0, ME or CS, with scalar
and FMI 3 array variables; native CasADi blocks such as the toolbox's controllers; time
signals) through connections named ``"instance.variable"``::

    sys = System(
        [FMUBlock("plant", "robot.fmu"), controller_block(loop, "ctrl")],
        connections=[("plant.x", "ctrl.x"), ..., ("ctrl.tau_r", "plant.tau_r"), ...],
        parameters={"plant.mass": 25.0},
    )
    res = sys.run(duration=10.0, step=1e-3)

Everything is checked before the first step, each problem a one-line
:class:`~dmeda_ctrl.errors.FMUInputError` naming the connection: unknown names (with "did
you mean"), output → input only (a parameter cannot be driven after initialisation), one
source per input, matching types and array shapes, parameters/start values settable and
within their declared range. An algebraic loop (a cycle of direct-feedthrough dependencies)
is solved at each communication point by Newton iteration on its tearing variables
(:mod:`.algebraic`; ``algebraic_loops="refuse"`` rejects it with the cycle named instead).

Master algorithm (``coupling="zoh"``): inputs are held over each communication step [t_k,
t_k + h]. At t_k the blocks with direct feedthrough are evaluated in dependency order (so
a controller sees the plant output of t_k and the plant gets that controller's output at
t_k), every input is sent, the outputs are recorded, and each block advances: CS FMUs by
``doStep``; ME FMUs by the master's ME solver with events (:mod:`.events`: RK4 sub-steps or
CVODE); native blocks by one RK4 step with held inputs. ``order="jacobi"`` advances all
blocks from the values of t_k; ``order="gauss-seidel"`` advances them one after the other
in the given order, each from the latest outputs of those before it. With ``threads > 1``
the advances of one step run on several threads where the order allows it (:mod:`.parallel`),
with the same numbers.
``coupling="stage"`` (ME FMUs, native blocks and signals only) integrates the whole system
monolithically with RK4, exchanging values at every RK4 stage: the coupled ODE without
zero-order hold.

A run ends at its stop time: when the step does not divide the duration, the last step is
shortened (a Co-Simulation FMU declaring ``canHandleVariableCommunicationStepSize="false"``
refuses that before anything runs; native blocks rebuild their fixed-step RK4 for it).
Outputs are recorded at every communication point (CSV columns ``time,<instance>.<output>``).
A run whose values become non-finite raises :class:`~dmeda_ctrl.errors.DivergenceError`
(:func:`~dmeda_ctrl.fmu.results.check_finite`); a terminate request or a discarded step of
an FMU ends the run early with what was computed so far (:attr:`SystemResult.stopped`).
The run itself is :mod:`.runner` (the loop) on a :mod:`.plan` (prepared once).

Algebraic loops (``algebraic_loops="solve"``, the default): each loop is torn at the
feedthrough inputs of a few of its blocks and solved, where the feedthrough blocks are
evaluated (at initialisation and at every communication point, under both orders and the
stage coupling), by Newton iteration from the previous point's solution, with the loop's
Jacobian chained from the blocks' own derivatives (:mod:`.loopjac`: FMI 2/3 directional
derivatives, CasADi for native blocks) or else by forward differences (kept while it
contracts), to ``loop_tolerance`` within ``loop_iterations``. A loop without a solution
there (a singular Jacobian, non-finite values, no convergence) stops the run with
:class:`~dmeda_ctrl.errors.AlgebraicLoopError` (CLI exit 1) naming the loop, its tearing
variables, the time and the residual; a loop through Integer/Boolean signals is refused
before the run. ``meta["algebraic_loops"]`` counts the solves, iterations and evaluations.
Parallel stepping (``threads > 1``): the ``doStep`` calls of a step run on several threads
(Jacobi: all of them; Gauss–Seidel: waves that keep the sequence's reads, :mod:`.parallel`).
An all-FMI-2-CS system steps them on the compiled loop's own worker threads (:mod:`.cloop`:
a hand-over costs some microseconds, so FMUs of a few microseconds a step gain); systems with
ME FMUs or native blocks use a Python thread pool (some 40 microseconds a hand-over on a
virtual machine). Systems with an algebraic loop run
the Python loop, which the compiled one does not do (``meta["loop"]`` says which ran).
"""

from __future__ import annotations

import difflib
import fnmatch
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from dmeda_ctrl._lazy import moved_names
from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import require_choice, require_positive

from .algebraic import find_algebraic_loop, find_loops
from .block_base import Block
from .blocks import FMUBlock
from .events import SOLVERS
from .native import NativeBlock, SignalBlock
from .results import SystemResult, result_format
from .runner import run_system

__all__ = [
    "Connection",
    "System",
    "SystemOptions",
    "SystemResult",
    "ORDERS",
    "COUPLINGS",
    "ALGEBRAIC_LOOPS",
    "find_algebraic_loop",
    "last_step_length",
]

ORDERS = ("jacobi", "gauss-seidel")
COUPLINGS = ("zoh", "stage")
#: What the master does with an algebraic loop: solve it by Newton iteration, or refuse it.
ALGEBRAIC_LOOPS = ("solve", "refuse")


@dataclass(frozen=True)
class Connection:
    """A connection ``source -> target`` between ``instance.variable`` names.

    Attributes
    ----------
    source, target : str
    """

    source: str
    target: str

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


@dataclass(frozen=True)
class SystemOptions:
    """How a system is run.

    Attributes
    ----------
    order : {"jacobi", "gauss-seidel"}
        Advancing order of the blocks (see the module docstring).
    coupling : {"zoh", "stage"}
        Zero-order hold between communication points, or monolithic RK4 (ME/native only).
    solver : {"rk4", "cvode"}
        Master-side solver of ME FMUs.
    me_step : float or None
        RK4 sub-step of ME FMUs [s] (default: the communication step).
    tolerance : float
        Relative tolerance of CVODE.
    event_tolerance : float
        Time [s] to which RK4 locates state events.
    fmu_tolerance : float or None
        Tolerance passed to the FMUs at initialisation (None: undefined).
    timeout : float or None
        Wall-time limit of a run [s].
    sequence : tuple of str
        Gauss–Seidel order of the instances (default: the order of the blocks).
    record : tuple of str
        Patterns (``fnmatch``, e.g. ``"plant.*"``, ``"*.x"``) of the FMU outputs read and
        recorded at each communication point, besides the connected ones (always read).
        Empty (default): the connected outputs and the outputs of type Float64/Float32
        (FMI 2 Real) — Int/Boolean/String/Enumeration outputs nobody reads cost foreign
        calls at every step. Native and signal block outputs are always recorded.
    algebraic_loops : {"solve", "refuse"}
        A cycle of direct-feedthrough dependencies is solved at each communication point
        (and at initialisation) by Newton iteration on its tearing variables
        (:mod:`~dmeda_ctrl.fmu.algebraic`), or refused before the run as before.
    loop_tolerance : float
        Newton converges when every residual ``|r_i| <= loop_tolerance · max(1, |x_i|)``.
    loop_iterations : int
        Newton iterations allowed per loop and communication point.
    threads : int
        Threads stepping the Co-Simulation FMUs of one communication step concurrently
        (:mod:`~dmeda_ctrl.fmu.parallel`; ME FMUs and native blocks step on the calling
        thread); at most as many as CS FMUs can step together, at most the ``workers``
        limit (``DMEDA_MAX_WORKERS``). Results are bitwise those of one thread.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> options = dc.SystemOptions(order="gauss-seidel", sequence=("plant", "ctrl"))
    >>> options.coupling, options.solver
    ('zoh', 'rk4')
    """

    order: str = "jacobi"
    coupling: str = "zoh"
    solver: str = "rk4"
    me_step: float | None = None
    tolerance: float = 1e-6
    event_tolerance: float = 1e-12
    fmu_tolerance: float | None = None
    timeout: float | None = None
    sequence: tuple[str, ...] = ()
    record: tuple[str, ...] = ()
    algebraic_loops: str = "solve"
    loop_tolerance: float = 1e-10
    loop_iterations: int = 50
    threads: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.record, str) or not all(isinstance(p, str) and p for p in self.record):
            raise FMUInputError(f"record must be a sequence of patterns, got {self.record!r}")
        object.__setattr__(self, "record", tuple(self.record))
        require_choice("order", self.order, ORDERS, error=FMUInputError)
        require_choice("coupling", self.coupling, COUPLINGS, error=FMUInputError)
        require_choice("solver", self.solver, SOLVERS, error=FMUInputError)
        for name in ("me_step", "fmu_tolerance", "timeout"):
            if getattr(self, name) is not None:
                require_positive(name, getattr(self, name), error=FMUInputError)
        require_positive("tolerance", self.tolerance, error=FMUInputError)
        require_positive("event_tolerance", self.event_tolerance, error=FMUInputError)
        require_choice("algebraic_loops", self.algebraic_loops, ALGEBRAIC_LOOPS, error=FMUInputError)
        require_positive("loop_tolerance", self.loop_tolerance, error=FMUInputError)
        for name in ("loop_iterations", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise FMUInputError(f"{name} must be an integer >= 1, got {value!r}")
        check_limit("workers", self.threads, f"threads = {self.threads}")
        if self.threads > 1 and self.coupling == "stage":
            raise FMUInputError(
                "threads > 1 step the blocks of a communication step concurrently (coupling 'zoh'); "
                "coupling 'stage' integrates them as one system"
            )


def _split(name: str, what: str) -> tuple[str, str]:
    inst, dot, var = str(name).partition(".")
    if not dot or not inst or not var:
        raise FMUInputError(f"{what}: expected 'instance.variable', got {name!r}")
    return inst, var


def _hint(name: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class System:
    """Blocks, connections, parameters and start values; :meth:`run` co-simulates them.

    Parameters
    ----------
    blocks : sequence of Block
        FMU, native and signal blocks (unique instance names).
    connections : iterable of Connection or (source, target) pairs
        ``"instance.output" -> "instance.input"``.
    parameters, start : mapping, optional
        ``"instance.name" -> value`` (lists for arrays), set before initialisation.
    options : SystemOptions, optional
        Master options.

    See Also
    --------
    SystemOptions : How the blocks are advanced.
    dmeda_ctrl.fmu.native.NativeBlock, dmeda_ctrl.fmu.blocks.FMUBlock : The blocks.
    dmeda_ctrl.fmu.systemfile.load_system : A system from a TOML or SSP file.

    Examples
    --------
    A mass-spring plant and a proportional controller ``F = -kp x``, two native blocks
    (FMUBlocks connect the same way):

    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> x, u, t, p = ca.SX.sym("x", 2), ca.SX.sym("F"), ca.SX.sym("t"), ca.SX.sym("p", 0)
    >>> spring = ca.Function("spring", [x, u, t, p], [x[0], ca.vertcat(x[1], (u - 8 * x[0]) / 2)])
    >>> plant = dc.NativeBlock("plant", spring, inputs=["F"], outputs=["x"], states=["x", "v"],
    ...                        x0=[1.0, 0.0])
    >>> e, none, kp = ca.SX.sym("e"), ca.SX.sym("s", 0), ca.SX.sym("kp")
    >>> law = ca.Function("p_control", [none, e, t, kp], [-kp * e, none])
    >>> controller = dc.NativeBlock("ctrl", law, inputs=["x"], outputs=["F"], states=[],
    ...                             parameters=["kp"], p0=[8.0])
    >>> with dc.System([plant, controller], [("plant.x", "ctrl.x"), ("ctrl.F", "plant.F")]) as system:
    ...     result = system.run(1.0, 0.001)
    >>> x_end = result.outputs["plant.x"][-1]        # ẍ = -(8 + 8) x / 2: x = cos(√8 t)
    >>> round(float(x_end), 2), result.complete
    (-0.95, True)
    """

    def __init__(
        self,
        blocks: Sequence[Block],
        connections: Iterable[Connection | tuple[str, str]] = (),
        parameters: Mapping[str, Any] | None = None,
        start: Mapping[str, Any] | None = None,
        options: SystemOptions | None = None,
    ) -> None:
        self.blocks: dict[str, Block] = {}
        for b in blocks:
            if b.name in self.blocks:
                raise FMUInputError(f"duplicate instance name {b.name!r}")
            self.blocks[b.name] = b
        self.connections = [c if isinstance(c, Connection) else Connection(*c) for c in connections]
        self.parameters = dict(parameters or {})
        self.start = dict(start or {})
        self.options = options or SystemOptions()
        self.cleanup: list[Any] = []
        #: the parsed file it was built from (:class:`~dmeda_ctrl.fmu.systemspec.SystemSpec`,
        #: set by :func:`~dmeda_ctrl.fmu.systemfile.build_system`; None when built in Python):
        #: the SSD's nested systems and connector units, which :meth:`to_ssp` writes back
        self.spec: Any = None
        self._checked = False

    # ---- context manager --------------------------------------------------------------
    def __enter__(self) -> System:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def to_ssp(
        self,
        path: Any,
        duration: float | None = None,
        step: float | None = None,
        start_time: float = 0.0,
        nested: bool | None = None,
    ) -> Any:
        """Write the system (FMU blocks only) as an ``.ssp`` archive; see :func:`~dmeda_ctrl.fmu.ssp_export.write_ssp`.

        Parameters
        ----------
        path : path
            The archive.
        duration, step : float, optional
            Default experiment: simulated time and communication step [s].
        start_time : float
            Start time [s].
        nested : bool or None
            None (default): the nested systems of the SSD the system was read from, as written,
            else one flat ``ssd:System``; False: flat (libcosim reads no nested systems);
            True: nested, refused for a system without them.

        Returns
        -------
        Path
            *path*.
        """
        from .ssp_export import write_ssp

        return write_ssp(self, path, duration, step, start_time, nested=nested)

    def close(self) -> None:
        """Free every FMU instance and extraction folder (idempotent)."""
        for b in self.blocks.values():
            b.close()
        while self.cleanup:
            self.cleanup.pop()()

    # ---- checks -----------------------------------------------------------------------
    def _resolve(self, name: str, what: str) -> tuple[Block, str]:
        inst, var = _split(name, what)
        block = self.blocks.get(inst)
        if block is None:
            raise FMUInputError(f"{what}: unknown instance {inst!r}{_hint(inst, self.blocks)}")
        if var not in block.variables:
            raise FMUInputError(f"{what}: {inst} has no variable {var!r}{_hint(var, block.variables)}")
        return block, var

    def check(self) -> None:
        """Check names, causality, types, shapes, parameters, start values and loops.

        Raises
        ------
        FMUInputError
            The first problem, naming the connection or value.
        """
        if not self.blocks:
            raise FMUInputError("a system needs at least one block")
        targets: dict[str, Connection] = {}
        for c in self.connections:
            self._check_connection(c, targets)
        for name, value in self.parameters.items():
            block, var = self._resolve(name, f"parameter {name!r}")
            _settable(block, "parameter", var)
            block.set_parameter(var, value)  # type: ignore[attr-defined]
        for name, value in self.start.items():
            block, var = self._resolve(name, f"start value {name!r}")
            _settable(block, "start", var)
            block.set_start(var, value)  # type: ignore[attr-defined]
        loop = find_algebraic_loop(list(self.blocks.values()), self.connections)
        if loop is not None and self.options.algebraic_loops == "solve":
            self._check_loops()
        elif loop is not None:
            through = sorted({n.split(".")[0] for n in loop})
            raise FMUInputError(
                f"algebraic loop: {' -> '.join(loop)} (direct feedthrough in {', '.join(through)}); "
                "break it with a block whose outputs do not depend directly on its inputs"
            )
        for b in self.blocks.values():
            if isinstance(b, FMUBlock):
                b.connect_inputs(
                    [var for c in self.connections for inst, var in [_split(c.target, "")] if inst == b.name]
                )
        self._select_outputs()
        if self.options.coupling == "stage":
            bad = [b.name for b in self.blocks.values() if getattr(b, "interface", "ME") == "CS"]
            if bad:
                raise FMUInputError(
                    f"coupling 'stage' needs Model Exchange FMUs; {', '.join(bad)} is Co-Simulation"
                )
        self._checked = True

    def _check_loops(self) -> None:
        """Every tearing variable of a loop to solve must be a Float64/Float32 (Real) input."""
        for lp in find_loops(list(self.blocks.values()), self.connections):
            for name in lp.tearing:
                inst, var = _split(name, "")
                kind = self.blocks[inst].variables[var].type
                if kind not in ("Float64", "Float32"):
                    raise FMUInputError(
                        f"{lp.describe()}: the tearing variable {name} is {kind}; Newton iteration "
                        "solves loops through Real (Float64/Float32) signals only; break the loop "
                        "with a block whose outputs do not depend directly on its inputs"
                    )

    def _select_outputs(self) -> None:
        """Tell each FMU which outputs to read: connected ones and those *record* selects."""
        patterns = self.options.record
        used = dict.fromkeys(patterns, False)
        for b in self.blocks.values():
            if not isinstance(b, FMUBlock):
                continue
            names = {var for c in self.connections for inst, var in [_split(c.source, "")] if inst == b.name}
            for o in b.outputs:
                hits = [p for p in patterns if fnmatch.fnmatchcase(f"{b.name}.{o}", p)]
                used.update(dict.fromkeys(hits, True))
                if hits or (not patterns and b.variables[o].type in ("Float64", "Float32")):
                    names.add(o)
            b.select_outputs(sorted(names))
        unused = [p for p, hit in used.items() if not hit]
        if unused:
            raise FMUInputError(
                f"record pattern {unused[0]!r} matches no FMU output (patterns match 'instance.output')"
            )

    def _check_connection(self, c: Connection, targets: dict[str, Connection]) -> None:
        what = f"connection {c}"
        src, sv = self._resolve(c.source, what)
        dst, dv = self._resolve(c.target, what)
        sp, dp = src.variables[sv], dst.variables[dv]
        if sp.causality != "output":
            raise FMUInputError(f"{what}: source {c.source} is not an output (causality {sp.causality})")
        if dp.causality in ("parameter", "structuralParameter", "calculatedParameter"):
            raise FMUInputError(
                f"{what}: target {c.target} is a parameter, which cannot be driven after initialisation; "
                "connect outputs to inputs (set parameters with [parameters])"
            )
        if dp.causality != "input":
            raise FMUInputError(f"{what}: target {c.target} is not an input (causality {dp.causality})")
        if "Clock" in (sp.type, dp.type) or "Binary" in (sp.type, dp.type):
            raise FMUInputError(
                f"{what}: {sp.type if sp.type in ('Clock', 'Binary') else dp.type} variables are not supported"
            )
        if sp.type != dp.type:
            raise FMUInputError(f"{what}: type mismatch ({c.source} is {sp.type}, {c.target} is {dp.type})")
        if sp.shape != dp.shape:
            raise FMUInputError(
                f"{what}: shape mismatch ({c.source} {list(sp.shape)}, {c.target} {list(dp.shape)})"
            )
        if c.target in targets:
            raise FMUInputError(f"{what}: {c.target} is already driven by {targets[c.target].source}")
        targets[c.target] = c

    # ---- running ----------------------------------------------------------------------
    def run(
        self,
        duration: float,
        step: float,
        start_time: float = 0.0,
        csv: str | os.PathLike[str] | None = None,
    ) -> SystemResult:
        """Co-simulate from *start_time* for *duration* at communication step *step*.

        Parameters
        ----------
        duration : float
            Simulated time [s]. When *step* does not divide it, the last step is shortened
            so that the run ends at ``start_time + duration`` (as FMPy and OMSimulator do).
        step : float
            Communication step [s].
        start_time : float
            Start time [s].
        csv : path, optional
            Write :meth:`SystemResult.columns` to this ``.csv`` file while stepping: each
            checked chunk of recorded rows is formatted by a writer thread (on a second core,
            beside the stepping) into a temporary file, renamed into place when the run ends
            complete or terminated by an FMU (the writer renames it as the result is built);
            the same text as :meth:`SystemResult.to_csv`.  A divergence, an exception while
            stepping or a discarded step leaves no file.  Facts in
            ``meta["csv"]``; the writer thread's CPU time counts in ``meta["loop_cpu_seconds"]``
            (the process's).

        Returns
        -------
        SystemResult
            The communication times, every block output and native state at those times, and
            how the run ended.

        Raises
        ------
        FMUInputError
            Bad times, a shortened last step that a Co-Simulation FMU cannot take
            (``canHandleVariableCommunicationStepSize="false"``), or a *csv* path whose
            suffix is not ``.csv``, before anything runs.
        """
        duration = require_positive("duration", duration, error=FMUInputError)
        step = require_positive("step", step, error=FMUInputError)
        # relative slack: a step equal to the duration up to rounding is one whole step
        if step > duration * (1 + 1e-12):
            raise FMUInputError(f"step ({step:g} s) must not exceed the duration ({duration:g} s)")
        n_steps = int(math.ceil(duration / step - 1e-9))  # - 1e-9: 1.0 / 0.1 is 10, not 11 steps
        check_limit("samples", n_steps + 1, f"co-simulating {duration:g} s at a step of {step:g} s")
        t0 = float(start_time)
        last = last_step_length(t0, duration, step, n_steps)
        if last != step:
            fixed = [b.name for b in self.blocks.values() if not b.variable_step]
            if fixed:
                raise FMUInputError(
                    f"the duration {duration:g} s is not a whole number of steps of {step:g} s and "
                    f"{', '.join(fixed)} cannot take the shortened last step of {last:.6g} s "
                    "(canHandleVariableCommunicationStepSize is false); choose a step that divides "
                    "the duration"
                )
        if csv is not None and result_format(csv, "csv") != "csv":
            raise FMUInputError(
                f"csv={os.fspath(csv)!r}: the file written while stepping is a .csv "
                "(write .npz or .mat after the run with SystemResult.to_csv)"
            )
        if not self._checked:
            self.check()
        return run_system(self, t0, step, n_steps, last, csv=csv)


def last_step_length(t0: float, duration: float, step: float, n_steps: int) -> float:
    """Length of the last of *n_steps* communication steps ending at ``t0 + duration``.

    Parameters
    ----------
    t0, duration, step : float
        Start time, simulated time and communication step [s].
    n_steps : int
        ``ceil(duration / step)`` (to rounding).

    Returns
    -------
    float
        *step* when it divides the duration to 1e-9 of a step (the grid is
        ``t0 + k·step`` as before), else ``t0 + duration - (t0 + (n_steps - 1)·step)``.
    """
    t_last = t0 + (n_steps - 1) * step
    last = (t0 + duration) - t_last
    return step if last >= step * (1 - 1e-9) else last


def _settable(block: Block, what: str, var: str) -> None:
    if isinstance(block, SignalBlock):
        raise FMUInputError(f"{what} of {block.name}.{var}: signal blocks have no {what} values")
    if not isinstance(block, (FMUBlock, NativeBlock)):
        raise FMUInputError(f"{what} of {block.name}.{var}: not supported for {block.kind} blocks")


#: Names that moved (importable from here for one more release): the run-time checks to
#: :mod:`.results`, the path rule of system files to :mod:`.systemfile`.
__getattr__ = moved_names(
    __name__,
    {
        "check_finite": "dmeda_ctrl.fmu.results",
        "wall_check": "dmeda_ctrl.fmu.results",
        "load_path": "dmeda_ctrl.fmu.systemfile",
    },
)
