"""The parsed form of a system file (dmeda_ctrl/fmu/systemspec.py): what ``read_system_file``
fills in before any FMU is opened, each spec with tables of its own."""

from __future__ import annotations

import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.systemfile import read_system_file
from dmeda_ctrl.fmu.systemspec import SystemSpec


def test_a_toml_system_file_is_read_into_a_spec_without_opening_its_fmus(tmp_path):
    """The FMUs need not exist yet: the spec holds their resolved paths, the tables as written."""
    path = tmp_path / "loop.toml"
    path.write_text(
        '[fmus]\nplant = "plant.fmu"\nctrl = "sub/ctrl.fmu"\n'
        '[parameters]\n"plant.mass" = 20.0\n[start]\n"plant.v" = 0.5\n'
        '[[connections]]\nfrom = "plant.x"\nto = "ctrl.u"\n'
        '[[connections]]\nfrom = "ctrl.y"\nto = "plant.u"\n'
    )
    spec = read_system_file(path)
    assert isinstance(spec, SystemSpec) and spec.source == path
    assert {k: v["path"] for k, v in spec.fmus.items()} == {
        "plant": tmp_path / "plant.fmu",
        "ctrl": tmp_path / "sub" / "ctrl.fmu",
    }
    assert spec.connections == [("plant.x", "ctrl.u"), ("ctrl.y", "plant.u")]
    assert spec.parameters == {"plant.mass": 20.0} and spec.start == {"plant.v": 0.5}
    # the SSP-only tables stay empty for a TOML file
    assert spec.bindings == spec.units == spec.unit_definitions == spec.transformations == {}
    with pytest.raises(FMUInputError, match=r"^bad.toml: invalid TOML: "):
        (tmp_path / "bad.toml").write_text("[fmus\n")
        read_system_file(tmp_path / "bad.toml")


def test_each_spec_has_tables_of_its_own(tmp_path):
    a, b = SystemSpec(tmp_path / "a.toml"), SystemSpec(tmp_path / "b.toml")
    a.connections.append(("x.y", "z.u"))
    a.parameters["x.k"] = 1.0
    a.cleanup.append(lambda: None)
    assert b.connections == [] and b.parameters == {} and b.cleanup == []
    with pytest.raises(TypeError, match="source"):
        SystemSpec()  # type: ignore[call-arg]
