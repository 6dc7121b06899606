"""analysis/observer_order.py: the any-order observer analysis of an ESO design against the
order-2 closed forms and an independent interconnection."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.analysis.observer import analyse_design, analyse_observer, observer_sweep
from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.models.eso import design_eso


def test_observer_study_accepts_designs():
    """Order 2: the design gives the ESOGains numbers; the general (any-order) machinery on
    the same design reproduces the closed forms (1e-8 relative); order 3: z3/f = β3/Δ
    checked against an independent interconnection of ESO and a disturbance-driven plant."""
    import control

    d2 = design_eso(2, 1.0, beta=[160.0, 110.0])
    a, b, g = (
        analyse_observer(d2).to_dict(),
        analyse_observer(ESOGains.paper()).to_dict(),
        analyse_design(d2, None, None).to_dict(),
    )
    for key in (
        "disturbance_bandwidth_rad_s",
        "noise_gain_peak",
        "noise_gain_h2",
        "square_wave_error_max_linear",
    ):
        assert a[key] == b[key]
        assert g[key] == pytest.approx(b[key], rel=1e-8)
    d3 = design_eso(3, 2.0, bandwidth=15.0)
    r = analyse_observer(d3)
    assert r.order == 3 and r.stable and len(r.beta) == 3
    assert r.disturbance_bandwidth_rad_s == pytest.approx(r.disturbance_bandwidth_analytic_rad_s, rel=1e-8)
    # plant ÿ = f + b0 u (u = 0) driven by f; ESO fed y: transfer f -> z3 equals β3/(s+ω)^3
    A_o, B_o, _ = d3.matrices()
    plant = control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]])
    eso = control.ss(A_o, B_o[:, :1], np.eye(3)[2:], [[0]])
    chain = control.series(plant, eso)
    w = np.array([0.3, 3.0, 15.0, 80.0])
    expected = 15.0**3 / (1j * w + 15.0) ** 3
    np.testing.assert_allclose(chain(1j * w).ravel(), expected, rtol=1e-10)
    sweep = observer_sweep([5.0, 10.0], design=d3)
    assert [x.order for x in sweep.analyses] == [3, 3]
    assert sweep.column("disturbance_bandwidth_rad_s")[1] > sweep.column("disturbance_bandwidth_rad_s")[0]


_W21 = 16.0 - 2.0**-21  # (s + w)^2 (s + 12) has every coefficient exact in binary


@pytest.mark.parametrize(
    ("beta", "stable"),
    [
        # (s+16)^2 (s+10): a double pole at z = -1 exactly; eigvals |z|max 0.9999999999999998
        ((42.0, 576.0, 2560.0), False),
        # (s+w)^2 (s+12): the double pole at z = -1 + 2^-24; eigvals |z|max 1.00000007
        ((2 * _W21 + 12.0, _W21**2 + 24.0 * _W21, 12.0 * _W21**2), True),
    ],
)
def test_the_order3_forward_euler_verdict_is_the_exact_schur_cohn_test(beta, stable):
    """Order 3 at T = 0.125 (every entry of I + T A exact): a double pole at or just inside
    z = -1, whose eigenvalues' moduli round to the wrong side of 1; the verdict follows the exact
    test (as the order-2 analysis and the sampled loops' do)."""
    from dmeda_ctrl.analysis.square_wave import SquareWaveSpec

    short = SquareWaveSpec(amplitude=2.0, period=4.0, duration=8.0, edge_window=0.5, dt=0.01)
    a = analyse_design(design_eso(3, 1.0, beta=beta), sample_time=0.125, square_wave=short)
    assert a.stable is stable  # the old rule |z|max >= 1 said the opposite (LAPACK's moduli above)
    assert 1.0 - 1e-6 < a.discrete_pole_radius < 1.0 + 1e-6  # still reported
    assert any("forward-Euler ESO with T=0.125 s is unstable" in n for n in a.notes) is not stable
