"""Torque columns that are no raw sensor signal (issue 29, cause 3): stored low-passed, or on a
grid, told from the columns alone (:func:`pfva_dyn.measure.sensor_habits`) and named in one
warning line per run (:func:`pfva_dyn.measure.magnitude_notes`, which ``prepare`` and ``pfva
diagnose`` call).

Generated runs share the generator's assumptions, so the sweeps assert rates over robots
(a PFVA arm, a PFVA UR5, a geared Panda), lengths, steps (1–5 ms, irregular 100–200 Hz), noise
levels and seeds; an independent check filters white noise with scipy, and the real Panda log
must not be called low-passed.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

import pfva_dyn
from pfva_dyn.cli import main
from pfva_dyn.diagnose.synthetic import Habits, generate
from pfva_dyn.measure import (
    magnitude_notes,
    panda_gaz2019_map,
    read_measurement,
    sensor_habits,
    write_measurement,
)
from pfva_dyn.measure.habits import STEEP_TOP

ROBOTS = {"arm3r": pfva_dyn.arm3r.robot(case=3), "ur5": pfva_dyn.resolve_robot("ur5"),
          "panda": pfva_dyn.resolve_robot("panda")}
PANDA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "panda-gaz2019"
LOW = re.compile(r"the torques of (.+) look low-passed at about ([0-9.e+]+) Hz before they "
                 r"were stored \(their spectrum falls without a noise floor up to the Nyquist "
                 r"frequency\): the sensor noise cannot be measured from them")
GRID = re.compile(r"the torques of (.+) take values on a grid of ([0-9.e+-]+) N·m \(quantized")


def _run(robot: str, seed: int, habits: dict, **kw):
    """A generated run of ``robot``: length 6–20 s, step 1, 2 or 5 ms, every third seed
    irregular at 100–200 Hz; its torque columns and its notes."""
    rng = np.random.default_rng((seed, 29))
    duration = float(rng.uniform(6.0, 20.0))
    dt = float(rng.choice([1e-3, 2e-3, 5e-3]))
    rate = {"rate": (100.0, 200.0)} if seed % 3 == 2 else {}
    m, truth = generate(ROBOTS[robot], [], duration=duration, dt=dt, seed=seed,
                        habits=Habits(**rate, **habits), **kw)
    taus = [n for n in m.names if n.endswith(".tau")]
    notes = magnitude_notes(m.names, [m.channel(n) for n in m.names], "the run", m.t)
    return m, truth, taus, notes


def _names(group: str, taus: list[str]) -> set[str]:
    """The channels a note's group names (``panda_joint1–7`` or a list)."""
    got = set()
    for part in group.split(", "):
        r = re.fullmatch(r"(.*?)(\d+)–(\d+)(\D*)", part)
        items = [f"{r[1]}{k}{r[4]}" for k in range(int(r[2]), int(r[3]) + 1)] if r else [part]
        got.update(n if n in taus else f"{n}.tau" for n in items)
    return got


PREFILTERED = [(robot, seed, cutoff, order, zero)
               for seed in range(5) for robot in ROBOTS for cutoff in (2.0, 10.0)
               for order, zero in (((2, 4)[seed % 2], False), ((4, 2)[seed % 2], True))]


@pytest.fixture(scope="module")
def prefiltered():
    """(robot, seed, cutoff, irregular, noise, corner in the note or None, all named)."""
    out = []
    for i, (robot, seed, cutoff, order, zero) in enumerate(PREFILTERED):
        noise = (5e-3, 1e-4)[i % 2]
        m, _, taus, notes = _run(robot, seed, {"prefilter": cutoff, "prefilter_order": order,
                                               "prefilter_zero_phase": zero},
                                 torque_noise=noise)
        hits = [LOW.search(n) for n in notes]
        hit = next((h for h in hits if h), None)
        out.append((robot, seed, cutoff, seed % 3 == 2, noise,
                    float(hit[2]) if hit else None,
                    hit is not None and _names(hit[1], taus) == set(taus)))
    return out


def test_prefiltered_runs_are_flagged(prefiltered):
    """Every torque of a run low-passed at 2 or 10 Hz (orders 2 and 4, causal and zero-phase,
    1–5 ms and 100–200 Hz irregular, two noise levels, three robots) is named: 60 of 60."""
    named = [r for r in prefiltered if r[6]]
    assert len(prefiltered) == 60
    assert len(named) / len(prefiltered) >= 0.95, [r for r in prefiltered if not r[6]]


def test_prefiltered_corner(prefiltered):
    """The note's frequency. Where the noise floor shows below the cutoff (10 Hz) it is the
    cutoff within a factor 1.5 (measured: 30 of 30, 0.93–1.2×). At 2 Hz the motion's own
    spectrum hides the floor in most columns: the frequency is then where the motion meets the
    filtered noise; measured 0.75–1.85× with uniform steps (within 1.5× in 23 of 24), 0.5–2.3×
    at irregular 100–200 Hz (2 of 6: the samples' own jitter smears the motion in the domain
    where the logger's filter ran)."""
    ratio = {c: [r[5] / c for r in prefiltered if r[2] == c and r[5]] for c in (2.0, 10.0)}
    uniform = [r[5] / 2.0 for r in prefiltered if r[2] == 2.0 and r[5] and not r[3]]
    assert len(ratio[10.0]) == 30 and len(ratio[2.0]) == 30 and len(uniform) == 24
    assert np.mean([1 / 1.5 <= x <= 1.5 for x in ratio[10.0]]) >= 0.95, ratio[10.0]
    assert np.mean([1 / 1.5 <= x <= 1.5 for x in uniform]) >= 0.9, uniform
    assert all(1 / 2.5 <= x <= 2.5 for x in ratio[2.0]), ratio[2.0]


@pytest.mark.parametrize("noise", [5e-3, 1e-4])
def test_clean_runs_are_never_flagged(noise):
    """Raw runs (default sensor noise, and a low one: 1e-4 of each channel's spread plus
    1 mN·m) of three robots over 8 seeds, uniform and irregular: no note at all (0 of 24)."""
    alarms = [(robot, seed, notes) for seed in range(8) for robot in ROBOTS
              for notes in [_run(robot, seed, {}, torque_noise=noise)[3]] if notes]
    assert alarms == []


def test_quantized_runs_name_the_step():
    """Torques on a grid (current step × torque constant, 0.005–0.1 N·m): every column whose
    quantization noise is at least a quarter of its sensor noise is named with the step
    within 5 % (measured: exact), and no run is called low-passed for it."""
    checked = 0
    for seed in range(6):
        for robot in ROBOTS:
            rng = np.random.default_rng((seed, 7))
            q = float(rng.uniform(0.005, 0.1))
            noise = (5e-3, 1e-4)[seed % 2]
            m, truth, taus, notes = _run(robot, seed, {"torque_quantum": q}, torque_noise=noise)
            assert not any(LOW.search(n) for n in notes), notes
            named: dict[str, float] = {}
            for hit in filter(None, map(GRID.search, notes)):
                named.update(dict.fromkeys(_names(hit[1], taus), float(hit[2])))
            for col in taus:   # (a grid needs 4 levels to be seen: 3 differences)
                step = truth.applied["torque_quantum"][col]
                if step ** 2 / 12 >= truth.noise["tau_std"][col] ** 2 / 4 and \
                        np.unique(m.channel(col)).size >= 4:
                    checked += 1
                    assert col in named and abs(named[col] / step - 1) <= 0.05, (col, notes)
            assert all(abs(v / q - 1) <= 0.05 for v in named.values())
    assert checked >= 60


def test_prefiltered_and_stored_to_six_digits():
    """A lab's low pass stored as ``%.6g`` text (the real Panda file's format): the fall ends
    in the rounding's flat floor, which no sensor reaches (below 1e-4 of the spread), so
    every column is still called low-passed; raw columns stored so are not."""
    for robot in ("panda", "ur5"):
        for seed, cutoff in ((0, 2.0), (1, 10.0), (3, None)):
            m, _ = generate(ROBOTS[robot], [], duration=8.0, dt=1e-3, seed=seed,
                            torque_noise=1e-4, habits=Habits(prefilter=cutoff))
            taus = [n for n in m.names if n.endswith(".tau")]
            stored = np.column_stack([[float(f"{v:.6g}") for v in m.channel(n)]
                                      for n in taus])
            found = sensor_habits(m.t, stored)
            assert [h.low_passed for h in found] == [cutoff is not None] * len(taus), (
                robot, cutoff, found)


def test_white_noise_through_scipy_butterworth():
    """Independent of the generator: white noise [N·m] at 1 kHz (a floor and nothing else)
    is raw, its noise level its standard deviation within 10 %; through
    ``scipy.signal.butter`` at 5–50 Hz (orders 1, 2 and 4, causal and ``sosfiltfilt``) it is
    low-passed, the floor seen rolling off at the cutoff within a factor 1.4 (orders 2 and 4,
    measured 0.84–1.31: a zero-phase filter reads about 1.2× high, where its −6 dB fall is
    3 dB below its asymptote; order 1, whose knee is too soft for the line, is only flagged:
    0.5–1.4×)."""
    rng = np.random.default_rng(0)
    t = np.arange(20000) * 1e-3
    for sigma in (1e-3, 0.3):
        x = rng.normal(0.0, sigma, t.size)
        h = sensor_habits(t, x)
        assert not h.low_passed and h.quantum is None
        assert abs(h.noise / sigma - 1) < 0.1 and abs(h.top_slope) < 1
        for fc in (5.0, 20.0, 50.0):
            for order in (1, 2, 4):
                sos = signal.butter(order, fc, fs=1000.0, output="sos")
                for y in (signal.sosfilt(sos, x), signal.sosfiltfilt(sos, x)):
                    h = sensor_habits(t, y)
                    assert h.low_passed, (fc, order)
                    if order > 1:
                        assert h.corner_seen and 1 / 1.4 < h.corner / fc < 1.4, (fc, order, h)


def test_a_grid_and_its_limits():
    """A 16-bit-like grid of 0.01 N·m under 1 mN·m noise is named; the same values written
    with 6 significant digits (the real Panda file's habit) are on no grid that matters; a
    column too short or constant says nothing."""
    rng = np.random.default_rng(1)
    t = np.arange(5000) * 2e-3
    x = 5 * np.sin(2 * np.pi * 0.3 * t) + rng.normal(0, 1e-3, t.size)
    h = sensor_habits(t, np.round(x / 0.01) * 0.01)
    assert h.quantum == pytest.approx(0.01, rel=1e-6) and not h.low_passed
    assert sensor_habits(t, np.array([float(f"{v:.6g}") for v in x])).quantum is None
    for short in (x[:100], np.full(t.size, 3.0)):
        h = sensor_habits(t[: short.size], short)
        assert not h.low_passed and h.quantum is None
    two = sensor_habits(t, np.column_stack([x, np.round(x / 0.01) * 0.01]))
    assert [h.quantum for h in two] == [None, sensor_habits(t, np.round(x / 0.01) * 0.01
                                                             ).quantum]
    with pytest.raises(ValueError, match=r"t has shape \(5000,\) and x \(4999,\)"):
        sensor_habits(t, x[1:])


def test_real_panda_log_is_not_low_passed():
    """The Panda's link-side torque sensors (1 kHz, steps 0.7–8.8 ms): a white floor of
    0.02–0.1 N·m per sample over the top of the band, flat or gently falling (slopes −0.7
    to −3.2, far from the −6 of a stored low pass): raw, and stored to 6 digits, which is
    no grid that matters."""
    if not (PANDA / "exciting_traj_time.txt").is_file():
        pytest.skip(f"real Panda log not found at {PANDA}")
    m = read_measurement(PANDA, panda_gaz2019_map(ROBOTS["panda"].joint_names[:7]))
    taus = [n for n in m.names if n.endswith(".tau")]
    assert magnitude_notes(m.names, [m.channel(n) for n in m.names], "panda", m.t) == []
    for h in sensor_habits(m.t, np.column_stack([m.channel(n) for n in taus])):
        assert not h.low_passed and h.quantum is None
        assert 0.01 < h.noise < 0.2 and STEEP_TOP + 1.5 < h.top_slope < 0.5, h


def test_pfva_diagnose_warns_of_a_prefiltered_run(tmp_path, capsys):
    """The line reaches a ``pfva diagnose`` user on stderr; the run still diagnoses (exit 0);
    the same run unfiltered says nothing of it."""
    robot = pfva_dyn.arm3r.robot(case=3)
    for cutoff in (2.0, None):
        m, _ = generate(robot, [], duration=6.0, dt=2e-3, seed=3,
                        habits=Habits(prefilter=cutoff))
        path = write_measurement(m, tmp_path / f"run-{cutoff}.csv")
        rc = main(["diagnose", "--robot", "arm3r", "--data", str(path), "--ladder", "0",
                   "--kinds", "viscous"])
        err = capsys.readouterr().err
        assert rc == 0, err
        lines = [ln for ln in err.splitlines() if "look low-passed" in ln]
        if cutoff is None:
            assert lines == [], err
        else:
            (line,) = lines
            hit = LOW.search(line)
            assert line.startswith(f"pfva diagnose: warning: --data {path}: the torques of ") \
                and hit, line
            assert _names(hit[1], [n for n in m.names if n.endswith(".tau")]) == {
                n for n in m.names if n.endswith(".tau")}
            assert 1 / 2.5 < float(hit[2]) / cutoff < 2.5


def test_import_leaves_scipy_signal_alone():
    """``import pfva_dyn.measure`` does not load scipy.signal (``pfva`` start-up time)."""
    import subprocess
    import sys

    code = ("import sys, pfva_dyn.measure; "
            "print('scipy.signal' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


def test_a_quantized_torque_has_at_least_its_rounding_as_noise():
    """A slow torque on a 0.05 N·m grid (a quantized current times a torque constant): its
    second differences are mostly zero, so the MAD alone reads almost no noise; the floor is
    at least the rounding, step / √12, and the run's noise floor rests on it."""
    from pfva_dyn.diagnose import noise_floor, prepare
    from pfva_dyn.diagnose.states.sensors import raw_noise_std, supported_noise_std
    from pfva_dyn.measure import grid_step

    t = np.arange(0.0, 20.0, 0.01)
    slow = 2.0 * np.sin(2 * np.pi * 0.05 * t)
    q = 0.05 * np.round(slow / 0.05)
    assert grid_step(q) == pytest.approx(0.05, rel=1e-6)
    assert grid_step(slow) is None
    mad = 1.4826 * np.median(np.abs(np.diff(q, 2))) / np.sqrt(6.0)
    assert mad < 0.1 * 0.05 / np.sqrt(12.0)
    raw = raw_noise_std(np.column_stack([q, slow]))
    assert raw[0] == pytest.approx(mad)
    std, words = supported_noise_std(t, [q, slow], raw)
    assert std[0] == pytest.approx(0.05 / np.sqrt(12.0)) and "grid of 0.05" in words[0]
    assert "low-passed" in words[1]   # a noise-free sine: nothing above its one frequency
    robot = pfva_dyn.arm3r.robot(case=3)
    m, _ = generate(robot, [], duration=6.0, dt=2e-3, seed=3,
                    habits=Habits(torque_quantum=0.05))
    run = prepare(m, robot)
    raw = run.meta["noise"]["tau_raw_std"]
    assert min(raw.values()) >= 0.05 / np.sqrt(12.0) * (1 - 1e-9), raw
    gain = run.meta["noise"]["gains"][0]   # the torque filter's in-band share of white noise
    sensor = noise_floor(run, robot)["sensor"]
    assert min(sensor.values()) >= 0.05 / np.sqrt(12.0) * gain * (1 - 1e-9), sensor
