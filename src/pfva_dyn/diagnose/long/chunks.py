"""Columns of a long run in time chunks: filtered like the torques, sampled on the fitting grid.

A prepared run keeps its states at the full sample rate ((T, m) arrays: small), but the
regressor columns of the candidate library are (T, m, p): at 1 kHz for ten minutes and a few
hundred columns they do not fit in memory. :func:`grid_columns` evaluates a column function
chunk by chunk over time, low-passes each chunk with the run's zero-phase filter and keeps only
the samples of the fitting grid, so that memory at the full rate is bounded by the chunk
length, not the run length.

Exactness. The chunks overlap by :func:`overlap_samples` on each side: the length after which
the filter's impulse response has decayed below 1e-15 of its peak (many settling lengths of the
IIR filter). A segment's first and last chunks get the same odd padding as the whole segment,
so every sample of the fitting grid equals the whole-segment result to rounding (the tests
check 1e-12 relative); one chunk per segment *is* the in-memory computation. Segments
(separately filtered runs, :attr:`PreparedRun.segments`) are never filtered across.

A signal that is zero but at a few samples (the switch updates of the switching columns) is
filtered without forming it: :func:`sparse_on_grid` adds the filter's impulse response of
every sample (and filters a segment's ends exactly, in a window).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .scratch import drop, release

__all__ = [
    "DEFAULT_CHUNK",
    "windows",
    "lowpass",
    "overlap_samples",
    "segments_of",
    "grid_columns",
    "filtfilt",
    "filtfilt_columns",
    "sparse_on_grid",
    "sparse_columns",
    "blend",
]

#: Default chunk core length [samples]: windows of this plus twice the overlap stay in the
#: processor cache, where the filter runs several times faster than over a long array.
DEFAULT_CHUNK = 1 << 16

#: Values (samples × columns) of one window of a wide column function at most (by default):
#: 2²³ doubles, 64 MB, so that a few hundred regressor columns do not take a chunk's memory
#: beyond the narrow columns'.
WINDOW_VALUES = 1 << 23

#: Values (samples × columns) of one block of a window's columns blended, filtered and
#: sampled at a time by :func:`grid_columns`: 2¹⁸ doubles, 2 MB (the temporaries of two
#: blocks, one per thread, stay small: fresh memory costs more than the arithmetic).
BLOCK_VALUES = 1 << 18


def overlap_samples(sos: np.ndarray | None, tol: float = 1e-14) -> int:
    """Samples after which the impulse response of ``sos`` stays below ``tol`` of its peak.

    From the slowest pole (radius r): n = 1.25 ln(tol) / ln(r) (the margin covers the
    polynomial factor of clustered poles); 0 without a filter.
    """
    if sos is None:
        return 0
    a = np.asarray(sos, float)
    return _overlap(a.tobytes(), a.shape, float(tol))


@functools.lru_cache(maxsize=64)
def _overlap(sos: bytes, shape: tuple[int, ...], tol: float) -> int:
    """:func:`overlap_samples` of the filter ``sos`` (its bytes and shape), kept: asked at
    every impulse response and column window of a run."""
    from scipy.signal import sos2zpk

    _, p, _ = sos2zpk(np.frombuffer(sos).reshape(shape))
    r = float(np.max(np.abs(p))) if p.size else 0.0
    if r <= 0.0:
        return 1
    if r >= 1.0:
        raise ValueError(f"the torque filter is not stable (pole radius {r:.6g})")
    return int(math.ceil(1.25 * math.log(tol) / math.log(r))) + 8


def segments_of(run: Any) -> list[tuple[int, int, int, Any]]:
    """(start, stop, padlen, sos) of every separately filtered sample range of a run."""
    if run.segments:
        return [tuple(s) for s in run.segments]  # type: ignore[misc]
    return [(0, int(run.t.size), int(run.padlen), run.sos)]


@functools.lru_cache(maxsize=64)
def _steady_state(sos: bytes, shape: tuple[int, ...]) -> np.ndarray:
    """``scipy.signal.sosfilt_zi`` of the filter ``sos`` (its bytes and shape), kept: the same
    few filters are applied hundreds of times in a diagnosis."""
    from scipy.signal import sosfilt_zi

    zi = sosfilt_zi(np.frombuffer(sos).reshape(shape))
    zi.setflags(write=False)
    return zi


def zero_phase(sos: Any, x: np.ndarray, padlen: int) -> np.ndarray:
    """``scipy.signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)``, the same
    numbers bit for bit, at less cost per call: its steps (the odd extension, the initial
    states ``sosfilt_zi`` scaled by the first sample, a forward and a backward ``sosfilt``)
    on the columns laid out along the rows of one (columns, samples) array formed once, and
    the initial states of the filter kept (:func:`_steady_state`). The filter treats the
    columns independently, so the layout changes no number. Anything but float input along
    an axis longer than ``padlen`` goes to ``sosfiltfilt`` itself (its checks and errors)."""
    from scipy.signal import sosfilt, sosfiltfilt

    a = np.asarray(sos)
    x = np.asarray(x)
    n = x.shape[0] if x.ndim else 0
    e = int(padlen)
    if (x.dtype != np.float64 or a.dtype != np.float64 or a.ndim != 2 or a.shape[1] != 6
            or not 0 <= e < n or not np.all(a[:, 3] == 1)):
        return sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)
    zi = _steady_state(np.ascontiguousarray(a).tobytes(), a.shape)  # (sections, 2)
    flat = x.reshape(n, -1)
    ext = np.empty((flat.shape[1], n + 2 * e))
    ext[:, e : e + n] = flat.T
    if e > 0:  # odd_ext's arithmetic: 2 x₀ − x_k at the start, 2 x_{n-1} − x_{n-1-k} at the end
        ext[:, :e] = (2 * flat[0:1] - flat[e:0:-1]).T
        ext[:, e + n :] = (2 * flat[-1:] - flat[-2 : -(e + 2) : -1]).T
    y = sosfilt(a, ext, axis=-1, zi=zi[:, None, :] * ext[None, :, 0:1])[0]
    y = sosfilt(a, y[:, ::-1], axis=-1, zi=zi[:, None, :] * y[None, :, -1:])[0][:, ::-1]
    return y[:, e : e + n].T.reshape(x.shape)


def filtfilt(sos: Any, x: np.ndarray, padlen: int) -> np.ndarray:
    """``sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)`` (:func:`zero_phase`);
    identity without a filter. Wide arrays are filtered in blocks of columns (bounded
    temporaries), two threads at a time (the filter releases the GIL; columns are
    independent: the same numbers)."""
    x = np.asarray(x, dtype=float)
    if sos is None:
        return x
    flat = x.reshape(x.shape[0], -1)
    k = flat.shape[1]
    if k < 4 or flat.size < 1 << 20:
        return zero_phase(sos, x, padlen)
    from concurrent.futures import ThreadPoolExecutor

    width = max(1, min((k + 1) // 2, (1 << 21) // flat.shape[0]))  # ≤ 16 MB per block
    out = np.empty_like(flat)

    def one(a: int) -> None:
        out[:, a : a + width] = zero_phase(sos, flat[:, a : a + width], padlen)

    with ThreadPoolExecutor(2) as ex:
        list(ex.map(one, range(0, k, width)))
    return out.reshape(x.shape)


def filtfilt_columns(
    sos: Any, columns: Sequence[np.ndarray], padlen: int, out: Any = None
) -> np.ndarray:
    """:func:`filtfilt` of ``np.column_stack(columns)`` without stacking them: each (T,)
    column is filtered on its own into the (T, k) result (two threads at a time), so that a
    long run's measured columns are filtered with one (T, k) array, the result. The same
    numbers (the filter treats the columns of a block independently). ``out``: a
    :class:`~.scratch.Columns` to set the filtered columns in (its :meth:`array` is
    returned: in files, a long run's torques are never all in memory); a mapped column's
    pages are given back once filtered."""
    from .scratch import Columns

    cols = list(columns)
    if not cols:
        raise ValueError("filtfilt_columns: no columns given")
    res = Columns(np.shape(cols[0])[0], len(cols)) if out is None else out
    if sos is None:
        for k, c in enumerate(cols):
            res[k] = c
        return res.array()
    def one(k: int) -> None:
        res[k] = zero_phase(sos, np.asarray(cols[k], dtype=float), padlen)
        drop(cols[k])

    if len(cols) < 2 or len(cols) * np.shape(cols[0])[0] < 1 << 20:
        for k in range(len(cols)):
            one(k)
        return res.array()
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as ex:
        list(ex.map(one, range(len(cols))))
    return res.array()


def windows(
    s0: int, s1: int, overlap: int, chunk: int | None = None, width: int = 1
) -> list[tuple[int, int, int, int]]:
    """Chunks of the segment ``s0 .. s1 - 1``: (core start, core stop, window start, window
    stop); the cores tile the segment, each window adds ``overlap`` samples on both sides
    (clipped to the segment). ``chunk`` 0: one chunk (the whole segment); ``None``: the
    default core, shortened for ``width`` columns so that a window holds at most
    :data:`WINDOW_VALUES` values (but at least four overlaps long)."""
    core = (
        max(min(DEFAULT_CHUNK, WINDOW_VALUES // max(int(width), 1) - 2 * overlap), 4 * overlap)
        if chunk is None
        else int(chunk)
    )
    n = s1 - s0
    if core <= 0 or n <= core + 2 * overlap:
        return [(s0, s1, s0, s1)]
    k = int(math.ceil(n / core))
    e = np.linspace(s0, s1, k + 1).round().astype(int).tolist()
    return [(a, b, max(s0, a - overlap), min(s1, b + overlap)) for a, b in zip(e[:-1], e[1:])]


def windows_around(
    rows: np.ndarray, s0: int, s1: int, overlap: int, chunk: int | None = None, width: int = 1
) -> list[tuple[int, int, int, int]]:
    """Chunks as :func:`windows` (core start, core stop, window start, window stop) that cover
    only the sorted samples ``rows`` of the segment ``s0 .. s1 - 1``: each group of rows
    (rows more than two overlaps apart start a new group) is tiled by :func:`windows` from
    its first row to its last, and each window reaches ``overlap`` samples beyond its core
    (clipped to the segment), as the windows tiling the whole segment do."""
    rows = np.asarray(rows, dtype=int)
    if rows.size == 0:
        return []
    out = []
    for g in np.split(rows, np.flatnonzero(np.diff(rows) > 2 * overlap) + 1):
        for c0, c1, _, _ in windows(int(g[0]), int(g[-1]) + 1, overlap, chunk, width):
            out.append((c0, c1, max(s0, c0 - overlap), min(s1, c1 + overlap)))
    return out


def lowpass(
    run: Any, x: np.ndarray, *, chunk: int | None = None, rows: np.ndarray | None = None
) -> np.ndarray:
    """The run's zero-phase low pass of ``x`` (T, ...) segment by segment, in chunks; with
    ``rows`` (sorted sample indices) only those rows are returned. A spilled run's pages
    (``x`` a column of one of its files) are given back after each window."""
    x = np.asarray(x, dtype=float)
    out = np.empty((x.shape[0] if rows is None else rows.size,) + x.shape[1:])
    for s0, s1, pad, sos in segments_of(run):
        L = overlap_samples(sos)
        for c0, c1, w0, w1 in windows(s0, s1, L, chunk):
            if rows is None:
                a, b = c0, c1
                src = np.arange(c0, c1)
            else:
                a, b = np.searchsorted(rows, [c0, c1])
                src = rows[a:b]
            if b <= a:
                continue
            y = filtfilt(sos, x[w0:w1], min(pad, w1 - w0 - 1))
            release(run)  # (``x`` in a file of the run's: its pages of this window)
            out[a:b] = y[src - w0]
    return out


def grid_columns(
    run: Any,
    fn: Callable[[int, int], np.ndarray],
    *,
    chunk: int | None = None,
    width: int = 1,
    progress: Callable[[int, int], None] | None = None,
    select: np.ndarray | None = None,
    store: Any = None,
    around: bool = False,
) -> np.ndarray:
    """``run.on_grid(fn(0, T))`` without evaluating ``fn`` on the whole run at once.

    Parameters
    ----------
    run : PreparedRun
    fn : callable (a, b) -> (b - a, ...) array
        Columns at the samples ``a .. b - 1`` of the run's grid; of an irregular run
        (``run.sampling``), at its raw samples ``a .. b - 1``, interpolated to the grid like
        the data (:meth:`~.estimation.Sampling.to_grid`).
    chunk : int, optional
        Chunk core length [samples] (default :data:`DEFAULT_CHUNK`, at least four times the
        overlap; ``0``: one chunk per segment, the in-memory computation).
    progress : callable (done, total), optional
        Called after every chunk with the samples done and the total.
    width : int
        Number of columns ``fn`` returns (a hint: the default chunk of a wide function is
        shorter, see :func:`windows`).
    select : (N,) bool array or indices, optional
        Only these samples of the fitting grid (chunks without any are skipped).
    store : Scratch, optional
        Write the result's rows to a file of this :class:`~.scratch.Scratch` as the windows
        are done, and return it mapped read-only (a long run's wide columns are never all in
        memory); the same values.
    around : bool
        With ``select``: the windows are laid around the selected samples
        (:func:`windows_around`) instead of tiling each segment, so ``fn`` is evaluated only
        within an overlap of them (the held-out part of a run: its share of the cost).

    Returns
    -------
    (N, ...) array
        The columns filtered like the torques, on the fitting grid ``run.fit_index`` (its
        ``select`` samples).
    """
    smp = getattr(run, "sampling", None)
    gi = _grid_interp(run)  # an irregular run: every grid point's raw neighbours
    fi = np.asarray(run.fit_index)
    if select is not None:
        fi = fi[select]
    out: np.ndarray | None = None
    T = int(run.t.size)
    done = 0
    w, wrote = None, 0  # the file's writer (``store``) and the rows it has
    for s0, s1, pad, sos in segments_of(run):
        sel = np.flatnonzero((fi >= s0) & (fi < s1))
        if sel.size == 0:
            continue
        L = overlap_samples(sos)
        tiles = (windows_around(fi[sel], s0, s1, L, chunk, width) if around and select is not None
                 else windows(s0, s1, L, chunk, width))
        for c0, c1, w0, w1 in tiles:
            pick = sel[(fi[sel] >= c0) & (fi[sel] < c1)]
            if pick.size == 0:
                continue
            interp = None
            if gi is None:
                x = np.asarray(fn(w0, w1), dtype=float)
                if x.shape[0] != w1 - w0:
                    raise ValueError(
                        f"column function returned {x.shape[0]} rows for "
                        f"samples {w0}..{w1 - 1} ({w1 - w0} expected)"
                    )
            else:  # columns at the raw times that the window's grid points interpolate
                i, wt = gi[0][w0:w1], gi[1][w0:w1]
                r0, r1 = int(i.min()), min(int(i.max()) + 2, int(smp.t_raw.size))
                x = np.asarray(fn(r0, r1), dtype=float)
                interp = (i - r0, wt, np.minimum(i + 1, r1 - 1) - r0)
            release(run)  # a spilled run's pages of this window (kept in its files)
            y = _filtered_rows(x, sos, min(pad, w1 - w0 - 1), fi[pick] - w0, interp)
            del x
            tail = y.shape[1:]
            if store is not None:  # the picks follow each other: rows appended in order
                if w is None:
                    w = store.column("grid_columns")
                if pick[0] > wrote:  # rows no window reaches: zero, as in memory
                    w.write(np.zeros((int(pick[0]) - wrote,) + tail))
                w.write(y)
                wrote = int(pick[-1]) + 1
            else:
                if out is None:
                    out = np.zeros((fi.size,) + tail)
                out[pick] = y
            done += c1 - c0
            if progress is not None:
                progress(done, T)
    if w is not None:
        if wrote < fi.size:
            w.write(np.zeros((fi.size - wrote,) + tail))
        return w.done().reshape((fi.size,) + tail)
    if out is None:
        if fi.size or not T:
            raise ValueError("the run has no fitting-grid samples")
        # nothing selected (a validation run's training part): no rows, the columns' shape
        return np.zeros((0,) + np.asarray(fn(0, 1), dtype=float).shape[1:])
    return out


def _filtered_rows(
    x: np.ndarray, sos: Any, padlen: int, rows: np.ndarray, interp: Any = None
) -> np.ndarray:
    """``filtfilt(sos, z, padlen)[rows]`` of ``z = x``, or of ``z = blend(x, *interp)`` (an
    irregular run's columns at its raw times, interpolated onto the grid), a block of
    columns at a time (two threads at a time): each block's columns are blended, filtered
    and picked alone, so the temporaries are one block's, not the window's (a wide window
    formed them anew several times over, most of the time a regressor's columns took).
    The same numbers: the columns are independent in both."""
    n = x.shape[0] if interp is None else np.asarray(interp[0]).size
    flat = x.reshape(x.shape[0], -1)
    k = flat.shape[1]
    out = np.empty((rows.size, k))
    width = max(1, BLOCK_VALUES // max(n, 1))
    S = None if interp is None else _blend_matrix(x.shape[0], *interp)

    def one(a: int) -> None:
        z = flat[:, a : a + width]
        if S is not None:
            z = S @ z   # (blend's numbers: the same two products and one sum per value)
        out[:, a : a + width] = filtfilt(sos, z, padlen)[rows]

    starts = range(0, k, width)
    if len(starts) > 1 and sos is not None:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(2) as ex:
            list(ex.map(one, starts))
    else:
        for a in starts:
            one(a)
    return out.reshape((rows.size,) + x.shape[1:])


def _blend_matrix(
    n: int, index: np.ndarray, weight: np.ndarray, right: np.ndarray | None = None
) -> Any:
    """:func:`blend` of ``n`` rows as a sparse matrix (rows of the result, ``n``): the same
    numbers (each row's product with the left row, then the right one's added, from zero),
    formed once for the blocks of columns of a window (each block's blend gathered its rows
    anew: 20–45 % more time on the narrow and wide blocks of the Panda run)."""
    from scipy.sparse import csr_matrix

    i = np.asarray(index)
    j = i + 1 if right is None else np.asarray(right)
    w = np.asarray(weight, float)
    vals = np.column_stack([1.0 - w, w]).ravel()
    return csr_matrix((vals, np.column_stack([i, j]).ravel(), np.arange(0, 2 * i.size + 1, 2)),
                      shape=(i.size, n))


def blend(
    x: np.ndarray, index: np.ndarray, weight: np.ndarray, right: np.ndarray | None = None
) -> np.ndarray:
    """``(1 - w) x[i] + w x[j]`` along axis 0: linear interpolation between the rows
    ``index`` and ``right`` (default ``index + 1``) of ``x`` with the weights ``weight`` of the
    right rows; two temporaries, and the same arithmetic (so the same numbers) as the
    expression."""
    w = np.asarray(weight, float).reshape((-1,) + (1,) * (x.ndim - 1))
    # (rows gathered by ``take``: the rows of ``x[i]``, half the time on two columns and
    # a few per cent less on hundreds, numpy 2)
    xa = np.asarray(x)
    out = xa.take(np.asarray(index), axis=0)
    out *= 1.0 - w
    rgt = xa.take(np.asarray(index) + 1 if right is None else np.asarray(right), axis=0)
    rgt *= w
    out += rgt
    return out


def _grid_interp(run: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(left raw neighbour, right weight) of every grid point of an irregular run, over all
    its segments; None for a uniform run (cached on the run)."""
    smp = getattr(run, "sampling", None)
    if smp is None:
        return None
    key = "grid_interp"
    if key not in run._cache:
        parts = getattr(smp, "parts", None)
        if parts is None:
            run._cache[key] = (np.asarray(smp.index), np.asarray(smp.weight, float))
        else:
            idx, w = [], []
            for g, r, sub in parts:
                n = g.stop - g.start
                if sub is None:
                    idx.append(r.start + np.arange(n))
                    w.append(np.zeros(n))
                else:
                    idx.append(r.start + np.asarray(sub.index))
                    w.append(np.asarray(sub.weight, float))
            run._cache[key] = (np.concatenate(idx), np.concatenate(w))
    return run._cache[key]


def _kernel(run: Any, sos: Any, L: int) -> np.ndarray:
    """The zero-phase filter's response to a unit impulse far from any edge, offsets -L..L."""
    key = ("kernel", np.asarray(sos).tobytes(), L)
    if key not in run._cache:
        e = np.zeros(4 * L + 1)
        e[2 * L] = 1.0
        run._cache[key] = filtfilt(sos, e, 0)[L : 3 * L + 1]
    return run._cache[key]


def sparse_on_grid(
    run: Any,
    samples: np.ndarray,
    values: np.ndarray,
    col: np.ndarray | None = None,
    ncols: int | None = None,
    *,
    compact: bool = False,
) -> Any:
    """``run.on_grid(to_run_grid(run, x))`` of a signal ``x`` that is zero except at a few
    samples, without forming it: each sample adds the filter's impulse response (the same
    numbers to the 1e-14 of :func:`overlap_samples`; near a segment's edges the edge is
    filtered exactly, in a window).

    Parameters
    ----------
    samples : (s,) int array
        Sample indices (of the state times: the raw times of an irregular run).
    values : (s,) or (s, c) array
        The signal at those samples.
    col : (s,) int array, optional
        With 1-D ``values``: the output column of each sample (``ncols`` columns).

    compact : bool
        Return only the fitting-grid rows the samples reach, as ``(r0, block)``: rows
        ``r0 .. r0 + len(block)`` of the result (the rest is zero).

    Returns
    -------
    (N, c) or (N, ncols) array on the fitting grid (``compact``: ``(r0, block)``).
    """
    samples = np.asarray(samples, dtype=int)
    vals = np.asarray(values, dtype=float)
    if col is not None:
        col = np.asarray(col, dtype=int)
        nc = int(ncols if ncols is not None else col.max() + 1)
        vals = vals.reshape(-1)
    else:
        vals = vals.reshape(samples.size, -1)
        nc = vals.shape[1]
    gi = _grid_interp(run)
    if gi is not None:  # raw samples → the grid points that interpolate them
        idx, w = gi
        Js, ris, ws = [], [], []
        for shift, wt in ((0, 1.0 - w), (1, w)):  # idx_j == s (left) or idx_j + 1 == s
            lo = np.searchsorted(idx, samples - shift, side="left")
            hi = np.searchsorted(idx, samples - shift, side="right")
            for i in np.flatnonzero(hi > lo):
                jj = np.arange(lo[i], hi[i])
                Js.append(jj)
                ris.append(np.full(jj.size, i))
                ws.append(wt[jj])
        J = np.concatenate(Js) if Js else np.zeros(0, int)
        ri = np.concatenate(ris) if ris else np.zeros(0, int)
        wts = np.concatenate(ws) if ws else np.zeros(0)
        gv = wts * vals[ri] if col is not None else wts[:, None] * vals[ri]
        gc = col[ri] if col is not None else None
    else:
        J, gv, gc = samples, vals, col
    fi = np.asarray(run.fit_index)
    r0, r1 = 0, fi.size
    if compact:  # the rows within reach: an impulse response, or an edge's window
        reach = 1 + max(2 * overlap_samples(sos) + pad + 1 for _, _, pad, sos in segments_of(run))
        r0, r1 = (
            int(r)
            for r in np.searchsorted(
                fi, [J.min() - reach, J.max() + reach + 1] if J.size else [0, 0]
            )
        )
    out = np.zeros((r1 - r0, nc))
    for s0, s1, pad, sos in segments_of(run):
        inseg = (J >= s0) & (J < s1)
        if not inseg.any():
            continue
        sel = np.flatnonzero((fi >= s0) & (fi < s1))
        F = fi[sel]
        sel -= r0  # rows of out
        if sos is None:  # no filter: the samples themselves
            for i in np.flatnonzero(inseg):
                r = np.searchsorted(F, J[i])
                if r < F.size and F[r] == J[i]:
                    if gc is None:
                        out[sel[r]] += gv[i]
                    else:
                        out[sel[r], gc[i]] += gv[i]
            continue
        L = overlap_samples(sos)
        K = _kernel(run, sos, L)
        M = L + pad + 1
        near = inseg & ((J - s0 < M) | (s1 - 1 - J < M))
        for i in np.flatnonzero(inseg & ~near):  # the impulse response, far from the edges
            a, b = np.searchsorted(F, [J[i] - L, J[i] + L + 1])
            if b <= a:
                continue
            h = K[F[a:b] - J[i] + L]
            if gc is None:
                out[sel[a:b]] += h[:, None] * gv[i][None, :]
            else:
                out[sel[a:b], gc[i]] += h * gv[i]
        for side in ("start", "end"):  # near an edge: filter that end of the segment
            pick = np.flatnonzero(
                near & ((J - s0 < M) if side == "start" else (s1 - 1 - J < M) & ~(J - s0 < M))
            )
            if pick.size == 0:
                continue
            if side == "start":
                w0, w1 = s0, min(s1, int(J[pick].max()) + L + 1)
            else:
                w0, w1 = max(s0, int(J[pick].min()) - L), s1
            cols_used = np.unique(gc[pick]) if gc is not None else np.arange(nc)
            xw = np.zeros((w1 - w0, cols_used.size))
            for i in pick:
                if gc is None:
                    xw[J[i] - w0] += gv[i]
                else:
                    xw[J[i] - w0, np.searchsorted(cols_used, gc[i])] += gv[i]
            yw = filtfilt(sos, xw, min(pad, w1 - w0 - 1))
            a, b = np.searchsorted(F, [w0, w1])
            out[np.ix_(sel[a:b], cols_used)] += yw[F[a:b] - w0]
    return (r0, out) if compact else out


def sparse_columns(
    run: Any, samples: np.ndarray, values: np.ndarray, col: np.ndarray, ncols: int, per: int = 64
) -> Any:
    """:func:`sparse_on_grid` with a column per group of samples, as a sparse matrix.

    A group's column is zero but within the filter's reach of its samples, so the dense
    (N, ncols) result of a run with a switch group per velocity reversal would grow with the
    square of the run length; the columns are formed ``per`` at a time over the rows they
    reach (the same numbers).

    Parameters
    ----------
    samples : (s,) int array
        Sample indices (of the state times).
    values : (s,) array
    col : (s,) int array
        The column of each sample, in ``0 .. ncols - 1``.
    ncols : int
    per : int
        Columns formed at once.

    Returns
    -------
    scipy.sparse.csc_matrix, (N, ncols)
    """
    from scipy import sparse

    samples = np.asarray(samples, dtype=int)
    vals = np.asarray(values, dtype=float).reshape(-1)
    col = np.asarray(col, dtype=int)
    N = int(np.asarray(run.fit_index).size)
    rows, cols, data = [np.zeros(0, int)], [np.zeros(0, int)], [np.zeros(0)]
    for c0 in range(0, int(ncols), int(per)):
        c1 = min(int(ncols), c0 + int(per))
        pick = np.flatnonzero((col >= c0) & (col < c1))
        if pick.size == 0:
            continue
        r0, blk = sparse_on_grid(
            run, samples[pick], vals[pick], col[pick] - c0, c1 - c0, compact=True
        )
        rr, cc = np.nonzero(blk)
        rows.append(rr + r0)
        cols.append(cc + c0)
        data.append(blk[rr, cc])
    return sparse.csc_matrix(
        (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(N, ncols)
    )
