"""The finishing task of Appendix D on the 3R arm: the published load-torque steps."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pfva_dyn.model import arm3r
from pfva_dyn.studies import FinishingTask, run_finishing_task

PUBLISHED_CASE3_FA_STEP = (6.294, 1.008, 1.06)   # N m at t = 40 s, Sec. 8.6.3


@pytest.fixture(scope="module")
def results():
    return {c: run_finishing_task(c) for c in (1, 2, 3)}


def test_start_pose_and_path(results):
    r = results[3]
    np.testing.assert_allclose(r.tool[0], [0.755, 0.922], atol=5e-4)
    np.testing.assert_allclose(np.rad2deg(r.theta[0]), [75, -20, -50], atol=1e-9)
    # 0.5 m down the 30° incline, orientation held (planar: θ1+θ2+θ3 constant)
    np.testing.assert_allclose(r.tool[-1] - r.tool[0], 0.5 * np.array(
        [-np.cos(np.pi / 6), -np.sin(np.pi / 6)]), atol=1e-9)
    np.testing.assert_allclose(r.theta.sum(axis=1), np.deg2rad(5.0), atol=1e-9)
    # the joint motion sits on G phi, with zero null-space motion
    np.testing.assert_allclose(r.phi @ r.robot.transmission.G.T, r.theta, atol=1e-12)
    # velocities agree with finite differences of the IK positions
    dt = r.t[1] - r.t[0]
    fd = np.gradient(r.theta, dt, axis=0)
    np.testing.assert_allclose(fd[200:-200], r.dtheta[200:-200], atol=1e-7)


def test_case3_fa_load_steps_at_40s_within_2_percent(results):
    step = results[3].load_step(40.0)
    np.testing.assert_allclose(np.abs(step[1]), PUBLISHED_CASE3_FA_STEP, rtol=0.02)


def test_case1_va_fa_ratio_1131_and_equal_to_case3_at_j1(results):
    s1, s3 = results[1].load_step(40.0), results[3].load_step(40.0)
    assert s1[0, 0] / s1[1, 0] == pytest.approx(1 / 1131, rel=0.002)
    # J1 has the same rho and efficiencies in cases 1 and 3: the steps are equal, so the
    # dissertation's "~8 N m" for case 1 cannot hold together with case 3's 6.294.
    assert s1[1, 0] == pytest.approx(s3[1, 0], rel=1e-12)
    assert s1[0, 0] == pytest.approx(s3[0, 0], rel=1e-12)
    assert abs(s1[1, 0]) < 7.0


def test_load_step_is_the_static_hard_spot_force():
    """Independent statics: 15 N along the surface at the t = 40 s pose, J^T F, times g_f and
    the FA backdriving efficiency."""
    res = run_finishing_task(3)
    rob = res.robot
    k = int(np.searchsorted(res.t, 40.0))
    q = res.theta[k]
    fid = rob.frame_id("tool")
    J = pin.computeFrameJacobian(rob.model, rob.data, q, fid,
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    dF = np.zeros(6)
    dF[:2] = -1.5 * 10.0 * FinishingTask().direction    # B v_t, v_t in mm/s, opposing motion
    dtau = -J.T @ dF                                      # joint torque to support it
    tr = rob.transmission
    expect_fa = tr.g[3:] * tr.eta_backdrive[3:] * dtau
    np.testing.assert_allclose(res.load_step(40.0)[1], expect_fa, rtol=1e-5)


def test_case2_equal_split_and_coupling(results):
    r = results[2]
    va, fa = r.component("total", "va"), r.component("total", "fa")
    # rho = 1: the lossless parts are shared equally; only efficiencies differ (0.995/0.983)
    np.testing.assert_allclose(r.component("own", "va"), r.component("own", "fa"), atol=1e-12)
    np.testing.assert_allclose(r.component("gravity", "va") / 0.995,
                               r.component("gravity", "fa") / 0.983, rtol=1e-12)
    assert np.all(np.abs(va - fa) < 0.02 * np.abs(va).max())
    # half of each input's acceleration torque fights the other input (mu = 25 %):
    # the coupling torque equals the own-acceleration link part at rho = 1
    acc = r.component("acceleration", "va")
    assert np.abs(acc[:, 0]).max() == pytest.approx(1.75, rel=0.05)


def test_plots_and_demo_cli(tmp_path, capsys):
    from pfva_dyn.cli import main

    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "J1 6.2741 (published 6.294" in out
    assert "case 1 J1 FA/VA sensitivity: 1131.7" in out
    for c in (1, 2, 3):
        png = tmp_path / f"case{c}_torques.png"
        assert png.stat().st_size > 20_000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "summary.json").is_file()


def test_other_design_is_one_call_away():
    rob = arm3r.robot(1).with_rsf([255.4, 24.3, 1.0])
    res = run_finishing_task(rob)
    np.testing.assert_allclose(np.abs(res.load_step(40.0)[1]), PUBLISHED_CASE3_FA_STEP,
                               rtol=0.02 * 3)  # efficiencies of case 1 kept: J2/J3 differ
