"""RSF study tasks from files, user catalogs on the CLI, the progress bar."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfva_dyn.cli import main
from pfva_dyn.measure import Measurement, write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.studies import (
    DesignSpace,
    Study,
    andantex_catalog,
    file_task_data,
    finishing_task_data,
    joint_task_data,
    pareto_mask,
)
from pfva_dyn.studies.runner import Progress


@pytest.fixture(scope="module")
def finishing():
    return finishing_task_data(arm3r.robot(3))


def test_trajectory_file_task_equals_the_arrays(tmp_path, finishing):
    """A measurement-format file with joint angles, velocities, accelerations and a wrench
    gives the same task data as the arrays themselves."""
    robot = arm3r.robot(3)
    td = finishing
    cols = {}
    for k, j in enumerate(robot.joint_names):
        cols[f"{j}.q"] = td.theta[:, k]
        cols[f"{j}.dq"] = td.dtheta[:, k]
        cols[f"{j}.ddq"] = td.ddtheta[:, k]
    w = td.wrenches["tool"]
    for k, a in enumerate(("fx", "fy", "fz", "mx", "my", "mz")):
        cols[f"wrench.tool.{a}"] = w[:, k]
    t = np.arange(len(td.t)) * 0.01                     # exactly uniform
    path = write_measurement(Measurement.from_arrays(t, cols), tmp_path / "run.parquet")
    ft = file_task_data(robot, path)
    ref = joint_task_data(robot, t, td.theta, td.dtheta, td.ddtheta, {"tool": w}, frame="tool")
    for a in ("tau_inertial", "tau_coriolis", "tau_gravity", "tau_load", "M_dtheta", "response",
              "design_torque", "jacobian_ref"):
        np.testing.assert_array_equal(getattr(ft, a), getattr(ref, a), err_msg=a)
    np.testing.assert_allclose(ft.tau_load, td.tau_load, rtol=0, atol=1e-12)
    # a study on the file: the rows equal the in-memory task's
    space = DesignSpace.grid([1.0, 255.4], robot.joint_names)
    a = Study(robot, str(path), space).evaluate()
    b = Study(robot, ref, space).evaluate()
    pd.testing.assert_frame_equal(a, b)


def test_trajectory_file_without_angles_is_refused(tmp_path):
    robot = arm3r.robot(3)
    t = np.linspace(0, 1, 50)
    path = write_measurement(Measurement.from_arrays(t, {"joint1.q": np.sin(t)}),
                             tmp_path / "bad.csv")
    with pytest.raises(ValueError, match="lacks joint angles"):
        file_task_data(robot, path)


def test_cli_user_catalog_and_joints_held_fixed(tmp_path, capsys):
    cat = andantex_catalog().save(tmp_path / "andantex.toml")
    out = tmp_path / "o"
    rc = main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "3.7",
               "24.27", "66.85", "--joints", "joint2", "joint3", "--catalog", str(cat),
               "--out", str(out), "--workers", "1", "--no-figures"])
    err = capsys.readouterr().err
    assert rc == 0, err
    tab = pd.read_parquet(out / "results.parquet")
    assert len(tab) == 9
    assert (tab["rsf.joint1"] == 255.4).all()             # held at the robot's spec
    # joint 2 at rho = 24.27 uses Table 5.1: VA backdriving 0.55, FA 0.98
    r = tab[(tab["rsf.joint2"] == 24.27)].iloc[0]
    assert r["sensitivity.joint2"] == pytest.approx(24.27 * 0.98 / 0.55, rel=1e-12)
    assert r["sensitivity.joint1"] == pytest.approx(255.4 * 0.997 / 0.225, rel=1e-12)
    rc = main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "1",
               "--joints", "joint2", "--catalog", str(cat), "--out", str(tmp_path / "p")])
    assert rc == 2
    assert "rsf = 1 is outside the catalog 'andantex' range [3.7, 66.85]" in \
        capsys.readouterr().err


def test_progress_bar_lines():
    s = io.StringIO()
    p = Progress(4, 1, stream=s, every=0.0)
    p.update()
    p.update()
    p.update()
    lines = s.getvalue().splitlines()
    assert lines[0].startswith("study: [") and "2/4 chunks" in lines[0] and "s left" in lines[0]
    assert "4/4 chunks" in lines[-1] and "~0.0 s left" in lines[-1]
    quiet = io.StringIO()
    Progress(3, stream=quiet, enabled=False).update()
    assert quiet.getvalue() == ""


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 60), st.integers(1, 4), st.integers(0, 2**31 - 1))
def test_pareto_mask_property(D, k, seed):
    """Front rows are dominated by no row; every other row is dominated by a front row."""
    rng = np.random.default_rng(seed)
    v = rng.integers(0, 5, size=(D, k)).astype(float)      # ties and duplicates on purpose
    senses = [("min", "max")[i % 2] for i in range(k)]
    mask = pareto_mask(v, senses)
    F = v * np.where(np.array(senses) == "max", -1.0, 1.0)
    dom = np.all(F[None] <= F[:, None], axis=2) & np.any(F[None] < F[:, None], axis=2)
    # dom[i, j]: row j dominates row i
    assert mask.any()
    assert not dom[mask].any()
    assert all(dom[i, mask].any() for i in np.flatnonzero(~mask))


def test_scheduler_spec_errors():
    from pfva_dyn.studies.runner import StudyError, open_executor

    for bad in ("local:0", "local:x", "myhost:8786"):
        with pytest.raises(StudyError, match="expected local:N"):
            open_executor(bad)
