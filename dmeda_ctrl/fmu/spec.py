"""What goes into an FMU: the variables and the CasADi model function.

A :class:`ModelSpec` is the FMI-independent description of an exported model:
continuous states (exported as outputs with ``initial="exact"``, so their start values are
settable), inputs, tunable parameters, calculated outputs and one CasADi Function

``eval(t, x, u, p) -> (xdot, y)``

from which the FMI 3.0 and FMI 2.0, Model Exchange and Co-Simulation binaries are all
generated. Value references are fixed by the layout (see ``c/dmeda_core.h``): 0 = time,
then states, state derivatives, inputs, parameters, calculated outputs.

The specs of the toolbox's own models (plant, closed loop, controller) are built in
:mod:`.robot`; any user model (a CasADi ``ode(x, u, p)`` Function with names) in :mod:`.ode`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.layouts import NAME_PATTERN

from .units import parse_unit

__all__ = ["FMUVariable", "ModelSpec", "GROUPS", "RESERVED_NAMES"]

#: The variable groups of a spec, in value-reference order (also export_model's argument names).
GROUPS = ("states", "inputs", "parameters", "outputs")
#: Names an exported variable may not have (``time`` is the independent variable).
RESERVED_NAMES = frozenset({"time"})


@dataclass(frozen=True)
class FMUVariable:
    """One scalar Float64 variable of an exported FMU.

    Parameters
    ----------
    name : str
        FMI variable name (an identifier: letters, digits, ``_``).
    start : float
        Start value (states, inputs) or default (parameters); unused for outputs.
    description : str
        One line for the modelDescription.
    unit : str
        Unit in FMI notation (``""``: none), declared in ``UnitDefinitions``.
    minimum, maximum : float, optional
        Declared ``min``/``max`` (inclusive; ``None``: not declared).
    """

    name: str
    start: float = 0.0
    description: str = ""
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None


def _check_names(spec: ModelSpec) -> None:
    owner: dict[str, str] = {}
    for group in GROUPS:
        for v in getattr(spec, group):
            if not isinstance(v.name, str) or not NAME_PATTERN.match(v.name):
                raise FMUInputError(
                    f"{group}: illegal FMI variable name {v.name!r} (use letters, digits and _, "
                    "not starting with a digit)"
                )
            if v.name in RESERVED_NAMES:
                raise FMUInputError(f"{group}: the name {v.name!r} is reserved for the independent variable")
            if v.name in owner:
                where = "twice" if owner[v.name] == group else f"also in {owner[v.name]}"
                raise FMUInputError(f"{group}: variable name {v.name!r} is used {where}")
            owner[v.name] = group
            if not math.isfinite(v.start):
                raise FMUInputError(f"{group}: start value of {v.name!r} is not finite ({v.start!r})")
            if (v.minimum is not None and v.start < v.minimum) or (
                v.maximum is not None and v.start > v.maximum
            ):
                raise FMUInputError(
                    f"{group}: start value of {v.name!r} ({v.start:g}) lies outside its declared range "
                    f"[{v.minimum}, {v.maximum}]"
                )
            if v.unit:
                parse_unit(v.unit, f"{group} entry {v.name!r}")


@dataclass(frozen=True)
class ModelSpec:
    """FMI-independent description of a model to export.

    Parameters
    ----------
    identifier : str
        Model identifier (C identifier; also the shared-library name).
    description : str
        One-line description written into ``modelDescription.xml``.
    states, inputs, parameters, outputs : tuple of FMUVariable
        Continuous states (with start values), inputs, tunable parameters, calculated outputs.
    function : casadi.Function
        ``eval(t, x, u, p) -> (xdot, y)``.
    stop_time, start_time : float
        Default experiment stop and start time [s].
    discrete_step : casadi.Function, optional
        ``step(x, u, p) -> x_next``: a discrete-time model (a sampled controller).  Its FMU is
        Co-Simulation only, the states change once per period (the export's ``fixed_step``)
        by this map with the inputs held, ``function`` gives the outputs (its ``xdot`` is 0),
        and a communication step must be a whole number of periods.

    Raises
    ------
    FMUInputError
        Illegal, reserved or colliding names, non-finite start values, unknown units, or
        a function whose shapes do not match the variables (one line naming the group).
    """

    identifier: str
    description: str
    states: tuple[FMUVariable, ...]
    inputs: tuple[FMUVariable, ...]
    parameters: tuple[FMUVariable, ...]
    outputs: tuple[FMUVariable, ...]
    function: ca.Function
    stop_time: float = 10.0
    start_time: float = 0.0
    discrete_step: ca.Function | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.identifier, str) or not NAME_PATTERN.match(self.identifier):
            raise FMUInputError(
                f"identifier: FMU model identifier must be a C identifier, got {self.identifier!r}"
            )
        _check_names(self)
        if not (math.isfinite(self.start_time) and math.isfinite(self.stop_time)) or (
            self.stop_time <= self.start_time
        ):
            raise FMUInputError(
                f"stop_time: the default experiment needs finite start < stop, got "
                f"{self.start_time!r} .. {self.stop_time!r}"
            )
        f = self.function
        sizes = [f.numel_in(i) for i in range(f.n_in())]
        want = [1, len(self.states), len(self.inputs), len(self.parameters)]
        if f.n_in() != 4 or sizes != want:
            raise FMUInputError(
                f"model function must take (t[1], x[{want[1]}], u[{want[2]}], p[{want[3]}]), "
                f"got inputs of sizes {sizes}"
            )
        if f.n_out() != 2 or f.numel_out(0) != len(self.states) or f.numel_out(1) != len(self.outputs):
            raise FMUInputError(
                f"model function must return (xdot[{len(self.states)}], y[{len(self.outputs)}])"
            )
        d = self.discrete_step
        if d is not None and (
            not isinstance(d, ca.Function)
            or d.n_in() != 3
            or [d.numel_in(i) for i in range(3)] != want[1:]
            or d.n_out() != 1
            or d.numel_out(0) != len(self.states)
        ):
            raise FMUInputError(
                f"discrete_step must be a Function (x[{want[1]}], u[{want[2]}], p[{want[3]}]) -> x_next[{want[1]}]"
            )

    def variables(self) -> tuple[FMUVariable, ...]:
        """States, inputs, parameters and outputs (derivatives and time excluded).

        Returns
        -------
        tuple of FMUVariable
            The FMU's scalar variables in value-reference order.
        """
        return self.states + self.inputs + self.parameters + self.outputs

    # value-reference layout (mirrors c/dmeda_core.h)
    @property
    def vr_states(self) -> int:
        """Value reference of the first state."""
        return 1

    @property
    def vr_derivatives(self) -> int:
        """Value reference of the first state derivative."""
        return 1 + len(self.states)

    @property
    def vr_inputs(self) -> int:
        """Value reference of the first input."""
        return 1 + 2 * len(self.states)

    @property
    def vr_parameters(self) -> int:
        """Value reference of the first parameter."""
        return self.vr_inputs + len(self.inputs)

    @property
    def vr_outputs(self) -> int:
        """Value reference of the first calculated output."""
        return self.vr_parameters + len(self.parameters)

    @property
    def n_values(self) -> int:
        """Length of the value array (time included)."""
        return self.vr_outputs + len(self.outputs)

    def value_reference(self, name: str) -> int:
        """Value reference of variable *name* (``der(x)`` for a state derivative).

        Parameters
        ----------
        name : str
            Variable name.

        Returns
        -------
        int
            The number the FMU's C code uses for the variable.
        """
        if name == "time":
            return 0
        for base, group in (
            (self.vr_states, self.states),
            (self.vr_inputs, self.inputs),
            (self.vr_parameters, self.parameters),
            (self.vr_outputs, self.outputs),
        ):
            for i, v in enumerate(group):
                if v.name == name:
                    return base + i
        for i, v in enumerate(self.states):
            if name == f"der({v.name})":
                return self.vr_derivatives + i
        raise FMUInputError(f"no FMU variable called {name!r} in {self.identifier}")

    def start_vector(self) -> list[float]:
        """Start values of the whole value array, indexed by value reference.

        Returns
        -------
        list of float
            One start value per value reference (the FMU's initial value array).
        """
        values = [0.0] * self.n_values
        values[0] = float(self.start_time)
        for base, group in (
            (self.vr_states, self.states),
            (self.vr_inputs, self.inputs),
            (self.vr_parameters, self.parameters),
        ):
            for i, v in enumerate(group):
                values[base + i] = float(v.start)
        return values

    def dependencies(self) -> dict[str, list[tuple[list[int], list[int]]]]:
        """Structural dependencies of derivatives and outputs on states and inputs.

        Returns
        -------
        dict
            ``"derivatives"`` and ``"outputs"``: one ``(state indices, input indices)``
            pair per derivative/output, from the sparsity of CasADi's Jacobian.
        """
        f = self.function

        def rows(oind: int, iind: int) -> list[list[int]]:
            out: list[list[int]] = [[] for _ in range(f.numel_out(oind))]
            if f.numel_out(oind) and f.numel_in(iind):
                for r, c in zip(*f.jac_sparsity(oind, iind).get_triplet()):
                    out[r].append(int(c))
            return [sorted(set(r)) for r in out]

        return {
            key: list(zip(rows(oind, 1), rows(oind, 2))) for key, oind in (("derivatives", 0), ("outputs", 1))
        }
