"""Running from a source checkout (dmeda_ctrl/_checkout.py): the checkout is recognised by its layout."""

from __future__ import annotations

import sys
from pathlib import Path

import dmeda_ctrl
from dmeda_ctrl import _checkout


def test_checkout_detection(tmp_path: Path) -> None:
    root = tmp_path / "repo"
    (root / "dmeda_ctrl").mkdir(parents=True)
    assert _checkout.checkout_root(root / "dmeda_ctrl") is None  # no pyproject.toml
    (root / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    assert _checkout.checkout_root(root / "dmeda_ctrl") is None  # no sibling subpackages
    for name in _checkout.SUBPACKAGES:
        (root / name).mkdir()
        (root / name / "__init__.py").write_text("")
    assert _checkout.checkout_root(root / "dmeda_ctrl") == root.resolve()
    (root / "dmeda_ctrl" / "models").mkdir()  # a complete (installed-style) package
    assert _checkout.checkout_root(root / "dmeda_ctrl") is None
    # the package under test: installed -> no mapping; a checkout -> mapped to the checkout
    here = Path(dmeda_ctrl.__file__).parent
    expected = here.parent if (here.parent / "pyproject.toml").is_file() else None
    assert _checkout.checkout_root(here) == (expected.resolve() if expected else None)


def test_install_maps_the_subpackages_to_the_checkout_folders_once(tmp_path: Path, monkeypatch) -> None:
    """A package ``fakepkg`` laid out as the repository is: after :func:`install`,
    ``fakepkg.models`` is ``<root>/models`` (the build's package-dir mapping); a second call adds
    no second finder; an installed-style package gets none."""
    import importlib

    root = tmp_path / "repo"
    (root / "fakepkg").mkdir(parents=True)
    (root / "fakepkg" / "__init__.py").write_text("")
    (root / "pyproject.toml").write_text("[project]\nname = 'fakepkg'\n")
    for name in _checkout.SUBPACKAGES:
        (root / name).mkdir()
        (root / name / "__init__.py").write_text(f"WHERE = {name!r}\n")
    (root / "models" / "plant.py").write_text("KIND = 'plant'\n")
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setattr(sys, "meta_path", list(sys.meta_path))
    for name in [m for m in sys.modules if m == "fakepkg" or m.startswith("fakepkg.")]:
        monkeypatch.delitem(sys.modules, name)
    before = len(sys.meta_path)
    assert _checkout.install("fakepkg", root / "fakepkg") == root.resolve()
    assert _checkout.install("fakepkg", root / "fakepkg") == root.resolve()
    assert len(sys.meta_path) == before + 1
    try:
        plant = importlib.import_module("fakepkg.models.plant")
        assert plant.KIND == "plant" and Path(plant.__file__) == (root / "models" / "plant.py").resolve()
        assert importlib.import_module("fakepkg.analysis").WHERE == "analysis"
    finally:
        for name in [m for m in sys.modules if m == "fakepkg" or m.startswith("fakepkg.")]:
            del sys.modules[name]
    (root / "fakepkg" / "planners").mkdir()  # installed-style: the subpackage is inside
    assert _checkout.install("fakepkg", root / "fakepkg") is None
