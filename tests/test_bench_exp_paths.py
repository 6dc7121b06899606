"""bench/exp_paths.py: Fig. 8 and Table 2 spend equal walks per configuration; the paired
verdicts against the paper's claims (exact Wilcoxon p-values)."""

from __future__ import annotations

import pytest

from dmeda_ctrl.bench import exp_paths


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


def _ratios(percent: float, n: int = 12) -> tuple[list, list]:
    """n paired lengths: the other planner longer by percent + 0.1·i % than a DE-MMACO at 10."""
    base = [10.0] * n
    return [10.0 * (1.0 + (percent + 0.1 * i) / 100.0) for i in range(n)], base


@pytest.mark.parametrize(
    ("percent", "paper", "verdict"),
    [
        (10.0, 10.0, "reproduced"),
        (10.0, 40.0, "direction reproduced, size NOT"),
        (-10.0, 10.0, "NOT reproduced"),
    ],
)
def test_paired_verdict(percent, paper, verdict):
    """12 pairs all of one sign: the exact two-sided Wilcoxon p is 2/2¹² = 4.883e-04."""
    ours, base = _ratios(percent)
    mean = percent + 0.1 * 5.5
    text = exp_paths.paired_verdict(ours, base, paper, "IACO")
    shown = float(text.removeprefix("IACO: ").split(" ± ")[0])  # 3 significant digits
    assert shown == pytest.approx(mean, abs=0.051) and "over 12 paired runs" in text
    assert "(Wilcoxon p = 4.883e-04)" in text and text.endswith(f"vs the paper's {paper:g} % — {verdict}.")
    assert exp_paths.paired_verdict([None] * 3, [1.0, 2.0, 3.0], 10.0, "IACO") == (
        "IACO: not enough paired runs for a verdict."
    )


def test_de_vs_mmas_answers():
    shorter, base = _ratios(-5.0)
    assert "? YES: DE-MMACO is significantly shorter" in exp_paths.de_vs_mmas(shorter, base, "octile")
    longer, _ = _ratios(5.0)
    assert "? NO: plain MMAS is significantly shorter" in exp_paths.de_vs_mmas(longer, base, "octile")
    same = exp_paths.de_vs_mmas(base, base, "octile")
    assert "NO: no significant difference" in same and "12 paired runs, p = 1)" in same
    assert exp_paths.de_vs_mmas([], [], "detour") == "DE vs MMAS (detour): not enough paired runs."
