"""A torque that changes smoothly with a joint's angle over less than a turn (issue 29): the
position ripple's first harmonic, offered on every input whose angle spans more than
``MIN_RIPPLE_SPAN`` (the full ripple, four harmonics, needs more than half a turn).

A spring, cables or a torque sensor's angle dependence: on the real Panda log it is named on
joint 4 and lowers the figure of merit. Here on generated runs of two arms over seeds and
lengths: a hidden one named on its joint with its amplitude, none named where there is none
(rates). The hidden torque is on the first joint, whose axis is vertical: on a joint with a
horizontal axis a torque in sin φ, cos φ of its own angle is also the gravity moment of its
link, and the inertial group of that link fits it as well (either is an answer there).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _ladders import generated_ladder

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.diagnose.library.candidates import MIN_RIPPLE_SPAN
from pfva_dyn.model.effects import Coulomb, PositionRipple

RUNS = [(0, 12.0), (1, 20.0), (2, 16.0)]
A, B = 0.4, -0.25   # N·m: sin φ and cos φ amplitudes, 0.47 N·m in all


_ladder = generated_ladder


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_a_hidden_position_torque_is_named_with_its_amplitude(arm):
    robot = resolve_robot(arm, None)
    j = robot.joint_names[0]
    right = 0
    for seed, seconds in RUNS:
        ident = _ladder(robot, [PositionRipple(j, "motor", (1,), (A,), (B,)),
                                Coulomb(robot.joint_names[2], "motor", 0.5, 0.4)],
                        seed, seconds)
        key = f"position_ripple@{j}.joint"
        c = ident.candidates_[key]
        assert c.extra["harmonics"] == [1] and MIN_RIPPLE_SPAN < c.extra["span"] <= math.pi
        fit = {e["key"]: e for e in ident.fitted_effects()}
        if key in fit:
            a, b = (fit[key]["params"][n]["value"] for n in ("a_1", "b_1"))
            right += math.hypot(a - A, b - B) <= 0.2 * math.hypot(A, B)
    assert right == len(RUNS)


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_no_position_torque_is_named_where_there_is_none(arm):
    robot = resolve_robot(arm, None)
    named = []
    for seed, seconds in RUNS:
        ident = _ladder(robot, [Coulomb(robot.joint_names[2], "motor", 0.5, 0.4)], seed,
                        seconds)
        named += [g["added"] for g in ident.rungs_[1:] if g["added"].startswith("position")]
    assert named == []


def test_an_angle_that_barely_moves_has_no_candidate():
    robot = resolve_robot("ur5", None)
    m, _ = generate(robot, [], duration=6.0, dt=2e-3, seed=0)
    j, k = robot.joint_names[0], robot.joint_names[1]
    q = m.channel(f"{j}.q")
    small = q.mean() + 0.4 * MIN_RIPPLE_SPAN * (q - q.mean()) / np.ptp(q)   # 0.4 × the least
    ident = Identifier(robot, kinds=("position_ripple",)).fit(
        prepare(m.with_columns({f"{j}.q": small}), robot))
    assert f"position_ripple@{j}.joint" not in ident.candidates_
    assert ident.candidates_[f"position_ripple@{k}.joint"].extra["harmonics"] == [1]
