"""Full-rate arrays of a long run kept on disk, read back window by window.

A prepared run's states and torques at the measured rate (:class:`~.states.PreparedRun`'s
``phi``, ``dphi``, ``ddphi``, ``tau``: 456 bytes a sample on an all-PFVA Panda, 1.6 GB an hour
at 1 kHz) are read by the fit only in time windows (:func:`~.chunks.grid_columns`) and, a
column at a time, by a few candidates. :class:`Scratch` writes them once to files in a
scratch folder and maps them back read-only (:class:`numpy.memmap`, the same layout and
numbers: a drop-in array); :func:`release` drops the pages a window has read from the
process (``madvise(MADV_DONTNEED)``: the data stays in the file and the page cache, so that
the resident memory of a long run is its windows', not its length's), and :func:`take` reads
fitting-grid rows in pieces.

The files are unlinked as soon as they are mapped (POSIX: the mapping keeps the data until
it goes), so nothing is left behind when the process ends, and their folder is removed with
the :class:`Scratch`; a system that cannot unlink a mapped file (Windows) leaves them in the
scratch folder. A scratch folder on a RAM file system (``tmpfs``) saves nothing: give one on
a disk (``scratch=DIR`` of :func:`~.states.prepare`, ``--scratch DIR`` of ``pfva diagnose``).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..._scratch import Scratch, drop, drop_all, mapped, pieces

__all__ = [
    "Columns",
    "Scratch",
    "SPILL_BYTES",
    "SPILL_WORDS",
    "FIELDS",
    "drop",
    "mapped",
    "read",
    "read_store",
    "release",
    "rows_product",
    "spill_record",
    "spill_wanted",
    "spill_words",
    "take",
]

#: A run is spilled by default when its full-rate states and torques take more than this
#: [bytes] (1 GB: about 40 minutes of an all-PFVA Panda at 1 kHz).
SPILL_BYTES = 1 << 30


def spill_wanted(spill: Any, nbytes: int, scratch: str | Path | None = None) -> Path | None:
    """The scratch folder of a run whose full-rate arrays take ``nbytes``, or None (kept in
    memory). ``spill``: None (automatic) spills when ``nbytes`` > :data:`SPILL_BYTES` (the
    environment variable ``PFVA_SPILL_BYTES`` sets the threshold), True always, False never,
    a folder always there. The folder: ``scratch``, else ``PFVA_SCRATCH``, else the
    system's temporary folder; it must exist."""
    if spill is not None and not isinstance(spill, (bool, str, os.PathLike)):
        raise TypeError(f"spill={spill!r}: expected None (automatic), True, False or a folder")
    if spill is False:
        return None
    if spill is None:
        env = os.environ.get("PFVA_SPILL_BYTES")
        try:
            limit = SPILL_BYTES if env is None else int(float(env))
        except ValueError:
            raise ValueError(f"PFVA_SPILL_BYTES={env!r}: expected a number of bytes") from None
        if nbytes <= limit:
            return None
    if not isinstance(spill, bool) and spill is not None:
        where, what = spill, "spill"
    elif scratch is not None:
        where, what = scratch, "scratch"
    elif os.environ.get("PFVA_SCRATCH"):
        where, what = os.environ["PFVA_SCRATCH"], "PFVA_SCRATCH"
    else:
        return Path(tempfile.gettempdir())
    p = Path(where)
    if not p.is_dir():
        raise ValueError(
            f"{what}={str(where)!r}: the scratch folder does not exist (expected "
            "an existing folder on a disk)"
        )
    return p


#: ``--spill`` words → ``spill`` of :func:`spill_wanted`.
SPILL_WORDS: dict[str, bool | None] = {"auto": None, "always": True, "never": False}


def spill_record(arrays: dict[str, Any], folder: str | Path) -> dict[str, Any]:
    """``meta["spilled"]`` of a run: the bytes and names of those of its full-rate
    ``arrays`` (name → array) that are in files, and their folder."""
    kept = {k: x for k, x in arrays.items() if mapped(x)}
    return {
        "bytes": int(sum(x.nbytes for x in kept.values())),
        "folder": str(folder),
        "fields": list(kept),
    }


def read_store(
    path: str | Path, spill: Any = None, scratch: str | Path | None = None
) -> Scratch | None:
    """Where the columns of the run file ``path`` go as they are read
    (:func:`pfva_dyn.measure.read_measurement`'s ``store``): a :class:`Scratch` when the run
    will be spilled (:func:`spill_wanted` of twice its raw columns at 8 bytes a value, about
    its prepared arrays: a Parquet file's rows and columns, half a text file's bytes), else
    None (memory). ``spill`` may also be a word of ``--spill``: auto, always, never."""
    spill = SPILL_WORDS.get(spill, spill) if isinstance(spill, str) else spill
    if spill is False:
        return None
    p = Path(path)
    try:
        if p.suffix.lower() in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            md = pq.ParquetFile(p).metadata
            nbytes = 8 * int(md.num_rows) * int(md.num_columns)
        else:
            nbytes = p.stat().st_size // 2
    except Exception:  # noqa: BLE001 - unreadable here: the reader names the problem
        return None
    room = spill_wanted(spill, 2 * nbytes, scratch)
    return None if room is None else Scratch(room)


class Columns:
    """k full-rate columns of T samples, set one at a time (``cols[j] = x``) and read back
    (``cols[j]``): side by side in one (T, k) array in memory, or, with a :class:`Scratch`,
    each in a file of its own until :meth:`array` puts them side by side in one file (so
    that a long run's states are made column by column without holding them in memory).

    Parameters
    ----------
    T, k : int
    scratch : Scratch, optional
        Where the columns go (default: memory).
    name : str
        The file name of the (T, k) array.
    into : (T, k) float array, optional
        In memory, the array written (default a new one).
    """

    def __init__(
        self,
        T: int,
        k: int,
        scratch: Scratch | None = None,
        name: str = "",
        into: np.ndarray | None = None,
    ) -> None:
        self.sc, self.name, self.shape = scratch, name, (int(T), int(k))
        self._arr = (
            None if scratch is not None else (into if into is not None else np.empty(self.shape))
        )
        self._cols: list[Any] = [None] * int(k)

    def __setitem__(self, j: int, x: np.ndarray) -> None:
        if self._arr is not None:
            self._arr[:, j] = x
            self._cols[j] = self._arr[:, j]
        else:
            self._cols[j] = self.sc.put(
                f"{self.name}.{j}",  # type: ignore[union-attr]
                np.asarray(x, dtype=float),
            )

    def __getitem__(self, j: int) -> np.ndarray:
        got = self._cols[j]
        if got is None:
            raise IndexError(f"column {j} of {self.name or 'the columns'} was not set")
        return got

    def __len__(self) -> int:
        return self.shape[1]

    def array(self) -> np.ndarray:
        """The (T, k) array: in memory, or read-only from its file (the columns' files go)."""
        if self._arr is not None:
            return self._arr
        if self.shape[1] == 0:
            return np.empty(self.shape)
        out = self.sc.stack(self.name, [self[j] for j in range(self.shape[1])])  # type: ignore
        self._cols = [None] * self.shape[1]
        return out


#: The full-rate fields of a prepared run that may be in files.
FIELDS = ("phi", "dphi", "ddphi", "tau", "theta_meas")


def release(run: Any) -> None:
    """Give back the pages of a run's arrays that are in files (its full-rate fields and
    cached raw-time states), and of every other array in a scratch file of this process
    (:func:`~pfva_dyn._scratch.drop_all`: the transmitted torques, the packed regressor,
    another run's fields): see :meth:`Scratch.release`. Nothing when nothing is in files."""
    for x in [getattr(run, k, None) for k in FIELDS] + list(
        getattr(run, "_cache", {}).get("raw_states", ())
    ):
        drop(x)
    drop_all()


#: Full-rate rows read between two releases by :func:`take` [samples].
TAKE_ROWS = 1 << 17


def take(run: Any, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``x[idx]`` (rows ``idx`` of a full-rate array of ``run``: indices or a mask) as an array
    in memory; of a spilled run, increasing rows are read :data:`TAKE_ROWS` full-rate rows at
    a time, its pages released after each (a fitting-grid sample every few rows touches
    every page)."""
    if not mapped(x):
        return x[idx]
    idx = np.asarray(idx)
    if idx.dtype == bool:  # a mask of the rows
        idx = np.flatnonzero(idx)
    if idx.size > 1 and np.any(np.diff(idx) < 0):  # in pieces needs increasing rows
        return x[idx]
    out = np.empty((idx.size,) + x.shape[1:], dtype=x.dtype)
    cuts = np.searchsorted(idx, np.arange(0, int(x.shape[0]) + TAKE_ROWS, TAKE_ROWS))
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b > a:
            out[a:b] = x[idx[a:b]]
            release(run)
    return out


def read(x: np.ndarray) -> np.ndarray:
    """A full-rate array (or a view of one: an input's column) in memory: of a file a copy
    read in :func:`~pfva_dyn._scratch.pieces`, its pages given back after each (a column of
    a (T, m) file touches every page); else ``x`` itself."""
    if not mapped(x):
        return x
    out = np.empty(x.shape, dtype=x.dtype)
    for r in pieces(x):
        out[r] = x[r]
    return out


def rows_product(x: np.ndarray, g: np.ndarray, store: Scratch | None = None) -> np.ndarray:
    """``x @ g`` of a full-rate (T, n) array and an (n,) vector: of a file in
    :func:`~pfva_dyn._scratch.pieces`, its pages given back after each (the same numbers:
    rows are independent), written to a file of ``store`` when given (and returned
    mapped)."""
    if not mapped(x):
        return x @ g
    w = None if store is None else store.column("rows_product")
    out = np.empty(int(x.shape[0])) if w is None else None
    for r in pieces(x):
        if w is None:
            out[r] = x[r] @ g
        else:
            w.write(x[r] @ g)
    return out if w is None else w.done()


def spill_words(meta: dict[str, Any]) -> str | None:
    """Where a prepared run's full-rate arrays are (its ``meta``), in words; None when they
    are in memory."""
    sp = meta.get("spilled")
    if not sp:
        return None
    b = float(sp["bytes"])
    size = f"{b / 1e9:.3g} GB" if b >= 1e9 else f"{b / 1e6:.3g} MB"
    return f"its full-rate arrays ({size}) are in files in {sp['folder']} (--spill, --scratch)"
