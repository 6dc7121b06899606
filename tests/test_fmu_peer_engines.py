"""dmeda_ctrl.fmu.peer_engines: the peer systems and the outside engines (FMPy hand loop, libcosim)."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.fmu import peer_engines, peers


def _chain(monkeypatch):
    folder = cache.reference_fmu("VanDerPol", 2).parent
    monkeypatch.setenv("DMEDA_BENCH_REFERENCE_FMUS", str(folder))
    spec = peer_engines.chain_system()
    assert isinstance(spec, peer_engines.PeerSystem)
    return spec


def test_fmpy_hand_loop_equals_the_master_on_the_chain(monkeypatch):
    """Same algorithm, same FMUs: the connected values agree exactly (tolerance 0)."""
    spec = _chain(monkeypatch)
    d, f = peers.run_dmeda(spec, 0.05, 1e-3), peer_engines.run_fmpy(spec, 0.05, 1e-3)
    assert d["steps"] == f["steps"] == 50
    assert set(d["values"]) == {"vdp.x0", "ft1.Float64_continuous_output"}
    for k, v in d["values"].items():
        assert v.shape == (51,) and np.array_equal(v, f["values"][k]), k
    # the chain feeds through within the step: ft1's output is vdp's x0 at the same point
    assert np.array_equal(d["values"]["ft1.Float64_continuous_output"], d["values"]["vdp.x0"])
    assert np.ptp(d["values"]["vdp.x0"]) > 0


def test_chain_left_out_with_the_reason(monkeypatch, tmp_path):
    monkeypatch.delenv("DMEDA_BENCH_REFERENCE_FMUS", raising=False)
    assert "set DMEDA_BENCH_REFERENCE_FMUS" in peer_engines.chain_system()
    assert (
        peer_engines.chain_system(tmp_path)
        == f"no Reference FMUs: VanDerPol.fmu, Feedthrough.fmu not in {tmp_path}"
    )


def test_libcosim_steps_the_chain(monkeypatch):
    pytest.importorskip("libcosimpy", reason="libcosimpy (the test extra) is not installed")
    out = peer_engines.run_libcosim(_chain(monkeypatch), 0.02, 1e-3)
    assert out["steps"] == 20 and out["cpu_seconds"] > 0
