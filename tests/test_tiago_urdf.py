"""Real robots as they come: example-robot-data's TIAGo URDF, unedited, end to end.

The run is generated on the TIAGo arm and torso (the rest of the robot locked at neutral,
as a user's log would leave it): the wrist joints are logged with angles but no torque, the
other joints (wheels, head, the Hey5 hand) are absent, and arm_2 has a hidden Coulomb
friction. ``pfva diagnose --robot tiago.urdf --data run.csv`` must find it.
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings

import numpy as np
import pinocchio as pin
import pytest

from pfva_dyn.cli import main
from pfva_dyn.diagnose import generate, predict_baseline, prepare
from pfva_dyn.measure import Measurement, write_measurement
from pfva_dyn.model import (
    Gear,
    InputSpec,
    example_robot,
    example_robot_data_dir,
    load_urdf,
    urdf_joints,
)
from pfva_dyn.model.effects import Coulomb
from pfva_dyn.model.spec import read_urdf_transmissions

TIAGO = example_robot_data_dir() / "robots/tiago_description/robots/tiago.urdf"
MOVING = ["torso_lift_joint"] + [f"arm_{i}_joint" for i in range(1, 8)]
WRIST = ["arm_6_joint", "arm_7_joint"]
DIRECT = Gear(1.0, InputSpec(inertia=0.0))


def _arm_robot():
    lock = {j[0]: None for j in urdf_joints(TIAGO) if j[0] not in MOVING}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_urdf(TIAGO, locked_joints=lock, check_meshes=False, default=DIRECT)


@pytest.fixture(scope="module")
def tiago_run(tmp_path_factory):
    rob = _arm_robot()
    m, _ = generate(rob, [Coulomb("arm_2_joint", "motor", 1.5, 1.5)], duration=20.0,
                    dt=2e-3, seed=3)
    cols = {k: v for k, v in m.columns.items() if k not in [f"{j}.tau" for j in WRIST]}
    d = tmp_path_factory.mktemp("tiago")
    path = write_measurement(Measurement(m.t, cols, m.meta), d / "run.csv")
    return path


def test_ros_transmissions_read_as_they_come():
    unmod: dict[str, list[str]] = {}
    specs, _ = read_urdf_transmissions(TIAGO, unmodelled=unmod)
    assert isinstance(specs["arm_1_joint"], Gear) and specs["arm_1_joint"].reduction == 1.0
    assert isinstance(specs["torso_lift_joint"], Gear)
    assert unmod["transmission_interface/DifferentialTransmission"] == WRIST
    hey5 = unmod["tiago_transmissions/Hey5Reducer"]
    assert len(hey5) == 33 and "hand_thumb_abd_joint" in hey5
    assert isinstance(specs["hand_thumb_joint"], Gear)    # the hand's SimpleTransmission
    assert not set(WRIST) & set(specs)


def test_vendor_elements_never_crash(tmp_path):
    body = (TIAGO.read_text().replace("</robot>", "")
            + "<transmission name='a'><type>acme/Harmonic</type></transmission>"
            "<transmission name='b'><type>transmission_interface/SimpleTransmission</type>"
            "<joint name='hand_index_flex_1_joint'/><joint name='hand_index_flex_2_joint'/>"
            "</transmission>"
            "<transmission name='c'><type>transmission_interface/SimpleTransmission</type>"
            "<actuator name='m'><mechanicalReduction>fast</mechanicalReduction></actuator>"
            "<joint name='hand_index_abd_joint'/></transmission>"
            "<transmission name='d'><type>transmission_interface/SimpleTransmission</type>"
            "<actuator name='m'><mechanicalReduction>7</mechanicalReduction></actuator>"
            "<joint name='arm_1_joint'/></transmission><vendor_tag x='1'/></robot>")
    f = tmp_path / "odd.urdf"
    f.write_text(body)
    unmod: dict[str, list[str]] = {}
    specs, _ = read_urdf_transmissions(f, unmodelled=unmod)
    assert specs["arm_1_joint"].reduction == 1.0          # the first transmission counts
    unreadable = [k for k in unmod if k.startswith("transmission_interface/SimpleTransmission "
                                                   "(unreadable: ")]
    assert len(unreadable) == 1 and "fast" in unreadable[0], list(unmod)   # says why
    assert "hand_index_abd_joint" in unmod[unreadable[0]]
    assert "hand_index_flex_2_joint" in unmod["transmission_interface/SimpleTransmission "
                                              "with 2 joints"]
    assert not any("Harmonic" in k for k in unmod)        # no joint named: nothing to report
    with pytest.warns(UserWarning, match="not modelled: .*DifferentialTransmission") as rec:
        rob = load_urdf(f, locked_joints=[j[0] for j in urdf_joints(f)
                                          if j[0] not in MOVING], check_meshes=False,
                        default=DIRECT)
    assert len([w for w in rec if "not modelled" in str(w.message)]) == 1
    assert rob.transmission.specs["arm_6_joint"] == DIRECT


def test_ros_gear_reduction_and_joint_side():
    text = TIAGO.read_text().replace(
        "<actuator name=\"arm_2_motor\">\n      <mechanicalReduction>1.0",
        "<actuator name=\"arm_2_motor\">\n      <mechanicalReduction>100.0")
    specs, _ = read_urdf_transmissions(TIAGO, text=text)
    assert specs["arm_2_joint"].reduction == 100.0
    assert specs["arm_1_joint"].reduction == 1.0


def test_locking_at_a_value_equals_the_full_model():
    """A joint locked at 0.7 rad: the reduced model's torques are the full model's."""
    ur = example_robot("ur5", default=DIRECT)
    urdf = ur.urdf_path
    rob = load_urdf(urdf, locked_joints={"elbow_joint": 0.7}, check_meshes=False,
                    default=DIRECT)
    full = pin.buildModelFromUrdf(str(urdf))
    rng = np.random.default_rng(0)
    q, v, a = (rng.normal(size=rob.n) for _ in range(3))
    keep = [full.idx_qs[full.getJointId(j)] for j in rob.joint_names]
    qf, vf, af = np.zeros(full.nq), np.zeros(full.nv), np.zeros(full.nv)
    qf[keep], vf[keep], af[keep] = q, v, a
    qf[full.idx_qs[full.getJointId("elbow_joint")]] = 0.7
    tf = pin.rnea(full, full.createData(), qf, vf, af)[keep]
    tr = pin.rnea(rob.model, rob.model.createData(), q, v, a)
    np.testing.assert_allclose(tr, tf, rtol=1e-10, atol=1e-10)
    assert "elbow_joint" not in rob.joint_names


def test_continuous_joint_is_an_unbounded_revolute(tmp_path):
    """A continuous joint (Pinocchio: cos/sin coordinates) is modelled with one angle; the
    dynamics are the same."""
    ur = example_robot("ur5", default=DIRECT)
    text = ur.urdf_path.read_text()
    text = text.replace('name="elbow_joint" type="revolute"', 'name="elbow_joint" '
                        'type="continuous"')
    f = tmp_path / "ur5c.urdf"
    f.write_text(text)
    orig = pin.buildModelFromUrdf(str(f))
    assert orig.nq == orig.nv + 1
    rob = load_urdf(f, check_meshes=False, default=DIRECT)
    assert rob.n == 6 and not np.isfinite(rob.model.upperPositionLimit[2])
    assert ("elbow_joint", "continuous", 1, 1) in urdf_joints(f)
    rng = np.random.default_rng(1)
    q, v, a = (rng.normal(size=6) * 2 for _ in range(3))
    qo = np.concatenate([q[:2], [np.cos(q[2]), np.sin(q[2])], q[3:]])
    np.testing.assert_allclose(pin.rnea(rob.model, rob.model.createData(), q, v, a),
                               pin.rnea(orig, orig.createData(), qo, v, a), atol=1e-10)


@pytest.mark.filterwarnings("ignore:tiago.urdf")
def test_continuous_joint_locked_at_an_angle():
    rob = load_urdf(TIAGO, locked_joints={j[0]: (0.3 if j[1] == "continuous" else None)
                                          for j in urdf_joints(TIAGO) if j[0] not in MOVING},
                    check_meshes=False, default=DIRECT)
    assert rob.n == len(MOVING)
    with pytest.raises(KeyError, match="'nope' to lock is not in the model"):
        load_urdf(TIAGO, locked_joints={"nope": None}, check_meshes=False, default=DIRECT)


def test_kinematic_joints_drive_the_model():
    """Noise-free run: with the wrist as kinematic joints the measured channels are matched
    exactly; freezing the wrist at its median instead leaves a clear residual."""
    rob = _arm_robot()
    m, _ = generate(rob, [], duration=6.0, dt=2e-3, seed=5, torque_noise=0.0,
                    torque_noise_abs=0.0, jitter=0.0, record_velocity=True,
                    encoder_counts=2**40)
    m = Measurement(m.t, {k: v for k, v in m.columns.items()
                          if k not in [f"{j}.tau" for j in WRIST]}, m.meta)
    run = prepare(m, rob, kinematic=WRIST, filter_torque=False)
    assert run.channels == tuple(f"{j}.tau" for j in MOVING if j not in WRIST)
    assert run.cmap.units[0] == "N" and set(run.cmap.units[1:]) == {"N·m"}
    r = run.tau_fit - run.on_grid(predict_baseline(rob, run))
    assert np.sqrt(np.mean(r**2)) < 1e-2 * np.sqrt(np.mean(run.tau_fit[:, 1:] ** 2))
    frozen = m.with_columns({f"{j}.q": np.full(len(m), np.median(m.channel(f"{j}.q")))
                             for j in WRIST} | {f"{j}.dq": np.zeros(len(m)) for j in WRIST})
    run2 = prepare(frozen, rob, kinematic=WRIST, filter_torque=False)
    r2 = run2.tau_fit - run2.on_grid(predict_baseline(rob, run2))
    assert np.sqrt(np.mean(r2**2)) > 20 * np.sqrt(np.mean(r**2))
    with pytest.raises(KeyError, match=r"have angles but no torque: pass kinematic="):
        prepare(m, rob)


def test_tiago_end_to_end(tiago_run, tmp_path, capsys):
    before = hashlib.sha256(TIAGO.read_bytes()).hexdigest()
    out = tmp_path / "out.json"
    rc = main(["diagnose", "--robot", str(TIAGO), "--data", str(tiago_run), "--ladder", "3",
               "--json", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert hashlib.sha256(TIAGO.read_bytes()).hexdigest() == before   # no hand edits
    rep = json.loads(out.read_text())
    # what was done with the robot, one line each
    assert "kinematic joints" in cap.out and "arm_6_joint, arm_7_joint" in cap.out
    assert "locked 40 joint(s)" in cap.out and "hand_index_abd_joint" in cap.out
    locked = rep["setup"]["locked"]
    assert len(locked) == 40 and {"wheel_left_joint", "head_2_joint"} <= set(locked)
    assert not set(MOVING) & set(locked)
    warn = [ln for ln in cap.err.splitlines() if "not modelled" in ln]
    assert len(warn) == 1 and "DifferentialTransmission (arm_6_joint, arm_7_joint)" in warn[0]
    assert rep["setup"]["kinematic"] == WRIST
    assert rep["channels"] == [f"{j}.tau" for j in MOVING if j not in WRIST]
    assert rep["channel_units"]["torso_lift_joint.tau"] == "N"
    # forces and torques are not added into one RMS
    rms = rep["baseline"]["rms"]
    assert rep["baseline"]["rms_by_unit"]["N"] == pytest.approx(rms["torso_lift_joint.tau"])
    nm = [v for k, v in rms.items() if k != "torso_lift_joint.tau"]
    assert rep["baseline"]["rms_by_unit"]["N·m"] == pytest.approx(np.sqrt(np.mean(
        np.square(nm))))
    assert re.search(r"baseline held-out RMS [\d.]+ N, [\d.]+ N·m", cap.out)
    assert re.search(r"final held-out RMS [\d.]+ N, [\d.]+ N·m", cap.out)
    # the hidden friction is found first, with its value
    first = rep["ladder"][1]
    assert first["added"] == "coulomb@arm_2_joint.joint"
    assert (first["kind"], first["joint"], first["input"]) == ("coulomb", "arm_2_joint", "joint")
    assert rep["candidates"][0]["key"] == first["added"]     # one naming in every output
    fc = next(f for f in rep["fitted"] if f["key"] == first["added"])["params"]
    assert fc["fc_pos"]["value"] == pytest.approx(1.5, rel=0.05)
    assert fc["fc_neg"]["value"] == pytest.approx(1.5, rel=0.05)
    assert first["rms_total_heldout"] < 0.15 * rep["ladder"][0]["rms_total_heldout"]


def test_lock_option_and_median(tiago_run, tmp_path, capsys):
    """--lock J=VALUE, and --lock J without a value at the run's median angle."""
    rc = main(["diagnose", "--robot", str(TIAGO), "--data", str(tiago_run), "--ladder", "0",
               "--lock", "arm_7_joint", "--lock", "head_1_joint=0.2", "--kinds", "viscous",
               "--json", str(tmp_path / "o.json")])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    rep = json.loads((tmp_path / "o.json").read_text())
    from pfva_dyn.measure import read_measurement

    med = float(np.median(read_measurement(tiago_run).channel("arm_7_joint.q")))
    assert rep["setup"]["locked"]["arm_7_joint"] == pytest.approx(med)
    assert rep["setup"]["lock_reason"]["arm_7_joint"] == "median of the run"
    assert rep["setup"]["locked"]["head_1_joint"] == 0.2
    assert rep["setup"]["kinematic"] == ["arm_6_joint"]
    assert main(["diagnose", "--robot", str(TIAGO), "--data", str(tiago_run),
                 "--lock", "arm_9_joint"]) == 2
    assert "--lock names joint(s) ['arm_9_joint']" in capsys.readouterr().err
