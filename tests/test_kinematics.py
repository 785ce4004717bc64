"""PFVA kinematics: inverses, null space, task space, singularities, null-space speeds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfva_dyn.dynamics import kinematics as K
from pfva_dyn.model import (
    PFVA,
    Gear,
    InputSpec,
    Transmission,
    arm3r,
    example_robot,
    random_pfva_transmission,
)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_min_norm_inverse_and_null_space(seed):
    rng = np.random.default_rng(seed)
    r = example_robot("ur5")
    rob = r.with_transmission(random_pfva_transmission(r.joint_names, rng))
    dth = rng.normal(size=(4, 6))
    k = rng.normal(size=(4, 6))
    base = K.inverse_velocity(rob, dth)
    full = K.inverse_velocity(rob, dth, k)
    np.testing.assert_allclose(K.forward(rob, base) - rob.transmission.offset,
                               dth, atol=1e-12)
    np.testing.assert_allclose(full @ rob.transmission.G.T, dth, atol=1e-10)
    # the pseudo-inverse part is the minimum-norm solution: orthogonal to the null space
    np.testing.assert_allclose(base @ rob.transmission.N, 0.0, atol=1e-10)
    assert np.all(np.linalg.norm(full, axis=1) >= np.linalg.norm(base, axis=1) - 1e-12)


def test_null_space_ratio_is_minus_rho():
    rob = arm3r.robot(3)
    v = K.inverse_velocity(rob, np.zeros(3), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(v[:3] / v[3:], -np.array([255.4, 24.3, 1.0]))


def test_single_set_inverses():
    rob = arm3r.robot(3)
    dth = np.array([0.1, -0.2, 0.3])
    va, fa = K.va_only(rob, dth), K.fa_only(rob, dth)
    np.testing.assert_allclose(va[3:], 0.0)
    np.testing.assert_allclose(fa[:3], 0.0)
    np.testing.assert_allclose(va @ rob.transmission.G.T, dth)
    np.testing.assert_allclose(fa @ rob.transmission.G.T, dth)
    np.testing.assert_allclose(va[:3] * np.array([1 / 256.4, 1 / 25.3, 0.5]), dth)
    # a geared joint keeps its motor in the FA-only inverse
    r = example_robot("ur5")
    specs = {j: (Gear(100.0, InputSpec(1e-4)) if i == 0 else PFVA(20.0, InputSpec(1e-4),
                                                                 InputSpec(1e-3)))
             for i, j in enumerate(r.joint_names)}
    rob2 = r.with_transmission(Transmission(r.joint_names, specs))
    f2 = K.fa_only(rob2, np.ones(6))
    assert f2[0] == pytest.approx(100.0)
    np.testing.assert_allclose(f2 @ rob2.transmission.G.T, 1.0)


def test_task_to_joint_velocity_and_acceleration_on_3r():
    rob = arm3r.robot(3)
    rng = np.random.default_rng(0)
    th = np.deg2rad([75.0, -20.0, -50.0]) + rng.normal(scale=0.05, size=(5, 3))
    xd = rng.normal(size=(5, 3)) * 0.01
    xdd = rng.normal(size=(5, 3)) * 0.01
    dq, ddq = K.task_to_joint(rob, th, xd, xdd, frame="tool", rows=(0, 1, 5))
    J = K.frame_jacobian(rob, th, "tool", (0, 1, 5))
    np.testing.assert_allclose(np.einsum("tij,tj->ti", J, dq), xd, atol=1e-12)
    # J qdd + Jdot qd = xdd, Jdot by finite differences along qd
    h = 1e-6
    Jp = K.frame_jacobian(rob, th + h * dq, "tool", (0, 1, 5))
    Jm = K.frame_jacobian(rob, th - h * dq, "tool", (0, 1, 5))
    Jdot = (Jp - Jm) / (2 * h)
    np.testing.assert_allclose(np.einsum("tij,tj->ti", J, ddq)
                               + np.einsum("tij,tj->ti", Jdot, dq), xdd, atol=1e-8)


def test_singularity_warns_and_damps():
    rob = arm3r.robot(3)
    straight = np.array([0.3, 0.0, 0.0])     # det J = L1 L2 sin(theta2) = 0
    with pytest.warns(K.SingularityWarning, match="near singular"):
        dq = K.task_to_joint(rob, straight, np.array([0.0, 0.01, 0.0]), frame="tool",
                             rows=(0, 1, 5))
    assert np.all(np.isfinite(dq)) and np.abs(dq).max() < 100


def test_solve_ik_reaches_targets_and_reports_failure():
    rob = arm3r.robot(3)
    import pinocchio as pin

    th0 = np.deg2rad([75.0, -20.0, -50.0])
    pin.framesForwardKinematics(rob.model, rob.data, th0 + 0.1)
    target = rob.data.oMf[rob.frame_id("tool")].copy()
    q = K.solve_ik(rob, target.translation, target.rotation, q0=th0, frame="tool",
                   rows=(0, 1, 5))
    np.testing.assert_allclose(q, th0 + 0.1, atol=1e-9)
    with pytest.raises(RuntimeError, match="no convergence at sample 0"):
        K.solve_ik(rob, np.array([3.0, 0.0, 0.0]), q0=th0, frame="tool", rows=(0, 1))


def test_null_space_speeds_keep_motors_away_from_zero():
    """Experiment III: 0.25 rpm output sinusoid at 0.1 Hz, prototype (rho 24.27, VA belt
    0.4383), motor limits 200 rpm: both motors keep one sign and stay away from zero."""
    rpm = 2 * np.pi / 60
    tr = Transmission(["joint1"], {"joint1": PFVA(24.27, InputSpec(1e-4, backend_ratio=0.4383),
                                                  InputSpec(5e-3))})
    rob = arm3r.robot(3)
    from pfva_dyn.model import PFVARobot

    one = PFVARobot(_one_dof_model(rob), tr)
    t = np.linspace(0, 20, 2001)
    dth = (0.25 * rpm * np.sin(2 * np.pi * 0.1 * t))[:, None]
    alone_va = np.abs(dth[:, 0] / one.transmission.g[0]).max()
    alone_fa = np.abs(dth[:, 0] / one.transmission.g[1]).max()
    # the seed's "approximately 13.75 (= 55 x 0.25) rpm" uses the gross FA/VA scaling 55.367
    assert alone_va / alone_fa == pytest.approx(55.367, rel=2e-4)
    assert alone_va / rpm == pytest.approx(14.41, abs=0.01)
    vmin = (2 * alone_va, 2 * alone_fa)
    res = K.null_space_speeds(one, dth, v_min=vmin, v_max=200 * rpm)
    sp = res.dphi
    np.testing.assert_allclose(sp @ one.transmission.G.T, dth, atol=1e-12)
    assert np.all(np.sign(sp[:, 0]) == res.signs[0, 0])
    assert np.all(np.sign(sp[:, 1]) == res.signs[0, 1])
    assert np.all(np.abs(sp).min(axis=0) >= np.array(vmin) - 1e-9)
    assert np.abs(sp).max() <= 200 * rpm + 1e-9
    # in null motion the VA turns 55.4 times faster than the FA, the other way round
    assert res.dphi[0, 0] / res.dphi[0, 1] == pytest.approx(-55.4, rel=0.2)
    # the maximal choice puts one motor on its 200 rpm limit, both far above running alone
    assert np.abs(sp).max() == pytest.approx(200 * rpm)
    assert np.abs(sp[:, 0]).min() > 10 * alone_va
    assert np.abs(sp[:, 1]).min() > 10 * alone_fa
    with pytest.raises(ValueError, match="no constant null-space speed"):
        K.null_space_speeds(one, dth, v_min=10 * rpm, v_max=200 * rpm)   # FA >= 10 rpm
                                                                          # needs VA > 550


def _one_dof_model(rob):
    import pinocchio as pin

    ids = [rob.model.getJointId("joint2"), rob.model.getJointId("joint3")]
    return pin.buildReducedModel(rob.model, ids, np.zeros(3))
