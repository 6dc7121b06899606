"""Every number the paper reports in §4 (Table 1, Figs. 7–11, Table 2), for side-by-side reports.

Source: the paper's §4.  Table 1 ("Experimental results on two test functions": D = 30,
500 iterations, 50 ants, 20 runs, MATLAB R2018b) is below.  Figure claims are quoted from the text
(the figures themselves are not available as data).  Table 2 values are ``(mean, std)``;
``significant`` marks the paper's "*" (p < 0.05 against DME-DA).  Note that the paper
prints identical ACO-NN and GA-SMC entries in most Table 2 rows, and that its planning rows
(replanning, grid success, path growth, time, memory) are listed under the *controller*
columns: the paper never says which planner each controller column used.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "TABLE1",
    "TABLE1_ALGORITHM_MAP",
    "FIG7",
    "FIG8",
    "FIG9",
    "FIG10",
    "FIG11",
    "TABLE2",
    "TABLE2_COLUMNS",
    "TABLE2_TEXT",
    "CONTROLLERS",
]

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

#: Controller columns of the paper's Table 2 (and Figs. 9–11), toolbox registry names.
CONTROLLERS = ("dme-da", "pso-ga-pid", "aco-nn", "ga-smc")
TABLE2_COLUMNS = {"dme-da": "DME-DA", "pso-ga-pid": "PSO-GA-PID", "aco-nn": "ACO-NN", "ga-smc": "GA-SMC"}

#: Fig. 7 claims (objective value of the best-so-far at an iteration).
FIG7: dict[str, dict[str, Any]] = {
    "bent_cigar": {
        "de-mmaco": "converges rapidly and stabilises at 0",
        "at_iteration_50": {"pso": 0.04, "acor": 0.12},
    },
    "discus": {
        "de-mmaco": "approaches 0 at iteration 40",
        "at_iteration_40": {"pso": 400.0},
        "acor": "large fluctuations between iterations 10 and 100, stable only after 200",
    },
}

#: Fig. 8 claims: path length increase relative to DE-MMACO (DE-MMACO = global shortest).
FIG8 = {
    "de-mmaco_ratio_to_shortest": 1.00,
    "iaco_vs_demmaco_percent": 15.0,
    "psorrt_vs_demmaco_percent": 13.0,
}

#: Fig. 9 claims [m].
FIG9 = {
    "line_dmeda_lateral_at_x_0.5": 0.10,
    "line_pid_nn_lateral_at_x_1.5": 0.35,
    "circle_dmeda_deviation_bound": 0.20,
    "circle_smc_max_deviation": 0.72,
}

#: Fig. 10 claims (square-wave disturbance estimation) [m/s²].
FIG10 = {
    "dmeda_error_bound": 0.5,
    "square_amplitude": 10.0,
    "pid_estimate_0_50s": 8.0,
    "nn": "fluctuates 0-100 s, reaches the actual 10 m/s² after 100 s",
    "smc": "delayed, aligns with the actual value after 150 s",
}

#: Fig. 11 claims [s].
FIG11 = {
    "dmeda_v_converges_within": 10.0,
    "dmeda_omega_converges_within": 4.0,
    "pid_v_stabilises_at": 280.0,
    "pid_omega_stabilises_at": 10.0,
    "nn_v": "consistently deviates, never reaches the target",
    "smc_omega": "fluctuates heavily 1-10 s",
}

#: Table 2: row key -> {"label", "unit", values: column -> (mean, std, significant)}.
TABLE2 = {
    "square_wave_error": {
        "label": "Square wave disturbance error",
        "unit": "m/s²",
        "values": {
            "dme-da": (0.50, 0.012, False),
            "pso-ga-pid": (3.00, 0.072, False),
            "aco-nn": (2.20, 0.053, True),
            "ga-smc": (2.20, 0.05, True),
        },
    },
    "noise_error": {
        "label": "Error under 20% speed noise",
        "unit": "m",
        "values": {
            "dme-da": (0.08, 0.002, False),
            "pso-ga-pid": (0.35, 0.008, False),
            "aco-nn": (0.25, 0.006, True),
            "ga-smc": (0.25, 0.0004, True),
        },
    },
    "delay_overshoot": {
        "label": "100 ms delay overshoot",
        "unit": "%",
        "values": {
            "dme-da": (4.2, 0.10, False),
            "pso-ga-pid": (25.3, 0.61, True),
            "aco-nn": (15.2, 0.36, True),
            "ga-smc": (15.2, 0.36, True),
        },
    },
    "replanning_success": {
        "label": "Success rate of dynamic obstacle replanning",
        "unit": "%",
        "values": {
            "dme-da": (96.0, 2.30, False),
            "pso-ga-pid": (82.0, 1.97, True),
            "aco-nn": (87.0, 2.09, True),
            "ga-smc": (87.0, 2.09, True),
        },
    },
    "grid20_success": {
        "label": "20x20 grid success rate",
        "unit": "%",
        "values": {
            "dme-da": (100.0, 0.0, False),
            "pso-ga-pid": (92.0, 2.21, True),
            "aco-nn": (96.0, 2.30, True),
            "ga-smc": (96.0, 2.30, True),
        },
    },
    "grid50_success": {
        "label": "50x50 grid success rate",
        "unit": "%",
        "values": {
            "dme-da": (98.5, 2.36, False),
            "pso-ga-pid": (85.3, 2.05, True),
            "aco-nn": (89.7, 2.15, True),
            "ga-smc": (89.7, 2.15, True),
        },
    },
    "path_growth": {
        "label": "Path length growth rate",
        "unit": "%",
        "values": {
            "dme-da": (5.2, 0.12, False),
            "pso-ga-pid": (16.8, 0.40, True),
            "aco-nn": (14.9, 0.36, True),
            "ga-smc": (14.9, 0.36, True),
        },
    },
    "planning_time": {
        "label": "Single planning time",
        "unit": "ms",
        "values": {
            "dme-da": (125.0, 3.0, False),
            "pso-ga-pid": (156.0, 3.7, True),
            "aco-nn": (138.0, 3.3, True),
            "ga-smc": (138.0, 3.3, True),
        },
    },
    "planning_memory": {
        "label": "Memory usage",
        "unit": "MB",
        "values": {
            "dme-da": (45.0, 1.1, False),
            "pso-ga-pid": (52.0, 1.2, True),
            "aco-nn": (48.0, 1.3, True),
            "ga-smc": (46.0, 1.1, False),
        },
    },
}

#: Claims in the Table 2 text.
TABLE2_TEXT = {
    "line_position_error_max": (0.10, 0.002),
    "circle_position_error_max": (0.20, 0.005),
    "accuracy_improvement_percent": "about 50-70% over the comparison models",
}
