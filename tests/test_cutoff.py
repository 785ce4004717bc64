"""The data-driven default cutoff depends on the excitation, not on the run length, the sensor
noise or the spectral leakage of a run that does not end where it began (issue 13).

Properties of :func:`~pfva_dyn.diagnose.states.excitation_bandwidth` on signals whose band
is known, then the whole state estimation (``prepare`` with defaults) on generated runs that
differ only in length and in their sensors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfva_dyn.diagnose import generate, prepare
from pfva_dyn.diagnose.states.estimation import default_cutoff, excitation_bandwidth
from pfva_dyn.model import arm3r, example_robot

DT = 2e-3
LENGTHS = (10.0, 14.0, 20.0, 31.0, 60.0)


def _multisine(seed: int, f_top: float, duration: float) -> np.ndarray:
    """(T, 2) angles: sines at random frequencies up to f_top (the top one always there),
    amplitudes falling as 1/f (a trajectory of bounded velocity), random phases."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / DT)) + 1) * DT
    fr = np.concatenate([[f_top], rng.uniform(0.05, f_top, 5)])
    out = []
    for _ in range(2):
        ph = rng.uniform(0, 2 * np.pi, fr.size)
        amp = rng.uniform(0.5, 1.5, fr.size) * 0.3 / fr
        out.append((amp[:, None] * np.sin(2 * np.pi * fr[:, None] * t + ph[:, None])).sum(0))
    return np.column_stack(out)


def _sensor(x: np.ndarray, rng: np.random.Generator, counts: int, noise: float) -> np.ndarray:
    step = 2 * math.pi / counts
    return np.round((x + noise * rng.normal(size=x.shape)) / step) * step


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), f_top=st.floats(0.5, 2.0),
       counts=st.sampled_from([4096, 2**16]), noise=st.sampled_from([0.0, 1e-4]))
def test_band_top_is_found_at_every_length(seed, f_top, counts, noise):
    """Same excitation at five lengths from 10 s (at least five periods of the band's top, so
    that one frequency bin is at most 20 % of it; most lengths not a whole number of its
    periods) and two noise levels: the band's top is found within ±25 % of each other and
    of the truth, and the default cutoff lies well above it."""
    rng = np.random.default_rng(seed + 1)
    got = []
    for dur in LENGTHS:
        x = _multisine(seed, f_top, dur)
        sd = 2 * math.pi / counts / math.sqrt(12) + noise
        got.append(excitation_bandwidth(_sensor(x, rng, counts, noise), DT, noise_std=sd))
    got = np.array(got)
    assert np.all(np.abs(got / np.median(got) - 1) <= 0.25), (f_top, got)
    assert np.all(np.abs(got / f_top - 1) <= 0.25), (f_top, got)
    fc, rec = default_cutoff(_sensor(_multisine(seed, f_top, 20.0), rng, counts, noise), DT)
    assert rec["chosen"] == "from the data" and fc >= 3.0 * f_top


def test_cutoff_bounds_a_continuous_band():
    """A random motion with a continuous spectrum (white noise through a 6th-order low pass
    at 0.8 Hz): at most 1e-4 of its acceleration energy lies above the default cutoff, and
    the cutoff does not wander with the run length."""
    from scipy.signal import butter, sosfiltfilt

    sos = butter(6, 0.8, fs=1 / DT, output="sos")
    rng = np.random.default_rng(3)
    cut = []
    full = sosfiltfilt(sos, rng.normal(size=(int(round(max(LENGTHS) / DT)), 2)), axis=0) * 50.0
    for dur in LENGTHS:   # the same motion, recorded for longer and longer
        T = int(round(dur / DT))
        x = full[:T]
        a = np.gradient(np.gradient(x, DT, axis=0), DT, axis=0)
        fc, _ = default_cutoff(_sensor(x, rng, 2**16, 0.0), DT)
        seg = a[T // 10: -T // 10]
        A = np.abs(np.fft.rfft(seg * np.hanning(seg.shape[0])[:, None], axis=0)) ** 2
        f = np.fft.rfftfreq(seg.shape[0], DT)
        assert A[f > fc].sum() <= 1e-4 * A.sum(), (dur, fc)
        cut.append(fc)
    assert max(cut) <= 1.25 * min(cut), cut


def test_nothing_but_noise_gives_the_fallback():
    rng = np.random.default_rng(0)
    x = 1e-4 * rng.normal(size=(5000, 2))
    assert excitation_bandwidth(x, DT, noise_std=1e-4) == 0.0
    assert default_cutoff(x, DT, noise_std=1e-4)[0] == 10.0


REAL = {"dt": 2e-3, "seed": 1, "torque_noise": 0.005}
SENSORS = {"fine, fused": {"encoder_counts": 8192, "output_encoder": True,
                           "output_encoder_counts": 2**17},
           "coarse, noisy": {"encoder_counts": 4096, "angle_noise": 2e-4}}


@pytest.mark.parametrize("arm", ["3r", "ur5"])
def test_default_cutoff_of_generated_runs_does_not_depend_on_length_or_sensors(arm):
    """Generated runs of one excitation at four lengths and two sensor sets (fine encoders
    fused with output encoders; coarse encoders with white angle noise): default cutoffs
    within ±25 % of their median (on main a 10 s and a 13 s run of the 3R got 2.4 and 5.5 Hz),
    and four times the top of the trajectory's band (0.5 Hz)."""
    robot = arm3r.robot(case=3) if arm == "3r" else example_robot("ur5")
    cut = {}
    for name, sens in SENSORS.items():
        for dur in (10.0, 13.0, 20.0, 33.0):
            meas, _ = generate(robot, [], duration=dur, **REAL, **sens)
            run = prepare(meas, robot)
            c = run.meta["state_estimation"]["cutoff"]
            assert c["chosen"] == "from the data"
            cut[(name, dur)] = c["cutoff_hz"]
    v = np.array(list(cut.values()))
    assert np.all(np.abs(v / np.median(v) - 1) <= 0.25), cut
    assert np.all((v >= 1.8) & (v <= 2.6)), cut
