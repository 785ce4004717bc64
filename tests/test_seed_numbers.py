"""The seed's published single-PFVA numbers (design note §1 and §4)."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.dynamics import metrics
from pfva_dyn.model import rsf_ratios


@pytest.mark.parametrize("rsf, mu", [(1.0, 0.25), (24.3, 0.038), (255.4, 0.0039)])
def test_coupling_factor_published(rsf, mu):
    # Eq. 5.28: 25 % at rho = 1, 3.8 % at 24.3, 0.39 % at 255.4 (two significant figures).
    assert metrics.coupling_factor(rsf) == pytest.approx(mu, rel=0.01)


def test_coupling_factor_is_gv_gf_and_max_at_one():
    r = np.linspace(1, 300, 500)
    gv, gf = rsf_ratios(r)
    np.testing.assert_allclose(metrics.coupling_factor(r), gv * gf)
    assert metrics.coupling_factor(r).max() == pytest.approx(0.25)


def test_prototype_ratios_and_stdr():
    gv, gf = rsf_ratios(24.27)
    assert gf == pytest.approx(0.9604, abs=5e-5)
    assert gv == pytest.approx(0.0396, abs=5e-5)
    # Eq. 5.22: 24.27 x 0.69/0.98 = 17.08 (the seed truncates 17.088)
    assert metrics.stdr(24.27, 0.69, 0.98) == pytest.approx(17.08, abs=0.01)
    # back-end belt 0.4383 on the VA: gross FA/VA scaling 55.367
    assert (gf * 1.0) / (gv * 0.4383) == pytest.approx(55.367, rel=2e-4)


def test_design_torque_split_case1_j1():
    tv, tf = metrics.static_split(150.0, 255.4)
    assert tv == pytest.approx(0.585, abs=5e-4)
    assert tf == pytest.approx(149.415, abs=5e-4)
    assert tv + tf == pytest.approx(150.0)


def test_fa_va_sensitivity_1131():
    assert metrics.fa_va_sensitivity(255.4, 0.225, 0.997) == pytest.approx(1131, abs=1.0)


def test_example_6_4_collision_split():
    # A 125.757 N m output peak shared losslessly: 120.8 N m on the FA, 4.98 N m on the VA.
    tv, tf = metrics.static_split(125.757, 24.27)
    assert tf == pytest.approx(120.8, abs=0.05)
    assert tv == pytest.approx(4.98, abs=0.005)


def test_output_position_uncertainty_044_arcmin():
    assert metrics.output_position_uncertainty(25.1, 2.5, 0.45) == pytest.approx(0.44, abs=0.005)
    # dominated by the FA: with a perfect VA the error is g_f * 0.45
    assert metrics.output_position_uncertainty(25.1, 0.0, 0.45) == pytest.approx(
        25.1 / 26.1 * 0.45)


def test_overall_efficiency_limits_eq_4_12():
    eta_v, eta_f, r = 0.69, 0.98, 24.27
    assert metrics.overall_efficiency(np.inf, r, eta_v, eta_f) == pytest.approx(eta_v)
    assert metrics.overall_efficiency(1e12, r, eta_v, eta_f) == pytest.approx(eta_v, rel=1e-9)
    assert metrics.overall_efficiency(0.0, r, eta_v, eta_f) == pytest.approx(eta_f)
    lam = np.logspace(-3, 4, 200)
    eta = metrics.overall_efficiency(lam, r, eta_v, eta_f)
    assert np.all((eta >= eta_v - 1e-12) & (eta <= eta_f + 1e-12))
    assert np.all(np.diff(eta) < 0)  # monotone from eta_f to eta_v


def test_effective_inertia_ratio_limits_eq_4_31():
    r, IM, Ivf = 24.27, 40.0, 0.3
    assert metrics.effective_inertia_ratio(np.inf, r, IM, Ivf) == pytest.approx((1 + r) ** 2)
    assert metrics.effective_inertia_ratio(1e9, r, IM, Ivf) == pytest.approx((1 + r) ** 2,
                                                                               rel=1e-6)
    assert metrics.effective_inertia_ratio(0.0, r, IM, Ivf) == pytest.approx(
        IM * (1 + r) ** 2 / r**2)
    assert np.isinf(metrics.effective_inertia_ratio(-r, r, IM, Ivf))
    near = metrics.effective_inertia_ratio(-r + 1e-4, r, IM, Ivf)
    assert near > 1e9


def test_itdr_limits():
    # No load, no coupling inertia: ITDR = I_Mf/I_Mv * psi (Eq. 5.39 with I_vf = 0).
    blk = np.diag([1e-4, 5e-3])
    assert metrics.itdr(24.27, blk, 0.0, 1.0, 2.0) == pytest.approx(5e-3 * 2 / 1e-4)
    # rho -> inf with a load: the whole output inertia acts on the FA.
    big = metrics.itdr(1e9, blk, 0.225, 1.0, 1.0)
    assert big == pytest.approx((5e-3 + 0.225) / 1e-4, rel=1e-5)


def test_power_flow_modes_table_4_1():
    P = np.array([[1, 1, -2], [1, -0.5, -0.5], [-0.5, 1, -0.5], [-1, -1, 2], [1, -2, 1],
                  [-2, 1, 1], [0, 1, -1]], dtype=float)
    modes = metrics.power_flow_mode(P[:, 0], P[:, 1], P[:, 2])
    assert modes.tolist() == ["d", "a", "b", "c", "e", "f", ""]


def test_futile_power_example_4_2():
    # rho = 1, tau_o = -100 N m, VA at 15 rad/s, FA faster than the VA (lambda < 1 here means
    # the FA is faster): the rolling power reverses and futile power appears.
    r = 1.0
    gv, gf = rsf_ratios(r)
    tau_o = -100.0
    tv, tf = -gv * tau_o, -gf * tau_o
    dv = 15.0
    slow = metrics.futile_power_ratio(tv, dv, 0.5 * dv, -tau_o * (gv * dv + gf * 0.5 * dv))
    fast = metrics.futile_power_ratio(tv, dv, 2.0 * dv, -tau_o * (gv * dv + gf * 2.0 * dv))
    assert slow == 0.0
    assert fast > 0.0
    # futile = |rolling| = tv*(dv - df) in magnitude
    assert fast * abs(tau_o * (gv * dv + gf * 2 * dv)) == pytest.approx(abs(tv * (dv - 2 * dv)))
    del tf
