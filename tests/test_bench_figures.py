"""bench/figures.py: the paper's figures from synthetic runs — written as PNG files, atomically,
without pyplot state; runs without series or estimates and checkpoints before the first path
are skipped, not an error."""

from __future__ import annotations

import numpy as np

from dmeda_ctrl.bench.figures import fig8_convergence, fig9_figure, fig10_figure, fig11_figure

PNG = b"\x89PNG\r\n\x1a\n"


def _runs() -> list[dict]:
    t = np.linspace(0.0, 10.0, 101)
    series = {
        "t": t,
        "x": np.cos(t / 5),
        "y": np.sin(t / 5),
        "x_r": 2 * np.cos(t / 5),
        "y_r": 2 * np.sin(t / 5),
        "position_error": np.exp(-t),
        "xt_v": np.sign(np.sin(t)),
        "d_hat_v": np.sign(np.sin(t)) * (1 - np.exp(-t)),
        "v": 0.5 + 0 * t,
        "v_r": 0.5 + 0 * t,
        "omega": 0.1 + 0 * t,
        "omega_r": 0.1 + 0 * t,
    }
    scenarios = ("fig9_line", "fig9_circle", "fig10_square", "fig11_velocity")
    runs = [
        {"scenario": s, "controller": c, "series": series} for s in scenarios for c in ("dme-da", "ga-smc")
    ]
    no_estimate = {k: v for k, v in series.items() if k != "d_hat_v"}
    runs.append({"scenario": "fig10_square", "controller": "pso-ga-pid", "series": no_estimate})
    runs.append({"scenario": "fig9_line", "controller": "aco-nn"})  # no series: left out
    return runs


def test_the_control_figures_are_png_files_written_atomically(tmp_path):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    labels = {"dme-da": "DME-DA", "ga-smc": "GA-SMC"}
    for make, name in ((fig9_figure, "fig9.png"), (fig10_figure, "fig10.png"), (fig11_figure, "fig11.png")):
        make(_runs(), tmp_path / name, labels)
        assert (tmp_path / name).read_bytes()[:8] == PNG
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig10.png", "fig11.png", "fig9.png"]
    assert plt.get_fignums() == before


def test_the_convergence_figure_takes_gaps_before_the_first_path(tmp_path):
    curves = {
        "de-mmaco [detour + window LS]": {
            "q25": [None, 1.05, 1.0],
            "median": [None, 1.08, 1.01],
            "q75": [None, 1.1, 1.02],
        },
        "mmas [local, paper's η = 1/d]": {
            "q25": [1.2, 1.1, 1.05],
            "median": [1.3, 1.15, 1.06],
            "q75": [1.4, 1.2, 1.1],
        },
    }
    fig8_convergence([6, 10, 18], curves, tmp_path / "conv.png")
    assert (tmp_path / "conv.png").read_bytes()[:8] == PNG
