"""Tests for pfva_dyn.measure: format, validation, column maps, resampling, derivatives."""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfva_dyn.measure import (
    PANDA_GAZ2019_MAP,
    ColumnMap,
    Measurement,
    MeasurementError,
    MissingChannelError,
    check_channels,
    estimate_derivatives,
    filter_columns,
    looks_like_degrees,
    panda_gaz2019_map,
    read_measurement,
    require,
    required_channels,
    resample,
    uniform_dt,
    validate,
    write_measurement,
)

W = 2 * np.pi * 0.5  # test signal: q = sin(W t) [rad]


def _run(n: int = 50, seed: int = 0) -> Measurement:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n))
    return Measurement.from_arrays(
        t,
        {
            "joint1.va.q": rng.standard_normal(n) * 50.0,  # motor side: may be large
            "joint1.fa.tau": rng.standard_normal(n) / 3.0,
            "joint4.q": np.sin(W * t) + 1e-7 * rng.standard_normal(n),
            "wrench.tool.fx": rng.standard_normal(n) * 1e-9,
        },
        meta={"robot": "urdf/two_link.urdf", "noise": {"joint4.q": 1e-7}, "k": [1, 2.5, None]},
    )


def _assert_same(a: Measurement, b: Measurement) -> None:
    assert a.names == b.names
    assert np.array_equal(a.t, b.t)
    for n in a.names:
        assert a.channel(n).tobytes() == b.channel(n).tobytes(), n  # bit-exact
    assert a.meta == b.meta


def _write_csv(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------------------ object helpers


def test_measurement_helpers():
    m = _run(40)
    assert len(m) == 40 and m.names[0] == "joint1.va.q" and m.has("t") and "joint4.q" in m
    assert m.stack(["t", "joint4.q"]).shape == (40, 2)
    np.testing.assert_array_equal(m.stack(["joint4.q"])[:, 0], m.channel("joint4.q"))
    d = m.to_dict()
    assert list(d) == ["t", *m.names] and np.array_equal(d["t"], m.t)
    part = m.slice(10, 20)
    assert len(part) == 10 and part.t[0] == m.t[10] and part.meta["rows"] == [10, 20]
    assert part.slice(2, 5).meta["rows"] == [12, 15]
    with pytest.raises(MissingChannelError, match=r"'joint4\.dq'.*similar: 'joint4\.q'"):
        m.channel("joint4.dq")
    with pytest.raises(KeyError):  # MissingChannelError is a KeyError too
        m.stack(["nope"])
    with pytest.raises(MeasurementError, match=r"column 'x' has shape \(3,\)"):
        Measurement.from_arrays([0.0, 1.0], {"x": [1.0, 2.0, 3.0]})


@pytest.mark.parametrize("held_out", [0.3, 0.5, 0.1])
def test_split_by_time_and_samples(held_out):
    t = np.arange(1001) * 0.01  # 10 s
    m = Measurement.from_arrays(t, {"a.tau": t**2})
    train, held = m.split(held_out)
    assert len(train) + len(held) == len(m)
    assert train.t[-1] < (1 - held_out) * 10 <= held.t[0] + 1e-12
    assert held.duration == pytest.approx(held_out * 10, abs=0.011)
    tr, he = m.split(held_out, by="samples")
    assert len(he) == round(held_out * 1001)
    with pytest.raises(MeasurementError, match="held_out must be in"):
        m.split(1.0)


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(st.floats(1e-4, 1.0), min_size=2, max_size=60),
    frac=st.floats(0.01, 0.99),
)
def test_split_property(steps, frac):
    t = np.concatenate([[0.0], np.cumsum(steps)])
    m = Measurement.from_arrays(t, {"x.q": np.arange(t.size, dtype=float)})
    try:
        train, held = m.split(frac)
    except MeasurementError as exc:
        assert "empty part" in str(exc)
        return
    assert len(train) >= 1 and len(held) >= 1
    np.testing.assert_array_equal(np.concatenate([train.t, held.t]), m.t)
    t_split = t[0] + (1 - frac) * (t[-1] - t[0])
    assert train.t[-1] < t_split <= held.t[0]


# ------------------------------------------------------------------------------ round trips


def test_csv_round_trip_exact_with_meta(tmp_path):
    m = _run(200)
    p = write_measurement(m, tmp_path / "run.csv")
    assert (tmp_path / "run.csv.meta.json").is_file()
    assert sorted(os.listdir(tmp_path)) == ["run.csv", "run.csv.meta.json"]  # no temp files
    header = (tmp_path / "run.csv").read_text().splitlines()[0]
    assert header == "t,joint1.va.q,joint1.fa.tau,joint4.q,wrench.tool.fx"
    back = read_measurement(p)
    _assert_same(m, back)
    # the sidecar is never required, and the shorter name is read too
    (tmp_path / "run.csv.meta.json").rename(tmp_path / "run.meta.json")
    assert read_measurement(p).meta == m.meta
    (tmp_path / "run.meta.json").unlink()
    assert read_measurement(p).meta == {}


def test_parquet_round_trip_exact_with_meta(tmp_path):
    m = _run(200)
    p = write_measurement(m, tmp_path / "run.parquet")
    assert sorted(os.listdir(tmp_path)) == ["run.parquet"]
    _assert_same(m, read_measurement(p))
    import pyarrow.parquet as pq

    md = pq.read_table(p).schema.metadata
    assert json.loads(md[b"pfva_meta"]) == m.meta


def test_failed_write_leaves_old_file(tmp_path):
    p = write_measurement(_run(10), tmp_path / "run.csv")
    before = p.read_bytes()
    bad = _run(20)
    bad.meta["obj"] = object()
    with pytest.raises(MeasurementError, match="JSON"):
        write_measurement(bad, p)
    assert p.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["run.csv", "run.csv.meta.json"]


def test_parquet_without_pyarrow_names_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(ImportError, match=r"pfva-dyn\[parquet\]"):
        write_measurement(_run(5), tmp_path / "run.parquet")


_names = st.lists(
    st.text(alphabet="abcxyz019._", min_size=1, max_size=8).filter(lambda s: s != "t"),
    max_size=4,
    unique=True,
)
_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    times=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=25, unique=True),
    names=_names,
    data=st.data(),
    note=st.dictionaries(st.text(max_size=5), st.one_of(_finite, st.integers(), st.text()),
                         max_size=3),
)
def test_round_trip_property(times, names, data, note):
    t = np.sort(np.asarray(times))
    cols = {n: np.asarray(data.draw(st.lists(_finite, min_size=t.size, max_size=t.size)))
            for n in names}
    m = Measurement.from_arrays(t, cols, meta={"note": note})
    with tempfile.TemporaryDirectory() as d:
        for name in ("r.csv", "r.parquet"):
            back = read_measurement(write_measurement(m, Path(d) / name), degrees_ok=True)
            _assert_same(m, back)


# ------------------------------------------------------------------------------ validation


def test_missing_required_channels(tmp_path):
    p = write_measurement(_run(10), tmp_path / "run.csv")
    # each missing channel named once, with the similar present names after it
    with pytest.raises(MissingChannelError,
                       match=r"channel\(s\): 'joint1\.fa\.q' \(similar: [^)]*\), 'joint4\.tau'"):
        read_measurement(p, required=["joint1.va.q", "joint1.fa.q", "joint4.tau"])
    with pytest.raises(MeasurementError, match="missing required channel"):
        require(_run(5), required_channels(["joint1"], ["joint4"]))
    assert required_channels(["j1"], ["j4"], derivatives=True)[:3] == [
        "j1.va.q", "j1.va.dq", "j1.va.ddq"]


def test_time_not_increasing_names_row_and_line(tmp_path):
    p = _write_csv(tmp_path / "r.csv", "t,a.tau\n0.0,1\n0.1,2\n0.05,3\n0.2,4\n")
    with pytest.raises(MeasurementError,
                       match=r"not increasing: row 2 \(file line 4\) t = 0\.05 s after row 1"):
        read_measurement(p)
    p = _write_csv(tmp_path / "n.csv", "t,a.tau\n0.0,1\nnan,2\n")
    with pytest.raises(MeasurementError, match=r"column 't' has non-finite value nan at row 1"):
        read_measurement(p)


def test_nan_and_inf_name_column_and_row(tmp_path):
    p = _write_csv(tmp_path / "r.csv", "t,a.q,b.tau\n0,0.1,1\n1,0.2,2\n2,0.3,inf\n3,nan,nan\n")
    with pytest.raises(MeasurementError,
                       match=r"column 'b\.tau' has inf at row 2 \(file line 4\) \(t = 2\.0 s\); "
                             r"2 non-finite value\(s\) in this column; also non-finite: "
                             r"\['a\.q'\]"):
        read_measurement(p)
    m = Measurement.from_arrays([0, 1, 2], {"a.q": [0.0, np.nan, 0.0]})
    with pytest.raises(MeasurementError, match=r"column 'a\.q' has nan at row 1 \(t = 1\.0 s\)"):
        validate(m)


def test_unreadable_cell_and_ragged_row(tmp_path):
    p = _write_csv(tmp_path / "r.csv", "t,a.q\n0,0.1\n1,\n")
    with pytest.raises(MeasurementError, match=r"column 'a\.q' row 1 \(file line 3\).*''"):
        read_measurement(p)
    p = _write_csv(tmp_path / "s.csv", "t,a.q\n0,0.1\n1,0.2,7\n")
    with pytest.raises(MeasurementError, match=r"row 1 \(file line 3\) has 3 fields, expected 2"):
        read_measurement(p)
    with pytest.raises(MissingChannelError, match="no time column 't'"):
        read_measurement(_write_csv(tmp_path / "u.csv", "time,a.q\n0,1\n"))


def test_gap_detection(tmp_path):
    t = np.r_[np.arange(100) * 1e-3, 0.5 + np.arange(100) * 1e-3]
    m = Measurement.from_arrays(t, {"a.q": np.zeros_like(t)})
    p = write_measurement(m, tmp_path / "g.csv")
    assert len(read_measurement(p)) == 200  # no limit given: accepted
    with pytest.raises(MeasurementError,
                       match=r"1 gap\(s\) longer than max_gap = 0\.01 s: 0\.401 s between row 99 "
                             r"\(file line 101\) \(t = 0\.099 s\) and row 100 .*\(t = 0\.5 s\)"):
        read_measurement(p, max_gap=0.01)
    with pytest.raises(MeasurementError, match="between row 99"):
        resample(m)  # default max_gap = 10 * dt: never interpolated across


def test_degrees_heuristic(tmp_path):
    t = np.arange(500) * 1e-3
    deg = 170.0 * np.sin(W * t)
    m = Measurement.from_arrays(t, {"joint2.q": deg})
    with pytest.raises(MeasurementError,
                       match=r"column 'joint2\.q' looks like degrees: max \|q\| = 1[67]\d\.?\d* "
                             r"at row \d+ exceeds 12\.57 rad"):
        validate(m)
    assert validate(m, degrees_ok=True) is m
    # radians pass; motor-side shafts may turn many times
    validate(Measurement.from_arrays(t, {"joint2.q": np.deg2rad(deg), "j.va.q": 300 * t}))
    # whole numbers (degrees or raw counts) are flagged even on a motor shaft
    counts = Measurement.from_arrays(t[:4], {"j.fa.q": [0.0, 1.0, 2.0, 3.0]})
    with pytest.raises(MeasurementError, match=r"'j\.fa\.q' looks like degrees: all values are "
                                               r"whole numbers \(e\.g\. 0 at row 0\)"):
        validate(counts)
    assert looks_like_degrees("j.tau", deg) is None  # only angle columns
    p = write_measurement(m, tmp_path / "d.csv")
    with pytest.raises(MeasurementError, match="looks like degrees"):
        read_measurement(p)


def test_check_channels_names_missing_and_unexpected():
    m = _run(5)
    check_channels(m, ["t", *m.names])
    with pytest.raises(MeasurementError,
                       match=r"expected 4 channels, got 4; missing: \['joint4\.tau'\]; "
                             r"unexpected: \['wrench\.tool\.fx'\]"):
        check_channels(m, ["joint1.va.q", "joint1.fa.tau", "joint4.q", "joint4.tau"])
    check_channels(m, ["joint4.q"], allow_extra=True)


# ------------------------------------------------------------------------------ duplicates


def test_duplicate_time_policy(tmp_path):
    text = "t,a.q,b.tau\n0,0.1,1\n0,0.1,1\n0.001,0.2,2\n0.002,0.3,3\n0.002,0.3,3\n0.003,0.4,4\n"
    p = _write_csv(tmp_path / "d.csv", text)
    with pytest.raises(MeasurementError,
                       match=r"repeats time stamps \(pass duplicates='drop' or 'first' to "
                             r"read_measurement\).*rows 0 \(file line 2\) and 1 \(file line 3\) "
                             r"at t = 0\.0 s; rows 3 .* and 4"):
        read_measurement(p)
    m = read_measurement(p, duplicates="drop")
    assert len(m) == 4
    np.testing.assert_array_equal(m.t, [0, 0.001, 0.002, 0.003])
    assert m.meta["duplicates"] == {"policy": "drop", "count": 2, "dropped_rows": [1, 4]}
    # repeated stamp with different values: "drop" refuses, "first" keeps the first row
    p2 = _write_csv(tmp_path / "e.csv", "t,a.q,b.tau\n0,0.1,1\n0.001,0.2,2\n0.001,0.2,2.5\n")
    with pytest.raises(MeasurementError, match=r"rows 1 .* and 2 .* share t = 0\.001 s but differ "
                                               r"in column 'b\.tau' \(2\.0 vs 2\.5\)"):
        read_measurement(p2, duplicates="drop")
    m2 = read_measurement(p2, duplicates="first")
    np.testing.assert_array_equal(m2.channel("b.tau"), [1.0, 2.0])
    assert m2.meta["duplicates"]["dropped_rows"] == [2]
    # a later error names the source row, not the row after dropping
    p3 = _write_csv(tmp_path / "f.csv", "t,a.q\n0,0.1\n0,0.1\n0.001,nan\n")
    with pytest.raises(MeasurementError, match=r"has nan at row 2 \(file line 4\)"):
        read_measurement(p3, duplicates="drop")


# ------------------------------------------------------------------------------ column maps


def test_column_map_scale_degrees_time_units(tmp_path):
    rng = np.random.default_rng(1)
    n = 30
    t_ms = np.arange(n) * 2.0
    ang_deg = 90 * np.sin(W * t_ms / 1000)
    cur = rng.standard_normal(n)
    with (tmp_path / "log.csv").open("w") as fh:
        fh.write("time_ms,angle_1,current_1,junk\n")
        for row in zip(t_ms, ang_deg, cur, cur, strict=True):
            fh.write(",".join(repr(float(x)) for x in row) + "\n")
    cmap = {
        "time": {"source": "time_ms", "scale": 1e-3},
        "columns": {
            "joint1.q": {"source": "angle_1", "offset": 0.0},
            "joint1.tau": {"source": "current_1", "scale": "0.05*100"},  # kt [N m/A] * gear
            "joint1.fa.tau": {"source": "current_1", "scale": [0.05, 100, 0.5]},
        },
        "degrees": ["joint1.q"],
        "meta": {"robot": "arm.urdf"},
    }
    m = read_measurement(tmp_path / "log.csv", column_map=cmap)
    assert m.names == ["joint1.q", "joint1.tau", "joint1.fa.tau"]  # "junk" not kept
    np.testing.assert_allclose(m.t, t_ms / 1000, rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.channel("joint1.q"), np.deg2rad(ang_deg), rtol=1e-15)
    np.testing.assert_allclose(m.channel("joint1.tau"), cur * 5.0, rtol=1e-15)
    np.testing.assert_allclose(m.channel("joint1.fa.tau"), cur * 2.5, rtol=1e-15)
    assert m.meta["robot"] == "arm.urdf" and m.meta["column_map"]["degrees"] == ["joint1.q"]
    # without the degrees entry the check catches it
    cmap.pop("degrees")
    with pytest.raises(MeasurementError, match=r"'joint1\.q' looks like degrees"):
        read_measurement(tmp_path / "log.csv", column_map=cmap)
    cmap["columns"]["joint1.tau"]["source"] = "current_9"
    with pytest.raises(MeasurementError, match=r"source column 'current_9' for 'joint1\.tau' not "
                                               r"found; columns: \[time_ms, angle_1"):
        read_measurement(tmp_path / "log.csv", column_map=cmap)


def test_column_map_headerless_and_toml(tmp_path):
    data = "# exported\n0.0;0.5;-1.0\n0.01;0.6;-1.5\n0.02;0.7;-2.0\n"
    (tmp_path / "raw.txt").write_text(data)
    (tmp_path / "map.toml").write_text(
        'header = false\ndelimiter = ";"\ncomment = "#"\n'
        '[time]\nsource = 0\n'
        '[columns."j.q"]\nsource = 1\n'
        '[columns."j.tau"]\nsource = 2\nscale = "-2"\noffset = 0.5\n'
    )
    m = read_measurement(tmp_path / "raw.txt", column_map=tmp_path / "map.toml")
    np.testing.assert_allclose(m.t, [0, 0.01, 0.02])
    np.testing.assert_allclose(m.channel("j.q"), [0.5, 0.6, 0.7])
    np.testing.assert_allclose(m.channel("j.tau"), [2.5, 3.5, 4.5])
    bad = ColumnMap.from_dict({"header": False, "delimiter": ";", "comment": "#",
                               "time": 0, "columns": {"j.q": 7}})
    with pytest.raises(MeasurementError, match=r"source index 7 for 'j\.q' is out of range "
                                               r"\(3 columns\)"):
        read_measurement(tmp_path / "raw.txt", column_map=bad)
    # synthesized time for logs without one
    m2 = read_measurement(tmp_path / "raw.txt", column_map={
        "header": False, "delimiter": ";", "comment": "#", "time": {"dt": 0.5, "start": 1.0},
        "columns": {"j.q": 1}})
    np.testing.assert_allclose(m2.t, [1.0, 1.5, 2.0])


def test_column_map_multi_file_reshape(tmp_path):
    rng = np.random.default_rng(2)
    n, k = 12, 3
    t = np.arange(n) * 1e-3
    q = rng.uniform(-1, 1, (n, k))
    folder = tmp_path / "log"
    folder.mkdir()
    np.savetxt(folder / "time.txt", t)
    np.savetxt(folder / "pos.txt", q.ravel(), fmt="%.17g")  # one number per line, row-major
    cmap = {
        "files": {"time": "time.txt", "pos": {"path": "pos.txt", "shape": [-1, k]}},
        "time": {"file": "time", "index": 0},
        "columns": {f"j{i + 1}.q": {"file": "pos", "index": i} for i in range(k)},
    }
    m = read_measurement(folder, column_map=cmap)
    np.testing.assert_array_equal(m.stack([f"j{i + 1}.q" for i in range(k)]), q)
    # JSON map file: paths relative to the map's folder
    (tmp_path / "map.json").write_text(json.dumps({**cmap, "base_dir": "log"}))
    m2 = read_measurement(None, column_map=tmp_path / "map.json")
    np.testing.assert_array_equal(m2.channel("j3.q"), q[:, 2])
    np.savetxt(folder / "pos.txt", q.ravel()[:-3])
    with pytest.raises(MeasurementError, match=r"different lengths \(12 rows: \['t'\]; 11 rows"):
        read_measurement(folder, column_map=cmap)
    np.savetxt(folder / "pos.txt", q.ravel()[:-1])
    with pytest.raises(MeasurementError, match=r"file 'pos'.*cannot reshape 35 numbers to \[-1, 3"):
        read_measurement(folder, column_map=cmap)


def test_panda_map_shape():
    assert len(PANDA_GAZ2019_MAP["columns"]) == 21
    cm = panda_gaz2019_map([f"j{i}" for i in range(7)])
    assert "j6.tau" in cm.columns and cm.columns["j6.tau"].source == 6
    assert cm.duplicates == "drop"
    with pytest.raises(MeasurementError, match="7 joints"):
        panda_gaz2019_map(["a", "b"])


# ------------------------------------------------------------------------------ resampling


@pytest.mark.parametrize("method,tol", [("linear", 5e-6), ("cubic", 1e-9), ("pchip", 5e-6)])
def test_resample_irregular_steps(method, tol):
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.7e-3, 1.5e-3, 4000))])
    m = Measurement.from_arrays(t, {"j.q": np.sin(W * t)}, meta={"robot": "x"})
    assert not m.is_uniform()
    r = resample(m, 1e-3, method=method)
    assert r.is_uniform() and uniform_dt(r) == pytest.approx(1e-3, rel=1e-9)
    assert r.t[0] == t[0] and r.t[-1] <= t[-1] < r.t[-1] + 1e-3
    assert np.max(np.abs(r.channel("j.q") - np.sin(W * r.t))) < tol
    assert r.meta["robot"] == "x"
    assert r.meta["resample"]["method"] == method and r.meta["resample"]["dt"] == 1e-3
    assert r.meta["resample"]["source_max_dt"] <= 1.5e-3
    rd = resample(m)  # default: the median step
    assert uniform_dt(rd) == pytest.approx(np.median(np.diff(t)), rel=1e-9)


# ------------------------------------------------------------------------------ derivatives


def _sine(fs: float = 1000.0, seconds: float = 6.0, noise: float = 1e-5) -> Measurement:
    rng = np.random.default_rng(4)
    t = np.arange(int(seconds * fs)) / fs
    q = np.sin(W * t) + noise * rng.standard_normal(t.size)
    return Measurement.from_arrays(t, {"j.q": q, "j.tau": np.cos(W * t)})


@pytest.mark.parametrize(
    "kw,tol_dq,tol_ddq",
    [
        ({"method": "butterworth", "cutoff_hz": 10.0, "order": 4}, 1e-3, 2e-2),
        ({"method": "savgol", "window": 101, "polyorder": 3}, 1e-3, 5e-2),
    ],
)
def test_derivative_accuracy(kw, tol_dq, tol_ddq):
    m = _sine()
    d = estimate_derivatives(m, **kw)
    t = d.t
    inner = slice(500, -500)  # 0.5 s away from the ends
    err_dq = np.abs(d.channel("j.dq") - W * np.cos(W * t))[inner].max()
    err_ddq = np.abs(d.channel("j.ddq") + W**2 * np.sin(W * t))[inner].max()
    assert err_dq < tol_dq  # amplitude pi rad/s
    assert err_ddq < tol_ddq  # amplitude pi^2 rad/s^2
    # the ends are usable too (odd padding / polynomial fit), within 1 % of the amplitude
    assert np.abs(d.channel("j.dq") - W * np.cos(W * t)).max() < 0.01 * W
    rec = d.meta["derivative_filter"]
    assert rec["method"] == kw["method"] and rec["columns"] == ["j.dq", "j.ddq"]
    assert rec["sources"] == ["j.q"] and rec["dt"] == pytest.approx(1e-3)
    if kw["method"] == "butterworth":
        assert rec["cutoff_hz"] == 10.0 and rec["order"] == 4 and rec["zero_phase"]
    else:
        assert rec["window"] == 101 and rec["polyorder"] == 3
    np.testing.assert_array_equal(d.channel("j.q"), m.channel("j.q"))  # raw q kept


def test_derivatives_fill_only_missing_and_record_history():
    m = _sine(seconds=2.0)
    m = m.with_columns({"j.dq": np.full(len(m), 7.0)})
    d = estimate_derivatives(m, method="savgol")
    assert np.all(d.channel("j.dq") == 7.0) and d.has("j.ddq")
    assert d.meta["derivative_filter"]["columns"] == ["j.ddq"]
    assert d.meta["derivative_filter"]["window"] == 101  # fs / cutoff_hz (10 Hz)
    d2 = estimate_derivatives(d, overwrite=True)
    assert d2.meta["derivative_filter"]["method"] == "butterworth"
    assert d2.meta["derivative_filter_history"][0]["method"] == "savgol"
    assert abs(d2.channel("j.dq")[1000] - W * np.cos(W * d2.t[1000])) < 1e-3
    assert estimate_derivatives(d2).meta == d2.meta  # nothing to fill


def test_derivatives_need_uniform_grid_and_valid_cutoff():
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.7e-3, 1.3e-3, 2000))
    m = Measurement.from_arrays(t, {"j.q": np.sin(W * t)})
    with pytest.raises(MeasurementError, match=r"uniform time grid.*call resample\(m\) first"):
        estimate_derivatives(m)
    r = resample(m)
    with pytest.raises(MeasurementError, match=r"cutoff_hz must be in \(0, 5\d\d\.?\d*\) Hz"):
        estimate_derivatives(r, cutoff_hz=900.0)
    with pytest.raises(MeasurementError, match=r"not angle channels \(\*\.q\): \['j\.tau'\]"):
        estimate_derivatives(r.with_columns({"j.tau": r.t}), names=["j.tau"])
    with pytest.raises(MeasurementError, match="savgol window must be odd"):
        estimate_derivatives(r, method="savgol", window=100)


def test_filter_columns_lowpass():
    m = _sine(seconds=4.0)
    rng = np.random.default_rng(6)
    noisy = m.with_columns({"j.tau": m.channel("j.tau") + 0.05 * rng.standard_normal(len(m))})
    f = filter_columns(noisy, "*.tau", cutoff_hz=5.0)
    err_raw = np.std(noisy.channel("j.tau") - np.cos(W * m.t))
    err = np.std((f.channel("j.tau") - np.cos(W * m.t))[300:-300])
    assert err < err_raw / 5
    assert f.meta["column_filter"]["cutoff_hz"] == 5.0
    assert f.meta["column_filter"]["columns"] == ["j.tau"]
    np.testing.assert_array_equal(f.channel("j.q"), m.channel("j.q"))


# ------------------------------------------------------------------------------ real Panda log


def _panda_dir() -> Path:
    env = os.environ.get("PFVA_SHARED")
    base = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared"
    return base / "data" / "real" / "panda-gaz2019"


def test_real_panda_log():
    folder = _panda_dir()
    if not (folder / "exciting_traj_time.txt").is_file():
        pytest.skip(f"real Panda log not found at {folder} (set PFVA_SHARED to the shared folder)")
    m = read_measurement(folder, column_map=panda_gaz2019_map())
    dropped = m.meta.get("duplicates", {}).get("count", 0)
    assert dropped <= 2  # this copy's time stamps are all distinct (its first data rows repeat)
    assert len(m) == 20544 - dropped
    assert m.duration == pytest.approx(21.0, abs=0.05)
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    check_channels(m, [f"{j}.{c}" for j in joints for c in ("q", "dq", "tau")])
    tau = m.stack([f"{j}.tau" for j in joints])
    assert np.abs(tau).max() < 100.0 and np.abs(tau).max() > 5.0  # N m, moving arm
    assert np.abs(m.stack([f"{j}.q" for j in joints])).max() < math.pi  # rad, in joint range
    steps = np.diff(m.t)
    assert 0.5e-3 < steps.min() and steps.max() < 10e-3
    # accelerations are not logged: estimate them; dq from q must match the robot's own dq
    r = resample(m, 1e-3)
    d = estimate_derivatives(r, overwrite=True, cutoff_hz=10.0)
    ref = filter_columns(r, "*.dq", 10.0)
    for j in joints:
        diff = (d.channel(f"{j}.dq") - ref.channel(f"{j}.dq"))[200:-200]
        assert np.sqrt(np.mean(diff**2)) < 0.03, j  # rad/s (signals ~0.7-0.9 rad/s RMS)
    assert np.abs(d.stack([f"{j}.ddq" for j in joints])).max() < 20.0  # rad/s^2
    assert d.meta["derivative_filter"]["cutoff_hz"] == 10.0


def test_a_column_map_that_maps_no_channel_is_refused(tmp_path):
    """A map giving only the time's scale used to read a headed log as no channel at all
    (every other column dropped, in silence); it is refused, naming the two ways out, and
    keep_unmapped keeps the file's own project-named columns."""
    t = np.arange(0, 2000, 2.0)   # a logger's milliseconds
    np.savetxt(tmp_path / "ms.csv", np.column_stack([t, np.sin(t / 1e3), np.cos(t / 1e3)]),
               delimiter=",", header="t,j1.q,j1.tau", comments="")
    with pytest.raises(MeasurementError, match="maps no channel.*keep_unmapped = true"):
        read_measurement(tmp_path / "ms.csv", column_map={"time": {"source": "t",
                                                                   "scale": 1e-3}})
    with pytest.raises(MeasurementError, match="keep_unmapped must be true or false, got 'yes'"):
        ColumnMap.from_dict({"keep_unmapped": "yes"})
    m = read_measurement(tmp_path / "ms.csv", column_map={
        "time": {"source": "t", "scale": 1e-3}, "keep_unmapped": True})
    assert m.names == ["j1.q", "j1.tau"] and m.t[-1] == pytest.approx(1.998)
