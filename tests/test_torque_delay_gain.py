"""What a log's torque channels do that the robot does not (issue 29): a delay behind the
angle channels, found by least squares of the textbook model and removed before the fit
(:func:`~pfva_dyn.diagnose.selection.delay.torque_delay`), and a torque reading's gain on one
input, a candidate kind (``torque_gain``, nested in the efficiency).

Generated runs of two arms with the habits of real logs, over seeds and lengths; the rates
are asserted. The delay a causal low pass adds is its group delay at low frequency,
√2 / (2π f_c) for a second-order Butterworth (28 ms at 8 Hz).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _ladders import generated_ladder

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import (
    Habits,
    apply_effects,
    generate,
    load_model,
    prepare,
    save_model,
)
from pfva_dyn.diagnose.selection.delay import MIN_DELAY_S, torque_delay
from pfva_dyn.diagnose.selection.merit import merit_run
from pfva_dyn.model.effects import Coulomb, TorqueGain, model_effect_from_dict

RUNS = [(1, 12.0), (2, 20.0), (3, 16.0)]


def _delay(arm, habits, seed, seconds):
    robot = resolve_robot(arm, None)
    m, _ = generate(robot, [Coulomb(robot.joint_names[1], "motor", 0.8, 0.6)],
                    duration=seconds, dt=2e-3, seed=seed, habits=habits)
    return torque_delay(robot, merit_run(m, robot, held_out=0.3))


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_a_delay_of_the_torques_is_found_with_its_size(arm):
    found = [_delay(arm, Habits(delay=0.005), s, d)[0] for s, d in RUNS]
    assert all(abs(d - 0.005) <= 0.2 * 0.005 for d in found), found
    # a causal second-order low pass at 8 Hz before storing, and 4 ms on top
    lp = [_delay(arm, Habits(prefilter=8.0, delay=0.004), s, d)[0] for s, d in RUNS[:2]]
    want = math.sqrt(2) / (2 * math.pi * 8.0) + 0.004
    assert all(abs(d - want) <= 0.2 * want for d in lp), (lp, want)


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_no_delay_is_found_where_there_is_none(arm):
    got = [_delay(arm, None, s, d) for s, d in RUNS]
    assert [d for d, _ in got] == [0.0] * len(RUNS)
    assert all(abs(r["estimate_s"]) < MIN_DELAY_S for _, r in got)


def _hidden_cases():
    from pfva_dyn.model import arm3r, example_robot
    from pfva_dyn.model import effects as fx

    r3, ur5 = arm3r.robot(case=3), resolve_robot("ur5", None)
    return {
        # a PFVA's coupling, a Stribeck friction and a power-flow efficiency: in the library,
        # not in the textbook model the delay is found with (the coupling is added to it)
        "3r coupling": (r3, [fx.CoupledViscous.from_matrix("joint1", [[0.2, 0.05],
                                                                      [0.05, 0.1]])]),
        "3r stribeck": (r3, [fx.Stribeck("joint2", "fa", fs_pos=0.8, fc_pos=0.4, vs_pos=0.1,
                                         b=0.1)]),
        "ur5 efficiency": (ur5, [fx.Efficiency(ur5.joint_names[1], "motor", 0.8, 0.6)]),
        # a clean all-PFVA arm: its inputs' inertias and couplings are in no textbook model
        "pfva ur5 clean": (example_robot("ur5"), []),
    }


@pytest.mark.parametrize("case", ["3r coupling", "3r stribeck", "ur5 efficiency",
                                  "pfva ur5 clean"])
def test_an_effect_the_textbook_model_lacks_is_not_taken_for_a_delay(case):
    robot, hidden = _hidden_cases()[case]
    found = []
    for seed in (3, 4, 5, 6):
        m, _ = generate(robot, hidden, duration=12.0, dt=2e-3, seed=seed)
        found.append(torque_delay(robot, merit_run(m, robot, held_out=0.3))[0])
    assert found == [0.0] * 4, found
    # a clean run too short for the textbook model's columns is not searched
    if case == "pfva ur5 clean":
        m, _ = generate(robot, hidden, duration=6.0, dt=2e-3, seed=1)
        d, rec = torque_delay(robot, merit_run(m, robot, held_out=0.3))
        assert d == 0.0 and rec["why"].startswith("not searched")
    # and a delay on the PFVA arm is found through its coupling
    if case == "3r coupling":
        m, _ = generate(robot, hidden, duration=12.0, dt=2e-3, seed=1,
                        habits=Habits(delay=0.005))
        d = torque_delay(robot, merit_run(m, robot, held_out=0.3))[0]
        assert abs(d - 0.005) <= 0.2 * 0.005, d


def test_a_realigned_run_names_the_delay_and_never_says_nothing_is_left(tmp_path, capsys):
    from pfva_dyn.cli import main
    from pfva_dyn.measure import write_measurement

    robot = resolve_robot("ur5", None)
    m, _ = generate(robot, [Coulomb(robot.joint_names[1], "motor", 0.8, 0.6)], duration=12.0,
                    dt=2e-3, seed=1, habits=Habits(delay=0.005))
    write_measurement(m, tmp_path / "run.csv")
    assert main(["diagnose", "--robot", "ur5", "--data", str(tmp_path / "run.csv"),
                 "--json", str(tmp_path / "d.json")]) == 0
    out = capsys.readouterr().out
    import json

    rep = json.loads((tmp_path / "d.json").read_text())
    d = rep["summary"]["run"]["torque_delay_s"]
    assert abs(d - 0.005) <= 0.001
    assert "timing: the torques trail the angles by" in out
    v = rep["summary"]["verdict"]
    assert v["nothing_left"] is False
    assert v["words"].startswith("The torques trail the angles by")
    assert not v["words"].lower().startswith("nothing systematic is left")
    stop = rep["summary"]["stop_reason"].lower()
    assert not stop.startswith("nothing systematic is left")
    assert "  stopped: nothing systematic is left" not in out
    # given: the same run with --torque-delay 0 is fitted as logged
    assert main(["diagnose", "--robot", "ur5", "--data", str(tmp_path / "run.csv"),
                 "--torque-delay", "0", "--json", str(tmp_path / "z.json")]) == 0
    capsys.readouterr()
    assert json.loads((tmp_path / "z.json").read_text())["summary"]["run"]["timing"] is None


@pytest.mark.parametrize("bad", ["soon", "nan", "2"])
def test_a_bad_torque_delay_is_refused_naming_it(bad, capsys):
    from pfva_dyn.cli import main

    with pytest.raises(SystemExit):
        main(["diagnose", "--robot", "ur5", "--data", "x.csv", "--torque-delay", bad])
    err = capsys.readouterr().err
    assert "--torque-delay" in err and bad in err


def test_prepare_refuses_a_bad_torque_delay():
    robot = resolve_robot("ur5", None)
    m, _ = generate(robot, [], duration=2.0, dt=2e-3, seed=0)
    with pytest.raises(ValueError, match="torque_delay = 3.0; expected a finite delay"):
        prepare(m, robot, torque_delay=3.0)
    with pytest.raises(TypeError, match="torque_delay = '5 ms'"):
        prepare(m, robot, torque_delay="5 ms")


# --------------------------------------------------------------------------------------------
# the gain of a torque reading
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_a_torque_reading_gain_on_one_input_is_named(arm):
    robot = resolve_robot(arm, None)
    j = robot.joint_names[1]
    inp = next(n for n in robot.input_names if n.startswith(j + "."))
    right = 0
    for seed, seconds in RUNS:
        ident = generated_ladder(robot, [Coulomb(robot.joint_names[2], "motor", 0.5, 0.4)],
                                 seed, seconds, habits=Habits(gain_error={inp: 0.1}))
        gains = {g.joint: g.gain for g in ident.model_.gains}
        # logged = true / 1.1 on that input: a gain of 0.909 (its change within 20 %)
        right += j in gains and abs((gains[j] - 1) - (1 / 1.1 - 1)) <= 0.2 * (1 - 1 / 1.1)
    assert right == len(RUNS)


def test_no_torque_gain_is_named_on_a_clean_run():
    robot = resolve_robot("panda", None)
    named = []
    for seed, seconds in RUNS:
        ident = generated_ladder(robot, [Coulomb(robot.joint_names[2], "motor", 0.5, 0.4)],
                                 seed, seconds)
        named += [g["added"] for g in ident.rungs_[1:] if g["added"].startswith("torque_gain")]
    assert named == []


def test_a_torque_gain_scales_what_the_input_reads_and_is_saved(tmp_path):
    robot = resolve_robot("ur5", None)
    j = robot.joint_names[1]
    m, _ = generate(robot, [], duration=3.0, dt=2e-3, seed=0)
    run = prepare(m, robot, held_out=0.3)
    plain = apply_effects(robot, []).predict(run)
    spec = apply_effects(robot, [TorqueGain(j, "motor", 1.07)])
    got = spec.predict(run)
    k = list(run.channels).index(f"{j}.tau")
    np.testing.assert_allclose(got[:, k], 1.07 * plain[:, k], rtol=1e-12, atol=1e-12)
    others = [c for c in range(len(run.channels)) if c != k]
    np.testing.assert_array_equal(got[:, others], plain[:, others])
    path = save_model(tmp_path / "m.toml", spec)
    back = load_model(path, robot)
    assert [(g.joint, g.gain) for g in back.gains] == [(j, 1.07)]
    np.testing.assert_allclose(back.predict(run), got, rtol=1e-12)
    # not the robot's dynamics: the robot a simulation gets has no such effect
    assert not any(e.kind == "torque_gain" for e in back.robot.effects)


@pytest.mark.parametrize("bad", [0.2, float("nan"), True, "1.1"])
def test_a_bad_torque_gain_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="gain = .*expected a factor in"):
        TorqueGain("j", "motor", bad)
    with pytest.raises(ValueError, match="expected a factor in"):
        model_effect_from_dict({"kind": "torque_gain", "joint": "j", "input": "motor",
                                "gain": bad})
