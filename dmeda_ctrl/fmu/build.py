"""Generate, compile and pack FMUs from a :class:`~dmeda_ctrl.fmu.spec.ModelSpec`.

CasADi generates C code for ``dmeda_eval(t, x, u, p) -> (xdot, y)``, for one explicit RK4
step ``dmeda_step(t, x, u, p, h) -> x_next`` (the toolbox's one RK4,
:func:`dmeda_ctrl.models.integrators.rk4_expr`) and for the forward-mode directional
derivative ``dmeda_fwd(t, x, u, p, dx, du, dp) -> (dxdot, dy)``; the FMI wrapper in ``c/``
(``fmi3.c`` or ``fmi2.c``, Model Exchange and Co-Simulation, the exported interface
enabled by a macro) is compiled with them into one shared library against the FMI
headers shipped with FMPy.  The archive is written atomically and checked with
``fmpy.validation.validate_fmu``; it carries its C sources under ``sources/``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from dmeda_ctrl.errors import FMUError, FMUInputError
from dmeda_ctrl.io import atomic_path, fmu_temp_prefix
from dmeda_ctrl.models.integrators import rk4_expr

from .description import (
    INTERFACES,
    MAIN_SOURCE,
    build_description_xml,
    instantiation_token,
    interface_name,
    model_description_xml,
)
from .helper_cache import STRICT_C, load_helper
from .helper_cache import first_error as _first_error
from .spec import ModelSpec

__all__ = [
    "ExportResult",
    "export_spec",
    "fmi_header_dir",
    "find_compiler",
    "platform_folder",
    "model_functions",
    "rk4_step_function",
    "fmi_version",
    "interface_of",
    "generate_sources",
    "compile_library",
    "helper_library",
    "validate_file",
    "DEFAULT_FIXED_STEP",
]

#: Default internal RK4 step of Co-Simulation FMUs [s].
DEFAULT_FIXED_STEP = 1e-3

_C_DIR = Path(__file__).with_name("c")


@dataclass(frozen=True)
class ExportResult:
    """Outcome of an export: where the FMU is and what it contains.

    Parameters
    ----------
    path : Path
        The written ``.fmu``.
    fmi : {2, 3}
        FMI major version.
    kind : str
        What was exported (``"plant"``, ``"closed-loop"``, ``"controller"``, ``"model"``).
    identifier : str
        Model identifier.
    token : str
        Instantiation token / GUID.
    fixed_step : float
        Internal RK4 step of a CS FMU (default experiment step of an ME FMU) [s].
    variables : tuple of str
        Variable names (states, inputs, parameters, outputs).
    problems : tuple of str
        ``validate_fmu`` problems (empty: the export succeeded).
    interface : {"me", "cs"}
        Model Exchange or Co-Simulation.
    """

    path: Path
    fmi: int
    kind: str
    identifier: str
    token: str
    fixed_step: float
    variables: tuple[str, ...]
    problems: tuple[str, ...]
    interface: str = "me"

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for JSON).

        Returns
        -------
        dict
            The path (as text), FMI version, kind, identifier, interface, variables and
            problems.
        """
        return {
            "path": str(self.path),
            "fmi": self.fmi,
            "fmi_version": f"{self.fmi}.0",
            "kind": self.kind,
            "interface": interface_name(self.interface),
            "identifier": self.identifier,
            "token": self.token,
            "fixed_step": self.fixed_step,
            "variables": list(self.variables),
            "problems": list(self.problems),
        }


def fmi_header_dir() -> Path:
    """Folder with ``fmi2Functions.h`` / ``fmi3Functions.h`` (FMPy's ``c-code``).

    Returns
    -------
    Path
        The folder the C compiler is pointed at (``-I``).
    """
    import fmpy

    folder = Path(fmpy.__file__).with_name("c-code")
    if not (folder / "fmi3Functions.h").is_file() or not (folder / "fmi2Functions.h").is_file():
        raise FMUError(f"FMI headers not found in {folder} (fmpy installation incomplete)")
    return folder


def find_compiler() -> str:
    """The C compiler to use: ``$CC``, else ``gcc``, else ``cc``.

    Returns
    -------
    str
        Full path of the compiler.
    """
    for name in (os.environ.get("CC"), "gcc", "cc"):
        found = shutil.which(name) if name else None
        if found:
            return found
    raise FMUError("no C compiler found (set CC or install gcc) - needed to build FMU binaries")


def platform_folder(fmi: int) -> str:
    """Binary folder name of this platform for FMI *fmi* (e.g. linux64, x86_64-linux).

    Parameters
    ----------
    fmi : {2, 3}

    Returns
    -------
    str
        The folder under ``binaries/`` the shared library goes into.
    """
    import fmpy

    return str(fmpy.platform if fmi == 2 else fmpy.platform_tuple)


def fmi_version(fmi: Any) -> int:
    """Normalise an FMI version (``"3.0"``, ``"3"``, ``3``, ``"2.0"``, ``2``) to 3 or 2.

    Parameters
    ----------
    fmi : str or int
        The version as given.

    Returns
    -------
    int
        The major version, 3 or 2.
    """
    text = str(fmi).strip()
    for major in (3, 2):
        if text in (str(major), f"{major}.0"):
            return major
    raise FMUInputError(f"fmi must be 3 or 2 (also '3.0' / '2.0'), got {fmi!r}")


def interface_of(interface: Any, fmi: int) -> str:
    """Normalise an interface name to ``"me"`` or ``"cs"``.

    Parameters
    ----------
    interface : str or None
        ``"me"``/``"cs"`` (any case; ``"ModelExchange"``/``"CoSimulation"`` also work);
        ``None`` keeps the historical default: Model Exchange for FMI 3, Co-Simulation
        for FMI 2.
    fmi : {2, 3}

    Returns
    -------
    str
        ``"me"`` (Model Exchange) or ``"cs"`` (Co-Simulation).
    """
    if interface is None:
        return "me" if fmi == 3 else "cs"
    text = str(interface).strip().lower()
    text = {"modelexchange": "me", "cosimulation": "cs"}.get(text, text)
    if text not in INTERFACES:
        raise FMUInputError(
            f"interface must be 'me' (Model Exchange) or 'cs' (Co-Simulation), got {interface!r}"
        )
    return text


def _symbols(spec: ModelSpec, sym: Any) -> list[Any]:
    nx, nu, npar = len(spec.states), len(spec.inputs), len(spec.parameters)
    return [sym.sym("t"), sym.sym("x", nx), sym.sym("u", nu), sym.sym("p", npar)]


def model_functions(spec: ModelSpec) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The three Functions compiled into every FMU.

    Parameters
    ----------
    spec : ModelSpec

    Returns
    -------
    tuple of casadi.Function
        ``dmeda_eval(t, x, u, p) -> (xdot, y)``, the RK4 step
        ``dmeda_step(t, x, u, p, h) -> x_next`` and the forward directional derivative
        ``dmeda_fwd(t, x, u, p, dx, du, dp) -> (dxdot, dy)``.
    """
    f = spec.function
    kinds: tuple[Any, ...] = (ca.SX, ca.MX)
    for sym in kinds:
        t, x, u, p = _symbols(spec, sym)
        try:
            xdot, y = f(t, x, u, p)
            break
        except RuntimeError:
            if sym is ca.MX:
                raise
    names = ["t", "x", "u", "p"]
    ev = ca.Function("dmeda_eval", [t, x, u, p], [xdot, y], names, ["xdot", "y"])
    h = sym.sym("h")
    if spec.discrete_step is not None:  # one period per call (dmeda_core.h checks the step)
        x_next = spec.discrete_step(x, u, p)
    else:
        x_next = rk4_expr(lambda xx, tt: f(tt, xx, u, p)[0], x, t, h)
    step = ca.Function("dmeda_step", [t, x, u, p, h], [x_next], [*names, "h"], ["x_next"])
    dx, du, dp = sym.sym("dx", x.numel()), sym.sym("du", u.numel()), sym.sym("dp", p.numel())
    known, seed = ca.vertcat(x, u, p), ca.vertcat(dx, du, dp)
    dxdot = ca.jtimes(xdot, known, seed) if xdot.numel() else sym(0, 1)
    dy = ca.jtimes(y, known, seed) if y.numel() else sym(0, 1)
    fwd = ca.Function(
        "dmeda_fwd", [t, x, u, p, dx, du, dp], [dxdot, dy], [*names, "dx", "du", "dp"], ["dxdot", "dy"]
    )
    return ev, step, fwd


def rk4_step_function(spec: ModelSpec) -> ca.Function:
    """The RK4 step ``dmeda_step(t, x, u, p, h) -> x_next`` compiled into CS FMUs.

    Parameters
    ----------
    spec : ModelSpec

    Returns
    -------
    casadi.Function
        One classical RK4 step of the model with the inputs held, advancing x by h.
    """
    return model_functions(spec)[1]


def _model_header(
    spec: ModelSpec, token: str, interface: str, fixed_step: float, fns: tuple[ca.Function, ...]
) -> str:
    sz_arg = max(max(f.sz_arg() for f in fns), 7)
    sz_res = max(max(f.sz_res() for f in fns), 2)
    sz_iw = max(max(f.sz_iw() for f in fns), 1)
    sz_w = max(max(f.sz_w() for f in fns), 1)
    start = ", ".join(repr(v) for v in spec.start_vector())
    return "\n".join(
        [
            "/* generated by dmeda_ctrl: sizes and value-reference layout of the model */",
            "#ifndef DMEDA_MODEL_H",
            "#define DMEDA_MODEL_H",
            f'#define DMEDA_TOKEN "{token}"',
            f"#define DMEDA_HAS_ME {int(interface == 'me')}",
            f"#define DMEDA_HAS_CS {int(interface == 'cs')}",
            f"#define NX {len(spec.states)}",
            f"#define NU {len(spec.inputs)}",
            f"#define NP {len(spec.parameters)}",
            f"#define NY {len(spec.outputs)}",
            "#define VR_X0 1",
            "#define VR_DX0 (VR_X0 + NX)",
            "#define VR_U0 (VR_DX0 + NX)",
            "#define VR_P0 (VR_U0 + NU)",
            "#define VR_Y0 (VR_P0 + NP)",
            "#define NV (VR_Y0 + NY)",
            f"#define DMEDA_FIXED_STEP {fixed_step!r}",
            f"#define DMEDA_DISCRETE {int(spec.discrete_step is not None)}",
            f"#define DMEDA_SZ_ARG {sz_arg}",
            f"#define DMEDA_SZ_RES {sz_res}",
            f"#define DMEDA_SZ_IW {sz_iw}",
            f"#define DMEDA_SZ_W {sz_w}",
            f"static const double DMEDA_START[NV] = {{{start}}};",
            "#endif",
            "",
        ]
    )


def generate_sources(
    spec: ModelSpec, fmi: int, interface: str, folder: Path, token: str, fixed_step: float
) -> Path:
    """Write the C sources of the FMU into *folder*.

    Parameters
    ----------
    spec : ModelSpec
    fmi : {2, 3}
    interface : {"me", "cs"}
    folder : Path
        Target folder (created).
    token : str
        Instantiation token compiled into the binary.
    fixed_step : float
        Internal RK4 step [s].

    Returns
    -------
    Path
        The wrapper (main) file, the one translation unit to compile.
    """
    fns = model_functions(spec)
    folder.mkdir(parents=True, exist_ok=True)
    cwd = os.getcwd()
    try:  # CodeGenerator writes into the current directory
        os.chdir(folder)
        cg = ca.CodeGenerator(
            "dmeda_codegen.c", {"with_header": False, "with_export": False, "prefix": f"{spec.identifier}_"}
        )
        for f in fns:
            cg.add(f)
        cg.generate()
    finally:
        os.chdir(cwd)
    (folder / "dmeda_model.h").write_text(_model_header(spec, token, interface, fixed_step, fns))
    shutil.copy(_C_DIR / "dmeda_core.h", folder / "dmeda_core.h")
    main = folder / MAIN_SOURCE[fmi]
    shutil.copy(_C_DIR / MAIN_SOURCE[fmi], main)
    if fmi == 3:
        (folder / "buildDescription.xml").write_text(build_description_xml(spec))
    return main


def compile_library(main: Path, output: Path) -> Path:
    """Compile *main* (one translation unit) into the shared library *output*.

    Parameters
    ----------
    main : Path
        The wrapper source (includes the generated code).
    output : Path
        The shared library to write.

    Returns
    -------
    Path
        *output*.
    """
    cc = find_compiler()
    cmd = [
        cc,
        "-shared",
        "-fPIC",
        "-O2",
        "-fvisibility=hidden",
        "-Wno-unused-function",
        *STRICT_C,
        f"-I{fmi_header_dir()}",
        f"-I{main.parent}",
        str(main),
        "-o",
        str(output),
        "-lm",
    ]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise FMUError(f"C compiler {cc} could not be run: {exc}") from exc
    if proc.returncode != 0:
        said = _first_error(proc.stderr) or _first_error(proc.stdout)
        reason = said or f"it printed nothing (CC={cc}); set CC to a working C compiler"
        raise FMUError(f"C compiler {Path(cc).name} failed (exit {proc.returncode}): {reason}")
    return output


def helper_library(source: str, what: str, headers: Mapping[str, str] | None = None) -> Any:
    """A C helper of the co-simulation side (``c/<source>``), compiled once and cached on disk.

    The library is kept in the toolbox's user cache (:mod:`.helper_cache`: keyed by the
    source, the headers, the compiler and its version, the flags and the platform), so a new
    process loads it without compiling; with ``DMEDA_FMU_HELPER_CACHE=0``, or when the cache
    folder cannot be written, it is compiled into a temporary folder removed when the process
    exits.  Any failure is returned as its reason, for the caller's Python fallback (the
    stepping loop of :mod:`.cloop`, the CSV formatter of :mod:`.csvwrite`); the caller keeps
    the result (once per process).

    Parameters
    ----------
    source : str
        File name in the package's ``c/`` folder.
    what : str
        What it is, for the reason (``"the loop"``).
    headers : mapping, optional
        File name -> text of generated headers written beside the library (and on its
        include path).

    Returns
    -------
    ctypes.CDLL or str
        The loaded library, or why it is unavailable (no C compiler, the compiler could not
        be run, its first error line).
    """
    try:
        cc = find_compiler()
    except Exception as exc:  # noqa: BLE001 - any missing compiler: the caller's Python fallback runs
        return f"no C compiler ({exc})"
    return load_helper(cc, source, what, headers)


def _check_step(fixed_step: Any) -> float:
    ok = isinstance(fixed_step, (int, float)) and not isinstance(fixed_step, bool)
    if not (ok and 0 < fixed_step < float("inf")):
        raise FMUInputError(f"fixed_step must be a positive finite number, got {fixed_step!r}")
    return float(fixed_step)


def export_spec(
    spec: ModelSpec,
    path: str | os.PathLike[str],
    fmi: Any = 3,
    kind: str = "model",
    fixed_step: float = DEFAULT_FIXED_STEP,
    include_sources: bool = True,
    validate: bool = True,
    interface: str | None = None,
) -> ExportResult:
    """Build the FMU of *spec* and write it atomically to *path*.

    Parameters
    ----------
    spec : ModelSpec
        What to export.
    path : path
        Target ``.fmu`` file (replaced only when everything succeeded).
    fmi : {3, 2, "3.0", "2.0"}
        FMI version.
    kind : str
        Label stored in the result (``"plant"``, ``"closed-loop"``, ...).
    fixed_step : float
        Maximum internal RK4 step of a Co-Simulation FMU [s] (each communication step is
        split into ``ceil(h / fixed_step)`` equal steps); the default experiment step.
    include_sources : bool
        Also store the generated C sources under ``sources/``.
    validate : bool
        Run ``fmpy.validation.validate_fmu``; problems raise :class:`FMUError`.
    interface : {"me", "cs"}, optional
        Model Exchange or Co-Simulation (default: ME for FMI 3, CS for FMI 2).

    Returns
    -------
    ExportResult
        Where the FMU was written, what it holds and the validation's problems (none:
        success).

    Raises
    ------
    FMUInputError
        Bad arguments (fmi version, interface, step, target suffix).
    FMUError
        Code generation, compilation or validation failed.
    """
    major = fmi_version(fmi)
    iface = interface_of(interface, major)
    step = _check_step(fixed_step)
    target = Path(path)
    if target.suffix.lower() != ".fmu":
        raise FMUInputError(f"FMU file name must end in .fmu, got {target.name!r}")
    if spec.discrete_step is not None and iface != "cs":
        raise FMUInputError("a discrete-time model is exported as a Co-Simulation FMU (interface 'cs')")
    token = instantiation_token(spec, major, iface, step)
    problems = _pack(spec, target, major, iface, token, step, include_sources, validate)
    return ExportResult(
        path=target,
        fmi=major,
        kind=kind,
        identifier=spec.identifier,
        token=token,
        fixed_step=step,
        variables=tuple(v.name for v in spec.variables()),
        problems=problems,
        interface=iface,
    )


def _pack(
    spec: ModelSpec,
    target: Path,
    fmi: int,
    interface: str,
    token: str,
    step: float,
    include_sources: bool,
    validate: bool,
) -> tuple[str, ...]:
    """Generate, compile, zip and validate; the archive replaces *target* only if valid."""
    import fmpy

    xml = model_description_xml(spec, fmi, interface, token, step)
    # pid-named (io.fmu_temp_prefix): a run starting meanwhile sees this folder alive
    with tempfile.TemporaryDirectory(prefix=fmu_temp_prefix("build_")) as tmp:
        src = Path(tmp) / "sources"
        main = generate_sources(spec, fmi, interface, src, token, step)
        lib = Path(tmp) / f"{spec.identifier}{fmpy.sharedLibraryExtension}"
        compile_library(main, lib)
        with atomic_path(target) as tmp_fmu:
            with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.writestr("modelDescription.xml", xml)
                zf.write(lib, f"binaries/{platform_folder(fmi)}/{lib.name}")
                if include_sources:
                    for f in sorted(src.iterdir()):
                        zf.write(f, f"sources/{f.name}")
            problems = tuple(validate_file(tmp_fmu)) if validate else ()
            if problems:
                raise FMUError(
                    f"exported FMU fails validation: {problems[0]}"
                    + (f" (+{len(problems) - 1} more)" if len(problems) > 1 else "")
                )
    return problems


def validate_file(path: str | os.PathLike[str]) -> list[str]:
    """Problems reported by ``fmpy.validation.validate_fmu`` (empty list: valid).

    Parameters
    ----------
    path : path
        An FMU file.

    Returns
    -------
    list of str
        One line per problem found; empty when the FMU is valid.
    """
    from fmpy.validation import validate_fmu

    return list(validate_fmu(os.fspath(path)))
