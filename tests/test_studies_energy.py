"""Energy objectives counting both directions of power: the study's vectorized energies
against the input powers of the partitioned inverse dynamics, and a low backdriving
efficiency showing in the round-trip efficiency (case 1, VA backdriving efficiency 0.225)."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.dynamics import partitioned_inverse_dynamics
from pfva_dyn.dynamics.kinematics import inverse_velocity
from pfva_dyn.model import arm3r
from pfva_dyn.studies import DesignSpace, Study, evaluate

CASES = {1: (255.4, 255.4, 255.4), 2: (1.0, 1.0, 1.0), 3: (255.4, 24.3, 1.0)}


def _energies(study, rsf, eff):
    td = study.task_data()
    rd = study.robot.with_transmission(study.model().transmission(np.asarray(rsf)))
    dphi = inverse_velocity(rd, td.dtheta)
    tq = partitioned_inverse_dynamics(rd, inverse_velocity(rd, td.theta - rd.transmission.offset),
                                      dphi, inverse_velocity(rd, td.ddtheta),
                                      td.wrenches or None, efficiency=eff)
    p = tq.total * dphi                                   # (T, m) input powers [W]
    return tq.names, td.w @ np.clip(p, 0, None), td.w @ np.clip(-p, 0, None), td


@pytest.mark.parametrize("eff", ["dissertation", "power_flow", "lossless"])
def test_energies_equal_the_input_powers_of_the_partitioned_inverse_dynamics(eff):
    robot = arm3r.robot(3)
    study = Study(robot, "finishing", DesignSpace.ranges([(1, 255.4)], robot.joint_names),
                  efficiency=eff)
    for rsf in (CASES[1], CASES[3], (3.7, 80.0, 12.0)):
        names, sup, ab, td = _energies(study, rsf, eff)
        o = evaluate(td, study.model().params(np.asarray(rsf)[None]), efficiency=eff)
        for j in robot.joint_names:
            for r in ("va", "fa"):
                k = list(names).index(f"{j}.{r}")
                assert o[f"energy_supplied_{r}.{j}"][0] == pytest.approx(sup[k], rel=1e-10)
                assert o[f"energy_absorbed_{r}.{j}"][0] == pytest.approx(ab[k], rel=1e-10,
                                                                          abs=1e-12)
        assert o["energy_supplied"][0] == pytest.approx(sup.sum(), rel=1e-10)
        assert o["energy_absorbed"][0] == pytest.approx(ab.sum(), rel=1e-10)
        # round trip: what leaves the drives over what enters them
        p_out = td.tau * td.dtheta
        e_out, e_in = td.w @ np.clip(p_out, 0, None), td.w @ np.clip(-p_out, 0, None)
        rt = (e_out.sum() + ab.sum()) / (sup.sum() + e_in.sum())
        assert o["efficiency_roundtrip"][0] == pytest.approx(rt, rel=1e-10)
        if eff == "lossless":
            assert o["efficiency_roundtrip"][0] == pytest.approx(1.0, abs=1e-3)


def test_low_backdriving_efficiency_shows_in_the_round_trip():
    """Case 1 (ρ = 255.4 everywhere, VA backdriving efficiency 0.225): J1 absorbs about
    five times the energy it drives on the finishing task, so the round trip of its VA path
    is poor, while its driving-energy efficiency (efficiency.joint1) looks excellent; the
    joint's own round trip stays high because the FA carries nearly all of its power."""
    robot = arm3r.robot(3)
    study = Study(robot, "finishing", DesignSpace.grid([1, 255.4], robot.joint_names))
    tab = study.evaluate()
    td = study.task_data()
    p = td.tau[:, 0] * td.dtheta[:, 0]
    drive, absorb = td.w @ np.clip(p, 0, None), td.w @ np.clip(-p, 0, None)
    assert drive == pytest.approx(4.2, abs=0.05) and absorb == pytest.approx(20.6, abs=0.05)
    c1 = tab[(tab[[f"rsf.{j}" for j in robot.joint_names]] == 255.4).all(axis=1)].iloc[0]
    c2 = tab[(tab[[f"rsf.{j}" for j in robot.joint_names]] == 1.0).all(axis=1)].iloc[0]
    assert c1["efficiency.joint1"] > 0.99
    a = (1 / 256.4) ** 2 / ((1 / 256.4) ** 2 + (255.4 / 256.4) ** 2)  # the VA's share
    va = c1["efficiency_roundtrip_va.joint1"]
    assert va == pytest.approx((a * drive + c1["energy_absorbed_va.joint1"])
                               / (c1["energy_supplied_va.joint1"] + a * absorb), rel=1e-12)
    assert va < 0.5 < c2["efficiency_roundtrip_va.joint1"]
    assert c1["efficiency_roundtrip.joint1"] > 0.99


def test_power_flow_round_trip_of_the_va_path_is_its_efficiency():
    """With the power-flow placement an input that loses the same fraction both ways
    returns exactly that fraction over a round trip, (E_d + η E_a) / (E_d / η + E_a) = η:
    the VA path of ρ = 255.4 (Table D.3: 0.225 both ways) shows 0.225, ρ = 1 its 0.995."""
    robot = arm3r.robot(3)
    study = Study(robot, "finishing", DesignSpace.grid([1, 255.4], ["joint1"]),
                  efficiency="power_flow")
    tab = study.evaluate()
    rt = tab["efficiency_roundtrip_va.joint1"].to_numpy()
    assert rt[0] == pytest.approx(0.995, abs=2e-3) and rt[1] == pytest.approx(0.225, abs=2e-3)
    # the dissertation placement scales static loads by the backdriving efficiency both
    # ways: on this task it hides most of that loss (0.41 instead of 0.225)
    d = Study(robot, "finishing", DesignSpace.grid([1, 255.4], ["joint1"])).evaluate()
    assert d["efficiency_roundtrip_va.joint1"].iloc[1] > 0.3

