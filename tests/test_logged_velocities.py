"""Logged velocities (``J.dq``): accelerations from the robot's own velocity where the logged
angles carry the logger's timing error (issue 29, "a noise floor that survives real sensors").

The generated runs give the habits of a real logger: the samples stamped at the logger's
jittery times while the robot's state is of its own clock, stale repeats, and a robot
velocity that trails the angles by a few milliseconds (estimated causally). The truth is
known there, so the accelerations are judged against it, not against the tool's own
numbers. On the real Panda log the referee is the torque: least squares on the same
training part predicts the held-out torques better from the logged velocities.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from pfva_dyn.diagnose.states.estimation import butter_sos, settling_length, smooth_derivatives
from pfva_dyn.diagnose.states.velocities import (
    LOW_PASSED,
    MAX_LAG_S,
    logged_velocities,
)

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PFVA_SHARED", REPO.parent / "shared"))
PANDA = SHARED / "data" / "real" / "panda-gaz2019"

DT = 1e-3
FC = 10.0


def _motion(t: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """A Fourier excitation (0.1–1.2 Hz) and its exact derivatives."""
    f = rng.uniform(0.1, 1.2, 6)
    a = rng.uniform(0.1, 0.4, 6) / (2 * np.pi * f)
    ph = rng.uniform(0, 2 * np.pi, 6)
    w = 2 * np.pi * f
    arg = np.outer(t, w) + ph
    return (np.sin(arg) @ a, np.cos(arg) @ (a * w), -np.sin(arg) @ (a * w * w))


def _logged(seed: int, seconds: float = 12.0, *, jitter: float = 0.4, lag_s: float = 0.004,
            stale: float = 0.05, velocity_noise: float = 2e-3):
    """One input as a logger records it: angles and the robot's velocity of the robot's
    1 kHz clock, stamped with the logger's times (``jitter`` of a step), ``stale`` of the
    rows a repeat of the previous one, the velocity trailing by ``lag_s``; resampled on the
    stamps as ``prepare`` does. Returns (angles, logged velocity, exact velocity, exact
    acceleration) on the uniform grid of the stamps."""
    rng = np.random.default_rng(seed)
    n = int(seconds / DT)
    stamps = np.arange(n) * DT
    true = stamps + rng.uniform(-jitter / 2, jitter / 2, n) * DT   # when the state was taken
    q, dq, _ = _motion(true, rng := np.random.default_rng(seed + 100))
    v = _motion(true - lag_s, np.random.default_rng(seed + 100))[1]
    v = v + rng.normal(0, velocity_noise, n)
    keep = np.ones(n, bool)
    rep = rng.random(n) < stale
    rep[0] = False
    idx = np.arange(n)
    for i in np.nonzero(rep)[0]:
        idx[i] = idx[i - 1]                                           # a stale repeat
    q, v = q[idx][keep], v[idx][keep]
    exact = _motion(stamps, np.random.default_rng(seed + 100))
    return q, v, exact[1], exact[2]


def _states(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    _, d, dd, _ = smooth_derivatives(q[:, None], DT, method="butterworth", cutoff_hz=FC,
                                     angles=False)
    return d, dd


def _call(v: np.ndarray, d: np.ndarray, dd: np.ndarray, mode: str = "auto"):
    settle = settling_length(butter_sos(FC, DT), DT)
    return logged_velocities({0: v}, d, dd, names=["j.q"], dt=DT, cutoff_hz=FC,
                             method="butterworth", options=None, settle_s=settle, mode=mode)


def _rms(x: np.ndarray, edge: int = 600) -> float:
    return float(np.sqrt(np.mean(x[edge:-edge] ** 2)))


@pytest.mark.parametrize("seed", range(6))
def test_logged_velocity_gives_truer_accelerations_on_a_jittered_logger(seed):
    q, v, dq_true, ddq_true = _logged(seed)
    d, dd = _states(q)
    used, rec = _call(v, d, dd)
    r = rec["inputs"]["j.q"]
    assert r["used"], r["why"]
    # the lag found and removed: 4 ms, within a quarter of a step
    assert abs(r["lag_s"] - 0.004) < 0.25 * DT
    v_new, a_new = used[0]
    # the truth on the same filter: the accelerations are closer to it than the angles'
    ref = _states(_motion(np.arange(q.size) * DT, np.random.default_rng(seed + 100))[0])
    err_log, err_ang = _rms(a_new - ref[1][:, 0]), _rms(dd[:, 0] - ref[1][:, 0])
    assert err_log < 0.6 * err_ang
    assert _rms(v_new - ref[0][:, 0]) < _rms(d[:, 0] - ref[0][:, 0])


def test_rates_over_seeds_and_lengths():
    """Over seeds and run lengths, the logged velocity is used in nearly every run and its
    accelerations are truer in every run it is used."""
    used_n = better = total = 0
    for seed in range(8):
        for seconds in (4.0, 9.0, 20.0):
            q, v, *_ = _logged(seed + 50, seconds, jitter=0.3 + 0.05 * seed)
            d, dd = _states(q)
            used, rec = _call(v, d, dd)
            ref = _states(_motion(np.arange(q.size) * DT,
                                  np.random.default_rng(seed + 150))[0])[1][:, 0]
            total += 1
            if used:
                used_n += 1
                better += _rms(used[0][1] - ref) < _rms(dd[:, 0] - ref)
    assert used_n >= 0.9 * total
    assert better == used_n


def test_a_velocity_in_other_units_is_refused_with_its_gain():
    q, v, *_ = _logged(3)
    d, dd = _states(q)
    used, rec = _call(np.degrees(v), d, dd, mode="logged")
    r = rec["inputs"]["j.q"]
    assert not used and not r["used"]
    assert r["gain"] == pytest.approx(180 / np.pi, rel=0.01)
    assert f"gain {r['gain']:.3g}" in r["why"] and "other units" in r["why"]


def test_a_velocity_low_passed_before_storing_is_refused():
    from scipy.signal import sosfiltfilt

    q, v, *_ = _logged(4, jitter=0.0, stale=0.0, velocity_noise=0.0)
    # motion content up to the cutoff: a chirp on top of the excitation
    t = np.arange(q.size) * DT
    f = 1.0 + 8.0 * t / t[-1]
    ph = 2 * np.pi * np.cumsum(f) * DT
    q = q + 2e-3 * np.sin(ph)
    v = v + 2e-3 * 2 * np.pi * f * np.cos(ph)
    d, dd = _states(q)
    vf = sosfiltfilt(butter_sos(2.0, DT), v, padtype="odd", padlen=600)
    used, rec = _call(vf, d, dd, mode="logged")
    r = rec["inputs"]["j.q"]
    assert not used
    assert r["top_band_gain"] < LOW_PASSED and "low-passed" in r["why"]
    # the same velocity, not filtered, is used
    assert _call(v, d, dd, mode="logged")[0]


def test_angles_mode_and_a_lag_beyond_the_search():
    q, v, *_ = _logged(5)
    d, dd = _states(q)
    used, rec = _call(v, d, dd, mode="angles")
    assert not used and rec == {"mode": "angles", "inputs": {}}
    with pytest.raises(ValueError, match="velocities must be one of"):
        _call(v, d, dd, mode="robot")
    # a velocity 3 search ranges late disagrees with the angles: refused, not misaligned
    q2, v2, *_ = _logged(5, lag_s=3 * MAX_LAG_S)
    d2, dd2 = _states(q2)
    used2, rec2 = _call(v2, d2, dd2, mode="logged")
    assert not used2 and "disagrees with the angles" in rec2["inputs"]["j.q"]["why"]


@pytest.fixture(scope="module")
def panda():
    if not (PANDA / "exciting_traj_velocity.txt").is_file():
        pytest.skip(f"Panda gaz2019 data not found at {PANDA} (set PFVA_SHARED)")
    from pfva_dyn import resolve_robot
    from pfva_dyn.measure import panda_gaz2019_map, read_measurement

    robot = resolve_robot("panda", None)
    return robot, read_measurement(PANDA, panda_gaz2019_map(robot.joint_names[:7]))


def test_real_panda_logged_velocities_predict_the_torques_better(panda):
    from pfva_dyn.diagnose import prepare
    from pfva_dyn.diagnose.selection.merit import least_squares

    robot, meas = panda
    got = {}
    for mode in ("angles", "auto"):
        run = prepare(meas, robot, held_out=0.3, cutoff_hz=10.0, velocities=mode)
        got[mode] = (least_squares(robot, run)["rms_total"], run)
    rec = got["auto"][1].meta["state_estimation"]["velocities"]["inputs"]
    assert all(r["used"] for r in rec.values()), rec
    # the Panda's velocity trails its angles by about 5 ms (its own causal estimate)
    assert all(0.004 < r["lag_s"] < 0.007 for r in rec.values())
    assert got["angles"][0] == pytest.approx(0.1553, abs=2e-3)
    assert got["auto"][0] < 0.85 * got["angles"][0]
    # the noise floor's state part follows the velocities' own white noise
    cov = np.asarray(got["auto"][1].meta["noise"]["angle_cov"])
    assert np.all(np.diag(cov) > 0) and np.allclose(cov, np.diag(np.diag(cov)))
    assert "velocities" not in got["angles"][1].meta["state_estimation"] or not (
        got["angles"][1].meta["state_estimation"]["velocities"]["inputs"])


def test_cli_says_where_the_velocities_came_from(tmp_path, capsys):
    """A generated 3R run with the robot's velocities logged (exact, as a controller's):
    ``pfva diagnose`` uses them by default and says so in the summary, the JSON and the
    report's headline;
    ``--velocities angles`` does not."""
    import json

    from pfva_dyn.cli import main
    from pfva_dyn.diagnose import generate
    from pfva_dyn.measure import write_measurement
    from pfva_dyn.model import arm3r

    robot = arm3r.robot(case=3)
    m, _ = generate(robot, [], duration=6.0, dt=2e-3, seed=2, record_velocity=True,
                    angle_noise=2e-4)
    f = str(write_measurement(m, tmp_path / "run.csv"))
    got = {}
    for mode in ("auto", "angles"):
        js = tmp_path / f"{mode}.json"
        rep_dir = tmp_path / f"report-{mode}"
        assert main(["diagnose", "--robot", "arm3r", "--data", f, "--ladder", "0",
                     "--cutoff", "10", "--no-merit", "--velocities", mode,
                     "--json", str(js), "--report", str(rep_dir)]) == 0
        got[mode] = (capsys.readouterr().out, json.loads(js.read_text()))
    out, rep = got["auto"]
    words = rep["summary"]["run"]["velocities"]
    assert words.startswith("velocities and accelerations from the logged velocities of ")
    assert f"states: {words}" in out
    html = (tmp_path / "report-auto" / "report.html").read_text()
    assert f'id="headline-states">States: {words}.' in html
    assert 'id="headline-states"' not in (tmp_path / "report-angles" / "report.html").read_text()
    assert got["angles"][1]["summary"]["run"]["velocities"] is None
    assert "states: " not in got["angles"][0]


def test_generated_logger_habits_rates_over_seeds_and_lengths():
    """The generator's logger habits (stamps of the logger's clock, stale repeats, a robot
    velocity trailing by 4 ms): through ``prepare``, the true model's held-out error in the
    merit band (state errors and sensor noise only: the model is exact) is lower with the
    logged velocities in nearly every run, and the lag is found."""
    from pfva_dyn import resolve_robot
    from pfva_dyn.diagnose import Habits, generate, prepare
    from pfva_dyn.diagnose.selection.merit import figure_of_merit

    robot = resolve_robot("ur5", None)
    hb = Habits(stamp_jitter=0.6, stale=0.05, velocity_lag=0.004, velocity_noise=1e-3)
    better = found = total = 0
    for seed, seconds in [(0, 6.0), (1, 10.0), (2, 6.0), (3, 10.0), (4, 14.0), (5, 6.0)]:
        m, truth = generate(robot, [], duration=seconds, dt=1e-3, seed=seed,
                            record_velocity=True, habits=hb)
        err = {}
        for mode in ("angles", "auto"):
            run = prepare(m, robot, held_out=0.3, cutoff_hz=10.0, velocities=mode)
            err[mode] = figure_of_merit(truth.model, run)["rms_total"]
            if mode == "auto":
                rec = run.meta["state_estimation"]["velocities"]["inputs"]
        total += 1
        better += err["auto"] < 0.8 * err["angles"]
        found += all(r["used"] and abs(r["lag_s"] - 0.004) < 5e-4 for r in rec.values())
    assert better >= total - 1
    assert found >= total - 1


def test_logger_habits_are_validated():
    from pfva_dyn.diagnose import Habits

    with pytest.raises(ValueError, match="stale = 1.0; expected a fraction in"):
        Habits(stale=1.0)
    with pytest.raises(ValueError, match="stamp_jitter"):
        Habits(stamp_jitter=-0.1)
    with pytest.raises(ValueError, match="velocity_lag"):
        Habits(velocity_lag=-1e-3)


def test_prepare_refuses_an_unknown_velocity_source():
    from pfva_dyn.diagnose import generate, prepare
    from pfva_dyn.model import arm3r

    robot = arm3r.robot(case=3)
    m, _ = generate(robot, [], duration=2.0, dt=2e-3, seed=0)
    with pytest.raises(ValueError, match=r"velocities = 'robot'; expected one of \['auto'"):
        prepare(m, robot, velocities="robot")


def test_velocity_words():
    from pfva_dyn.diagnose.report.summary import velocity_words

    def rec(**lags):
        return {"inputs": {f"j{k}.q": {"used": v is not None, "lag_s": v or 0.0,
                                       "why": "" if v is not None else
                                       "disagrees with the angles' derivative: gain 57.3 (x)"}
                           for k, v in lags.items()}}

    assert velocity_words(None) is None and velocity_words({"inputs": {}}) is None
    assert velocity_words(rec(**{"1": 0.0054, "2": 0.0054, "3": 0.0053})) == (
        "velocities and accelerations from the logged velocities of j1–3 (their lag of "
        "5.4 ms behind the angles removed)")
    assert "(in step with the angles)" in velocity_words(rec(**{"1": 1e-6}))
    assert "(their lead of 2 ms on the angles removed)" in velocity_words(rec(**{"1": -0.002}))
    w = velocity_words(rec(**{"1": 0.004, "2": None}))
    assert w.endswith("; from the angles for j2 (the logged velocity disagrees with the "
                      "angles' derivative)")


def test_a_logged_velocity_is_calibrated_to_the_angles():
    """A velocity 3 % high with an offset of 0.01 rad/s: used, its gain and offset found
    and removed, its accelerations as true as the unbiased one's."""
    q, v, *_ = _logged(6)
    d, dd = _states(q)
    used0, _ = _call(v, d, dd)
    used, rec = _call(1.03 * v + 0.01, d, dd)
    r = rec["inputs"]["j.q"]
    assert r["used"], r["why"]
    assert r["gain"] == pytest.approx(1.03, abs=2e-3)
    assert r["offset"] == pytest.approx(0.01, abs=1e-3)
    assert _rms(used[0][0] - used0[0][0]) < 5e-3 * _rms(used0[0][0])
    assert _rms(used[0][1] - used0[0][1]) < 5e-3 * _rms(used0[0][1])
