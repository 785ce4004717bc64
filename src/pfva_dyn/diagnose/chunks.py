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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["DEFAULT_CHUNK_BYTES", "overlap_samples", "segments_of", "grid_columns", "filtfilt"]

#: Default memory of one chunk's full-rate columns [bytes]: the chunk core length is
#: ``max(4 x overlap, DEFAULT_CHUNK_BYTES / (8 columns) - 2 x overlap)`` samples.
DEFAULT_CHUNK_BYTES = 128 * 2**20


def overlap_samples(sos: np.ndarray | None, tol: float = 1e-14) -> int:
    """Samples after which the impulse response of ``sos`` stays below ``tol`` of its peak.

    From the slowest pole (radius r): n = 1.25 ln(tol) / ln(r) (the margin covers the
    polynomial factor of clustered poles); 0 without a filter.
    """
    if sos is None:
        return 0
    from scipy.signal import sos2zpk

    _, p, _ = sos2zpk(np.asarray(sos, float))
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


def filtfilt(sos: Any, x: np.ndarray, padlen: int) -> np.ndarray:
    """``sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)`` (identity without a
    filter), run along contiguous memory: the same numbers, several times faster on (T, k)
    arrays than filtering along a strided axis."""
    if sos is None:
        return np.asarray(x, dtype=float)
    from scipy.signal import sosfiltfilt

    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        return sosfiltfilt(sos, x, padtype="odd", padlen=padlen)
    xt = np.ascontiguousarray(np.moveaxis(x, 0, -1))
    return np.moveaxis(sosfiltfilt(sos, xt, axis=-1, padtype="odd", padlen=padlen), -1, 0)


_filt = filtfilt


def grid_columns(run: Any, fn: Callable[[int, int], np.ndarray], *,
                 chunk: int | None = None,
                 progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """``run.on_grid(fn(0, T))`` without evaluating ``fn`` on the whole run at once.

    Parameters
    ----------
    run : PreparedRun
        A run on a uniform grid (``run.sampling is None``).
    fn : callable (a, b) -> (b - a, ...) array
        Columns at the samples ``a .. b - 1`` of the run's grid.
    chunk : int, optional
        Chunk core length [samples] (default: from :data:`DEFAULT_CHUNK_BYTES` and the number
        of columns; ``0``: one chunk per segment, the in-memory computation).
    progress : callable (done, total), optional
        Called after every chunk with the samples done and the total.

    Returns
    -------
    (N, ...) array
        The columns filtered like the torques, on the fitting grid ``run.fit_index``.
    """
    if getattr(run, "sampling", None) is not None:
        raise ValueError("grid_columns needs a uniform run; an irregular run is resampled "
                         "with its columns (CandidateBuilder._grid)")
    fi = np.asarray(run.fit_index)
    out: np.ndarray | None = None
    T = int(run.t.size)
    done = 0
    for s0, s1, pad, sos in segments_of(run):
        sel = np.flatnonzero((fi >= s0) & (fi < s1))
        if sel.size == 0:
            continue
        L = overlap_samples(sos)
        n = s1 - s0
        if chunk is None:
            width = int(np.prod(np.shape(fn(s0, s0 + 1))[1:]))
            core = max(4 * L, DEFAULT_CHUNK_BYTES // (8 * max(width, 1)) - 2 * L, 1024)
        else:
            core = int(chunk)
        if core <= 0 or n <= core + 2 * L:
            cores = [(s0, s1)]
        else:
            k = int(math.ceil(n / core))
            edges = np.linspace(s0, s1, k + 1).round().astype(int)
            cores = list(zip(edges[:-1].tolist(), edges[1:].tolist()))
        for c0, c1 in cores:
            w0, w1 = max(s0, c0 - L), min(s1, c1 + L)
            x = np.asarray(fn(w0, w1), dtype=float)
            if x.shape[0] != w1 - w0:
                raise ValueError(f"column function returned {x.shape[0]} rows for samples "
                                 f"{w0}..{w1 - 1} ({w1 - w0} expected)")
            p = min(pad, x.shape[0] - 1)
            y = _filt(sos, x, p)
            pick = sel[(fi[sel] >= c0) & (fi[sel] < c1)]
            if out is None:
                out = np.zeros((fi.size,) + x.shape[1:])
            out[pick] = y[fi[pick] - w0]
            done += c1 - c0
            if progress is not None:
                progress(done, T)
    if out is None:
        raise ValueError("the run has no fitting-grid samples")
    return out
