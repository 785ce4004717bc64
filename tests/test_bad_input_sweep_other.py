"""Bad inputs of the hostile sweep outside the diagnosis: design spaces, studies, the
``pfva study`` joints, a run's columns read without a robot, the trapezoid profile and a URDF
reduction of 0. Each is refused where it is made, naming the argument, the value and what was
expected (or, for a column no channel reads, named in a warning)."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.measure import Measurement, read_measurement, validate, write_measurement
from pfva_dyn.model import Gear, arm3r, load_urdf
from pfva_dyn.simulate.control import trapezoid
from pfva_dyn.studies import DesignSpace, DesignSpaceError, Study
from pfva_dyn.studies.runner import StudyError

J = ("joint1", "joint2")


# -- design spaces: refused where made ---------------------------------------------------------
@pytest.mark.parametrize("make, message", [
    (lambda: DesignSpace(J, values=((1.0, 2.0), ())),
     r"joint 'joint2' has no rsf values.*expected at least one value"),
    (lambda: DesignSpace(J, values=((1.0,),)),
     r"values: 1 lists for 2 joints \['joint1', 'joint2'\]; expected one per joint"),
    (lambda: DesignSpace(J, bounds=((1.0, 5.0),) * 3),
     r"bounds: 3 lists for 2 joints .*; expected one per joint"),
    (lambda: DesignSpace(J, bounds=((5.0, 2.0), (1.0, 3.0))),
     r"joint 'joint1': range \(5\.0, 2\.0\) is empty; expected low < high"),
    (lambda: DesignSpace(J, values=((1.0,), (2.0,)), bounds=((1.0, 2.0), (1.0, 2.0))),
     r"both grid values and bounds; expected one of them"),
    (lambda: DesignSpace(J), r"neither grid values nor bounds; expected one of them"),
    (lambda: DesignSpace(J, values=((1.0, float("nan")), (2.0,))),
     r"joint 'joint1': rsf = nan; expected a finite real number"),
    (lambda: DesignSpace(J, values=((1.0,), ("x",))),
     r"joint 'joint2': rsf = 'x'; expected a finite real number"),
    (lambda: DesignSpace(J, bounds=((1.0, 2.0, 3.0), (1.0, 2.0))),
     r"joint 'joint1': range \[1\.0, 2\.0, 3\.0\]; expected \(low, high\)"),
    (lambda: DesignSpace.grid([1.0, float("inf")], J),
     r"joint 'joint1': rsf = inf; expected a finite real number"),
    (lambda: DesignSpace.ranges([(3.0, 1.0)], J),
     r"joint 'joint1': range \(3\.0, 1\.0\) is empty; expected low < high"),
    (lambda: DesignSpace(("joint1", "joint1"), values=((1.0,), (2.0,))),
     r"joint\(s\) \['joint1'\] appear twice in the design space; expected each joint once"),
])
def test_bad_design_space_is_refused_where_made(make, message):
    with pytest.raises(DesignSpaceError, match=message):
        make()


def test_valid_design_spaces_keep_their_designs():
    s = DesignSpace.grid({"joint1": [1, 24.3], "joint2": [2.0, 3.0, 4.0]})
    assert s.size == 6
    np.testing.assert_array_equal(s.designs()[[0, 1, 5]], [[1, 2], [1, 3], [24.3, 4]])
    r = DesignSpace.ranges([(1.0, 255.4)], J)
    assert r.bounds == ((1.0, 255.4), (1.0, 255.4)) and not r.is_grid
    assert DesignSpace(J, values=((1.0,), (2.0, 3.0))).size == 2


# -- studies: refused naming the argument ------------------------------------------------------
@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(3)


@pytest.mark.parametrize("kw, message", [
    ({"duration": -1}, r"Study: duration = -1; expected > 0"),
    ({"duration": float("nan")}, r"Study: duration = nan; expected a finite real number"),
    ({"chunk_size": 0}, r"Study: chunk_size = 0; expected a whole number >= 1"),
    ({"chunk_size": 2.5}, r"Study: chunk_size = 2\.5; expected a whole number >= 1"),
])
def test_bad_study_options_are_refused_where_made(robot, kw, message):
    with pytest.raises(StudyError, match=message):
        Study(robot, "fourier", DesignSpace.grid([1.0, 24.3], robot.joint_names[:1]), **kw)


@pytest.mark.parametrize("workers", [0, -2, 1.5])
def test_study_run_workers_is_refused_before_any_work(robot, tmp_path, workers):
    st = Study(robot, "fourier", DesignSpace.grid([1.0, 24.3], robot.joint_names[:1]))
    out = tmp_path / "o"
    with pytest.raises(StudyError, match=rf"Study\.run: workers = {re.escape(repr(workers))}; "
                                         r"expected a whole number >= 1"):
        st.run(out, workers=workers, progress=False)
    assert not (out / "manifest.json").exists()


def test_cli_joint_given_twice_says_what_is_expected(tmp_path, capsys):
    rc = main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "1",
               "24.3", "--joints", "joint1", "joint1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert "joint(s) ['joint1'] appear twice" in err and "expected each joint once" in err


# -- measurements --------------------------------------------------------------------------------
def test_measurement_holds_a_broken_run_until_validated(tmp_path):
    """By design the constructor checks shapes only (the reader builds the run before naming the
    bad file line; check=False keeps a broken file to inspect): validate refuses it."""
    t = np.array([0.0, 0.01, 0.01, 0.03])
    m = Measurement(t, {"joint1.q": [0.0, 0.1, 0.2, np.nan]})
    with pytest.raises(ValueError, match=r"'t'|time"):
        validate(m)
    m2 = Measurement(np.arange(4) * 0.01, {"joint1.q": [0.0, 0.1, np.nan, 0.3]})
    with pytest.raises(ValueError, match=r"joint1\.q"):
        validate(m2)


@pytest.mark.parametrize("column", ["elbow.torque", "J2_FA_TAU", "joint1.va.torque"])
def test_read_without_a_robot_names_a_column_no_channel_reads(tmp_path, column):
    t = np.arange(5) * 0.01
    write_measurement(Measurement(t, {"joint1.q": np.zeros(5), column: np.ones(5),
                                      "wrench.tool.fx": np.zeros(5)}), tmp_path / "r.csv")
    with pytest.warns(UserWarning, match=rf"r\.csv: 1 column\(s\) map to no channel of the "
                                         rf"format.*: '{re.escape(column)}' \(channels are t"):
        m = read_measurement(tmp_path / "r.csv")
    np.testing.assert_array_equal(m.columns[column], np.ones(5))   # kept, only named


def test_read_of_format_columns_says_nothing(tmp_path):
    t = np.arange(5) * 0.01
    write_measurement(Measurement(t, {"joint1.q": t, "joint1.va.tau": t, "joint1.fa.sensor": t,
                                      "wrench.tool.mz": t}), tmp_path / "r.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = read_measurement(tmp_path / "r.csv")
    np.testing.assert_array_equal(m.columns["joint1.va.tau"], t)


# -- trapezoid -----------------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    ((1.0, -2.0), r"trapezoid: a_max = -2\.0; expected > 0"),
    ((1.0, 0.0), r"trapezoid: a_max = 0\.0; expected > 0"),
    ((0.0, 2.0), r"trapezoid: v_max = 0\.0; expected nonzero"),
    ((float("nan"), 2.0), r"trapezoid: v_max = nan; expected a finite real number"),
])
def test_bad_trapezoid_is_refused(args, message):
    with pytest.raises(ValueError, match=message):
        trapezoid(*args)


def test_negative_v_max_travels_backwards():
    """v_max is signed (the direction of travel, as documented): -1 mirrors +1."""
    fwd, back = trapezoid(1.0, 2.0), trapezoid(-1.0, 2.0)
    assert back.duration == fwd.duration == 1.5
    for t in (0.2, 0.7, 1.3, 2.0):
        np.testing.assert_allclose(back(t), [-x for x in fwd(t)])
    assert fwd(2.0)[0] == pytest.approx(1.0)   # 2 v^2 / a


# -- URDF: mechanicalReduction 0 -----------------------------------------------------------------
URDF = """<?xml version="1.0"?>
<robot name="one">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="3"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m1"><mechanicalReduction>RED</mechanicalReduction></actuator>
  </transmission>
</robot>
"""


@pytest.mark.parametrize("red, message", [
    ("0", r"reduction = 0 is not a transmission; expected a nonzero ratio"),
    ("nan", r"reduction = nan; expected a finite real number"),
    ("fifty", r"'fifty' is not a number"),
])
def test_unreadable_reduction_names_the_value_and_what_is_expected(tmp_path, red, message):
    p = tmp_path / "one.urdf"
    p.write_text(URDF.replace("RED", red))
    with pytest.warns(UserWarning, match=r"SimpleTransmission \(unreadable: .*" + message
                      + r".*\(j1\)"):
        rob = load_urdf(p, default=Gear(1.0))
    assert rob.transmission.specs["j1"].reduction == 1.0


def test_readable_reduction_is_kept(tmp_path):
    p = tmp_path / "one.urdf"
    p.write_text(URDF.replace("RED", "50"))
    assert load_urdf(p).transmission.specs["j1"].reduction == 50.0
