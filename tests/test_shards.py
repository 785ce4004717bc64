"""Several runs diagnosed where they live (diagnose/runs/shards.py), one Identifier driving
reductions of the runs' states.

* The runs' states (here) give the model, the ranking and the ladder of the runs prepared
  together and fitted as one run (to rounding; the definitions that differ are in the
  module's docstring), with and without validation runs; an effect can still be added.
* One run given to fit_shards is the Identifier on that run, number for number.
* The runs' states as futures on a Dask LocalCluster equal the states here bit for bit: only
  parts travel, folded in run order; the progress lines are the same.
* A run that fails names its run.
"""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.diagnose.runs.shards import LightRun, fit_shards
from pfva_dyn.measure import Measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb, Viscous

HIDDEN = [Viscous("joint2", "fa", 0.05), Coulomb("joint1", "va", 0.3, 0.3)]


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


@pytest.fixture(scope="module")
def five(robot):
    return [generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=40 + s)[0] for s in range(5)]


def _joined(robot, fit, val):
    idf = Identifier(robot).fit(prepare(fit, robot, validation=val or None))
    idf.ladder()
    return idf


@pytest.mark.parametrize("nval", [0, 1])
def test_ranks_equal_the_runs_fitted_as_one(robot, five, nval):
    fit, val = five[: 5 - nval], five[5 - nval:]
    a = _joined(robot, fit, val)
    b = fit_shards(fit, robot, validation=val, ladder=True)
    assert isinstance(b.run_, LightRun) and len(b.run_.segments) == 5
    smp = a.run_.sampling   # the measured samples (jittered runs: their raw times)
    assert b.run_.raw_samples == sum(len(m) for m in five) \
        == (a.run_.t.size if smp is None else smp.t_raw.size)
    assert b.run_.dt == pytest.approx(a.run_.dt, rel=0.01)
    assert [g["added"] for g in b.rungs_] == [g["added"] for g in a.rungs_] \
        == [None, "coulomb@joint1.va", "viscous@joint2.fa"]
    assert [d["key"] for d in b.initial_ranking_] == [d["key"] for d in a.initial_ranking_]
    np.testing.assert_allclose(b.fit_.theta, a.fit_.theta, rtol=1e-9)
    assert b.fit_.theta[2] == pytest.approx(0.05, rel=0.05)      # the hidden viscous friction
    # the stds' autocorrelation inflation is summed within each run, not across the joins
    np.testing.assert_allclose(b.fit_.sd, a.fit_.sd, rtol=0.02)
    np.testing.assert_allclose([g["rms_total_heldout"] for g in b.rungs_],
                               [g["rms_total_heldout"] for g in a.rungs_], rtol=1e-9)
    np.testing.assert_array_equal(b._fl, a._fl)                   # each run its own floor
    np.testing.assert_array_equal(b._fl_rows, a._fl_rows)
    np.testing.assert_allclose(b.residual(), a.residual(), rtol=0,
                               atol=1e-9 * np.abs(a.residual()).max())
    np.testing.assert_array_equal(b.run_.held, a.run_.held)
    assert b.baseline_["held_out"]["rms_total"] \
        == pytest.approx(a.baseline_["held_out"]["rms_total"], rel=1e-12)
    assert b.model_.effects and [type(e).__name__ for e in b.model_.effects] \
        == [type(e).__name__ for e in a.model_.effects]
    runs = b.run_.meta["split"]["runs"]
    assert [r["role"] for r in runs] == ["fit"] * (5 - nval) + ["validation"] * nval
    # its runs' columns stayed where they live: an effect is still added by hand, as to the
    # runs fitted as one
    a.add("viscous", "joint1", "va")
    b.add("viscous", "joint1", "va")
    assert b.added_ == a.added_
    np.testing.assert_allclose(b.fit_.theta, a.fit_.theta, rtol=1e-9)


def test_one_run_as_one_rank_is_the_identifier(robot, five):
    a = _joined(robot, five[0], [])
    b = fit_shards([five[0]], robot, ladder=True)
    assert [g["added"] for g in b.rungs_] == [g["added"] for g in a.rungs_]
    np.testing.assert_array_equal(b.fit_.theta, a.fit_.theta)
    np.testing.assert_array_equal(b.fit_.sd, a.fit_.sd)
    np.testing.assert_array_equal(b.residual(), a.residual())
    assert b.verdict_ == a.verdict_
    for fe in a.fitted_effects():   # what each effect changes (the report's words)
        c = a._parts.states[0]._columns_times([fe["key"]], fe["theta"])
        np.testing.assert_allclose(b.effect_rms_[fe["key"]], np.sqrt(np.mean(c**2, axis=0)),
                                   rtol=1e-12)
    assert b.run_.span == (a.run_.t[0], a.run_.t[-1])
    assert b.run_.meta["split"]["t_split"] == a.run_.meta["split"]["t_split"]


def test_ranks_on_a_local_cluster_equal_the_threads(robot, five):
    distributed = pytest.importorskip("distributed")
    la, lb = [], []
    a = fit_shards(five[:4], robot, validation=five[4:], ladder=True, progress=la.append)
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cl, distributed.Client(cl) as c:
        b = fit_shards(five[:4], robot, validation=five[4:], ladder=True, client=c,
                       progress=lb.append)
    # the progress of the workers' ranks reaches the caller, line for line, before the result
    assert sorted(lb) == sorted(la)
    assert sum(": prepared (" in x for x in lb) == 5
    assert any(x.startswith("validation run 1 of 1: prepared (4001 samples, 101 on its "
                            "fitting grid)") for x in lb)
    assert any(x.startswith("run 1 of 4: candidate columns: channel 6 of 6") for x in lb)
    assert any(x.startswith("run 1 of 4: ladder: 2 rung(s), last added viscous@joint2.fa")
               for x in lb)
    assert [g["added"] for g in b.rungs_] == [g["added"] for g in a.rungs_]
    np.testing.assert_array_equal(b.fit_.theta, a.fit_.theta)
    np.testing.assert_array_equal(b.fit_.sd, a.fit_.sd)
    np.testing.assert_array_equal([g["rms_total_heldout"] for g in b.rungs_],
                                  [g["rms_total_heldout"] for g in a.rungs_])
    np.testing.assert_array_equal(b.residual(), a.residual())
    assert [d["explained"] for d in b.initial_ranking_] \
        == [d["explained"] for d in a.initial_ranking_]


def test_a_failing_run_names_its_run(robot, five):
    bad = five[2]
    cols = {n: bad.channel(n) for n in bad.names if n != "joint2.fa.tau"}
    broken = Measurement(bad.t, cols, dict(bad.meta))
    with pytest.raises(Exception, match="run 3 of 5"):
        fit_shards([five[0], five[1], broken, five[3], five[4]], robot)


def test_a_worker_lost_in_the_ladder_is_replaced_and_the_fit_is_the_same(robot, five):
    """The runs' states are futures on the workers: a worker killed (SIGKILL) after the runs
    are prepared and the first rung is climbed is replaced, its runs are recomputed from
    their lineage (read, prepared, every state change since), and the diagnosis is the one
    without the kill, bit for bit."""
    import os
    import signal
    import time

    distributed = pytest.importorskip("distributed")
    a = fit_shards(five[:4], robot, validation=five[4:], ladder=True)
    killed = []
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cl, distributed.Client(cl) as c:

        def progress(line: str) -> None:   # (on the client's thread, inside the ladder)
            if killed or ": ladder: 1 rung(s)" not in line:
                return
            info = c.scheduler_info()["workers"]
            held = c.has_what()
            victim = max(info, key=lambda w: len(held.get(w, ())))   # holds some runs
            pid = c.run(os.getpid, workers=[victim])[victim]
            os.kill(pid, signal.SIGKILL)
            t0 = time.monotonic()
            while victim in c.scheduler_info()["workers"]:
                assert time.monotonic() - t0 < 120, "the killed worker did not leave"
                time.sleep(0.1)
            killed.append((victim, len(held.get(victim, ()))))

        b = fit_shards(five[:4], robot, validation=five[4:], ladder=True, client=c,
                       progress=progress)
        assert killed and killed[0][1] > 0   # a worker holding runs died in the ladder
        assert killed[0][0] not in c.scheduler_info()["workers"]
    assert len(b.rungs_) >= 3   # the ladder went on after the kill
    assert [g["added"] for g in b.rungs_] == [g["added"] for g in a.rungs_]
    np.testing.assert_array_equal(b.fit_.theta, a.fit_.theta)
    np.testing.assert_array_equal(b.fit_.sd, a.fit_.sd)
    np.testing.assert_array_equal([g["rms_total_heldout"] for g in b.rungs_],
                                  [g["rms_total_heldout"] for g in a.rungs_])
    assert [d["explained"] for d in b.ranking_] == [d["explained"] for d in a.ranking_]
    np.testing.assert_array_equal(b.residual(), a.residual())   # (kept: the client is closed)
    for k, v in a.effect_rms_.items():
        np.testing.assert_array_equal(b.effect_rms_[k], v)
