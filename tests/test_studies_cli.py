"""``pfva study rsf``: the output contract, bad input refused before any work, and the
optimizer's Pareto set against the 27-design grid."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pfva_dyn.cli import main
from pfva_dyn.model import arm3r
from pfva_dyn.studies import DesignSpace, DesignSpaceError, Study, dominates_or_matches, optimize


@pytest.fixture
def no_work(monkeypatch):
    """Any task computation fails the test: errors must come before the work."""
    import pfva_dyn.studies.study as S

    def boom(*a, **k):
        raise AssertionError("the study started working before rejecting its input")

    for name in ("finishing_task_data", "fourier_task_data", "file_task_data"):
        monkeypatch.setattr(S, name, boom)


def _cli(capsys, *args):
    rc = main(["study", "rsf", *args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_cli_contract(tmp_path, capsys):
    out = tmp_path / "s"
    rc, so, se = _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--values", "1",
                      "24.3", "255.4", "--out", str(out), "--workers", "1", "--design", "13")
    assert rc == 0, se
    tab = pd.read_parquet(out / "results.parquet")
    assert len(tab) == 27
    assert [c for c in tab.columns if c.startswith("rsf.")] == [f"rsf.{j}" for j in arm3r.JOINTS]
    assert tab["pareto"].dtype == bool
    for c in ("fa_share", "grsf_min", "grsf_max", "coupling_max", "efficiency_mean",
              "peak_torque_va", "peak_torque_fa", "peak_power_va", "peak_power_fa", "pvke_fa",
              "futile_power", "fa_share.joint1", "sensitivity.joint1"):
        assert c in tab.columns
    s = json.loads((out / "summary.json").read_text())
    for k in ("designs", "objectives", "pareto", "best", "wall_s", "chunks"):
        assert k in s
    assert s["designs"] == 27 and s["pareto"] == list(np.flatnonzero(tab["pareto"]))
    assert {o["name"] for o in s["objectives"]} >= {"fa_share", "futile_power"}
    assert all(o["sense"] in ("min", "max") for o in s["objectives"])
    assert s["best"]["fa_share"]["rsf"] == {j: 255.4 for j in arm3r.JOINTS}
    for f in ("pareto_matrix.png", "pareto_parallel.png", "torques_best.png",
              "torques_design-13.png", "rsf_profiles.png", "main_effects.png"):
        assert (out / f).stat().st_size > 5000
    # every CLI line names the design by number and rho
    assert ("best fa_share: 0.999117 at design 26 (ρ 255.4/255.4/255.4): joint1 255.4, "
            "joint2 255.4, joint3 255.4") in so
    assert tab["feasible"].all() and s["feasible"] == 27 and s["constraints"] == []
    assert s["best"]["fa_share"]["design"] == 26
    # wall_s covers the whole command, its phases add up to it; progress in every phase
    ph = s["phases"]
    assert set(ph) == {"startup", "setup", "executor", "task", "evaluate", "pareto", "write",
                       "figures"}
    assert s["wall_s"] >= sum(ph.values()) > 0.9 * s["wall_s"]
    for phase in ("study: 27 designs", "study: [", "pareto: [", "write: [", "figures: 6/6"):
        assert phase in se, phase
    assert s["source"] == {"robot": "arm3r", "transmissions": None, "tool_frame": None}


def test_cli_optimizer_keeps_every_design(tmp_path, capsys):
    out = tmp_path / "o"
    rc, so, se = _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--range", "1",
                      "255.4", "--generations", "5", "--pop-size", "12", "--out", str(out),
                      "--no-figures")
    assert rc == 0, se
    tab = pd.read_parquet(out / "results.parquet")
    s = json.loads((out / "summary.json").read_text())
    assert len(tab) == 60 == s["designs"] and s["optimizer"]["seed"] == 0
    assert 0 < tab["pareto"].sum() < 60 and s["pareto"] == np.flatnonzero(tab["pareto"]).tolist()
    assert "nsga-ii: [########################] 5/5 generations" in se


def test_cli_figures_of_a_finished_study(tmp_path, capsys):
    out = tmp_path / "f"
    _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--values", "1", "255.4",
         "--out", str(out), "--workers", "1", "--no-figures")
    rc = main(["study", "figures", str(out), "--design", "5", "2"])
    so = capsys.readouterr().out
    assert rc == 0
    for f in ("torques_design-5.png", "torques_design-2.png", "pareto_parallel.png"):
        assert f"wrote {out / f}" in so and (out / f).stat().st_size > 5000
    rc = main(["study", "figures", str(out), "--design", "8"])
    assert rc == 2 and "--design 8 is not in the study" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--joints", "joint9"], "unknown joint(s) ['joint9']"),
    (["--values", "1", "300"], "rsf = 300 is outside the catalog 'default' range [1, 255.4]"),
    (["--values", "0.5"], "has |rsf| < 1"),
    (["--joints", "joint1", "joint1"], "appear twice"),
])
def test_cli_bad_design_space(tmp_path, capsys, no_work, args, message):
    base = {"--values": ["1", "24.3"], "--joints": None}
    argv = ["--robot", "arm3r", "--task", "finishing", "--out", str(tmp_path / "o")]
    k = args[0]
    base[k] = args[1:]
    for key, v in base.items():
        if v:
            argv += [key, *v]
    rc, _, err = _cli(capsys, *argv)
    assert rc == 2 and message in err, err
    assert not (tmp_path / "o" / "manifest.json").exists()


def test_empty_space_is_refused(capsys):
    with pytest.raises(DesignSpaceError, match="empty"):
        DesignSpace.grid([], arm3r.JOINTS)
    with pytest.raises(DesignSpaceError, match="empty"):
        DesignSpace.grid([1.0], [])
    with pytest.raises(SystemExit):
        main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values",
              "--out", "x"])
    assert "expected at least one argument" in capsys.readouterr().err


def test_cli_extrapolation_is_opt_in(tmp_path, capsys, no_work):
    rc, _, err = _cli(capsys, "--robot", "panda", "--task", "fourier", "--values", "1", "255.4",
                      "--out", str(tmp_path / "o"))
    assert rc == 2
    assert "joint 'panda_joint5': the VA design torque 0.0468 N m" in err
    assert "--extrapolate" in err


def test_cli_finishing_task_needs_the_3r_arm(tmp_path, capsys, no_work):
    rc, _, err = _cli(capsys, "--robot", "panda", "--task", "finishing", "--values", "1",
                      "--out", str(tmp_path / "o"))
    assert rc == 2 and "the finishing task is the planar 3R arm's" in err
    assert not (tmp_path / "o").exists()


def test_cli_options_that_would_be_ignored(tmp_path, capsys, no_work):
    base = ["--robot", "arm3r", "--task", "finishing", "--out", str(tmp_path / "o")]
    for extra, msg in ((["--values", "1", "--duration", "5"], "--duration sets the length"),
                       (["--values", "1", "--workers", "2", "--scheduler", "local:1"],
                        "--workers sizes the local process pool"),
                       (["--range", "1", "10", "--resume"], "--resume applies to grid studies")):
        rc, _, err = _cli(capsys, *base, *extra)
        assert rc == 2 and msg in err, err


def test_finishing_task_samples():
    robot = arm3r.robot(3)
    s = Study(robot, "finishing", DesignSpace.grid([255.4], robot.joint_names), samples=1002)
    td = s.task_data()
    assert len(td.t) == 1002
    # the 40 s step of case 1 J1 on the coarser grid is still the published one within 2 %
    row = s.evaluate().iloc[0]
    assert row["fa_response.joint1"] == pytest.approx(6.294, rel=0.02)


def test_cli_unwritable_output(tmp_path, capsys, no_work):
    f = tmp_path / "file"
    f.write_text("x")
    rc, _, err = _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--values", "1",
                      "--out", str(f / "sub"))
    assert rc == 2 and f"--out '{f / 'sub'}': '{f}' is not a folder" in err


def test_cli_unreachable_scheduler(tmp_path, capsys, no_work):
    rc, _, err = _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--values", "1",
                      "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9",
                      "--timeout", "1")
    assert rc == 2 and "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9' within 1 s" in err
    assert not (tmp_path / "o").exists()
    rc, _, err = _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--values", "1",
                      "--out", str(tmp_path / "o"), "--scheduler", "host:1")
    assert rc == 2 and "expected local:N or a Dask scheduler address" in err


def test_cli_bad_task_and_catalog(tmp_path, capsys, no_work):
    rc, _, err = _cli(capsys, "--robot", "arm3r", "--task", "nosuch.csv", "--values", "1",
                      "--out", str(tmp_path / "o"))
    assert rc == 2 and "neither one of ('finishing', 'fourier')" in err
    rc, _, err = _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--values", "1",
                      "--out", str(tmp_path / "o"), "--catalog", str(tmp_path / "none.csv"))
    assert rc == 2 and "catalog file" in err and "not found" in err


def test_optimizer_front_dominates_or_matches_the_grid_front():
    robot = arm3r.robot(3)
    grid = Study(robot, "finishing", DesignSpace.grid([1, 24.3, 255.4], robot.joint_names))
    gtab = grid.run(None, progress=False).table
    cont = Study(robot, grid.task_data(), DesignSpace.ranges([(1, 255.4)], robot.joint_names))
    res = optimize(cont, pop_size=30, generations=25, seed=2, initial=grid.space.designs())
    cols = list(cont.pareto)
    senses = ["max", "min", "min", "max"]
    gfront = gtab[gtab["pareto"]][cols].to_numpy()
    opt = res.pareto[cols].to_numpy()
    assert dominates_or_matches(opt, gfront, senses, rtol=1e-12).all()
    # and it finds designs the grid does not have that no grid design dominates
    new = ~dominates_or_matches(gtab[cols].to_numpy(), opt, senses, rtol=0)
    assert new.sum() >= 10
    assert res.summary["optimizer"]["evaluated"] == 30 * 25 == len(res.table)
    assert res.table["design"].tolist() == list(range(750))
    # every evaluated design is kept, the dominated ones flagged off the front
    assert 0 < res.table["pareto"].sum() < 750
    assert res.summary["pareto"] == np.flatnonzero(res.table["pareto"]).tolist()


def test_missing_optimizer_is_one_line(tmp_path, monkeypatch, capsys):
    """Without pymoo, continuous ranges are refused in one line naming the install."""
    import sys

    for name in [m for m in sys.modules if m == "pymoo" or m.startswith("pymoo.")]:
        monkeypatch.delitem(sys.modules, name)          # forget what earlier tests imported
    monkeypatch.setitem(sys.modules, "pymoo", None)     # import pymoo... → ImportError
    from pfva_dyn.cli import main

    rc = main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--range", "1",
               "255.4", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "pymoo" in err[0] and "pip install" in err[0]


def test_cli_design_outside_the_study_is_refused_before_any_work(tmp_path, capsys, no_work):
    rc, so, se = _cli(capsys, "--robot", "arm3r", "--task", "finishing", "--values", "1",
                      "24.3", "--out", str(tmp_path / "o"), "--design", "8")
    assert rc == 2 and "--design 8: the study will have designs 0..7" in se
    assert not (tmp_path / "o").exists()
