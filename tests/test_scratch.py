"""A long run's full-rate states and torques kept on disk (diagnose/long/scratch.py).

* A spilled run (``prepare(spill=...)``) is diagnosed to the same numbers, bit for bit, as the
  run in memory: uniform, irregular (its raw-time states spilled too) and with output
  encoders; as ranks too.
* The files leave nothing behind: unlinked once mapped, their folder removed with the run.
* Releasing a mapping gives its pages back (the resident memory of a long run is its
  windows'), and reading again gives the same values.
* Bad spill settings are refused, naming the value.
"""

from __future__ import annotations

import gc
import sys

import numpy as np
import pytest

from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.diagnose.long.scratch import Scratch, mapped, spill_wanted, take
from pfva_dyn.diagnose.runs.shards import fit_shards
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb, Viscous

HIDDEN = [Viscous("joint2", "fa", 0.05), Coulomb("joint1", "va", 0.3, 0.3)]


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


def _ladder(robot, run):
    idf = Identifier(robot).fit(run)
    idf.ladder()
    return idf


@pytest.mark.parametrize("kind", ["uniform", "irregular", "encoders"])
def test_a_spilled_run_gives_the_same_diagnosis(robot, kind, tmp_path, monkeypatch):
    import pfva_dyn._scratch as low
    import pfva_dyn.diagnose.library.candidates as cb

    m, _ = generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=41,
                    jitter=0.3 if kind == "irregular" else 0.0,
                    output_encoder=kind == "encoders")
    a = _ladder(robot, prepare(m, robot, spill=False))
    run = prepare(m, robot, spill=tmp_path)
    assert all(isinstance(x, np.memmap) for x in (run.t, run.phi, run.tau))
    assert run.meta["spilled"]["bytes"] > 0
    assert (run.sampling is not None) == (kind == "irregular")
    assert isinstance(run.theta_meas, np.memmap) == (kind == "encoders")
    # every candidate's columns in files, and every file read in pieces of a few rows
    monkeypatch.setattr(cb, "KEEP_BYTES", 0)
    monkeypatch.setattr(low, "PIECE_BYTES", 4096)
    b = _ladder(robot, run)
    own = b._parts.states[0].candidates_   # the run's state: its candidates' columns
    kept = [c for c in own.values() if c.__dict__.get("Xc") is not None]
    assert kept and all(mapped(c.Xc) for c in kept)
    regs = [c.__dict__["_fac"][0] for c in own.values() if "_fac" in c.__dict__]
    assert regs and all(mapped(y.packed) for y in regs)   # the joint torque regressor too
    assert [g["added"] for g in b.rungs_] == [g["added"] for g in a.rungs_] \
        == [None, "coulomb@joint1.va", "viscous@joint2.fa"]
    np.testing.assert_array_equal(b.fit_.theta, a.fit_.theta)
    np.testing.assert_array_equal(b.fit_.sd, a.fit_.sd)
    np.testing.assert_array_equal(b.residual(), a.residual())
    np.testing.assert_array_equal(b.predict(), a.predict())
    if kind == "irregular":   # the states at the raw times are kept on disk too
        assert all(isinstance(x, np.memmap) for x in run._cache["raw_states"])
    with pytest.raises(ValueError, match="read-only"):   # nothing writes into the run
        run.phi[0, 0] = 1.0


def test_ranks_of_spilled_runs_give_the_same_model(robot):
    runs = [generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=50 + s)[0] for s in range(2)]
    a = fit_shards(runs, robot, ladder=True, spill=False)
    b = fit_shards(runs, robot, ladder=True, spill=True)
    assert [g["added"] for g in b.rungs_] == [g["added"] for g in a.rungs_]
    np.testing.assert_array_equal(b.fit_.theta, a.fit_.theta)
    np.testing.assert_array_equal(b.residual(), a.residual())


def test_the_files_leave_nothing_behind(robot, tmp_path):
    m, _ = generate(robot, HIDDEN, duration=2.0, dt=2e-3, seed=42)
    ref = prepare(m, robot, spill=False)
    run = prepare(m, robot, spill=tmp_path)
    assert run.meta["spilled"]["folder"] == str(tmp_path)
    assert sorted(run.meta["spilled"]["fields"]) == ["ddphi", "dphi", "phi", "tau"]
    if sys.platform != "win32":   # unlinked as soon as mapped: the mappings hold the data
        gc.collect()
        assert list(tmp_path.iterdir()) == []
    for k in ("phi", "dphi", "ddphi", "tau"):
        np.testing.assert_array_equal(getattr(run, k), getattr(ref, k))
    del run
    gc.collect()
    assert list(tmp_path.iterdir()) == []


def test_a_handed_over_run_is_emptied_as_it_is_used(robot):
    from pfva_dyn.diagnose.states import handover

    m, _ = generate(robot, HIDDEN, duration=2.0, dt=2e-3, seed=42, jitter=0.0)
    names = set(m.columns)
    ref = prepare(m, robot)
    assert set(m.columns) == names   # a run that is not handed over is left as it is
    h = handover(m)
    run = prepare(h, robot)
    used = {c for c in names if c.endswith((".q", ".tau"))}
    assert used and not used & set(m.columns)   # its angles and torques were dropped
    np.testing.assert_array_equal(run.tau, ref.tau)
    np.testing.assert_array_equal(run.ddphi, ref.ddphi)
    with pytest.raises(RuntimeError, match="once"):
        h()


def _rss_file_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("RssFile:"):
                return int(line.split()[1])
    raise RuntimeError("no RssFile line")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_release_gives_the_pages_back(tmp_path):
    x = np.random.default_rng(0).standard_normal((1 << 20, 8))   # 64 MB
    sc = Scratch(tmp_path)
    y = sc.put("x", x)
    s0 = float(y.sum())                 # every page read
    before = _rss_file_kb()
    sc.release()
    after = _rss_file_kb()
    assert before - after > 0.8 * x.nbytes / 1024   # at least 80 % of 64 MB given back
    assert float(y.sum()) == s0 == float(x.sum())   # read again, the same values
    np.testing.assert_array_equal(y, x)
    from types import SimpleNamespace

    run = SimpleNamespace(phi=y, _cache={})   # rows read in pieces, pages released
    idx = np.arange(3, x.shape[0], 50)
    np.testing.assert_array_equal(take(run, y, idx), x[idx])
    np.testing.assert_array_equal(take(run, y, idx[::-1]), x[idx[::-1]])
    mask = np.zeros(x.shape[0], bool)
    mask[idx] = True
    np.testing.assert_array_equal(take(run, y, mask), x[mask])
    assert _rss_file_kb() - after < 0.3 * x.nbytes / 1024
    f = sc.put("f", np.asfortranarray(x[:1000, :3]))   # a column-major array keeps its order
    assert f.flags.f_contiguous and not f.flags.c_contiguous
    np.testing.assert_array_equal(f, x[:1000, :3])


def test_bad_spill_settings_are_refused(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="spill=.*does-not-exist.*does not exist"):
        spill_wanted(str(tmp_path / "does-not-exist"), 10)
    with pytest.raises(ValueError, match="scratch=.*nowhere.*does not exist"):
        spill_wanted(True, 10, tmp_path / "nowhere")
    with pytest.raises(TypeError, match="spill=3"):
        spill_wanted(3, 10)
    assert spill_wanted(False, 1 << 40) is None
    assert spill_wanted(tmp_path, 0) == tmp_path
    assert spill_wanted(True, 0, tmp_path) == tmp_path
    monkeypatch.setenv("PFVA_SPILL_BYTES", "100")
    assert spill_wanted(None, 100) is None
    monkeypatch.setenv("PFVA_SCRATCH", str(tmp_path))
    assert spill_wanted(None, 101) == tmp_path
    monkeypatch.setenv("PFVA_SPILL_BYTES", "lots")
    with pytest.raises(ValueError, match="PFVA_SPILL_BYTES='lots'"):
        spill_wanted(None, 10)


def test_the_command_line_spills_to_the_same_report(robot, tmp_path, capsys, monkeypatch):
    import json

    from pfva_dyn.cli.diagnose import main
    from pfva_dyn.measure import write_measurement

    m, _ = generate(robot, HIDDEN, duration=8.0, dt=2e-3, seed=43)
    f = str(write_measurement(m, tmp_path / "run.parquet"))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setenv("PFVA_PROGRESS_AFTER", "0")
    out = {}
    for when in ("never", "always"):
        js = tmp_path / f"{when}.json"
        assert main(["--robot", "arm3r", "--data", f, "--ladder", "3", "--spill", when,
                     "--scratch", str(scratch), "--json", str(js)]) == 0
        out[when] = json.loads(js.read_text())
        err = capsys.readouterr().err
        assert ("are in files in " + str(scratch) in err) == (when == "always")
    a, b = out["never"], out["always"]
    assert [g["added"] for g in a["ladder"]] == [g["added"] for g in b["ladder"]] \
        == [None, "coulomb@joint1.va", "viscous@joint2.fa"]
    assert a["final"] == b["final"] and a["candidates"] == b["candidates"]
    assert list(scratch.iterdir()) == []   # nothing left behind
    assert main(["--robot", "arm3r", "--data", f, "--scratch", str(tmp_path / "no")]) == 2
    assert "--scratch" in capsys.readouterr().err


@pytest.mark.parametrize("fmt", ["parquet", "csv", "irregular"])
def test_a_log_read_into_files_is_prepared_to_the_same_arrays(robot, fmt, tmp_path,
                                                              monkeypatch):
    """A long log read into scratch files (``read_measurement(store=...)``: Parquet and a plain
    CSV, column by column) holds the same columns, mapped, with ``t`` in memory; prepared
    spilled (every state made column by column into files) it gives the in-memory run's
    arrays bit for bit, also resampled from irregular times, and leaves no file behind."""
    from pfva_dyn.diagnose.long.scratch import read_store
    from pfva_dyn.measure import read_measurement, write_measurement

    m, _ = generate(robot, HIDDEN, duration=6.0, dt=2e-3, seed=44,
                    jitter=0.3 if fmt == "irregular" else 0.0, output_encoder=True)
    f = write_measurement(m, tmp_path / ("run.csv" if fmt == "csv" else "run.parquet"))
    ref = read_measurement(f)
    root = tmp_path / "scratch"
    root.mkdir()
    monkeypatch.delenv("PFVA_SPILL_BYTES", raising=False)   # automatic: a short run stays
    store = read_store(f, "always", root)
    assert read_store(f, "never", root) is None and read_store(f, None, root) is None
    got = read_measurement(f, store=store)
    assert got.names == ref.names and not mapped(got.t)
    for c in ref.names:
        assert mapped(got.channel(c)), c
        np.testing.assert_array_equal(got.channel(c), ref.channel(c))
    a = prepare(ref, robot, spill=False)
    b = prepare(got, robot, spill=root)
    assert b.meta["spilled"]["fields"] == ["phi", "dphi", "ddphi", "tau", "theta_meas"]
    for k in ("phi", "dphi", "ddphi", "tau", "theta_meas"):
        assert isinstance(getattr(b, k), np.memmap), k
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k))
    assert b.meta["state_estimation"] == a.meta["state_estimation"]
    assert b.meta["noise"] == a.meta["noise"]
    del got, store, b
    gc.collect()
    assert list(root.iterdir()) == []


def test_columns_and_joins_in_files_equal_those_in_memory(robot, tmp_path):
    """Columns set one at a time are the same (T, k) array in memory and in a file; a stack
    with a missing column fills it with NaN; several spilled runs are joined in a file
    (``Scratch.concat``) to the arrays of the runs joined in memory."""
    from pfva_dyn.diagnose.long.scratch import Columns

    rng = np.random.default_rng(2)
    x = rng.normal(size=(1000, 3))
    sc = Scratch(tmp_path)
    mem, fil = Columns(1000, 3), Columns(1000, 3, sc, "x")
    for k in range(3):
        mem[k], fil[k] = x[:, k], x[:, k]
    np.testing.assert_array_equal(fil[1], x[:, 1])
    a, b = mem.array(), fil.array()
    assert isinstance(b, np.memmap) and b.flags.c_contiguous
    np.testing.assert_array_equal(a, x)
    np.testing.assert_array_equal(b, x)
    s = sc.stack("s", [x[:, 0], None], rows=64)
    np.testing.assert_array_equal(s[:, 0], x[:, 0])
    assert np.isnan(s[:, 1]).all()
    np.testing.assert_array_equal(sc.concat("c", [x, b], rows=77), np.concatenate([x, x]))
    with pytest.raises(IndexError, match="column 2 of y was not set"):
        Columns(5, 3, sc, "y")[2]
    runs = [generate(robot, HIDDEN, duration=4.0, dt=2e-3, seed=s, output_encoder=s == 46)[0]
            for s in (45, 46)]
    r0 = prepare(runs, robot, spill=False)
    r1 = prepare(runs, robot, spill=tmp_path)
    assert r1.meta["spilled"]["fields"] == ["phi", "dphi", "ddphi", "tau", "theta_meas"]
    assert r1.meta["spilled"]["bytes"] == sum(getattr(r1, k).nbytes for k in
                                              r1.meta["spilled"]["fields"])
    for k in ("t", "phi", "dphi", "ddphi", "tau", "theta_meas"):
        assert isinstance(getattr(r1, k), np.memmap), k
        np.testing.assert_array_equal(getattr(r1, k), getattr(r0, k))
