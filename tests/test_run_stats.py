"""Several runs as per-run statistics combined by a reduction (diagnose/selection/stats.py,
diagnose/runs/placed.py): the same numbers in this process and on Dask, and a lost worker's
runs recomputed from their lineage.

* The fold combines the parts from the left in run order, whatever the backend.
* Five runs prepared where they live (here, or as futures on a LocalCluster) give the
  counts and the pooled noise floor of the runs prepared together, bit for bit.
* A worker killed after the runs are prepared: its runs are prepared again from their
  readers on the replacement, and the statistics are the same.
"""

from __future__ import annotations

import functools
import os
import signal
import time

import numpy as np
import pytest

from pfva_dyn.diagnose import generate, noise_floor, prepare
from pfva_dyn.diagnose.runs.placed import Placed, counts, place_runs, pooled_floor, rows_floors
from pfva_dyn.diagnose.selection.stats import (
    DaskRuns,
    LocalRuns,
    add,
    fold,
    gram_parts,
    lstsq,
    merge,
    quantile,
    span,
    union_gram,
)
from pfva_dyn.measure import read_measurement, write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb, Viscous

HIDDEN = [Viscous("joint2", "fa", 0.05), Coulomb("joint1", "va", 0.3, 0.3)]


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


@pytest.fixture(scope="module")
def files(robot, tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    out = []
    for s in range(5):
        m = generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=40 + s)[0]
        write_measurement(m, d / f"run{s}.csv")
        out.append(d / f"run{s}.csv")
    return out


def _tagged(p, tag):
    return Placed(p.run, {**p.rec, "tag": tag}, p.floor)


def _tag(p):
    return p.rec.get("tag")


def _readers(files):
    return [functools.partial(read_measurement, str(f)) for f in files]


def test_the_fold_combines_the_parts_from_the_left_in_run_order():
    assert fold(list("abcde"), lambda x, y: f"({x}{y})") == "((((ab)c)d)e)"
    assert fold(["a"], lambda x, y: x + y) == "a"
    with pytest.raises(ValueError, match="no parts"):
        fold([])
    parts = [[np.ones(2), (1.0, {"n": 2})], [np.full(2, 2.0), (0.5, {"n": 3})]]
    s = fold(parts, add)
    np.testing.assert_array_equal(s[0], [3.0, 3.0])
    assert s[1] == (1.5, {"n": 5})
    assert fold([[1], [2], [3]], merge) == [1, 2, 3]
    runs = LocalRuns([1.0, 2.0, 3.0])
    assert runs.reduce(lambda x, k: x * k, 2.0) == 12.0
    runs.update(lambda x: x + 1)
    assert runs.map(lambda x: x) == [2.0, 3.0, 4.0]


def _col(state, k):
    return state["x"][:, k]


def _xy(state):
    return state["X"], state["y"]


def _gram(state):
    return gram_parts(state["X"], state["y"])


def _parts(seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for n in (7, 300, 1, 45, 1000):
        X = rng.normal(size=(n, 4)) * [1.0, 1e3, 1e-3, 1.0]
        X[:, 3] = 0.0 if n != 45 else X[:, 3]   # a column zero but on one run
        out.append({"x": rng.standard_t(3, size=(n, 2)), "X": X,
                    "y": X @ [1.0, -2.0, 3.0, 0.5] + rng.normal(size=n)})
    return out


@pytest.mark.parametrize("q", [0.0, 0.5, 0.99, 0.999, 1.0])
def test_statistics_of_the_runs_are_those_of_the_runs_stacked(q):
    parts = _parts()
    runs = LocalRuns(parts)
    x = np.concatenate([p["x"][:, 1] for p in parts])
    assert quantile(runs, _col, q, 1) == np.quantile(x, q)   # exact
    assert span(runs, _col, 1) == float(x.max() - x.min())
    X, y = np.concatenate([p["X"] for p in parts]), np.concatenate([p["y"] for p in parts])
    th, sse = lstsq(runs, _xy)
    ref = np.linalg.lstsq(X, y, rcond=None)[0]
    np.testing.assert_allclose(th, ref, rtol=1e-10)
    assert sse == pytest.approx(float(np.sum((y - X @ ref) ** 2)), rel=1e-10)
    nz, G, g, yy = runs.reduce(_gram, combine=union_gram)
    assert nz.tolist() == [True, True, True, True]
    np.testing.assert_allclose(G, X.T @ X, rtol=1e-13)
    np.testing.assert_allclose(g, X.T @ y, rtol=1e-13)
    assert yy == pytest.approx(float(y @ y), rel=1e-14)
    one = LocalRuns(parts[1:2])   # one run: its own numbers
    assert quantile(one, _col, q, 0) == np.quantile(parts[1]["x"][:, 0], q)
    assert one.reduce(_gram, combine=union_gram)[0].tolist() == [True, True, True, False]


def test_statistics_on_dask_equal_local_bit_for_bit():
    distributed = pytest.importorskip("distributed")
    parts = _parts(1)
    local = LocalRuns(parts)
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cl, distributed.Client(cl) as c:
        runs = DaskRuns(c, [c.submit(lambda p: p, p, pure=False) for p in parts])
        assert quantile(runs, _col, 0.99, 0) == quantile(local, _col, 0.99, 0)
        assert span(runs, _col, 0) == span(local, _col, 0)
        a, b = lstsq(runs, _xy), lstsq(local, _xy)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]
        for u, v in zip(runs.reduce(_gram, combine=union_gram),
                        local.reduce(_gram, combine=union_gram)):
            np.testing.assert_array_equal(u, v)


def test_placed_runs_give_the_statistics_of_the_runs_prepared_together(robot, files):
    one = prepare([read_measurement(str(f)) for f in files[:4]], robot,
                  validation=[read_measurement(str(files[4]))])
    nf = noise_floor(one, robot)
    runs = place_runs(_readers(files[:4]), robot, validation=_readers(files[4:]))
    assert isinstance(runs, LocalRuns) and len(runs) == 5
    c = counts(runs)
    assert c == {"train": int(one.train.sum()), "held": int(one.held.sum()),
                 "all": int(one.fit_index.size)}
    pf = pooled_floor(runs)
    np.testing.assert_array_equal(pf["values"], nf["values"])
    np.testing.assert_array_equal(pf["held_out"]["values"], nf["held_out"]["values"])
    assert pf["total"] == nf["total"]
    from pfva_dyn.diagnose.states import rows_floor

    np.testing.assert_array_equal(np.concatenate(rows_floors(runs, pf)), rows_floor(nf, one))
    # every fitted run filtered with run 1's cutoff, the validation run with its own
    cuts = [p.rec["cutoff_hz"] for p in runs.states]
    assert cuts[:4] == [cuts[0]] * 4


def test_placed_runs_on_dask_equal_local_and_survive_a_lost_worker(robot, files):
    distributed = pytest.importorskip("distributed")
    local = place_runs(_readers(files[:4]), robot, validation=_readers(files[4:]))
    want_c, want_f = counts(local), pooled_floor(local)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cl, distributed.Client(cl) as c:
        runs = place_runs(_readers(files[:4]), robot, validation=_readers(files[4:]),
                          client=c)
        assert isinstance(runs, DaskRuns)
        distributed.wait(runs.futures)
        assert counts(runs) == want_c
        runs.update(_tagged, "refit")   # a state changed where it lives: a new future
        distributed.wait(runs.futures)
        holders = c.who_has(runs.futures)
        victim = next(iter(holders[runs.futures[0].key]))
        lost = [f.key for f in runs.futures if victim in holders[f.key]]
        pid = c.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)   # the worker process dies with its runs
        t0 = time.monotonic()
        while victim in c.scheduler_info()["workers"]:
            assert time.monotonic() - t0 < 120, "the killed worker did not leave"
            time.sleep(0.2)
        c.wait_for_workers(2, timeout=120)   # its nanny started a replacement
        assert lost and victim not in c.scheduler_info()["workers"]
        got = pooled_floor(runs)
        np.testing.assert_array_equal(got["values"], want_f["values"])
        np.testing.assert_array_equal(got["held_out"]["values"], want_f["held_out"]["values"])
        assert counts(runs) == want_c
        assert runs.map(_tag) == ["refit"] * 5   # the changed states, recomputed
        now = c.who_has(runs.futures)
        assert all(victim not in now[k] and now[k] for k in lost)   # recomputed elsewhere
