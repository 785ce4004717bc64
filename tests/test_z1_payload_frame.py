"""A URDF that gives a link and a fixed joint the same name (Unitree's Z1 ``gripperStator``):
the diagnosis's payload candidates take the link's frame (``pin.getFrameId`` refuses the
name), through the Python API as through the CLI."""

from __future__ import annotations

import warnings

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.diagnose.selection.bounds import link_reach
from pfva_dyn.model import effects as fx


def test_the_z1_s_last_link_carries_the_payload_candidates() -> None:
    robot = resolve_robot("z1")
    n = robot.joint_names
    named = 0
    for seed in range(2):
        m, _ = generate(robot, [fx.Coulomb(n[1], "motor", 1.0, 0.8)], duration=6.0, dt=2e-3,
                        seed=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ident = Identifier(robot, max_rungs=4).fit(prepare(m, robot, held_out=0.3))
            ident.ladder()
        assert any(k.startswith("payload@") for k in ident.candidates_)
        named += ident.added_ == [f"coulomb@{n[1]}.joint"]
    assert named == 2
    assert link_reach(robot.model, "gripperStator") > 0.3   # (the margin and more)
