"""Nested selection over sets (issue 29): a richer kind wins over the set of simpler kinds it
contains only when it is significantly better than that set fitted together.

Viscous plus asymmetric Coulomb friction on one input used to come out as one Stribeck
friction (its six parameters hold both); a true Stribeck friction must still be named one.
Generated runs of two arms, several seeds and lengths; the rates are asserted.
"""

from __future__ import annotations

import pytest
from _ladders import generated_ladder

from pfva_dyn import resolve_robot
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb, Stribeck, Viscous

RUNS = [(0, 12.0), (1, 20.0), (2, 16.0)]


def _arm(name: str):
    if name == "arm3r":
        return arm3r.robot(case=3), "joint2", "fa"
    robot = resolve_robot(name, None)
    return robot, robot.joint_names[1], "motor"


def _ladder(robot, hidden, seed, seconds):
    return generated_ladder(robot, hidden, seed, seconds, max_rungs=5)


@pytest.mark.parametrize("arm", ["arm3r", "ur5"])
def test_coulomb_and_viscous_are_named_as_the_set_not_as_stribeck(arm):
    robot, j, role = _arm(arm)
    where = f"{j}.{'joint' if role == 'motor' else role}"
    right = close = 0
    for seed, seconds in RUNS:
        ident = _ladder(robot, [Coulomb(j, role, 0.5, 0.3), Viscous(j, role, 0.2)],
                        seed, seconds)
        added = [g["added"] for g in ident.rungs_[1:]]
        right += sorted(added) == sorted([f"coulomb@{where}", f"viscous@{where}"])
        fit = {e["key"]: dict(zip(ident.candidates_[e["key"]].param_names, e["theta"]))
               for e in ident.fitted_effects()}
        c, v = fit.get(f"coulomb@{where}"), fit.get(f"viscous@{where}")
        if c and v:   # within 20 % of the hidden values
            close += (abs(c["fc_pos"] - 0.5) <= 0.1 and abs(c["fc_neg"] - 0.3) <= 0.06
                      and abs(v["b"] - 0.2) <= 0.04)
    assert right >= len(RUNS) - 1 and close >= len(RUNS) - 1


@pytest.mark.parametrize("arm", ["arm3r", "ur5"])
def test_a_true_stribeck_friction_is_still_named_stribeck(arm):
    robot, j, role = _arm(arm)
    where = f"{j}.{'joint' if role == 'motor' else role}"
    named = 0
    for seed, seconds in RUNS:
        ident = _ladder(robot, [Stribeck(j, role, fs_pos=0.8, fc_pos=0.4, vs_pos=0.1, b=0.1)],
                        seed, seconds)
        named += [g["added"] for g in ident.rungs_[1:]] == [f"stribeck@{where}"]
    assert named >= len(RUNS) - 1
