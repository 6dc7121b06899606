"""Generated C of a discrete controller: interface, no globals/heap/libm (nm of the object), one C
statement per SX instruction, literals that round-trip, libm only when the model needs it, bad input."""

from __future__ import annotations

import re
import runpy
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError, OutputPathError
from dmeda_ctrl.models.codegen_c import C_FLAGS, emulate, function_body, generate_c, write_c
from dmeda_ctrl.models.discrete_control import discretise

MODEL = Path(__file__).resolve().parent / "fixtures" / "codegen" / "msd_model.py"
needs_cc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _ctrl(**kw):
    return discretise(runpy.run_path(str(MODEL))["msd_loop"](), 1e-3, **kw)


def test_interface_macros_and_files():
    code = generate_c(_ctrl(rate_limit=50.0, delay_samples=2), "float", "drive")
    assert set(code.files()) == {"drive.h", "drive.c", "README.md", "Makefile"}
    h = code.header
    for macro, value in (("NY", "1"), ("NR", "1"), ("NU", "1"), ("NSTATE", "5"), ("PERIOD", "0.001")):
        assert f"#define DRIVE_{macro} {value}\n" in h
    assert "size_t drive_state_size(void);" in h and "void drive_init(void *state);" in h
    assert "void drive_step(void *state, const float *y, const float *r, float *u);" in h
    assert "double" not in code.source.replace("(double)", "")  # float arithmetic throughout
    assert "malloc" not in code.source and "math.h" not in code.source and not code.libm
    assert "-ffp-contract=off" in code.makefile and "\t$(CC) $(CFLAGS)" in code.makefile


def test_one_statement_per_instruction_and_outputs_last():
    c = _ctrl(u_min=-1.0, u_max=1.0)
    lines, libm, helpers = function_body(c.ctrl_step, ["st", "y", "r"], ["u", "st"])
    f = c.ctrl_step
    n_out = sum(f.instruction_id(k) == ca.OP_OUTPUT for k in range(f.n_instructions()))
    assert len(lines) == f.n_instructions() and n_out == 1 + c.n_state
    writes = [i for i, ln in enumerate(lines) if not ln.startswith("const")]
    assert writes == list(range(len(lines) - n_out, len(lines)))  # state written after every read
    assert helpers == {"fmin", "fmax"} and not libm


def test_literals_round_trip():
    """Every constant printed in the C equals the step's constant (double) or its float32 rounding."""
    c = _ctrl()
    f = c.ctrl_step
    consts = [
        f.instruction_constant(k) for k in range(f.n_instructions()) if f.instruction_id(k) == ca.OP_CONST
    ]
    for precision, cast in (("double", float), ("float", np.float32)):
        src = generate_c(c, precision).source
        printed = re.findall(r"= (-?[0-9][0-9.e+-]*)f?;", src.split("_step(")[1])
        assert [cast(float(p)) for p in printed] == [cast(v) for v in consts]


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
def test_object_has_no_globals_and_needs_no_libm(tmp_path, precision):
    """gcc -std=c99 -Wall -Wextra -Werror compiles it; nm: only the three functions are defined
    (text), no data/bss symbols, no undefined symbols (no libm, no libc)."""
    code = generate_c(_ctrl(u_min=-5.0, u_max=5.0, rate_limit=100.0, delay_samples=1), precision)
    for name, text in code.files().items():
        (tmp_path / name).write_text(text)
    subprocess.run(["gcc", *C_FLAGS, "-c", "ctrl.c", "-o", "ctrl.o"], cwd=tmp_path, check=True)
    syms = subprocess.run(["nm", "ctrl.o"], cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    kinds = {line.split()[-1]: line.split()[-2] for line in syms.splitlines() if line.strip()}
    exported = {s for s, k in kinds.items() if k.isupper()}
    assert exported == {"ctrl_state_size", "ctrl_init", "ctrl_step"}
    assert all(kinds[s] == "T" for s in exported)
    assert not [s for s, k in kinds.items() if k in "DdBbCcGgSs"]  # no variables of any kind
    assert "U" not in kinds.values()
    subprocess.run(["make", "-s"], cwd=tmp_path, check=True)  # the written Makefile builds too
    assert (tmp_path / "libctrl.a").is_file()


def test_libm_only_when_the_model_needs_it():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.sqrt(x[1]))])
    lines, libm, _ = function_body(f, ["x"], ["out"], "float")
    assert libm and any("sinf(" in ln for ln in lines) and any("sqrtf(" in ln for ln in lines)
    g = ca.Function("g", [x], [ca.erf(x[0])])
    with pytest.raises(ModelError, match="has no C translation"):
        function_body(g, ["x"], ["out"])
    mx = ca.MX.sym("m")
    with pytest.raises(ModelError, match="needs an SX Function"):
        function_body(ca.Function("h", [mx], [2 * mx]), ["x"], ["out"])


def test_emulate_matches_casadi_in_double():
    """The emulator in float64 is CasADi's evaluation bit for bit (same operations, same order)."""
    c = _ctrl(u_min=-2.0, u_max=2.0, rate_limit=80.0)
    rng = np.random.default_rng(0)
    y, r = np.cumsum(rng.normal(0, 0.01, 300)), np.ones(300)
    u_ref, states = c.run(y, r)
    u, last = emulate(c.ctrl_step, [c.initial_state, y, r], np.float64, 300)
    np.testing.assert_array_equal(u.ravel(), u_ref)
    np.testing.assert_array_equal(last, states[-1])


def test_write_c_never_replaces_other_files(tmp_path):
    code = generate_c(_ctrl())
    out = write_c(code, tmp_path / "gen")
    assert sorted(p.name for p in out.iterdir()) == [
        ".dmeda-output.json",
        "Makefile",
        "README.md",
        "ctrl.c",
        "ctrl.h",
    ]
    with pytest.raises(OutputPathError, match="pass --force"):
        write_c(code, out)
    write_c(code, out, force=True)
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    with pytest.raises(OutputPathError):
        write_c(code, foreign, force=True)
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]


def test_bad_input():
    c = _ctrl()
    with pytest.raises(ModelError, match="precision must be one of"):
        generate_c(c, "half")
    for bad in ("1ctrl", "my-ctrl", "", "int", "x" * 40):
        with pytest.raises(ModelError, match="prefix"):
            generate_c(c, prefix=bad)
    with pytest.raises(ModelError, match="needs a discrete controller .* got DiscreteESO"):
        generate_c(c.observer)
