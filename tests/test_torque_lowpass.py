"""Torques stored through a low pass: the filter found on the run and applied to every
prediction (issue 29: the 7-joint arm whose lab stored its torques low-passed at 2 Hz).

Judged in a band above the filter's corner, even the true model predicted such torques worse
than least squares, and the ladder added friction, ripples and gains to mimic the filter on
generated runs without any effect. The filter is now a property of the log like its delay
(:mod:`pfva_dyn.diagnose.selection.sensor`, ``prepare(sensor_lowpass_hz=...)``,
``pfva diagnose --torque-lowpass``).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.cli import main
from pfva_dyn.diagnose import Habits, generate, prepare
from pfva_dyn.diagnose.selection.merit import figure_of_merit, merit_run
from pfva_dyn.diagnose.selection.sensor import sensor_lowpass
from pfva_dyn.measure import write_measurement
from pfva_dyn.model.effects import Coulomb, Viscous

ZERO_PHASE_2HZ = Habits(prefilter=2.0, prefilter_zero_phase=True)


def _run(robot, seed, habits, hidden=(), duration=16.0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return generate(robot, list(hidden), duration=duration, dt=2e-3, seed=seed,
                        habits=habits)[0]


def _merit(m, robot, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return merit_run(m, robot, held_out=0.3, **kw)


@pytest.fixture(scope="module")
def ur5():
    return resolve_robot("ur5", "direct")


def test_the_columns_get_the_low_pass_and_the_torques_do_not(ur5):
    m = _run(ur5, 1, ZERO_PHASE_2HZ)
    plain, low = _merit(m, ur5), _merit(m, ur5, sensor_lowpass_hz=2.0)
    np.testing.assert_array_equal(np.asarray(plain.tau), np.asarray(low.tau))
    assert plain.meta["noise"] == low.meta["noise"]
    assert low.meta["sensor_lowpass"]["corner_hz"] == 2.0 and "sensor_lowpass" not in plain.meta
    assert low.sos.shape[0] == plain.sos.shape[0] + low.meta["sensor_lowpass"]["sections"]
    # the true model (no effect was hidden) predicts the stored torques far better
    e0, e1 = figure_of_merit(ur5, plain)["rms_total"], figure_of_merit(ur5, low)["rms_total"]
    assert e1 < 0.25 * e0, (e0, e1)


@pytest.mark.parametrize("name", ["ur5", "z1"])
def test_the_corner_is_found_where_the_torques_were_stored_low_passed(name):
    """Zero-phase second-order low passes at 1.5-3 Hz (the model's own shape), 4 seeds: the
    corner within 10 % in 3 of 4, within 35 % in all (a slow arm's cross-validated error is
    flat near the corner); runs stored without one: none searched or kept."""
    robot = resolve_robot(name)
    hidden = [Viscous(robot.joint_names[1], "motor", 0.5)]
    found = []
    for seed, fc in ((1, 2.0), (2, 1.5), (3, 3.0), (4, 2.5)):
        m = _run(robot, seed, Habits(prefilter=fc, prefilter_zero_phase=True), hidden)
        f, rec = sensor_lowpass(robot, _merit(m, robot))
        found.append((fc, f, rec["why"]))
        f0, rec0 = sensor_lowpass(robot, _merit(_run(robot, seed, None, hidden), robot))
        assert f0 == 0.0 and rec0["kept"] is False, rec0
    assert sum(abs(f / fc - 1.0) < 0.1 for fc, f, _ in found) >= 3, found
    assert all(abs(f / fc - 1.0) < 0.35 for fc, f, _ in found), found


def test_the_fitted_model_predicts_torques_stored_low_passed_better(ur5, tmp_path, capsys):
    """Coulomb and viscous friction on a direct-drive UR5, torques stored through a 2 Hz
    low pass (zero-phase, and causal with its lag), two seeds: the fitted model's figure of
    merit falls to below half of what it is with ``--torque-lowpass 0``, and the summary
    and the HTML report say so."""
    hidden = [Coulomb("shoulder_lift_joint", "motor", 1.5), Viscous("elbow_joint", "motor", 0.8)]
    for seed, hab in ((1, ZERO_PHASE_2HZ), (2, Habits(prefilter=2.0))):
        f = str(write_measurement(_run(ur5, seed, hab, hidden, 20.0), tmp_path / "run.csv"))
        got = {}
        for opt in ("auto", "0"):
            js = tmp_path / f"{opt}.json"
            rep_dir = ["--report", str(tmp_path / "rep")] if opt == "auto" else []
            assert main(["diagnose", "--robot", "ur5", "--transmissions", "direct", "--data", f,
                         "--held-out", "0.3", "--torque-lowpass", opt, "--json", str(js),
                         *rep_dir]) == 0
            out = capsys.readouterr().out
            got[opt] = (json.loads(js.read_text()), out)
        rep, out = got["auto"]
        assert rep["setup"]["torque_lowpass"]["kept"] is True
        assert "stored low pass: the torques were stored low-passed at about" in out
        assert ("Stored low pass: the torques were stored low-passed at about"
                in (tmp_path / "rep" / "report.html").read_text())
        e1 = rep["merit"]["fitted"]["rms_total"]
        e0 = got["0"][0]["merit"]["fitted"]["rms_total"]
        assert e1 < 0.5 * e0, (seed, e0, e1)


def test_bad_corners_are_refused_with_the_field_named(ur5, capsys):
    m = _run(ur5, 1, None, duration=4.0)
    with pytest.raises(ValueError, match="sensor_lowpass_hz = -1"):
        prepare(m, ur5, sensor_lowpass_hz=-1)
    with pytest.raises(TypeError, match="sensor_lowpass_hz = True"):
        prepare(m, ur5, sensor_lowpass_hz=True)
    with pytest.raises(ValueError, match="below .* Nyquist"):
        prepare(m, ur5, sensor_lowpass_hz=400.0)
    for bad in ("-2", "fast", "nan"):
        with pytest.raises(SystemExit) as e:
            main(["diagnose", "--robot", "ur5", "--data", "x.csv", "--torque-lowpass", bad])
        assert e.value.code == 2
        assert "--torque-lowpass" in capsys.readouterr().err


@pytest.mark.parametrize("habits", [ZERO_PHASE_2HZ, Habits(prefilter=3.0)],
                         ids=["zero-phase 2 Hz", "causal 3 Hz"])
def test_effects_on_torques_stored_low_passed_are_named_right(ur5, tmp_path, capsys, habits):
    """Coulomb friction (1.5 N·m) and viscous friction (0.8 N·m·s/rad) hidden on a direct
    UR5 whose torques were stored low-passed, two seeds: both named with their values within
    5 % among the first rungs. Without the low pass modelled the Coulomb friction came out as
    +1.9 / −0.78 N·m, as +0.71 / −0.69, or as a reading gain and a Stribeck friction without
    a drop from rest (`--torque-lowpass 0`)."""
    hidden = [Coulomb("shoulder_lift_joint", "motor", 1.5), Viscous("elbow_joint", "motor", 0.8)]
    truth = {"coulomb@shoulder_lift_joint.joint": {"fc_pos": 1.5, "fc_neg": 1.5},
             "viscous@elbow_joint.joint": {"b": 0.8}}

    def named(rep):
        got = {f["key"]: {k: v["value"] for k, v in f["params"].items()} for f in rep["fitted"]}
        return all(k in got and all(abs(got[k][p] / v - 1.0) < 0.05 for p, v in ps.items())
                   for k, ps in truth.items()), got

    for seed in (1, 2):
        f = str(write_measurement(_run(ur5, seed, habits, hidden, 20.0), tmp_path / "run.csv"))
        js = tmp_path / "r.json"
        assert main(["diagnose", "--robot", "ur5", "--transmissions", "direct", "--data", f,
                     "--held-out", "0.3", "--json", str(js)]) == 0
        capsys.readouterr()
        ok, got = named(json.loads(js.read_text()))
        assert ok, (seed, got)


def test_a_breakaway_hidden_under_the_low_pass_does_not_move_its_corner(tmp_path, capsys):
    """Stribeck friction (breakaway 2.0 / 1.2 N·m over Coulomb 1.2 / 0.6) with a viscous
    friction on a UR5 and a Z1 whose torques were stored zero-phase at 2 Hz, two seeds each:
    the corner comes out within 5 % of 2 Hz on at least three of the four runs and the
    breakaway within 20 % on all. The textbook model alone has no breakaway and found
    2.18–2.54 Hz (a sharper prediction at reversals stands in for it); the ladder's
    breakaway then came out 21 % low on one run, with a figure of merit 16 × the one at
    2 Hz. The search adds Stribeck shapes, kept at or above the Coulomb level
    (``selection.sensor.STRIBECK_SHAPES``)."""
    from pfva_dyn.model.effects import Stribeck

    cases = {"ur5": (1, 2, 2.0, 1.2, 1.0), "z1": (2, 1, 1.2, 0.6, 0.4)}
    near = ok = 0
    for name, (js_, jv, fs, fc, b) in cases.items():
        robot = resolve_robot(name)
        n = robot.joint_names
        hidden = [Stribeck(n[js_], "motor", fs_pos=fs, fc_pos=fc, vs_pos=0.1),
                  Viscous(n[jv], "motor", b)]
        for seed in (1, 2):
            f = str(write_measurement(_run(robot, seed, ZERO_PHASE_2HZ, hidden, 20.0),
                                      tmp_path / "run.csv"))
            out = tmp_path / "r.json"
            assert main(["diagnose", "--robot", name, "--data", f, "--held-out", "0.3",
                         "--json", str(out)]) == 0
            capsys.readouterr()
            rep = json.loads(out.read_text())
            corner = rep["setup"]["torque_lowpass"]["corner_hz"]
            near += abs(corner / 2.0 - 1.0) < 0.05
            got = {e["key"]: {k: v["value"] for k, v in e["params"].items()}
                   for e in rep["fitted"]}
            st = got.get(f"stribeck@{n[js_]}.joint", {})
            ok += all(abs(st.get(k, 0.0) / fs - 1.0) < 0.2 for k in ("fs_pos", "fs_neg"))
    assert near >= 3 and ok == 4, (near, ok)
