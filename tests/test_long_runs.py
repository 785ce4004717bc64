"""Issue 14: long runs in time chunks, several runs fitted together, and on Dask workers.

* The chunked computation (regressor columns and filters in time chunks, :mod:`~.chunks`)
  gives the ranking and the ladder of the in-memory one (one chunk per run) to rounding.
* Five runs given together give the model fitted to the runs' fitting-grid samples stacked
  (each run filtered alone, its edges trimmed), and nothing is filtered across a join.
* The same five-run diagnosis with the runs read and prepared on a Dask LocalCluster equals
  the local one.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.diagnose.long.chunks import grid_columns, overlap_samples, windows
from pfva_dyn.diagnose.runs import prepare_runs, run_files
from pfva_dyn.diagnose.runs.sources import _dask_map
from pfva_dyn.measure import Measurement, read_measurement, write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb, Viscous

HIDDEN = [Viscous("joint2", "fa", 0.05), Coulomb("joint1", "va", 0.3, 0.3)]


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


@pytest.fixture(scope="module")
def five(robot):
    return [generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=40 + s)[0] for s in range(5)]


def _summary(idf: Identifier) -> dict:
    return {"ranking": [d["key"] for d in idf.initial_ranking_],
            "explained": np.array([d["explained"] for d in idf.initial_ranking_]),
            "ladder": [g["added"] for g in idf.rungs_],
            "rms": np.array([g["rms_total_heldout"] for g in idf.rungs_]),
            "theta": idf.fit_.theta, "sd": idf.fit_.sd}


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_chunked_equals_in_memory(robot, jitter):
    m, _ = generate(robot, HIDDEN, duration=40.0, dt=2e-3, seed=7, jitter=jitter)
    run = prepare(m, robot)
    L = overlap_samples(run.sos)
    chunk = 2000
    assert len(windows(0, run.t.size, L, chunk)) >= 4   # really in several chunks
    calls = []
    chunked = Identifier(robot, chunk=chunk)
    chunked.chunk_progress = lambda done, total: calls.append(done)
    chunked.fit(run)
    chunked.ladder(4)
    whole = Identifier(robot, chunk=0).fit(run)
    whole.ladder(4)
    a, b = _summary(chunked), _summary(whole)
    assert a["ranking"] == b["ranking"]
    np.testing.assert_allclose(a["explained"], b["explained"], rtol=1e-9, atol=1e-12)
    assert a["ladder"] == b["ladder"] and len(a["ladder"]) >= 3   # it found the effects
    assert {"viscous@joint2.fa", "coulomb@joint1.va"} <= set(a["ladder"])
    np.testing.assert_allclose(a["rms"], b["rms"], rtol=1e-9)
    np.testing.assert_allclose(a["theta"], b["theta"], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(a["sd"], b["sd"], rtol=1e-6)
    keys = list(whole._slices)
    Xc, Xw = (i._parts.states[0]._dense(keys) for i in (chunked, whole))   # (the run's)
    np.testing.assert_allclose(Xc, Xw, rtol=0, atol=1e-11 * np.abs(Xw).max())
    assert len(calls) >= 4 * 2   # the regressor and the Stribeck grid, chunk by chunk


def test_grams_summed_over_pieces_of_the_grid_equal_the_whole(robot, monkeypatch):
    """A long run's channel columns are formed piece by piece of the fitting grid for the
    Grams, the cross products and the predictions (gram.GRAM_BYTES): the same ranking,
    ladder, Grams and fit (to rounding) as with the whole grid at once."""
    import pfva_dyn.diagnose.selection.gram as gram

    m, _ = generate(robot, HIDDEN, duration=20.0, dt=2e-3, seed=7)
    run = prepare(m, robot)
    whole = Identifier(robot).fit(run)
    whole.ladder(4)
    monkeypatch.setattr(gram, "GRAM_BYTES", 1)
    monkeypatch.setattr(gram, "GRAM_MIN_ROWS", 61)
    pieces = Identifier(robot).fit(run)
    assert len(pieces._pieces(1)) >= 5   # really in pieces
    pieces.ladder(4)
    a, b = _summary(pieces), _summary(whole)
    assert a["ranking"] == b["ranking"] and a["ladder"] == b["ladder"]
    assert {"viscous@joint2.fa", "coulomb@joint1.va"} <= set(a["ladder"])
    np.testing.assert_allclose(a["explained"], b["explained"], rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(a["rms"], b["rms"], rtol=1e-12)
    # (the tolerances of the chunked filter's test above: θ is as well conditioned as that)
    np.testing.assert_allclose(a["theta"], b["theta"], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(a["sd"], b["sd"], rtol=1e-6)
    for x in ("_At", "_Ah"):
        np.testing.assert_allclose(getattr(pieces, x), getattr(whole, x), rtol=1e-12,
                                   atol=1e-12 * np.abs(getattr(whole, x)).max())
    np.testing.assert_allclose(pieces.residual(), whole.residual(), rtol=0,
                               atol=1e-12 * np.abs(whole.residual()).max())
    z = np.random.default_rng(1).standard_normal((run.fit_index.size, len(run.cmap.inputs), 2))
    keys = list(whole._slices)
    np.testing.assert_allclose(pieces._parts.states[0]._cross_part(keys, z, run.train),
                               whole._parts.states[0]._cross_part(keys, z, run.train),
                               rtol=1e-11, atol=1e-11)


def test_columns_kept_by_channel_equal_the_dense_stack(robot):
    """Each candidate keeps its columns on the channels it acts on only: the dense columns are
    zero elsewhere, every prediction and Gram equals the dense computation, and the library
    takes a fraction of the N × m × p stack."""
    m, _ = generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=2, jitter=0.0)
    idf = Identifier(robot).fit(prepare(m, robot, cutoff_hz=3.0))
    own = idf._parts.states[0]   # the run's state: its candidates with their columns
    keys = list(idf._slices)
    X = own._dense(keys)                                   # (N, m, p)
    rng = np.random.default_rng(0)
    theta = rng.normal(size=X.shape[2])
    np.testing.assert_allclose(own._columns_times(keys, theta), X @ theta,
                               rtol=0, atol=1e-12 * np.abs(X @ theta).max())
    for key in keys:
        c = own.candidates_[key]
        other = np.setdiff1d(np.arange(X.shape[1]), c.channels)
        assert not np.any(X[:, other, idf._slices[key]])    # nothing dropped
        assert np.all(np.any(c.Xc != 0, axis=(0, 2)))       # only channels it touches
    run = idf.run_
    W = idf.w_
    Xt = (X[run.train] * W[None, :, None]).reshape(-1, X.shape[2])
    np.testing.assert_allclose(idf._At, Xt.T @ Xt, rtol=1e-10, atol=1e-12 * np.abs(idf._At).max())
    # the link-level candidates are maps of the one regressor they share: Gᵀ Y[:, :, cols],
    # the formula of the dense stack, and the library holds that regressor once
    tr, cm = robot.transmission, run.cmap
    shared, links = {}, 0
    for c in own.candidates_.values():
        fac = c.__dict__.get("_fac")
        if fac is None:
            continue
        links += 1
        Yp, sel, _terms, lin = fac
        shared[id(Yp)] = Yp
        Y = Yp.dense()   # kept without its structural zeros: less than the dense array
        assert Yp.nbytes < 0.75 * Y.nbytes
        ref = np.einsum("tnc,nm->tmc", Y[:, :, sel], tr.G[:, cm.index]) \
            * cm.torque_scale[None, :, None]
        ref = ref if lin is None else ref @ lin
        np.testing.assert_allclose(c.X, ref, rtol=1e-13, atol=1e-14 * np.abs(ref).max())
    assert links >= 5 and len(shared) == 1   # inertial (all, per link), payload (point, full)
    stored = sum(c.__dict__["Xc"].size for c in own.candidates_.values()
                 if c.__dict__.get("Xc") is not None) + sum(Y.packed.size for Y in shared.values())
    assert stored < 0.5 * X.size   # 6 channels: most candidates on one of them


def test_grid_columns_equal_whole_filter(robot):
    """The chunk primitive against one filter over the whole run, at the fitting grid."""
    m, _ = generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=3, jitter=0.0)
    run = prepare(m, robot, cutoff_hz=3.0)
    x = np.column_stack([np.sign(run.dphi[:, 0]), run.dphi[:, 1] ** 2, run.phi[:, 2]])
    whole = run.on_grid(x, chunk=0)
    for chunk in (300, 1000):
        got = grid_columns(run, lambda a, b: x[a:b], chunk=chunk)
        np.testing.assert_allclose(got, whole, rtol=0, atol=1e-12 * np.abs(whole).max())


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_grid_columns_in_blocks_of_columns_equal_one_block(robot, jitter, monkeypatch):
    """A window's columns blended (an irregular run), filtered and sampled a few columns at
    a time, on two threads, are those of the whole window at once, bit for bit, and the
    in-memory filter's to rounding."""
    from pfva_dyn.diagnose.long import chunks
    from pfva_dyn.diagnose.states.estimation import sample_states

    m, _ = generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=5, jitter=jitter)
    run = prepare(m, robot, cutoff_hz=3.0)
    assert (getattr(run, "sampling", None) is not None) == (jitter > 0)
    phi, dphi, ddphi = sample_states(run)   # at the samples the column functions are given
    x = np.stack([np.sign(dphi), dphi**2, phi, np.cos(phi), ddphi], axis=2)   # (T, m, 5)
    got = {}
    for values in (3 * x.shape[0], 1 << 40):   # three columns a block; one block
        monkeypatch.setattr(chunks, "BLOCK_VALUES", values)
        got[values] = grid_columns(run, lambda a, b: x[a:b], width=x[0].size)
    few, one = got.values()
    assert few.shape == one.shape == (run.fit_index.size, *x.shape[1:])
    np.testing.assert_array_equal(few, one)
    whole = grid_columns(run, lambda a, b: x[a:b], chunk=0)
    np.testing.assert_allclose(few, whole, rtol=0, atol=1e-12 * np.abs(whole).max())
    assert np.abs(few).max() > 0.1


def test_grid_columns_written_to_a_file_equal_those_in_memory(robot, five, tmp_path):
    """``store=``: the rows written window by window to a file are the array in memory, bit
    for bit (of a run of five joined segments, with a selection and one window per segment)."""
    from pfva_dyn.diagnose.long.scratch import Scratch, mapped
    from pfva_dyn.diagnose.states.estimation import sample_states

    run = prepare(five, robot, cutoff_hz=4.0)
    phi, dphi, _ = sample_states(run)   # at the samples the column functions are given
    x = np.column_stack([np.sign(dphi[:, 0]), phi[:, 2]])[:, None, :]   # (T, 1, 2)
    sc = Scratch(tmp_path)
    sel = np.flatnonzero(run.held)
    for chunk, select in ((300, None), (0, None), (300, run.train), (300, sel[sel.size // 2:])):
        mem = grid_columns(run, lambda a, b: x[a:b], chunk=chunk, select=select)
        got = grid_columns(run, lambda a, b: x[a:b], chunk=chunk, select=select, store=sc)
        assert mapped(got) and got.shape == mem.shape == (
            run.fit_index.size if select is None else run.fit_index[select].size, 1, 2)
        np.testing.assert_array_equal(got, mem)


def test_five_runs_equal_stacked_runs_and_never_filter_across_a_join(robot, five):
    kw = {"cutoff_hz": 4.0, "held_out": 0.3}
    multi = prepare(five, robot, **kw)
    alone = [prepare(m, robot, **kw) for m in five]
    assert len(multi.segments) == 5
    # each run filtered on its own: its fitting-grid samples (edges trimmed) are those of the
    # run prepared alone
    np.testing.assert_allclose(multi.tau_fit, np.concatenate([r.tau_fit for r in alone]),
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(multi.held, np.concatenate([r.held for r in alone]))
    kinds = ("viscous", "offset")
    fm = Identifier(robot, kinds=kinds, weighting="none").fit(multi)
    fs = [Identifier(robot, kinds=kinds, weighting="none").fit(r) for r in alone]
    own = [f._parts.states[0] for f in [fm, *fs]]   # the runs' states: their columns
    for key in ("viscous@joint2.fa", "offset@joint3.fa"):
        np.testing.assert_allclose(own[0].candidates_[key].X,
                                   np.concatenate([f.candidates_[key].X for f in own[1:]]),
                                   rtol=0, atol=1e-12)
    # the same model: least squares on the runs' samples stacked
    fm.add("viscous", "joint2", "fa")
    fm.add("offset", "joint1", "va")
    keys = fm.added_
    X = np.concatenate([np.concatenate([f.candidates_[k].X for k in keys], axis=2)[r.train]
                        for f, r in zip(own[1:], alone)])
    y = np.concatenate([(r.tau_fit - f._base_fit)[r.train] for f, r in zip(own[1:], alone)])
    ref = np.linalg.lstsq(X.reshape(-1, X.shape[2]), y.ravel(), rcond=None)[0]
    np.testing.assert_allclose(fm.fit_.theta, ref, rtol=1e-9)
    assert fm.fit_.theta[0] == pytest.approx(0.05, rel=0.1)   # the hidden viscous friction
    # nothing crosses a join: changing run 3 leaves every other run's samples unchanged
    other = generate(robot, [], duration=8.0, dt=2e-3, seed=99)[0]
    multi2 = prepare(five[:2] + [other] + five[3:], robot, **kw)
    seg = np.concatenate([np.full(r.fit_index.size, i) for i, r in enumerate(alone)])
    keep = seg != 2
    np.testing.assert_array_equal(multi2.tau_fit[keep], multi.tau_fit[keep])
    np.testing.assert_array_equal(multi2.dphi[multi.segments[0][0]:multi.segments[1][1]],
                                  multi.dphi[multi.segments[0][0]:multi.segments[1][1]])
    # control: one run made of the five appended is filtered across the joins (the test
    # above could fail)
    t, cols, t0 = [], {n: [] for n in five[0].names}, 0.0
    for m in five:
        t.append(m.t - m.t[0] + t0)
        t0 = t[-1][-1] + 2e-3
        for n in m.names:
            cols[n].append(m.channel(n))
    cat = prepare(Measurement(np.concatenate(t), {n: np.concatenate(v) for n, v in
                                                  cols.items()}), robot, **kw)
    j = multi.segments[1][0]
    near = (cat.fit_index > j - 200) & (cat.fit_index < j + 200)
    ta = cat.tau[cat.fit_index[near]]
    tb = multi.tau[np.clip(cat.fit_index[near], 0, multi.t.size - 1)]
    assert np.abs(ta - tb).max() > 1e-3


def test_dask_local_cluster_equals_local(robot, five, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    paths = []
    for i, m in enumerate(five):
        paths.append(write_measurement(m, tmp_path / f"run{i}.csv"))
    files = run_files([tmp_path])   # a folder of runs: its CSV files in name order
    assert files == paths
    readers = [partial(read_measurement, str(p)) for p in files]
    kw = {"held_out": None}
    local = prepare_runs(readers[:4], robot, validation=readers[4:], **kw)
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = prepare_runs(readers[:4], robot, validation=readers[4:], client=client, **kw)
    for name in ("t", "phi", "dphi", "ddphi", "tau", "fit_index", "held"):
        np.testing.assert_array_equal(getattr(remote, name), getattr(local, name))
    assert remote.meta["split"]["runs"] == local.meta["split"]["runs"]
    a = Identifier(robot).fit(local)
    a.ladder(3)
    b = Identifier(robot).fit(remote)
    b.ladder(3)
    sa, sb = _summary(a), _summary(b)
    assert sa["ranking"] == sb["ranking"] and sa["ladder"] == sb["ladder"]
    np.testing.assert_array_equal(sa["rms"], sb["rms"])
    np.testing.assert_array_equal(sa["theta"], sb["theta"])


def test_cli_several_runs_a_folder_of_runs_and_validate(robot, five, tmp_path, capsys):
    import json

    from pfva_dyn.cli.diagnose import main

    fit = tmp_path / "fit"
    fit.mkdir()
    files = [str(write_measurement(m, fit / f"run{i}.csv")) for i, m in enumerate(five[:4])]
    val = str(write_measurement(five[4], tmp_path / "val.csv"))
    outs = []
    for data in (files, [str(fit)]):   # the files, or the folder holding them
        js = tmp_path / f"r{len(outs)}.json"
        rc = main(["--robot", "arm3r", "--data", *data, "--validate", val, "--ladder", "3",
                   "--kinds", "viscous,coulomb,offset", "--json", str(js)])
        assert rc == 0
        outs.append(json.loads(js.read_text()))
    a, b = outs
    assert [g["added"] for g in a["ladder"]] == [g["added"] for g in b["ladder"]]
    assert "viscous@joint2.fa" in [g["added"] for g in a["ladder"]]
    assert a["final"]["rms"] == b["final"]["rms"]
    runs = a["run"]["split"]["runs"] if "run" in a and "split" in a["run"] else a["split"]["runs"]
    assert [r["role"] for r in runs] == ["fit"] * 4 + ["validation"]
    assert a["setup"]["data"] == files and a["setup"]["validate"] == [val]
    assert b["setup"]["warnings"] == []
    # a folder of runs with other files in it: they are named, not silently dropped
    (fit / "notes.txt").write_text("run log")
    capsys.readouterr()
    assert main(["--robot", "arm3r", "--data", str(fit), "--validate", val, "--ladder", "0",
                 "--kinds", "offset", "--json", str(tmp_path / "w.json")]) == 0
    out, err = capsys.readouterr()
    assert f"warning: {fit / 'notes.txt'}: not run files" in err
    assert "candidates (best first by held-out variance removed, each channel in units of its " \
        "noise floor)" in out
    w = json.loads((tmp_path / "w.json").read_text())
    assert w["setup"]["data"] == files and "notes.txt" in w["setup"]["warnings"][0]


def test_cli_scheduler_errors(robot, five, tmp_path, capsys, monkeypatch):
    import sys

    from pfva_dyn.cli.diagnose import main

    f = str(write_measurement(five[0], tmp_path / "a.csv"))
    rc = main(["--robot", "arm3r", "--data", f, "--scheduler", "host:1"])
    err = capsys.readouterr().err
    assert rc == 2 and "expected local:N or a Dask scheduler address" in err
    monkeypatch.setitem(sys.modules, "dask.distributed", None)   # dask not installed
    rc = main(["--robot", "arm3r", "--data", f, "--scheduler", "local:1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pip install 'dask[distributed]'" in err[0]
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        main(["--robot", "arm3r", "--data", str(tmp_path / "missing"), "--ladder", "0"])
    (tmp_path / "none").mkdir()
    with pytest.raises(FileNotFoundError, match="folder of runs"):
        main(["--robot", "arm3r", "--data", str(tmp_path / "none"), "--ladder", "0"])


def test_ranking_and_ladder_as_before_chunking(robot):
    """The numbers of the in-memory implementation before issue 14 (main at 11c4b7d: full-rate
    columns filtered whole), on a jittered 20 s run: unchanged to rounding."""
    m, _ = generate(robot, HIDDEN, duration=20.0, dt=2e-3, seed=7)
    idf = Identifier(robot)
    idf._bounded = False   # the numbers were made before the fits were bounded (issue 29)
    idf.fit(prepare(m, robot))
    idf.ladder(4)
    before = {
        "coulomb@joint1.va": 0.9999922508289008,
        "stribeck@joint1.va": 0.9999920904451935,
        "efficiency@joint1.va": 0.9940333549324752,
        "viscous@joint1.va": 0.6300594780391063,
        "coupled_viscous@joint1": 0.6309146309474879,
        "coupled_viscous[full]@joint1": 0.634512893968949,
        "position_ripple@joint1.va": 0.03703795035383639,
        "inertial@all": 0.0038615670241769484,
    }
    got = idf.initial_ranking_[:8]
    assert [d["key"] for d in got] == list(before)
    np.testing.assert_allclose([d["explained"] for d in got], list(before.values()),
                               rtol=1e-9, atol=1e-12)
    assert [g["added"] for g in idf.rungs_] == [None, "coulomb@joint1.va", "viscous@joint2.fa"]
    np.testing.assert_allclose([g["rms_total_heldout"] for g in idf.rungs_],
                               [0.11606408986133603, 0.00996782367708456, 0.0044917615029529245],
                               rtol=1e-9)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_read_only_the_needed_columns(five, tmp_path, suffix):
    m = five[0]
    extra = Measurement(m.t, {**{n: m.channel(n) for n in m.names},
                              "cabinet.temperature": np.full(m.t.size, 31.5)}, m.meta)
    p = write_measurement(extra, tmp_path / f"r{suffix}")
    full = read_measurement(p)
    got = read_measurement(p, columns=lambda c: not c.startswith("cabinet."))
    assert "cabinet.temperature" in full.names and got.names == m.names
    for n in m.names:   # the same numbers as the file's (CSV: shortest repr, exact)
        np.testing.assert_array_equal(got.channel(n), m.channel(n))
    np.testing.assert_array_equal(got.t, m.t)


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_sparse_signal_filtered_as_impulses_equals_the_whole_filter(robot, jitter):
    """The switch updates are zero but near reversals: filtered as impulse responses (and the
    segment ends in windows) they equal the whole filter, on both segments of a validated
    run, at its edges and at the join."""
    from pfva_dyn.diagnose.long.chunks import sparse_on_grid
    from pfva_dyn.diagnose.states.estimation import sample_states, to_run_grid

    ms = [generate(robot, [], duration=12.0, dt=2e-3, seed=s, jitter=jitter)[0] for s in (1, 2)]
    run = prepare(ms[0], robot, validation=ms[1])
    T = sample_states(run)[0].shape[0]
    rng = np.random.default_rng(0)
    S = np.unique(np.concatenate([rng.choice(T, 40, replace=False),
                                  [0, 1, 5, T - 3, T - 1, ms[0].t.size - 1, ms[0].t.size]]))
    vals = rng.normal(size=(S.size, 3))
    x = np.zeros((T, 3))
    x[S] = vals
    ref = run.on_grid(to_run_grid(run, x), chunk=0)
    np.testing.assert_allclose(sparse_on_grid(run, S, vals), ref, rtol=0,
                               atol=1e-12 * np.abs(ref).max())
    col = rng.integers(0, 5, S.size)
    v1 = rng.normal(size=S.size)
    x2 = np.zeros((T, 5))
    np.add.at(x2, (S, col), v1)
    ref2 = run.on_grid(to_run_grid(run, x2), chunk=0)
    np.testing.assert_allclose(sparse_on_grid(run, S, v1, col, 5), ref2, rtol=0,
                               atol=1e-12 * np.abs(ref2).max())


def test_dask_map_scatters_what_the_tasks_share():
    """The robot and options reach the workers as scattered data, never inside the task graph
    (a PFVA robot is tens of MB pickled): also for prepare's first call, which has one task,
    and per call (the options change between prepare's two calls)."""
    class Client:   # records what the map sends
        def __init__(self):
            self.scattered, self.tasks = [], []

        def scatter(self, x, hash=True):
            self.scattered.append(x)
            return ("future", len(self.scattered))

        def submit(self, fn, item, pure=True):
            self.tasks.append(item)
            return item

        def gather(self, futs):
            return futs

    rob, opts = object(), {"cutoff_hz": None}
    c = Client()
    mapper = _dask_map(c)
    mapper(None, [("run1.csv", rob, opts, "run 1 of 3")])
    assert c.scattered == [rob, opts] and c.tasks[0] == ("run1.csv", ("future", 1),
                                                         ("future", 2), "run 1 of 3")
    opts["cutoff_hz"] = 2.0   # prepare fixes the shared cutoff between its calls
    runs = [object(), object()]
    mapper(None, [(r, rob, opts, f"run {i}") for i, r in enumerate(runs, 2)])
    assert c.scattered[2:] == [rob, opts]   # sent again: the options may have changed
    assert [t[0] for t in c.tasks[1:]] == runs and {t[1] for t in c.tasks[1:]} == {("future", 3)}


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_sparse_columns_equal_the_dense_ones(robot, jitter):
    """The switch groups' columns formed a few at a time over the rows they reach (a sparse
    matrix) equal the dense impulse responses, at the edges and the join of a validated run
    too, for groups in any order."""
    from pfva_dyn.diagnose.long.chunks import sparse_columns, sparse_on_grid
    from pfva_dyn.diagnose.states.estimation import sample_states

    ms = [generate(robot, [], duration=12.0, dt=2e-3, seed=s, jitter=jitter)[0] for s in (3, 4)]
    run = prepare(ms[0], robot, validation=ms[1])
    T = sample_states(run)[0].shape[0]
    rng = np.random.default_rng(1)
    S = np.unique(np.concatenate([rng.choice(T, 300, replace=False),
                                  [0, 2, T - 2, T - 1, ms[0].t.size - 1, ms[0].t.size]]))
    col = np.sort(rng.integers(0, 40, S.size))   # groups in time, as the switch's
    col[::7] = rng.integers(0, 40, col[::7].size)   # and some far apart
    v = rng.normal(size=S.size)
    ref = sparse_on_grid(run, S, v, col, 41)
    got = sparse_columns(run, S, v, col, 41, per=6)
    assert got.shape == ref.shape and got.nnz < ref.size
    np.testing.assert_allclose(got.toarray(), ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    assert not got[:, 40].nnz   # an empty group stays empty
