"""The verdict on torques stored low-passed (issue 29: an effect the library cannot name is
never "nothing is left").

Where the torques were stored through a low pass their noise cannot be measured (the floor is
the least the data support, a fraction of their spread) and the modelled low pass shapes the
floor's own autocorrelation (``states.noise._null_acf``). What is left must still be said.
(Not judging whiteness on such channels at the floor made clean low-passed UR5 runs say
"nothing is left", but also runs with a 0.005 rad backlash, whose residual the links'
inertial parameters had absorbed to the clean runs' level and colour: left as it was.)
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

CAUSAL_3HZ = Habits(prefilter=3.0)


def _diagnose(tmp_path, capsys, hidden, habits, seed, *extra):
    robot = resolve_robot("ur5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m, _ = generate(robot, hidden(robot.joint_names), duration=20.0, dt=2e-3, seed=seed,
                        habits=habits)
    f = str(write_measurement(m, tmp_path / "run.csv"))
    js = tmp_path / "r.json"
    assert main(["diagnose", "--robot", "ur5", "--data", f, "--held-out", "0.3",
                 "--json", str(js), *extra]) == 0
    return json.loads(js.read_text()), capsys.readouterr().out


@pytest.mark.parametrize("seed", [1, 2])
def test_an_effect_it_cannot_name_is_still_left_on_low_passed_torques(tmp_path, capsys, seed):
    """A UR5 whose torques were stored through a causal 3 Hz low pass, with a Coulomb
    friction of 1.5 N·m on the shoulder and only viscous friction in the library
    (``--kinds viscous``): never "nothing is left", and the shoulder is above its floor."""
    rep, out = _diagnose(tmp_path, capsys,
                         lambda n: [fx.Coulomb(n[1], "motor", 1.5)], CAUSAL_3HZ, seed,
                         "--kinds", "viscous")
    assert not rep["nothing_left"], out
    assert rep["rungs_noise"][-1]["verdict"]["above_floor"]


@pytest.mark.parametrize("seed", [1, 2])
def test_a_backlash_on_low_passed_torques_is_not_called_nothing(tmp_path, capsys, seed):
    """The same UR5 with a 0.005 rad backlash on the shoulder and no effect: the ladder's
    links absorb most of it, but the verdict must not say that nothing is left."""
    shoulder = resolve_robot("ur5").joint_names[1]
    habits = Habits(prefilter=3.0, backlash={shoulder + ".motor": 0.005})
    rep, out = _diagnose(tmp_path, capsys, lambda n: [], habits, seed)
    assert not rep["nothing_left"], out
