"""Bad inputs found by a hostile sweep on robots and files the rest of the suite does not use
(issue 27, its last point): a ROS-style description with a fixed base joint, a continuous and a
prismatic joint and a SimpleTransmission; column maps; outputs behind a symbolic link; the
options of the simulation, the dynamics and the identifier. Each is refused naming what, the
value and what was expected, or accepted with a warning that says what is doubted."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.model import Gear, load_urdf

SCARA = """<?xml version="1.0"?>
<robot name="scara">
  <link name="world"/>
  <joint name="base_joint" type="fixed"><parent link="world"/><child link="base"/></joint>
  <link name="base"><inertial><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="3"/></joint>
  <link name="upper"><inertial><origin xyz="0.15 0 0"/><mass value="1.5"/>
    <inertia ixx="UPPER_IXX" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="elbow" type="continuous"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="4"/></joint>
  <link name="fore"><inertial><origin xyz="0.1 0 0"/><mass value="0.8"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/></inertial></link>
  <joint name="lift" type="prismatic"><parent link="fore"/><child link="quill"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 0 1"/>
    <limit lower="LIFT_LOWER" upper="0.1" effort="LIFT_EFFORT" velocity="0.5"/></joint>
  <link name="quill"><inertial><mass value="QUILL_MASS"/>
    <inertia ixx="QUILL_I" ixy="0" ixz="0" iyy="QUILL_I" iyz="0" izz="QUILL_I"/></inertial></link>
  <transmission name="shoulder_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_motor"><mechanicalReduction>REDUCTION</mechanicalReduction>
    </actuator></transmission>
</robot>
"""
GOOD = {"UPPER_IXX": "0.004", "LIFT_LOWER": "-0.1", "LIFT_EFFORT": "100", "QUILL_MASS": "0.3",
        "QUILL_I": "0.001", "REDUCTION": "50"}


def _scara(tmp_path: Path, text: str | None = None, **edits: str) -> Path:
    s = SCARA if text is None else text
    for k, v in {**GOOD, **edits}.items():
        s = s.replace(k, v)
    p = tmp_path / "scara.urdf"
    p.write_text(s)
    return p


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return rc, cap.out, cap.err


# -- robot descriptions --------------------------------------------------------------------------
BAD_URDFS = {
    "lift limits reversed": ({"LIFT_LOWER": "0.5"},
                             r"joint 'lift': <limit lower='0.5' upper='0.1'>; expected lower <= "
                             "upper"),
    "negative effort": ({"LIFT_EFFORT": "-100"},
                        r"joint 'lift': <limit effort='-100'> is negative; expected effort >= 0"),
    "joint named twice": ({"name=\"lift\"": "name=\"elbow\""},
                          r"joint name\(s\) \['elbow'\] appear more than once; expected each "
                          "joint named once"),
}


@pytest.mark.parametrize("case", list(BAD_URDFS))
def test_bad_urdf_refused_naming_joint_value_expected(case, tmp_path, capsys):
    edits, why = BAD_URDFS[case]
    text = SCARA
    for k, v in edits.items():
        if not k.isupper():
            text = text.replace(k, v, 1)
    p = _scara(tmp_path, text, **{k: v for k, v in edits.items() if k.isupper()})
    with pytest.raises(ValueError, match=why):
        load_urdf(p, default=Gear(1.0))
    rc, _, err = _cli(capsys, "spec", "--urdf", p, "--default", "direct")
    assert rc == 2 and re.search(why, err) and str(p) in err


def test_urdf_without_a_moving_joint_refused(tmp_path):
    p = tmp_path / "static.urdf"
    p.write_text('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
                 '<parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(ValueError, match=r"static\.urdf' has no moving joint; expected at "
                                         "least one revolute, continuous or prismatic joint"):
        load_urdf(p, default=Gear(1.0))


def test_lopsided_inertia_warned_planar_idealization_not(tmp_path):
    """ixx = 5 > iyy + izz: positive definite, but no rigid body has it (a typo in a vendor
    file); a planar model's links (only izz, like the 3R arm's) are an idealization."""
    with pytest.warns(UserWarning, match=r"link\(s\) 'upper' \(principal moments 0\.02, 0\.02, "
                                         r"5\) \[kg·m²\] has a principal moment larger than the "
                                         "sum of the other two"):
        load_urdf(_scara(tmp_path, UPPER_IXX="5.0"), default=Gear(1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from pfva_dyn.model import arm3r
        arm3r.robot(case=3)


def test_massless_tip_warned_and_forward_dynamics_refuses(tmp_path):
    """A massless link behind a direct-drive prismatic joint: the mass matrix is singular;
    forward dynamics returned NaN without a word."""
    from pfva_dyn.dynamics import forward_dynamics, inverse_dynamics

    p = _scara(tmp_path, QUILL_MASS="0", QUILL_I="0")
    with pytest.warns(UserWarning, match=r"mass matrix is singular at the neutral position "
                                         r"\(input\(s\) lift\.motor move no inertia"):
        rob = load_urdf(p, default=Gear(1.0))
    z = np.zeros(3)
    assert np.all(np.isfinite(inverse_dynamics(rob, z, z, z)))      # still fine
    with pytest.raises(ValueError, match=r"accelerations of scara \(.*lift\.motor.*\) are not "
                                         r"finite .* mass matrix is singular"):
        forward_dynamics(rob, z, z, z)


@pytest.mark.parametrize("edits, why", [
    ({"QUILL_MASS": "1e15"}, r"link 'quill' has a mass of 1e\+15 kg: beyond any robot"),
    ({"xyz=\"0.3 0 0\"": "xyz=\"1e300 0 0\""},
     r"joint 'elbow' is 1e\+300 m from its parent: beyond any robot"),
])
def test_absurd_masses_and_lengths_warned(edits, why, tmp_path):
    text = SCARA
    for k, v in edits.items():
        text = text.replace(k, v, 1) if not k.isupper() else text
    p = _scara(tmp_path, text, **{k: v for k, v in edits.items() if k.isupper()})
    with pytest.warns(UserWarning, match=why):
        load_urdf(p, default=Gear(1.0))


def test_absurd_gravity_warned_and_unknown_tool_frame_lists_frames(tmp_path):
    p = _scara(tmp_path)
    with pytest.warns(UserWarning, match=r"gravity = \[0\.0, 0\.0, 1e\+30\]: 1e\+30 m/s\^2, "
                                         "beyond any planet"):
        load_urdf(p, default=Gear(1.0), gravity=[0, 0, 1e30])
    with pytest.raises(KeyError, match=r"tool_frame 'nose' is not a frame of the model; "
                                       r"expected one of its \d+ link frames, e\.g\. .*'quill'"):
        load_urdf(p, default=Gear(1.0), tool_frame="nose")


def test_simple_transmission_of_zero_reduction_is_not_direct_drive(tmp_path):
    """mechanicalReduction 0 was read as 1 (a falsy 0) without a word."""
    with pytest.warns(UserWarning, match=r"SimpleTransmission \(unreadable: Gear: reduction = 0 .*"
                      r"expected a nonzero ratio.*\(shoulder\)"):
        rob = load_urdf(_scara(tmp_path, REDUCTION="0"), default=Gear(1.0))
    assert rob.transmission.specs["shoulder"].reduction == 1.0   # joint side, and said so
    rob = load_urdf(_scara(tmp_path, REDUCTION="-50"), default=Gear(1.0))   # reverses: valid
    assert rob.transmission.specs["shoulder"].reduction == -50.0


@pytest.mark.parametrize("kw, why", [
    ({"locked_joints": {"lift": 3.0}},
     r"lock value of joint 'lift' = 3\.0 is outside its limits; expected a value in "
     r"\[-0\.1, 0\.1\]"),
    ({"check_meshes": "sometimes"}, r"check_meshes = 'sometimes'; expected True or 'raise'"),
    ({"package_dirs": ["/nonexistent/pkgs"]},
     r"package_dirs: '/nonexistent/pkgs' is not a folder; expected folders"),
])
def test_load_urdf_options_named(kw, why, tmp_path):
    with pytest.raises((ValueError, FileNotFoundError), match=why):
        load_urdf(_scara(tmp_path), default=Gear(1.0), **kw)
    rob = load_urdf(_scara(tmp_path), default=Gear(1.0), locked_joints={"lift": 0.05})
    assert rob.joint_names == ("shoulder", "elbow")


def test_cli_lock_outside_the_limits(tmp_path, capsys):
    p = _scara(tmp_path)
    rc, _, err = _cli(capsys, "spec", "--urdf", p, "--default", "direct")
    assert rc == 0
    from pfva_dyn.diagnose import generate
    from pfva_dyn.measure import write_measurement
    from pfva_dyn.model import resolve_robot

    m, _ = generate(resolve_robot(str(p)), duration=1.0, dt=0.01)
    run = write_measurement(m, tmp_path / "run.csv")
    rc, _, err = _cli(capsys, "diagnose", "--robot", p, "--data", run, "--lock", "lift=5",
                      "--ladder", "0")
    assert rc == 2 and "lock value of joint 'lift' = 5.0 is outside its limits" in err


# -- measured runs and column maps -----------------------------------------------------------------
@pytest.fixture(scope="module")
def scara_run(tmp_path_factory):
    from pfva_dyn.diagnose import generate
    from pfva_dyn.model import resolve_robot
    from pfva_dyn.model.effects import Coulomb

    d = tmp_path_factory.mktemp("scara")
    p = _scara(d)
    m, _ = generate(resolve_robot(str(p)), [Coulomb("elbow", "motor", 0.3, 0.3)], duration=3.0,
                    dt=4e-3, seed=11)
    return p, m.to_pandas()


@pytest.mark.parametrize("entry, why", [
    ('{ source = "elbow.torque", scale = 0 }',
     r"columns\.elbow\.tau\.scale = 0\.0; expected a finite, nonzero factor"),
    ('{ source = "elbow.torque", scale = nan }',
     r"columns\.elbow\.tau\.scale = nan; expected a finite, nonzero factor"),
    ('{ source = "elbow.torque", offset = inf }',
     r"columns\.elbow\.tau\.offset = inf; expected a finite number"),
])
def test_column_map_scale_zero_or_not_finite_refused(entry, why, scara_run, tmp_path, capsys):
    """scale = 0 zeroed the torque channel without a word; scale = nan made every value NaN
    and the error blamed the file."""
    urdf, df = scara_run
    df.rename(columns={"elbow.tau": "elbow.torque"}).to_csv(tmp_path / "r.csv", index=False)
    mp = tmp_path / "map.toml"
    mp.write_text(f'keep_unmapped = true\n[columns]\n"elbow.tau" = {entry}\n')
    rc, _, err = _cli(capsys, "diagnose", "--robot", urdf, "--data", tmp_path / "r.csv", "--map",
                      mp, "--ladder", "0")
    assert rc == 2 and re.search(why, err)


@pytest.mark.parametrize("key, why", [
    ('delimiter = ";;"', r"delimiter = ';;'; expected one character"),
    ("skip_rows = -1", r"skip_rows = -1; expected a whole number >= 0"),
    ('header = "no"', r"header = 'no'; expected true or false"),
])
def test_column_map_layout_keys_checked(key, why):
    from pfva_dyn.measure import MeasurementError, load_column_map

    with pytest.raises(MeasurementError, match=why):
        load_column_map({"columns": {"j.q": "a"}, **dict([_toml_pair(key)])})


def _toml_pair(line: str) -> tuple[str, object]:
    import tomllib

    return next(iter(tomllib.loads(line).items()))


@pytest.mark.parametrize("edit, why", [
    ({"shoulder.tau": 0.0}, r"shoulder\.tau is 0 in every sample: a dead or unplugged sensor"),
    ({"elbow.q": 0.25}, r"elbow\.q is 0\.25 in every sample: the joint does not move"),
])
def test_constant_channel_warned(edit, why, scara_run, tmp_path, capsys):
    urdf, df = scara_run
    df.assign(**edit).to_csv(tmp_path / "r.csv", index=False)
    rc, _, err = _cli(capsys, "diagnose", "--robot", urdf, "--data", tmp_path / "r.csv",
                      "--ladder", "0", "--kinds", "viscous")
    assert re.search(r"warning: .*" + why, err)


def test_view_of_another_robots_run_named(scara_run, tmp_path, capsys):
    """A run with no angle of any joint of the robot: was numpy's 'need at least one array to
    stack'."""
    urdf, df = scara_run
    df.rename(columns=lambda c: c.replace("shoulder", "j1").replace("elbow", "j2")
              .replace("lift", "j3")).to_csv(tmp_path / "other.csv", index=False)
    rc, _, err = _cli(capsys, "view", "--robot", urdf, "--run", tmp_path / "other.csv",
                      "--primitive", "--html", tmp_path / "v.html")
    assert rc == 2 and "no angle of any joint of scara (shoulder, elbow, lift)" in err
    assert "j1.q" in err and not (tmp_path / "v.html").exists()


# -- outputs behind a symbolic link ---------------------------------------------------------------
def test_atomic_write_through_a_link(scara_run, tmp_path):
    """A link to a device (/dev/full) was replaced by a regular file without a word; a link to
    a file lost its link."""
    from pfva_dyn.measure import Measurement, write_measurement

    m = Measurement(np.linspace(0, 1, 5), {"j.q": np.zeros(5), "j.tau": np.ones(5)})
    dev = tmp_path / "full.csv"
    dev.symlink_to("/dev/full")
    with pytest.raises(OSError, match=rf"cannot write '{re.escape(str(dev))}' \(a link to "
                                      r"'/dev/full'\): it is not a regular file"):
        write_measurement(m, dev)
    assert dev.is_symlink()
    real_file = tmp_path / "data" / "run.csv"
    real_file.parent.mkdir()
    real_file.write_text("old")
    link = tmp_path / "run.csv"
    link.symlink_to(real_file)
    write_measurement(m, link)
    assert link.is_symlink() and real_file.read_text().startswith("t,")


# -- simulation, dynamics, identification options ------------------------------------------------
@pytest.fixture(scope="module")
def scara_robot(tmp_path_factory):
    from pfva_dyn.model import resolve_robot

    return resolve_robot(str(_scara(tmp_path_factory.mktemp("r"))), "pfva")


@pytest.mark.parametrize("kw, why", [
    ({"integrator": "adaptive", "rtol": -1.0}, r"rtol = -1\.0; expected > 0"),
    ({"integrator": "adaptive", "atol": float("nan")}, r"atol = nan; expected a finite"),
    ({"integrator": "adaptive", "max_evals": 0}, r"max_evals = 0; expected a whole number >= 1"),
    ({"integrator": "adaptive", "max_step": 0.0}, r"max_step = 0\.0; expected > 0"),
    ({"max_speed": -5.0}, r"max_speed = -5\.0; expected > 0"),
])
def test_simulation_run_options_refused_before_work(kw, why, scara_robot):
    """rtol = -1 hung the adaptive integrator (> 60 s); max_evals = 0 'stalled'."""
    from pfva_dyn.simulate import Simulation

    with pytest.raises(ValueError, match=why):
        Simulation(scara_robot).run(0.1, **kw)


def test_simulation_controller_must_be_callable(scara_robot):
    from pfva_dyn.simulate import Simulation

    with pytest.raises(TypeError, match=r"controller = 'pid'; expected a callable"):
        Simulation(scara_robot, "pid")


def test_forward_dynamics_smooth_checked(scara_robot):
    from pfva_dyn.dynamics import forward_dynamics

    z = np.zeros(scara_robot.m)
    with pytest.raises(ValueError, match=r"forward_dynamics: smooth = -1\.0; expected > 0"):
        forward_dynamics(scara_robot, z, z, z, smooth=-1.0)


@pytest.mark.parametrize("kw, why", [
    ({"alpha": 2.0}, r"Identifier: alpha = 2\.0; expected a value in \(0, 0\.5\]"),
    ({"max_rungs": -1}, r"Identifier: max_rungs = -1; expected a whole number >= 0"),
    ({"min_improvement": float("nan")}, r"Identifier: min_improvement = nan; expected a finite"),
    ({"parsimony": -1.0}, r"Identifier: parsimony = -1\.0; expected >= 0"),
    ({"cond_limit": 0.0}, r"Identifier: cond_limit = 0\.0; expected a value in \(1, inf\)"),
    ({"efficiency": "sometimes"}, r"Identifier: efficiency = 'sometimes'; expected one of"),
])
def test_identifier_options_refused_where_made(kw, why, scara_robot):
    from pfva_dyn.diagnose import Identifier

    with pytest.raises(ValueError, match=why):
        Identifier(scara_robot, **kw)


def test_identifier_fit_refuses_another_robots_run(scara_run):
    """Was 'phi has shape (T, 3); expected (3,) or (T, 2)' from deep inside the baseline."""
    from pfva_dyn.diagnose import Identifier, prepare
    from pfva_dyn.measure import Measurement
    from pfva_dyn.model import resolve_robot

    urdf, df = scara_run
    m = Measurement(df["t"].to_numpy(), {c: df[c].to_numpy() for c in df.columns if c != "t"})
    run = prepare(m, resolve_robot(str(urdf)), held_out=0.3)
    other = resolve_robot(str(urdf), locked={"lift": None})
    with pytest.raises(ValueError, match=r"Identifier\.fit: the run was prepared for another "
                                         r"robot .* expected a run of scara \(2 inputs"):
        Identifier(other).fit(run)


# -- command-line options -------------------------------------------------------------------------
def test_study_seed_negative_named(capsys, tmp_path):
    rc, _, err = _cli(capsys, "study", "rsf", "--robot", "arm3r", "--task", "fourier",
                      "--values", "1", "24", "--seed", "-1", "--out", tmp_path / "s")
    assert rc == 2 and "--seed = -1; expected a whole number >= 0" in err


@pytest.mark.parametrize("kinds", ["", " ", ",,"])
def test_diagnose_empty_kinds_refused(kinds, capsys, tmp_path):
    """--kinds '' meant every kind without a word."""
    (tmp_path / "x.csv").write_text("t,joint1.q\n0,0\n")
    rc, _, err = _cli(capsys, "diagnose", "--robot", "arm3r", "--data", tmp_path / "x.csv",
                      "--kinds", kinds)
    assert rc == 2 and f"--kinds {kinds!r} names no kind; expected comma-separated kinds" in err


def test_held_out_leaving_almost_nothing_to_fit_refused(scara_run, tmp_path, capsys):
    """--held-out 0.999 fitted the model on 1 grid sample and reported a verdict."""
    urdf, df = scara_run
    df.to_csv(tmp_path / "r.csv", index=False)
    rc, _, err = _cli(capsys, "diagnose", "--robot", urdf, "--data", tmp_path / "r.csv",
                      "--held-out", "0.999", "--ladder", "0", "--kinds", "viscous")
    assert rc == 2 and re.search(r"the run leaves 1 fitting-grid sample\(s\) to fit .*held_out "
                                 r"= 0\.999\); expected at least 10 to fit", err)


def test_study_resume_of_nothing_says_so(capsys, tmp_path):
    """--resume on a folder without a study started one without a word."""
    rc, _, err = _cli(capsys, "study", "rsf", "--robot", "arm3r", "--task", "fourier",
                      "--samples", "40", "--duration", "2", "--values", "1", "24", "--workers",
                      "1", "--no-figures", "--no-progress", "--resume", "--out", tmp_path / "s")
    assert rc == 0 and "--resume: " in err and "holds no study yet" in err


def test_floating_joint_mid_chain_named(tmp_path):
    """The singular-mass check ran before the 1-DOF check: a floating joint was numpy's
    matmul error."""
    p = _scara(tmp_path, SCARA.replace('type="continuous"', 'type="floating"'))
    with pytest.raises(Exception, match=r"joints \['elbow'\] have nq != nv"):
        load_urdf(p, default=Gear(1.0))


def test_measurement_column_of_another_length_says_what_is_expected():
    from pfva_dyn.measure import Measurement, MeasurementError

    with pytest.raises(MeasurementError, match=r"column 'elbow\.q' has shape \(49,\), time 't' "
                                               r"has shape \(50,\); expected shape \(50,\)"):
        Measurement(np.linspace(0, 1, 50), {"elbow.q": np.zeros(49)})
