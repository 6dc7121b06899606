"""dmeda_ctrl._lazy: packages export their submodules' names lazily — and every name resolves."""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import re
import subprocess
import sys

import pytest

from dmeda_ctrl._lazy import MOVED_MODULES, lazy_exports

_MISSING = object()

LAZY_PACKAGES = (
    "dmeda_ctrl.models",
    "dmeda_ctrl.planners",
    "dmeda_ctrl.analysis",
    "dmeda_ctrl.fmu",
    "dmeda_ctrl.bench",
)


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_every_exported_name_resolves_to_its_submodules_object(package):
    """A stale entry (a name a submodule no longer defines) fails here, not in a user's code."""
    pkg = importlib.import_module(package)
    assert pkg.__all__ == sorted(pkg.__all__) and set(pkg.__all__) <= set(dir(pkg))
    for name in pkg.__all__:
        value = getattr(pkg, name)  # AttributeError for a stale entry
        assert value is not None, name


def test_import_stays_cheap():
    """Importing the packages loads neither CasADi nor matplotlib; the first use does."""
    code = (
        "import sys; import dmeda_ctrl.models, dmeda_ctrl.planners, dmeda_ctrl.analysis;"
        "print(sorted(m for m in ('casadi', 'matplotlib', 'control') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_lazy_exports_unknown_names_and_caching():
    all_, getattr_, dir_ = lazy_exports("json", {"JSONDecoder": "decoder"})
    assert all_ == ["JSONDecoder"] and "JSONDecoder" in dir_()
    import json.decoder

    assert getattr_("JSONDecoder") is json.decoder.JSONDecoder
    with pytest.raises(AttributeError, match="module 'json' has no attribute 'nope'"):
        getattr_("nope")


def test_moved_names_warn_and_resolve_to_the_new_module():
    from dmeda_ctrl._lazy import moved_names

    getattr_ = moved_names("old.place", {"JSONDecoder": "json.decoder"})
    import json.decoder

    with pytest.warns(
        DeprecationWarning, match=r"old\.place\.JSONDecoder moved to json\.decoder\.JSONDecoder"
    ):
        assert getattr_("JSONDecoder") is json.decoder.JSONDecoder
    with pytest.raises(AttributeError, match="module 'old.place' has no attribute 'JSONEncoder'"):
        getattr_("JSONEncoder")


#: The entry points issue 27 asks ``import dmeda_ctrl as dc`` to offer (at least).
ENTRY_POINTS = ("LagrangianSystem", "design_eso", "adrc_controller", "linearise", "simulate", "export_model")


def test_the_top_level_offers_the_entry_points_lazily():
    """``dc.<name>`` is the defining module's object; at most 60 names; importing
    ``dmeda_ctrl`` (what ``dmeda --help`` does first) loads none of CasADi, python-control,
    matplotlib, numba or FMPy."""
    import dmeda_ctrl as dc

    assert len(dc.__all__) <= 60 and len(set(dc.__all__)) == len(dc.__all__)
    assert set(ENTRY_POINTS) | {"System"} <= set(dc.__all__) and set(dc.__all__) <= set(dir(dc))
    from dmeda_ctrl.analysis.linearisation import linearise
    from dmeda_ctrl.fmu.system import System
    from dmeda_ctrl.models.simulation import simulate

    assert dc.linearise is linearise and dc.System is System and dc.simulate is simulate
    for name in dc.__all__:
        assert getattr(dc, name) is not None, name
    with pytest.raises(AttributeError, match="module 'dmeda_ctrl' has no attribute 'nope'"):
        dc.nope  # noqa: B018
    code = (
        "import sys, dmeda_ctrl; dir(dmeda_ctrl);"
        "print(sorted(m for m in ('casadi', 'control', 'matplotlib', 'numba', 'fmpy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


#: Modules ``dmeda --help`` must not import: the parsers read their option values from
#: :mod:`dmeda_ctrl.models.choices`, the modules defining the runs (and CasADi) load when a
#: command runs.
HELP_UNLOADED = (
    "dmeda_ctrl.models.discrete",
    "dmeda_ctrl.models.track_recipe",
    "dmeda_ctrl.models.entry",
    "dmeda_ctrl.models.user_model",
    "casadi",
    "matplotlib",
    "control",
)


def test_dmeda_help_builds_every_parser_without_the_run_modules():
    """``dmeda --help`` imports every command module (each adds its parser) and stops there:
    the option values come from ``models.choices``, not from the modules that run."""
    parsers = ("dmeda_ctrl.commands.model_options", "dmeda_ctrl.commands.track", "dmeda_ctrl.commands.sweep",
               "dmeda_ctrl.commands.track_model")  # fmt: skip
    code = (
        "import sys\nfrom dmeda_ctrl.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print('LOADED', sorted(m for m in sys.argv[1:] if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *HELP_UNLOADED, *parsers], capture_output=True, text=True, check=True
    )
    assert out.stdout.startswith("usage: dmeda")
    assert out.stdout.strip().splitlines()[-1] == f"LOADED {sorted(parsers)}"


@pytest.mark.parametrize(("old", "new"), sorted(MOVED_MODULES.items()))
def test_a_renamed_modules_old_path_warns_and_is_the_new_module(old, new):
    """For one release the old path imports, warns naming the new one and yields the same objects
    (the new module itself); the function the old module was named after is a lazy export of its
    subpackage now (``dmeda_ctrl.models.simulate`` is the function again afterwards; the top
    level's curated ``__all__`` offers ``layout`` and ``termination`` from their modules only)."""
    parent_name, _, child = old.rpartition(".")
    parent = importlib.import_module(parent_name)
    target = importlib.import_module(new)
    saved = vars(parent).get(child, _MISSING)
    sys.modules.pop(old, None)
    try:
        with pytest.warns(
            DeprecationWarning, match=rf"module {re.escape(old)} was renamed {re.escape(new)};"
        ):
            module = importlib.import_module(old)
        assert module is target and sys.modules[old] is target
        exec(f"from {old} import {', '.join(target.__all__)}", namespace := {})
        assert all(namespace[name] is getattr(target, name) for name in target.__all__)
    finally:
        sys.modules.pop(old, None)
        if saved is _MISSING:
            vars(parent).pop(child, None)
        else:
            setattr(parent, child, saved)
    if parent_name != "dmeda_ctrl":  # the shadowed function: exported by its subpackage
        assert child in parent.__all__ and getattr(parent, child) is getattr(target, child)
    # no file at the old path (the import hook answers for it), so no package walk lists it
    assert importlib.util.find_spec(old).origin is None and child not in {
        m.name for m in pkgutil.iter_modules(parent.__path__)
    }
    with pytest.raises(ModuleNotFoundError, match="No module named 'dmeda_ctrl.nothing'"):
        importlib.import_module("dmeda_ctrl.nothing")


def test_a_renamed_modules_warning_names_the_importing_line():
    """Shown by default in a script (the warning is attributed to its import, not importlib's)."""
    code = "import sys\nimport dmeda_ctrl.termination\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stderr.startswith("<string>:2: DeprecationWarning: module dmeda_ctrl.termination was renamed")


def _imported_modules(path, package):
    """Dotted names every ``import``/``from … import`` in *path* refers to (relative ones resolved)."""
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            yield base
            yield from (f"{base}.{alias.name}" for alias in node.names)


def test_no_source_file_imports_a_renamed_modules_old_path():
    # the redirects are for users' code; the project's own code, tests and examples use the new paths
    import pathlib

    from dmeda_ctrl._lazy import MOVED_MODULES

    root = pathlib.Path(__file__).resolve().parents[1]
    packages = {
        "dmeda_ctrl": root / "dmeda_ctrl",
        "dmeda_ctrl.models": root / "models",
        "dmeda_ctrl.planners": root / "planners",
        "dmeda_ctrl.analysis": root / "analysis",
    }
    files = {}
    for name, folder in packages.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("").parts
            files[path] = ".".join([name, *rel[:-1]]) if rel[-1] != "__init__" or len(rel) > 1 else name
    files.update({p: "tests" for p in (root / "tests").rglob("*.py") if p.name != "test_core_lazy.py"})
    files.update(dict.fromkeys((root / "examples").rglob("*.py"), "examples"))
    offenders = [
        f"{path.relative_to(root)}: {name}"
        for path, package in files.items()
        for name in _imported_modules(path, package)
        if any(name == old or name.startswith(old + ".") for old in MOVED_MODULES)
    ]
    assert not offenders, offenders
