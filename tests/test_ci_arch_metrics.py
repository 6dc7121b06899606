"""The architecture counts of ``.ci/arch-metrics``: import cycles, tests by module, API size."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
import textwrap
from pathlib import Path

import pytest

#: The tool is in the source checkout: beside these tests, or (``.ci/test`` runs a copy of the
#: tests outside the checkout) in ``$DMEDA_SOURCE_ROOT``.
SOURCE = Path(os.environ.get("DMEDA_SOURCE_ROOT") or Path(__file__).resolve().parents[1])
TOOL = SOURCE / ".ci" / "arch-metrics"


@pytest.fixture(scope="module")
def metrics():
    if not TOOL.is_file():  # an installed wheel's tests without the checkout
        if os.environ.get("CI"):
            pytest.fail(f"{TOOL} not found (set DMEDA_SOURCE_ROOT to the checkout)")
        pytest.skip(f"needs the source checkout's .ci/arch-metrics ({TOOL} not found)")
    loader = importlib.machinery.SourceFileLoader("ci_arch_metrics", str(TOOL))
    spec = importlib.util.spec_from_loader("ci_arch_metrics", loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules["ci_arch_metrics"] = module
    loader.exec_module(module)
    return module


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    return root


#: A scratch library: fmu.a -> fmu.b (module level), fmu.b -> fmu.c (in a function), fmu.c ->
#: fmu.a (under TYPE_CHECKING): one cycle of three; fmu.d only imports; models.m is alone.
SCRATCH = {
    "dmeda_ctrl/__init__.py": "",
    "dmeda_ctrl/errors.py": "class E(Exception): ...\n",
    "dmeda_ctrl/_lazy.py": "def lazy_exports(package, owners): ...\n",
    "dmeda_ctrl/fmu/__init__.py": """
        from dmeda_ctrl._lazy import lazy_exports
        _WHERE = {"A": "a", "D": "d"}
        __all__, __getattr__, __dir__ = lazy_exports(__name__, _WHERE)
    """,
    "dmeda_ctrl/fmu/a.py": "from . import b\nfrom dmeda_ctrl.errors import E\n",
    "dmeda_ctrl/fmu/b.py": "def f():\n    from .c import g\n    return g\n",
    "dmeda_ctrl/fmu/c.py": """
        from typing import TYPE_CHECKING
        if TYPE_CHECKING:
            from dmeda_ctrl.fmu.a import A
        def g(): ...
    """,
    "dmeda_ctrl/fmu/d.py": "from .a import b\nimport dmeda_ctrl.fmu.c\n",
    "models/__init__.py": "",
    "models/m.py": "from dmeda_ctrl.fmu import d\n",
}


def test_the_cycle_counter_finds_a_cycle_through_deferred_and_type_checking_imports(metrics, tmp_path):
    tree = _tree(tmp_path, SCRATCH)
    graph, redirects = metrics.import_graph(tree)
    assert graph["dmeda_ctrl.fmu.a"] == {"dmeda_ctrl.fmu.b", "dmeda_ctrl.errors"}
    assert graph["dmeda_ctrl.fmu.b"] == {"dmeda_ctrl.fmu.c"}  # deferred
    assert graph["dmeda_ctrl.fmu.c"] == {"dmeda_ctrl.fmu.a"}  # TYPE_CHECKING
    # ``from .a import b`` names fmu.a (b is an attribute of a, not a module of fmu.a)
    assert graph["dmeda_ctrl.fmu.d"] == {"dmeda_ctrl.fmu.a", "dmeda_ctrl.fmu.c"}
    # the lazy table's owners, and the module of lazy_exports
    assert graph["dmeda_ctrl.fmu"] == {"dmeda_ctrl.fmu.a", "dmeda_ctrl.fmu.d", "dmeda_ctrl._lazy"}
    assert graph["dmeda_ctrl.models.m"] == {"dmeda_ctrl.fmu.d"}
    assert redirects == []
    cycles = metrics.import_cycles(tree)
    assert cycles["cross"] == []
    assert len(cycles["intra"]) == 1
    assert cycles["intra"][0].startswith("dmeda_ctrl.fmu.a, dmeda_ctrl.fmu.b, dmeda_ctrl.fmu.c: ")
    assert "dmeda_ctrl.fmu.c -> dmeda_ctrl.fmu.a" in cycles["intra"][0]
    assert "fmu.d" not in cycles["intra"][0]


def test_the_cycle_counter_counts_two_components_apart_and_a_cross_package_one(metrics, tmp_path):
    files = dict(SCRATCH)
    files["dmeda_ctrl/fmu/b.py"] = "x = 1\n"  # breaks a -> b -> c -> a
    files["dmeda_ctrl/fmu/e.py"] = "from .f import y\n"
    files["dmeda_ctrl/fmu/f.py"] = "def y():\n    from . import e\n"
    files["models/m.py"] = "from dmeda_ctrl.fmu.d import z\n"
    files["dmeda_ctrl/fmu/d.py"] = "def z():\n    import dmeda_ctrl.models.m\n"
    cycles = metrics.import_cycles(_tree(tmp_path, files))
    assert [c.split(":")[0] for c in cycles["intra"]] == ["dmeda_ctrl.fmu.e, dmeda_ctrl.fmu.f"]
    assert [c.split(":")[0] for c in cycles["cross"]] == ["dmeda_ctrl.fmu.d, dmeda_ctrl.models.m"]


def test_a_package_and_its_own_submodule_form_an_intra_package_cycle(metrics, tmp_path):
    files = dict(SCRATCH)
    files["dmeda_ctrl/fmu/b.py"] = "x = 1\n"
    files["dmeda_ctrl/fmu/a.py"] = "from dmeda_ctrl.fmu import D\n"  # the package, lazily -> a
    files["dmeda_ctrl/fmu/d.py"] = "x = 1\n"
    cycles = metrics.import_cycles(_tree(tmp_path, files))
    assert [c.split(":")[0] for c in cycles["intra"]] == ["dmeda_ctrl.fmu, dmeda_ctrl.fmu.a"]


def test_a_moved_name_redirect_is_counted_apart_and_is_no_edge(metrics, tmp_path):
    files = dict(SCRATCH)
    files["dmeda_ctrl/fmu/b.py"] = textwrap.dedent(
        """
        from dmeda_ctrl._lazy import moved_names
        __getattr__ = moved_names(__name__, {"old": "dmeda_ctrl.fmu.a"})
        """
    )
    graph, redirects = metrics.import_graph(_tree(tmp_path, files))
    assert graph["dmeda_ctrl.fmu.b"] == {"dmeda_ctrl._lazy"}
    assert redirects == ["dmeda_ctrl/fmu/b.py old -> dmeda_ctrl.fmu.a"]
    assert metrics.import_cycles(tmp_path)["intra"] == []


def test_a_renamed_modules_old_name_is_counted_as_a_redirect(metrics, tmp_path):
    """The old names of renamed modules (``MOVED_MODULES`` of ``_lazy.py``) are redirects."""
    files = dict(SCRATCH)
    files["dmeda_ctrl/_lazy.py"] = (
        "def lazy_exports(package, owners): ...\n"
        'MOVED_MODULES: dict[str, str] = {"dmeda_ctrl.fmu.old": "dmeda_ctrl.fmu.a"}\n'
    )
    tree = _tree(tmp_path, files)
    assert metrics.moved_modules(tree) == {"dmeda_ctrl.fmu.old": "dmeda_ctrl.fmu.a"}
    assert metrics.import_graph(tree)[1] == ["dmeda_ctrl.fmu.old -> dmeda_ctrl.fmu.a"]
    assert metrics.moved_modules(_tree(tmp_path / "bare", {"models/m.py": ""})) == {}


def test_tests_by_module_and_the_top_level_api(metrics, tmp_path):
    files = dict(SCRATCH)
    files["dmeda_ctrl/limits.py"] = "x = 1\n"
    files["tests/test_fmu_a.py"] = ""
    files["tests/fmu/test_b.py"] = ""
    files["tests/test_core_errors.py"] = ""
    files["tests/test_models.py"] = ""  # a package's test module names no module
    # a leading ``_`` is dropped and an app module directly in dmeda_ctrl/ is ``core``, as
    # ``.ci/mutation``'s own_name and docs/testing.rst name them
    files["models/_p.py"] = "x = 1\n"
    files["tests/test_models_p.py"] = ""
    files["dmeda_ctrl/cli.py"] = "x = 1\n"
    files["tests/test_core_cli.py"] = ""
    files["dmeda_ctrl/__init__.py"] = textwrap.dedent(
        """
        from ._lazy import lazy_exports
        _EAGER = ["__version__", "E"]
        _LAZY = {"A": "fmu.a", "B": "fmu.b"}
        _names, __getattr__, __dir__ = lazy_exports(__name__, _LAZY)
        __all__ = [*_EAGER, *_names]
        """
    )
    tree = _tree(tmp_path, files)
    tested = metrics.tests_by_module(tree)
    assert tested["with"] == [
        "dmeda_ctrl.cli: test_core_cli.py",
        "dmeda_ctrl.errors: test_core_errors.py",
        "dmeda_ctrl.fmu.a: test_fmu_a.py",
        "dmeda_ctrl.fmu.b: fmu/test_b.py",
        "dmeda_ctrl.models._p: test_models_p.py",
    ]
    assert tested["without"] == [
        "dmeda_ctrl._lazy",
        "dmeda_ctrl.fmu.c",
        "dmeda_ctrl.fmu.d",
        "dmeda_ctrl.limits",
        "dmeda_ctrl.models.m",
    ]
    # ``_names`` is the table's keys: the static reader counts what __all__ will hold
    assert metrics.top_level_api(tree) == ["__version__", "E", "A", "B"]
    (tree / "dmeda_ctrl" / "__init__.py").write_text('__all__ = ["x", "y"]\n')
    assert metrics.top_level_api(tree) == ["x", "y"]
    init = 'from ._lazy import lazy_exports\n_n, g, d = lazy_exports(__name__, {"B": "b", "A": "a"})\n'
    (tree / "dmeda_ctrl" / "__init__.py").write_text(init + '__all__ = ["x"]\n__all__ += _n\n')
    assert metrics.top_level_api(tree) == ["x", "A", "B"]


def test_the_library_has_no_import_cycles(metrics):
    """Every library module of this checkout, deferred and TYPE_CHECKING imports included."""
    cycles = metrics.import_cycles(SOURCE)
    assert cycles["intra"] == []
    assert cycles["cross"] == []
