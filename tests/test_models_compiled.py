"""models/compiled.py: CasADi Functions compiled to C once and cached; without a compiler the
virtual machine runs, with the same numbers."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models import compiled as compiled_mod
from dmeda_ctrl.models.fixed_step import clear_cache
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop


def test_vm_fallback_without_compiler_gives_same_result(monkeypatch, tmp_path):
    loop = closed_loop(reference="circle")
    fast = simulate(loop, 2.0, dt=1e-3)
    monkeypatch.setattr(compiled_mod, "_compiler", lambda: None)
    clear_cache()  # the compiled simulator of the first run is kept in memory
    with pytest.warns(RuntimeWarning, match="no C compiler found"):
        slow = simulate(loop, 2.0, dt=1e-3)
    assert slow.meta["compiled"] is False
    clear_cache()
    np.testing.assert_allclose(slow.states, fast.states, rtol=1e-12, atol=1e-12)


def test_compile_cache_is_reused(tmp_path):
    import casadi as ca

    x = ca.SX.sym("x", 2)
    f = ca.Function("cache_probe", [x], [ca.sin(x) * 3])
    first = compiled_mod.compile_function(f, directory=tmp_path)
    second = compiled_mod.compile_function(f, directory=tmp_path)
    assert first.compiled and not first.cached and second.cached and first.path == second.path
    np.testing.assert_allclose(np.asarray(second.function([0.1, 0.2])).ravel(), 3 * np.sin([0.1, 0.2]))
    assert not list(tmp_path.glob(".build_*"))  # no temporary leftovers


def test_compile_cached_builds_once_per_recipe_and_checks_the_name(tmp_path):
    """The second call with the same recipe loads the library without calling build(); a
    build() returning another name than announced is refused."""
    import casadi as ca

    calls = []

    def build():
        calls.append(1)
        x = ca.SX.sym("x")
        return ca.Function("cached_probe", [x], [x**2 + 1])

    first = compiled_mod.compile_cached("cached_probe", "x^2+1", build, directory=tmp_path)
    if not first.compiled:
        pytest.skip("no C compiler")
    second = compiled_mod.compile_cached("cached_probe", "x^2+1", build, directory=tmp_path)
    assert len(calls) == 1 and second.cached and second.path == first.path
    assert float(second.function(3.0)) == 10.0
    with pytest.raises(ModelError, match="build\\(\\) returned 'cached_probe', expected 'other'"):
        compiled_mod.compile_cached("other", "x^2+1", build, directory=tmp_path)
