"""Table 1 / Fig. 7 benchmark functions (small versions) and the stored paper values."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.bench import continuous as bm
from dmeda_ctrl.errors import ConfigError


def test_table1_small_equal_budgets_and_stats():
    d = bm.table1(
        runs=3,
        dim=4,
        iterations=12,
        ants=8,
        algorithms=("de-mmaco", "pso", "cma-es"),
        functions=("sphere", "quartic"),
        seed=5,
    )
    assert d["protocol"]["budget"] == 96
    for f, per in d["results"].items():
        for _a, r in per.items():
            v = np.array(r["runs"])
            assert v.size == 3
            assert r["best"] == v.min() and r["worst"] == v.max()
            assert r["mean"] == pytest.approx(v.mean()) and r["median"] == pytest.approx(np.median(v))
        assert sorted(d["ranking_by_mean"][f]) == sorted(per)
    # common random numbers: run r uses the same seed for every algorithm
    assert d["results"]["sphere"]["pso"]["seeds"] == d["results"]["sphere"]["de-mmaco"]["seeds"]
    # noise-free values are below the observed ones on the noisy function only
    q = d["results"]["quartic"]["pso"]
    assert all(t <= o for t, o in zip(q["runs_true"], q["runs"]))
    s = d["results"]["sphere"]["pso"]
    assert s["runs_true"] == s["runs"]
    text = bm.format_table1(d)
    assert "sphere" in text and "de-mmaco" in text
    again = bm.table1(
        runs=3, dim=4, iterations=12, ants=8, algorithms=("de-mmaco",), functions=("sphere",), seed=5
    )
    assert again["results"]["sphere"]["de-mmaco"]["runs"] == d["results"]["sphere"]["de-mmaco"]["runs"]


def test_table1_two_workers_match_serial():
    kw = dict(runs=2, dim=3, iterations=6, ants=6, algorithms=("acor", "ga"), functions=("sphere",), seed=1)
    serial = bm.table1(workers=1, **kw)
    parallel = bm.table1(workers=2, **kw)
    for a in ("acor", "ga"):
        assert serial["results"]["sphere"][a]["runs"] == parallel["results"]["sphere"][a]["runs"]


def test_fig7_curves_monotone_and_plot(tmp_path):
    d = bm.fig7_convergence(runs=2, dim=5, iterations=15, ants=6, algorithms=("de-mmaco", "acor"))
    assert d["evaluations"][-1] == 90 and len(d["iterations"]) == 15
    for per in d["curves"].values():
        for c in per.values():
            med = np.array(c["median"])
            assert med.size == 15 and np.all(np.diff(med) <= 0)
            assert np.all(np.array(c["q25"]) <= np.array(c["q75"]))
    out = tmp_path / "fig7.png"
    bm.plot_convergence(d, out)
    assert out.stat().st_size > 1000


def test_bad_benchmark_input():
    with pytest.raises(ConfigError, match="did you mean"):
        bm.table1(runs=1, dim=2, iterations=2, ants=4, functions=("discuss",))
    with pytest.raises(ConfigError, match="runs"):
        bm.table1(runs=0, dim=2, iterations=2, ants=4)


def test_write_reports(tmp_path):
    out = bm.write_reports(
        tmp_path / "bench", runs=2, dim=3, iterations=5, ants=6, algorithms=("pso", "acor")
    )
    for name in out["files"]:
        assert (tmp_path / "bench" / name).stat().st_size > 0
    assert set(out["table1_mean"]) == {"schwefel12", "quartic"}
    import json

    data = json.loads((tmp_path / "bench" / "table1.json").read_text())
    assert data["results"]["quartic"]["pso"]["mean"] == out["table1_mean"]["quartic"]["pso"]
