"""A noise floor that survives real sensors (issue 29, ``states.sensors.supported_noise_std``).

The sensor part of the floor is the MAD of the raw torques' second differences: on quantized
torques that barely move it is 0, on torques stored already low-passed it is the filter's
leftovers. Both made every candidate look significant (Δχ² ~1e6–1e10). The floor is raised
to what the data support and the words say why:

* quantized torques (``Habits(torque_quantum=q)``): at least q/√12 on every channel, and the
  hidden Coulomb friction named (rate over seeds) where the raw estimate named nothing;
* torques stored low-passed (``Habits(prefilter=2)``): at least
  :data:`~pfva_dyn.diagnose.states.sensors.LOW_PASSED_FLOOR` of each column's spread, and
  the words name the low pass;
* clean runs: nothing raised (the habits are not seen where there are none).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Habits, Identifier, generate, prepare
from pfva_dyn.diagnose.states.sensors import LOW_PASSED_FLOOR
from pfva_dyn.model import effects as fx

HIDDEN = [fx.Coulomb("shoulder_lift_joint", "motor", 1.0, 0.7)]


@pytest.fixture(scope="module")
def ur5():
    return resolve_robot("ur5", None)


def _run(robot, seed, habits=None):
    meas, _ = generate(robot, HIDDEN, duration=8.0, dt=5e-3, seed=seed, habits=habits)
    with pytest.warns(UserWarning) if habits is not None else _nothing():
        run = prepare(meas, robot, held_out=0.3)
    return meas, run


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def test_quantized_torques_have_a_floor_of_their_rounding_and_the_effect_is_named(ur5):
    q = 0.05
    named = 0
    for seed in (1, 2, 3):
        _, run = _run(ur5, seed, Habits(torque_quantum=q))
        nz = run.meta["noise"]
        for ch, v in nz["tau_raw_std"].items():
            assert v >= q / math.sqrt(12) * (1 - 1e-12), (ch, v)
        assert nz["supported"], "the grid is named where it raised the floor"
        assert all("grid of 0.05" in w for w in nz["supported"].values())
        ident = Identifier(ur5).fit(run)
        assert ident.noise_floor_["supported"] == nz["supported"]
        ident.ladder(4)
        fe = {f["key"]: f for f in ident.fitted_effects()}
        c = fe.get("coulomb@shoulder_lift_joint.joint")
        if c is not None and len(fe) == 1:
            named += 1
            assert c["params"]["fc_pos"]["value"] == pytest.approx(1.0, rel=0.2)
            assert c["params"]["fc_neg"]["value"] == pytest.approx(0.7, rel=0.2)
    assert named >= 2   # of 3 seeds, and nothing else added


def test_torques_stored_low_passed_have_a_stated_minimum_floor(ur5):
    for seed in (1, 2):
        meas, run = _run(ur5, seed, Habits(prefilter=2.0))
        nz = run.meta["noise"]
        low = [ch for ch, w in nz["supported"].items() if "low-passed" in w]
        assert len(low) >= 4, nz["supported"]   # of 6 channels
        for ch in low:
            spread = float(np.std(meas.channel(ch)))
            assert nz["tau_raw_std"][ch] >= LOW_PASSED_FLOOR * spread * (1 - 1e-9)
            assert "the filter's leftovers" in nz["supported"][ch]   # what it was raised from


def test_clean_runs_raise_nothing(ur5):
    for seed in (1, 2, 3):
        _, run = _run(ur5, seed)
        assert run.meta["noise"]["supported"] == {}
