"""The ladder removes a group that later rungs explain (:mod:`~.selection.simplify`).

A greedy ladder can add a group for an effect a later rung names better: on a 100 Hz UR5 log
whose torques are a current times a torque constant with a gain error, a transmission
efficiency on the shoulder (its loss grows with the torque) stands in for the shoulder's
Coulomb friction until the friction is added, and then sits at η = 1 both ways doing
nothing; a link's inertial parameters are spanned by those of all links once they are added.
Such a group must leave the model, with the reason said, and every group of the final model
must still be significant given all the others (the ranking's own test, a property that can
fail: before the removal, a third of these runs ended with an efficiency at its bounds or a
link's parameters collinear with all links').
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Habits, Identifier, generate, prepare
from pfva_dyn.diagnose.report.summary import summarise
from pfva_dyn.model import effects as fx

#: (seed, seconds): runs where a stand-in is added and removed (seeds 2 and 5: the
#: efficiency; all: a link's inertial parameters), short and long.
CASES = [(2, 20.0), (5, 20.0), (0, 40.0), (2, 40.0)]


def _ladder(seed: int, seconds: float) -> Identifier:
    robot = resolve_robot("ur5")
    n = robot.joint_names
    hidden = [fx.Coulomb(n[1], "motor", 2.0, 1.6), fx.Viscous(n[2], "motor", 1.5),
              fx.Coulomb(n[0], "motor", 1.2, 1.2)]
    m, _ = generate(robot, hidden, duration=seconds, dt=1e-2, seed=seed, torque_noise=0.02,
                    habits=Habits(gain_error=0.06, rate=(90, 110)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ident = Identifier(robot, max_rungs=8).fit(prepare(m, robot, held_out=0.3))
        ident.ladder()
    return ident


@pytest.fixture(scope="module")
def ladders() -> dict[tuple[int, float], Identifier]:
    return {c: _ladder(*c) for c in CASES}


def test_every_final_group_is_significant_given_the_others(ladders) -> None:
    for case, ident in ladders.items():
        f1 = ident.fit_
        assert [g["added"] for g in ident.rungs_[1:]] == ident.added_ == list(f1.keys), case
        for key in ident.added_:
            f0 = ident._solve([k for k in ident.added_ if k != key], full=False)
            c = ident.candidates_[key]
            assert ident._significance(f0, f1, max(c.width, 1))["significant"], (case, key)
        # no group held at its bounds whole (an effect that does nothing)
        off = 0
        for key in f1.keys:
            w = ident.candidates_[key].width
            if f1.fixed is not None:
                assert not f1.fixed[off:off + w].all(), (case, key)
            off += w


def test_stand_ins_are_removed_with_the_reason_and_the_effects_named(ladders) -> None:
    removed = named = 0
    for case, ident in ladders.items():
        kinds = {ident.candidates_[k].kind + "@" + str(ident.candidates_[k].joint)
                 for k in ident.added_}
        named += {"coulomb@shoulder_pan_joint", "coulomb@shoulder_lift_joint",
                  "viscous@elbow_joint"} <= kinds
        assert not any(k.startswith("efficiency@") for k in ident.added_), case
        for key, why in ident.removed_.items():
            assert key not in ident.added_, (case, key)
            assert why.startswith("not significant once the later rungs were added"), why
            removed += 1
        # a link's inertial parameters added before all links' are held by them: all links'
        # take that rung (the rung says what it replaces and why)
        for g in ident.rungs_[1:]:
            if g.get("replaces") in ident._nested_keys(ident.candidates_[g["added"]]):
                assert g["replaces_why"].startswith("this effect, added at a later rung, "
                                                    f"holds {g['replaces']}"), g
                removed += 1
        s = summarise(ident)
        assert s["removed"] == ident.removed_, case
    assert named == len(CASES)
    # the efficiency stands in on three of these runs and a link's inertia on most
    assert removed >= len(CASES) + 1


def test_the_ladder_still_climbs_its_rungs_after_a_removal(ladders) -> None:
    """A removed rung is climbed again: the ladder stops for a reason, not one short."""
    for case, ident in ladders.items():
        if ident.removed_ and ident.stop_reason_.startswith("reached"):
            assert len(ident.rungs_) - 1 == ident.max_rungs, case
        # the removed groups are not added back
        assert not set(ident.removed_) & set(ident.added_), case
        # each rung's held-out RMS as recomputed: the last is the final fit's
        assert np.isclose(ident.rungs_[-1]["rms_total_heldout"], ident.fit_.rms_held), case


def test_a_removal_that_would_raise_the_figure_of_merit_is_not_tried(ladders, monkeypatch) -> None:
    """With a merit run, a removal whose model predicts it worse is not replayed (it would be
    undone): the group stays; one that predicts it better is made."""
    import copy

    ident = copy.deepcopy(ladders[(0, 40.0)])
    ident.add("offset", "wrist_3_joint", "joint")   # a group the run does not need
    assert ident._simpler() is not None and ident._simpler()[2] is None
    ident.rungs_[-1]["merit_rms"] = 1.0
    ident.__dict__["_merit_run"] = object()
    replays = []
    monkeypatch.setattr(type(ident), "_replay", lambda self, *a: replays.append(a))
    monkeypatch.setattr(type(ident), "_merit_rms", lambda self: 2.0)   # worse without it
    ident._simplify()
    assert "offset@wrist_3_joint.joint" in ident.added_ and not replays
    monkeypatch.setattr(type(ident), "_merit_rms", lambda self: 0.5)   # better without it
    ident._simplify()
    assert "offset@wrist_3_joint.joint" not in ident.added_ and replays
    assert "offset@wrist_3_joint.joint" in ident.removed_
