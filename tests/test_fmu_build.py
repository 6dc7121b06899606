"""FMU build (``dmeda_ctrl/fmu/build.py``): cross-checks found by mutation testing.

Two small FMUs of a damped oscillator are built once for the module (FMI 3 CS with
sources, FMI 2 ME without sources and unvalidated) and simulated with FMPy against
closed-form / native references; the argument normalisation, the compiler and header
look-ups and the validation failure path are exact unit tests (the last without a C build).
The on-disk cache of the C helpers is tested in ``test_fmu_helper_cache.py``.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import zipfile
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUError, FMUInputError
from dmeda_ctrl.fmu import build
from dmeda_ctrl.fmu.build import (
    export_spec,
    fmi_version,
    interface_of,
    model_functions,
    platform_folder,
)
from dmeda_ctrl.fmu.spec import FMUVariable, ModelSpec

K, C, FORCE, DRAG = 3.0, 0.5, 0.25, -0.5


def _spec() -> ModelSpec:
    """Damped oscillator: der(pos) = vel, der(vel) = force - k pos - c vel - drag vel;
    y1 = pos + force, y2 = k vel + drag."""
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    xdot = ca.vertcat(x[1], u[0] - p[0] * x[0] - p[1] * x[1] - u[1] * x[1])
    y = ca.vertcat(x[0] + u[0], p[0] * x[1] + u[1])
    return ModelSpec(
        identifier="osc",
        description="a damped oscillator",
        states=(FMUVariable("pos", 0.5, "position", "m"), FMUVariable("vel", 0.0, "velocity", "m/s")),
        inputs=(FMUVariable("force", FORCE, "force per mass"), FMUVariable("drag", DRAG, "drag")),
        parameters=(FMUVariable("k", K, "stiffness"), FMUVariable("c", C, "damping")),
        outputs=(FMUVariable("y1", 0.0, "pos + force"), FMUVariable("y2", 0.0, "k vel")),
        function=ca.Function("f", [t, x, u, p], [xdot, y]),
        stop_time=2.0,
        start_time=0.0,
    )


def _exact(t: np.ndarray) -> np.ndarray:
    """Closed form of the oscillator with constant inputs: pos'' + (c + drag) pos' + k pos = force."""
    a, pos_eq = C + DRAG, FORCE / K  # a = 0: undamped, pos(0) = 0.5, vel(0) = 0
    w = np.sqrt(K - a * a / 4)
    amp = 0.5 - pos_eq
    pos = pos_eq + amp * np.cos(w * t)
    vel = -amp * w * np.sin(w * t)
    return np.column_stack([pos, vel])


@pytest.fixture(scope="module")
def cs3(tmp_path_factory):
    """FMI 3 Co-Simulation FMU, internal RK4 step 0.01 s, with sources, validated."""
    path = tmp_path_factory.mktemp("cs3") / "osc.fmu"
    return export_spec(_spec(), path, fmi="3.0", kind="oscillator", fixed_step=0.01, interface="cs")


@pytest.fixture(scope="module")
def me2(tmp_path_factory):
    """FMI 2 Model Exchange FMU without sources and without validation."""
    path = tmp_path_factory.mktemp("me2") / "osc.fmu"
    return export_spec(_spec(), path, fmi=2, interface="ModelExchange", include_sources=False, validate=False)


def test_fmi_version_and_interface_normalisation():
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py."""
    assert [fmi_version(v) for v in (3, "3", "3.0", " 3.0 ", 2, "2", "2.0")] == [3, 3, 3, 3, 2, 2, 2]
    for bad in (1, 4, "3.1", "2.1", "", True):
        with pytest.raises(FMUInputError, match="fmi must be 3 or 2"):
            fmi_version(bad)
    assert interface_of(None, 3) == "me" and interface_of(None, 2) == "cs"
    assert [interface_of(v, 3) for v in ("ME", " cs ", "ModelExchange", "CoSimulation", "me")] == [
        "me",
        "cs",
        "me",
        "cs",
        "me",
    ]
    with pytest.raises(FMUInputError, match="interface must be 'me'"):
        interface_of("se", 2)


def test_fixed_step_must_be_a_positive_finite_number(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py."""
    for bad in (0.0, -1e-3, float("inf"), float("nan"), True, "0.001", None):
        with pytest.raises(FMUInputError, match="fixed_step must be a positive finite number"):
            export_spec(_spec(), tmp_path / "a.fmu", fixed_step=bad)
    assert not list(tmp_path.iterdir())
    assert build._check_step(1) == 1.0 and isinstance(build._check_step(1), float)
    assert build._check_step(2.5e-3) == 2.5e-3


def test_platform_folder_is_fmpys():
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py."""
    assert platform_folder(2) == fmpy.platform and platform_folder(3) == fmpy.platform_tuple
    assert platform_folder(2) != platform_folder(3)


def test_find_compiler_prefers_cc_then_gcc_then_cc(monkeypatch, tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py."""

    monkeypatch.setenv("CC", "sh")
    assert build.find_compiler() == shutil.which("sh")
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    assert build.find_compiler() == (shutil.which("gcc") or shutil.which("cc"))
    monkeypatch.delenv("CC")
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: nothing found
    with pytest.raises(FMUError, match="no C compiler found"):
        build.find_compiler()
    (tmp_path / "cc").write_text("#!/bin/sh\n")
    (tmp_path / "cc").chmod(0o755)
    assert build.find_compiler() == str(tmp_path / "cc")  # no gcc on this PATH: cc


def test_fmi_header_dir_checks_both_headers(monkeypatch, tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py."""
    folder = build.fmi_header_dir()
    assert (folder / "fmi2Functions.h").is_file() and (folder / "fmi3Functions.h").is_file()
    fake = tmp_path / "fmpy"
    (fake / "c-code").mkdir(parents=True)
    (fake / "c-code" / "fmi3Functions.h").write_text("")
    monkeypatch.setattr(fmpy, "__file__", str(fake / "__init__.py"))
    with pytest.raises(FMUError, match="FMI headers not found"):
        build.fmi_header_dir()  # fmi2Functions.h missing
    (fake / "c-code" / "fmi2Functions.h").write_text("")
    (fake / "c-code" / "fmi3Functions.h").unlink()
    with pytest.raises(FMUError, match="FMI headers not found"):
        build.fmi_header_dir()  # fmi3Functions.h missing


def test_compile_library_reports_the_first_error_line_and_unrunnable_compilers(tmp_path, monkeypatch):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py."""
    bad = tmp_path / "bad.c"
    bad.write_text("int ok(void) { return 0; }\nint broken(void) { return undeclared_name; }\n")
    with pytest.raises(FMUError, match=r"failed \(exit [1-9]\d*\): .*error.*undeclared_name"):
        build.compile_library(bad, tmp_path / "bad.so")
    good = tmp_path / "good.c"
    good.write_text('__attribute__((visibility("default"))) int answer(void) { return 42; }\n')
    out = build.compile_library(good, tmp_path / "good.so")

    assert out == tmp_path / "good.so" and ctypes.CDLL(str(out)).answer() == 42

    def cannot_run(*args, **kwargs):
        raise OSError("exec format error")

    monkeypatch.setattr(build.subprocess, "run", cannot_run)
    with pytest.raises(FMUError, match="could not be run: exec format error"):
        build.compile_library(good, tmp_path / "again.so")


def test_model_functions_match_the_spec_rk4_and_jacobian():
    """dmeda_eval = the spec's function; dmeda_step = one RK4 step by hand; dmeda_fwd = J @ seed.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    spec = _spec()
    ev, step, fwd = model_functions(spec)
    t, x, u, p = 0.3, np.array([0.4, -0.2]), np.array([FORCE, DRAG]), np.array([K, C])
    xdot, y = (np.asarray(v).ravel() for v in ev(t, x, u, p))
    ref_xdot, ref_y = (np.asarray(v).ravel() for v in spec.function(t, x, u, p))
    assert np.array_equal(xdot, ref_xdot) and np.array_equal(y, ref_y)

    def rate(xx):
        return np.asarray(spec.function(t, xx, u, p)[0]).ravel()

    h = 0.05
    k1 = rate(x)
    k2 = rate(x + h / 2 * k1)
    k3 = rate(x + h / 2 * k2)
    k4 = rate(x + h * k3)
    assert np.allclose(
        np.asarray(step(t, x, u, p, h)).ravel(), x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), atol=1e-15
    )
    dx, du, dp = np.array([1.0, 2.0]), np.array([0.5, -1.0]), np.array([0.25, 3.0])
    dxdot, dy = (np.asarray(v).ravel() for v in fwd(t, x, u, p, dx, du, dp))
    # by hand: d(xdot2) = du0 - dp0 x0 - k dx0 - dp1 x1 - c dx1 - du1 x1 - drag dx1
    assert dxdot == pytest.approx([dx[1], du[0] - dp[0] * x[0] - K * dx[0] - dp[1] * x[1] - C * dx[1]
                                   - du[1] * x[1] - DRAG * dx[1]], abs=1e-14)  # fmt: skip
    assert dy == pytest.approx([dx[0] + du[0], dp[0] * x[1] + K * dx[1] + du[1]], abs=1e-14)


def test_cs3_fmu_contents_result_and_header(cs3):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py."""
    assert cs3.fmi == 3 and cs3.interface == "cs" and cs3.kind == "oscillator" and cs3.problems == ()
    assert cs3.fixed_step == 0.01 and cs3.identifier == "osc"
    assert cs3.variables == tuple(v.name for v in _spec().variables())
    assert set(cs3.variables) == {"pos", "vel", "force", "drag", "k", "c", "y1", "y2"}
    d = cs3.to_dict()
    assert d["path"] == str(cs3.path) and d["fmi"] == 3 and d["fmi_version"] == "3.0"
    assert d["interface"] == "CoSimulation" and d["kind"] == "oscillator" and d["token"] == cs3.token
    assert d["fixed_step"] == 0.01 and d["variables"] == list(cs3.variables) and d["problems"] == []
    with zipfile.ZipFile(cs3.path) as zf:
        names = set(zf.namelist())
        header = zf.read("sources/dmeda_model.h").decode()
    assert f"binaries/{platform_folder(3)}/osc{fmpy.sharedLibraryExtension}" in names
    assert {"modelDescription.xml", "sources/buildDescription.xml", "sources/fmi3.c"} <= names
    assert {"sources/dmeda_model.h", "sources/dmeda_core.h", "sources/dmeda_codegen.c"} <= names
    assert "#define DMEDA_HAS_ME 0" in header and "#define DMEDA_HAS_CS 1" in header
    assert "#define NX 2" in header and "#define NU 2" in header and "#define NP 2" in header
    assert "#define DMEDA_FIXED_STEP 0.01" in header and f'"{cs3.token}"' in header


def test_cs3_fmu_simulates_like_native_rk4_and_the_closed_form(cs3):
    """FMPy, communication step 0.1 s = ten 0.01 s RK4 steps: = native RK4 (1e-12), = closed form (1e-7).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    from fmpy import simulate_fmu

    res = simulate_fmu(str(cs3.path), stop_time=2.0, output_interval=0.1, output=["pos", "vel"])
    keep = np.r_[0, np.flatnonzero(np.diff(res["time"]) > 0) + 1]
    t, got = res["time"][keep], np.column_stack([res["pos"][keep], res["vel"][keep]])
    _, step, _ = model_functions(_spec())
    x, native = np.array([0.5, 0.0]), [np.array([0.5, 0.0])]
    for k in range(200):
        x = np.asarray(step(k * 0.01, x, [FORCE, DRAG], [K, C], 0.01)).ravel()
        if (k + 1) % 10 == 0:
            native.append(x)
    assert t.size == 21 and np.allclose(t, np.arange(21) * 0.1, atol=1e-12)
    assert np.max(np.abs(got - np.array(native))) < 1e-12
    assert np.max(np.abs(got - _exact(t))) < 1e-7


def test_me2_fmu_without_sources_simulates_like_the_closed_form(me2):
    """FMI 2 ME (FMPy CVode, rtol 1e-10) against the closed form to 1e-7; no sources/, no problems run.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    from fmpy import read_model_description, simulate_fmu

    assert me2.fmi == 2 and me2.interface == "me" and me2.problems == () and me2.kind == "model"
    assert me2.to_dict()["interface"] == "ModelExchange" and me2.to_dict()["fmi_version"] == "2.0"
    assert me2.fixed_step == build.DEFAULT_FIXED_STEP == 1e-3  # the documented default
    with zipfile.ZipFile(me2.path) as zf:
        names = zf.namelist()
    assert not [n for n in names if n.startswith("sources/")]
    assert f"binaries/{platform_folder(2)}/osc{fmpy.sharedLibraryExtension}" in names
    md = read_model_description(str(me2.path))
    assert md.fmiVersion == "2.0" and md.modelExchange is not None and md.coSimulation is None
    assert float(md.defaultExperiment.stepSize) == 1e-3
    res = simulate_fmu(str(me2.path), stop_time=2.0, output_interval=0.05, relative_tolerance=1e-10)
    keep = np.r_[0, np.flatnonzero(np.diff(res["time"]) > 0) + 1]
    t, got = res["time"][keep], np.column_stack([res["pos"][keep], res["vel"][keep]])
    assert np.max(np.abs(got - _exact(t))) < 1e-7


def test_validation_problems_raise_and_leave_nothing(tmp_path, monkeypatch):
    """Problems from validate_fmu: FMUError naming the first and how many more; no file written.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """

    def fake_compile(main: Path, output: Path) -> Path:  # no C build needed for this path
        output.write_bytes(b"not a library")
        return output

    monkeypatch.setattr(build, "compile_library", fake_compile)
    monkeypatch.setattr(build, "validate_file", lambda path: ["first problem", "second", "third"])
    with pytest.raises(FMUError, match=r"fails validation: first problem \(\+2 more\)$"):
        export_spec(_spec(), tmp_path / "a.fmu")
    monkeypatch.setattr(build, "validate_file", lambda path: ["first problem", "second"])
    with pytest.raises(FMUError, match=r"fails validation: first problem \(\+1 more\)$"):
        export_spec(_spec(), tmp_path / "a.fmu")
    monkeypatch.setattr(build, "validate_file", lambda path: ["only problem"])
    with pytest.raises(FMUError, match=r"fails validation: only problem$"):
        export_spec(_spec(), tmp_path / "a.fmu")
    assert not list(tmp_path.iterdir())
    monkeypatch.setattr(build, "validate_file", lambda path: [])
    ok = export_spec(_spec(), tmp_path / "b.fmu", fmi=2)
    assert ok.problems == () and ok.path.is_file()
    with zipfile.ZipFile(ok.path) as zf:
        names = set(zf.namelist())
    assert "sources/fmi2.c" in names and "sources/buildDescription.xml" not in names


def test_the_binary_exports_the_fmi_api_only(cs3, tmp_path):
    """-fvisibility=hidden and no CasADi export macro: the generated model functions stay
    private to the binary (two FMUs with one identifier can be loaded side by side).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """

    name = f"binaries/{platform_folder(3)}/osc{fmpy.sharedLibraryExtension}"
    with zipfile.ZipFile(cs3.path) as zf:
        lib = Path(zf.extract(name, tmp_path))
    dll = ctypes.CDLL(str(lib))
    assert hasattr(dll, "fmi3GetVersion") and hasattr(dll, "fmi3DoStep")
    for private in ("osc_dmeda_eval", "osc_dmeda_step", "osc_dmeda_fwd"):
        assert not hasattr(dll, private), private


def test_model_functions_report_a_function_that_fails_with_sx_and_mx():
    """A function neither SX nor MX symbols can be passed to raises CasADi's error (not swallowed).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    spec = _spec()
    t, x, u = ca.MX.sym("t"), ca.MX.sym("x", 2), ca.MX.sym("u", 2)
    p4 = ca.MX.sym("p", 2, 2)  # 4 parameters as a 2 x 2 matrix: a 4 x 1 vector cannot be passed
    params = (*spec.parameters, FMUVariable("k2", 1.0), FMUVariable("c2", 1.0))
    bad = ModelSpec(
        identifier="osc", description="", states=spec.states, inputs=spec.inputs,
        parameters=params, outputs=spec.outputs,
        function=ca.Function("f", [t, x, u, p4], [x, ca.vertcat(p4[0, 0], p4[1, 1])]),
    )  # fmt: skip
    with pytest.raises(RuntimeError, match="Function::call for 'f'"):
        model_functions(bad)


def test_a_model_only_mx_can_trace_is_built_from_mx_symbols():
    """A mass-matrix model solving M(p)·a = f with a linear-solver plugin (``ca.solve(..., "qr")``)
    cannot be called with SX symbols ("'solve' with plugin not defined for SX"); the
    Functions are then built from MX symbols, with the values of NumPy's solve (1e-12).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    t, x, u, p = ca.MX.sym("t"), ca.MX.sym("x", 2), ca.MX.sym("u", 1), ca.MX.sym("p", 2)
    mass = ca.vertcat(ca.horzcat(p[0], 0.2), ca.horzcat(0.2, p[1]))
    acc = ca.solve(mass, ca.vertcat(u[0] - x[0], -x[1]), "qr")
    f = ca.Function("f", [t, x, u, p], [acc, x[0] + 0 * t])
    with pytest.raises(RuntimeError):
        f(ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 2))
    spec = ModelSpec(
        identifier="mass", description="", states=(FMUVariable("a", 0.1), FMUVariable("b", 0.2)),
        inputs=(FMUVariable("f", 1.0),), parameters=(FMUVariable("m1", 2.0), FMUVariable("m2", 3.0)),
        outputs=(FMUVariable("y", 0.0),), function=f,
    )  # fmt: skip
    ev, step, _ = model_functions(spec)
    assert ev.is_a("MXFunction")
    xdot, y = ev(0.0, [0.1, 0.2], [1.0], [2.0, 3.0])
    expected = np.linalg.solve([[2.0, 0.2], [0.2, 3.0]], [1.0 - 0.1, -0.2])
    np.testing.assert_allclose(np.asarray(xdot).ravel(), expected, rtol=1e-12)
    assert float(y) == 0.1

    def rhs(z):  # the same model in NumPy, for one classical RK4 step by hand
        return np.linalg.solve([[2.0, 0.2], [0.2, 3.0]], [1.0 - z[0], -z[1]])

    z, h = np.array([0.1, 0.2]), 0.01
    k1 = rhs(z)
    k2 = rhs(z + h / 2 * k1)
    k3 = rhs(z + h / 2 * k2)
    k4 = rhs(z + h * k3)
    x1 = np.asarray(step(0.0, z, [1.0], [2.0, 3.0], h)).ravel()
    np.testing.assert_allclose(x1, z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-12)


def test_model_functions_without_states_or_without_outputs():
    """Empty xdot / y: the directional derivative has an empty (0 x 1) part, the other by hand.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    t, u, p = ca.SX.sym("t"), ca.SX.sym("u"), ca.SX.sym("p")
    x0, x1 = ca.SX.sym("x", 0), ca.SX.sym("x")
    gain = ModelSpec(
        identifier="gain", description="y = k u", states=(), inputs=(FMUVariable("u"),),
        parameters=(FMUVariable("k", 2.0),), outputs=(FMUVariable("y"),),
        function=ca.Function("f", [t, x0, u, p], [ca.SX(0, 1), p * u]),
    )  # fmt: skip
    _, _, fwd = model_functions(gain)
    assert fwd.size_out(0) == (0, 1) and fwd.size_out(1) == (1, 1)
    assert float(fwd(0.0, [], 3.0, 2.0, [], 1.0, 0.5)[1]) == pytest.approx(2.0 * 1.0 + 0.5 * 3.0, abs=1e-15)
    lag = ModelSpec(
        identifier="lag", description="x' = k (u - x)", states=(FMUVariable("x"),), inputs=(FMUVariable("u"),),
        parameters=(FMUVariable("k", 2.0),), outputs=(),
        function=ca.Function("f", [t, x1, u, p], [p * (u - x1), ca.SX(0, 1)]),
    )  # fmt: skip
    _, _, fwd = model_functions(lag)
    assert fwd.size_out(0) == (1, 1) and fwd.size_out(1) == (0, 1)
    # d(k (u - x)) = dk (u - x) + k (du - dx) at x = 1, u = 3, k = 2, dx = 0.25, du = 1, dk = 0.5
    assert float(fwd(0.0, 1.0, 3.0, 2.0, 0.25, 1.0, 0.5)[0]) == pytest.approx(
        0.5 * 2.0 + 2.0 * 0.75, abs=1e-15
    )


def test_compile_failure_without_an_error_line_reports_the_first_300_characters(tmp_path, monkeypatch):
    """A compiler failing with no line containing "error": the message carries the stripped
    stderr cut at exactly 300 characters (a fake compiler script, exit 3).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    text = "w" * 299 + "Z" + "tail that must not appear"
    script = tmp_path / "fakecc"
    script.write_text(f"#!/bin/sh\nprintf '  {text}\\n' >&2\nexit 3\n")
    script.chmod(0o755)
    monkeypatch.setenv("CC", str(script))
    with pytest.raises(FMUError) as info:
        build.compile_library(tmp_path / "main.c", tmp_path / "out.so")
    assert str(info.value) == f"C compiler fakecc failed (exit 3): {'w' * 299}Z"


def test_export_target_must_end_in_fmu(tmp_path, monkeypatch):
    """A target without the .fmu suffix is refused before anything is built or written; the
    suffix check ignores case (compile and validation faked: no C build).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    built: list[Path] = []

    def fake_compile(main: Path, output: Path) -> Path:
        built.append(output)
        output.write_bytes(b"not a library")
        return output

    monkeypatch.setattr(build, "compile_library", fake_compile)
    monkeypatch.setattr(build, "validate_file", lambda path: [])
    for name in ("osc.zip", "osc", "osc.fmu.tmp"):
        with pytest.raises(FMUInputError, match=rf"must end in \.fmu, got '{name}'$"):
            export_spec(_spec(), tmp_path / name)
    assert not built and not list(tmp_path.iterdir())
    ok = export_spec(_spec(), tmp_path / "OSC.FMU")
    assert ok.path == tmp_path / "OSC.FMU" and ok.path.is_file() and len(built) == 1


def test_a_build_folder_is_this_live_process_s_for_the_stale_folder_cleaner(tmp_path, monkeypatch):
    """Every ``dmeda`` run first removes the ``dmeda_fmu_<pid>_*`` folders of dead processes.
    The build folder carries the builder's own pid, so a run starting during a build (here:
    the cleaner called in the middle of it) leaves it alone.  A random ``dmeda_fmu_*`` name
    could read as a dead pid (``dmeda_fmu_12_ab3x``) and be removed under the compiler, which
    a parallel test run hit as "ld returned 1 exit status".

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    from dmeda_ctrl.io import clean_stale_fmu_folders
    from dmeda_ctrl.io.temporaries import _FMU_STALE

    seen: list[str] = []
    real = build.compile_library

    def racing_compile(main: Path, output: Path) -> Path:
        folder = main.parent.parent
        seen.append(folder.name)
        assert folder not in clean_stale_fmu_folders(folder.parent)
        assert main.is_file()
        return real(main, output)

    monkeypatch.setattr(build, "compile_library", racing_compile)
    ok = export_spec(_spec(), tmp_path / "osc.fmu", fmi=2, validate=False)
    assert ok.path.is_file() and len(seen) == 1
    match = _FMU_STALE.match(seen[0])
    assert match is not None and int(match["pid"]) == os.getpid()


def test_a_failed_link_names_the_linker_s_own_message(tmp_path):
    """collect2's "ld returned 1 exit status" says nothing of the cause: the message carries
    the linker's line before it (here: the output folder vanished, as the race above did).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/build.py.
    """
    good = tmp_path / "good.c"
    good.write_text("int answer(void) { return 42; }\n")
    with pytest.raises(
        FMUError, match=r"failed \(exit 1\): .*gone/good\.so.*\(collect2: error: ld returned 1"
    ):
        build.compile_library(good, tmp_path / "gone" / "good.so")
    assert build._first_error("a: warning\nb: error: the one\nc: error: later") == "b: error: the one"
    assert build._first_error("collect2: error: ld returned 1 exit status") == (
        "collect2: error: ld returned 1 exit status"
    )


def test_helper_library_compiles_with_its_headers_or_says_why_not(monkeypatch, tmp_path, cache_root):
    """The C helpers of the co-simulation side (the compiled loop, the CSV formatter)."""
    header = {"csvfmt_pow10.h": "static const int CP_E[1] = {0};\n#error from the header\n"}
    said = build.helper_library("csvfmt.c", "the formatter", header)  # the header is included
    assert isinstance(said, str) and said.startswith("compiling the formatter failed:") and "header" in said
    lib = build.helper_library("cloop.c", "the loop")
    if isinstance(lib, str):
        pytest.fail(lib)
    assert hasattr(lib, "dmeda_cloop_run")
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: no compiler
    monkeypatch.delenv("CC", raising=False)
    assert build.helper_library("cloop.c", "the loop").startswith("no C compiler (no C compiler found")
