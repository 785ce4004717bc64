"""Reading and writing measurement files: CSV, whitespace tables, Parquet, sidecar metadata
(written atomically)."""

from __future__ import annotations

import copy
import csv
import json
import os
import warnings
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import temp_path, write_error, write_target
from .._validate import read_text
from .channels import warn_unread_format
from .columns import ColumnMap, ColumnSpec, FileSpec, load_column_map
from .format import (
    Measurement,
    MeasurementError,
    MissingChannelError,
    _handle_duplicates,
    _validate,
)

#: Key of the run metadata in Parquet key-value metadata.
PARQUET_META_KEY = "pfva_meta"

_PARQUET_SUFFIXES = (".parquet", ".pq")


# --------------------------------------------------------------------------------------------
# Low-level readers
# --------------------------------------------------------------------------------------------


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "reading/writing Parquet needs pyarrow: pip install 'pfva-dyn[parquet]'"
        ) from exc
    return pa, pq


def _is_parquet(path: Path) -> bool:
    return path.suffix.lower() in _PARQUET_SUFFIXES


def _sidecar_paths(path: Path) -> list[Path]:
    return [path.with_name(path.name + ".meta.json"), path.with_suffix(".meta.json")]


def _read_sidecar(path: Path) -> dict[str, Any]:
    for p in _sidecar_paths(path):
        if p.is_file():
            try:
                meta = json.loads(p.read_text(encoding="utf-8"))
            except json.JSONDecodeError as exc:
                raise MeasurementError(f"metadata sidecar {p}: invalid JSON ({exc})") from None
            if not isinstance(meta, dict):
                raise MeasurementError(f"metadata sidecar {p}: expected a JSON object")
            return meta
    return {}


_OTHER_DELIMITERS = (";", "\t", "|", ",")


def _delimiter_hint(cell: str, delimiter: str | None) -> str:
    """A hint when a cell holds another field separator (or a decimal comma)."""
    seps = [d for d in _OTHER_DELIMITERS if d != delimiter and d in cell]
    if not seps:
        return ""
    d = max(seps, key=cell.count)
    name = {"\t": "tab", ";": "';'", "|": "'|'", ",": "','"}[d]
    if d == "," and delimiter in (";", "\t"):
        return (f" (a decimal comma? the file is {delimiter!r}-separated; write numbers with "
                "a decimal point)")
    return (f" (the file looks {name}-separated: give delimiter = {d!r} in a column map "
            "(--map), or write it comma-separated)")


def _sniff_delimiter(first: str, others: list[str]) -> str | None:
    """The separator of a text table whose first line has no comma, if unambiguous."""
    if "," in first:
        return None
    for d in (";", "\t", "|"):
        n = first.count(d)
        if n and all(ln.count(d) == n for ln in others if ln.strip()):
            return d
    return None


def _to_float_table(rows: list[list[str]], names: list[str], lines: np.ndarray,
                    where: str, delimiter: str | None = ",") -> np.ndarray:
    try:
        return np.array(rows, dtype=float).reshape(len(rows), len(names))
    except ValueError:
        pass
    for r, row in enumerate(rows):  # error path only: find the first bad cell
        for c, cell in enumerate(row):
            try:
                float(cell)
            except ValueError:
                raise MeasurementError(
                    f"{where}: column {names[c]!r} row {r} (file line {int(lines[r])}): "
                    f"cannot read {cell!r} as a number{_delimiter_hint(cell, delimiter)}"
                ) from None
    raise MeasurementError(f"{where}: cannot read the table as numbers")  # pragma: no cover


def _warn_blank_rows(path: Path, text_lines: list[str], keep: list[int], comment: str | None
                     ) -> None:
    """One warning naming the blank rows (no cell with a value) between data rows."""
    kept = set(keep)
    blank = [i + 1 for i in range(keep[0], keep[-1]) if i not in kept
             and not (comment and text_lines[i].lstrip().startswith(comment))]
    if blank:
        warnings.warn(f"{path}: {len(blank)} blank row(s) between the data rows dropped (file "
                      f"line(s) {', '.join(map(str, blank[:5]))}"
                      f"{' ...' if len(blank) > 5 else ''}): samples may be missing there",
                      stacklevel=4)


def _read_text_table(
    path: Path,
    *,
    header: bool,
    delimiter: str | None,
    skip_rows: int = 0,
    comment: str | None = None,
    sniff: bool = False,
    info: dict[str, Any] | None = None,
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Read a delimited text table -> (names, data (T, k), file line numbers (T,)).

    With ``sniff`` a file whose first line has no comma but a consistent ``;``, tab or ``|``
    is read with that separator (recorded in ``info["delimiter_detected"]``).
    """
    text_lines = read_text(path, "run file", allow_empty=True).splitlines()
    if sniff and delimiter == ",":
        body = [ln for ln in text_lines[skip_rows:] if ln.strip()
                and not (comment and ln.lstrip().startswith(comment))]
        found = _sniff_delimiter(body[0], body[1:200]) if body else None
        if found is not None:
            delimiter = found
            if info is not None:
                info["delimiter_detected"] = found
    if delimiter is None:
        parsed = [ln.split() for ln in text_lines]
    else:
        parsed = list(csv.reader(text_lines, delimiter=delimiter, skipinitialspace=True))
    keep = [
        i for i in range(skip_rows, len(parsed))
        if parsed[i] and any(c.strip() for c in parsed[i])
        and not (comment and text_lines[i].lstrip().startswith(comment))
    ]
    if header:
        if not keep:
            raise MeasurementError(f"{path}: empty file (no header row)")
        names = [c.strip() for c in parsed[keep[0]]]
        keep = keep[1:]
    else:
        width = len(parsed[keep[0]]) if keep else 0
        names = [str(i) for i in range(width)]
    if not keep:
        raise MeasurementError(f"{path}: no data rows")
    _warn_blank_rows(path, text_lines, keep, comment)
    if header and len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise MeasurementError(f"{path}: repeated column name(s) in the header: {dup}")
    rows = [[c.strip() for c in parsed[i]] for i in keep]
    lines = np.asarray(keep, dtype=np.int64) + 1
    widths = np.fromiter((len(r) for r in rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(widths != len(names))
    if bad.size:
        r = int(bad[0])
        raise MeasurementError(
            f"{path}: row {r} (file line {int(lines[r])}) has {int(widths[r])} fields, "
            f"expected {len(names)}"
        )
    return names, _to_float_table(rows, names, lines, str(path), delimiter), lines


def _read_parquet_table(path: Path) -> tuple[list[str], np.ndarray, dict[str, Any]]:
    pa, pq = _pyarrow()
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as e:
        raise MeasurementError(f"{path}: not a readable Parquet file ({e})") from None
    names = list(table.column_names)
    cols = []
    for n in names:
        try:
            cols.append(np.asarray(table.column(n).to_numpy(), dtype=float))
        except (TypeError, ValueError):
            raise MeasurementError(f"{path}: column {n!r} is not numeric "
                                   f"({table.schema.field(n).type})") from None
    data = np.column_stack(cols) if cols else np.empty((table.num_rows, 0))
    meta: dict[str, Any] = {}
    md = table.schema.metadata or {}
    raw = md.get(PARQUET_META_KEY.encode())
    if raw is not None:
        meta = json.loads(raw.decode("utf-8"))
    return names, data, meta


#: Rows per batch when a Parquet file is read (the peak is the final arrays plus one batch).
_PARQUET_BATCH_ROWS = 16384
#: Bytes of text per block when a plain CSV is streamed by pyarrow.
_CSV_BLOCK_BYTES = 1 << 20

#: ``progress(rows_done, rows_total)``: rows read so far (never decreasing); ``rows_total`` is
#: ``None`` when unknown up front (a CSV).
Progress = Callable[[int, int | None], None]


def _read_csv_columns(path: Path, keep: Callable[[str], bool] | None = None,
                      progress: Progress | None = None, store: Any = None
                      ) -> dict[str, np.ndarray] | None:
    """{name: (T,) float array} of a plain CSV (comma separated, a header row, every needed
    field a number, no BOM), streamed block by block by pyarrow (``_CSV_BLOCK_BYTES``); only
    ``t`` and the columns ``keep`` accepts are converted. ``None`` for anything else (read line
    by line then, with messages that name file lines).

    The row count is not in the file: each needed column is written into one array as long as
    the file has line breaks (an upper bound, found by a quick byte count), which is shortened
    in place at the end; the peak is the final arrays plus one block. With ``store`` (a
    :class:`~pfva_dyn._scratch.Scratch`) every column but ``t`` goes to its file block by
    block instead, and is mapped back at the end: the peak is ``t`` and one block.
    """
    try:
        import pyarrow as pa
        import pyarrow.csv as pc
    except ImportError:   # pragma: no cover - pyarrow is a dependency
        return None
    with path.open("rb") as fh:
        first = fh.readline()
    if b"," not in first or first.startswith(b"\xef\xbb\xbf") or b'"' in first:
        return None
    header = first.decode("utf-8", "replace").rstrip("\r\n").split(",")
    use = header if keep is None else [h for h in header if h.strip() == "t" or keep(h.strip())]
    names = [n.strip() for n in use]
    if len(set(names)) != len(names) or any(not n for n in names):
        return None
    # The row count is at most the number of line breaks: arrays of that length cost memory
    # only where written (untouched pages are not resident); grown if "\r"-only lines beat it.
    cap = _count_newlines(path) + 1
    filed = [store is not None and n != "t" for n in names]
    out = [np.empty(0 if f else cap) for f in filed]
    writers = [store.column(n) if f else None for n, f in zip(names, filed)]
    rows = 0
    try:
        reader = pc.open_csv(
            path,
            read_options=pc.ReadOptions(block_size=_CSV_BLOCK_BYTES),
            parse_options=pc.ParseOptions(delimiter=",", ignore_empty_lines=False),
            convert_options=pc.ConvertOptions(
                column_types={h: pa.float64() for h in use}, include_columns=use,
                null_values=[], strings_can_be_null=False, quoted_strings_can_be_null=False))
        with reader:
            for batch in reader:
                if batch.schema.names != use:
                    return None
                k = batch.num_rows
                if rows + k > cap:
                    cap = max(2 * cap, rows + k)
                    out = [a if f else _grown(a, rows, cap) for a, f in zip(out, filed)]
                for i in range(batch.num_columns):
                    col = batch.column(i)
                    if col.null_count or not pa.types.is_float64(col.type):
                        return None
                    w = writers[i]
                    if w is not None:
                        w.write(col.to_numpy())
                    else:
                        out[i][rows:rows + k] = col.to_numpy()
                rows += k
                if progress is not None:
                    progress(rows, None)
    except (pa.ArrowException, OSError, ValueError):
        return None
    cols: dict[str, np.ndarray] = {}
    for name, a, w in zip(names, out, writers):
        if w is not None:
            cols[name] = w.done()
            continue
        a.resize(rows, refcheck=False)   # in place (realloc): the tail was never written
        cols[name] = a
    return cols


def _count_newlines(path: Path) -> int:
    n = 0
    with path.open("rb") as fh:
        while chunk := fh.read(1 << 22):
            n += chunk.count(b"\n")
    return n


def _grown(a: np.ndarray, rows: int, cap: int) -> np.ndarray:
    b = np.empty(cap)
    b[:rows] = a[:rows]
    return b


def _read_parquet_columns(path: Path, keep: Callable[[str], bool] | None = None,
                          progress: Progress | None = None, store: Any = None
                          ) -> tuple[list[str], dict[str, np.ndarray], dict[str, Any]]:
    """(names, {name: (T,) float array}, meta) of a Parquet file; only ``t`` and the columns
    ``keep`` accepts are read, one column at a time and batch by batch (``_PARQUET_BATCH_ROWS``
    rows), into float arrays allocated once from the row count in the file metadata: the peak
    is the final arrays plus one batch and one column's pages (all columns at once would hold
    a dictionary page and a data page of each, ~2 MB per column). Nulls become NaN (which
    :func:`validate` reports); ``progress`` gets the rows read, counted over all columns.
    With ``store`` (a :class:`~pfva_dyn._scratch.Scratch`) every column but ``t`` goes to
    its file batch by batch and is mapped back: the peak is ``t`` and one batch."""
    pa, pq = _pyarrow()
    try:
        pf = pq.ParquetFile(path, pre_buffer=False, buffer_size=1 << 16)
    except (pa.ArrowException, OSError) as e:
        raise MeasurementError(f"{path}: not a readable Parquet file ({e})") from None
    schema = pf.schema_arrow
    names = [n for n in schema.names if keep is None or n == "t" or keep(n)]
    total = int(pf.metadata.num_rows)
    cols: dict[str, Any] = {n: np.empty(total) if store is None or n == "t" else
                            store.column(n) for n in names}
    cells, done = len(names) * total, 0
    for n, a in cols.items():   # one column at a time: Arrow holds one column's pages
        r = 0
        for batch in pf.iter_batches(batch_size=_PARQUET_BATCH_ROWS, columns=[n],
                                     use_threads=False):
            k = batch.num_rows
            if r + k > total:
                raise MeasurementError(f"{path}: the file metadata gives {total} rows, but "
                                       f"column {n!r} holds more")
            try:
                v = np.asarray(batch.column(0).to_numpy(zero_copy_only=False), dtype=float)
            except (TypeError, ValueError):
                raise MeasurementError(f"{path}: column {n!r} is not numeric "
                                       f"({schema.field(n).type})") from None
            if isinstance(a, np.ndarray):
                a[r:r + k] = v
            else:
                a.write(v)
            r += k
            done += k
            if progress is not None:
                progress(total * done // cells, total)
        if r != total:
            raise MeasurementError(f"{path}: the file metadata gives {total} rows, but "
                                   f"column {n!r} holds {r}")
        if not isinstance(a, np.ndarray):
            cols[n] = a.done()
    md = schema.metadata or {}
    raw = md.get(PARQUET_META_KEY.encode())
    meta: dict[str, Any] = json.loads(raw.decode("utf-8")) if raw is not None else {}
    return names, cols, meta


def _read_number_file(path: Path, spec: FileSpec, key: str) -> np.ndarray:
    try:
        a = np.loadtxt(path, dtype=float, delimiter=spec.delimiter, skiprows=spec.skip_rows,
                       ndmin=2)
    except (ValueError, OSError) as exc:
        raise MeasurementError(f"file {key!r} ({path}): {exc}") from None
    if spec.shape is not None:
        try:
            a = a.reshape(spec.shape)
        except ValueError:
            raise MeasurementError(
                f"file {key!r} ({path}): cannot reshape {a.size} numbers to {list(spec.shape)}"
            ) from None
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2:
            raise MeasurementError(f"file {key!r}: shape must give 2-D (samples, k) data")
    return a


# --------------------------------------------------------------------------------------------
# read / write
# --------------------------------------------------------------------------------------------


def _lookup(spec: ColumnSpec, names: list[str], data: np.ndarray, header: bool,
            target: str, where: str) -> np.ndarray:
    src = spec.source
    if isinstance(src, int):
        if src >= data.shape[1]:
            raise MeasurementError(
                f"{where}: source index {src} for {target!r} is out of range "
                f"({data.shape[1]} columns)"
            )
        return data[:, src]
    if src is None:
        raise MeasurementError(f"{where}: no source given for {target!r}")
    if not header:
        raise MeasurementError(
            f"{where}: {target!r} names source column {src!r}, but the file has no header; "
            "use a 0-based column index"
        )
    if src not in names:
        shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
        raise MeasurementError(
            f"{where}: source column {src!r} for {target!r} not found; columns: [{shown}]"
        )
    return data[:, names.index(src)]


def _read_mapped(path: Path | None, cmap: ColumnMap,
                 table: tuple[list[str], np.ndarray] | None = None) -> tuple[
    np.ndarray, dict[str, np.ndarray], dict[str, Any], np.ndarray | None
]:
    """Apply a column map -> (t, columns, meta from file, line numbers or None)."""
    main: tuple[list[str], np.ndarray] | None = None
    lines = None
    file_meta: dict[str, Any] = {}
    if table is not None:
        main = table
        header = True
    elif path is not None and not path.is_dir():
        if _is_parquet(path):
            names, data, file_meta = _read_parquet_table(path)
            header = True
        else:
            names, data, lines = _read_text_table(
                path, header=cmap.header, delimiter=cmap.delimiter, skip_rows=cmap.skip_rows,
                comment=cmap.comment,
            )
            header = cmap.header
            file_meta = _read_sidecar(path)
        main = (names, data)
    else:
        header = cmap.header
    if table is not None:
        base = cmap.base_dir if cmap.base_dir is not None else Path.cwd()
    elif path is not None and path.is_dir():
        base = path
    elif cmap.base_dir is not None:
        base = cmap.base_dir
    else:
        base = path.parent if path is not None else Path.cwd()

    loaded: dict[str, np.ndarray] = {}
    used_files: dict[str, str] = {}

    def table_for(spec: ColumnSpec, target: str) -> tuple[list[str], np.ndarray, bool, str]:
        if spec.file is None:
            if main is None:
                raise MeasurementError(
                    f"column map: {target!r} has no 'file' and no single data file was given"
                    f" ({path} is a directory)"
                )
            return main[0], main[1], header, str(path)
        key = spec.file
        if key not in loaded:
            fs = cmap.files[key]
            p = Path(fs.path)
            p = p if p.is_absolute() else base / p
            if not p.is_file():
                raise MeasurementError(f"column map: file {key!r} not found: {p}")
            loaded[key] = _read_number_file(p, fs, key)
            used_files[key] = str(p)
        a = loaded[key]
        return [str(i) for i in range(a.shape[1])], a, False, f"file {key!r}"

    def get(spec: ColumnSpec, target: str) -> np.ndarray:
        names, data, hdr, where = table_for(spec, target)
        return _lookup(spec, names, data, hdr, target, where) * spec.scale + spec.offset

    raw: dict[str, np.ndarray] = {}
    for target, spec in cmap.columns.items():
        v = get(spec, target)
        if target in cmap.degrees:
            v = np.deg2rad(v)
        raw[target] = v
    if cmap.keep_unmapped and main is not None and header:
        specs = [*cmap.columns.values(), cmap.time or ColumnSpec("t")]
        used = {sp.source for sp in specs if sp.file is None} | {"t"}
        for i, n in enumerate(main[0]):
            if n not in used and n not in raw:
                raw[n] = main[1][:, i]
    lengths = {k: v.shape[0] for k, v in raw.items()}
    n_main = main[1].shape[0] if main else 0
    if cmap.time is not None:
        t = get(cmap.time, "t")
    elif cmap.dt is not None:
        n = next(iter(lengths.values())) if lengths else n_main
        t = cmap.start + np.arange(n) * cmap.dt
    else:
        t = get(ColumnSpec("t"), "t")
    lengths = {"t": t.shape[0], **lengths}
    if len(set(lengths.values())) > 1:
        by_len: dict[int, list[str]] = {}
        for k, n in lengths.items():
            by_len.setdefault(n, []).append(k)
        detail = "; ".join(f"{n} rows: {ks[:4]}{' ...' if len(ks) > 4 else ''}"
                           for n, ks in by_len.items())
        raise MeasurementError(f"column map: sources have different lengths ({detail})")
    meta = dict(file_meta)
    meta.update(copy.deepcopy(cmap.meta))
    meta["column_map"] = cmap.to_dict()
    if used_files:
        meta["source_files"] = used_files
    elif path is not None:
        meta["source_files"] = {"main": str(path)}
    return t, raw, meta, lines


def _frame_table(df: Any) -> tuple[list[str], np.ndarray]:
    """(names, float data) of a pandas DataFrame; a named index becomes a column."""
    if df.index.name is not None and df.index.name not in df.columns:
        df = df.reset_index()
    names = [str(c) for c in df.columns]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise MeasurementError(f"DataFrame: repeated column name(s) {dup}")
    cols = []
    for c, n in zip(df.columns, names):
        try:
            cols.append(np.asarray(df[c].to_numpy(), dtype=float))
        except (TypeError, ValueError):
            raise MeasurementError(f"DataFrame: column {n!r} is not numeric "
                                   f"({df[c].dtype})") from None
    data = np.column_stack(cols) if cols else np.empty((len(df), 0))
    return names, data


def _is_frame(x: Any) -> bool:
    return type(x).__name__ == "DataFrame" and hasattr(x, "columns") and hasattr(x, "iloc")


def read_measurement(
    path: str | Path | Any | None,
    column_map: ColumnMap | Mapping[str, Any] | str | Path | None = None,
    *,
    max_gap: float | None = None,
    degrees_ok: bool = False,
    duplicates: str | None = None,
    required: Iterable[str] = (),
    check: bool = True,
    columns: Callable[[str], bool] | None = None,
    progress: Progress | None = None,
    store: Any = None,
) -> Measurement:
    """Read a run from CSV / Parquet (by suffix) or through a column map.

    Parameters
    ----------
    path : path, pandas DataFrame, or None
        A ``.csv`` (header row, ``t`` column; comma separated, or ``;`` / tab / ``|`` when
        the header has no comma: recorded in ``meta["delimiter"]``) or ``.parquet`` / ``.pq``
        file in the format; with a column map also any delimited text file, or a directory
        holding the map's ``files`` (``None``: the map's ``base_dir``). A DataFrame (one
        column per channel, ``t`` a column or the index name) is read like a CSV with a
        header, through the map if one is given.
    column_map : ColumnMap, dict or path to .toml/.json, optional
        How to read a foreign log (see the module docstring).
    max_gap : float, optional
        Reject time steps longer than this [s] (naming rows and times).
    degrees_ok : bool
        Skip the looks-like-degrees check on ``.q`` columns.
    duplicates : {"raise", "drop", "first"}, optional
        Policy for repeated time stamps (default: the map's, else ``"raise"``); see the module
        docstring. Dropped rows go to ``meta["duplicates"]``.
    required : iterable of str
        Channels that must be present.
    check : bool
        Run :func:`validate` (set False only to inspect a broken file).
    columns : callable name -> bool, optional
        Keep only the columns it accepts (and ``t``). A Parquet file and a plain numeric CSV
        never load the others (a long log with many unused columns costs only the ones used);
        other sources drop them after reading.
    progress : callable (rows_done, rows_total) -> None, optional
        Called after each batch of a Parquet file or a plain numeric CSV, with the rows read so
        far (never decreasing, ending at the file's row count; for Parquet, read column by
        column, the rows of all needed columns read / their number) and ``rows_total``: the
        file's row count, ``None`` for a CSV (its length is known only at the end). Called
        once with ``(T, T)`` when another source (line by line, column map, DataFrame) has
        been read.
    store : pfva_dyn._scratch.Scratch, optional
        Keep the columns of a Parquet file or a plain numeric CSV in files of this scratch
        folder as they are read, mapped back read-only (``t`` stays in memory): a long log
        costs its pages being read, not its length (the checks give each column's pages back
        after reading it). Other sources are read into memory.

    Notes
    -----
    A Parquet file is read column by column, ``_PARQUET_BATCH_ROWS`` rows at a time, into
    arrays allocated once from its metadata; a plain numeric CSV ``_CSV_BLOCK_BYTES`` of text
    at a time. The arrays read become the run's columns without a further copy, so the peak
    memory is about the needed columns plus one batch (and a few one-column temporaries of
    the checks).

    Returns
    -------
    Measurement
        ``meta`` from the sidecar ``<file>.meta.json`` / Parquet ``pfva_meta`` if present (plus,
        for mapped logs, ``column_map``, ``source_files`` and the map's ``meta``).

    Raises
    ------
    MeasurementError
        For anything that cannot be trusted, naming column, row and value.
    ImportError
        For Parquet without pyarrow (the ``parquet`` extra).
    """
    lines: np.ndarray | None = None
    if _is_frame(path):
        names, data = _frame_table(path)
        if column_map is not None:
            cmap = load_column_map(column_map)
            t, cols, meta, _ = _read_mapped(None, cmap, table=(names, data))
            policy = duplicates or cmap.duplicates or "raise"
        else:
            if "t" not in names:
                raise MissingChannelError(f"DataFrame: no time column 't' (columns: "
                                          f"{names[:12]}); name it 't' or give a column_map")
            it = names.index("t")
            t = data[:, it]
            cols = {n: data[:, i] for i, n in enumerate(names) if i != it}
            meta = dict(getattr(path, "attrs", {}).get("pfva_meta", {}))
            policy = duplicates or "raise"
        _done(progress, t)
        return _finish(t, cols, meta, policy, None, required, max_gap, degrees_ok, check,
                       "DataFrame", columns)
    p = None if path is None else Path(path)
    if column_map is not None:
        cmap = load_column_map(column_map)
        if p is None and cmap.base_dir is None:
            raise MeasurementError("read_measurement: give a path or a map with base_dir")
        if p is not None and not p.exists():
            raise FileNotFoundError(f"measurement not found: {p}")
        t, cols, meta, lines = _read_mapped(p, cmap)
        policy = duplicates or cmap.duplicates or "raise"
    else:
        if p is None:
            raise MeasurementError("read_measurement: no path given")
        if not p.is_file():
            raise FileNotFoundError(f"measurement file not found: {p}")
        if _is_parquet(p):   # column by column: no (T, columns) copy of a long run
            names, pcols, meta = _read_parquet_columns(p, columns, progress, store)
            if not meta:
                meta = _read_sidecar(p)
            if "t" not in pcols:
                raise MissingChannelError(
                    f"{p}: no time column 't' (columns: {names[:12]}); pass a column_map to "
                    "read other layouts")
            t = pcols.pop("t")
            return _finish(t, pcols, meta, duplicates or "raise", None, required, max_gap,
                           degrees_ok, check, str(p), columns, owned=True)
        elif p.suffix.lower() == ".csv":
            fast = _read_csv_columns(p, columns, progress, store)
            if fast is not None and "t" in fast:   # a plain numeric CSV: read by pyarrow
                t = fast.pop("t")
                try:
                    return _finish(t, fast, _read_sidecar(p), duplicates or "raise", None,
                                   required, max_gap, degrees_ok, check, str(p), columns, True)
                except MeasurementError:
                    pass   # read it again line by line: the message names the file lines
                del t, fast
            info: dict[str, Any] = {}
            names, data, lines = _read_text_table(p, header=True, delimiter=",", sniff=True,
                                                  info=info)
            meta = _read_sidecar(p)
            if "delimiter_detected" in info:
                meta = {**meta, "delimiter": info["delimiter_detected"]}
        else:
            raise MeasurementError(
                f"{p}: unsupported file type {p.suffix!r} (use .csv or .parquet, or give a "
                "column_map for other layouts)")
        if "t" not in names:
            raise MissingChannelError(
                f"{p}: no time column 't' (columns: {names[:12]}); pass a column_map to read "
                "other layouts")
        it = names.index("t")
        t = data[:, it]
        cols = {n: data[:, i] for i, n in enumerate(names) if i != it}
        policy = duplicates or "raise"
    _done(progress, t)
    return _finish(t, cols, meta, policy, lines, required, max_gap, degrees_ok, check,
                   str(p or cmap.base_dir), columns)


def _done(progress: Progress | None, t: np.ndarray) -> None:
    if progress is not None:
        progress(int(t.shape[0]), int(t.shape[0]))


def _finish(t: np.ndarray, cols: dict[str, np.ndarray], meta: dict[str, Any], policy: str,
            lines: np.ndarray | None, required: Iterable[str], max_gap: float | None,
            degrees_ok: bool, check: bool, where: str,
            columns: Callable[[str], bool] | None = None, owned: bool = False) -> Measurement:
    if columns is not None:
        cols = {n: v for n, v in cols.items() if columns(n)}
    rows = np.arange(t.shape[0])
    t, cols, rows, lines, record = _handle_duplicates(t, cols, policy, rows, lines)
    if record is not None:
        meta = dict(meta)
        meta["duplicates"] = record
    m = Measurement(t, cols, meta, copy_arrays=not owned)   # a chunked reader's own arrays: kept
    if check:
        _validate(m, required, max_gap=max_gap, degrees_ok=degrees_ok, rows=rows, lines=lines)
    warn_unread_format(cols, where)   # no robot here: names outside the format
    return m


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    raise TypeError(f"meta value of type {type(o).__name__} is not JSON-serialisable")


def _meta_json(meta: Mapping[str, Any]) -> str:
    try:
        return json.dumps(meta, default=_json_default, indent=2)
    except TypeError as exc:
        raise MeasurementError(f"meta cannot be written as JSON: {exc}") from None


def _write_text_atomic(text: str, tmp: Path) -> None:
    with tmp.open("w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def write_measurement(m: Measurement, path: str | Path) -> Path:
    """Write a run as CSV (+ JSON sidecar) or Parquet (+ key-value metadata), by suffix.

    CSV floats use Python's shortest round-trip repr, so :func:`read_measurement` gives back
    exactly the same numbers; the sidecar ``<file>.meta.json`` (e.g. ``run.csv.meta.json``) is
    always written for CSV. Every file is written to a temporary file in the same folder and
    moved into place with :func:`os.replace`, so nothing is left half-written.

    Parameters
    ----------
    m : Measurement
    path : path
        ``.csv`` or ``.parquet`` / ``.pq``.

    Returns
    -------
    Path
        The data file written.
    """
    p = Path(path)
    if not (_is_parquet(p) or p.suffix.lower() == ".csv"):
        raise MeasurementError(f"{p}: unsupported file type {p.suffix!r} (use .csv or .parquet)")
    meta_text = _meta_json(m.meta)
    names = ["t", *m.names]
    tmps: list[Path] = []
    dest = write_target(p)   # a link's file (the link is kept); a device or folder refused
    try:
        if _is_parquet(p):
            pa, pq = _pyarrow()
            table = pa.table({n: m.channel(n) for n in names})
            table = table.replace_schema_metadata({PARQUET_META_KEY: meta_text})
            tmp = temp_path(dest)
            tmps.append(tmp)
            pq.write_table(table, tmp)
            os.replace(tmp, dest)
        else:
            if any(("\n" in n or "\r" in n) for n in names):
                raise MeasurementError("column names must not contain line breaks")
            import io

            buf = io.StringIO()
            csv.writer(buf, lineterminator="\n").writerow(names)
            data = m.to_table().tolist()
            buf.write("".join(",".join(map(repr, row)) + "\n" for row in data))
            tmp = temp_path(dest)
            tmps.append(tmp)
            _write_text_atomic(buf.getvalue(), tmp)
            side = write_target(_sidecar_paths(p)[0])
            tmp_side = temp_path(side)
            tmps.append(tmp_side)
            _write_text_atomic(meta_text + "\n", tmp_side)
            os.replace(tmp, dest)
            os.replace(tmp_side, side)
    except OSError as e:   # named by the user's path, not the temporary file
        raise write_error(e, p) from None
    finally:
        for tmp in tmps:
            if tmp.exists():
                tmp.unlink()
    return p
