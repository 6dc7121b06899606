"""The public API is typed and documented (numpydoc Parameters/Returns sections), and the
planners' entry points carry examples.

Every name in a module's ``__all__`` that is a function or class defined in that module is
checked: every parameter is annotated and listed under ``Parameters``; a function that
returns something has a ``Returns`` (or ``Yields``) section whose every entry says something
the type does not (meaning, units, shape, when None) — a bare type line is refused; public
methods of public classes likewise.  Modules still to be converted are listed in :data:`PENDING`; the list only shrinks.

The examples themselves run in ``test_core_doctests.py``.
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import inspect
import pkgutil
import warnings

import pytest
from numpydoc.docscrape import FunctionDoc

#: Modules whose public API is not yet fully documented (remove a module once it passes).
PENDING: frozenset[str] = frozenset()


def _modules() -> list[str]:
    # walk each library package from its own __path__: in a source checkout models/,
    # planners/ and analysis/ are mapped into dmeda_ctrl by the installer, not nested in it
    names = {"dmeda_ctrl"}
    for pkg in ("dmeda_ctrl", "dmeda_ctrl.models", "dmeda_ctrl.planners", "dmeda_ctrl.analysis"):
        package = importlib.import_module(pkg)
        names.add(pkg)
        for info in pkgutil.walk_packages(package.__path__, f"{pkg}."):
            if not info.name.endswith("__main__"):
                names.add(info.name)
    return sorted(names)


def _own(module, obj) -> bool:
    return getattr(obj, "__module__", None) == module.__name__


def _callables(module):
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name, None)
        if inspect.isfunction(obj) and _own(module, obj):
            yield name, obj
        elif inspect.isclass(obj) and _own(module, obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_") or not inspect.isfunction(member):
                    continue
                yield f"{name}.{attr}", member


def _problems(qualname: str, fn) -> list[str]:
    out = []
    sig = inspect.signature(fn)
    params = [p for p in sig.parameters.values() if p.name not in ("self", "cls")]
    for p in params:
        if p.annotation is inspect.Parameter.empty:
            out.append(f"{qualname}: parameter {p.name!r} has no type annotation")
    if sig.return_annotation is inspect.Signature.empty:
        out.append(f"{qualname}: no return annotation")
    if not fn.__doc__:
        return out + [f"{qualname}: no docstring"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = FunctionDoc(fn)
    documented = set()
    for entry in doc["Parameters"] + doc["Other Parameters"]:
        for part in entry.name.replace("*", "").split(","):
            documented.add(part.strip())
    missing = [p.name for p in params if p.name not in documented]
    if missing:
        out.append(f"{qualname}: parameters not documented: {', '.join(missing)}")
    returns_something = sig.return_annotation not in (None, "None", inspect.Signature.empty)
    if (
        returns_something
        and not (doc["Returns"] or doc["Yields"])
        and not isinstance(inspect.getattr_static(fn, "__wrapped__", None), property)
    ):
        out.append(f"{qualname}: no Returns section")
    bare = [e.type or e.name for e in doc["Returns"] + doc["Yields"] if not "".join(e.desc).strip()]
    if bare:
        out.append(f"{qualname}: Returns only repeats the type ({bare[0]}): say what the value means")
    return out


MODULES = _modules()


@pytest.mark.parametrize("module_name", MODULES)
def test_public_api_is_typed_and_documented(module_name):
    module = importlib.import_module(module_name)
    problems = [p for name, fn in _callables(module) for p in _problems(f"{module_name}.{name}", fn)]
    if module_name in PENDING:
        if not problems:
            pytest.fail(f"{module_name} passes now: remove it from PENDING")
        pytest.xfail(f"{len(problems)} gaps left, e.g. {problems[0]}")
    assert not problems, "\n".join(problems)


def test_pending_names_real_modules():
    assert set(MODULES) >= PENDING, sorted(PENDING - set(MODULES))


def test_the_planners_entry_points_have_examples():
    """The entry points a user starts from carry a runnable example."""
    from dmeda_ctrl import planners
    from dmeda_ctrl.planners import astar, demmaco, iaco, mmas, psorrt

    entry_points = [
        planners.planner,
        planners.PlanningProblem,
        planners.Planner.solve,
        planners.grid_map,
        planners.GridMap,
        planners.octile_distance,
        planners.load_map,
        planners.astar_search,
        planners.cost_to_go,
        planners.replan_dynamic,
        planners.trajectory_from_path,
        astar.AStarPlanner,
        mmas.MMASPlanner,
        demmaco.DEMMACOPlanner,
        iaco.IACOPlanner,
        psorrt.PSORRTPlanner,
    ]
    finder = doctest.DocTestFinder(recurse=False)
    missing = [f.__qualname__ for f in entry_points if not any(t.examples for t in finder.find(f))]
    assert not missing, f"no example in: {', '.join(missing)}"


def test_a_returns_section_that_only_repeats_the_type_is_refused():
    def bare(x: int) -> int:
        """Twice *x*.

        Parameters
        ----------
        x : int
            A number.

        Returns
        -------
        int
        """
        return 2 * x

    def described(x: int) -> int:
        """Twice *x*.

        Parameters
        ----------
        x : int
            A number.

        Returns
        -------
        int
            ``2 x``, even.
        """
        return 2 * x

    assert _problems("bare", bare) == ["bare: Returns only repeats the type (int): say what the value means"]
    assert _problems("described", described) == []
