"""URDFs as ROS packages ship them, on robots the rest of the suite does not use.

Each test is a failure found by using pfva-dyn on robots outside the test set (Kinova,
TALOS's one-arm file, Z1, xArm ...), reduced to a hand-made URDF.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pfva_dyn.measure import Measurement
from pfva_dyn.model import (
    Gear,
    TransmissionError,
    default_pfva,
    load_urdf,
    mesh_package_dirs,
)

_LINK = """<link name="{name}"><inertial><origin xyz="0 0 0.1"/><mass value="1.0"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>{visual}</link>
"""


def _urdf(joints: list[tuple[str, str]], transmissions: str = "", mesh: str = "") -> str:
    """A serial chain: ``joints`` = [(name, type)], links l0..ln, 0.2 m apart along z."""
    vis = (f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>' if mesh else "")
    out = ['<?xml version="1.0"?>\n<robot name="chain">', _LINK.format(name="l0", visual="")]
    for i, (name, kind) in enumerate(joints, 1):
        out.append(_LINK.format(name=f"l{i}", visual=vis))
        lim = ('<limit lower="-3" upper="3" effort="50" velocity="3"/>'
               if kind in ("revolute", "prismatic") else "")
        out.append(f'<joint name="{name}" type="{kind}"><parent link="l{i - 1}"/>'
                   f'<child link="l{i}"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>{lim}'
                   "</joint>")
    out += [transmissions, "</robot>"]
    return "\n".join(out)


def _simple(joint: str, reduction: float) -> str:
    return (f'<transmission name="{joint}_trans"><type>transmission_interface/'
            f'SimpleTransmission</type><joint name="{joint}"><hardwareInterface>'
            'hardware_interface/EffortJointInterface</hardwareInterface></joint>'
            f'<actuator name="{joint}_motor"><mechanicalReduction>{reduction}'
            '</mechanicalReduction></actuator></transmission>')


def test_transmissions_of_fixed_or_absent_joints_are_ignored_with_one_warning(tmp_path):
    # Kinova's URDF keeps SimpleTransmissions on finger joints it made fixed; TALOS's
    # talos_left_arm.urdf keeps the one of arm_left_1_joint, which it does not contain
    text = _urdf([("j1", "revolute"), ("finger", "fixed"), ("j2", "revolute")],
                 _simple("j1", 160) + _simple("finger", 1) + _simple("j2", 100)
                 + _simple("arm_1_joint", 1))
    p = tmp_path / "arm.urdf"
    p.write_text(text)
    with pytest.warns(UserWarning) as rec:
        rob = load_urdf(p, check_meshes=False)
    msgs = [str(w.message) for w in rec]
    assert len([m for m in msgs if "do not move" in m]) == 1
    msg = next(m for m in msgs if "do not move" in m)
    assert "finger (fixed)" in msg and "arm_1_joint (not in the URDF)" in msg
    assert rob.joint_names == ("j1", "j2")
    assert [rob.transmission.specs[j].reduction for j in rob.joint_names] == [160.0, 100.0]
    # a spec the user gives for a joint that does not move is still an error
    with pytest.raises(TransmissionError, match=r"\['finger'\].*its joints are \['j1', 'j2'\]"):
        load_urdf(p, {"j1": Gear(2.0), "j2": Gear(2.0), "finger": Gear(2.0)},
                  check_meshes=False)


def test_package_meshes_found_in_the_ros_layout_and_named_when_missing(tmp_path):
    # ws/src/my_arm/urdf/arm.urdf with package://my_arm/meshes/link.stl: the package is a
    # folder above the URDF; the CLI's mesh check looked in no folder at all
    pkg = tmp_path / "ws" / "src" / "my_arm"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    (pkg / "meshes" / "link.stl").write_text("solid x\nendsolid x\n")
    urdf = pkg / "urdf" / "arm.urdf"
    urdf.write_text(_urdf([("j1", "revolute")], mesh="package://my_arm/meshes/link.stl"))
    assert (tmp_path / "ws" / "src").resolve() in mesh_package_dirs(urdf)
    extra = tmp_path / "extra"
    extra.mkdir()
    assert mesh_package_dirs(urdf, [extra])[0] == extra     # the given folders come first
    rob = load_urdf(urdf, default=default_pfva(), check_meshes=True)   # no error
    rob.check_meshes()                                                  # what view calls
    from pfva_dyn.view.scene import _package_dirs

    assert str((tmp_path / "ws" / "src").resolve()) in _package_dirs(rob)
    urdf.write_text(_urdf([("j1", "revolute")], mesh="package://my_arm/meshes/gone.stl"))
    with pytest.raises(FileNotFoundError, match=r"gone\.stl' of link 'l1' not found "
                                                r"\(looked for \[.*my_arm/meshes/gone\.stl"):
        load_urdf(urdf, default=default_pfva(), check_meshes=True)


def test_view_refuses_a_run_whose_inputs_the_robot_does_not_have(tmp_path):
    # a run simulated with PFVAs, played on the URDF's own (geared) transmissions: the
    # torque and speed bars were silently zero
    from pfva_dyn.cli.view import load_robot
    from pfva_dyn.view.playback import from_measurement

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([("j1", "revolute"), ("j2", "revolute")],
                       _simple("j1", 100) + _simple("j2", 100)))
    t = np.linspace(0.0, 1.0, 11)
    cols = {}
    for j in ("j1", "j2"):
        for r in ("va", "fa"):
            cols[f"{j}.{r}.q"], cols[f"{j}.{r}.dq"] = np.sin(t), np.cos(t)
            cols[f"{j}.{r}.tau"] = 0.1 * t
    meas = Measurement(t, cols)
    geared = load_robot(str(p))
    assert geared.input_names == ("j1.motor", "j2.motor")
    with pytest.raises(ValueError, match=r"j1: the run has va/fa channels, the robot's "
                                         r"input\(s\) are \['j1.motor'\].*--transmissions pfva"):
        from_measurement(meas, geared)
    pf = load_robot(str(p), "pfva")
    assert pf.input_names == ("j1.va", "j2.va", "j1.fa", "j2.fa")
    pb = from_measurement(meas, pf)
    assert np.allclose(pb.speed[:, 0], np.cos(t)) and np.allclose(pb.torque[:, 3], 0.1 * t)


def test_study_without_tool_frame_names_the_cli_option_and_a_frame(tmp_path):
    from pfva_dyn.studies import fourier_task_data

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([("j1", "revolute"), ("j2", "revolute")]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rob = load_urdf(p, default=default_pfva(), check_meshes=False)
    with pytest.raises(ValueError, match=r"--tool-frame FRAME.*'l2'"):
        fourier_task_data(rob, duration=1.0, samples=50)

