"""Chunked reading of long measurement files (pfva_dyn.measure.io): a Parquet file batch by
batch, a plain numeric CSV block by block, only the needed columns, with progress.

The batch and block sizes are made small here so that a few thousand rows span many batches;
the reference for every value is an independent whole-file read by pyarrow (``read_table``,
``read_csv``) or the line-by-line reader, compared bit for bit.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pyarrow as pa
import pyarrow.csv as pc
import pyarrow.parquet as pq
import pytest

import pfva_dyn.measure.io as mio
from pfva_dyn.measure import Measurement, MeasurementError, read_measurement, write_measurement

NAMES = ["j1.q", "j1.tau", "j2.va.q", "j2.fa.tau"]


def _joint(name: str) -> bool:
    return name.startswith("j")


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(mio, "_PARQUET_BATCH_ROWS", 257)
    monkeypatch.setattr(mio, "_CSV_BLOCK_BYTES", 4096)


def _run(n: int = 3001, seed: int = 1) -> Measurement:
    """Values over many decades and signs (long reprs in CSV, no two rows alike); the ``.q``
    columns are not angles (read with ``degrees_ok=True``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3 + 0.25
    cols = {k: rng.standard_normal(n) * 10.0 ** rng.integers(-12, 6, n) for k in NAMES}
    cols["j1.q"][::97] = -0.0
    return Measurement(t, cols, {"robot": "test"})


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _same_bits(m: Measurement, ref: dict[str, np.ndarray]) -> None:
    assert list(m.columns) == [k for k in ref if k != "t"]
    np.testing.assert_array_equal(_bits(m.t), _bits(ref["t"]))
    for k, v in m.columns.items():
        np.testing.assert_array_equal(_bits(v), _bits(ref[k]), err_msg=k)


# ------------------------------------------------------------------------------------------
# Parquet
# ------------------------------------------------------------------------------------------


def _parquet(path, m: Measurement, extra: dict | None = None, row_group_size: int = 700):
    table = pa.table({"t": m.t, **m.columns, **(extra or {})})
    pq.write_table(table, path, row_group_size=row_group_size)
    return path


def test_parquet_chunked_equals_whole_read_bit_for_bit(tmp_path, small_chunks):
    m = _run()
    p = _parquet(tmp_path / "run.parquet", m)
    assert pq.ParquetFile(p).metadata.num_row_groups == 5   # batches cross row groups
    whole = pq.read_table(p)
    ref = {n: whole.column(n).to_numpy() for n in whole.column_names}
    got = read_measurement(p, check=False)
    _same_bits(got, ref)
    got_sel = read_measurement(p, columns=lambda n: n.endswith(".q"), check=False)
    assert list(got_sel.columns) == ["j1.q", "j2.va.q"]
    _same_bits(got_sel, {k: ref[k] for k in ("t", "j1.q", "j2.va.q")})


def test_parquet_meta_and_round_trip_with_small_batches(tmp_path, small_chunks):
    m = _run(1000)
    p = write_measurement(m, tmp_path / "run.parquet")
    got = read_measurement(p, degrees_ok=True)
    assert got.meta == {"robot": "test"}
    _same_bits(got, {"t": m.t, **m.columns})


def test_parquet_unused_string_column_is_never_read(tmp_path, small_chunks):
    m = _run(800)
    p = _parquet(tmp_path / "run.parquet", m, {"operator": pa.array(["a,b"] * 800)})
    with pytest.raises(MeasurementError, match=r"column 'operator' is not numeric \(string\)"):
        read_measurement(p)   # needed (no filter): the message names file, column and type
    got = read_measurement(p, columns=_joint, degrees_ok=True)
    assert "operator" not in got.columns
    _same_bits(got, {"t": m.t, **m.columns})


def test_parquet_non_numeric_needed_column_message(tmp_path, small_chunks):
    m = _run(1500)
    vals = [repr(float(x)) for x in m.columns["j1.tau"]]
    vals[1400] = "n/a"   # converts batch by batch: the bad value is in a late batch
    p = _parquet(tmp_path / "run.parquet", m, {"j3.q": pa.array(vals)})
    with pytest.raises(MeasurementError) as e:
        read_measurement(p, columns=_joint)
    assert str(e.value) == f"{p}: column 'j3.q' is not numeric (string)"


def test_parquet_nulls_become_nan_and_are_reported(tmp_path, small_chunks):
    m = _run(1200)
    q = pa.array([None if i == 1000 else float(v) for i, v in enumerate(m.columns["j1.q"])])
    table = pa.table({"t": m.t, "j1.q": q})
    pq.write_table(table, tmp_path / "n.parquet", row_group_size=300)
    got = read_measurement(tmp_path / "n.parquet", check=False)
    assert np.isnan(got.columns["j1.q"][1000])
    assert np.isnan(got.columns["j1.q"]).sum() == 1
    with pytest.raises(MeasurementError, match=r"column 'j1.q' has nan at row 1000 "):
        read_measurement(tmp_path / "n.parquet")


def test_parquet_progress_rises_to_the_row_count(tmp_path, monkeypatch):
    monkeypatch.setattr(mio, "_PARQUET_BATCH_ROWS", 1000)
    m = _run(40_000)
    p = _parquet(tmp_path / "run.parquet", m, row_group_size=7000)
    calls: list[tuple[int, int | None]] = []
    arrow_held: list[int] = []

    def progress(done, total):
        calls.append((done, total))
        arrow_held.append(pa.total_allocated_bytes())

    read_measurement(p, columns=_joint, progress=progress, degrees_ok=True)
    done = [c[0] for c in calls]
    assert all(c[1] == len(m) for c in calls)
    assert done[-1] == len(m) and np.all(np.diff(done) > 0) and done[0] == 1000 // 5
    assert len(calls) >= 5 * len(m) // 1000
    # column by column, batch by batch: Arrow holds one batch and one column's pages, never
    # the table (1.6 MB), nor a page of every column
    assert max(arrow_held) < 5 * len(m) * 8 / 5


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_read_makes_no_second_copy_of_the_columns(tmp_path, suffix):
    n, k = 50_000, 16
    rng = np.random.default_rng(0)
    cols = {f"j{i}.tau": rng.standard_normal(n) for i in range(k)}
    p = write_measurement(Measurement(np.arange(n) * 1e-3, cols), tmp_path / f"big{suffix}")
    del cols
    column = n * 8
    tracemalloc.start()   # numpy's allocations (not Arrow's: the progress test checks those)
    try:
        m = read_measurement(p, columns=_joint)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(m) == n and len(m.columns) == k
    # the k + 1 final columns plus a few one-column temporaries of the checks; a copy of the
    # columns into the Measurement would add k more
    assert (k + 1) * column <= peak < (k + 1 + 5) * column


# ------------------------------------------------------------------------------------------
# CSV
# ------------------------------------------------------------------------------------------


def test_csv_chunked_equals_whole_read_bit_for_bit(tmp_path, small_chunks):
    m = _run()
    p = write_measurement(m, tmp_path / "run.csv")
    assert p.stat().st_size > 20 * 4096   # many blocks
    whole = pc.read_csv(p)
    ref = {n: whole.column(n).to_numpy() for n in whole.column_names}
    names, data, _ = mio._read_text_table(p, header=True, delimiter=",")
    line_by_line = {n: data[:, i] for i, n in enumerate(names)}
    for k in ref:   # the two references agree too (the writer round-trips exactly)
        np.testing.assert_array_equal(_bits(ref[k]), _bits(line_by_line[k]))
    calls: list[tuple[int, int | None]] = []
    got = read_measurement(p, progress=lambda d, t: calls.append((d, t)), degrees_ok=True)
    _same_bits(got, ref)
    assert got.meta == {"robot": "test"}
    done = [c[0] for c in calls]
    assert len(calls) > 20 and all(c[1] is None for c in calls)
    assert done[-1] == len(m) and np.all(np.diff(done) > 0)


def test_csv_fast_path_skips_an_unused_text_column(tmp_path, small_chunks, monkeypatch):
    m = _run(1500)
    lines = (tmp_path / "x.csv")
    write_measurement(m, lines)
    text = lines.read_text().splitlines()
    text = [text[0] + ",note"] + [f'{r},"free, text {i}"' for i, r in enumerate(text[1:])]
    p = tmp_path / "noted.csv"
    p.write_text("\n".join(text) + "\n")

    def no_fallback(*a, **k):
        raise AssertionError("read line by line")

    monkeypatch.setattr(mio, "_read_text_table", no_fallback)
    got = read_measurement(p, columns=_joint, degrees_ok=True)
    _same_bits(got, {"t": m.t, **m.columns})
    with pytest.raises(AssertionError, match="line by line"):
        read_measurement(p, degrees_ok=True)   # the text column needed: not the fast path


def test_csv_non_numeric_needed_value_names_the_file_line(tmp_path, small_chunks):
    m = _run(2000)
    p = write_measurement(m, tmp_path / "run.csv")
    text = p.read_text().splitlines()
    row = text[1801].split(",")
    row[2] = "1.0;2"
    text[1801] = ",".join(row)
    p.write_text("\n".join(text) + "\n")
    with pytest.raises(MeasurementError) as e:
        read_measurement(p, columns=_joint)
    assert str(e.value) == (f"{p}: column 'j1.tau' row 1800 (file line 1802): cannot read "
                            "'1.0;2' as a number (the file looks ';'-separated: give "
                            "delimiter = ';' in a column map (--map), or write it "
                            "comma-separated)")


def test_csv_fast_path_failures_still_fall_back(tmp_path, small_chunks):
    m = _run(900)
    p = write_measurement(m, tmp_path / "run.csv")
    text = p.read_text().splitlines()
    text[700] = text[700] + ",9"   # a row with an extra field, late in the file
    p.write_text("\n".join(text) + "\n")
    with pytest.raises(MeasurementError, match=r"row 699 \(file line 701\) has 6 fields, "
                                               "expected 5"):
        read_measurement(p)
    assert mio._read_csv_columns(p) is None


def test_csv_more_rows_than_line_feeds(tmp_path, small_chunks):
    """Old Mac line ends after the header: the arrays grow past the first estimate."""
    m = _run(1200)
    p = write_measurement(m, tmp_path / "run.csv")
    text = p.read_text().splitlines()
    p.write_bytes((text[0] + "\n" + "\r".join(text[1:]) + "\r").encode())
    cols = mio._read_csv_columns(p)
    assert cols is not None
    _same_bits(Measurement(cols.pop("t"), cols), {"t": m.t, **m.columns})
