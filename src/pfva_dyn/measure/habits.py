"""Torque columns that are not raw sensor signals: stored low-passed, or on a grid.

A raw torque sensor (or a current loop) carries white noise: its spectrum flattens into a
floor towards the Nyquist frequency, and that floor is what a fit's noise level rests on. Labs
often store something else: torques low-passed before storing (the spectrum keeps falling,
along a Butterworth slope, down to the storage resolution), or torques computed from quantized
motor currents (values on a grid: current step × torque constant). :func:`sensor_habits`
tells them apart from the measured column alone; :func:`habit_notes` words what it found.

Spectra are Welch estimates (``scipy.signal.welch``, imported on first use) in two domains:
the samples as they come (a logger's digital filter runs there, whatever the time stamps say)
and a uniform resampling in time (``np.interp``), divided by the spectrum of white noise put
through the same resampling so that a white floor reads flat up to the Nyquist frequency.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["SensorHabits", "sensor_habits", "habit_notes", "grid_step"]

#: Slope [log power per log frequency] of the top band (0.5–0.9 of the Nyquist frequency)
#: below which a spectrum has no floor: a digital Butterworth low pass falls there at about
#: -5.8 (order 1), -11 (order 2), -22 (order 4); a raw sensor's floor is flat (the real Panda
#: log's steepest torque: -3.2).
STEEP_TOP = -5.0
#: A quantum matters when its quantization noise (quantum²/12) is at least this fraction of
#: the top band's noise power.
QUANTUM_SHARE = 0.1
#: A storage resolution this far below the column's spread no torque sensor reaches: a top
#: band at that resolution means the sensor's noise was filtered away before storing.
FINE_STORAGE = 1e-4
#: Spectra are taken of the second differences and divided by the differences' gain
#: (4 sin²(π f / fs))²: the motion's power at low frequencies then no longer leaks through
#: the window's side lobes over the fall of a low pass.
DIFFERENCES = 2
#: The line of a fall is fitted below this fraction of the Nyquist frequency (above it,
#: irregular steps and the Nyquist zero bend it).
TOP_OF_FALL = 0.5
#: The lowest power, relative to the spectrum's peak, trusted in a fall (the window's side
#: lobes carry the motion's power below it).
DYNAMIC_RANGE = 1e-16


@dataclass(frozen=True)
class SensorHabits:
    """What :func:`sensor_habits` found in one measured column.

    Attributes
    ----------
    low_passed : bool
        The spectrum falls without a noise floor up to the Nyquist frequency (or down to the
        storage resolution): the column was low-passed before it was stored.
    corner : float or None
        Where the spectrum joins that fall [Hz]: above it the column carries nothing but the
        filter's leftovers. None when not low-passed.
    corner_seen : bool
        The noise floor is seen to roll off there, so ``corner`` is the filter's cutoff (to
        about 20 % on generated runs); False when the motion's own spectrum hides the floor,
        and ``corner`` is where the motion meets the filtered noise (within a factor 2 of the
        cutoff on generated runs, mostly above it).
    quantum : float or None
        The grid step the values sit on [column units, e.g. N·m], when its quantization noise
        is a notable part of the noise floor (``quantum**2 / 12`` at least
        :data:`QUANTUM_SHARE` of the top band's power); None otherwise (no grid, or one too
        fine to matter: a CSV's last digit).
    noise : float
        White-equivalent standard deviation of one sample in the top band [column units]
        (the noise floor of a raw sensor; a filter's leftovers when ``low_passed``).
    resolution : float
        Standard deviation of the storage rounding [column units] (grid step, last decimal
        stored, or the float's spacing, over √12).
    top_slope : float
        Slope of the log power over log frequency between 0.5–0.6 and 0.8–0.9 of the Nyquist
        frequency, the steeper of the two domains (0 for a white floor).
    fs : float
        Mean sample rate [Hz].
    """

    low_passed: bool
    corner: float | None
    corner_seen: bool
    quantum: float | None
    noise: float
    resolution: float
    top_slope: float
    fs: float


def sensor_habits(t: Any, x: Any) -> SensorHabits | list[SensorHabits]:
    """Whether measured columns look low-passed before storing, and whether they sit on a grid.

    Parameters
    ----------
    t : (T,) array
        Time stamps [s], increasing (steps may be irregular).
    x : (T,) or (T, C) array
        The column(s), e.g. torques [N·m]; non-finite samples are left out.

    Returns
    -------
    SensorHabits, or list of C SensorHabits for a 2-D ``x``
        Columns of fewer than 256 finite samples, or constant ones, come back with nothing
        found (``low_passed=False``, ``quantum=None``).

    Notes
    -----
    *Low pass.* In each domain (the samples as they come, and a uniform resampling in time
    whitened by the resampling's own response to white noise) the Welch spectrum is averaged in
    quarter-octave bins. The column is low-passed when, in either domain, the top band falls
    steeper than :data:`STEEP_TOP` (a digital filter, whose response has a zero at the Nyquist
    frequency), or when the top band sits at the storage resolution and that resolution is
    finer than :data:`FINE_STORAGE` times the column's spread (the fall reached the last stored
    digit). The corner: a straight line (log power over log of the prewarped frequency
    ``tan(π f / fs)``, where a digital Butterworth falls along a straight line) is fitted from
    the top of the fall (below :data:`TOP_OF_FALL` of the Nyquist frequency) downwards while the
    spectrum follows it within 25 %; where it then leaves the line by a factor 2 (two bins in a
    row) is the corner (exact for a filter on a white or power-law floor; where the motion's
    own spectrum hides the floor, where the motion meets the filtered noise: mostly above the
    filter's cutoff).

    *Grid.* The differences between the sorted distinct values are integer multiples of one
    step (to 2 % of it, for 98 % of them) of the smallest difference divided by 1 to 5; at
    least 20 differences, or 3 when each distinct value is held by 20 samples on average.

    Limits: a filter above about half the Nyquist frequency, or one whose fall is slower than
    :data:`STEEP_TOP` at the top and that was stored in full float precision (an analog or
    decimated first- or second-order low pass), is not seen; a raw sensor whose noise lies
    below its own quantum is reported as quantized, not as filtered (its noise cannot be told
    from the rounding).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2) or t.ndim != 1 or x.shape[0] != t.size:
        raise ValueError(f"sensor_habits: t has shape {t.shape} and x {x.shape}; expected "
                         "(T,) time stamps and (T,) or (T, C) values")
    cols = x.reshape(t.size, -1)
    fin = np.isfinite(cols) & np.isfinite(t)[:, None]
    if not (fin == fin[:, :1]).all():      # columns with gaps of their own: one at a time
        return [sensor_habits(t, cols[:, i]) for i in range(cols.shape[1])]
    ok = fin[:, 0]
    found = _habits(t[ok], cols[ok].T)
    return found if x.ndim == 2 else found[0]


def _habits(t: np.ndarray, xs: np.ndarray) -> list[SensorHabits]:
    """:func:`sensor_habits` of columns ``xs`` (C, T), finite, at ``t`` (T,)."""
    n = t.size
    fs = (n - 1) / float(t[-1] - t[0]) if n > 1 and t[-1] > t[0] else math.nan
    nothing = SensorHabits(False, None, False, None, math.nan, math.nan, math.nan, fs)
    if n < 256 or not np.isfinite(fs):
        return [nothing] * xs.shape[0]
    from scipy.signal import welch

    nper = int(min(n - DIFFERENCES, 2 ** math.ceil(math.log2(2.0 * fs))))
    f, p = welch(np.diff(xs, DIFFERENCES, axis=1), fs=fs, nperseg=nper, axis=1)
    gain = (2.0 * np.sin(np.pi * f[1:] / fs)) ** (2 * DIFFERENCES)   # of the differences
    domains = [(f[1:], p[:, 1:] / gain * fs / 2.0, fs)]   # per-sample variance density
    steps = np.diff(t)
    dt = float(np.median(steps))
    if dt > 0 and float(np.ptp(steps)) > 1e-6 * dt:     # irregular: also in time
        grid = t[0] + np.arange(int((t[-1] - t[0]) / dt) + 1) * dt
        white = np.random.default_rng(0).standard_normal(n)
        ys = np.diff([np.interp(grid, t, v) for v in (*xs, white)], DIFFERENCES, axis=1)
        fg, pg = welch(ys, fs=1.0 / dt, nperseg=min(ys.shape[1], nper), axis=1)
        domains.append((fg[1:], pg[:-1, 1:] / np.maximum(pg[-1, 1:], 1e-300), 1.0 / dt))
    out = []
    for i, x in enumerate(xs):
        spread = float(np.std(x))
        if spread == 0.0:
            out.append(nothing)
            continue
        step = _grid_step(x)
        resolution = _storage_resolution(x, step)
        found = [_spectrum_verdict(fq, w[i], rate, resolution, spread)
                 for fq, w, rate in domains]
        noise = math.sqrt(min(v[2] for v in found))
        slope = min(v[3] for v in found)
        quantum = step if step is not None and step ** 2 / 12.0 >= QUANTUM_SHARE * noise ** 2 \
            else None
        corner = min((v[1] for v in found if v[0] and v[1] is not None), default=None)
        out.append(SensorHabits(any(v[0] for v in found), *(corner or (None, False)),
                                quantum, noise, resolution, slope, fs))
    return out


def _bins(f: np.ndarray, w: np.ndarray, fn: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``w`` in quarter-octave bins from the third frequency to ``fn`` (centres)."""
    lo = f[2] if f.size > 2 else f[-1]
    edges = lo * 2.0 ** (np.arange(0, math.floor(4 * math.log2(fn / lo)) + 1) / 4.0)
    idx = np.searchsorted(edges, f, side="right") - 1
    keep = (idx >= 0) & (idx < edges.size - 1) & (f > 0)
    sums = np.bincount(idx[keep], w[keep], minlength=edges.size - 1)
    counts = np.bincount(idx[keep], minlength=edges.size - 1)
    has = counts > 0
    centres = np.sqrt(edges[:-1] * edges[1:])
    return centres[has], sums[has] / counts[has]


def _band(f: np.ndarray, w: np.ndarray, lo: float, hi: float) -> float:
    sel = (f >= lo) & (f <= hi)
    return float(np.mean(w[sel])) if sel.any() else math.nan


def _spectrum_verdict(f: np.ndarray, w: np.ndarray, fs: float, resolution: float,
                      spread: float) -> tuple[bool, tuple[float, bool] | None, float, float]:
    """(low-passed, (corner [Hz], seen) or None, top band level [per-sample variance], top
    slope) of one whitened spectrum ``w`` (per-sample variance density: white noise reads
    its variance)."""
    fn = fs / 2.0
    a, b = _band(f, w, 0.5 * fn, 0.6 * fn), _band(f, w, 0.8 * fn, 0.9 * fn)
    top = _band(f, w, 0.6 * fn, 0.9 * fn)
    slope = math.log(max(b, 1e-300) / max(a, 1e-300)) / math.log(0.85 / 0.55)
    floor = resolution ** 2
    at_storage = 0.0 < resolution <= FINE_STORAGE * spread and top <= 4.0 * floor
    if not (slope <= STEEP_TOP or at_storage):
        return False, None, top, slope
    c, seen = _corner(f, w, fs, max(floor, 1e-30 * spread ** 2))
    return True, None if c is None else (c, seen), top, slope


def _corner(f: np.ndarray, w: np.ndarray, fs: float, floor: float
            ) -> tuple[float | None, bool]:
    """Where a low-passed spectrum joins its fall [Hz] (see :func:`sensor_habits`), and
    whether it leaves the line below it (a floor rolling off) rather than above (motion)."""
    fc, wb = _bins(f, w, 0.9 * fs / 2.0)
    peak = int(np.argmax(wb))     # where the fall ends: storage, float, or window leakage
    level = max(floor, float(wb.min()), DYNAMIC_RANGE * float(wb[peak]))
    low = np.flatnonzero(wb[peak:] <= 30.0 * level)
    hi = peak + (int(low[0]) - 1 if low.size else wb.size - 1 - peak)
    hi = min(hi, int(np.searchsorted(fc, TOP_OF_FALL * fs / 2.0, side="right")) - 1)
    if hi - peak < 5:
        return None, False
    u = np.log(np.tan(np.pi * fc[: hi + 1] / fs))
    y = np.log(wb[: hi + 1])
    lo = hi - 4          # the top 1.25 octaves of the fall, then downwards while it follows
    slope, icpt = np.polyfit(u[lo:], y[lo:], 1)
    while lo > 0 and abs(y[lo - 1] - (slope * u[lo - 1] + icpt)) < math.log(1.25):
        lo -= 1
        slope, icpt = np.polyfit(u[lo:], y[lo:], 1)
    dev = y - (slope * u + icpt)        # the line is kept; where it is left by a factor 2:
    away = np.abs(dev) >= math.log(2.0)
    for k in range(lo - 1, -1, -1):
        if away[k] and (k == 0 or (away[k - 1] and dev[k - 1] * dev[k] > 0)):
            d0, d1 = dev[k + 1], dev[k]     # crossing of |dev| = log 2, in log f
            g = min(max((math.copysign(math.log(2.0), d1) - d0) / (d1 - d0), 0.0), 1.0) \
                if d1 != d0 else 0.0
            return (float(math.exp(math.log(fc[k + 1]) + g * math.log(fc[k] / fc[k + 1]))),
                    bool(d1 < 0))
    return float(fc[0]), False


def grid_step(x: Any) -> float | None:
    """The step of a grid all the values of a column sit on (a quantized current times a
    torque constant, a fixed-point logger), or None when they sit on none [column units].

    Parameters
    ----------
    x : (T,) array

    Returns
    -------
    float or None
        The grid's step: the values differ by whole multiples of it (to 2 %).
    """
    return _grid_step(np.asarray(x, float))


def _grid_step(x: np.ndarray) -> float | None:
    """The step of a grid all values sit on (see :func:`sensor_habits`), or None."""
    u = np.unique(x)
    if u.size < 4:
        return None
    d = np.diff(u)
    d = d[d > 1e-9 * float(np.max(np.abs(u)))]
    if d.size < (3 if x.size >= 20 * u.size else 20):   # few levels, each held long: enough
        return None
    d0 = float(d.min())
    for k in range(1, 6):
        r = d / (d0 / k)
        n = np.round(r)
        if np.mean(np.abs(r - n) <= 0.02) >= 0.98:
            small = (n >= 1) & (n <= 10) & (np.abs(r - n) <= 0.02)
            return float(np.median(d[small] / n[small])) if small.any() else d0 / k
    return None


def _storage_resolution(x: np.ndarray, step: float | None) -> float:
    """Standard deviation of the rounding the stored values carry [column units], /√12 of the
    largest of: the grid step; the last decimal a typical value holds (the median, at most
    12: fixed decimals); the rms over values of the last digit at the significant digits most
    values hold (90th percentile: ``%g``-style storage, whose step grows with the value;
    trailing zeros make a value look coarser than it was stored); the float's spacing."""
    sample = x[:: max(1, x.size // 4000)]
    mag = np.abs(sample)
    r = np.spacing(mag)
    left = np.ones(sample.size, dtype=bool)
    for k in range(13):
        s = sample[left] * 10.0 ** k
        hit = (np.abs(s - np.round(s)) <= 16 * np.finfo(float).eps * np.abs(s) + 1e-9) \
            & (np.abs(s) < 2.0 ** 50)
        idx = np.flatnonzero(left)[hit]
        r[idx] = 10.0 ** -k
        left[idx] = False
        if not left.any():
            break
    nz = mag > 0
    if not nz.any():
        return (step or 0.0) / math.sqrt(12.0)
    order = np.floor(np.log10(mag[nz]))
    digits = float(np.percentile(order - np.log10(r[nz]), 90))    # significant digits - 1
    relative = math.sqrt(float(np.mean((10.0 ** (order - digits)) ** 2)))
    return max(float(np.median(r)), relative, step or 0.0) / math.sqrt(12.0)


def habit_notes(names: Sequence[str], values: Sequence[Any], t: Any, where: str
                ) -> list[str]:
    """Lines naming the torque columns stored low-passed or quantized, channels grouped.

    Parameters
    ----------
    names : sequence of str
        Channel names (``J.tau``, ``J.va.tau``, ``J.fa.sensor``, ...), one per ``values``.
    values : sequence of (T,) arrays
        The columns [N·m or N].
    t : (T,) array
        Time [s].
    where : str
        The run, named in every line.

    Returns
    -------
    list of str
        At most one line for the low pass (all such columns; 2 significant digits of the
        lowest of the median corner of the columns whose floor is seen to roll off and the
        corners of the others, whose motion hides the floor, mostly above the cutoff) and
        one per grid step.
    """
    if not names:
        return []
    found = sensor_habits(t, np.column_stack([np.asarray(v, dtype=float) for v in values]))
    low = [(n, h) for n, h in zip(names, found) if h.low_passed]
    grid: dict[str, list[str]] = {}
    for name, h in zip(names, found):
        if h.quantum is not None:
            grid.setdefault(f"{h.quantum:.2g}", []).append(name)
    notes = []
    if low:   # one lab filter for the run
        seen = [h.corner for _, h in low if h.corner is not None and h.corner_seen]
        corners = [h.corner for _, h in low if h.corner is not None and not h.corner_seen] \
            + ([float(np.median(seen))] if seen else [])
        at = f" at about {min(corners):.2g} Hz" if corners else ""
        notes.append(f"{where}: the torques of {_group([n for n, _ in low])} look low-passed"
                     f"{at} before they were stored (their spectrum falls without a noise floor "
                     "up to the Nyquist frequency): the sensor noise cannot be measured from "
                     "them")
    for q, ns in grid.items():
        notes.append(f"{where}: the torques of {_group(ns)} take values on a grid of {q} N·m "
                     "(quantized, e.g. a current times a torque constant): their noise floor is "
                     "at least the quantization noise, step/√12")
    return notes


def _group(names: Sequence[str]) -> str:
    """``panda_joint1–7`` for joint torques ``J.tau`` whose names differ by a trailing number
    only, else the names (``J.tau`` as ``J``)."""
    import re

    names = [n[:-4] if n.endswith(".tau") and not n.endswith((".va.tau", ".fa.tau")) else n
             for n in names]
    parts = [re.fullmatch(r"(.*?)(\d+)(\D*)", n) for n in names]
    if len(names) > 2 and all(parts):
        heads = {(m.group(1), m.group(3)) for m in parts}   # type: ignore[union-attr]
        nums = [int(m.group(2)) for m in parts]             # type: ignore[union-attr]
        if len(heads) == 1 and nums == list(range(nums[0], nums[0] + len(nums))):
            head, tail = heads.pop()
            return f"{head}{nums[0]}–{nums[-1]}{tail}"
    return ", ".join(names)
