"""analysis/frequency.py: frequency responses against python-control and closed forms, the grid
and bad requests, and the figures as PNG/SVG without pyplot state."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.analysis.frequency import (
    default_grid,
    evaluate,
    figure_base64,
    figure_png,
    frequency_response,
    pole_map_figure,
)
from dmeda_ctrl.errors import AnalysisError


def test_svg_figures_are_svg_documents():
    """--svg writes each report figure through figure_svg (checked on one small figure:
    rendering all six costs more than the CLI mapping it would test)."""
    import xml.etree.ElementTree as ET

    from dmeda_ctrl.analysis.frequency import figure_svg, pole_map_figure

    svg = figure_svg(pole_map_figure({"a": [complex(-1.0, 2.0), complex(-1.0, -2.0)]}, title="poles"))
    root = ET.fromstring(svg)
    assert root.tag.endswith("svg") and svg.lstrip().startswith(b"<?xml")


def test_state_space_and_transfer_function_responses_agree_with_python_control():
    """G(s) = 4 / (s² + 0.8 s + 4): the batched state-space solve, the transfer function and
    python-control's own frequency response agree (1e-12); |G| and the phase at ω = 2 are the
    closed forms 1/(2ζ) = 2.5 and −90°."""
    import control

    tf = control.tf([4.0], [1.0, 0.8, 4.0])
    ss = control.ss(tf)
    w = np.array([0.1, 1.0, 2.0, 10.0])
    reference = control.frequency_response(tf, w).complex.ravel()
    np.testing.assert_allclose(evaluate(ss, w), reference, rtol=1e-12)
    resp = frequency_response(tf, w)
    np.testing.assert_allclose(resp.response, reference, rtol=1e-12)
    assert resp.magnitude[2] == pytest.approx(2.5, rel=1e-12)
    assert resp.phase_deg[2] == pytest.approx(-90.0, abs=1e-9)
    assert resp.magnitude_db[2] == pytest.approx(20 * np.log10(2.5), rel=1e-12)
    assert set(resp.to_dict()) == {"omega", "magnitude_db", "phase_deg"}
    static = control.ss([], [], [], [[3.0]])
    np.testing.assert_array_equal(evaluate(static, w), np.full(4, 3.0 + 0j))


def test_default_grid_and_bad_requests():
    grid = default_grid(0.1, 1000.0, 5)
    np.testing.assert_allclose(grid, [0.1, 1.0, 10.0, 100.0, 1000.0], rtol=1e-12)
    with pytest.raises(AnalysisError, match="invalid frequency grid lo=10, hi=1, n=5"):
        default_grid(10, 1, 5)
    with pytest.raises(AnalysisError, match="frequencies must be finite and > 0"):
        frequency_response(lambda s: 1 / (s + 1), [1.0, 0.0])
    import control

    mimo = control.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)))
    with pytest.raises(AnalysisError, match="frequency_response is SISO; select one input/output first"):
        frequency_response(mimo, [1.0])


def test_figures_render_to_png_without_pyplot_state():
    import base64

    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    png = figure_png(pole_map_figure({"a": [complex(-1.0, 2.0)]}, title="poles"))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    uri = figure_base64(pole_map_figure({"a": [-2.0]}))
    assert uri.startswith("data:image/png;base64,")
    assert base64.b64decode(uri.removeprefix("data:image/png;base64,"))[:4] == b"\x89PNG"
    assert plt.get_fignums() == before
