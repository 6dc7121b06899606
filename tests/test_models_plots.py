"""models/plots.py: the tracking, comparison and disturbance figures are written atomically and
never drawn from a diverged run."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import line_run

from dmeda_ctrl.errors import AnalysisError


def test_plots_headless_and_atomic(tmp_path):
    import matplotlib.pyplot as plt  # only to check that no pyplot figure is created

    from dmeda_ctrl.models.plots import comparison_figure, disturbance_figure, save_figure, tracking_figure

    before = plt.get_fignums()
    t, st, rf = line_run(n=201, duration=20.0, offset=lambda t: 0.5 * np.exp(-t))
    xt = np.where((t % 10.0) < 5.0, 1.0, -1.0)
    z2 = xt + 0.1
    fig = tracking_figure(
        t,
        st,
        rf,
        commands=st[:, 3:5],
        z2=np.column_stack([z2, z2]),
        xt=np.column_stack([xt, xt]),
        title="run",
    )
    assert len(fig.axes) == 6
    path = save_figure(fig, tmp_path / "sub" / "run.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = save_figure(comparison_figure(t, {"a": st, "b": st}, rf), tmp_path / "cmp.svg")
    assert svg.read_text().lstrip().startswith("<?xml")
    save_figure(disturbance_figure(t, z2, xt, edges=(0.0, 5.0, 10.0, 15.0)), tmp_path / "d.pdf")
    assert (tmp_path / "d.pdf").read_bytes()[:4] == b"%PDF"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp.svg", "d.pdf", "sub"]  # no temp files
    assert plt.get_fignums() == before
    with pytest.raises(AnalysisError, match="unsupported figure format 'xyz'"):
        save_figure(fig, tmp_path / "f.xyz")
    with pytest.raises(AnalysisError, match="give both z2 and xt"):
        tracking_figure(t, st, rf, z2=z2)
    assert not (tmp_path / "f.xyz").exists()


def test_plots_refuse_non_finite_runs():
    """A diverged run is never drawn: every figure refuses NaN/inf samples."""
    from dmeda_ctrl.models.plots import comparison_figure, disturbance_figure, tracking_figure

    t, st, rf = line_run(n=51, duration=5.0, offset=lambda t: 0.5 * np.exp(-t))
    bad = st.copy()
    bad[30, 1] = np.nan
    with pytest.raises(AnalysisError, match="cannot plot states: it has non-finite samples"):
        tracking_figure(t, bad, rf)
    with pytest.raises(AnalysisError, match=r"cannot plot runs\['b'\]: it has non-finite"):
        comparison_figure(t, {"a": st, "b": bad}, rf)
    z2 = np.zeros(t.size)
    z2[-1] = np.inf
    with pytest.raises(AnalysisError, match="cannot plot z2"):
        disturbance_figure(t, z2, np.zeros(t.size))
    t_bad = t.copy()
    t_bad[0] = np.nan
    with pytest.raises(AnalysisError, match="sample times are not finite"):
        tracking_figure(t_bad, st, rf)
