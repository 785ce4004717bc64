"""RSF studies in chunks: local pool, Dask LocalCluster, resume after SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pfva_dyn.model import arm3r
from pfva_dyn.studies import DesignSpace, Study, StudyError, load_result

SRC = Path(__file__).resolve().parents[1] / "src"
VALUES = [1.0, 3.7, 24.3, 66.85, 255.4]


@pytest.fixture(scope="module")
def study():
    robot = arm3r.robot(3)
    return Study(robot, "finishing", DesignSpace.grid(VALUES, robot.joint_names),
                 chunk_size=10)


@pytest.fixture(scope="module")
def reference(study):
    return study.run(None, progress=False).table


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b) == 125
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True),
                                  check_exact=True)


def test_local_pool_equals_in_process(study, reference, tmp_path):
    res = study.run(tmp_path / "pool", workers=2, progress=False)
    _same(res.table, reference)
    files = sorted((tmp_path / "pool" / "chunks").glob("chunk-*.parquet"))
    assert len(files) == 13 == res.summary["chunks"]
    man = json.loads((tmp_path / "pool" / "manifest.json").read_text())
    assert man["done"] == list(range(13)) and man["designs"] == 125
    back = load_result(tmp_path / "pool")
    _same(back.table, reference)
    assert back.summary["pareto"] == [int(i) for i in np.flatnonzero(reference_pareto(study,
                                                                                     reference))]


def test_load_design_rebuilds_the_catalog_design(study, tmp_path):
    from pfva_dyn.model import load_urdf
    from pfva_dyn.studies import load_design

    out = tmp_path / "ld"
    res = study.run(out, scheduler="serial", progress=False)
    tab = res.table
    k = int(tab[(tab["rsf.joint1"] == 255.4) & (tab["rsf.joint2"] == 24.3)
                & (tab["rsf.joint3"] == 1.0)]["design"].iloc[0])
    rob = load_design(out, k, study.robot)
    ref = load_urdf(arm3r.urdf_path(), str(arm3r.urdf_path().parent / "planar3r_case3.toml"),
                    gravity=arm3r.GRAVITY, tool_frame="tool").transmission
    for a in ("G", "Pi", "eta_forward", "eta_backdrive"):
        assert np.array_equal(getattr(rob.transmission, a), getattr(ref, a)), a
    with pytest.raises(ValueError, match="design 999 is not in"):
        load_design(out, 999, study.robot)


def reference_pareto(study, tab):
    t = tab.copy()
    study.summarize(t, wall_s=0, chunks=1)
    return t["pareto"].to_numpy()


def test_dask_local_cluster_equals_local_run(study, reference, tmp_path):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        res = study.run(tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    _same(res.table, reference)
    assert res.summary["run"]["executor"].startswith("dask")
    assert len(res.summary["run"]["chunks_computed"]) == 13


def test_existing_study_needs_resume(study, tmp_path):
    study.run(tmp_path / "s", scheduler="serial", progress=False)
    with pytest.raises(StudyError, match="already holds a study.*--resume"):
        study.run(tmp_path / "s", scheduler="serial", progress=False)
    # resuming a finished study recomputes nothing
    res = study.run(tmp_path / "s", scheduler="serial", resume=True, progress=False)
    run = res.summary["run"]
    assert run["chunks_computed"] == [] and run["chunks_resumed"] == 13
    other = Study(study.robot, "finishing", DesignSpace.grid([1.0, 24.3], arm3r.JOINTS))
    with pytest.raises(StudyError, match="different one"):
        other.run(tmp_path / "s", scheduler="serial", resume=True, progress=False)


CHILD = """
import sys, time
import pfva_dyn.studies.runner as R
log, delay, out, resume = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
orig = R.evaluate_chunk
def logged(ctx, k):
    with open(log, "a") as f:
        f.write(f"{k}\\n")
    time.sleep(delay)
    return orig(ctx, k)
R.evaluate_chunk = logged
from pfva_dyn.model import arm3r
from pfva_dyn.studies import DesignSpace, Study
robot = arm3r.robot(3)
s = Study(robot, "finishing", DesignSpace.grid(VALUES, robot.joint_names), chunk_size=10)
s.run(out, scheduler="serial", resume=resume, progress=False)
print("finished")
""".replace("VALUES", repr(VALUES))


def test_resume_after_sigkill(reference, tmp_path):
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(CHILD))
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(SRC))
    log1, log2 = tmp_path / "run1.log", tmp_path / "run2.log"
    p = subprocess.Popen([sys.executable, str(script), str(log1), "0.25", str(out), "0"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    chunks = out / "chunks"
    t0 = time.time()
    while time.time() - t0 < 120:
        if chunks.is_dir() and len(list(chunks.glob("chunk-*.parquet"))) >= 3:
            break
        if p.poll() is not None:
            pytest.fail(f"child ended early: {p.communicate()}")
        time.sleep(0.02)
    p.send_signal(signal.SIGKILL)
    p.wait()
    done_before = sorted(int(f.stem.split("-")[1]) for f in chunks.glob("chunk-*.parquet"))
    started_before = [int(x) for x in log1.read_text().split()]
    assert 3 <= len(done_before) < 13, "not killed midway"
    assert not (out / "results.parquet").exists()
    r = subprocess.run([sys.executable, str(script), str(log2), "0", str(out), "1"], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    recomputed = [int(x) for x in log2.read_text().split()]
    # no finished chunk is computed again, none is missing, each is computed once on resume
    assert not set(recomputed) & set(done_before)
    assert sorted(recomputed) == sorted(set(range(13)) - set(done_before))
    assert len(recomputed) == len(set(recomputed))
    assert set(started_before) >= set(done_before)
    final = pd.read_parquet(out / "results.parquet")
    assert final["design"].is_unique and len(final) == 125
    _same(final, reference)
    summ = json.loads((out / "summary.json").read_text())
    assert summ["run"]["chunks_resumed"] == len(done_before)
