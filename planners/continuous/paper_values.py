"""The paper's Table 1 ("Experimental results on two test functions"), for side-by-side reports.

Source: ``seed/paper.txt``, Table 1 — DE-MMACO, IACO and PSO-RRT, D = 30, 500 iterations,
50 ants, 20 runs, MATLAB R2018b.  Columns in the paper: "Optimal value" (best),
"Average value" (mean), "Intermediate value" (median), "Worst value".  The paper does not
say whether the Quartic numbers include the U[0, 1) noise (they are consistent with a
single noisy evaluation of the returned point).  Note the PSO-RRT Schwefel 1.2 row is
constant (5.96E-03 in every column), and the PSO-RRT Quartic mean (1.12) exceeds its
median (0.293) by 4×, as printed.
"""

from __future__ import annotations

__all__ = ["TABLE1", "TABLE1_ALGORITHM_MAP"]

#: function -> paper algorithm -> statistic -> value
TABLE1: dict[str, dict[str, dict[str, float]]] = {
    "schwefel12": {
        "DE-MMACO": {"best": 3.15e-54, "mean": 1.33e-49, "median": 7.87e-51, "worst": 8.21e-49},
        "IACO": {"best": 3.95e-13, "mean": 7.75e00, "median": 7.92e-01, "worst": 6.32e01},
        "PSO-RRT": {"best": 5.96e-03, "mean": 5.96e-03, "median": 5.96e-03, "worst": 5.96e-03},
    },
    "quartic": {
        "DE-MMACO": {"best": 1.12e-01, "mean": 3.00e-01, "median": 3.19e-01, "worst": 5.41e-01},
        "IACO": {"best": 1.64e-01, "mean": 5.61e-01, "median": 5.91e-01, "worst": 9.98e-01},
        "PSO-RRT": {"best": 2.91e-01, "mean": 1.12e00, "median": 2.93e-01, "worst": 8.85e00},
    },
}

#: paper algorithm -> toolbox optimiser that stands for it in the continuous benchmark
TABLE1_ALGORITHM_MAP: dict[str, str] = {"DE-MMACO": "de-mmaco", "IACO": "acor", "PSO-RRT": "pso"}
