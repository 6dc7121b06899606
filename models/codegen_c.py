"""C99 code of a discrete controller: ``ctrl.h``/``ctrl.c`` with no heap, no globals.

:func:`generate_c` writes the step of a :class:`~.discrete_control.DiscreteController` as
C99::

    size_t ctrl_state_size(void);                 /* bytes of the state the caller provides */
    void   ctrl_init(void *state);
    void   ctrl_step(void *state, const double *y, const double *r, double *u);

with ``CTRL_NY``, ``CTRL_NR``, ``CTRL_NU``, ``CTRL_NSTATE`` and ``CTRL_PERIOD`` macros
(``float`` instead of ``double`` with ``precision="float"``; ``ctrl`` is the *prefix*).

How: the C is written here, not by CasADi's ``CodeGenerator``.  CasADi's code keeps
sparsity tables as file-scope arrays, exposes ``casadi_f0(arg, res, iw, w, mem)`` with
work arrays the caller must size, plus checkout/release/incref entry points, and does not
compile under ``-Wall -Wextra -Werror`` (unused parameters).  Instead
:func:`function_body` walks the instruction list of the step's SX Function (the very
operations CasADi's virtual machine executes, in its order) and prints one C statement
per instruction, every intermediate a ``const`` local (single assignment).  Hence:

* **double**: every operation is the same IEEE operation on the same operands in the same
  order as :attr:`DiscreteController.ctrl_step` evaluated by CasADi, so the results are
  bitwise identical — provided the compiler neither contracts ``a*b + c`` into a fused
  multiply-add (``-ffp-contract=off``; GCC's default in ``-std=c99`` mode) nor evaluates
  in extended precision (``FLT_EVAL_METHOD == 0``, as on x86-64 and ARMv7-M/v8 FPUs).
* **float**: the same statements with the constants rounded to float; :func:`emulate`
  evaluates the instruction list in NumPy ``float32`` and matches the C bit for bit; the
  difference to the double design is bounded in the tests and the deployment docs.
* Limits use ``fmin``/``fmax`` written as small static functions (NaN rule of C99's), so a
  linear controller needs no ``<math.h>``; only operations the model itself uses
  (``sin``, ``sqrt`` …) include it and need ``-lm``.
"""

from __future__ import annotations

import keyword
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.io import output_directory
from dmeda_ctrl.options import require_choice

__all__ = ["CCode", "generate_c", "write_c", "function_body", "emulate", "PRECISIONS", "C_FLAGS"]

#: Numeric types of the generated code.
PRECISIONS = ("double", "float")
#: Flags the generated code is checked with (and the Makefile uses).
C_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off")

_C_KEYWORDS = frozenset(
    [
        "auto",
        "break",
        "case",
        "char",
        "const",
        "continue",
        "default",
        "do",
        "double",
        "else",
        "enum",
        "extern",
        "float",
        "for",
        "goto",
        "if",
        "inline",
        "int",
        "long",
        "register",
        "restrict",
        "return",
        "short",
        "signed",
        "sizeof",
        "static",
        "struct",
        "switch",
        "typedef",
        "union",
        "unsigned",
        "void",
        "volatile",
        "while",
    ]
)

_BINARY = {ca.OP_ADD: "{a} + {b}", ca.OP_SUB: "{a} - {b}", ca.OP_MUL: "{a} * {b}", ca.OP_DIV: "{a} / {b}"}
_UNARY = {
    ca.OP_NEG: "-{a}",
    ca.OP_TWICE: "{a} + {a}",
    ca.OP_SQ: "{a} * {a}",
    ca.OP_INV: "{one} / {a}",
    ca.OP_ASSIGN: "{a}",
    ca.OP_NOT: "({a} == {zero} ? {one} : {zero})",
    ca.OP_SIGN: "({a} < {zero} ? -{one} : ({a} > {zero} ? {one} : {a}))",
}
_COMPARE = {
    ca.OP_LT: "({a} < {b} ? {one} : {zero})",
    ca.OP_LE: "({a} <= {b} ? {one} : {zero})",
    ca.OP_EQ: "({a} == {b} ? {one} : {zero})",
    ca.OP_NE: "({a} != {b} ? {one} : {zero})",
    ca.OP_AND: "(({a} != {zero} && {b} != {zero}) ? {one} : {zero})",
    ca.OP_OR: "(({a} != {zero} || {b} != {zero}) ? {one} : {zero})",
    ca.OP_IF_ELSE_ZERO: "({a} != {zero} ? {b} : {zero})",
}
_HELPERS = {ca.OP_FMIN: "fmin", ca.OP_FMAX: "fmax"}
_LIBM_UNARY = {
    ca.OP_SQRT: "sqrt",
    ca.OP_SIN: "sin",
    ca.OP_COS: "cos",
    ca.OP_TAN: "tan",
    ca.OP_EXP: "exp",
    ca.OP_LOG: "log",
    ca.OP_FABS: "fabs",
    ca.OP_TANH: "tanh",
    ca.OP_ATAN: "atan",
    ca.OP_ASIN: "asin",
    ca.OP_ACOS: "acos",
    ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh",
    ca.OP_FLOOR: "floor",
    ca.OP_CEIL: "ceil",
}
_LIBM_BINARY = {ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_ATAN2: "atan2", ca.OP_COPYSIGN: "copysign"}


def _literal(value: float, precision: str) -> str:
    if not np.isfinite(value):
        raise ModelError(f"the controller has a non-finite constant {value!r}; no C literal for it")
    if precision == "float":
        f32 = np.float32(value)
        if not np.isfinite(f32):
            raise ModelError(f"constant {value!r} overflows float")
        text = str(f32)
        if np.float32(float(text)) != f32:  # pragma: no cover - numpy's str round-trips
            text = float(f32).hex()
        text = text if any(ch in text for ch in ".eEpx") else text + ".0"
        return f"{text}f"
    text = repr(float(value))
    return text if any(ch in text for ch in ".eE") else text + ".0"


def function_body(
    f: ca.Function, inputs: Sequence[str], outputs: Sequence[str], ctype: str = "double", prefix: str = "ctrl"
) -> tuple[list[str], bool, set[str]]:
    """C statements computing an SX Function, one per instruction of its algorithm.

    Parameters
    ----------
    f : casadi.Function
        An SX Function (dense inputs/outputs).
    inputs, outputs : sequence of str
        C expressions of the input and output arrays (``"st"``, ``"y"`` …), one per
        input/output of *f*.
    ctype : {"double", "float"}
        Numeric type.
    prefix : str
        Prefix of the helper functions (``<prefix>_fmin``).

    Returns
    -------
    (list of str, bool, set of str)
        The statements (outputs written last), whether ``<math.h>`` is needed, the helpers
        used (``"fmin"``, ``"fmax"``).

    Raises
    ------
    ModelError
        An MX Function, or an operation the generator does not know.
    """
    if not f.is_a("SXFunction"):
        raise ModelError(f"C generation needs an SX Function, got {f.class_name()} {f.name()!r}")
    one, zero = _literal(1.0, ctype), _literal(0.0, ctype)
    slot: dict[int, str] = {}
    body: list[str] = []
    writes: list[str] = []
    libm, helpers = False, set()
    sfx = "f" if ctype == "float" else ""
    for k in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            writes.append(f"{outputs[outs[0]]}[{outs[1]}] = {slot[ins[0]]};")
            continue
        name = f"a{k}"
        if op == ca.OP_INPUT:
            expr = f"{inputs[ins[0]]}[{ins[1]}]"
        elif op == ca.OP_CONST:
            expr = _literal(f.instruction_constant(k), ctype)
        else:
            a = slot[ins[0]]
            b = slot[ins[1]] if len(ins) > 1 and op not in _UNARY else ""
            if op in _BINARY:
                expr = _BINARY[op].format(a=a, b=b)
            elif op in _UNARY:
                expr = _UNARY[op].format(a=a, one=one, zero=zero)
            elif op in _COMPARE:
                expr = _COMPARE[op].format(a=a, b=b, one=one, zero=zero)
            elif op in _HELPERS:
                helpers.add(_HELPERS[op])
                expr = f"{prefix}_{_HELPERS[op]}({a}, {b})"
            elif op in _LIBM_UNARY:
                libm = True
                expr = f"{_LIBM_UNARY[op]}{sfx}({a})"
            elif op in _LIBM_BINARY:
                libm = True
                expr = f"{_LIBM_BINARY[op]}{sfx}({a}, {b})"
            else:
                raise ModelError(f"{f.name()}: operation {op} has no C translation here")
        body.append(f"const {ctype} {name} = {expr};")
        slot[outs[0]] = name
    return body + writes, libm, helpers


def _helper_source(name: str, ctype: str, prefix: str) -> str:
    cmp = "<" if name == "fmin" else ">"
    return (
        f"/* C99 {name}: the other operand when one is NaN */\n"
        f"static {ctype} {prefix}_{name}({ctype} a, {ctype} b) {{\n"
        f"    return (a {cmp} b || b != b) ? a : b;\n}}\n"
    )


@dataclass(frozen=True)
class CCode:
    """Generated C of a discrete controller (:func:`generate_c`).

    Attributes
    ----------
    prefix : str
        Name prefix (``ctrl``).
    precision : str
        ``"double"`` or ``"float"``.
    header, source, readme, makefile : str
        Contents of ``<prefix>.h``, ``<prefix>.c``, ``README.md`` and ``Makefile``.
    n_state : int
        Number of state entries.
    libm : bool
        Whether the code needs ``<math.h>`` (and ``-lm``).
    ny, nr, nu : int
        Sizes of y, r and u.
    """

    prefix: str
    precision: str
    header: str
    source: str
    readme: str
    makefile: str
    n_state: int
    libm: bool
    ny: int = 1
    nr: int = 1
    nu: int = 1

    def files(self) -> dict[str, str]:
        """File name -> contents.

        Returns
        -------
        dict
        """
        return {
            f"{self.prefix}.h": self.header,
            f"{self.prefix}.c": self.source,
            "README.md": self.readme,
            "Makefile": self.makefile,
        }


def write_c(
    code: CCode,
    out: str | os.PathLike[str],
    force: bool = False,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write the files of *code* into the folder *out* as a whole (or not at all).

    The folder must be new or empty, or hold earlier dmeda output and *force* be set
    (:func:`dmeda_ctrl.io.output_directory`): files the toolbox did not write are never
    replaced.

    Parameters
    ----------
    code : CCode
        From :func:`generate_c`.
    out : path-like
        Output folder.
    force : bool
        Replace earlier dmeda output.
    meta : mapping, optional
        More fields for the folder's marker file (the design settings).

    Returns
    -------
    Path
        The folder.
    """
    with output_directory(out, "dmeda codegen", force=force, meta=dict(meta or {})) as tmp:
        for name, text in code.files().items():
            (tmp / name).write_text(text, encoding="utf-8")
    return Path(out)


def _check_prefix(prefix: str) -> str:
    if not isinstance(prefix, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,31}", prefix):
        raise ModelError(
            f"prefix must be a C identifier of 1-32 letters, digits or _ starting with a letter, got {prefix!r}"
        )
    if prefix in _C_KEYWORDS or keyword.iskeyword(prefix):
        raise ModelError(f"prefix {prefix!r} is a reserved word")
    return prefix


def _check_controller(controller: Any) -> ca.Function:
    step = getattr(controller, "ctrl_step", None)
    if (
        not isinstance(step, ca.Function)
        or step.name_in() != ["state", "y", "r"]
        or step.name_out() != ["u", "state_next"]
        or not callable(getattr(controller, "describe", None))
    ):
        raise ModelError(
            "generate_c needs a discrete controller (ctrl_step(state, y, r) -> (u, state_next), "
            f"describe()), got {type(controller).__name__}"
        )
    return step


def generate_c(controller: Any, precision: str = "double", prefix: str = "ctrl") -> CCode:
    """The C99 code of *controller* (see the module text).

    Parameters
    ----------
    controller : DiscreteController or DiscreteDmeDa
        A discrete controller: ``ctrl_step(state, y, r) -> (u, state_next)`` (an SX Function),
        ``initial_state``, ``period`` and ``describe()``
        (:func:`~.discrete_control.discretise`, :func:`~.discrete_robot.discretise_dme_da`).
    precision : {"double", "float"}
        Numeric type of the interface and the arithmetic.
    prefix : str
        Name prefix of the files, functions and macros (a C identifier).

    Returns
    -------
    CCode

    Raises
    ------
    ModelError
        Not a discrete controller, bad precision or prefix, a non-finite constant.
    """
    step = _check_controller(controller)
    ctype = require_choice("precision", precision, PRECISIONS, ModelError)
    pfx = _check_prefix(prefix)
    up = pfx.upper()
    lines, libm, helpers = function_body(step, ["st", "y", "r"], ["u", "st"], ctype, pfx)
    header = _header(controller, step, ctype, pfx, up)
    init = [f"    st[{i}] = {_literal(v, ctype)};" for i, v in enumerate(controller.initial_state)]
    parts = [
        f"/* {pfx}.c: generated by dmeda codegen (dmeda_ctrl); do not edit. */",
        f'#include "{pfx}.h"',
        *(["#include <math.h>"] if libm else []),
        "",
        *(_helper_source(h, ctype, pfx) for h in sorted(helpers)),
        f"size_t {pfx}_state_size(void) {{\n    return sizeof({ctype}) * {up}_NSTATE;\n}}\n",
        f"void {pfx}_init(void *state) {{\n    {ctype} *st = ({ctype} *)state;\n" + "\n".join(init) + "\n}\n",
        f"void {pfx}_step(void *state, const {ctype} *y, const {ctype} *r, {ctype} *u) {{",
        f"    {ctype} *st = ({ctype} *)state;",
        *(f"    {ln}" for ln in lines),
        "}",
        "",
    ]
    return CCode(
        prefix=pfx,
        precision=ctype,
        header=header,
        source="\n".join(parts),
        readme=_readme(controller, ctype, pfx, up, libm),
        makefile=_makefile(pfx, libm),
        n_state=step.numel_in(0),
        libm=libm,
        ny=step.numel_in(1),
        nr=step.numel_in(2),
        nu=step.numel_out(0),
    )


def _header(c: Any, step: ca.Function, ctype: str, pfx: str, up: str) -> str:
    about = "\n".join(f" * {line}" for line in c.describe())
    return f"""/* {pfx}.h: discrete controller generated by dmeda codegen (dmeda_ctrl); do not edit.
 *
{about}
 *
 * Call {pfx}_step once per period: it reads y[k] ({up}_NY values) and r[k] ({up}_NR) and
 * writes u[k] ({up}_NU; hold it until the next call).  The state is caller memory of
 * {pfx}_state_size() bytes, aligned for {ctype}.
 * No heap, no global variables: one state per controller instance.
 */
#ifndef {up}_H
#define {up}_H

#include <stddef.h>

#define {up}_NY {step.numel_in(1)}
#define {up}_NR {step.numel_in(2)}
#define {up}_NU {step.numel_out(0)}
#define {up}_NSTATE {step.numel_in(0)}
#define {up}_PERIOD {_literal(c.period, "double")}

#ifdef __cplusplus
extern "C" {{
#endif

size_t {pfx}_state_size(void);
void {pfx}_init(void *state);
void {pfx}_step(void *state, const {ctype} *y, const {ctype} *r, {ctype} *u);

#ifdef __cplusplus
}}
#endif

#endif /* {up}_H */
"""


def _readme(c: Any, ctype: str, pfx: str, up: str, libm: bool) -> str:
    about = "\n".join(c.describe())
    return f"""# {pfx}: discrete controller (generated by dmeda codegen)

Sample period {c.period!r} s ({up}_PERIOD); precision: {ctype}.

{about}

```c
#include "{pfx}.h"
{ctype} st[{up}_NSTATE];   /* or {pfx}_state_size() bytes of {ctype}-aligned memory */
{pfx}_init(st);
/* every period: */
{ctype} y[{up}_NY], r[{up}_NR], u[{up}_NU];
read_sensors(y); setpoint(r);
{pfx}_step(st, y, r, u);
apply(u);
```

Build: `make` (C99, `{" ".join(C_FLAGS)}`{" -lm" if libm else ""}).
Keep `-ffp-contract=off` (no fused multiply-add) and an FPU without extended precision
(FLT_EVAL_METHOD 0) for the results to equal the toolbox's discrete step bit for bit in double.
"""


def _makefile(pfx: str, libm: bool) -> str:
    flags = " ".join(C_FLAGS)
    return (
        f"# Generated by dmeda codegen: builds lib{pfx}.a from {pfx}.c\n"
        "CC ?= cc\n"
        f"CFLAGS ?= {flags}\n"
        f"LDLIBS = {'-lm' if libm else ''}\n\n"
        f"lib{pfx}.a: {pfx}.o\n\t$(AR) rcs $@ $^\n\n"
        f"{pfx}.o: {pfx}.c {pfx}.h\n\t$(CC) $(CFLAGS) -c {pfx}.c -o $@\n\n"
        f".PHONY: clean\nclean:\n\trm -f {pfx}.o lib{pfx}.a\n"
    )


_NP_BINARY: dict[int, Callable[[Any, Any], Any]] = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_FMIN: lambda a, b: a if (a < b or b != b) else b,
    ca.OP_FMAX: lambda a, b: a if (a > b or b != b) else b,
}
_NP_UNARY: dict[int, Callable[[Any], Any]] = {
    ca.OP_NEG: lambda a: -a,
    ca.OP_TWICE: lambda a: a + a,
    ca.OP_SQ: lambda a: a * a,
    ca.OP_ASSIGN: lambda a: a,
}


def _program(f: ca.Function) -> list[tuple[int, list[int], list[int], float]]:
    return [
        (
            f.instruction_id(k),
            list(f.instruction_input(k)),
            list(f.instruction_output(k)),
            f.instruction_constant(k) if f.instruction_id(k) == ca.OP_CONST else 0.0,
        )
        for k in range(f.n_instructions())
    ]


def emulate(f: ca.Function, args: Sequence[Any], dtype: Any = np.float32, steps: int = 1) -> list[np.ndarray]:
    """Evaluate an SX Function instruction by instruction in a NumPy precision.

    The reference of the generated ``float`` code: the same operations in the same order,
    each rounded to *dtype* (arithmetic and ``fmin``/``fmax`` only).  With ``steps > 1`` the
    Function is iterated like a controller: the first input is the state, the last output
    the next state, the other inputs give one column per step.

    Parameters
    ----------
    f : casadi.Function
        An SX Function.
    args : sequence of array_like
        One value per input (with *steps*: the state, then arrays of *steps* entries).
    dtype : numpy dtype
        Precision (default ``float32``).
    steps : int
        Number of iterations.

    Returns
    -------
    list of ndarray
        One array per output; with *steps*, the first outputs stacked per step (steps, nnz)
        and the final state.

    Raises
    ------
    ModelError
        An operation outside the arithmetic subset.
    """
    prog = _program(f)
    for op, _, _, _ in prog:
        if (
            op not in _NP_BINARY
            and op not in _NP_UNARY
            and op not in (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST)
        ):
            raise ModelError(f"{f.name()}: operation {op} is not emulated")
    consts = {k: dtype(c) for k, (op, _, _, c) in enumerate(prog) if op == ca.OP_CONST}
    state = np.asarray(args[0], dtype=dtype).ravel().copy()
    columns = [np.asarray(a, dtype=dtype).reshape(steps, -1) for a in args[1:]]
    recorded = [np.zeros((steps, f.nnz_out(i)), dtype=dtype) for i in range(f.n_out() - 1)]
    w: dict[int, Any] = {}
    with np.errstate(all="ignore"):
        for s in range(steps):
            ins = [state, *(c[s] for c in columns)]
            outs = [*(r[s] for r in recorded), np.zeros(f.nnz_out(f.n_out() - 1), dtype=dtype)]
            for k, (op, i, o, _) in enumerate(prog):
                if op == ca.OP_INPUT:
                    w[o[0]] = ins[i[0]][i[1]]
                elif op == ca.OP_OUTPUT:
                    outs[o[0]][o[1]] = w[i[0]]
                elif op == ca.OP_CONST:
                    w[o[0]] = consts[k]
                elif op in _NP_BINARY:
                    w[o[0]] = dtype(_NP_BINARY[op](w[i[0]], w[i[1]]))
                else:
                    w[o[0]] = dtype(_NP_UNARY[op](w[i[0]]))
            state = outs[-1]
    if steps == 1:
        return [r[0] for r in recorded] + [state]
    return [*recorded, state]
