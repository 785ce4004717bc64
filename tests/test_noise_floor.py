"""Diagnosis that knows when it is done (issue 13): noise floor, noise-weighted significance,
states from every sensor, richer candidates.

Every run is generated here at realistic resolution (8192-count motor encoders, 2^17-count
output encoders, torque noise 0.5 % of each channel plus 1 mN·m) and diagnosed with DEFAULTS
ONLY: no cutoff, weight or threshold is tuned per case. The noise floor in the assertions is
the one the tool estimates (``Identifier.noise_floor_``), not the truth.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfva_dyn.diagnose import Identifier, build_report, generate, prepare
from pfva_dyn.model import Gear, InputSpec, arm3r, example_robot
from pfva_dyn.model import effects as fx
from pfva_dyn.model.effects import Offset, Payload
from pfva_dyn.model.robot import default_pfva

REAL = {"duration": 20.0, "dt": 2e-3, "seed": 1, "encoder_counts": 8192,
        "output_encoder": True, "output_encoder_counts": 2**17}
R3 = arm3r.robot(case=3)


def _diagnose(robot, hidden, **gen):
    opts = dict(REAL, **gen)
    meas, truth = generate(robot, hidden, **opts)
    run = prepare(meas, robot)
    ident = Identifier(robot).fit(run)
    ident.ladder()
    return ident, truth


def _ratio(ident):
    """Final residual RMS over the whole fitting grid against the estimated floor; the
    held-out part alone (30 % of the run, ~25 independent samples per channel) must stay
    within 1.3x (its own sampling spread is about 10 %)."""
    g = ident.rungs_[-1]
    assert g["rms_total_heldout"] <= 1.3 * ident.noise_floor_["total"]
    return g["rms_total_all"] / ident.noise_floor_["total"]


@pytest.fixture(scope="module")
def ur5():
    return example_robot("ur5")


@pytest.fixture(scope="module")
def clean(ur5):
    return {"3r": _diagnose(R3, []), "ur5": _diagnose(ur5, [])}


@pytest.mark.parametrize("arm", ["3r", "ur5"])
def test_clean_run_is_at_the_floor_and_says_so(clean, arm):
    ident, truth = clean[arm]
    base = ident.baseline_["held_out"]["rms_total"]
    floor = ident.noise_floor_["total"]
    assert floor / 1.2 <= base <= 1.2 * floor
    assert ident.rungs_[0]["white"] and ident.rungs_[0]["verdict"]["done"]
    assert "nothing systematic is left" in ident.diagnostics_["words"][0]
    assert [g["added"] for g in ident.rungs_[1:]] == []
    assert ident.verdict_ == "nothing systematic is left"
    # the sensor part of the floor matches the generator's torque noise
    raw = ident.run_.meta["noise"]["tau_raw_std"]
    for ch, sd in truth.noise["tau_std"].items():
        assert raw[ch] == pytest.approx(sd, rel=0.1)
    # output encoders were fused and the cutoff came from the excitation band (0.5 Hz)
    se = ident.run_.meta["state_estimation"]
    assert all(v["fused"] for v in se["fusion"].values())
    assert se["cutoff"]["chosen"] == "from the data"
    assert 0.4 <= se["cutoff"]["excitation_bandwidth_hz"] <= 0.7
    assert ident.run_.meta["fit_grid"]["edge_s"] == pytest.approx(se["settling_s"], abs=0.01)
    rep = json.loads(json.dumps(build_report(ident)))
    assert rep["nothing_left"] and rep["verdict"] == "nothing systematic is left"
    assert rep["noise_floor"]["total"] == pytest.approx(floor)
    assert set(rep["noise_floor"]["channels"]) == set(ident.run_.channels)
    assert "F-test" in rep["selection"]["overfitting_guard"]
    assert rep["rungs_noise"][0]["rms_whitened"] < 1.2


def test_fusion_beats_motor_encoders_alone():
    """Without the output encoders the FA channels of the 3R are well above the sensor noise
    (θ from coarse motor encoders); fused, the residual is at the floor."""
    meas, _ = generate(R3, [], **REAL)
    fused = Identifier(R3).fit(prepare(meas, R3))
    alone = Identifier(R3).fit(prepare(meas, R3, fuse=False))
    k = R3.input_names.index("joint1.fa")
    rf = fused.baseline_["held_out"]["rms"]["joint1.fa.tau"]
    ra = alone.baseline_["held_out"]["rms"]["joint1.fa.tau"]
    assert rf < 0.75 * ra
    assert rf <= 1.2 * fused.noise_floor_["values"][k]


@pytest.mark.parametrize("arm", ["3r", "ur5"])
def test_small_offset_next_to_large_friction(ur5, arm):
    robot = R3 if arm == "3r" else ur5
    j0, j1 = robot.joint_names[0], robot.joint_names[1]
    _, t0 = generate(robot, [], **REAL)
    c = 6.0 * t0.noise["tau_std"][f"{j0}.va.tau"]   # 6 sigma of its channel's sensor noise
    ident, _ = _diagnose(robot, [fx.Coulomb(j1, "fa", 1.0, 0.8), Offset(j0, "va", c)])
    added = [g["added"] for g in ident.rungs_[1:]]
    assert added == [f"coulomb@{j1}.fa", f"offset@{j0}.va"]
    fe = {f["key"]: f["params"] for f in ident.fitted_effects()}
    assert fe[f"offset@{j0}.va"]["c"]["value"] == pytest.approx(c, rel=0.1)
    assert fe[f"coulomb@{j1}.fa"]["fc_pos"]["value"] == pytest.approx(1.0, rel=0.1)
    assert fe[f"coulomb@{j1}.fa"]["fc_neg"]["value"] == pytest.approx(0.8, rel=0.1)
    assert ident.rungs_[1]["significance"]["significant"]


def test_payload_with_com_offset_is_named_at_its_frame(ur5):
    com = np.array([0.0, 0.05, 0.03])
    ident, _ = _diagnose(ur5, [Payload("tool0", 1.2, com=tuple(com))])
    assert [g["added"] for g in ident.rungs_[1:]] == ["payload@wrist_3_joint.joint"]
    p = ident.fitted_effects()[0]["params"]
    assert p["mass"]["value"] == pytest.approx(1.2, rel=0.05)
    got = np.array([p[f"com_{a}"]["value"] for a in "xyz"])
    assert np.linalg.norm(got - com) <= 0.05 * np.linalg.norm(com)
    eff = ident.model_.links[0]
    assert eff.frame == "tool0" and eff.com == pytest.approx(tuple(got))
    assert _ratio(ident) <= 1.2


def test_full_rigid_body_payload_is_chosen_over_the_point_mass_by_significance(ur5):
    """A payload with its own inertia (1.2 kg, 5 cm off tool0, 0.02 / 0.03 / 0.01 kg·m² about
    its centre of mass): the 10-parameter rigid body at the frame, nested over the point
    mass, is chosen (the point mass alone, above, is not), with its mass, centre of mass and
    inertia, and exported as the link change it is."""
    import pinocchio as pin

    com, Ic = np.array([0.0, 0.05, 0.03]), np.diag([0.02, 0.03, 0.01])
    fr = ur5.model.frames[ur5.model.getFrameId("tool0")]
    d = fr.placement.act(pin.Inertia(1.2, com, Ic)).toDynamicParameters()
    ident, _ = _diagnose(ur5, [fx.InertialDelta("wrist_3_joint", tuple(d))])
    assert [g["added"] for g in ident.rungs_[1:]] == ["payload[full]@wrist_3_joint.joint"]
    p = ident.fitted_effects()[0]["params"]
    assert p["mass"]["value"] == pytest.approx(1.2, rel=0.05)
    got = np.array([p[f"com_{a}"]["value"] for a in "xyz"])
    assert np.linalg.norm(got - com) <= 0.05 * np.linalg.norm(com)
    for a, v in zip("xyz", np.diag(Ic)):
        assert p[f"Ic{a}{a}"]["value"] == pytest.approx(v, rel=0.1)
    eff = ident.model_.links[0]
    assert eff.kind == "inertial" and eff.joint == "wrist_3_joint"
    np.testing.assert_allclose(eff.delta, d, atol=2e-3 * np.abs(d).max())
    words = build_report(ident)["summary"]["added"][0]["words"]
    assert words.startswith("payload at tool0: 1.2") and "inertia about it" in words
    assert _ratio(ident) <= 1.2


def test_one_sided_coupled_drag_has_the_right_direction():
    B = [[0.05, 0.0], [0.3, 0.5]]            # the FA is dragged by the VA velocity
    ident, _ = _diagnose(R3, [fx.CoupledViscous.from_matrix("joint2", B, symmetric=False)])
    added = [g["added"] for g in ident.rungs_[1:]]
    assert added == ["coupled_viscous[full]@joint2"]
    p = ident.fitted_effects()[0]["params"]
    assert p["B_fv"]["value"] == pytest.approx(0.3, rel=0.1)
    assert abs(p["B_vf"]["value"]) < 0.1 * 0.3
    assert p["B_ff"]["value"] == pytest.approx(0.5, rel=0.1)
    assert _ratio(ident) <= 1.2


CASES = [
    ("viscous", [fx.Viscous("joint2", "fa", 0.5)], "viscous@joint2.fa", {}),
    ("coulomb", [fx.Coulomb("joint2", "fa", 0.8, 0.6)], "coulomb@joint2.fa", {}),
    ("coulomb_va", [fx.Coulomb("joint1", "va", 0.05, 0.04)], "coulomb@joint1.va", {}),
    # a jump of 5.5 N·m at every reversal: the switch is placed by the measured torque
    ("coulomb_large", [fx.Coulomb("joint2", "fa", 3.0, 2.5)], "coulomb@joint2.fa", {}),
    ("offset", [Offset("joint2", "fa", 0.5)], "offset@joint2.fa", {}),
    ("stribeck", [fx.Stribeck("joint2", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15)],
     "stribeck@joint2.fa", {}),
    ("position_ripple", [fx.PositionRipple("joint3", "fa", (1, 2), (0.4, 0.2), (0.1, -0.2))],
     "position_ripple@joint3.fa", {"trajectory_options": {"joint_speed": 1.5}}),
    ("coupled_viscous", [fx.CoupledViscous("joint2", b_k=0.5, g_kv=0.3, g_kf=1.0)],
     "coupled_viscous@joint2", {}),
    ("payload", [Payload("tool", 0.5)], "payload@joint3.joint", {}),
    ("inertial", [fx.InertialDelta("joint2", (1.0, 0.3, 0.05, 0, 0, 0, 0, 0, 0, 0.05))],
     "inertial@joint2.joint", {}),
    ("efficiency", [fx.Efficiency("joint2", "va", 0.8, 0.6)], "efficiency@joint2.va", {}),
    ("ratio", [fx.RatioError("joint2", "fa", 1.03)], "ratio@joint2.fa", {}),
]


@pytest.mark.parametrize("name,hidden,key,gen", CASES, ids=[c[0] for c in CASES])
def test_every_kind_alone_ends_at_the_floor(name, hidden, key, gen):
    ident, _ = _diagnose(R3, hidden, **gen)
    assert [g["added"] for g in ident.rungs_[1:]] == [key], ident.stop_reason_
    assert _ratio(ident) <= 1.2


def test_stribeck_stds_cover_the_truth():
    """With vs free in the covariance the stds are not optimistic where fs, fc, b and vs
    trade off: every parameter within 3 reported stds of the truth."""
    ident, _ = _diagnose(R3, [fx.Stribeck("joint2", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15,
                                          b=0.2)])
    f = next(d for d in ident.fitted_effects() if d["kind"] == "stribeck")
    truth = {"fs_pos": 1.5, "fc_pos": 0.6, "fs_neg": 1.5, "fc_neg": 0.6, "b": 0.2, "vs": 0.15}
    for k, v in truth.items():
        p = f["params"][k]
        assert p["std"] is not None and p["std"] > 0
        assert abs(p["value"] - v) <= 3 * p["std"] + 1e-3 * abs(v), (k, p, v)


@pytest.fixture(scope="module")
def mixed():
    """A 7-joint arm, PFVAs on joints 1, 2, 4, 6 and geared motors (N = 100) on 3, 5, 7."""
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    tr = {j: (default_pfva() if i in (1, 2, 4, 6) else Gear(100.0, InputSpec(inertia=1e-4)))
          for i, j in enumerate(joints, 1)}
    return example_robot("panda", transmissions=tr)


def test_mixed_arm_stribeck_on_a_va_is_named_stribeck(mixed):
    ident, _ = _diagnose(mixed, [fx.Stribeck("panda_joint2", "va", fs_pos=0.3, fc_pos=0.12,
                                             vs_pos=2.0)])
    assert [g["added"] for g in ident.rungs_[1:]] == ["stribeck@panda_joint2.va"]
    p = ident.fitted_effects()[0]["params"]
    assert p["fs_pos"]["value"] == pytest.approx(0.3, rel=0.1)
    assert p["fc_pos"]["value"] == pytest.approx(0.12, rel=0.1)


def test_mixed_arm_power_flow_efficiency_on_an_fa_ends_at_the_floor(mixed):
    ident, _ = _diagnose(mixed, [fx.Efficiency("panda_joint4", "fa", 0.8, 0.7)])
    assert ident.rungs_[1]["added"] == "efficiency@panda_joint4.fa"
    p = ident.fitted_effects()[0]["params"]
    assert p["eta_forward"]["value"] == pytest.approx(0.8, rel=0.02)
    assert p["eta_backdrive"]["value"] == pytest.approx(0.7, rel=0.02)
    assert [g["added"] for g in ident.rungs_[1:]] == ["efficiency@panda_joint4.fa"]
    # the loss jumps by 0.55 τ_tr (τ_tr ≈ 19 N·m here) at every FA reversal: the switch is
    # placed by the measured torque where the velocity estimate leaves it ambiguous
    g = ident.rungs_[-1]
    assert g["rms_total_heldout"] <= 1.2 * ident.noise_floor_["total"]
    assert _ratio(ident) <= 1.2
    assert g["floor_ratio"]["panda_joint4.fa.tau"] <= 1.2


def test_cli_weighting_option():
    import argparse

    from pfva_dyn.cli.diagnose import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    a = p.parse_args(["--robot", "arm3r", "--data", "x"])
    assert a.weighting == "noise" and a.cutoff is None and a.min_improvement == 0.0
    assert p.parse_args(["--robot", "arm3r", "--data", "x", "--weighting", "none"]).weighting \
        == "none"
    with pytest.raises(ValueError, match="weighting"):
        Identifier(R3, weighting="fit-all")


def test_estimation_building_blocks():
    """Encoder step and torque noise read from raw samples; the resampling weights reproduce
    np.interp; the excitation band of a 0.5 Hz Fourier series is found."""
    from pfva_dyn.diagnose.states.estimation import Sampling, excitation_bandwidth
    from pfva_dyn.diagnose.states.sensors import encoder_resolution, raw_noise_std

    rng = np.random.default_rng(0)
    t = np.arange(10000) * 2e-3
    x = 2.0 * np.sin(2 * np.pi * 0.3 * t) + 0.5 * np.sin(2 * np.pi * 0.5 * t)
    step = 2 * np.pi / 8192
    r = encoder_resolution(np.round(x / step) * step)
    assert r["quantized"] and r["step"] == pytest.approx(step, rel=1e-6)
    # a fast shaft (a high-reduction VA at 100 rad/s) never moves by fewer than ~10 counts a
    # sample: still one count of 2 pi / 65536, not the smallest step seen
    fast = 300.0 * np.sin(2 * np.pi * 0.05 * t + 0.3) + 5.0 * np.sin(2 * np.pi * 0.4 * t)
    step16 = 2 * np.pi / 2**16
    r = encoder_resolution(np.round(fast / step16) * step16)
    assert np.quantile(np.abs(np.diff(np.round(fast / step16))), 0.01) >= 5
    assert r["quantized"] and r["step"] == pytest.approx(step16, rel=1e-9)
    assert not encoder_resolution(fast + 1e-5 * rng.normal(size=t.size))["quantized"]
    y = np.column_stack([x + 0.01 * rng.normal(size=t.size), np.sign(np.sin(t))
                         + 0.002 * rng.normal(size=t.size)])
    assert raw_noise_std(y) == pytest.approx([0.01, 0.002], rel=0.05)
    assert 0.45 <= excitation_bandwidth(x[:, None], 2e-3) <= 0.6
    traw = np.sort(t + rng.uniform(-0.1, 0.1, t.size) * 2e-3)
    traw[0] = 0.0
    S = Sampling.linear(traw, t[:-1])
    v = rng.normal(size=(t.size, 2))
    ref = np.column_stack([np.interp(t[:-1], traw, v[:, k]) for k in range(2)])
    np.testing.assert_allclose(S.to_grid(v), ref, rtol=0, atol=1e-12)


def test_whiteness_is_judged_against_the_noise_own_autocorrelation():
    """White noise through the zero-phase torque filter, sampled at the whiteness grid's
    Nyquist step, is not white: lag 1 is about +0.1. The null autocorrelation from the filter's
    impulse response matches a Monte Carlo of the filtered noise, Bartlett's bounds match its
    spread, and the test against that null holds its 1 % false-alarm rate while a 0.3 Hz
    sine at the noise's own level is always caught."""
    from scipy.signal import sosfiltfilt

    from pfva_dyn.diagnose.selection.residuals import autocorrelation, whiteness
    from pfva_dyn.diagnose.states.estimation import butter_sos, noise_autocorrelations

    dt, fc = 2e-3, 2.0
    sos = butter_sos(fc, dt)
    lag = int(round(1 / (2 * fc) / dt))
    null = noise_autocorrelations(dt, method="butterworth", cutoff_hz=fc, torque_sos=sos,
                                  lag=lag, max_lag=25)
    assert null[:, 0] == pytest.approx([1, 1, 1])
    assert null[0, 1] == pytest.approx(0.099, abs=0.005)
    rng = np.random.default_rng(1)
    acfs, alarms, caught = [], 0, 0
    R = 150
    for _ in range(R):
        y = sosfiltfilt(sos, rng.normal(size=60000))[1500:-1500:lag]   # edges trimmed
        acfs.append(autocorrelation(y, 25))
        w = whiteness(y, null=null[0])
        alarms += not w["white"]
        t = np.arange(y.size) * lag * dt
        caught += not whiteness(y + np.std(y) * np.sin(2 * np.pi * 0.3 * t),
                                null=null[0])["white"]
    acfs = np.array(acfs)
    np.testing.assert_allclose(acfs.mean(axis=0)[1:6], null[0, 1:6], atol=0.02)
    np.testing.assert_allclose(acfs.std(axis=0)[1:6], np.array(w["bound"][:5]) / 1.96,
                               rtol=0.2)
    assert alarms / R <= 0.03 and caught == R
    # against a white null the same noise is called coloured more often
    assert whiteness(y)["null"][1] == 0.0
    # m channels as one family: the allowed count grows with m
    assert whiteness(y, family=12)["allowed"] > whiteness(y)["allowed"]


@pytest.mark.parametrize("seed", [1, 2])
def test_long_clean_run_says_nothing_is_left(seed):
    """A 60 s clean run (three times the other cases: a sharper whiteness test) still says
    "nothing systematic is left" (these seeds were called not white against a white null)."""
    meas, _ = generate(R3, [], **dict(REAL, duration=60.0, seed=seed))
    ident = Identifier(R3).fit(prepare(meas, R3))
    assert ident.rungs_[0]["white"] and ident.verdict_ == "nothing systematic is left"
    ident.ladder()
    assert [g["added"] for g in ident.rungs_[1:]] == []


def test_encoder_error_includes_jitter_beyond_one_count():
    """A quantized encoder that jitters by several counts is as noisy as its jitter (fourth
    differences), one that does not keeps step/√12, on a slow and on a fast shaft; a smooth
    unquantized motor-shaft angle is not read as noise."""
    from pfva_dyn.diagnose.states.sensors import encoder_resolution

    rng = np.random.default_rng(2)
    t = np.arange(200_000) * 1e-3
    step = 2 * np.pi / 2**16
    # irregular sample times (±20 % of dt): divided differences, or the shaft's velocity
    # times the timing jitter would read as noise
    tj = t + rng.uniform(-0.2, 0.2, t.size) * 1e-3
    for tt, times in ((t, None), (tj, tj)):
        for x in (0.5 * np.sin(2 * np.pi * 0.3 * tt), 100.0 * np.sin(2 * np.pi * 3.0 * tt)):
            for jitter in (0.0, 1.5e-5, 1e-4):   # 0, 0.16 and 1 count of white jitter
                q = np.round((x + jitter * rng.normal(size=t.size)) / step) * step
                r = encoder_resolution(q, times)
                assert r["quantized"] and r["step"] == pytest.approx(step, rel=1e-6)
                if jitter < 5e-5:   # within a count: the quantization error
                    assert r["std"] == pytest.approx(step / np.sqrt(12)), (jitter, r)
                else:
                    assert r["std"] == pytest.approx(float(np.std(q - x)), rel=0.06), r
    # a fast smooth shaft logged as floats with 1e-6 rad of noise: its acceleration (3.6e4
    # rad/s², 0.036 rad per sample², which second differences would read as 1.5e-2 rad of
    # noise) is not noise; fourth differences read at most 1.6x the noise (1.5e-6 rad of
    # motion at the peak), and 1.0x on a 1 Hz shaft
    x = 100.0 * np.sin(2 * np.pi * 3.0 * t)
    r = encoder_resolution(x + 1e-6 * rng.normal(size=t.size))
    assert not r["quantized"] and 1e-6 <= r["std"] <= 1.7e-6
    r = encoder_resolution(100.0 * np.sin(2 * np.pi * t) + 1e-6 * rng.normal(size=t.size))
    assert r["std"] == pytest.approx(1e-6, rel=0.05)


def test_jittering_encoders_keep_the_floor_and_its_colour():
    """Motor encoders jittering by ~4 counts (white angle noise before quantization): the
    floor carries their acceleration noise, so a clean run ends at the floor, white."""
    ident, _ = _diagnose(R3, [], angle_noise=3e-3)
    assert ident.rungs_[-1]["verdict"]["done"], ident.verdict_
    assert _ratio(ident) <= 1.2


def test_a_colour_too_small_to_matter_is_white_and_one_hidden_in_the_rms_is_not():
    """The whiteness test of a long run resolves tiny colourings: a slow component carrying
    2 % of the variance puts most lags outside the bounds of 20 000 samples, yet its colour
    (≈ 25 lags x 0.02²) is far below :data:`MIN_COLOUR`, so it is white; one carrying 25 % is
    not. On a diagnosed run, a viscous friction that leaves the RMS within the floor's
    tolerance (1.14x) is still caught by its colour (0.24 at 2 minutes)."""
    from scipy.signal import lfilter

    from pfva_dyn.diagnose.selection.residuals import MIN_COLOUR, whiteness

    rng = np.random.default_rng(4)
    e = rng.normal(size=20000)
    slow = lfilter([1.0], [1.0, -0.995], rng.normal(size=20000))
    slow /= slow.std()
    small = whiteness(np.sqrt(0.98) * e + np.sqrt(0.02) * slow)
    assert small["outside"] > small["allowed"] and small["colour"] < MIN_COLOUR / 2
    assert small["white"]
    big = whiteness(np.sqrt(0.75) * e + 0.5 * slow)
    assert big["colour"] > 10 * MIN_COLOUR and not big["white"]
    ident = Identifier(R3, kinds=("offset",)).fit(prepare(generate(
        R3, [fx.Viscous("joint2", "fa", 0.01)], **dict(REAL, duration=120.0))[0], R3))
    v = ident.rungs_[0]["verdict"]
    assert v["ratio"]["joint2.fa.tau"] < ident.rungs_[0]["verdict"]["tolerance"]
    assert "joint2.fa.tau" in v["not_white"] and not v["done"]


def test_runs_fitted_together_each_have_their_own_floor():
    """Three runs, the last with three times the torque noise: each run's floor is the one
    it has when prepared alone, the fitting grid's rows carry their own run's, and the true
    model's residual is at the pooled floor (the first run's floor for every run called it
    1.8x above on a real arm: one louder run)."""
    from pfva_dyn.diagnose import noise_floor
    from pfva_dyn.diagnose.states.noise import rows_floor

    runs = [generate(R3, [fx.Viscous("joint2", "fa", 0.3)], duration=10.0, dt=2e-3,
                     seed=20 + s, torque_noise=0.005 * (3 if s == 2 else 1),
                     torque_noise_abs=1e-3 * (3 if s == 2 else 1)) for s in range(3)]
    alone = [noise_floor(prepare(m, R3, cutoff_hz=3.0), R3)["values"] for m, _ in runs]
    run = prepare([m for m, _ in runs], R3, cutoff_hz=3.0)
    nf = noise_floor(run, R3)
    assert len(nf["runs"]) == 3
    for r, a in zip(nf["runs"], alone):
        np.testing.assert_allclose(r["values"], a, rtol=0.02)
    assert np.all(alone[2] > 2.0 * alone[0])   # the loud run
    fl = rows_floor(nf, run)
    for r, a in zip(nf["runs"], alone):
        s0, s1 = r["segment"]
        rows = (run.fit_index >= s0) & (run.fit_index < s1)
        np.testing.assert_allclose(fl[rows], np.broadcast_to(a, fl[rows].shape), rtol=0.02)
    resid = run.tau_fit - run.on_grid(runs[0][1].model.predict(run))
    ratio = np.sqrt(np.mean(resid**2, axis=0)) / np.sqrt(np.mean(fl**2, axis=0))
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio
    one = np.sqrt(np.mean(resid**2, axis=0)) / alone[0]   # against the first run's floor
    assert one.max() > 1.5, one
    ident = Identifier(R3).fit(run)
    ident.ladder()
    assert [g["added"] for g in ident.rungs_[1:]] == ["viscous@joint2.fa"]
    assert ident.verdict_ == "nothing systematic is left"
