"""The planning bench tables (``dmeda_ctrl/bench/planning.py``)."""

from __future__ import annotations


def test_bench_tables_spend_equal_walks(tmp_path, monkeypatch):
    """Reads the produced Fig. 8 and Table 2 raw data: every configuration spent the same walks."""
    from dmeda_ctrl.bench import exp_paths
    from dmeda_ctrl.bench.results import BenchContext

    monkeypatch.setattr(exp_paths, "QUICK_WALKS", 18)
    ctx = BenchContext(out=tmp_path, quick=True, runs=2, seed=0)
    res = exp_paths.fig8(ctx)
    walks = {r["configuration"]: r["walks"] for r in res.raw if not r["configuration"].startswith("astar")}
    assert set(walks.values()) == {18} and len(walks) >= 8
    rows = {r["configuration"]: r for r in res.tables[0].rows}
    assert all(rows[c]["walks"] == "18–18" for c in walks)
    assert any("beat plain MMAS at equal walks" in n for n in res.notes)
    curves = res.tables[1].rows
    assert {r["walks"] for r in curves} >= {6, 10, 18}
    assert (tmp_path / "fig8_convergence.png").is_file()
    _, _, raw, _ = exp_paths.table2_planning(BenchContext(out=tmp_path, quick=True, runs=1, seed=0))
    budgets = [
        (r["walks_min"], r["walks_max"])
        for r in raw
        if r["group"] != "replan" and not r["planner"].startswith("astar")
    ]
    assert budgets and set(budgets) == {(18, 18)}
