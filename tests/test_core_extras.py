"""dmeda_ctrl.extras: a missing optional dependency is one line naming the extra to install."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from dmeda_ctrl.extras import MissingExtraError, missing_extra


@pytest.mark.parametrize(
    ("blocked", "statement", "extra"),
    [
        ("numba", "import dmeda_ctrl.planners.astar", "planners"),
        (
            "cma",
            "from dmeda_ctrl.optim import optimizer, problem; from dmeda_ctrl.terminations import Termination; "
            "optimizer('cma-es').minimize(problem('sphere', 2), Termination(max_evaluations=20), seed=0)",
            "bench",
        ),
    ],
)
def test_missing_extra_is_one_clear_line(blocked: str, statement: str, extra: str) -> None:
    code = (
        f"import sys; sys.modules[{blocked!r}] = None\n"
        "from dmeda_ctrl.extras import MissingExtraError\n"
        f"try:\n    {statement}\nexcept MissingExtraError as exc:\n    print(exc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    pattern = rf"{blocked} is not installed \(needed by [^)]+\): pip install 'dmeda-ctrl\[{extra}\]'"
    assert re.fullmatch(pattern, proc.stdout.strip()), proc.stdout


def test_missing_extra_helper() -> None:
    err = missing_extra(ModuleNotFoundError("No module named 'cma'", name="cma"), "bench", "CMA-ES")
    assert isinstance(err, MissingExtraError) and isinstance(err, ImportError)
    assert str(err) == "cma is not installed (needed by CMA-ES): pip install 'dmeda-ctrl[bench]'"
    with pytest.raises(KeyError, match="unknown extra 'gpu'"):
        missing_extra(ModuleNotFoundError(name="x"), "gpu")
