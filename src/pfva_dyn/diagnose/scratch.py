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

import mmap
import os
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Scratch", "SPILL_BYTES", "FIELDS", "mapped", "release", "spill_wanted",
           "spill_words", "take"]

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
        raise ValueError(f"{what}={str(where)!r}: the scratch folder does not exist (expected "
                         "an existing folder on a disk)")
    return p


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
        self._maps: list[np.memmap] = []
        self.names: list[str] = []   # what was put, in order
        self.nbytes = 0
        self._gone = weakref.finalize(self, shutil.rmtree, str(self.path), True)

    def put(self, name: str, x: np.ndarray) -> np.memmap:
        """``x`` written to the file ``name`` and mapped back read-only, in its own layout
        (C or Fortran order): the same shape, dtype and values."""
        x = np.asarray(x)
        order = "F" if x.flags.f_contiguous and not x.flags.c_contiguous else "C"
        f = self.path / f"{name}.bin"
        try:
            # written through the file, not a writable mapping (whose dirty pages would count
            # as this process's memory until unmapped)
            (x.T if order == "F" else x).tofile(f)
            out = np.memmap(f, dtype=x.dtype, mode="r", shape=x.shape, order=order)
        except OSError as e:
            raise OSError(f"scratch folder {str(self.path)!r}: cannot write {x.nbytes} bytes "
                          f"({e}); give another with spill=DIR (--scratch DIR)") from None
        try:
            f.unlink()   # POSIX: the mapping keeps the data; nothing is left behind
        except OSError:
            pass
        self._maps.append(out)
        self.names.append(name)
        self.nbytes += x.nbytes
        return out

    def release(self) -> None:
        """Drop the mapped pages from this process's memory (they are read again from the
        page cache or the file when next used)."""
        for a in self._maps:
            _drop(a)


def mapped(x: Any) -> bool:
    """Whether ``x`` is an array read from a file mapping (a spilled run's)."""
    return isinstance(x, np.memmap) and getattr(x, "_mmap", None) is not None


def _drop(x: Any) -> None:
    """``madvise(MADV_DONTNEED)`` on the mapping of ``x`` (nothing where unsupported)."""
    if mapped(x) and hasattr(x._mmap, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        try:
            x._mmap.madvise(mmap.MADV_DONTNEED)
        except (OSError, ValueError):
            pass


#: The full-rate fields of a prepared run that may be in files.
FIELDS = ("phi", "dphi", "ddphi", "tau", "theta_meas")


def release(run: Any) -> None:
    """Give back the pages of a run's arrays that are in files (its full-rate fields and
    cached raw-time states): see :meth:`Scratch.release`. Nothing for a run in memory."""
    for x in [getattr(run, k, None) for k in FIELDS] + list(
            getattr(run, "_cache", {}).get("raw_states", ())):
        _drop(x)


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
    if idx.dtype == bool:   # a mask of the rows
        idx = np.flatnonzero(idx)
    if idx.size > 1 and np.any(np.diff(idx) < 0):   # in pieces needs increasing rows
        return x[idx]
    out = np.empty((idx.size,) + x.shape[1:], dtype=x.dtype)
    cuts = np.searchsorted(idx, np.arange(0, int(x.shape[0]) + TAKE_ROWS, TAKE_ROWS))
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b > a:
            out[a:b] = x[idx[a:b]]
            release(run)
    return out


def spill_words(meta: dict[str, Any]) -> str | None:
    """Where a prepared run's full-rate arrays are (its ``meta``), in words; None when they
    are in memory."""
    sp = meta.get("spilled")
    if not sp:
        return None
    b = float(sp["bytes"])
    size = f"{b / 1e9:.3g} GB" if b >= 1e9 else f"{b / 1e6:.3g} MB"
    return f"its full-rate arrays ({size}) are in files in {sp['folder']} (--spill, --scratch)"
