"""bench/paper_values.py: the paper's Table 1 as stored is self-consistent."""

from __future__ import annotations

from dmeda_ctrl.bench.paper_values import TABLE1, TABLE1_ALGORITHM_MAP


def test_paper_table_is_consistent():
    assert set(TABLE1) == {"schwefel12", "quartic"}
    for per in TABLE1.values():
        assert set(per) == set(TABLE1_ALGORITHM_MAP)
        for row in per.values():
            assert row["best"] <= row["median"] <= row["worst"]
            assert row["best"] <= row["mean"] <= row["worst"]
    assert TABLE1["schwefel12"]["DE-MMACO"]["best"] == 3.15e-54
    assert TABLE1["quartic"]["PSO-RRT"]["worst"] == 8.85
