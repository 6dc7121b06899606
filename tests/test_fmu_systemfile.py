"""System files (dmeda_ctrl.fmu.systemfile): SSP bindings split into parameter and start values."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from test_fmu_ssp import _VALUES, _inline, _write_ssd

from dmeda_ctrl.errors import FMUInputError


def test_bindings_on_states_are_start_values_and_give_the_toml_start_trajectory(tmp_path):
    """The initial state bound in ParameterBindings = the TOML [start] table (bitwise), mass a parameter."""
    from dmeda_ctrl.fmu.systemfile import load_system

    (tmp_path / "robot.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    ssd = _write_ssd(tmp_path, _inline(_VALUES))
    toml = tmp_path / "robot.toml"
    toml.write_text(
        '[fmus]\nplant = "robot.fmu"\n[parameters]\n"plant.mass" = 20.0\n'
        '[start]\n"plant.y" = -2.0\n"plant.v" = 0.5\n"plant.omega" = 0.25\n'
    )
    runs = {}
    for path in (ssd, toml):
        system, _ = load_system(path)
        with system:
            runs[path.suffix] = (dict(system.parameters), dict(system.start), system.run(0.2, 1e-3))
    (p_ssd, s_ssd, ssp), (p_toml, s_toml, ref) = runs[".ssd"], runs[".toml"]
    assert p_ssd == p_toml == {"plant.mass": 20.0}
    assert s_ssd == s_toml == {"plant.y": -2.0, "plant.v": 0.5, "plant.omega": 0.25}
    assert ssp.outputs["plant.y"][0] == -2.0 and ssp.outputs["plant.x"][-1] > 0.09  # it moved
    for name, col in ref.outputs.items():
        assert np.array_equal(ssp.outputs[name], col), name


def test_a_binding_on_an_unknown_name_is_named_with_a_suggestion(tmp_path):
    from dmeda_ctrl.fmu.systemfile import load_system

    (tmp_path / "robot.fmu").write_bytes(cache.plant_fmu(2).read_bytes())
    system, _ = load_system(_write_ssd(tmp_path, _inline({"omgea": 0.25})))
    with (
        system,
        pytest.raises(FMUInputError, match=r"plant has no variable 'omgea' \(did you mean 'omega'\?\)"),
    ):
        system.run(0.01, 1e-3)
