"""dmeda_ctrl.fmu.results: the result of a system run, its CSV, and the run-time checks."""

from __future__ import annotations

import csv
import time

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError, SimulationError
from dmeda_ctrl.fmu.native import NativeBlock
from dmeda_ctrl.fmu.results import SystemResult, check_finite, wall_check
from dmeda_ctrl.fmu.system import System, SystemOptions


def test_check_finite_names_the_first_non_finite_row_and_its_array():
    times = np.linspace(0.0, 0.5, 6)
    good = np.ones((6, 2))
    bad = np.ones((6, 3))
    bad[3, 1] = np.nan
    bad[5, 0] = np.inf
    check_finite(times, {"a:y": good, "b:x": bad}, 2)  # rows 0..2 are finite
    with pytest.raises(DivergenceError, match=r"diverged at t = 0\.3 s: non-finite value of b:x") as err:
        check_finite(times, {"a:y": good, "b:x": bad}, 5)
    assert err.value.t == pytest.approx(0.3, abs=1e-15)
    check_finite(times, {"flags": np.zeros((6, 1), dtype=np.int32)}, 5)  # not float: not checked
    early = np.ones((6, 1))
    early[4, 0] = np.nan  # a later array with an earlier bad row: the earliest row is named
    good[1, 0] = np.nan
    with pytest.raises(DivergenceError, match=r"at t = 0\.1 s: non-finite value of a:y"):
        check_finite(times, {"b:x": bad, "a:y": good}, 5)
    with pytest.raises(DivergenceError, match=r"at t = 0\.3 s: non-finite value of b:x"):
        check_finite(times, {"a:y": good, "b:x": bad}, 5, start=2)  # rows from 2 on


def test_a_running_check_scans_each_row_once():
    """FiniteCheck checks the rows written since its last call (a run's checks cost O(N), not O(N²))."""
    from dmeda_ctrl.fmu.results import FiniteCheck

    times = np.linspace(0.0, 0.9, 10)
    rec = np.ones((10, 2))
    check = FiniteCheck(times, {"p:x": rec})
    check(3)
    rec[2, 0] = np.nan  # in a row checked already: not scanned again
    check(3)
    check(6)
    rec[8, 1] = np.inf
    with pytest.raises(DivergenceError, match=r"at t = 0\.8 s"):
        check(9)


def test_wall_check_raises_only_beyond_its_limit():
    wall_check(time.perf_counter(), None, 1.0)
    wall_check(time.perf_counter(), 60.0, 1.0)
    with pytest.raises(SimulationError, match=r"wall-time limit of 1 s at t = 2\.5 s \(--timeout\)"):
        wall_check(time.perf_counter() - 2.0, 1.0, 2.5)


def _result(stopped=None) -> SystemResult:
    t = np.array([0.0, 0.5, 1.0])
    outputs = {
        "plant.x": np.array([0.1, 0.2, 1 / 3]),
        "plant.v": np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]),  # an FMI 3 array of two
        "plant.on": np.array([True, False, True]),
    }
    return SystemResult(t, outputs, {"ctrl": np.zeros((3, 1))}, stopped, {"steps": 2})


def test_columns_csv_final_and_summary(tmp_path):
    res = _result()
    assert list(res.columns()) == ["time", "plant.x", "plant.v[1]", "plant.v[2]", "plant.on"]
    path = tmp_path / "run.csv"
    res.to_csv(path)
    rows = list(csv.reader(path.read_text().splitlines()))
    assert rows[0] == ["time", "plant.x", "plant.v[1]", "plant.v[2]", "plant.on"]
    assert rows[3] == ["1.0", "0.3333333333333333", "5.0", "6.0", "1"] and rows[2][-1] == "0"
    assert res.final() == {"plant.x": pytest.approx(1 / 3, abs=0), "plant.v": [5.0, 6.0], "plant.on": True}
    summary = res.to_dict()
    assert summary["t_end"] == 1.0 and summary["samples"] == 3 and summary["complete"] is True
    assert summary["meta"] == {"steps": 2} and "outputs" not in summary


def test_a_stopped_run_is_not_complete():
    stop = {"kind": "terminate", "instance": "plant", "t": 0.5, "message": "done"}
    res = _result(stop)
    assert not res.complete and res.to_dict()["stopped"] == stop


def test_csv_text_is_exact_and_npz_round_trips(tmp_path):
    """Every cell as its own formatting would write it (repr for floats); .npz keeps every bit."""
    from dmeda_ctrl.fmu.results import csv_text, write_columns

    rng = np.random.default_rng(3)
    cols = {
        "time": np.linspace(0.0, 1.0, 7),
        "a.x": rng.standard_normal(7) * 1e-7,
        "a.n": np.arange(7, dtype=np.int32) - 3,
        "a.u": np.arange(7, dtype=np.uint64) + 2**63,
        "a.b": np.arange(7) % 2 == 0,
        "a.s": np.array(['x"y', "", "z", "a,b", "q", "r", "s"], dtype=object),
        "a.f": np.array([-0.0, 3e38, 2.5, 1 / 3, 7.0, 1e-40, 0.1], dtype=np.float32),
    }
    text = csv_text(cols)
    lines = text.splitlines()
    assert lines[0] == ",".join(cols)
    assert lines[1].split(",")[3:5] == ["9223372036854775808", "1"]
    assert lines[1].split(",")[-1] == "-0.0" and ',"a,b",' in lines[4]
    rows = list(csv.reader(lines[1:]))
    for j, (name, col) in enumerate(cols.items()):
        cells = [r[j] for r in rows]
        if col.dtype.kind == "f":  # float32 widened to float64 exactly: the same float32 back
            back = np.array([float(c) for c in cells]).astype(col.dtype)
            assert np.array_equal(back.view(np.uint8), col.view(np.uint8)), name
        elif name == "a.s":
            assert cells == list(col)
        else:
            assert [int(c) for c in cells] == [int(v) for v in col], name
    assert csv_text({"time": np.zeros(0)}) == "time\n"
    write_columns(tmp_path / "r.npz", cols)
    with np.load(tmp_path / "r.npz", allow_pickle=True) as z:
        assert list(z.files) == list(cols)
        assert np.array_equal(z["a.x"], cols["a.x"]) and z["a.n"].dtype == np.int32
    write_columns(tmp_path / "r.csv", cols)
    assert (tmp_path / "r.csv").read_text() == text


def _hard_doubles(n: int, seed: int) -> np.ndarray:
    """Random bit patterns (every exponent, subnormals), ±0, extremes and powers of two and ten."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64, size=n, dtype=np.uint64)
    sub = rng.integers(1, 2**52, size=n // 8, dtype=np.uint64)  # subnormals of both signs, all sizes
    sub >>= rng.integers(0, 52, size=sub.size, dtype=np.uint64)
    sub[sub == 0] = 1
    sub[::2] |= np.uint64(1 << 63)
    special = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308]
    special += [1.7976931348623157e308, -1.7976931348623157e308, 1e16, 1e15, 1e-5, 1e-4, 0.1, 1 / 3]
    special += [2.0**e for e in range(-1074, 1024, 7)] + [10.0**e for e in range(-323, 309, 3)]
    special += [9007199254740993.0, 4503599627370496.5, 123456789012345680.0]
    special += [9.9184321656984e-310]  # a subnormal whose shortest digits are fewer than 15
    v = np.concatenate([bits.view(np.float64), sub.view(np.float64), np.array(special)])
    return v[np.isfinite(v)]


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_every_float_reads_back_bit_for_bit(tmp_path, monkeypatch, compiled):
    """float(text) == value bitwise for 4000 hard values, and the text is repr's (both paths)."""
    from dmeda_ctrl.fmu import csvwrite
    from dmeda_ctrl.fmu.results import write_columns

    if not compiled:
        monkeypatch.setattr(csvwrite, "_library", lambda: "switched off in the test")
    elif csvwrite.formatter_status() != "compiled":
        pytest.fail(f"the compiled CSV formatter is unavailable: {csvwrite.formatter_status()}")
    monkeypatch.setattr(csvwrite, "CHUNK_BYTES", 50_000)  # blocks of 390 rows
    v = _hard_doubles(4000, seed=11)
    cols = {"time": np.arange(v.size) * 1e-3, "x": v, "neg": -v[::-1].copy(), "strided": np.c_[v, v][:, 1]}
    write_columns(tmp_path / "r.csv", cols)
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "time,x,neg,strided" and len(lines) == v.size + 1
    table = [line.split(",") for line in lines[1:]]
    for j, col in enumerate(cols.values()):
        back = np.array([float(r[j]) for r in table])
        assert np.array_equal(back.view(np.uint64), col.view(np.uint64))
    assert [r[1] for r in table] == [repr(x) for x in v.tolist()]  # the shortest, closest digits
    assert np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)[:, 1].tobytes() == v.tobytes()


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".mat"])
def test_a_non_finite_value_writes_no_file(tmp_path, suffix):
    from dmeda_ctrl.fmu.results import write_columns

    y = np.array([1.0, 2.0, np.inf, 4.0])
    with pytest.raises(DivergenceError, match=r"non-finite value \(inf\) of a\.y at t = 0\.2 s \(row 3\)"):
        write_columns(tmp_path / f"r{suffix}", {"time": np.arange(4) * 0.1, "a.y": y})
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".mat"])
def test_a_staged_output_written_again_holds_only_the_last_write(tmp_path, suffix):
    """A declared output's temporary is the same file at each write: a shorter second write
    leaves nothing of the first (a stale tail: extra CSV rows, a corrupt zip)."""
    from scipy.io import loadmat

    from dmeda_ctrl.fmu.results import write_columns
    from dmeda_ctrl.io import OutputFiles

    path = tmp_path / f"r{suffix}"
    short = {"time": np.arange(3) * 0.5, "y": np.array([1.0, -0.0, 2.5])}
    with OutputFiles({"--csv": path}):
        write_columns(path, {"time": np.arange(500) * 0.1, "y": np.ones(500)})
        write_columns(path, short)
    if suffix == ".csv":
        assert path.read_bytes() == b"time,y\n0.0,1.0\n0.5,-0.0\n1.0,2.5\n"
    else:
        back = np.load(path) if suffix == ".npz" else loadmat(path)
        assert [back[k].ravel().tobytes() for k in short] == [v.tobytes() for v in short.values()]
    assert list(tmp_path.iterdir()) == [path]


def test_mat_file_reads_back_bit_for_bit(tmp_path):
    from scipy.io import loadmat

    from dmeda_ctrl.fmu.results import write_columns

    v = _hard_doubles(300, seed=5)
    cols = {
        "time": np.arange(v.size) * 0.5,
        "plant.x": v,
        "y[1]": -v,
        "n.count": np.arange(v.size, dtype=np.int32),
    }
    write_columns(tmp_path / "r.mat", cols)
    m = loadmat(tmp_path / "r.mat")
    assert [str(c[0]) for c in m["column_names"].ravel()] == list(cols)
    for var, col in zip(["time", "plant_x", "y_1_", "n_count"], cols.values()):
        assert m[var].shape == (v.size, 1) and m[var].dtype == col.dtype
        assert m[var].ravel().tobytes() == col.tobytes()


def test_mat_names_that_clash_and_unknown_suffixes_are_refused(tmp_path):
    from dmeda_ctrl.errors import FMUInputError
    from dmeda_ctrl.fmu.results import result_format, write_columns

    with pytest.raises(FMUInputError, match=r"'a\.b'.*'a_b' clashes; write \.csv or \.npz"):
        write_columns(tmp_path / "r.mat", {"a_b": np.zeros(2), "a.b": np.ones(2)})
    with pytest.raises(
        FMUInputError, match=r"--plot x\.txt: unknown result format '\.txt'.*\.csv, \.npz, \.mat"
    ):
        result_format("x.txt", "--plot")
    with pytest.raises(FMUInputError, match=r"unknown result format '\(no suffix\)'"):
        write_columns(tmp_path / "r", {"time": np.zeros(2)})
    assert result_format("R.CSV") == "csv" and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_blocks_of_rows_join_to_the_same_text_and_date_a_late_non_finite_value(monkeypatch, compiled):
    """csv_chunks formats into a reused buffer block by block: the same text for any block size."""
    from dmeda_ctrl.fmu import csvwrite

    if not compiled:
        monkeypatch.setattr(csvwrite, "_library", lambda: "switched off in the test")
    v = _hard_doubles(200, seed=2)
    cols = {"time": np.arange(v.size) * 0.25, "x": v, "held": np.repeat([1.5, -0.0], [100, v.size - 100])}
    whole = csvwrite.csv_bytes(cols)  # one block
    pieces = [bytes(p) for p in csvwrite.csv_chunks(cols, chunk_bytes=200)]  # 2 rows of 3 cells a block
    assert len(pieces) == 1 + (v.size + 1) // 2 and b"".join(pieces) == whole
    monkeypatch.setattr(csvwrite, "CHUNK_BYTES", 1000)
    assert csvwrite.csv_bytes(cols) == whole  # many blocks of the reused buffer, each copied in time
    assert whole.decode().splitlines()[101].split(",")[2] == "-0.0"
    cols["x"] = cols["x"].copy()
    cols["x"][150] = -np.inf
    with pytest.raises(DivergenceError, match=r"\(-inf\) of x at t = 37\.5 s \(row 151\)"):
        [bytes(p) for p in csvwrite.csv_chunks(cols, chunk_bytes=200)]


def _chain_run(path, duration, version=2, **options):
    """VanDerPol → Feedthrough → Feedthrough (FMI 2 CS: the compiled loop), the CSV streamed."""
    import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py

    from dmeda_ctrl.fmu.blocks import FMUBlock
    from dmeda_ctrl.fmu.system import System, SystemOptions

    ref = cache.reference_fmu
    blocks = [FMUBlock(n, ref(m, version), interface="CS") for n, m in [("vdp", "VanDerPol")] + [
        ("ft1", "Feedthrough"), ("ft2", "Feedthrough")]]  # fmt: skip
    conns = [
        ("vdp.x0", "ft1.Float64_continuous_input"),
        ("ft1.Float64_continuous_output", "ft2.Float64_continuous_input"),
        ("vdp.x1", "ft2.Float64_discrete_input"),
    ]
    with System(blocks, conns, options=SystemOptions(**options)) as s:
        return s.run(duration, 1e-3, csv=path)


@pytest.mark.parametrize("compiled_csv", [True, False], ids=["compiled", "python"])
def test_a_run_streams_its_csv_byte_for_byte_as_to_csv(tmp_path, monkeypatch, compiled_csv):
    """700 steps (two chunks of 256 and a partial one) and a 3-step run: the same bytes as csv_bytes."""
    from dmeda_ctrl.fmu import csvwrite

    if not compiled_csv:
        monkeypatch.setattr(csvwrite, "_library", lambda: "switched off in the test")
    res = _chain_run(tmp_path / "long.csv", 0.7)
    assert res.meta["loop"] == "compiled" and res.time.size == 701
    facts = res.meta["csv"]
    assert facts["streamed"] and facts["written"] and facts["rows"] == 701
    assert (tmp_path / "long.csv").read_bytes() == csvwrite.csv_bytes(res.columns())
    assert len(res.columns()) == 7 and np.ptp(res.outputs["vdp.x0"]) > 0.1  # time and 6 Float64 outputs
    short = _chain_run(tmp_path / "short.csv", 0.003)
    assert short.time.size == 4 and (tmp_path / "short.csv").read_bytes() == csvwrite.csv_bytes(
        short.columns()
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.csv", "short.csv"]


def test_the_python_loop_and_stage_coupling_stream_too(tmp_path, monkeypatch):
    from dmeda_ctrl.fmu.csvwrite import csv_bytes

    monkeypatch.setenv("DMEDA_FMU_COMPILED_LOOP", "0")
    res = _chain_run(tmp_path / "py.csv", 0.6, order="gauss-seidel")
    assert res.meta["loop"].startswith("python") and res.meta["csv"]["streamed"]
    assert (tmp_path / "py.csv").read_bytes() == csv_bytes(res.columns())
    x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("t"), ca.SX.sym("p", 0)
    decay = NativeBlock("d", ca.Function("decay", [x, u, t, p], [x, -x]), inputs=[], outputs=["y"],
                        states=["x"], x0=[1.0])  # fmt: skip
    with System([decay], [], options=SystemOptions(coupling="stage")) as s:
        res = s.run(0.6, 1e-3, csv=tmp_path / "stage.csv")
    assert res.time.size == 601 and (tmp_path / "stage.csv").read_bytes() == csv_bytes(res.columns())


def test_a_run_stopped_by_an_fmu_keeps_its_rows_and_a_discarded_one_writes_nothing(tmp_path, monkeypatch):
    """Stair terminates at t = 9 s after 900 steps (chunks streamed, then its last rows)."""
    import dmeda_fmu_test_cache as cache

    from dmeda_ctrl.fmu.blocks import FMUBlock
    from dmeda_ctrl.fmu.csvwrite import csv_bytes

    opts = SystemOptions(record=("m.counter",))
    with System([FMUBlock("m", cache.reference_fmu("Stair", 2), interface="CS")], options=opts) as s:
        res = s.run(12.0, 0.01, csv=tmp_path / "stair.csv")
    assert res.meta["loop"] == "compiled" and res.stopped["kind"] == "terminate"
    assert res.time[-1] == pytest.approx(9.0, abs=1e-9) and res.meta["csv"]["rows"] == res.time.size
    text = (tmp_path / "stair.csv").read_bytes()
    assert text == csv_bytes(res.columns()) and text.endswith(b",10\n")
    block = FMUBlock("d", cache.discard_slave())
    with System([block]) as s:
        s.check()
        original = block.adapter.instantiate

        def instantiate_without_terminated_flag():  # as in test_fmu_system: fmi2Discard at t = 0.5 s
            original()

            def not_terminated(c, kind, ref):
                ref._obj.value = 0
                return 0

            block.adapter._lib.functions["fmi2GetBooleanStatus"] = not_terminated

        monkeypatch.setattr(block.adapter, "instantiate", instantiate_without_terminated_flag)
        res = s.run(1.0, 0.1, csv=tmp_path / "discarded.csv")
    assert res.stopped["kind"] == "discard" and res.meta["csv"] == {
        "path": str(tmp_path / "discarded.csv"), "written": False, "streamed": True,
    }  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stair.csv"]


def test_a_diverging_run_leaves_no_csv_and_other_suffixes_are_refused(tmp_path):
    """x' = x² from x = 1 blows up at t = 1 s: chunks were streamed, the temporary goes."""
    from dmeda_ctrl.errors import FMUInputError

    x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("t"), ca.SX.sym("p", 0)
    f = ca.Function("blowup", [x, u, t, p], [x, x**2])
    block = NativeBlock("b", f, inputs=[], outputs=["y"], states=["x"], x0=[1.0])
    with System([block]) as s:
        with pytest.raises(DivergenceError, match=r"diverged at t = .* s: non-finite value of b:y") as err:
            s.run(3.0, 1e-3, csv=tmp_path / "r.csv")
        assert 0.9 < err.value.t < 1.1
        with pytest.raises(FMUInputError, match=r"the file written while stepping is a \.csv"):
            s.run(0.1, 1e-3, csv=tmp_path / "r.npz")
    assert list(tmp_path.iterdir()) == []


def test_columns_that_are_not_views_of_the_records_are_written_after_the_run(tmp_path, monkeypatch):
    """A column copied (so it would not see the rows filled later) is not streamed: same file."""
    from dmeda_ctrl.fmu import runner
    from dmeda_ctrl.fmu.csvwrite import csv_bytes

    flat = runner.flat_columns
    monkeypatch.setattr(runner, "flat_columns", lambda items: {k: v.copy() for k, v in flat(items).items()})
    res = _chain_run(tmp_path / "after.csv", 0.3)
    assert res.meta["csv"] == {"path": str(tmp_path / "after.csv"), "written": True, "streamed": False}
    assert (tmp_path / "after.csv").read_bytes() == csv_bytes(res.columns())
    assert res.time.size == 301 and np.ptp(res.outputs["vdp.x0"]) > 0.05  # x0: 2 -> 1.933


def test_suffix_format_chooses_by_the_suffix_in_any_case_and_names_the_valid_ones():
    from dmeda_ctrl.errors import FMUInputError
    from dmeda_ctrl.fmu.results import suffix_format

    formats = {".a": "alpha", ".b": "beta"}
    assert suffix_format("run.B", formats, "thing", "--out") == "beta"
    with pytest.raises(
        FMUInputError, match=r"^--out run\.c: unknown thing format '\.c'; the suffix chooses it: \.a, \.b$"
    ):
        suffix_format("run.c", formats, "thing", "--out")
