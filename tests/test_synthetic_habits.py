"""The habits of real logs in :func:`pfva_dyn.diagnose.generate` (``habits=Habits(...)``).

Each habit is checked by measuring the produced file, not by reading the generator's
parameters back: spectra and the lag of a low pass, a regression and the value grid of
current-based torques, step statistics and repeated rows, the lag between torque and angle
channels found by interpolated cross-correlation against the inverse dynamics of the recorded
angles, Coulomb levels fitted per fifth of the run, and the angle error switching with the
torque sign. The default call is unchanged (fingerprints of main's output before habits
existed). With habits combined the file is still read, prepared and diagnosed; delay, backlash
and drift never end with "nothing systematic is left" while the same clean runs do.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal

from pfva_dyn.cli import main
from pfva_dyn.diagnose import ChannelMap, Identifier, build_report, generate, prepare
from pfva_dyn.diagnose.synthetic import Drift, Habits
from pfva_dyn.measure import MeasurementError, read_measurement, write_measurement
from pfva_dyn.model import Gear, arm3r, load_urdf
from pfva_dyn.model import effects as fx

R3 = arm3r.robot(case=3)
GEAR = load_urdf(arm3r.urdf_path(), {f"joint{i}": Gear(5.0) for i in (1, 2, 3)},
                 gravity=arm3r.GRAVITY, tool_frame="tool")
FS = 500.0   # runs at dt = 2 ms

# generate's output on main before habits existed (d100858): per column (sum, last value);
# for "t" (sum, t[1])
MAIN = {
    'pfva_seed0': {
        'joint1.va.q': (60276.33350152086, -47.909287967244346),
        'joint1.va.tau': (1128.1221023166531, 0.5666337223562512),
        'joint2.va.q': (3069.6738818257595, 2.314489387521704),
        'joint2.va.tau': (3985.126165996213, 2.170855675875209),
        'joint3.va.q': (-121.48686820577763, -0.977433383280882),
        'joint3.va.tau': (7402.849171822551, 3.465030825605003),
        'joint1.fa.q': (-159.3648805582423, -0.27477430863001545),
        'joint1.fa.tau': (288204.7859142518, 144.78854668881965),
        'joint2.fa.q': (-69.64627510058006, 0.04007524808351238),
        'joint2.fa.tau': (96842.44425407524, 52.66100669400112),
        'joint3.fa.q': (-15.002619726919306, 0.3331614523689127),
        'joint3.fa.tau': (7402.8480489911435, 3.4700122804733193),
        't': (4002.0009367029907, 0.002180185478530374),
    },
    'pfva_coulomb_seed3': {
        'joint1.va.q': (232773.06550346673, 114.78806997888026),
        'joint1.va.tau': (1137.4075383251843, 0.6133336834708564),
        'joint2.va.q': (-4189.423962557319, 4.535405946982384),
        'joint2.va.tau': (4193.12717214409, 2.3152082080189955),
        'joint3.va.q': (180.43055934927958, 0.25406556799355934),
        'joint3.va.tau': (6856.531422110116, 3.8068174817049507),
        'joint1.fa.q': (-592.1506193225887, -0.6792658676356105),
        'joint1.fa.tau': (290576.3512675818, 156.81027648318198),
        'joint2.fa.q': (254.40994668043967, -0.06020874592451141),
        'joint2.fa.tau': (102093.0120338214, 57.036876859464414),
        'joint3.fa.q': (787.7887765815688, -1.061898200413835),
        'joint3.fa.tau': (6856.213495963059, 3.7927952098945337),
        'joint1.q': (318.0121457291518, -0.2288507587926891),
        'joint2.q': (78.76013433040484, 0.12137622984145136),
        'joint3.q': (484.1089009750303, -0.4039163162101379),
        't': (4002.004942905629, 0.0020045310211257448),
    },
    'gear_seed1': {
        'joint1.q': (205.6784450108886, 0.5822415828018437),
        'joint1.dq': (582.8967048318814, 0.9789175146814759),
        'joint1.tau': (284210.6415138493, 97.46563766924238),
        'joint2.q': (-182.52561278509427, 0.36090732986979424),
        'joint2.dq': (353.02514525882566, 0.10871469506372941),
        'joint2.tau': (99805.85124417947, 27.13501170823603),
        'joint3.q': (561.275862033897, -1.4437827175579654),
        'joint3.dq': (-1444.0937063441024, -0.7105254943517183),
        'joint3.tau': (11970.611911149761, 5.832829082514633),
        't': (4001.999456192316, 0.0019193964573656493),
    },
}
MAIN_CALLS = {
    "pfva_seed0": (R3, [], {"seed": 0}),
    "pfva_coulomb_seed3": (R3, [fx.Coulomb("joint2", "fa", 0.8, 0.6)],
                           {"seed": 3, "output_encoder": True, "angle_noise": 1e-4}),
    "gear_seed1": (GEAR, [], {"seed": 1, "record_velocity": True}),
}


def _true(truth, t, robot):
    """True channel torques and angle columns (T, m) at ``t``: the true model (without the
    habits) along the true trajectory."""
    cm = ChannelMap.from_robot(robot)
    ph, dph, ddph = truth.trajectory(t)
    tau = truth.model.predict_inputs(ph, dph, ddph) * cm.torque_scale
    return tau, ph / cm.angle_scale + cm.angle_offset, dph


def _lag(t, x, y, lags):
    """The lag L [s] at which y(t) best matches x(t − L) (least squares over ``lags``, x
    linearly interpolated, refined by a parabola through the best three)."""
    e = np.array([np.mean((y - np.interp(t - L, t, x))[300:-300] ** 2) for L in lags])
    i = int(np.argmin(e))
    assert 0 < i < len(lags) - 1, "lag at the edge of the searched range"
    a, b, c = e[i - 1:i + 2]
    return lags[i] + 0.5 * (a - c) / (a - 2 * b + c) * (lags[1] - lags[0])


@pytest.mark.parametrize("case", list(MAIN))
def test_default_output_is_main_s(case):
    """The default call (and ``Habits()``, every field at its default) gives main's arrays;
    the fingerprints are tight enough to catch any changed draw or formula, loose enough for
    last-bit differences of another platform."""
    robot, hidden, kw = MAIN_CALLS[case]
    m, truth = generate(robot, hidden, duration=4.0, dt=2e-3, **kw)
    ref = MAIN[case]
    assert set(m.columns) | {"t"} == set(ref)
    assert (m.t.sum(), m.t[1]) == pytest.approx(ref["t"], rel=1e-12)
    for name, v in m.columns.items():
        assert (v.sum(), v[-1]) == pytest.approx(ref[name], rel=1e-11, abs=1e-11), name
    assert truth.habits is None and truth.applied == {}
    m2, truth2 = generate(robot, hidden, duration=4.0, dt=2e-3, habits=Habits(), **kw)
    assert m2.t.tobytes() == m.t.tobytes() and m2.meta == m.meta
    for name, v in m.columns.items():
        assert m2.columns[name].tobytes() == v.tobytes(), name
    assert truth2.applied["delay"]["joint2.fa.tau" if robot is R3 else "joint2.tau"] == 0.0


def _psd_of_steps(x):
    """Welch PSD of the sample-to-sample steps (first difference: the slow motion's leakage
    is pushed far below the noise)."""
    return signal.welch(np.diff(x), fs=FS, nperseg=1024)


@pytest.mark.parametrize("zero_phase", [False, True])
def test_prefiltered_torques_carry_no_noise_above_the_cutoff(zero_phase):
    """The stored torques of a 5 Hz, order-2 Butterworth: above 25 Hz, where the unfiltered
    run holds its white sensor noise, almost no power; the transfer from the unfiltered run
    (cross-spectrum over spectrum) passes half the power at 5 Hz (a quarter zero-phase,
    ±0.08: the cutoff to about ±0.4 Hz); a causal filter lags the slow motion by its group
    delay √2/(2π fc) = 45 ms, a zero-phase one not at all."""
    kw = {"duration": 8.0, "dt": 2e-3, "seed": 0, "jitter": 0.0}
    raw, _ = generate(R3, **kw)
    hab = Habits(prefilter=5.0, prefilter_order=2, prefilter_zero_phase=zero_phase)
    lab, truth = generate(R3, habits=hab, **kw)
    for ch in ("joint2.fa.tau", "joint1.va.tau"):
        f, p_raw = _psd_of_steps(raw.columns[ch])
        _, p_lab = _psd_of_steps(lab.columns[ch])
        hi = f > 25.0
        assert p_lab[hi].mean() < 2e-3 * p_raw[hi].mean(), ch
        # there the unfiltered run holds its sensor noise: white of σ², differenced
        white = 2 * truth.noise["tau_std"][ch] ** 2 / FS * 2 * (1 - np.cos(2 * np.pi * f / FS))
        assert p_raw[hi].mean() == pytest.approx(white[hi].mean(), rel=0.1), ch
        _, p_cross = signal.csd(np.diff(raw.columns[ch]), np.diff(lab.columns[ch]), fs=FS,
                                nperseg=1024)
        gain = np.interp(5.0, f, np.abs(p_cross / p_raw) ** 2)
        assert gain == pytest.approx(0.25 if zero_phase else 0.5, abs=0.08), ch
        lag = _lag(raw.t, raw.columns[ch], lab.columns[ch], np.arange(-0.02, 0.1, 1e-3))
        assert lag == pytest.approx(0.0 if zero_phase else math.sqrt(2) / (2 * np.pi * 5.0),
                                    abs=2e-3), ch


@pytest.mark.parametrize("robot", [R3, GEAR], ids=["pfva", "gear"])
def test_current_based_torques_scale_by_the_gain_error_and_sit_on_the_quantum(robot):
    """Logged torque = quantized current × nominal constant: its regression on the true
    torque has slope 1/(1 + gain error) per channel, and every value is a whole multiple of
    the quantum, which is also the smallest step between the values the file holds."""
    cm = ChannelMap.from_robot(robot)
    errors = dict(zip(cm.inputs, np.linspace(-0.1, 0.15, len(cm.inputs))))
    m, truth = generate(robot, duration=6.0, dt=2e-3, seed=2,
                        habits=Habits(gain_error=errors, torque_quantum=0.005))
    tau_true, _, _ = _true(truth, m.t, robot)
    for k, (inp, ch) in enumerate(zip(cm.inputs, cm.channels)):
        y = m.columns[ch]
        slope = np.polyfit(tau_true[:, k], y, 1)[0]
        assert slope == pytest.approx(1 / (1 + errors[inp]), rel=5e-3), ch
        n = y / 0.005
        assert np.abs(n - np.round(n)).max() < 1e-9, ch
        assert np.diff(np.unique(y)).min() == pytest.approx(0.005, rel=1e-9), ch


def test_irregular_steps_and_repeated_first_rows(tmp_path):
    """Steps between 1/200 and 1/100 s, spread over that range; the first row written four
    times (three repeats) with the same stamp and values; read back, the default policy
    refuses the file naming the repeats and ``duplicates="drop"`` drops exactly three rows."""
    m, truth = generate(R3, duration=6.0, seed=4,
                        habits=Habits(rate=(100.0, 200.0), repeated_first=3))
    assert (m.t[:4] == 0.0).all() and m.t[4] > 0.0
    for name, v in m.columns.items():
        assert (v[:4] == v[0]).all(), name
    d = np.diff(m.t[3:])
    assert d.min() >= 1 / 200 and d.max() <= 1 / 100
    assert np.mean(d < 0.006) > 0.1 and np.mean(d > 0.009) > 0.1
    assert d.mean() == pytest.approx(0.0075, rel=0.03)
    assert m.meta["dt_nominal"] is None and m.meta["jitter"] is None
    assert set(m.meta) == set(generate(R3, duration=1.0)[0].meta)   # no habit in meta
    assert truth.applied["repeated_first"] == 3
    p = write_measurement(m, tmp_path / "log.csv")
    with pytest.raises(MeasurementError, match="repeats time stamps"):
        read_measurement(p)
    back = read_measurement(p, duplicates="drop")
    assert back.meta["duplicates"]["count"] == 3 and len(back) == len(m) - 3


def test_channel_delay_is_where_torque_and_inverse_dynamics_of_the_angles_align():
    """Per-channel delays (5, 3.1 and 4.2 ms at a 2 ms step: not whole samples): the torque
    column matches the inverse dynamics of the recorded angles (Savitzky-Golay derivatives)
    best at its delay, to 0.8 ms (worst of ten seeds 0.52 ms, on the small va torques);
    undelayed channels at 0."""
    delays = {"joint2.fa": 0.005, "joint1.fa": 0.0031, "joint3.va": 0.0042}
    m, truth = generate(R3, duration=8.0, dt=2e-3, seed=0, jitter=0.0,
                        habits=Habits(delay=delays))
    cm = ChannelMap.from_robot(R3)
    q = np.stack([m.columns[f"{p}.q"] for p in cm.prefixes], axis=1)
    sg = {"window_length": 201, "polyorder": 6, "axis": 0, "delta": 2e-3}
    states = [signal.savgol_filter(q, deriv=n, **sg) for n in (0, 1, 2)]
    inv = truth.model.predict_inputs(*states) * cm.torque_scale
    for k, (inp, ch) in enumerate(zip(cm.inputs, cm.channels)):
        lag = _lag(m.t, inv[:, k], m.columns[ch], np.arange(-0.01, 0.02, 5e-4))
        assert lag == pytest.approx(delays.get(inp, 0.0), abs=8e-4), ch


def _coulomb_levels(m, truth, robot, channel, parts=5):
    """Coulomb level [N·m] fitted to the file's torque minus the true model's, in each of
    ``parts`` equal parts of the run."""
    cm = ChannelMap.from_robot(robot)
    k = cm.channels.index(channel)
    tau, _, dph = _true(truth, m.t, robot)
    r, s = m.columns[channel] - tau[:, k], np.sign(dph[:, k])
    out = []
    for idx in np.array_split(np.arange(m.t.size), parts):
        out.append(s[idx] @ r[idx] / idx.size)
    return np.array(out)


def test_friction_drift_linear_and_exponential():
    """A level of 0.8 N·m falling by 40 % over the run: linearly, the fitted level of each
    fifth is the level at its middle (0.768 ... 0.512 N·m); exponentially (τ = duration/3),
    the levels fall with shrinking steps (the warm-up slows down), from the first fifth to
    the last by 0.32 N·m times the difference of the profile's means over them (0.230 N·m)."""
    kw = {"duration": 10.0, "dt": 2e-3, "seed": 5}
    lin, truth = generate(R3, habits=Habits(drift=(Drift("joint2", "fa", 0.8, -0.4,
                                                            "linear"),)), **kw)
    lv = _coulomb_levels(lin, truth, R3, "joint2.fa.tau")
    assert lv[0] == pytest.approx(0.8 * (1 - 0.4 * 0.1), abs=0.03)
    assert lv[-1] == pytest.approx(0.8 * (1 - 0.4 * 0.9), abs=0.03)
    assert np.diff(lv) == pytest.approx(np.full(4, -0.8 * 0.4 / 5), abs=0.03)
    ex, truth = generate(R3, habits=Habits(drift=(Drift("joint2", "fa", 0.8),)), **kw)
    le = _coulomb_levels(ex, truth, R3, "joint2.fa.tau")
    steps = np.diff(le)
    assert (steps < 0).all() and (np.diff(steps) > 0).all(), le
    x = np.linspace(0.0, 1.0, 10001)   # the documented profile, in fractions of the run
    p = -np.expm1(-3 * x) / -np.expm1(-3.0)
    fall = 0.8 * 0.4 * (p[x >= 0.8].mean() - p[x <= 0.2].mean())
    assert fall == pytest.approx(0.230, abs=1e-3)
    assert le[0] - le[-1] == pytest.approx(fall, abs=0.02)
    # the other channels carry no friction at all
    assert np.abs(_coulomb_levels(ex, truth, R3, "joint1.fa.tau")).max() < 0.05


@pytest.mark.parametrize("robot", [R3, GEAR], ids=["pfva", "gear"])
def test_backlash_angle_leads_by_half_the_gap_in_the_torque_direction(robot):
    """±b/2 with b = 0.6° on every input (joint side for the gear): the recorded angle minus
    the true one is b/2 in size (to the encoder quantum), has the sign of the file's torque
    except right at its zero crossings, and jumps by b where that torque changes sign (the
    gear arm's torques cross zero; the PFVA arm's inputs keep their sign); the output
    encoders read the true angle."""
    b = np.deg2rad(0.6)
    m, truth = generate(robot, duration=6.0, dt=2e-3, seed=6, output_encoder=robot is R3,
                        trajectory_options={"joint_speed": 2.0}, habits=Habits(backlash=b))
    cm = ChannelMap.from_robot(robot)
    tau_true, q_true, _ = _true(truth, m.t, robot)
    res = 2 * math.pi / 2**16
    crossings = 0
    for k, (pre, ch) in enumerate(zip(cm.prefixes, cm.channels)):
        d = m.columns[f"{pre}.q"] - q_true[:, k]
        assert np.abs(np.abs(d) - b / 2).max() <= res, pre
        agree = np.mean(np.sign(d) == np.sign(m.columns[ch]))
        assert agree > 0.99, (pre, agree)
        jumps = np.abs(np.diff(d)) > b / 2
        assert np.allclose(np.abs(np.diff(d))[jumps], b, atol=2 * res), pre
        assert jumps.sum() == np.count_nonzero(np.diff(np.sign(tau_true[:, k]))), pre
        crossings += jumps.sum()
    assert crossings >= (4 if robot is GEAR else 0)
    if robot is R3:
        th = truth.model.robot.transmission.joint_positions(truth.trajectory(m.t)[0])
        for i, j in enumerate(truth.model.robot.transmission.joint_names):
            assert np.abs(m.columns[f"{j}.q"] - th[:, i]).max() <= res, j


ALL = Habits(prefilter=20.0, gain_error={"joint2.fa": 0.08}, torque_quantum=0.01,
             rate=(100.0, 200.0), repeated_first=2, delay=0.004,
             drift=(Drift("joint2", "fa", 0.6),), backlash={"joint3.fa": np.deg2rad(0.4)})


def test_habits_combined_are_read_prepared_and_diagnosed(tmp_path, capsys):
    m, truth = generate(R3, duration=8.0, seed=7, habits=ALL)
    assert set(truth.applied) >= {"delay", "gain_error", "torque_quantum", "backlash", "drift",
                                  "prefilter", "steps", "repeated_first"}
    assert not any(k in m.meta for k in ("habits", "delay", "backlash", "drift"))
    p = write_measurement(m, tmp_path / "log.csv")
    run = prepare(read_measurement(p, duplicates="drop"), R3)
    assert run.sampling is not None and np.isfinite(run.tau).all()
    out = tmp_path / "out.json"
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(p), "--duplicates", "drop",
               "--ladder", "3", "--json", str(out)])
    assert rc == 0, capsys.readouterr().err
    rep = json.loads(out.read_text())
    assert rep["nothing_left"] is False


SWEEP = [(s, d) for s in (1, 2, 3) for d in (6.0, 10.0)]
BACKLASH = np.deg2rad(0.6)   # ±0.3°
# (robot, generator options, {condition: habits}); the gear arm moves faster so that its
# joint torques change sign (the PFVA arm's input torques never do)
ARMS = {
    "pfva": (R3, {}, {
        "clean": None, "delay 5 ms": Habits(delay=0.005),
        "backlash": Habits(backlash={"joint2.fa": BACKLASH, "joint2.va": BACKLASH}),
        "drift -40 %": Habits(drift=(Drift("joint2", "fa", 0.8),))}),
    "gear": (GEAR, {"trajectory_options": {"joint_speed": 2.0}}, {
        "clean": None, "delay 5 ms": Habits(delay=0.005), "backlash": Habits(backlash=BACKLASH),
        "drift -40 %": Habits(drift=(Drift("joint2", "motor", 0.8),))}),
}
PFVA_BACKLASH = pytest.mark.xfail(strict=True, reason=(
    "issue 29: the PFVA arm's input torques keep their sign, so its dead zone is a constant "
    "0.3° motor-angle offset; today inertial@all absorbs it and 4 of 6 runs say nothing "
    "systematic is left"))


#: The words that name each habit's likely cause in the verdict (report summary), and the
#: fewest of the 6 runs that must name it: a delay and a drift are named on both arms; the
#: gear arm's backlash (its joint torques change sign) in 3 of 6 today.
CAUSE = {"delay 5 ms": ("as a delay between the torque and angle channels would be", 5),
         "drift -40 %": ("as friction drifting (warming up) would", 5),
         "backlash": ("as backlash or a dead zone would be", 2)}


@pytest.mark.parametrize("arm,name", [
    pytest.param(a, n, marks=PFVA_BACKLASH) if (a, n) == ("pfva", "backlash") else (a, n)
    for a in ARMS for n in ARMS[a][2]])
def test_delay_backlash_and_drift_never_end_with_nothing_left(arm, name):
    """Over three seeds and two lengths (6 and 10 s): 0 of 6 runs with a delay, a backlash
    or a drift end with "nothing systematic is left" (neither the verdict nor the stop
    reason); 6 of 6 of the same runs without a habit do (the control: the sweep can tell).
    The verdict names the likely cause (:data:`CAUSE`: a delay and a drift in at least 5 of
    6 runs, the gear arm's backlash in at least 2), and a delay is never called a drift or a
    backlash, nor a clean run anything. Backlash on the PFVA arm fails today (strict xfail:
    it reports when the diagnosis learns it)."""
    robot, kw, conditions = ARMS[arm]
    said, named, wrong = [], 0, []
    for seed, duration in SWEEP:
        m, _ = generate(robot, duration=duration, dt=2e-3, seed=seed, habits=conditions[name],
                        **kw)
        ident = Identifier(robot).fit(prepare(m, robot))
        ident.ladder()
        nothing = ident.verdict_.lower().startswith("nothing systematic is left")
        assert nothing == ident.stop_reason_.lower().startswith("nothing systematic is left")
        said.append(nothing)
        words = build_report(ident)["summary"]["verdict"]["words"]
        if name in CAUSE:
            named += CAUSE[name][0] in words
        others = [w for n, (w, _) in CAUSE.items() if n != name and w in words]
        if others and (name == "clean" or name.startswith("delay")):
            wrong.append((seed, duration, others))
    assert sum(said) == (len(SWEEP) if name == "clean" else 0), (name, said)
    assert not wrong, wrong
    if name in CAUSE:
        assert named >= CAUSE[name][1], (name, named)


@pytest.mark.parametrize("make,err,match", [
    (lambda: Habits(prefilter=-1.0), ValueError, r"^Habits: prefilter = -1.0; expected > 0"),
    (lambda: Habits(prefilter_order=0), ValueError, r"^Habits: prefilter_order = 0; expected"),
    (lambda: Habits(prefilter_zero_phase=1), TypeError, r"prefilter_zero_phase = 1; expected"),
    (lambda: Habits(gain_error=-1.0), ValueError, r"^Habits: gain_error = -1.0; expected a "
                                                  r"value in \(-1, inf\)"),
    (lambda: Habits(torque_quantum={"joint2.fa": 0.0}), ValueError,
     r"^Habits: torque_quantum\['joint2.fa'\] = 0.0; expected > 0"),
    (lambda: Habits(rate=(200.0, 100.0)), ValueError, r"rate = \(200.0, 100.0\); expected "
                                                      r"\(lowest, highest\)"),
    (lambda: Habits(rate=150.0), TypeError, r"^Habits: rate = 150.0; expected \(lowest, "),
    (lambda: Habits(repeated_first=-2), ValueError, r"^Habits: repeated_first = -2; expected"),
    (lambda: Habits(delay=float("nan")), ValueError, r"^Habits: delay = nan; expected a finite"),
    (lambda: Habits(backlash={1: 0.1}), TypeError, r"^Habits: backlash has key 1; expected"),
    (lambda: Habits(drift=Drift("joint2", "fa", 0.5)), TypeError, r"^Habits: drift = Drift"),
    (lambda: Drift("joint2", "fa", 0.5, change=-1.0), ValueError,
     r"^Drift: change = -1.0; expected a value in \(-1, inf\)"),
    (lambda: Drift("joint2", "fa", 0.5, profile="cubic"), ValueError,
     r"^Drift: profile = 'cubic'; expected one of \('exponential', 'linear'\)"),
    (lambda: generate(R3, duration=1.0, habits={"delay": 0.1}), TypeError,
     r"^generate: habits = \{'delay': 0.1\}; expected a Habits object"),
    (lambda: generate(R3, duration=1.0, habits=Habits(delay={"joint9.fa": 0.1})), ValueError,
     r"^generate: habits.delay has key 'joint9.fa', not an input of the robot; expected "
     r"input names \['joint1.va'"),
    (lambda: generate(R3, duration=1.0, habits=Habits(drift=(Drift("joint2", "motor", 1),))),
     ValueError, r"^generate: habits.drift holds Drift\(joint='joint2', input='motor'"),
    (lambda: generate(R3, duration=1.0, dt=0.01, jitter=0.0, habits=Habits(prefilter=60.0)),
     ValueError,
     r"^generate: habits.prefilter = 60.0 Hz; expected a cutoff below the Nyquist frequency "
     r"50 Hz"),
])
def test_bad_habits_name_the_field_the_value_and_what_was_expected(make, err, match):
    with pytest.raises(err, match=match):
        make()
