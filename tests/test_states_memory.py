"""Issue 14: preparing a long run without (T, m) copies nothing needs gives the same numbers
bit for bit.

* :func:`~.chunks.filtfilt_columns` (columns filtered one by one, not stacked) equals
  ``scipy.signal.sosfiltfilt`` exactly.
* The state estimation's memory savings (angles overwritten in place, the smoothed angles not
  formed, fusion in place, torque noise from the columns as measured) change no number.
* A run without output encoders keeps a zero-memory all-NaN ``theta_meas``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter

from pfva_dyn.diagnose import chunks, generate, prepare
from pfva_dyn.diagnose.states.estimation import estimate_states, smooth_derivatives
from pfva_dyn.diagnose.states.sensors import fuse_output_encoders, raw_noise_std
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Viscous


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


@pytest.mark.parametrize("T", [3000, 80000])   # one thread; two threads (≥ 2²⁰ values)
def test_filtfilt_columns_equal_the_filter_of_the_stack(T):
    sos = butter(4, 2.0, fs=1000.0, output="sos")
    rng = np.random.default_rng(2)
    cols = [np.cumsum(rng.normal(size=T)) for _ in range(14)]
    got = chunks.filtfilt_columns(sos, cols, 1645)
    np.testing.assert_array_equal(got, chunks.filtfilt(sos, np.column_stack(cols), 1645))
    np.testing.assert_array_equal(chunks.filtfilt_columns(None, cols, 0), np.column_stack(cols))
    with pytest.raises(ValueError, match="no columns"):
        chunks.filtfilt_columns(sos, [], 10)


def test_raw_noise_from_columns_equals_the_stacked_array():
    y = np.random.default_rng(3).normal(size=(4000, 3)) * [0.01, 0.1, 1.0]
    np.testing.assert_array_equal(raw_noise_std([y[:, k].copy() for k in range(3)]),
                                  raw_noise_std(y))
    assert raw_noise_std(y) == pytest.approx([0.01, 0.1, 1.0], rel=0.1)
    np.testing.assert_array_equal(raw_noise_std([np.ones(3)]), [0.0])


@pytest.mark.parametrize("method", ["butterworth", "savgol"])
def test_smoother_without_angles_gives_the_same_derivatives(method):
    t = np.arange(6000) * 1e-3
    phi = np.column_stack([np.sin(2 * t), np.cos(3 * t) + 0.1 * t])
    a = smooth_derivatives(phi, 1e-3, method=method, cutoff_hz=5.0)
    b = smooth_derivatives(phi, 1e-3, method=method, cutoff_hz=5.0, angles=False)
    assert b[0] is None and a[0].shape == phi.shape
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])
    assert a[3] == b[3]


def test_estimation_in_place_equals_the_copying_one(robot):
    """Angles overwritten by φ and fusion in place: the same states and record; without
    ``overwrite_input`` the caller's columns are left alone."""
    m, _ = generate(robot, [Viscous("joint2", "fa", 0.05)], duration=6.0, dt=2e-3, seed=4,
                    jitter=0.0, output_encoder=True)
    run = prepare(m, robot)
    cm = run.cmap
    q = m.stack(cm.columns("q"))
    theta = run.theta_meas
    assert np.isfinite(theta).all(axis=0).any()   # output encoders: fused
    kw = {"angle_scale": cm.angle_scale, "angle_offset": cm.angle_offset}
    keep = q.copy()
    a = estimate_states(q, theta, robot, m.dt, **kw)
    np.testing.assert_array_equal(q, keep)        # not overwritten
    b = estimate_states(q, theta, robot, m.dt, q_raw=q, overwrite_input=True, **kw)
    assert np.shares_memory(b.phi, q)             # φ in the angles' memory
    for x, y in ((a.phi, b.phi), (a.dphi, b.dphi), (a.ddphi, b.ddphi), (a.angle_cov, b.angle_cov)):
        np.testing.assert_array_equal(x, y)
    assert a.record == b.record and a.record["fusion"]
    np.testing.assert_array_equal(a.dphi, run.dphi)
    np.testing.assert_array_equal(a.phi, run.phi)
    # fusion in place equals the copying fusion
    sig_in = np.full(robot.transmission.m, 1e-4)
    sig_out = np.full(robot.n, 1e-4)
    phi0 = (keep - cm.angle_offset) * cm.angle_scale
    f1 = fuse_output_encoders(phi0, theta, robot, sig_in, sig_out)
    p2 = phi0.copy()
    f2 = fuse_output_encoders(p2, theta, robot, sig_in, sig_out, overwrite_phi=True)
    assert f2[0] is p2 and f1[0] is not phi0
    np.testing.assert_array_equal(f1[0], f2[0])
    np.testing.assert_array_equal(f1[1], f2[1])


def test_prepared_torques_are_the_filter_of_the_measured_columns(robot):
    """The torques filtered column by column from the measurement equal the filter of their
    stack; no output encoder: ``theta_meas`` is an all-NaN view taking no memory (also when
    a validation run is joined)."""
    m, _ = generate(robot, [Viscous("joint2", "fa", 0.05)], duration=6.0, dt=2e-3, seed=5,
                    jitter=0.0)
    run = prepare(m, robot)
    ref = chunks.filtfilt(run.sos, m.stack(list(run.channels)), run.padlen)
    np.testing.assert_array_equal(run.tau, ref)
    for r in (run, prepare(m, robot, validation=m)):
        th = r.theta_meas
        assert th.shape == (r.t.size, robot.n) and th.strides == (0, 0)
        assert np.isnan(th).all() and not th.flags.writeable
    val, _ = generate(robot, [], duration=4.0, dt=2e-3, seed=6, jitter=0.0, output_encoder=True)
    joined = prepare(m, robot, validation=val)   # one run with encoders: a real array
    th = joined.theta_meas
    assert th.strides != (0, 0) and np.isnan(th[: m.t.size]).all()
    assert np.isfinite(th[m.t.size:]).any()


def test_raw_states_of_an_irregular_run_are_the_whole_spline(robot):
    """The states at the raw times of a jittered run (alone, and joined to a validation run)
    are spline-interpolated column by column: the numbers of one spline over all columns."""
    from scipy.interpolate import CubicSpline

    from pfva_dyn.diagnose.states.estimation import sample_states

    m, _ = generate(robot, [], duration=4.0, dt=2e-3, seed=8, jitter=0.2)
    v, _ = generate(robot, [], duration=3.0, dt=2e-3, seed=9, jitter=0.2)
    for run in (prepare(m, robot), prepare(m, robot, validation=v)):
        assert run.sampling is not None
        got = sample_states(run)
        smp = run.sampling
        parts = getattr(smp, "parts", None) or [(slice(None), slice(None), smp)]
        for x, y in zip((run.phi, run.dphi, run.ddphi), got):
            ref = np.concatenate([CubicSpline(run.t[g], x[g], axis=0)(smp.t_raw[r])
                                  for g, r, _ in parts], axis=0)
            assert y.shape == ref.shape == (smp.t_raw.size, x.shape[1])
            np.testing.assert_array_equal(y, ref)
