"""The ``>>>`` examples of the library's docstrings run, and every entry point has one.

The modules are found by walking the installed packages (as ``test_api_docstrings.py``
does), so a module that gains examples is run here without being listed; each module's
examples run with :func:`doctest.testmod` in the module's own namespace, with
``NORMALIZE_WHITESPACE`` and ``ELLIPSIS`` (``...`` in an expected output matches anything,
which keeps the examples from pinning the last digits of a float).  Every name of
``dmeda_ctrl.__all__`` a user calls (the exceptions aside) has an ``Examples`` section with
at least one ``>>>`` line.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import warnings

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import dmeda_ctrl

FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS

#: Entry points whose examples are not written yet (the list only shrinks).
AWAITING_EXAMPLES: frozenset[str] = frozenset()


def _module_names() -> list[str]:
    # walk each library package from its own __path__: in a source checkout models/,
    # planners/ and analysis/ are mapped into dmeda_ctrl by the installer, not nested in it
    names = set()
    for pkg in ("dmeda_ctrl", "dmeda_ctrl.models", "dmeda_ctrl.planners", "dmeda_ctrl.analysis"):
        package = importlib.import_module(pkg)
        names.add(pkg)
        for info in pkgutil.walk_packages(package.__path__, f"{pkg}."):
            if not info.name.endswith("__main__"):
                names.add(info.name)
    return sorted(names)


def _has_examples(module_name: str) -> bool:
    module = importlib.import_module(module_name)
    return any(test.examples for test in doctest.DocTestFinder().find(module))


MODULES_WITH_EXAMPLES = [name for name in _module_names() if _has_examples(name)]


def _entry_points() -> list[str]:
    names = []
    for name in dmeda_ctrl.__all__:
        obj = getattr(dmeda_ctrl, name)
        if callable(obj) and not (inspect.isclass(obj) and issubclass(obj, BaseException)):
            names.append(name)
    return names


ENTRY_POINTS = _entry_points()


def _examples(name: str) -> str:
    obj = getattr(dmeda_ctrl, name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = ClassDoc(obj) if inspect.isclass(obj) else FunctionDoc(obj)
    return "\n".join(doc["Examples"])


@pytest.mark.parametrize("module_name", MODULES_WITH_EXAMPLES)
def test_examples_run(module_name):
    module = importlib.import_module(module_name)
    failed, attempted = doctest.testmod(module, optionflags=FLAGS, report=True)
    assert failed == 0, f"{failed} of {attempted} examples of {module_name} failed (output above)"


@pytest.mark.parametrize("name", ENTRY_POINTS)
def test_entry_point_has_an_example(name):
    has = ">>>" in _examples(name)
    if name in AWAITING_EXAMPLES:
        assert not has, f"{name} has examples now: remove it from AWAITING_EXAMPLES"
        pytest.xfail(f"dmeda_ctrl.{name}: examples not written yet")
    assert has, f"dmeda_ctrl.{name} has no Examples section with a >>> example"


def test_walk_finds_the_library():
    # the walk reaches the subpackages (an empty walk would make the tests above vacuous)
    names = _module_names()
    assert {
        "dmeda_ctrl.models.eso",
        "dmeda_ctrl.analysis.stability_analysis",
        "dmeda_ctrl.fmu.system",
    } <= set(names)
    assert "dmeda_ctrl.models.eso" in MODULES_WITH_EXAMPLES
    assert set(AWAITING_EXAMPLES) <= set(ENTRY_POINTS)
