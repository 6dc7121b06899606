"""dmeda_ctrl._lazy: packages export their submodules' names lazily — and every name resolves."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from dmeda_ctrl._lazy import lazy_exports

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
    from dmeda_ctrl.models.simulate import simulate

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
