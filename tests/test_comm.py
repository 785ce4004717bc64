"""Communicators for ranks in lockstep (pfva_dyn.diagnose.selection.comm): threads, Dask.

The sums are checked bit for bit against an explicit left fold in rank order, with the ranks
made to arrive in other orders (sleeps); a case whose float sum depends on the order
(1e16 + 1 - 1e16) shows that an arrival-order fold would fail. Disagreeing ranks, a failing
rank and a missing rank must raise LockstepError in every rank, quickly.
"""

from __future__ import annotations

import contextvars
import functools
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.testing import assert_array_equal

from pfva_dyn.diagnose.selection.comm import (
    CommRuns,
    DaskReducer,
    LockstepError,
    thread_group,
)
from pfva_dyn.diagnose.selection.stats import LocalRuns

# ------------------------------------------------------------------------------- helpers


def run_ranks(comms, fn, delays=None, join=10.0):
    """Run ``fn(comm)`` in one thread per rank (after ``delays[r]`` s); per rank, the result
    or the exception raised."""
    out: list = [None] * len(comms)

    def body(c):
        if delays is not None:
            time.sleep(delays[c.rank])
        try:
            out[c.rank] = fn(c)
        except BaseException as e:       # the test inspects every rank's error
            out[c.rank] = e

    threads = [threading.Thread(target=body, args=(c,)) for c in comms]
    for t in threads:
        t.start()
    for t in threads:
        t.join(join)
    assert not any(t.is_alive() for t in threads), "a rank hangs"
    return out


def guarded(fn):
    """A rank's work that aborts the group when it fails (the pattern ranks use)."""
    def run(comm):
        try:
            return fn(comm)
        except BaseException as e:
            comm.abort(f"{type(e).__name__}: {e}")
            raise
    return run


def assert_same(a, b):
    """Equal pytrees, bit for bit: same structure, types, dtypes, shapes and values."""
    assert type(a) is type(b), (type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for u, v in zip(a, b):
            assert_same(u, v)
    elif isinstance(a, (np.ndarray, np.generic)):
        assert a.dtype == b.dtype and np.shape(a) == np.shape(b)
        assert_array_equal(a, b)
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()     # bits: -0.0, NaNs
    else:
        assert a == b or (a != a and b != b), (a, b)


def left_fold(vals, f):
    """The reference: ((v0 f v1) f v2) ..., pytree position by position."""
    v0 = vals[0]
    if isinstance(v0, dict):
        return {k: left_fold([v[k] for v in vals], f) for k in v0}
    if isinstance(v0, (list, tuple)):
        return type(v0)(left_fold([v[i] for v in vals], f) for i in range(len(v0)))
    if v0 is None:
        return None
    if isinstance(v0, np.ndarray) and v0.ndim == 0:   # keep a 0-d array an array
        return np.asarray(functools.reduce(f, vals), dtype=v0.dtype)
    return functools.reduce(f, vals)


# pytree templates: a leaf spec is drawn once, then a value per rank for it
_leaf_specs = st.one_of(
    st.tuples(st.just("array"), st.sampled_from([np.float64, np.float32, np.int64]),
              hnp.array_shapes(min_dims=0, max_dims=2, max_side=4)),
    st.just(("float",)), st.just(("int",)), st.just(("npf64",)), st.just(("none",)))
_templates = st.recursive(
    _leaf_specs,
    lambda kids: st.one_of(st.dictionaries(st.sampled_from("abcd"), kids, max_size=3),
                           st.lists(kids, max_size=3),
                           st.lists(kids, max_size=2).map(tuple)),
    max_leaves=6)
_floats = st.floats(-1e6, 1e6, allow_nan=False, width=64)


def _value(draw, spec):
    if isinstance(spec, dict):
        return {k: _value(draw, v) for k, v in spec.items()}
    if isinstance(spec, (list, tuple)) and (not spec or not isinstance(spec[0], str)):
        return type(spec)(_value(draw, v) for v in spec)
    kind = spec[0]
    if kind == "array":
        dt, shape = spec[1], spec[2]
        elems = (st.integers(-2**40, 2**40) if dt is np.int64
                 else st.floats(-1e6, 1e6, allow_nan=False, width=np.dtype(dt).itemsize * 8))
        return draw(hnp.arrays(dt, shape, elements=elems))
    if kind == "float":
        return draw(_floats)
    if kind == "int":
        return draw(st.integers(-2**70, 2**70))
    if kind == "npf64":
        return np.float64(draw(_floats))
    return None


@st.composite
def rank_trees(draw, size=3):
    spec = draw(_templates)
    return [_value(draw, spec) for _ in range(size)]


# ------------------------------------------------------------------------------- threads


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trees=rank_trees(), order=st.permutations([0, 1, 2]))
def test_thread_sum_is_the_left_fold_in_rank_order(trees, order):
    delays = [0.01 * order[r] for r in range(3)]     # ranks arrive in the order `order`
    out = run_ranks(thread_group(3, timeout=10), lambda c: c.allreduce("s", trees[c.rank]),
                    delays)
    ref = left_fold(trees, lambda a, b: a + b)
    for r in range(3):
        assert_same(out[r], ref)


def test_thread_sum_order_matters_and_is_rank_order():
    vals = [np.array([1e16]), np.array([1.0]), np.array([-1e16])]
    assert (vals[0] + vals[2]) + vals[1] == 1.0       # an arrival-order fold would give 1
    for order in ([0, 2, 1], [1, 2, 0], [2, 0, 1]):
        delays = [0.02 * order.index(r) for r in range(3)]
        out = run_ranks(thread_group(3), lambda c: c.allreduce("s", {"v": vals[c.rank]}),
                        delays)
        for r in range(3):
            assert out[r]["v"][0] == 0.0              # ((1e16 + 1) - 1e16)


def _part(state, k):
    return [state * k, np.full(2, state)]


def test_comm_runs_fold_like_local_runs_bit_for_bit():
    # the ranks' Runs (transitional) fold the parts in run order, as LocalRuns: the sum
    # 1e16 + 1 - 1e16 depends on the order, so another order would give another number
    states = [1e16, 1.0, -1e16, 3.0]
    ref = LocalRuns(states)
    out = run_ranks([c for c in thread_group(4)],
                    lambda c: (CommRuns(c, states[c.rank]).reduce(_part, 2.0),
                               CommRuns(c, states[c.rank]).map(_part, 1.0), len(CommRuns(c, 0)),
                               CommRuns(c, 0).index),
                    delays=[0.05, 0.0, 0.02, 0.01])
    want = ref.reduce(_part, 2.0)
    for r, (red, gathered, n, idx) in enumerate(out):
        assert red[0] == want[0] == (2e16 + 2.0 - 2e16) + 6.0
        assert_array_equal(red[1], want[1])
        assert [g[0] for g in gathered] == states and (n, idx) == (4, r)


def test_thread_max_min_any_all_and_private_copies():
    rng = np.random.default_rng(3)
    xs = [rng.normal(size=(4, 5)) for _ in range(3)]
    bs = [rng.random((4, 5)) < 0.3 for _ in range(3)]
    xs[1][0, 0] = np.nan                               # NaN wins in max and min

    def work(c):
        r = c.rank
        return (c.allreduce("mx", xs[r], op="max"), c.allreduce("mn", [xs[r], 1 + r], op="min"),
                c.allreduce("an", (bs[r], r == 2, np.bool_(r == 1)), op="any"),
                c.allreduce("al", {"b": bs[r], "t": True}, op="all"),
                c.allreduce("mxf", 0.5 * r, op="max"))

    out = run_ranks(thread_group(3), work, delays=[0.02, 0.0, 0.01])
    mx, mn, an, al, mxf = out[0]
    assert_array_equal(mx, np.maximum(np.maximum(xs[0], xs[1]), xs[2]))
    assert np.isnan(mx[0, 0]) and np.isnan(mn[0][0, 0])
    assert_array_equal(mn[0], np.minimum(np.minimum(xs[0], xs[1]), xs[2]))
    assert mn[1] == 1 and type(mn[1]) is int
    assert_array_equal(an[0], bs[0] | bs[1] | bs[2])
    assert an[1] is True and an[2] is np.True_
    assert_array_equal(al["b"], bs[0] & bs[1] & bs[2]) and al["t"] is True
    assert mxf == 1.0 and type(mxf) is float
    for r in (1, 2):
        assert_same(out[r], out[0])
        assert not np.shares_memory(out[r][0], out[0][0])   # every rank its own copy


def test_thread_allgather_in_rank_order_and_copies():
    def work(c):
        g = c.allgather("g", {"r": c.rank, "a": np.arange(c.rank + 1.0)})
        if c.rank == 0:
            g[1]["a"][0] = 99.0                        # rank 0 mutates its copy
        c.allreduce("barrier", 0)
        return g

    out = run_ranks(thread_group(3), work, delays=[0.03, 0.0, 0.015])
    for r in range(3):
        assert [d["r"] for d in out[r]] == [0, 1, 2]
        assert [len(d["a"]) for d in out[r]] == [1, 2, 3]
    assert out[0][1]["a"][0] == 99.0 and out[1][1]["a"][0] == 0.0


def test_thread_mismatched_tags_and_ops_raise_in_every_rank():
    out = run_ranks(thread_group(3, timeout=5),
                    lambda c: (c.allreduce("a", 1.0),
                               c.allreduce("gram" if c.rank != 1 else "rss", 1.0)))
    for e in out:
        assert isinstance(e, LockstepError)
        assert "call #2" in str(e) and "'gram'" in str(e) and "'rss'" in str(e)
    out = run_ranks(thread_group(2, timeout=5),
                    lambda c: c.allreduce("t", 1.0, op="sum" if c.rank else "max"))
    assert all(isinstance(e, LockstepError) and "'max'" in str(e) for e in out)
    out = run_ranks(thread_group(2, timeout=5),
                    lambda c: c.allgather("t", 1) if c.rank else c.allreduce("t", 1))
    assert all(isinstance(e, LockstepError) and "allgather" in str(e) for e in out)


def test_thread_mismatched_shapes_and_structures_raise():
    out = run_ranks(thread_group(3, timeout=5),
                    lambda c: c.allreduce("G", {"G": np.zeros((3, 4 if c.rank == 2 else 3))}))
    for e in out:
        assert isinstance(e, LockstepError), e
        assert "x['G']" in str(e) and "(3, 3)" in str(e) and "(3, 4)" in str(e)
        assert "call #1" in str(e) and "'G'" in str(e)
    out = run_ranks(thread_group(2, timeout=5),
                    lambda c: c.allreduce("k", {"a": 1.0} if c.rank else {"a": 1.0, "b": 2.0}))
    assert all(isinstance(e, LockstepError) and "keys" in str(e) for e in out)
    out = run_ranks(thread_group(2, timeout=5),
                    lambda c: c.allreduce("d", np.zeros(2, np.float32 if c.rank else np.float64)))
    assert all(isinstance(e, LockstepError) and "float32" in str(e) for e in out)


def test_thread_abort_reaches_the_other_ranks():
    def work(c):
        c.allreduce("first", 1.0)
        if c.rank == 1:
            raise ValueError("run 7 has no samples")
        return c.allreduce("second", 2.0)

    t0 = time.perf_counter()
    out = run_ranks(thread_group(3, timeout=30), guarded(work), delays=[0, 0.05, 0])
    assert time.perf_counter() - t0 < 5                 # not the 30 s timeout
    assert isinstance(out[1], ValueError)
    for r in (0, 2):                                    # pending when rank 1 aborted
        assert isinstance(out[r], LockstepError)
        assert str(out[r]) == "rank 1 failed: ValueError: run 7 has no samples"
    # a rank that aborts before the others call: their next call raises
    out = run_ranks(thread_group(2, timeout=30),
                    lambda c: c.abort("bad file") if c.rank else c.allreduce("x", 1.0),
                    delays=[0.05, 0])
    assert isinstance(out[0], LockstepError) and str(out[0]) == "rank 1 failed: bad file"


def test_thread_bad_leaf_fails_its_rank_and_aborts_the_others():
    out = run_ranks(thread_group(2, timeout=30),
                    lambda c: c.allreduce("x", {"v": "a string" if c.rank else 1.0}))
    assert isinstance(out[1], TypeError) and "x['v']" in str(out[1])
    assert isinstance(out[0], LockstepError) and "rank 1 failed" in str(out[0])


def test_thread_timeout_names_the_missing_rank():
    t0 = time.perf_counter()
    out = run_ranks(thread_group(3, timeout=0.3),
                    lambda c: None if c.rank == 2 else c.allreduce("g", 1.0))
    assert time.perf_counter() - t0 < 3
    for r in (0, 1):
        assert isinstance(out[r], LockstepError)
        assert "timed out after 0.3 s" in str(out[r]) and "rank(s) [2] did not arrive" in str(
            out[r])


# ------------------------------------------------------------------------------- Dask


def _sequence(comm):
    """A sequence of reductions as an identification makes them (inputs seeded by rank)."""
    rng = np.random.default_rng(100 + comm.rank)
    A = rng.normal(size=(400, 60)) * 10.0 ** rng.integers(-8, 8, size=60)
    gram = {"G": A.T @ A, "b": A.T @ rng.normal(size=400), "n": 400, "rss": float(A.sum())}
    big = {"v": [1e16, 1.0, -1e16, 3.0, -0.5][comm.rank] * np.ones(3)}
    return [comm.allreduce("gram", gram), comm.allreduce("order", big),
            comm.allreduce("scale", np.abs(A).max(axis=0), op="max"),
            comm.allreduce("lo", (np.float32(comm.rank - 1.5), comm.rank), op="min"),
            comm.allreduce("any", np.abs(A).max(axis=0) > 1e7, op="any"),
            comm.allgather("lengths", {"rank": comm.rank, "t": np.arange(comm.rank + 2.0)}),
            comm.allreduce("none", {"skip": None, "w": np.float64(comm.rank)})]


def _two_ranks(fn, ca, cb):
    """Ranks ca and cb in one task: cb in a thread of it (started in a copy of the task's
    context, so that it finds the worker), ca in the task's own thread."""
    box: dict = {}

    def second():
        try:
            box["b"] = fn(cb)
        except BaseException as e:      # reported to the task below
            box["b"] = e

    ctx = contextvars.copy_context()
    t = threading.Thread(target=ctx.run, args=(second,))
    t.start()
    try:
        a = fn(ca)
    finally:
        t.join(60)
    if isinstance(box.get("b"), BaseException):
        raise box["b"]
    return a, box["b"]


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=2,
                                       dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_dask_reducer_equals_thread_group_bit_for_bit(client):
    ref = run_ranks(thread_group(3), _sequence)
    with DaskReducer(client, 3, timeout=30) as red:
        fa = client.submit(_two_ranks, _sequence, red.comm(0), red.comm(1), pure=False)
        fb = client.submit(_sequence, red.comm(2), pure=False)
        (r0, r1), r2 = client.gather([fa, fb])
    assert not red._thread.is_alive()
    for r, got in enumerate((r0, r1, r2)):
        assert_same(got, ref[r])
        assert_same(got, ref[0])
    assert r0[1]["v"][0] == 0.0                          # ((1e16 + 1) - 1e16), rank order
    assert r0[0]["G"].shape == (60, 60) and r0[0]["n"] == 1200
    # one process (processes=False): its ranks travel together, one answer per call; a
    # rank that connects after the others made the first call may send that one alone
    assert red.stats["calls"] == 7 and red.stats["replies"] == 7
    assert 7 <= red.stats["messages"] <= 7 + 2


def _ranks_in_threads(fn, comms):
    """Ranks ``comms`` in one task, each in a thread started in a copy of the task's context
    (as :func:`pfva_dyn.diagnose.runs.shards` runs them)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(comms)) as ex:
        futs = [ex.submit(contextvars.copy_context().run, fn, c) for c in comms]
        return [f.result() for f in futs]


def test_dask_ranks_in_threads_of_two_processes_equal_thread_group_bit_for_bit():
    """Five ranks as 3 + 2 threads in two tasks on two worker processes (the grouping of
    fit_shards: ranks 0, 2, 4 and 1, 3): the same bits as five threads; one message into the
    driver and one answer per process and call (the first call: at most one per rank)."""
    distributed = pytest.importorskip("distributed")
    cloudpickle = pytest.importorskip("cloudpickle")
    import sys

    ref = run_ranks(thread_group(5), _sequence)
    here = sys.modules[__name__]               # the workers cannot import the test module
    cloudpickle.register_pickle_by_value(here)
    try:
        with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                      dashboard_address=None) as cluster, \
                distributed.Client(cluster) as cl:
            with DaskReducer(cl, 5, timeout=60) as red:
                groups = [[0, 2, 4], [1, 3]]
                futs = [cl.submit(_ranks_in_threads, _sequence, [red.comm(r) for r in g],
                                  pure=False, workers=[w], allow_other_workers=False)
                        for g, w in zip(groups, sorted(cl.nthreads()))]
                out = cl.gather(futs)
    finally:
        cloudpickle.unregister_pickle_by_value(here)
    for g, res in zip(groups, out):
        for r, got in zip(g, res):
            assert_same(got, ref[r])
            assert_same(got, ref[0])
    assert out[0][0][1]["v"][0] == 2.5                   # ((((1e16 + 1) - 1e16) + 3) - .5)
    assert red.stats["calls"] == 7 and red.stats["replies"] == 2 * 7
    assert 2 * 7 <= red.stats["messages"] <= 2 * 7 + 3


def _failing(comm):
    comm.allreduce("first", np.ones(3))
    if comm.rank == 1:
        raise ValueError("run 7 has no samples")
    return comm.allreduce("second", np.ones(3))


def test_dask_failing_rank_fails_the_others_and_the_driver_closes(client):
    t0 = time.perf_counter()
    red = DaskReducer(client, 3, timeout=20).start()
    fa = client.submit(_two_ranks, guarded(_failing), red.comm(0), red.comm(1), pure=False)
    fb = client.submit(guarded(_failing), red.comm(2), pure=False)
    ea, eb = fa.exception(timeout=15), fb.exception(timeout=15)
    red.close()
    assert time.perf_counter() - t0 < 10                 # not the 20 s timeout
    assert not red._thread.is_alive() and red.error is None
    assert isinstance(ea, (ValueError, LockstepError))   # the task held ranks 0 and 1
    assert isinstance(eb, LockstepError)
    assert str(eb) == "rank 1 failed: ValueError: run 7 has no samples"


def test_dask_mismatch_and_timeout_raise_in_the_tasks(client):
    def tags(comm):
        return comm.allreduce("gram" if comm.rank == 0 else "rss", 1.0)

    with DaskReducer(client, 2, timeout=20) as red:
        futs = [client.submit(tags, red.comm(r), pure=False) for r in range(2)]
        errs = [f.exception(timeout=15) for f in futs]
    for e in errs:
        assert isinstance(e, LockstepError) and "'gram'" in str(e) and "'rss'" in str(e)

    t0 = time.perf_counter()
    with DaskReducer(client, 3, timeout=0.5) as red:    # rank 2 never calls
        futs = [client.submit(lambda c: c.allreduce("g", 1.0), red.comm(r), pure=False)
                for r in range(2)]
        errs = [f.exception(timeout=15) for f in futs]
    assert time.perf_counter() - t0 < 8
    for e in errs:
        assert isinstance(e, LockstepError) and "rank(s) [2] did not arrive" in str(e)
    # a rank that calls after the close does not hang: it reads the close message
    red = DaskReducer(client, 2, timeout=30).start()
    red.close()
    t0 = time.perf_counter()
    with pytest.raises(LockstepError, match="was closed"):
        client.submit(lambda c: c.allreduce("g", 1.0), red.comm(0), pure=False).result(15)
    assert time.perf_counter() - t0 < 8
