"""One effect, one name: the ladder's simplification where a joint's friction came out split
over two nested kinds (issue 29: "the words say what the parameters say").

On torques with real-log habits the greedy ladder can add a simple kind on a joint and, rungs
later, a richer kind on the same joint that holds it (a Coulomb friction, then a Stribeck
friction; a viscous friction, then a Stribeck friction whose Coulomb part is nothing). Each
then carries part of one physical effect, and neither part is within 20 % of it. The
simplification now (``selection/simplify.py``, ``selection/earned.py``) removes the richer of
two groups that could each go, lets a later richer kind take the rung of the simpler one it
holds, and keeps a simplification that raises the figure of merit by less than
:data:`~pfva_dyn.diagnose.selection.earned.SIMPLIFY_TOLERANCE`. Before, seed 1 of the two
kinds of log below ended with ``coulomb`` 0.58 + ``stribeck`` (Coulomb 0.59, breakaway 1.48)
on the shoulder, and ``viscous`` 0.50 + ``stribeck`` (viscous 0.49, Coulomb 0.006) on the
elbow.
"""

from __future__ import annotations

import json
import warnings

import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.cli import main
from pfva_dyn.diagnose import Habits, generate
from pfva_dyn.measure import write_measurement
from pfva_dyn.model import effects as fx

CURRENT = Habits(gain_error=0.05, torque_quantum=0.02, rate=(150, 250))
CAUSAL_3HZ = Habits(prefilter=3.0)


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("habits", [CURRENT, CAUSAL_3HZ], ids=["current-based", "causal 3 Hz"])
def test_each_hidden_friction_is_named_once_with_its_values(tmp_path, capsys, habits, seed):
    """A UR5 with a Stribeck friction on the shoulder (Coulomb 1.2, breakaway 2.0 N·m) and a
    viscous friction on the elbow (1.0 N·m·s/rad): each joint ends with one friction kind,
    the one hidden, its levels within 20 %; the ladder's figure of merit falls at every rung
    and a rung that took over a simpler kind's place says so."""
    robot = resolve_robot("ur5")
    n = robot.joint_names
    hidden = [fx.Stribeck(n[1], "motor", fs_pos=2.0, fc_pos=1.2, vs_pos=0.1),
              fx.Viscous(n[2], "motor", 1.0)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m, _ = generate(robot, hidden, duration=20.0, dt=2e-3, seed=seed, habits=habits)
    f = str(write_measurement(m, tmp_path / "run.csv"))
    js = tmp_path / "r.json"
    assert main(["diagnose", "--robot", "ur5", "--data", f, "--held-out", "0.3",
                 "--json", str(js)]) == 0
    text = capsys.readouterr().out
    rep = json.loads(js.read_text())
    friction = ("coulomb", "viscous", "stribeck", "offset")
    per_joint: dict[str, list[dict]] = {}
    for e in rep["fitted"]:
        if e["kind"] in friction:
            per_joint.setdefault(e["joint"], []).append(e)
    kinds = {j: [e["kind"] for e in es] for j, es in per_joint.items()}
    assert [e["kind"] for e in per_joint[n[1]]] == ["stribeck"], kinds
    assert [e["kind"] for e in per_joint[n[2]]] in (["viscous"], ["viscous", "offset"]), kinds
    st = {k: v["value"] for k, v in per_joint[n[1]][0]["params"].items()}
    for name, true in (("fc_pos", 1.2), ("fc_neg", 1.2), ("fs_pos", 2.0), ("fs_neg", 2.0)):
        assert abs(st[name] / true - 1.0) < 0.2, (name, st)
    b = per_joint[n[2]][0]["params"]["b"]["value"]
    assert abs(b / 1.0 - 1.0) < 0.2, b
    merits = [g["merit_rms"] for g in rep["ladder"] if g.get("merit_rms") is not None]
    assert all(y <= x for x, y in zip(merits[:-1], merits[1:])), merits
    for g in rep["ladder"]:
        if g.get("replaces"):
            assert g["replaces_why"] and g["replaces_why"] in text
