"""The closed loop's signal flow and delay model (``models/tracking_loop_graph.py``): the Padé
approximant of a pure delay matches its transfer function at every frequency, per channel, and
adds ``order`` states per delayed channel to the closed loop; the signal flow itself is tested
through :func:`~dmeda_ctrl.models.tracking_loop.closed_loop` in ``test_models_tracking_loop.py``."""

from __future__ import annotations

import casadi as ca
import numpy as np

from dmeda_ctrl.models.tracking_loop import closed_loop
from dmeda_ctrl.models.tracking_loop_graph import pade_delay
from dmeda_ctrl.models.tracking_loop_layouts import ClosedLoopOptions


def test_pade_delay_frequency_response():
    T = 0.1
    for order in (1, 2):
        tau, xd = ca.SX.sym("tau", 2), ca.SX.sym("xd", 2 * order)
        y, xdot = pade_delay(tau, xd, T, order)
        A, B = (np.asarray(ca.evalf(ca.jacobian(xdot, v))) for v in (xd, tau))
        C, D = (np.asarray(ca.evalf(ca.jacobian(y, v))) for v in (xd, tau))
        for w in (0.0, 3.0, 20.0):
            G = C @ np.linalg.solve(1j * w * np.eye(2 * order) - A, B) + D
            s = 1j * w * T
            exact = (
                (1 - s / 2) / (1 + s / 2)
                if order == 1
                else (1 - s / 2 + s * s / 12) / (1 + s / 2 + s * s / 12)
            )
            np.testing.assert_allclose(np.diag(G), [exact, exact], rtol=1e-10, atol=1e-12)
            assert abs(G[0, 1]) < 1e-12
    loop = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.1))
    assert loop.n_states == loop.n_core + 4 and loop.state_names[-1] == "delay_tau_l_2"
