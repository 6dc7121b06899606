"""The co-simulation master against FMPy on the Modelica Reference FMUs (FMUs nobody here wrote).

The FMUs are built once from ../shared/third_party/reference-fmus (cached by source hash,
see tests/fixtures/fmu/fmu_cache.py). Each test runs the FMU in a one-block
:class:`~dmeda_ctrl.fmu.system.System` and compares with ``fmpy.simulate_fmu`` on the
same communication grid, with the tolerance stated in the test.
"""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError, SimulationError
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.system import System, SystemOptions


def _fmpy(path, stop, h, iface="ME", **kw):
    import fmpy

    return fmpy.simulate_fmu(
        str(path),
        stop_time=stop,
        output_interval=h,
        fmi_type="ModelExchange" if iface == "ME" else "CoSimulation",
        **kw,
    )


def _on_grid(ref, h, stop=None):
    """FMPy rows on the output grid (the last row at a time, without the extra event rows).

    Old FMPy versions (0.3.20) add a row past the stop time: dropped with *stop*."""
    t = ref["time"]
    last = np.r_[np.diff(t) > 0, True]
    on = np.isclose(t / h, np.round(t / h), atol=1e-9, rtol=0)
    if stop is not None:
        on &= t <= stop + 1e-9
    return ref[last & on]


def _events(ref):
    """Times FMPy recorded an event at (duplicated time rows)."""
    t = ref["time"]
    return t[1:][np.diff(t) == 0]


def _run(path, duration, h, iface="ME", **options):
    with System([FMUBlock("m", path, interface=iface)], options=SystemOptions(**options)) as s:
        return s.run(duration, h)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("solver", ["rk4", "cvode"])
def test_bouncing_ball_state_events(version, solver):
    """Bounce times within 1e-7 s (RK4 is exact on free fall; CVODE roots), h on the grid within 1e-6 m."""
    path = cache.reference_fmu("BouncingBall", version)
    res = _run(path, 3.0, 0.01, solver=solver, tolerance=1e-10)
    ref = _fmpy(path, 3.0, 0.01, relative_tolerance=1e-10)
    grid = _on_grid(ref, 0.01, 3.0)
    assert res.time.size == grid.size
    h = res.outputs["m.h"]
    assert h.min() >= -1e-9  # never through the floor (was -43 m after 3 s)
    assert np.max(np.abs(h - grid["h"])) < 1e-6
    assert np.max(np.abs(res.outputs["m.v"] - grid["v"])) < 1e-5
    ours = np.array(res.meta["blocks"]["m"]["event_times"])
    theirs = _events(ref)
    assert ours.size == theirs.size >= 8
    assert np.max(np.abs(ours - theirs)) < 1e-7
    assert res.meta["blocks"]["m"]["events"]["state"] == ours.size


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("iface", ["ME", "CS"])
def test_stair_time_events_and_terminate(version, iface):
    """Counter 6 after 5 s (FMPy alike); at t = 9 s the FMU asks to terminate: a clean early stop."""
    path = cache.reference_fmu("Stair", version)
    res = _run(path, 12.0, 0.2, iface, record=("m.counter",))  # Int32: recorded when asked
    ref = _on_grid(_fmpy(path, 12.0, 0.2, iface), 0.2)
    i5 = int(np.argmin(np.abs(res.time - 5.0)))
    assert res.outputs["m.counter"][i5] == 6
    n = min(res.time.size, ref.size) - 1  # both agree up to the last point before the stop
    assert np.array_equal(res.outputs["m.counter"][:n], ref["counter"][:n])
    assert res.stopped is not None and res.stopped["kind"] == "terminate"
    assert res.stopped["t"] == pytest.approx(9.0) and res.time[-1] == pytest.approx(9.0)
    assert "requested termination at t = 9 s" in res.stopped["message"]
    assert "status" not in res.stopped["message"]  # FMI 2 fmi2Discard+terminated: not "status 2"
    if iface == "ME":
        assert res.meta["blocks"]["m"]["events"]["time"] == 9


@pytest.mark.parametrize("version", [2, 3])
def test_dahlquist_and_vanderpol(version):
    """RK4 at 1 ms sub-steps vs FMPy CVode at rtol 1e-10: < 1e-8 (Dahlquist), < 1e-6 (Van der Pol)."""
    d = cache.reference_fmu("Dahlquist", version)
    res = _run(d, 10.0, 0.1, me_step=1e-3)
    ref = _on_grid(_fmpy(d, 10.0, 0.1, relative_tolerance=1e-10), 0.1)
    assert np.max(np.abs(res.outputs["m.x"] - ref["x"])) < 1e-8
    assert res.outputs["m.x"][-1] == pytest.approx(np.exp(-10.0), rel=1e-6)  # closed form x = e^{-kt}
    v = cache.reference_fmu("VanDerPol", version)
    res = _run(v, 5.0, 0.01, solver="cvode", tolerance=1e-10)
    ref = _on_grid(_fmpy(v, 5.0, 0.01, relative_tolerance=1e-10), 0.01)
    for name in ("x0", "x1"):
        assert np.max(np.abs(res.outputs[f"m.{name}"] - ref[name])) < 1e-6


_VALUES = {
    "Float64_continuous_input": 3.25,
    "Float64_discrete_input": -4.5,
    "Float32_continuous_input": 1.5,
    "Float32_discrete_input": 2.5,
    "Int8_input": -100,
    "UInt8_input": 200,
    "Int16_input": -30000,
    "UInt16_input": 60000,
    "Int32_input": -2_000_000_000,
    "UInt32_input": 4_000_000_000,
    "Int64_input": -9_000_000_000_000_000_000,
    "UInt64_input": 18_000_000_000_000_000_000,
    "Boolean_input": True,
    "String_input": "héllo",
    "Enumeration_input": 2,
}


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("iface", ["CS", "ME"])
def test_feedthrough_all_types_through_two_fmus(version, iface):
    """a.inputs (start values) -> a.outputs -> b.inputs -> b.outputs: every type arrives exactly.

    Both FMUs feed through directly, so b is evaluated after a at every communication
    point (no delay); the extremes of each integer type survive the round trip."""
    path = cache.reference_fmu("Feedthrough", version)
    a, b = FMUBlock("a", path, interface=iface), FMUBlock("b", path, interface=iface)
    names = [n for n in _VALUES if n in a.info]
    conns = [(f"a.{n.replace('_input', '_output')}", f"b.{n}") for n in names]
    start = {f"a.{n}": _VALUES[n] for n in names}
    record = SystemOptions(record=("b.*",))  # b's outputs are not connected: recorded when asked
    with System([b, a], conns, start=start, options=record) as sys_:
        res = sys_.run(0.5, 0.1)
    assert len(names) == (15 if version == 3 else 6)
    for n in names:
        out = res.outputs[f"b.{n.replace('_input', '_output')}"]
        assert out[0] == _VALUES[n] and out[-1] == _VALUES[n], n
    ref = _fmpy(path, 0.5, 0.1, iface, start_values={"Float64_continuous_input": 3.25})
    assert ref["Float64_continuous_output"][-1] == 3.25


@pytest.mark.parametrize("iface", ["CS", "ME"])
def test_state_space_arrays(iface):
    """FMI 3 arrays: A (3x3 parameter), u (3 input), y (3 output) vs FMPy (CS equal; ME < 1e-7)."""
    path = cache.reference_fmu("StateSpace", 3)
    A = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
    opts = {"solver": "cvode", "tolerance": 1e-10} if iface == "ME" else {}
    with System(
        [FMUBlock("ss", path, interface=iface)],
        parameters={"ss.A": A},
        start={"ss.u": [1, 2, 3]},
        options=SystemOptions(**opts),
    ) as s:
        res = s.run(1.0, 0.1)
    ref = _on_grid(
        _fmpy(
            path,
            1.0,
            0.1,
            iface,
            start_values={"A": np.ravel(A).tolist(), "u": [1, 2, 3]},
            relative_tolerance=1e-10,
        ),
        0.1,
    )
    y = res.outputs["ss.y"]
    assert y.shape == (11, 3)
    assert np.max(np.abs(y - ref["y"])) < (1e-12 if iface == "CS" else 1e-7)
    cols = res.columns()
    assert list(cols)[:4] == ["time", "ss.y[1]", "ss.y[2]", "ss.y[3]"]
    with pytest.raises(FMUInputError, match=r"start value of ss.u: needs 3 values \(shape \[3\]\), got 2"):
        System([FMUBlock("ss", path)], start={"ss.u": [1, 2]}).check()


def test_resource_reads_its_resources_folder():
    path = cache.reference_fmu("Resource", 3)
    res = _run(path, 1.0, 0.1, "CS", record=("m.y",))
    assert res.outputs["m.y"][-1] == _fmpy(path, 1.0, 0.1, "CS")["y"][-1] == 97  # 'a' from resources/y.txt


def test_clocks_is_refused_clearly():
    with pytest.raises(FMUInputError, match="Clocks.fmu: Scheduled Execution is not supported"):
        FMUBlock("c", cache.reference_fmu("Clocks", 3))


def test_roberts_stiff_with_cvode_and_a_wall_time_limit():
    """CVODE (BDF) agrees with FMPy to 1e-6 relative; RK4 on the stiff default horizon hits the timeout."""
    path = cache.reference_fmu("Roberts", 3)
    res = _run(path, 10.0, 0.5, solver="cvode", tolerance=1e-9)
    ref = _on_grid(_fmpy(path, 10.0, 0.5, relative_tolerance=1e-9, start_time=0.0), 0.5)
    for name in ("y1", "y3"):
        np.testing.assert_allclose(res.outputs[f"m.{name}"][-1], ref[name][-1], rtol=1e-6)
    total = res.outputs["m.y1"] + res.outputs["m.y2"] + res.outputs["m.y3"]
    assert np.max(np.abs(total - 1.0)) < 1e-8  # the reactions conserve mass: an independent check
    with pytest.raises(SimulationError, match="wall-time limit of 1 s"):
        _run(path, 1e5, 1e3, solver="rk4", me_step=1e-4, timeout=1.0)


def test_the_skip_names_what_building_the_reference_fmus_lacks(monkeypatch, tmp_path):
    """A fresh clone without the sources: the skip reason names the sources, their variable and
    nothing that is present; without gcc as well, it names both."""
    monkeypatch.setattr(cache, "REFERENCE_SOURCES", tmp_path / "absent")
    missing = cache.missing_for_reference_fmus()
    assert len(missing) == 1 and str(tmp_path / "absent") in missing[0]
    assert "DMEDA_REFERENCE_FMUS" in missing[0] and "cmake" not in missing[0]
    real_which = cache.shutil.which
    monkeypatch.setattr(
        cache.shutil, "which", lambda name, **kw: None if name == "gcc" else real_which(name, **kw)
    )
    assert [m.split(" ")[0] for m in cache.missing_for_reference_fmus()][1:] == ["gcc"]
