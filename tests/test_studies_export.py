"""``pfva study export``: a design's transmission spec that load_urdf, example_robot,
simulation and ``pfva diagnose --transmissions`` use at once, whose partitioned inverse
dynamics equals the study's numbers to 1e-12."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.dynamics import partitioned_inverse_dynamics
from pfva_dyn.dynamics.kinematics import inverse_velocity
from pfva_dyn.model import arm3r, example_robot, load_urdf
from pfva_dyn.studies import design_rsf_of, load_result, study_from_folder


def _pid(robot, td, eff):
    dphi = inverse_velocity(robot, td.dtheta)
    tq = partitioned_inverse_dynamics(robot, inverse_velocity(robot, td.theta
                                                              - robot.transmission.offset),
                                      dphi, inverse_velocity(robot, td.ddtheta),
                                      td.wrenches or None, efficiency=eff)
    return tq, dphi


def _same_as_study(folder, k, robot):
    """The exported robot's partitioned inverse dynamics against the study: every torque
    component (the study's own vectorized torques) and every peak torque, peak power and
    energy column of the results table, to 1e-12."""
    study = study_from_folder(folder, robot)
    td = study.task_data()
    rho = design_rsf_of(folder, k)
    rsf = [rho[j] for j in study.space.joints]
    mine = study.torques(rsf)
    tq, dphi = _pid(robot, td, study.efficiency)
    assert mine.names == tq.names
    scale = np.abs(tq.total).max()
    for c in tq.components:
        np.testing.assert_allclose(getattr(mine, c), getattr(tq, c), rtol=0,
                                   atol=1e-12 * scale, err_msg=c)
    tab = load_result(folder).table
    row = tab[tab["design"] == k].iloc[0]
    p = tq.total * dphi
    checked = 0
    for i, nm in enumerate(tq.names):
        j, r = nm.rsplit(".", 1)
        r = "va" if r == "motor" else r
        for col, ref in ((f"peak_torque_{r}.{j}", np.abs(tq.total[:, i]).max()),
                         (f"peak_power_{r}.{j}", np.abs(p[:, i]).max()),
                         (f"energy_supplied_{r}.{j}", td.w @ np.clip(p[:, i], 0, None)),
                         (f"energy_absorbed_{r}.{j}", td.w @ np.clip(-p[:, i], 0, None))):
            assert row[col] == pytest.approx(ref, rel=1e-12, abs=1e-12 * scale), col
            checked += 1
    assert checked == 4 * len(tq.names)


def test_export_3r_round_trips_to_1e12_and_runs_everywhere(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "1",
                 "24.3", "255.4", "--out", str(out), "--workers", "1", "--no-figures",
                 "--no-progress"]) == 0
    toml = tmp_path / "design.toml"
    capsys.readouterr()
    assert main(["study", "export", str(out), "--design", "13", "--out", str(toml)]) == 0
    so = capsys.readouterr().out
    assert "design 13 (ρ 24.3/24.3/24.3)" in so and str(toml) in so
    assert toml.read_text().startswith("# design 13 (ρ 24.3/24.3/24.3)")
    rob = load_urdf(arm3r.urdf_path(), str(toml), gravity=arm3r.GRAVITY, tool_frame="tool")
    assert rob.transmission.rsf.tolist() == [24.3, 24.3, 24.3]
    _same_as_study(out, 13, rob)
    # simulation, then pfva diagnose --transmissions on what it measured
    from pfva_dyn.diagnose.synthetic import generate
    from pfva_dyn.measure import write_measurement

    meas, _ = generate(rob, [], duration=3.0, dt=2e-3, seed=2)
    run = write_measurement(meas, tmp_path / "run.csv")
    rc = main(["diagnose", "--robot", "arm3r", "--transmissions", str(toml), "--data",
               str(run), "--json", str(tmp_path / "d.json")])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert (tmp_path / "d.json").stat().st_size > 0


def test_export_panda_catalog_design(tmp_path, capsys):
    """A Panda design of a catalog study (two joints varied, extrapolated actuators, the
    other joints keep the robot's spec) through example_robot(name, spec)."""
    out = tmp_path / "p"
    assert main(["study", "rsf", "--robot", "panda", "--task", "fourier", "--samples", "400",
                 "--values", "1", "24.3", "255.4", "--joints", "panda_joint2",
                 "panda_joint6", "--extrapolate", "--out", str(out), "--workers", "1",
                 "--no-figures", "--no-progress"]) == 0
    toml = tmp_path / "panda.toml"
    assert main(["study", "export", str(out), "--design", "5", "--out", str(toml)]) == 0
    rob = example_robot("panda", str(toml))
    assert rob.transmission.rsf[[1, 5]].tolist() == [24.3, 255.4]
    _same_as_study(out, 5, rob)


def test_export_errors(tmp_path, capsys):
    out = tmp_path / "s"
    main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "1", "24.3",
          "--out", str(out), "--workers", "1", "--no-figures", "--no-progress"])
    capsys.readouterr()
    rc = main(["study", "export", str(out), "--design", "99", "--out",
               str(tmp_path / "x.toml")])
    assert rc == 2 and "design 99 is not in" in capsys.readouterr().err
    rc = main(["study", "export", str(tmp_path / "none"), "--design", "1", "--out",
               str(tmp_path / "x.toml")])
    assert rc == 2 and "summary.json" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()
    # a new folder for --out is made
    assert main(["study", "export", str(out), "--design", "1", "--out",
                 str(tmp_path / "new" / "x.toml")]) == 0
    assert (tmp_path / "new" / "x.toml").is_file()
