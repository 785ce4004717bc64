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



def _stator_urdf() -> str:
    # Unitree Z1: a link and the fixed joint above it are both "gripperStator" (legal URDF:
    # links and joints are separate namespaces); locking any joint went through Pinocchio's
    # frame lookup by name and failed with "Several frames match the filter"
    box = '<visual><geometry><box size="0.05 0.05 0.2"/></geometry></visual>'
    text = _urdf([("j1", "revolute"), ("j2", "revolute")])
    text = text.replace('<link name="l2">', f'<link name="l2">{box}', 1)
    return text.replace("</robot>", '<link name="stator"><inertial><mass value="0.3"/>'
                        '<inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/>'
                        f"</inertial>{box}</link>"
                        '<joint name="stator" type="fixed"><parent link="l2"/>'
                        '<child link="stator"/><origin xyz="0 0 0.1"/></joint></robot>')


def test_lock_a_joint_of_a_urdf_whose_link_and_joint_share_a_name(tmp_path):
    import pinocchio as pin

    from pfva_dyn.model.effects import Payload
    from pfva_dyn.view.scene import _urdf_visuals

    p = tmp_path / "z1like.urdf"
    p.write_text(_stator_urdf())
    rob = load_urdf(p, default=default_pfva(), locked_joints={"j1": 0.4}, check_meshes=False)
    assert rob.joint_names == ("j2",)
    fid = rob.frame_id("stator")
    assert rob.model.frames[fid].type == pin.FrameType.BODY
    assert sum(f.name == "stator" for f in rob.model.frames) == 2     # both names kept
    # the link frame of the locked model sits where the full model puts it at j1 = 0.4
    full = pin.buildModelFromUrdf(str(p))
    fd = full.createData()
    pin.framesForwardKinematics(full, fd, np.array([0.4, 0.3]))
    d = rob.model.createData()
    pin.framesForwardKinematics(rob.model, d, np.array([0.3]))
    ref = [i for i, f in enumerate(full.frames) if f.name == "stator"
           and f.type == pin.FrameType.BODY][0]
    assert np.allclose(d.oMf[fid].translation, fd.oMf[ref].translation, atol=1e-12)
    # a payload on that link, and the drawing: visuals at the locked angle, not at neutral
    from pfva_dyn.model.robot import apply_link_effects

    _, (pl,) = apply_link_effects(rob.model, [Payload("stator", 0.5)])
    assert pl.joint == "j2"
    geom = _urdf_visuals(rob)
    assert geom is not None and geom.ngeoms == 2
    gd = pin.GeometryData(geom)
    pin.updateGeometryPlacements(rob.model, d, geom, gd, np.array([0.3]))
    fg = pin.buildGeomFromUrdf(full, str(p), pin.GeometryType.VISUAL)
    fgd = pin.GeometryData(fg)
    pin.updateGeometryPlacements(full, fd, fg, fgd, np.array([0.4, 0.3]))
    for k in range(2):
        assert np.allclose(gd.oMg[k].homogeneous, fgd.oMg[k].homogeneous, atol=1e-12)


def _chain_run(tmp_path, joints=("j1", "j2")):
    from pfva_dyn.diagnose import generate
    from pfva_dyn.measure import write_measurement

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([(j, "revolute") for j in joints]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rob = load_urdf(p, default=Gear(1.0), check_meshes=False)
    m, _ = generate(rob, duration=3.0, dt=2e-3, seed=0)
    return p, m, write_measurement


def test_diagnose_names_unread_columns_a_foreign_robot_and_a_time_in_ms(tmp_path, capsys):
    from pfva_dyn.cli import main

    p, m, write = _chain_run(tmp_path)
    df = m.to_pandas()
    df.rename(columns={c: c.replace(".tau", ".torque") for c in df.columns}).to_csv(
        tmp_path / "names.csv", index=False)
    assert main(["diagnose", "--robot", str(p), "--data", str(tmp_path / "names.csv")]) == 2
    err = capsys.readouterr().err
    assert "quantity it does not read: ['j1.torque', 'j2.torque']" in err
    other = tmp_path / "other.urdf"
    other.write_text(_urdf([("shoulder", "revolute"), ("elbow", "revolute")]))
    write(m, tmp_path / "run.csv")
    assert main(["diagnose", "--robot", str(other), "--data", str(tmp_path / "run.csv")]) == 2
    err = capsys.readouterr().err
    assert ("the run's columns name joints ['j1', 'j2'], none of which other.urdf has (its "
            "joints are ['shoulder', 'elbow']): is --robot the run's robot?") in err
    df["t"] = df["t"] * 1000.0                      # a logger's milliseconds
    df.to_csv(tmp_path / "ms.csv", index=False)
    main(["diagnose", "--robot", str(p), "--data", str(tmp_path / "ms.csv"), "--ladder", "0",
          "--kinds", "viscous"])
    err = capsys.readouterr().err
    assert "the median time step of --data" in err and "Hz), slow for a robot log" in err
    assert " is 2.0" in err


def test_invalid_limits_are_named_and_mimic_joints_announced(tmp_path):
    text = _urdf([("j1", "revolute"), ("lift", "prismatic"), ("f", "revolute"),
                  ("f_mimic", "revolute")])
    bad = text.replace('<limit lower="-3" upper="3" effort="50" velocity="3"/></joint>\n'
                       '<link name="l3">', '<limit lower="0" upper="0.4" velocity="0.5"/>'
                       '</joint>\n<link name="l3">', 1)
    assert bad != text
    p = tmp_path / "bad.urdf"
    p.write_text(bad)
    # urdfdom only prints why; Pinocchio said "does not contain a valid URDF model"
    with pytest.raises(ValueError, match=r"not a valid URDF: joint 'lift' \(prismatic\): "
                                         r"<limit> has no effort attribute"):
        load_urdf(p, default=default_pfva(), check_meshes=False)
    p.write_text(text.replace('<child link="l4"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>',
                          '<child link="l4"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>'
                          '<mimic joint="f" multiplier="-1"/>'))
    with pytest.warns(UserWarning, match=r"modelled as independent joints .*: f_mimic "
                                         r"\(mimics f\); lock them"):
        rob = load_urdf(p, default=default_pfva(), check_meshes=False)
    assert rob.n == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error")                      # locked: nothing to announce
        assert load_urdf(p, default=default_pfva(), check_meshes=False,
                         locked_joints=["f_mimic"]).n == 3


def test_spec_cli_default_for_joints_without_transmission(tmp_path, capsys):
    from pfva_dyn.cli import main

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([("j1", "revolute"), ("j2", "revolute")], _simple("j1", 50)))
    assert main(["spec", "--urdf", str(p)]) == 2
    assert "on the command line: --default direct" in capsys.readouterr().err
    out = tmp_path / "arm.toml"
    assert main(["spec", "--urdf", str(p), "--default", "pfva", "--to-toml", str(out)]) == 0
    rob = load_urdf(p, out, check_meshes=False)
    assert rob.transmission.specs["j1"].reduction == 50.0
    assert rob.input_names == ("j1.motor", "j2.va", "j2.fa")
    assert main(["spec", "--urdf", str(p), "--default", "direct"]) == 0
    assert "j2: Gear(N=1)" in capsys.readouterr().out


def test_view_plays_a_design_of_a_fourier_study_on_any_arm(tmp_path):
    # `pfva view --study DIR --design K` only knew the 3R finishing task: every study of
    # another arm (fourier task, or a trajectory file) was "cannot be played back"
    from pfva_dyn.cli import main
    from pfva_dyn.cli.view import load_robot
    from pfva_dyn.studies import DesignSpace, Study
    from pfva_dyn.view.study import design_robot, design_task_playback

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([("j1", "revolute"), ("j2", "revolute")]))
    out = tmp_path / "study"
    assert main(["study", "rsf", "--robot", str(p), "--tool-frame", "l2", "--task", "fourier",
                 "--samples", "200", "--duration", "4", "--values", "1", "24.3",
                 "--design-torque", "20", "20", "--out", str(out), "--no-figures",
                 "--no-progress", "--workers", "1"]) == 0
    html = tmp_path / "d3.html"
    assert main(["view", "--study", str(out), "--robot", str(p), "--design", "3",
                 "--html", str(html)]) == 0
    assert html.stat().st_size > 10_000
    robot = load_robot(str(p))
    design = design_robot(out, 3, robot)
    pb = design_task_playback(out, design, robot)
    assert pb.theta.shape == (200, 2) and pb.tool_frame == "l2"
    # the torques drawn are the study's own partitioned torques of that design
    import pandas as pd

    row = pd.read_parquet(out / "results.parquet").set_index("design").loc[3]
    rsf = [row["rsf.j1"], row["rsf.j2"]]
    rob_tf = load_urdf(p, default=default_pfva(), check_meshes=False, tool_frame="l2")
    st = Study(rob_tf, "fourier", DesignSpace.grid([1, 24.3], ["j1", "j2"]), samples=200,
               duration=4.0, design_torque=[20.0, 20.0])
    ref = st.torques(rsf).total
    assert np.abs(pb.torque - ref).max() < 1e-9 * max(1.0, np.abs(ref).max())


def test_view_holds_joints_without_data_and_draws_joint_side_logs(tmp_path, capsys):
    # a one-arm run of a two-arm robot (Baxter): the view asked for every joint's angle; and a
    # conventional arm's J.q/J.tau log drew no torque bars (only J.motor.tau was read)
    from pfva_dyn.cli import main
    from pfva_dyn.cli.view import load_robot
    from pfva_dyn.view.playback import from_measurement

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([("j1", "revolute"), ("j2", "revolute"), ("j3", "revolute")],
                       _simple("j1", 10) + _simple("j2", 10) + _simple("j3", 10)))
    t = np.linspace(0.0, 2.0, 201)
    cols = {"j1.q": 0.5 * np.sin(t), "j1.tau": 3.0 * np.cos(t),
            "j2.q": 0.2 * t, "j2.tau": np.full_like(t, -2.0)}
    from pfva_dyn.measure import write_measurement

    write_measurement(Measurement(t, cols), tmp_path / "run.csv")
    html = tmp_path / "run.html"
    assert main(["view", "--robot", str(p), "--run", str(tmp_path / "run.csv"),
                 "--html", str(html)]) == 0
    assert html.is_file()
    out = capsys.readouterr().out
    assert "held 1 joint(s) the run has no angle for at neutral" in out and ": j3" in out
    assert main(["view", "--robot", str(p), "--run", str(tmp_path / "run.csv"), "--lock",
                 "j3=0.7", "--html", str(html)]) == 0
    assert "held" not in capsys.readouterr().out            # locked on request
    assert main(["view", "--robot", str(p), "--lock", "j3=deg", "--html", str(html)]) == 2
    assert "--lock 'j3=deg': VALUE 'deg' is not a number" in capsys.readouterr().err
    rob = load_robot(str(p), locked={"j3": 0.7})
    assert rob.joint_names == ("j1", "j2")
    pb = from_measurement(Measurement(t, cols), rob)
    # motor torque = g τ_J with g = 1/10 (lossless); motor speed = θ̇ / g
    assert np.allclose(pb.torque[:, 0], 0.3 * np.cos(t)) and np.allclose(pb.torque[:, 1], -0.2)
    assert np.allclose(pb.speed[1:-1, 1], 2.0, rtol=1e-9)
    assert np.allclose(pb.speed[50, 0], 5.0 * np.cos(t[50]), rtol=1e-3)
    # the same log on PFVA joints cannot be split into VA and FA torques: named
    with pytest.raises(ValueError, match=r"j1: the run has joint-side tau channels.*"
                                         r"--transmissions direct"):
        from_measurement(Measurement(t, cols), load_robot(str(p), "pfva", locked={"j3": None}))
    assert load_robot(str(p), "direct").transmission.specs["j1"].reduction == 1.0


def test_example_robot_by_path_is_named_after_its_urdf():
    from pfva_dyn.model import example_robot

    rob = example_robot("kinova_description/robots/kinova.urdf")
    assert rob.name == "kinova" and rob.n == 6          # reports said the whole path
    assert example_robot("ur5").name == "ur5"


def test_cli_warnings_are_one_line_and_fixed_mimic_joints_are_not_announced(tmp_path, capsys):
    # TALOS's gripper has fixed joints with a <mimic> tag: they do not move, nothing to say;
    # the CLI printed Python warnings with a pfva-dyn source line under each
    from pfva_dyn.cli import main

    text = _urdf([("j1", "revolute"), ("pin", "fixed")], _simple("j1", 5) + _simple("gone", 1))
    text = text.replace('<child link="l2"/>', '<child link="l2"/><mimic joint="j1"/>')
    p = tmp_path / "arm.urdf"
    p.write_text(text)
    assert main(["spec", "--urdf", str(p)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["pfva spec: warning: arm.urdf: ignoring the <transmission> element(s) of "
                   "joint(s) that do not move: gone (not in the URDF)"]


def test_view_plays_a_mixed_pfva_and_gear_run(tmp_path):
    # joint angles of PFVA joints from their VA/FA angles, geared joints from J.q: the view
    # asked for every input's angle (j1.motor.q) to rebuild a PFVA joint's angle
    from pfva_dyn.view.playback import from_measurement

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([("j1", "revolute"), ("j2", "revolute")]))
    rob = load_urdf(p, {"j1": Gear(10.0), "j2": default_pfva()}, check_meshes=False)
    tr = rob.transmission
    t = np.linspace(0.0, 1.0, 101)
    cols = {"j1.q": 0.3 * t, "j1.tau": np.ones_like(t), "j2.va.q": np.sin(t),
            "j2.fa.q": np.cos(t), "j2.va.tau": 0.1 * t, "j2.fa.tau": 0.2 * t}
    pb = from_measurement(Measurement(t, cols), rob)
    k_va, k_fa = tr.input_names.index("j2.va"), tr.input_names.index("j2.fa")
    expect = tr.G[1, k_va] * np.sin(t) + tr.G[1, k_fa] * np.cos(t) + tr.offset[1]
    assert np.allclose(pb.theta[:, 1], expect) and np.allclose(pb.theta[:, 0], 0.3 * t)
    assert np.allclose(pb.torque[:, 0], 0.1)                  # g τ_J of the 1:10 gear


def test_result_plot_shows_the_energy_balance_of_a_loaded_run(tmp_path, monkeypatch):
    # a constant JointLoad on a continuous joint does work: E_k + E_p climbs while the energy
    # watchdog reports no error; the plot showed ΔE alone ("energy change"), which read as drift
    import matplotlib.figure

    from pfva_dyn.simulate import JointLoad, Simulation

    p = tmp_path / "yaw.urdf"
    p.write_text(_urdf([("yaw", "continuous"), ("j2", "revolute")]).replace(
        '<axis xyz="0 1 0"/></joint>', '<axis xyz="0 0 1"/></joint>', 1))
    rob = load_urdf(p, default=default_pfva(), check_meshes=False)
    res = Simulation(rob, environment=[JointLoad("yaw", 0.5)]).run(
        0.5, integrator="rk4", dt=1e-3, progress=False)
    figs = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda self, *a, **k: (figs.append(self), real(self, *a, **k))[1])
    res.plot(tmp_path / "run.png")
    ax = figs[0].axes[-1]
    lines = {ln.get_label(): ln.get_ydata() for ln in ax.get_lines()}
    assert ax.get_ylabel() == "energy [J]"
    assert list(lines) == ["Δ(E_k + E_p)", "input work", "environment work", "dissipated"]
    assert lines["environment work"][-1] > 0.01            # the load's work, J
    assert np.allclose(lines["Δ(E_k + E_p)"], lines["environment work"], atol=1e-4)


def test_cli_key_errors_are_printed_without_repr_quotes(tmp_path, capsys):
    from pfva_dyn.cli import main

    p = tmp_path / "arm.urdf"
    p.write_text(_urdf([("j1", "revolute"), ("j2", "revolute")]))
    assert main(["view", "--robot", str(p), "--lock", "j9", "--html",
                 str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pfva view: error: {p}: joint 'j9' to lock is not in the model")


@pytest.mark.parametrize("name,n,tool", [("ur3", 6, "tool0"), ("ur10", 6, "tool0"),
                                         ("xarm7", 7, "link_eef"), ("z1", 6, "gripperStator")])
def test_more_example_robots_by_name(name, n, tool):
    """The arms of example-robot-data beyond ur5 and panda by name (their grippers locked),
    with a tool frame; the CLI takes the same names."""
    from pfva_dyn.cli.diagnose import load_robot
    from pfva_dyn.dynamics import inverse_dynamics
    from pfva_dyn.model import EXAMPLE_ROBOTS, example_robot

    assert name in EXAMPLE_ROBOTS
    rob = example_robot(name)
    assert rob.n == n and rob.tool_frame == tool
    assert rob.model.frames[rob.frame_id(tool)].name == tool
    assert load_robot(name, "pfva").robot.n == n
    q = np.zeros((1, rob.transmission.G.shape[1]))
    assert np.all(np.isfinite(inverse_dynamics(rob, q, q, q)))
