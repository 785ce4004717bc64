"""Constraints: the front of a constrained study holds only feasible designs and is the
front of the feasible designs; removing the constraint gives back the unconstrained front;
the binding constraint and its margin per design; rated input torques; bad constraints
refused before any work."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pfva_dyn.cli import main
from pfva_dyn.model import arm3r
from pfva_dyn.studies import (
    FLAGS,
    Constraint,
    DesignSpace,
    Study,
    StudyError,
    evaluate_constraints,
    optimize,
    pareto_mask,
)

VALUES = [1.0, 3.7, 24.3, 66.85, 255.4]
PARETO = ["fa_share", "peak_torque_fa", "coupling_max", "efficiency_mean"]
SENSES = ["max", "min", "min", "max"]
CONS = ["motor_inertia<=0.06", "efficiency_roundtrip.joint1>=0.9", "peak_torque_fa.joint1<=40"]


def _study(constraints=(), **kw):
    robot = arm3r.robot(3)
    return Study(robot, "finishing", DesignSpace.grid(VALUES, robot.joint_names),
                 chunk_size=16, constraints=constraints, **kw)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cons")
    free = _study().run(d / "free", workers=2, progress=False)
    cons = _study(CONS).run(d / "cons", workers=2, progress=False)
    return d, free, cons


def test_constrained_front_is_the_front_of_the_feasible_designs(runs):
    _, free, cons = runs
    tab = cons.table
    feas = ((tab["motor_inertia"] <= 0.06) & (tab["efficiency_roundtrip.joint1"] >= 0.9)
            & (tab["peak_torque_fa.joint1"] <= 40)).to_numpy()
    assert np.array_equal(tab["feasible"].to_numpy(), feas)
    assert 10 < feas.sum() < 115                         # the constraints bite
    assert tab.loc[tab["pareto"], "feasible"].all()
    ref = np.zeros(len(tab), bool)
    ref[feas] = pareto_mask(tab.loc[feas, PARETO].to_numpy(), SENSES)
    assert np.array_equal(tab["pareto"].to_numpy(), ref)
    assert cons.summary["pareto"] == np.flatnonzero(ref).tolist()
    assert cons.summary["feasible"] == feas.sum() and cons.summary["constraints"] == CONS
    # the front differs from the unconstrained one, whose designs are not all feasible
    assert not np.array_equal(ref, free.table["pareto"].to_numpy())
    assert not feas[free.table["pareto"].to_numpy()].all()
    # best per objective among the feasible designs
    b = cons.summary["best"]["fa_share"]
    assert b["value"] == tab.loc[feas, "fa_share"].max() and feas[b["row"]]
    # numbers unchanged by the constraints
    cols = [c for c in free.table.columns if c not in FLAGS]
    pd.testing.assert_frame_equal(tab[cols], free.table[cols])


def test_binding_constraint_and_margin(runs):
    _, _, cons = runs
    tab = cons.table
    m = np.stack([(0.06 - tab["motor_inertia"]) / 0.06,
                  (tab["efficiency_roundtrip.joint1"] - 0.9) / 0.9,
                  (40 - tab["peak_torque_fa.joint1"]) / 40], axis=1)
    k = np.argmin(m, axis=1)
    np.testing.assert_allclose(tab["margin"], m[np.arange(len(m)), k], rtol=1e-15)
    assert tab["binding"].tolist() == [CONS[i] for i in k]
    assert (tab["feasible"] == (tab["margin"] >= 0)).all()
    assert len(set(k)) == 3                              # each constraint binds somewhere
    assert cons.summary["binding"] == {c: int((k == i).sum()) for i, c in enumerate(CONS)}


def test_removing_the_constraints_gives_back_the_unconstrained_front(runs):
    """The same folder resumed without constraints (they are not in the fingerprint: no
    chunk is recomputed) and a fresh unconstrained study: the same front, row for row."""
    d, free, _ = runs
    back = _study().run(d / "cons", resume=True, progress=False)
    assert back.summary["run"]["chunks_computed"] == []
    assert back.table["pareto"].tolist() == free.table["pareto"].tolist()
    assert back.summary["pareto"] == free.summary["pareto"]
    assert back.table["feasible"].all() and "binding" not in back.table
    assert back.summary["best"] == free.summary["best"]
    # and in memory: a constraint no design violates leaves the front as it is
    loose = _study(["motor_inertia<=1e9"]).run(None, progress=False)
    assert loose.table["pareto"].tolist() == free.table["pareto"].tolist()


def test_rated_input_torques():
    # design torques at the task's peak joint torques (150/100/40 N m would cover every
    # design): the designs' own inertia and efficiencies then decide
    peak = np.abs(_study().task_data().tau).max(0)
    s = _study(["peak_torque<=rated"], design_torque=0.996 * peak, extrapolate=True)
    res = s.run(None, progress=False)
    tab = res.table
    ok = np.ones(len(tab), bool)
    for j in arm3r.JOINTS:
        for r in ("va", "fa"):
            ok &= tab[f"peak_torque_{r}.{j}"] <= tab[f"design_torque_{r}.{j}"]
    assert np.array_equal(tab["feasible"].to_numpy(), ok.to_numpy())
    assert 0 < ok.sum() < len(tab)
    assert set(tab.loc[~ok, "binding"]) <= {f"peak_torque_{r}.{j}<=rated" for j in arm3r.JOINTS
                                            for r in ("va", "fa")}
    # the same flags from Python on the table afterwards
    again = evaluate_constraints(tab, [Constraint("peak_torque", "max", "rated")])
    assert again["feasible"].tolist() == tab["feasible"].tolist()


def test_constrained_optimizer_front_is_feasible():
    robot = arm3r.robot(3)
    cont = Study(robot, "finishing", DesignSpace.ranges([(1, 255.4)], robot.joint_names),
                 constraints=["motor_inertia<=0.05"])
    res = optimize(cont, pop_size=20, generations=8)
    tab = res.table
    assert len(tab) == 160 and tab["pareto"].any()
    assert (tab.loc[tab["pareto"], "motor_inertia"] <= 0.05).all()
    assert (~tab["feasible"]).any()                 # infeasible designs kept, flagged


@pytest.mark.parametrize("args, message", [
    (["--max", "joint_mass=3"], "no column 'joint_mass'"),
    (["--max", "peak_torque_fa.joint9=1"], "no column 'peak_torque_fa.joint9'"),
    (["--min", "peak_torque_fa=rated"], "limit 'rated' bounds a peak input torque from above"),
    (["--max", "coupling_max=rated"], "limit 'rated' bounds a peak input torque"),
    (["--max", "coupling_max"], "expected OBJ=VALUE"),
    (["--max", "coupling_max=low"], "is not a number"),
    (["--min", "fa_share=nan"], "expected a finite number"),
])
def test_bad_constraints_are_refused_before_any_work(tmp_path, capsys, monkeypatch, args,
                                                     message):
    import pfva_dyn.studies.study as S

    monkeypatch.setattr(S, "finishing_task_data", lambda *a, **k: 1 / 0)
    rc = main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "1",
               "24.3", "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and message in err, err
    assert not (tmp_path / "o").exists()


def test_cli_constraints(tmp_path, capsys):
    out = tmp_path / "c"
    rc = main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "1",
               "24.3", "255.4", "--out", str(out), "--workers", "1", "--no-figures",
               "--no-progress", "--max", "motor_inertia=0.06", "peak_torque_fa=rated",
               "--min", "efficiency_roundtrip=0.5"])
    so = capsys.readouterr().out
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["constraints"] == ["motor_inertia<=0.06", "peak_torque_fa<=rated",
                                "efficiency_roundtrip>=0.5"]
    tab = pd.read_parquet(out / "results.parquet")
    assert f"{s['feasible']} feasible under motor_inertia<=0.06" in so
    assert "  binding constraint (designs): " in so and sum(s["binding"].values()) == 27
    assert tab.loc[tab["pareto"], "feasible"].all() and s["feasible"] == tab["feasible"].sum()
    with pytest.raises(StudyError, match="no column"):
        _study(["nonsense<=1"])
