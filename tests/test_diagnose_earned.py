"""Every rung earns its place on the figure of merit (issue 29,
``pfva_dyn.diagnose.selection.earned``).

Given a run prepared in the merit band, the ladder undoes a rung whose exported model
predicts the held-out part worse in that band, refuses its candidate and tries the next:

* a run whose held-out part contradicts an effect of the training part (an offset that
  vanishes at the split): without the merit run the ladder adds it, with it the offset is
  refused, with the numbers, and no rung raises the figure of merit;
* an undone rung leaves the Identifier exactly as before it: a ladder after a trial rung and
  its undoing gives the same rungs, keys and θ as a ladder without the trial;
* generated runs with hidden in-library effects (the 3R PFVA arm, the geared UR5), several
  seeds: the hidden effects are named at least as often with the merit run as without, and
  every rung's figure of merit is at most the one before it.
"""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.diagnose.selection.merit import merit_run
from pfva_dyn.measure import Measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model import effects as fx
from pfva_dyn.model.effects import Offset, Payload


def _monotone(ident: Identifier) -> bool:
    v = [g["merit_rms"] for g in ident.rungs_]
    return all(x is not None for x in v) and all(b <= a for a, b in zip(v[:-1], v[1:]))


def _arm3r_run(seed: int, contradict: float = 0.0):
    robot = arm3r.robot(case=3)
    hidden = [fx.Stribeck("joint2", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15),
              Offset("joint1", "fa", 0.3)]
    meas, _ = generate(robot, hidden, duration=8.0, dt=2e-3, seed=seed)
    judged = meas
    if contradict:
        cols = {k: np.array(v, float) for k, v in meas.columns.items()}
        t = np.asarray(meas.t)
        late = t > t[0] + 0.7 * (t[-1] - t[0])   # the held-out part (its last 30 %)
        cols["joint1.fa.tau"][late] -= contradict
        judged = Measurement(t, cols, dict(meas.meta))
    run = prepare(meas, robot, cutoff_hz=10.0, held_out=0.3)
    return robot, run, merit_run(judged, robot, held_out=0.3)


def test_a_rung_the_held_out_part_contradicts_is_refused():
    robot, run, mr = _arm3r_run(3, contradict=0.6)   # the offset 0.3 becomes −0.3 there
    plain = Identifier(robot).fit(run)
    plain.ladder(4)
    assert "offset@joint1.fa" in plain.added_   # significance alone keeps it
    assert all(g["merit_rms"] is None for g in plain.rungs_)
    ident = Identifier(robot).fit(run)
    ident.ladder(4, merit=mr)
    assert "offset@joint1.fa" not in ident.added_
    why = ident.refused_["offset@joint1.fa"]
    before, after = (float(x) for x in why.split("from ")[1].split(" N·m")[0].split(" to "))
    assert after > before * 1.3   # the offset costs ~0.3 N·m on a sixth of the samples
    assert before == pytest.approx(ident.rungs_[-1]["merit_rms"], rel=1e-3)
    assert _monotone(ident)
    assert "stribeck@joint2.fa" in ident.added_   # what the held-out part supports stays
    assert ident.rungs_[-1]["merit_rms"] < 0.5 * ident.rungs_[0]["merit_rms"]
    assert "refused" in ident.stop_reason_ or "raises the figure of merit" in ident.stop_reason_


def test_an_undone_rung_leaves_the_identifier_as_before():
    robot, run, mr = _arm3r_run(3)
    ref = Identifier(robot).fit(run)
    ref.ladder(3)
    ident = Identifier(robot).fit(run)
    ident._merit_run = mr
    snap = ident._snapshot()
    ident._add_key("coulomb@joint2.fa")   # a switch placed, the Grams of its channel changed
    ident._add_key("offset@joint1.fa")
    assert ident.added_
    ident._restore(snap)
    del ident._merit_run
    ident.ladder(3)
    assert [g["added"] for g in ident.rungs_] == [g["added"] for g in ref.rungs_]
    assert [g["rms_total_heldout"] for g in ident.rungs_] == [
        g["rms_total_heldout"] for g in ref.rungs_]
    np.testing.assert_array_equal(ident.fit_.theta, ref.fit_.theta)
    assert ident.stop_reason_ == ref.stop_reason_


def _ur5_run(seed: int):
    robot = resolve_robot("ur5", None)
    hidden = [fx.Coulomb("shoulder_lift_joint", "motor", 1.0, 0.7), Payload("tool0", 0.8)]
    meas, _ = generate(robot, hidden, duration=5.0, dt=2e-3, seed=seed)
    run = prepare(meas, robot, cutoff_hz=10.0, held_out=0.3)
    return robot, run, merit_run(meas, robot, held_out=0.3)


CASES = {
    "3r": (_arm3r_run, {("stribeck", "joint2"), ("offset", "joint1")}),
    "ur5": (_ur5_run, {("coulomb", "shoulder_lift_joint"), ("payload", "wrist_3_joint")}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_hidden_effects_are_named_as_often_and_every_rung_lowers_the_merit(case):
    make, hidden = CASES[case]
    named = {"plain": 0, "merit": 0}
    for seed in (1, 2, 3):
        robot, run, mr = make(seed)
        for how in named:
            ident = Identifier(robot).fit(run)
            ident.ladder(5, merit=mr if how == "merit" else None)
            got = {(ident.candidates_[k].kind, ident.candidates_[k].joint) for k in ident.added_}
            named[how] += hidden <= got
            if how == "merit":
                assert _monotone(ident), [g["merit_rms"] for g in ident.rungs_]
    assert named["merit"] >= named["plain"]
    assert named["merit"] >= 2   # of 3 seeds


@pytest.mark.parametrize("runs", [1, 2])
def test_the_command_judges_every_rung_and_its_last_is_the_saved_models_figure(
        tmp_path, capsys, runs):
    """`pfva diagnose` gives the ladder the merit run on both paths (one run; several runs,
    fitted by fit_shards): every rung has its figure of merit in the JSON and the terminal,
    none above the one before, and the last rung's is the figure of merit the command
    reports for the fitted model (the same model judged the same way, computed apart)."""
    import json

    from pfva_dyn.cli import main
    from pfva_dyn.measure import write_measurement

    robot = arm3r.robot(case=3)
    files = []
    for seed in range(runs):
        m, _ = generate(robot, [fx.Coulomb("joint2", "fa", 0.4), Offset("joint1", "fa", 0.3)],
                        duration=8.0, dt=2e-3, seed=7 + seed)
        files.append(str(write_measurement(m, tmp_path / f"run{seed}.csv")))
    js = tmp_path / "fit.json"
    assert main(["diagnose", "--robot", "arm3r", "--data", *files, "--ladder", "4",
                 "--json", str(js)]) == 0
    out = capsys.readouterr().out
    rep = json.loads(js.read_text())
    v = [g["merit_rms"] for g in rep["ladder"]]
    assert len(v) >= 2 and all(x is not None for x in v)
    assert all(b <= a for a, b in zip(v[:-1], v[1:]))
    assert v[-1] == pytest.approx(rep["merit"]["fitted"]["rms_total"], rel=1e-9)
    assert v[0] == pytest.approx(rep["merit"]["given"]["rms_total"], rel=1e-9)
    assert f"merit {v[-1]:.4g}" in out
    assert rep["refused"] == {} or all("raises the figure of merit" in w
                                       for w in rep["refused"].values())
