"""One export entry point for every resolved ``--model``, the robot included.

:func:`export_loop_fmu` takes a :class:`~dmeda_ctrl.models.entry.ModelLoop` (from
:func:`~dmeda_ctrl.models.entry.resolve_model`, or :func:`~.export.resolve_plant` for the
plant of a model that is not closed) and the kind to export, and dispatches to the kind's
exporter: the continuous plant, closed loop or controller, or with a sample period the
discrete controller.  The robot's exporters are the robot model's implementation of each
kind — its fixed FMU interface (variable names, causalities, the modelDescription other
tools connect to: :mod:`.robot`) — and its ``reference`` and ``disturbance`` are additions
of the robot model; every other model exports through
:func:`~.export.export_model_loop` and
:func:`~.discrete_controller.loop_discrete_controller`.  ``dmeda fmu export`` maps its
arguments to this one call.
"""

from __future__ import annotations

import os
from typing import Any

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.models.model_file import identifier_from

from .build import DEFAULT_FIXED_STEP, ExportResult, interface_of
from .discrete_controller import (
    export_discrete_controller_fmu,
    loop_discrete_controller,
    robot_discrete_controller,
)
from .export import (
    LOOP_KINDS,
    export_closed_loop_fmu,
    export_controller_fmu,
    export_model_loop,
    export_plant_fmu,
)

__all__ = ["check_export_options", "export_loop_fmu"]


def check_export_options(
    kind: str,
    *,
    period: float | None = None,
    interface: str | None = None,
    fixed_step: float | None = None,
    reference: Any = None,
    disturbance: Any = None,
) -> None:
    """Refuse an option the chosen *kind* would ignore, instead of dropping it.

    Parameters
    ----------
    kind : {"plant", "closed-loop", "controller"}
        What is exported (``"model"``: what a model file returns, no loop options).
    period, interface, fixed_step, reference, disturbance : optional
        As for :func:`export_loop_fmu` (None: not given).

    Raises
    ------
    FMUInputError
        A disturbance but for the closed loop, a reference but for the closed loop or the
        controller, a period but for the controller, or with a period a Model Exchange
        interface or an internal step (the FMU steps at the period).
    """
    if disturbance is not None and kind != "closed-loop":
        raise FMUInputError(
            f"--disturbance applies to --kind closed-loop; the {kind} FMU has no disturbance to choose"
        )
    if reference is not None and kind not in ("closed-loop", "controller"):
        raise FMUInputError(f"--reference applies to --kind closed-loop or controller, not {kind}")
    if period is None:
        return
    if kind != "controller":
        raise FMUInputError(f"--period applies to --kind controller (the discrete controller), not {kind}")
    if interface is not None and interface_of(interface, 2) == "me":
        raise FMUInputError(
            "--period exports a Co-Simulation FMU (its communication step is T): drop --interface me"
        )
    if fixed_step is not None:
        raise FMUInputError("--fixed-step does not apply with --period: the FMU steps at T")


def export_loop_fmu(
    ml: Any,
    kind: str,
    path: str | os.PathLike[str],
    *,
    fmi: Any = 3,
    interface: str | None = None,
    fixed_step: float | None = None,
    period: float | None = None,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
    reference: Any = None,
    disturbance: Any = None,
) -> ExportResult:
    """Export the plant, the closed loop or the controller of a resolved model as a validated FMU.

    Parameters
    ----------
    ml : ModelLoop
        The model: :func:`~dmeda_ctrl.models.entry.resolve_model` (``"robot"``, a built-in,
        ``FILE.py:FUNC``), or :func:`~.export.resolve_plant` for ``plant`` of a model not
        closed with a controller.
    kind : {"plant", "closed-loop", "controller"}
        What to export (see :func:`~.export.export_model_loop`; the robot's:
        :func:`~.export.export_plant_fmu`, :func:`~.export.export_closed_loop_fmu`,
        :func:`~.export.export_controller_fmu`).
    path : path
        Target ``.fmu`` file (written atomically).
    fmi : {3, 2, "3.0", "2.0"}
        FMI version.
    interface : {"me", "cs"}, optional
        Default: Model Exchange for FMI 3, Co-Simulation for FMI 2; with *period* always
        Co-Simulation.
    fixed_step : float, optional
        Internal RK4 step of a Co-Simulation FMU [s] (default 1 ms; not with *period*).
    period : float, optional
        ``controller`` only: export the discrete controller at sample period T [s], a
        Co-Simulation FMU whose communication step is T
        (:func:`~.discrete_controller.export_discrete_controller_fmu`).
    method, form, delay_samples : optional
        With *period*: the ESO's discretisation (zoh, tustin, euler; predictive or current)
        and the computation delay [samples].
    reference : {"line", "circle"}, path or Reference, optional
        Robot only (closed loop, controller): the reference compiled into the FMU
        (default circle).
    disturbance : {"constant", "none", "square"}, optional
        Robot only (closed loop): the plant's disturbance (default constant).

    Returns
    -------
    ExportResult
        The FMU's path, FMI version, interface, variables and the validation's problems
        (none when it passed).

    Raises
    ------
    FMUInputError
        An unknown kind, an option the kind ignores, a robot option for another model, a
        loop without the part to export, an unstable discrete observer.
    ModelError
        A bad period, method, form or delay of the discrete controller.
    FMUError
        Compilation or validation failed.

    See Also
    --------
    dmeda_ctrl.fmu.export.export_model : Any CasADi model as it is.

    Examples
    --------
    (Skipped by the doctest run, which compiles one FMU only: see :func:`~.export.export_model`.)

    >>> from dmeda_ctrl.models.entry import resolve_model
    >>> from dmeda_ctrl.fmu.loop_export import export_loop_fmu
    >>> fmu = export_loop_fmu(resolve_model("cartpole"), "closed-loop", "cp.fmu")  # doctest: +SKIP
    >>> robot = export_loop_fmu(resolve_model(), "controller", "c.fmu", period=0.01)  # doctest: +SKIP
    """
    if kind not in LOOP_KINDS:
        raise FMUInputError(f"--kind {kind!r}: a --model exports as {', '.join(LOOP_KINDS)}")
    check_export_options(
        kind,
        period=period,
        interface=interface,
        fixed_step=fixed_step,
        reference=reference,
        disturbance=disturbance,
    )
    if not ml.is_robot:
        for name, value in (("--reference", reference), ("--disturbance", disturbance)):
            if value is not None:
                raise FMUInputError(
                    f"{name} is an option of the robot model (--model robot), not of {ml.name}"
                )
    if period is not None:
        return _export_discrete(ml, path, fmi, period, method, form, delay_samples, reference)
    step = DEFAULT_FIXED_STEP if fixed_step is None else fixed_step
    if ml.is_robot:
        return _export_robot(ml, kind, path, fmi, interface, step, reference, disturbance)
    return export_model_loop(ml.name, kind, path, ml=ml, fmi=fmi, interface=interface, step=step)


def _export_robot(
    ml: Any, kind: str, path: Any, fmi: Any, interface: Any, step: float, reference: Any, disturbance: Any
) -> ExportResult:
    """The robot model's exporters: its fixed FMU interface, its configuration ``ml.config``."""
    common: dict[str, Any] = {"fmi": fmi, "interface": interface, "fixed_step": step}
    if kind == "plant":
        return export_plant_fmu(path, ml.config.robot, **common)
    if kind == "controller":
        return export_controller_fmu(path, reference=reference or "circle", config=ml.config, **common)
    return export_closed_loop_fmu(
        path,
        reference=reference or "circle",
        config=ml.config,
        disturbance=disturbance or "constant",
        **common,
    )


def _export_discrete(
    ml: Any,
    path: Any,
    fmi: Any,
    period: float,
    method: str,
    form: str,
    delay_samples: int,
    reference: Any,
) -> ExportResult:
    """The discrete controller at *period*, started as ``dmeda track [--model …] --period T`` starts it."""
    if ml.is_robot:
        ctrl = robot_discrete_controller(
            period,
            method,
            form,
            reference=reference or "circle",
            config=ml.config,
            delay_samples=delay_samples,
        )
    else:
        ctrl = loop_discrete_controller(ml, period, method, form, delay_samples=delay_samples)
    obs = ctrl.observer
    if not obs.is_stable:
        raise FMUInputError(
            f"the {obs.method} observer is unstable at --period {period:g} (pole modulus "
            f"{obs.spectral_radius:.3g}); use --method zoh or a shorter period"
        )
    return export_discrete_controller_fmu(ctrl, path, fmi=fmi, identifier=identifier_from(path))
