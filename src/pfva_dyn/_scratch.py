"""Arrays kept in files of a scratch folder and mapped back read-only (shared by the stages).

:class:`Scratch` writes an array (or a column piece by piece, or columns side by side) to a
file and maps it back (:class:`numpy.memmap`: the same shape, layout and values; a drop-in
array); :func:`drop` gives a mapped array's pages back to the system
(``madvise(MADV_DONTNEED)``: the data stays in the file and the page cache, and is read
again when next used), so that a long run's resident memory is what is being read, not its
length. The files are unlinked as soon as they are mapped (POSIX: the mapping keeps the data
until it goes), and the private folder is removed with its :class:`Scratch`.

:func:`pieces` reads a mapped array a bounded number of bytes at a time, and
:func:`drop_all` gives back the pages of every array mapped by this process's scratches.

The measure stage reads long logs into such files (``read_measurement(store=...)``); the
diagnosis keeps its full-rate states there (:mod:`pfva_dyn.diagnose.long.scratch`).
"""

from __future__ import annotations

import mmap
import shutil
import tempfile
import threading
import weakref
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Scratch", "ColumnWriter", "mapped", "drop", "drop_all", "pieces", "ROWS",
           "PIECE_BYTES"]

#: Rows written or read at once when columns are put side by side [samples].
ROWS = 1 << 16

#: Bytes of a mapped array read between two :func:`drop` by :func:`pieces`.
PIECE_BYTES = 1 << 25


def _mmap_of(x: Any) -> Any:
    """The :class:`mmap.mmap` behind an array (a memmap, or a view of one), else None."""
    seen = 0
    while x is not None and seen < 64:
        if isinstance(x, mmap.mmap):
            return x
        m = getattr(x, "_mmap", None) if isinstance(x, np.memmap) else None
        if m is not None:
            return m
        x = getattr(x, "base", None)
        seen += 1
    return None


def mapped(x: Any) -> bool:
    """Whether ``x`` is an array read from a file mapping (or a view of one)."""
    return isinstance(x, np.ndarray) and _mmap_of(x) is not None


def drop(x: Any) -> None:
    """Give back the pages of the file mapping behind ``x`` (nothing for an array in memory,
    or where ``madvise`` is unsupported)."""
    m = _mmap_of(x) if isinstance(x, np.ndarray) else None
    if m is not None and hasattr(m, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        try:
            m.madvise(mmap.MADV_DONTNEED)
        except (OSError, ValueError):
            pass


def pieces(x: np.ndarray, rows: slice = slice(None)) -> Iterator[slice]:
    """Slices of the ``rows`` of ``x`` (along axis 0; a slice of step 1, default all) of at
    most :data:`PIECE_BYTES` each (at least one row), the pages of ``x`` given back
    (:func:`drop`) after each: a read of a few columns of a mapped (N, k) array touches every
    page, so it is read piece by piece. One slice, all the rows, for an array in memory."""
    a0, n, st = rows.indices(int(x.shape[0]))
    if st != 1:
        raise ValueError(f"pieces: rows must be a slice of step 1, got {rows}")
    if not mapped(x):
        yield slice(a0, max(a0, n))
        return
    # the bytes a row spans in the file (a column of a (T, k) array: its stride)
    row = max(1, int(x.itemsize * np.prod(x.shape[1:], dtype=np.int64)), abs(x.strides[0]))
    step = max(1, PIECE_BYTES // row)
    for a in range(a0, n, step):
        try:
            yield slice(a, min(n, a + step))
        finally:   # also when the loop over the pieces stops early
            drop(x)


#: Every array mapped by a :class:`Scratch` of this process (not kept alive here).
_LIVE: list[weakref.ref] = []
_LIVE_LOCK = threading.Lock()


def _register(x: np.memmap) -> None:
    with _LIVE_LOCK:
        if len(_LIVE) >= 256:   # forget the arrays that are gone
            _LIVE[:] = [r for r in _LIVE if r() is not None]
        _LIVE.append(weakref.ref(x))


def drop_all() -> None:
    """:func:`drop` of every array mapped by a :class:`Scratch` of this process that is still
    alive (whichever stage holds it: a read that walks one array gives back the pages of all
    the others it touched before)."""
    if not _LIVE:
        return
    with _LIVE_LOCK:
        refs = list(_LIVE)
    for r in refs:
        x = r()
        if x is not None:
            drop(x)


class Scratch:
    """Arrays written to files in a private folder under ``root`` and mapped back read-only.

    Parameters
    ----------
    root : path
        Where the private folder is made (it must exist and be writable).
    """

    def __init__(self, root: str | Path) -> None:
        try:
            self.path = Path(tempfile.mkdtemp(prefix="pfva-scratch-", dir=root))
        except OSError as e:
            raise OSError(f"scratch folder {str(root)!r}: cannot make a folder there ({e}); "
                          "give a writable one") from None
        self._maps: list[weakref.ref] = []   # what is mapped (not kept alive here)
        self.names: list[str] = []   # what was put, in order
        self._files = 0   # files made
        self.nbytes = 0
        self._gone = weakref.finalize(self, shutil.rmtree, str(self.path), True)

    def _file(self, name: str) -> Path:
        """A new file's path for the array ``name`` (a file of its own: arrays of one name
        may be written side by side, by threads)."""
        with _LIVE_LOCK:
            self._files += 1
            k = self._files
        return self.path / f"{name}.{k}.bin"

    def _fail(self, nbytes: int, e: OSError) -> OSError:
        return OSError(f"scratch folder {str(self.path)!r}: cannot write {nbytes} bytes ({e}); "
                       "give another with spill=DIR (--scratch DIR)")

    def _map(self, name: str, f: Path, dtype: Any, shape: tuple[int, ...],
             order: str = "C") -> np.memmap:
        if int(np.prod(shape)) == 0:   # an empty file cannot be mapped
            out: Any = np.empty(shape, dtype=dtype, order=order)   # type: ignore[call-overload]
        else:
            out = np.memmap(f, dtype=dtype, mode="r", shape=shape, order=order)
        try:
            f.unlink()   # POSIX: the mapping keeps the data; nothing is left behind
        except OSError:
            pass
        if isinstance(out, np.memmap):
            self._maps.append(weakref.ref(out))
            _register(out)
        self.names.append(name)
        self.nbytes += out.nbytes
        return out

    def put(self, name: str, x: np.ndarray) -> np.memmap:
        """``x`` written to the file ``name`` and mapped back read-only, in its own layout
        (C or Fortran order): the same shape, dtype and values."""
        x = np.asarray(x)
        order = "F" if x.flags.f_contiguous and not x.flags.c_contiguous else "C"
        f = self._file(name)
        try:
            # written through the file, not a writable mapping (whose dirty pages would count
            # as this process's memory until unmapped)
            (x.T if order == "F" else x).tofile(f)
        except OSError as e:
            raise self._fail(x.nbytes, e) from None
        return self._map(name, f, x.dtype, x.shape, order)

    def column(self, name: str, dtype: Any = np.float64) -> ColumnWriter:
        """A column written piece by piece (:meth:`ColumnWriter.write`), mapped back read-only
        by :meth:`ColumnWriter.done`."""
        return ColumnWriter(self, name, np.dtype(dtype))

    def stack(self, name: str, columns: Sequence[np.ndarray | None], rows: int = ROWS,
              fill: float = np.nan) -> np.memmap:
        """(T, k) C-order array of k (T,) columns side by side (``None``: a column of
        ``fill``), written ``rows`` rows at a time (each mapped column's pages given back as
        read), mapped back read-only: the values of ``np.column_stack``."""
        cols = list(columns)
        if not cols:
            raise ValueError("Scratch.stack: no columns given")
        T = next((int(np.shape(c)[0]) for c in cols if c is not None), None)
        if T is None:
            raise ValueError("Scratch.stack: every column is None (no length)")
        f = self._file(name)
        blk = np.empty((min(rows, max(T, 1)), len(cols)))
        try:
            with open(f, "wb") as fh:
                for a in range(0, T, blk.shape[0]):
                    b = min(T, a + blk.shape[0])
                    for k, c in enumerate(cols):
                        blk[: b - a, k] = fill if c is None else c[a:b]
                    blk[: b - a].tofile(fh)
                    for c in cols:
                        drop(c)
        except OSError as e:
            raise self._fail(8 * T * len(cols), e) from None
        return self._map(name, f, np.float64, (T, len(cols)))

    def concat(self, name: str, parts: Sequence[np.ndarray], rows: int = ROWS) -> np.memmap:
        """Arrays one after the other along axis 0 (the values of ``np.concatenate``),
        written ``rows`` rows at a time, mapped back read-only."""
        parts = [np.asarray(p) for p in parts]
        if not parts:
            raise ValueError("Scratch.concat: no arrays given")
        f = self._file(name)
        shape = (sum(p.shape[0] for p in parts),) + parts[0].shape[1:]
        dtype = np.result_type(*parts)
        try:
            with open(f, "wb") as fh:
                for p in parts:
                    for a in range(0, p.shape[0], rows):
                        np.ascontiguousarray(p[a:a + rows], dtype=dtype).tofile(fh)
                        drop(p)
        except OSError as e:
            raise self._fail(int(np.prod(shape)) * dtype.itemsize, e) from None
        return self._map(name, f, dtype, shape)

    def release(self) -> None:
        """Drop the mapped pages from this process's memory (they are read again from the
        page cache or the file when next used)."""
        for r in self._maps:
            drop(r())


class ColumnWriter:
    """A 1-D array written to a :class:`Scratch` file piece by piece (a long log's column as
    it is read): :meth:`write` appends, :meth:`done` maps it back read-only."""

    def __init__(self, scratch: Scratch, name: str, dtype: np.dtype) -> None:
        self._sc, self.name, self.dtype = scratch, name, dtype
        self._f = scratch._file(name)
        self.size = 0
        try:
            self._fh: Any = open(self._f, "wb")
        except OSError as e:
            raise scratch._fail(0, e) from None

    def write(self, x: np.ndarray) -> None:
        """Append the values of ``x`` (1-D)."""
        x = np.ascontiguousarray(x, dtype=self.dtype).reshape(-1)
        try:
            x.tofile(self._fh)
        except OSError as e:
            raise self._sc._fail(x.nbytes, e) from None
        self.size += x.size

    def done(self) -> np.memmap:
        """The column written so far, mapped back read-only."""
        self._fh.close()
        return self._sc._map(self.name, self._f, self.dtype, (self.size,))
