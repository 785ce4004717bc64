"""An input's inertia (the ``input_inertia`` kind): the rotors a current-based torque carries.

A URDF has the links, not the motors. A torque computed from motor currents includes each
rotor's inertia through its gear (J N² at the joint, often more than a wrist link's); a
link-side torque sensor does not. The library's candidate is the input's acceleration on its
own channel; the fitted change goes into the transmission (``InputSpec.inertia``), which the
saved model carries. Rates over seeds and lengths; the bound (the inertia stays ≥ 0) and the
saved model checked against the fit.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.diagnose.library.modelspec import load_model, save_model
from pfva_dyn.diagnose.selection.bounds import violations
from pfva_dyn.diagnose.selection.merit import figure_of_merit, merit_run
from pfva_dyn.model import TransmissionError
from pfva_dyn.model.effects import Coulomb, InputInertia, model_effect_from_dict

SEEDS = range(4)
SECONDS = (10.0, 20.0)


def _ladder(hidden, seed: int, seconds: float, robot=None):
    robot = robot or resolve_robot("ur5")
    m, _ = generate(robot, hidden, duration=seconds, dt=2e-3, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ident = Identifier(robot, max_rungs=6).fit(prepare(m, robot, held_out=0.3))
        ident.ladder()
    return ident, m


def _inertias(ident) -> dict[str, float]:
    return {fe["joint"]: float(fe["theta"][0]) for fe in ident.fitted_effects()
            if fe["kind"] == "input_inertia"}


@pytest.fixture(scope="module")
def hidden_runs():
    n = resolve_robot("ur5").joint_names
    hidden = [InputInertia(n[3], "motor", 0.15), InputInertia(n[1], "motor", 0.6),
              Coulomb(n[1], "motor", 2.0, 1.6)]
    return {(s, t): _ladder(hidden, s, t)[0] for s in SEEDS for t in SECONDS}


def test_hidden_rotor_inertias_are_named_within_20_percent(hidden_runs) -> None:
    wrist = lift = left_ok = 0
    for ident in hidden_runs.values():
        got = _inertias(ident)
        wrist += abs(got.get("wrist_1_joint", 0.0) - 0.15) <= 0.2 * 0.15
        lift += abs(got.get("shoulder_lift_joint", 0.0) - 0.6) <= 0.2 * 0.6
        # nothing else takes an input inertia
        assert set(got) <= {"wrist_1_joint", "shoulder_lift_joint"}, got
        left_ok += ident.verdict_ == "nothing systematic is left"
    runs = len(hidden_runs)
    assert wrist == runs                 # 8 of 8 here
    assert lift >= runs - 2              # 7 of 8 here (a short run's efficiency stand-in)
    assert left_ok >= runs - 2


def test_clean_runs_take_no_input_inertia() -> None:
    n = resolve_robot("ur5").joint_names
    added = 0
    for s in SEEDS:
        ident, _ = _ladder([Coulomb(n[1], "motor", 2.0, 1.6)], s, 10.0)
        added += bool(_inertias(ident))
    assert added == 0


def test_the_saved_model_carries_the_inertia_and_predicts_as_the_fit(tmp_path) -> None:
    robot = resolve_robot("ur5")
    n = robot.joint_names
    hidden = [InputInertia(n[3], "motor", 0.15), InputInertia(n[1], "motor", 0.6)]
    ident, m = _ladder(hidden, 2, 10.0, robot)
    got = _inertias(ident)
    assert got["wrist_1_joint"] == pytest.approx(0.15, rel=0.05)
    path = save_model(tmp_path / "m.toml", ident.model_)
    loaded = load_model(path, robot)
    assert loaded.robot.transmission.specs["wrist_1_joint"].motor.inertia == pytest.approx(
        got["wrist_1_joint"], rel=1e-12)
    # resolve_robot reads it as the transmission's, like the CLI's --transmissions
    again = resolve_robot("ur5", path)
    assert again.transmission.specs["shoulder_lift_joint"].motor.inertia == pytest.approx(
        got["shoulder_lift_joint"], rel=1e-12)
    mr = merit_run(m, robot, held_out=0.3)
    a = figure_of_merit(ident.model_, mr)["rms_total"]
    b = figure_of_merit(loaded, mr)["rms_total"]
    assert b == pytest.approx(a, rel=1e-9)
    # the model as given (no rotor inertia) is far worse
    assert figure_of_merit(robot, mr)["rms_total"] > 5 * a


def test_the_inertia_stays_non_negative() -> None:
    robot = resolve_robot("ur5")
    tr = robot.transmission
    s = tr.specs["elbow_joint"]
    tr = tr.replace("elbow_joint", motor=replace(s.motor, inertia=0.2))
    # the fit's bound: the model's 0.2 plus the change ≥ 0
    ident = Identifier(robot.with_transmission(tr))
    from pfva_dyn.diagnose.library.kinds import Candidate

    c = Candidate("input_inertia", "elbow_joint", "motor", ["J"], None, "",
                  extra={"nominal": 0.2})
    assert not violations(c, np.array([-0.15]))[0].any()
    fix, why = violations(c, np.array([-0.25]))
    assert fix.all() and "inertia -0.05 kg·m² < 0" in why[0]
    # the effect refuses, naming the joint and the values
    with pytest.raises(TransmissionError, match=r"elbow_joint.motor: delta = -0.25 .*0.2 "
                                                r"below zero"):
        InputInertia("elbow_joint", "motor", -0.25).apply(tr)
    with pytest.raises(TransmissionError, match="unknown joint 'nope'"):
        InputInertia("nope", "motor", 0.1).apply(tr)
    assert InputInertia("elbow_joint", "motor", -0.15).apply(tr).specs[
        "elbow_joint"].motor.inertia == pytest.approx(0.05)
    assert ident.robot is not None
    # written and read as a record
    e = model_effect_from_dict({"kind": "input_inertia", "joint": "elbow_joint",
                                "input": "motor", "delta": 0.3})
    assert e == InputInertia("elbow_joint", "motor", 0.3)
    with pytest.raises(ValueError, match="delta = nan"):
        InputInertia("elbow_joint", "motor", float("nan"))
