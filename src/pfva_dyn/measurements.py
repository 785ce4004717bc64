"""Measured (or simulated) runs: reading, writing, validating, resampling, differentiating.

The file format is the project's measurement contract (``shared/design/measurement-format.md``):
one row per sample, a ``t`` column [s] first, then channels named ``J.va.q``, ``J.fa.tau``,
``J.q``, ``J.tau``, ``wrench.F.fx`` ... in SI units (s, rad, rad/s, rad/s², N·m, N). Runs are
stored as CSV (a header row, comma separated) or Parquet; run metadata travels in a JSON sidecar
``<file>.meta.json`` (e.g. ``run.csv.meta.json``; ``run.meta.json`` is read too) or in the Parquet
key-value metadata under the key ``pfva_meta``. The sidecar is never required.

Users' own logs are read through a :class:`ColumnMap` (from a dict, a TOML or a JSON file)::

    header = false                 # headerless CSV: sources are 0-based column indices
    delimiter = ","                # omit (or "whitespace") for whitespace-separated text
    degrees = ["joint1.q"]         # targets whose source is in degrees (converted to rad)
    duplicates = "raise"           # or "drop" / "first", see below

    [time]
    source = 0
    scale = 0.001                  # ms -> s

    [columns."joint1.q"]
    source = 1
    [columns."joint1.tau"]
    source = 2
    scale = "0.05*100"             # number, list of factors (product) or arithmetic string

Each target is ``(raw * scale + offset)``, then multiplied by π/180 if listed in ``degrees``.
A "multi-file" map reads one-number-per-line (or multi-column) text files and reshapes them::

    [files.positions]
    path = "exciting_traj_positions.txt"   # relative to the directory given to
    shape = [-1, 7]                        # read_measurement, else to the map file
    [files.time]
    path = "exciting_traj_time.txt"

    [time]
    file = "time"
    index = 0
    [columns."panda_joint1.q"]
    file = "positions"
    index = 0

Duplicated time stamps (policy ``duplicates``): ``"raise"`` (default) rejects them naming the
rows; ``"drop"`` drops a row whose time stamp *and* every value equal those of the row before
(an exact repeat; repeated stamps with different values still raise); ``"first"`` keeps the first
row of each run of equal stamps whatever the values. Dropped rows are recorded in
``meta["duplicates"]``. Row numbers in error messages are 0-based data rows of the source (before
any dropping); for text files the 1-based file line is given as well.

Nothing is interpolated across a gap silently: :func:`read_measurement` / :func:`validate` take
``max_gap`` and :func:`resample` refuses steps longer than its ``max_gap``.
"""

from __future__ import annotations

import ast
import copy
import csv
import fnmatch
import json
import math
import operator
import os
import sys
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ColumnMap",
    "ColumnSpec",
    "DEGREES_MAX_ABS_Q",
    "FileSpec",
    "Measurement",
    "MeasurementError",
    "MissingChannelError",
    "PANDA_GAZ2019_MAP",
    "check_channels",
    "estimate_derivatives",
    "filter_columns",
    "load_column_map",
    "looks_like_degrees",
    "panda_gaz2019_map",
    "read_measurement",
    "require",
    "required_channels",
    "resample",
    "uniform_dt",
    "validate",
    "write_measurement",
]

#: Joint-side angle columns (``J.q``) whose largest magnitude exceeds this [rad] (two full
#: turns) are taken to be in degrees unless ``degrees_ok``.
DEGREES_MAX_ABS_Q = 4.0 * math.pi

#: Key of the run metadata in Parquet key-value metadata.
PARQUET_META_KEY = "pfva_meta"

_PARQUET_SUFFIXES = (".parquet", ".pq")
_DUPLICATE_POLICIES = ("raise", "drop", "first")
_MAX_LISTED = 5  # rows listed in an error message before "... and N more"


class MeasurementError(ValueError):
    """A measurement that cannot be trusted (the message names the column, row and value)."""


class MissingChannelError(MeasurementError, KeyError):
    """A required channel is absent (also a :class:`KeyError`)."""

    def __str__(self) -> str:  # KeyError would print the repr of the message
        return str(self.args[0]) if self.args else ""


# --------------------------------------------------------------------------------------------
# The Measurement object
# --------------------------------------------------------------------------------------------


@dataclass(eq=False)
class Measurement:
    """One run: a time vector and named channels of equal length.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s]; strictly increasing for a valid run (checked by :func:`validate`,
        which :func:`read_measurement` calls; the constructor checks shapes only).
    columns : dict[str, array_like (T,)]
        Channels keyed by the format's names (``joint1.va.q``, ``joint4.tau``,
        ``wrench.tool.fx``, ...), SI units. Stored as float64 copies, in insertion order.
    meta : dict
        JSON-serialisable run metadata: robot file, transmission spec, noise levels and, when
        velocities/accelerations were estimated, ``meta["derivative_filter"]``.
    """

    t: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=float)
        if t.ndim != 1:
            raise MeasurementError(f"time 't' must be 1-D, got shape {t.shape}")
        cols: dict[str, np.ndarray] = {}
        for name, values in dict(self.columns).items():
            if not isinstance(name, str) or not name:
                raise MeasurementError(f"column names must be non-empty strings, got {name!r}")
            if name == "t":
                raise MeasurementError("'t' is the time vector, not a column")
            v = np.array(values, dtype=float)
            if v.shape != t.shape:
                raise MeasurementError(
                    f"column {name!r} has shape {v.shape}, time 't' has shape {t.shape}"
                )
            cols[name] = v
        if not isinstance(self.meta, Mapping):
            raise MeasurementError(f"meta must be a dict, got {type(self.meta).__name__}")
        self.t = t
        self.columns = cols
        self.meta = dict(self.meta)

    # construction ---------------------------------------------------------------------------
    @classmethod
    def from_arrays(
        cls,
        t: Any,
        columns: Mapping[str, Any] | None = None,
        *,
        meta: Mapping[str, Any] | None = None,
        **more: Any,
    ) -> Measurement:
        """Build a run from arrays.

        Parameters
        ----------
        t : array_like, shape (T,)
            Sample times [s].
        columns : mapping of str to array_like (T,), optional
            Channels; names with dots (``joint1.q``) go here.
        meta : mapping, optional
            Run metadata.
        **more : array_like (T,)
            Further channels whose names are valid Python identifiers.

        Returns
        -------
        Measurement
        """
        cols = dict(columns or {})
        cols.update(more)
        return cls(t, cols, dict(meta or {}))

    @classmethod
    def from_table(
        cls, table: Any, names: Sequence[str], *, meta: Mapping[str, Any] | None = None
    ) -> Measurement:
        """Build a run from a 2-D array whose first column is time.

        Parameters
        ----------
        table : array_like, shape (T, 1 + k)
            Time [s] in column 0, then the channels.
        names : sequence of str, length k (or 1 + k starting with ``"t"``)
            Channel names.
        meta : mapping, optional
            Run metadata.

        Returns
        -------
        Measurement
        """
        a = np.asarray(table, dtype=float)
        names = list(names)
        if names and names[0] == "t":
            names = names[1:]
        if a.ndim != 2 or a.shape[1] != len(names) + 1:
            raise MeasurementError(
                f"table of shape {a.shape} does not match 't' + {len(names)} column names"
            )
        return cls(a[:, 0], {n: a[:, i + 1] for i, n in enumerate(names)}, dict(meta or {}))

    # access ---------------------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        """Channel names in order (without ``"t"``)."""
        return list(self.columns)

    def __len__(self) -> int:
        """Number of samples T."""
        return int(self.t.shape[0])

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and self.has(name)

    def __repr__(self) -> str:
        span = f"{self.t[0]:.6g}..{self.t[-1]:.6g} s" if len(self) else "empty"
        shown = ", ".join(self.names[:6]) + (", ..." if len(self.columns) > 6 else "")
        return f"Measurement(T={len(self)}, {span}, {len(self.columns)} channels: [{shown}])"

    def has(self, name: str) -> bool:
        """Whether channel ``name`` (or ``"t"``) is present."""
        return name == "t" or name in self.columns

    def channel(self, name: str) -> np.ndarray:
        """Return channel ``name`` (``"t"`` gives the time), shape (T,).

        Raises
        ------
        MissingChannelError
            If the channel is absent (the message lists similar names).
        """
        if name == "t":
            return self.t
        try:
            return self.columns[name]
        except KeyError:
            raise MissingChannelError(_missing_message([name], self.names)) from None

    def stack(self, names: Sequence[str]) -> np.ndarray:
        """Channels side by side, shape (T, k), in the order of ``names``."""
        names = list(names)
        self.require(names)
        if not names:
            return np.empty((len(self), 0))
        return np.column_stack([self.channel(n) for n in names])

    def require(self, names: Iterable[str]) -> Measurement:
        """Raise :class:`MissingChannelError` naming every absent channel; return ``self``."""
        return require(self, names)

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` [s] (0 for fewer than two samples)."""
        return float(self.t[-1] - self.t[0]) if len(self) > 1 else 0.0

    @property
    def dt(self) -> float:
        """Median time step [s] (NaN for fewer than two samples)."""
        return float(np.median(np.diff(self.t))) if len(self) > 1 else math.nan

    def is_uniform(self, rtol: float = 1e-6) -> bool:
        """Whether every step equals the median step within ``rtol`` (relative)."""
        if len(self) < 3:
            return True
        d = np.diff(self.t)
        med = float(np.median(d))
        return bool(med > 0 and np.max(np.abs(d - med)) <= rtol * med)

    # derived runs ---------------------------------------------------------------------------
    def copy(self) -> Measurement:
        """Deep copy (arrays and meta)."""
        return Measurement(self.t, self.columns, copy.deepcopy(self.meta))

    def with_columns(
        self,
        columns: Mapping[str, Any],
        *,
        meta: Mapping[str, Any] | None = None,
    ) -> Measurement:
        """Copy with channels added or replaced and ``meta`` keys updated."""
        cols = dict(self.columns)
        cols.update(columns)
        new_meta = copy.deepcopy(self.meta)
        new_meta.update(copy.deepcopy(dict(meta or {})))
        return Measurement(self.t, cols, new_meta)

    def select(self, names: Iterable[str]) -> Measurement:
        """Copy with only the channels matching ``names`` (exact or shell-style patterns)."""
        keep = _expand_names(self, names)
        return Measurement(self.t, {n: self.columns[n] for n in keep}, copy.deepcopy(self.meta))

    def slice(self, start: int | None = None, stop: int | None = None) -> Measurement:
        """Contiguous sample range ``[start, stop)`` (Python slice semantics, step 1).

        Returns
        -------
        Measurement
            A copy; ``meta["rows"] = [first, stop)`` in the rows of the original run
            (composed over repeated slicing).
        """
        lo, hi, _ = slice(start, stop).indices(len(self))
        hi = max(hi, lo)
        meta = copy.deepcopy(self.meta)
        base = int(meta.get("rows", [0, 0])[0]) if isinstance(meta.get("rows"), list) else 0
        meta["rows"] = [base + lo, base + hi]
        return Measurement(self.t[lo:hi], {n: v[lo:hi] for n, v in self.columns.items()}, meta)

    def time_slice(self, t0: float | None = None, t1: float | None = None) -> Measurement:
        """Samples with ``t0 <= t < t1`` [s] (``None`` = open end)."""
        lo = 0 if t0 is None else int(np.searchsorted(self.t, t0, side="left"))
        hi = len(self) if t1 is None else int(np.searchsorted(self.t, t1, side="left"))
        return self.slice(lo, hi)

    def split(self, held_out: float = 0.3, *, by: str = "time") -> tuple[Measurement, Measurement]:
        """Split into a training part and a held-out part at the END of the run.

        Parameters
        ----------
        held_out : float in (0, 1)
            Fraction held out, taken from the end.
        by : {"time", "samples"}
            ``"time"``: held-out = samples with ``t >= t[0] + (1 - held_out) * duration``;
            ``"samples"``: the last ``round(held_out * T)`` samples.

        Returns
        -------
        (train, held) : tuple of Measurement
            Contiguous, non-empty, together exactly the original samples.
        """
        if not 0.0 < float(held_out) < 1.0:
            raise MeasurementError(f"held_out must be in (0, 1), got {held_out!r}")
        n = len(self)
        if by == "time":
            t_split = self.t[0] + (1.0 - held_out) * (self.t[-1] - self.t[0]) if n else 0.0
            k = int(np.searchsorted(self.t, t_split, side="left"))
        elif by == "samples":
            k = n - int(round(held_out * n))
        else:
            raise MeasurementError(f"split by must be 'time' or 'samples', got {by!r}")
        if k <= 0 or k >= n:
            raise MeasurementError(
                f"split with held_out={held_out} of {n} samples leaves an empty part"
            )
        return self.slice(0, k), self.slice(k, n)

    def to_dict(self) -> dict[str, np.ndarray]:
        """Flat table ``{"t": t, name: values, ...}`` of array copies (meta is in ``.meta``)."""
        out = {"t": self.t.copy()}
        out.update({n: v.copy() for n, v in self.columns.items()})
        return out

    def to_table(self) -> np.ndarray:
        """``t`` and the channels as one array, shape (T, 1 + k)."""
        if not self.columns:
            return self.t[:, None].copy()
        return np.column_stack([self.t, *self.columns.values()])


# --------------------------------------------------------------------------------------------
# Channel checks
# --------------------------------------------------------------------------------------------


def _missing_message(missing: Sequence[str], present: Sequence[str]) -> str:
    import difflib

    hints = []
    for m in missing[:_MAX_LISTED]:
        close = difflib.get_close_matches(m, present, n=2)
        if close:
            hints.append(f"{m!r} (similar: {', '.join(map(repr, close))})")
    msg = f"missing required channel(s): {', '.join(map(repr, missing))}"
    if hints:
        msg += "; " + "; ".join(hints)
    shown = ", ".join(present[:12]) + (", ..." if len(present) > 12 else "")
    return msg + f". Present: [{shown}]"


def require(m: Measurement, names: Iterable[str]) -> Measurement:
    """Check that every channel in ``names`` is present.

    Parameters
    ----------
    m : Measurement
    names : iterable of str
        Channel names (``"t"`` is always present).

    Returns
    -------
    Measurement
        ``m`` itself, for chaining.

    Raises
    ------
    MissingChannelError
        Naming every absent channel (and similar present names).
    """
    missing = [n for n in names if not m.has(n)]
    if missing:
        raise MissingChannelError(_missing_message(missing, m.names))
    return m


def check_channels(
    m: Measurement, expected: Iterable[str], *, allow_extra: bool = False
) -> Measurement:
    """Check that the run has exactly the ``expected`` channels.

    Parameters
    ----------
    m : Measurement
    expected : iterable of str
        Expected channel names (``"t"`` is ignored).
    allow_extra : bool
        Accept channels not in ``expected``.

    Returns
    -------
    Measurement
        ``m`` itself.

    Raises
    ------
    MeasurementError
        Naming the counts, the missing and the unexpected channels.
    """
    exp = [n for n in dict.fromkeys(expected) if n != "t"]
    missing = [n for n in exp if n not in m.columns]
    extra = [] if allow_extra else [n for n in m.names if n not in set(exp)]
    if missing or extra:
        raise MeasurementError(
            f"channel mismatch: expected {len(exp)} channels, got {len(m.columns)}; "
            f"missing: {missing}; unexpected: {extra}"
        )
    return m


def required_channels(
    pfva_joints: Iterable[str] = (),
    direct_joints: Iterable[str] = (),
    *,
    torques: bool = True,
    derivatives: bool = False,
) -> list[str]:
    """Channel names the format requires for the given joints.

    Parameters
    ----------
    pfva_joints : iterable of str
        PFVA joints J: ``J.va.q``, ``J.fa.q`` (+ ``J.va.tau``, ``J.fa.tau`` if ``torques``).
    direct_joints : iterable of str
        Single-input joints J: ``J.q`` (+ ``J.tau`` if ``torques``).
    torques : bool
        Include the torque channels (needed for torque comparisons).
    derivatives : bool
        Include ``.dq`` and ``.ddq`` next to every ``.q``.

    Returns
    -------
    list of str
    """
    out: list[str] = []
    prefixes = [f"{j}.{side}" for j in pfva_joints for side in ("va", "fa")]
    prefixes += list(direct_joints)
    for p in prefixes:
        out.append(f"{p}.q")
        if derivatives:
            out += [f"{p}.dq", f"{p}.ddq"]
        if torques:
            out.append(f"{p}.tau")
    return out


def _expand_names(m: Measurement, names: Iterable[str] | str) -> list[str]:
    """Exact names and shell-style patterns (``*.tau``) -> present channel names, in order."""
    if isinstance(names, str):
        names = [names]
    out: list[str] = []
    for n in names:
        if any(c in n for c in "*?["):
            hits = [c for c in m.names if fnmatch.fnmatchcase(c, n)]
            if not hits:
                raise MissingChannelError(f"no channel matches pattern {n!r}")
            out += hits
        else:
            m.require([n])
            out.append(n)
    return list(dict.fromkeys(out))


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def _degrees_check(name: str, values: np.ndarray) -> tuple[int, str] | None:
    """(row, reason with a ``{row}`` placeholder) if angle column ``name`` looks like degrees."""
    if not name.endswith(".q"):
        return None
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    if not ok.any():
        return None
    a = np.where(ok, np.abs(v), -np.inf)
    i = int(np.argmax(a))
    if not name.endswith((".va.q", ".fa.q")) and a[i] > DEGREES_MAX_ABS_Q:
        return i, (f"max |q| = {a[i]:.6g} at row {{row}} exceeds {DEGREES_MAX_ABS_Q:.4g} rad "
                   "(two turns)")
    f = v[ok]
    if np.all(f == np.round(f)) and np.unique(f).size >= 3:
        j = int(np.argmax(ok))
        return j, f"all values are whole numbers (e.g. {v[j]:.6g} at row {{row}})"
    return None


def looks_like_degrees(name: str, values: np.ndarray) -> str | None:
    """Heuristic: does angle column ``name`` look like it holds degrees (or raw counts)?

    Rules, applied to columns whose name ends in ``.q`` (finite values only):

    1. joint-side angles (``J.q``, not the motor-side ``J.va.q`` / ``J.fa.q`` whose shafts may
       turn many times): ``max |q| > DEGREES_MAX_ABS_Q`` (4π rad, two full turns);
    2. any ``.q`` column: every value is a whole number and there are at least three distinct
       values (a measured angle in rad is never quantised to 1 rad).

    Small motions logged in degrees on motor-side channels pass unnoticed: declare units in
    the column map rather than rely on this check.

    Parameters
    ----------
    name : str
        Channel name.
    values : ndarray, shape (T,)
        The channel [rad, supposedly].

    Returns
    -------
    str or None
        The reason (naming the 0-based row and value) if it looks like degrees, else ``None``.
    """
    hit = _degrees_check(name, values)
    return None if hit is None else hit[1].format(row=hit[0])


def _f(x: Any) -> str:
    """A number as Python prints a float (``0.05``, ``nan``), not ``np.float64(0.05)``."""
    return repr(float(x))


def _row_label(i: int, rows: np.ndarray | None, lines: np.ndarray | None) -> str:
    r = int(rows[i]) if rows is not None else int(i)
    if lines is not None:
        return f"{r} (file line {int(lines[i])})"
    return str(r)


def _listing(idx: np.ndarray, fmt: Any) -> str:
    shown = "; ".join(fmt(int(i)) for i in idx[:_MAX_LISTED])
    more = len(idx) - _MAX_LISTED
    return shown + (f"; ... and {more} more" if more > 0 else "")


def _validate(
    m: Measurement,
    required: Iterable[str] = (),
    *,
    max_gap: float | None = None,
    degrees_ok: bool = False,
    rows: np.ndarray | None = None,
    lines: np.ndarray | None = None,
) -> Measurement:
    def lab(i: int) -> str:
        return _row_label(i, rows, lines)

    require(m, required)
    t = m.t
    if len(t) == 0:
        raise MeasurementError("the run has no samples")
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.argmax(bad))
        raise MeasurementError(f"column 't' has non-finite value {_f(t[i])} at row {lab(i)}")
    d = np.diff(t)
    if (d == 0).any():
        idx = np.flatnonzero(d == 0)
        raise MeasurementError(
            "column 't' repeats time stamps (pass duplicates='drop' or 'first'): "
            + _listing(idx, lambda i: f"rows {lab(i)} and {lab(i + 1)} at t = {_f(t[i])} s")
        )
    if (d < 0).any():
        idx = np.flatnonzero(d < 0)
        raise MeasurementError(
            "column 't' is not increasing: "
            + _listing(
                idx, lambda i: f"row {lab(i + 1)} t = {_f(t[i + 1])} s after row {lab(i)} "
                f"t = {_f(t[i])} s"
            )
        )
    first_bad = {}
    for name, v in m.columns.items():
        bad = ~np.isfinite(v)
        if bad.any():
            first_bad[name] = (int(np.argmax(bad)), int(bad.sum()))
    if first_bad:
        name = min(first_bad, key=lambda n: first_bad[n][0])  # earliest row, then column order
        i, count = first_bad[name]
        others = [n for n in first_bad if n != name]
        raise MeasurementError(
            f"column {name!r} has {_f(m.columns[name][i])} at row {lab(i)} (t = {_f(t[i])} s); "
            f"{count} non-finite value(s) in this column"
            + (f"; also non-finite: {others}" if others else "")
        )
    if max_gap is not None:
        _check_gaps(t, float(max_gap), lab)
    if not degrees_ok:
        for name, v in m.columns.items():
            hit = _degrees_check(name, v)
            if hit is not None:
                raise MeasurementError(
                    f"column {name!r} looks like degrees: {hit[1].format(row=lab(hit[0]))}; "
                    "convert it (column map 'degrees') or pass degrees_ok=True"
                )
    return m


def _check_gaps(t: np.ndarray, max_gap: float, lab: Any) -> None:
    if not max_gap > 0:
        raise MeasurementError(f"max_gap must be > 0 s, got {max_gap!r}")
    d = np.diff(t)
    idx = np.flatnonzero(d > max_gap)
    if idx.size:
        raise MeasurementError(
            f"{idx.size} gap(s) longer than max_gap = {max_gap!r} s: "
            + _listing(
                idx,
                lambda i: f"{d[i]:.6g} s between row {lab(i)} (t = {_f(t[i])} s) and row "
                f"{lab(i + 1)} (t = {_f(t[i + 1])} s)",
            )
        )


def validate(
    m: Measurement,
    required: Iterable[str] = (),
    *,
    max_gap: float | None = None,
    degrees_ok: bool = False,
) -> Measurement:
    """Reject what cannot be trusted, naming column, row and value.

    Checks, in order: required channels present; time finite and strictly increasing (repeated
    stamps are reported separately); every channel finite; no step longer than ``max_gap``;
    no ``.q`` column that looks like degrees (see :func:`looks_like_degrees`).

    Parameters
    ----------
    m : Measurement
    required : iterable of str
        Channels that must be present.
    max_gap : float, optional
        Longest accepted time step [s]; ``None`` = no limit.
    degrees_ok : bool
        Skip the degrees heuristic.

    Returns
    -------
    Measurement
        ``m`` itself.

    Raises
    ------
    MeasurementError
    """
    return _validate(m, required, max_gap=max_gap, degrees_ok=degrees_ok)


def uniform_dt(m: Measurement, rtol: float = 1e-6, *, what: str = "this operation") -> float:
    """The time step [s] of a uniformly sampled run.

    Raises
    ------
    MeasurementError
        If the steps differ by more than ``rtol`` (relative) from their median; the message
        says to call :func:`resample` first.
    """
    if len(m) < 2:
        raise MeasurementError(f"{what} needs at least 2 samples, got {len(m)}")
    d = np.diff(m.t)
    dt = float(np.median(d))
    dev = np.abs(d - dt)
    if not dt > 0 or dev.max() > rtol * dt:
        i = int(np.argmax(dev))
        raise MeasurementError(
            f"{what} needs a uniform time grid, but steps range {d.min():.6g}..{d.max():.6g} s "
            f"(median {dt:.6g} s; e.g. rows {i}-{i + 1}); call resample(m) first"
        )
    return dt


# --------------------------------------------------------------------------------------------
# Duplicated time stamps
# --------------------------------------------------------------------------------------------


def _handle_duplicates(
    t: np.ndarray,
    cols: dict[str, np.ndarray],
    policy: str,
    rows: np.ndarray,
    lines: np.ndarray | None,
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray | None, dict | None]:
    """Apply the duplicate-time policy; returns the kept data and a meta record (or None)."""
    if policy not in _DUPLICATE_POLICIES:
        raise MeasurementError(f"duplicates must be one of {_DUPLICATE_POLICIES}, got {policy!r}")
    dup = np.flatnonzero(t[1:] == t[:-1]) + 1  # rows equal in time to the row before
    if dup.size == 0 or policy == "raise":
        return t, cols, rows, lines, None  # "raise": _validate names the rows
    if policy == "drop":
        conflict: list[tuple[int, str]] = []
        for name, v in cols.items():
            a, b = v[dup], v[dup - 1]
            same = (a == b) | (np.isnan(a) & np.isnan(b))
            if not same.all():
                conflict.append((int(dup[np.argmin(same)]), name))
        if conflict:
            i, name = min(conflict)
            raise MeasurementError(
                f"rows {_row_label(i - 1, rows, lines)} and {_row_label(i, rows, lines)} share "
                f"t = {_f(t[i])} s but differ in column {name!r} ({_f(cols[name][i - 1])} vs "
                f"{_f(cols[name][i])}); duplicates='drop' only drops exact repeats "
                "(use duplicates='first' to keep the first row)"
            )
    keep = np.ones(t.shape, dtype=bool)
    keep[dup] = False
    record = {
        "policy": policy,
        "count": int(dup.size),
        "dropped_rows": [int(r) for r in rows[dup]],
    }
    return (
        t[keep],
        {n: v[keep] for n, v in cols.items()},
        rows[keep],
        None if lines is None else lines[keep],
        record,
    )


# --------------------------------------------------------------------------------------------
# Column maps
# --------------------------------------------------------------------------------------------

_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_UNOPS = {ast.UAdd: operator.pos, ast.USub: operator.neg}
_NAMES = {"pi": math.pi, "e": math.e, "deg": math.pi / 180.0}


def _eval_number(expr: str, where: str) -> float:
    """Safely evaluate an arithmetic string (``"0.05*100"``, ``"pi/180"``)."""

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
            return _UNOPS[type(node.op)](ev(node.operand))
        if isinstance(node, ast.Name) and node.id in _NAMES:
            return _NAMES[node.id]
        raise ValueError(f"unsupported element {ast.dump(node)}")

    try:
        return float(ev(ast.parse(expr.strip(), mode="eval")))
    except (SyntaxError, ValueError, ZeroDivisionError, TypeError) as exc:
        raise MeasurementError(f"{where}: cannot evaluate scale/offset {expr!r} ({exc})") from None


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise MeasurementError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        return _eval_number(value, where)
    if isinstance(value, (list, tuple)):
        return float(np.prod([_number(v, where) for v in value]))
    raise MeasurementError(f"{where}: expected a number, list of factors or expression, "
                           f"got {value!r}")


@dataclass
class ColumnSpec:
    """Where one target channel comes from.

    Parameters
    ----------
    source : str or int or None
        Source column name (header) or 0-based index (headerless / multi-file ``index``).
    file : str, optional
        Key into :attr:`ColumnMap.files` (multi-file form); ``None`` = the main file.
    scale : float
        Factor applied to the raw value (e.g. current [A] × torque constant × gear ratio).
    offset : float
        Added after scaling (target units).
    """

    source: str | int | None
    file: str | None = None
    scale: float = 1.0
    offset: float = 0.0

    @classmethod
    def from_value(cls, value: Any, where: str) -> ColumnSpec:
        """From ``"name"``, ``3`` or ``{"source"|"index": ..., "file", "scale", "offset"}``."""
        if isinstance(value, ColumnSpec):
            return value
        if isinstance(value, (str, int)) and not isinstance(value, bool):
            return cls(value)
        if not isinstance(value, Mapping):
            raise MeasurementError(f"{where}: expected a source name, index or table, "
                                   f"got {value!r}")
        unknown = set(value) - {"source", "index", "file", "scale", "offset"}
        if unknown:
            raise MeasurementError(f"{where}: unknown key(s) {sorted(unknown)}")
        if "source" in value and "index" in value:
            raise MeasurementError(f"{where}: give 'source' or 'index', not both")
        src = value.get("source", value.get("index"))
        if isinstance(src, bool) or not (src is None or isinstance(src, (str, int))):
            raise MeasurementError(f"{where}: source must be a column name or index, got {src!r}")
        if isinstance(src, int) and src < 0:
            raise MeasurementError(f"{where}: column index must be >= 0, got {src}")
        file = value.get("file")
        if src is None and file is not None:
            src = 0
        return cls(
            src,
            None if file is None else str(file),
            _number(value.get("scale", 1.0), where + ".scale"),
            _number(value.get("offset", 0.0), where + ".offset"),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (inverse of :meth:`from_value`)."""
        d: dict[str, Any] = {}
        if self.file is not None:
            d["file"] = self.file
            d["index"] = self.source
        else:
            d["source"] = self.source
        if self.scale != 1.0:
            d["scale"] = self.scale
        if self.offset != 0.0:
            d["offset"] = self.offset
        return d


@dataclass
class FileSpec:
    """One text file of a multi-file map.

    Parameters
    ----------
    path : str
        Relative to the directory passed to :func:`read_measurement` or the map's ``base_dir``.
    shape : tuple of int, optional
        Reshape of all numbers read (row-major), e.g. ``(-1, 7)`` for one number per line,
        7 joints per sample; ``None`` = the file's own rows and columns.
    delimiter : str, optional
        ``None`` = whitespace.
    skip_rows : int
        Leading lines to skip.
    """

    path: str
    shape: tuple[int, ...] | None = None
    delimiter: str | None = None
    skip_rows: int = 0

    @classmethod
    def from_value(cls, value: Any, where: str) -> FileSpec:
        """From ``"file.txt"`` or ``{"path", "shape", "delimiter", "skip_rows"}``."""
        if isinstance(value, FileSpec):
            return value
        if isinstance(value, (str, Path)):
            return cls(str(value))
        if not isinstance(value, Mapping) or "path" not in value:
            raise MeasurementError(f"{where}: expected a path or a table with 'path'")
        unknown = set(value) - {"path", "shape", "delimiter", "skip_rows"}
        if unknown:
            raise MeasurementError(f"{where}: unknown key(s) {sorted(unknown)}")
        shape = value.get("shape")
        return cls(
            str(value["path"]),
            None if shape is None else tuple(int(s) for s in shape),
            _delimiter(value.get("delimiter")),
            int(value.get("skip_rows", 0)),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form."""
        d: dict[str, Any] = {"path": self.path}
        if self.shape is not None:
            d["shape"] = list(self.shape)
        if self.delimiter is not None:
            d["delimiter"] = self.delimiter
        if self.skip_rows:
            d["skip_rows"] = self.skip_rows
        return d


def _delimiter(value: Any) -> str | None:
    if value is None or value == "whitespace":
        return None
    if value == "\\t" or value == "tab":
        return "\t"
    return str(value)


_MAP_KEYS = {
    "columns", "time", "header", "delimiter", "skip_rows", "comment", "degrees", "files",
    "duplicates", "keep_unmapped", "meta", "base_dir",
}


@dataclass
class ColumnMap:
    """How to read a user's own log into the format's channels.

    Parameters
    ----------
    columns : dict[str, ColumnSpec]
        Target channel name -> source.
    time : ColumnSpec or None
        Source of ``t`` (scale e.g. 1e-3 for ms); ``None`` = a column named ``t`` (or
        ``dt`` if given).
    dt : float, optional
        Synthesize ``t = start + arange(T) * dt`` [s] when the log has no time column.
    start : float
        First time of the synthesized grid [s].
    header : bool
        Whether the (single) CSV file has a header row (sources by name) or not (by index).
    delimiter : str or None
        Field separator; ``None`` = any whitespace.
    skip_rows : int
        Leading lines to skip (before the header).
    comment : str, optional
        Lines starting with this are ignored.
    degrees : list of str
        Targets whose source is in degrees (multiplied by π/180 after scale and offset).
    files : dict[str, FileSpec]
        Multi-file form: named text files reshaped to (samples, k).
    duplicates : {"raise", "drop", "first"}, optional
        Default duplicate-time policy for this log (``read_measurement(duplicates=...)`` wins).
    keep_unmapped : bool
        Keep other named source columns as they are.
    meta : dict
        Extra run metadata (robot file, sensor notes, ...).
    base_dir : Path, optional
        Where relative file paths are resolved (set by :meth:`from_file` to the map's folder).
    """

    columns: dict[str, ColumnSpec] = field(default_factory=dict)
    time: ColumnSpec | None = None
    dt: float | None = None
    start: float = 0.0
    header: bool = True
    delimiter: str | None = ","
    skip_rows: int = 0
    comment: str | None = None
    degrees: list[str] = field(default_factory=list)
    files: dict[str, FileSpec] = field(default_factory=dict)
    duplicates: str | None = None
    keep_unmapped: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    base_dir: Path | None = None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], base_dir: str | Path | None = None) -> ColumnMap:
        """Build from the dict / TOML / JSON form (see the module docstring).

        Parameters
        ----------
        d : mapping
            Keys: ``columns`` (required), ``time`` (a source, or ``{"dt": ..., "start": ...}``),
            ``header``, ``delimiter``, ``skip_rows``, ``comment``, ``degrees``, ``files``,
            ``duplicates``, ``keep_unmapped``, ``meta``, ``base_dir``.
        base_dir : path, optional
            Directory for relative file paths (overrides ``d["base_dir"]``).
        """
        if isinstance(d, ColumnMap):
            return d
        if not isinstance(d, Mapping):
            raise MeasurementError(f"column map must be a mapping, got {type(d).__name__}")
        unknown = set(d) - _MAP_KEYS
        if unknown:
            raise MeasurementError(f"column map: unknown key(s) {sorted(unknown)}")
        raw_cols = d.get("columns", {})
        if not isinstance(raw_cols, Mapping):
            raise MeasurementError("column map: 'columns' must be a table of target -> source")
        cols = {}
        for k, v in raw_cols.items():
            if k == "t":
                raise MeasurementError("column map: give the time source under 'time', "
                                       "not columns.t")
            cols[str(k)] = ColumnSpec.from_value(v, f"columns.{k}")
        time_spec, dt, start = None, None, 0.0
        tv = d.get("time")
        if isinstance(tv, Mapping) and "dt" in tv:
            dt = _number(tv["dt"], "time.dt")
            start = _number(tv.get("start", 0.0), "time.start")
            if not dt > 0:
                raise MeasurementError(f"column map: time.dt must be > 0 s, got {dt!r}")
        elif tv is not None:
            time_spec = ColumnSpec.from_value(tv, "time")
        degrees = d.get("degrees", [])
        if isinstance(degrees, str):
            degrees = [degrees]
        degrees = [str(x) for x in degrees]
        bad = [x for x in degrees if x not in cols]
        if bad:
            raise MeasurementError(f"column map: 'degrees' names unmapped target(s) {bad}")
        files = {str(k): FileSpec.from_value(v, f"files.{k}")
                 for k, v in dict(d.get("files", {})).items()}
        for name, spec in [("t", time_spec), *cols.items()]:
            if spec is not None and spec.file is not None and spec.file not in files:
                raise MeasurementError(
                    f"column map: {name!r} refers to file {spec.file!r}, not in 'files' "
                    f"({sorted(files)})"
                )
        dup = d.get("duplicates")
        if dup is not None and dup not in _DUPLICATE_POLICIES:
            raise MeasurementError(
                f"column map: duplicates must be one of {_DUPLICATE_POLICIES}, got {dup!r}"
            )
        bd = base_dir if base_dir is not None else d.get("base_dir")
        return cls(
            columns=cols,
            time=time_spec,
            dt=dt,
            start=start,
            header=bool(d.get("header", True)),
            delimiter=_delimiter(d.get("delimiter", ",")),
            skip_rows=int(d.get("skip_rows", 0)),
            comment=d.get("comment"),
            degrees=degrees,
            files=files,
            duplicates=dup,
            keep_unmapped=bool(d.get("keep_unmapped", False)),
            meta=dict(d.get("meta", {})),
            base_dir=None if bd is None else Path(bd),
        )

    @classmethod
    def from_file(cls, path: str | Path) -> ColumnMap:
        """Read a ``.toml`` or ``.json`` map; relative file paths resolve to its folder."""
        p = Path(path)
        if p.suffix.lower() == ".toml":
            if sys.version_info >= (3, 11):
                import tomllib
            else:  # pragma: no cover
                import tomli as tomllib
            with p.open("rb") as fh:
                d = tomllib.load(fh)
        elif p.suffix.lower() == ".json":
            d = json.loads(p.read_text(encoding="utf-8"))
        else:
            raise MeasurementError(f"column map {p}: expected a .toml or .json file")
        bd = d.pop("base_dir", None)
        base = p.parent if bd is None else (p.parent / bd)
        return cls.from_dict(d, base_dir=base)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict form (``base_dir`` as a string)."""
        d: dict[str, Any] = {"columns": {k: v.to_dict() for k, v in self.columns.items()}}
        if self.time is not None:
            d["time"] = self.time.to_dict()
        elif self.dt is not None:
            d["time"] = {"dt": self.dt, "start": self.start}
        d.update(header=self.header, delimiter=self.delimiter, skip_rows=self.skip_rows)
        if self.comment is not None:
            d["comment"] = self.comment
        if self.degrees:
            d["degrees"] = list(self.degrees)
        if self.files:
            d["files"] = {k: v.to_dict() for k, v in self.files.items()}
        if self.duplicates is not None:
            d["duplicates"] = self.duplicates
        if self.keep_unmapped:
            d["keep_unmapped"] = True
        if self.meta:
            d["meta"] = copy.deepcopy(self.meta)
        if self.base_dir is not None:
            d["base_dir"] = str(self.base_dir)
        return d


def load_column_map(spec: ColumnMap | Mapping[str, Any] | str | Path) -> ColumnMap:
    """A :class:`ColumnMap` from a map, a dict or a ``.toml`` / ``.json`` file path."""
    if isinstance(spec, ColumnMap):
        return spec
    if isinstance(spec, (str, Path)):
        return ColumnMap.from_file(spec)
    return ColumnMap.from_dict(spec)


def _panda_dict(joint_names: Sequence[str]) -> dict[str, Any]:
    if len(joint_names) != 7:
        raise MeasurementError(f"the Panda log has 7 joints, got {len(joint_names)} names")
    cols: dict[str, Any] = {}
    for i, j in enumerate(joint_names):
        cols[f"{j}.q"] = {"file": "positions", "index": i}
        cols[f"{j}.dq"] = {"file": "velocity", "index": i}
        cols[f"{j}.tau"] = {"file": "torques", "index": i}
    return {
        "files": {
            "time": {"path": "exciting_traj_time.txt"},
            "positions": {"path": "exciting_traj_positions.txt", "shape": [-1, 7]},
            "velocity": {"path": "exciting_traj_velocity.txt", "shape": [-1, 7]},
            "torques": {"path": "exciting_traj_torques.txt", "shape": [-1, 7]},
        },
        "time": {"file": "time", "index": 0},
        "columns": cols,
        "duplicates": "drop",
        "meta": {
            "robot": "panda (example-robot-data); finger joints not logged, hold at zero",
            "source": "marcocognetti/FrankaEmikaPandaDynModel @ 24d85ce, "
            "matlab/data/Exciting_Traj/Trajectory_1/rbt_log",
            "sensor_notes": "tau from the link-side joint torque sensors; dq is the robot's "
            "own velocity estimate; no accelerations recorded",
        },
    }


#: Column map for the real Franka Emika Panda excitation run (Gaz et al., RA-L 2019):
#: ``panda_joint{i}.q``, ``.dq``, ``.tau`` for i = 1..7 from the four one-number-per-line
#: files. Use ``read_measurement(folder, column_map=PANDA_GAZ2019_MAP)``.
PANDA_GAZ2019_MAP: dict[str, Any] = _panda_dict([f"panda_joint{i}" for i in range(1, 8)])


def panda_gaz2019_map(joint_names: Sequence[str] | None = None) -> ColumnMap:
    """Column map for the real Panda run (see :data:`PANDA_GAZ2019_MAP`).

    Parameters
    ----------
    joint_names : sequence of 7 str, optional
        Target joint names; default ``panda_joint1`` .. ``panda_joint7``.

    Returns
    -------
    ColumnMap
        Targets ``J.q`` [rad], ``J.dq`` [rad/s], ``J.tau`` [N·m]; ``duplicates="drop"``.
    """
    names = list(joint_names) if joint_names is not None else [f"panda_joint{i}"
                                                              for i in range(1, 8)]
    return ColumnMap.from_dict(_panda_dict(names))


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


def _to_float_table(rows: list[list[str]], names: list[str], lines: np.ndarray,
                    where: str) -> np.ndarray:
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
                    f"cannot read {cell!r} as a number"
                ) from None
    raise MeasurementError(f"{where}: cannot read the table as numbers")  # pragma: no cover


def _read_text_table(
    path: Path,
    *,
    header: bool,
    delimiter: str | None,
    skip_rows: int = 0,
    comment: str | None = None,
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Read a delimited text table -> (names, data (T, k), file line numbers (T,))."""
    with path.open("r", encoding="utf-8-sig", newline="") as fh:
        text_lines = fh.read().splitlines()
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
    return names, _to_float_table(rows, names, lines, str(path)), lines


def _read_parquet_table(path: Path) -> tuple[list[str], np.ndarray, dict[str, Any]]:
    _, pq = _pyarrow()
    table = pq.read_table(path)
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


def _read_mapped(path: Path | None, cmap: ColumnMap) -> tuple[
    np.ndarray, dict[str, np.ndarray], dict[str, Any], np.ndarray | None
]:
    """Apply a column map -> (t, columns, meta from file, line numbers or None)."""
    main: tuple[list[str], np.ndarray] | None = None
    lines = None
    file_meta: dict[str, Any] = {}
    if path is not None and not path.is_dir():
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
    if path is not None and path.is_dir():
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


def read_measurement(
    path: str | Path | None,
    column_map: ColumnMap | Mapping[str, Any] | str | Path | None = None,
    *,
    max_gap: float | None = None,
    degrees_ok: bool = False,
    duplicates: str | None = None,
    required: Iterable[str] = (),
    check: bool = True,
) -> Measurement:
    """Read a run from CSV / Parquet (by suffix) or through a column map.

    Parameters
    ----------
    path : path or None
        A ``.csv`` (header row, comma separated, ``t`` column) or ``.parquet`` / ``.pq`` file in
        the format; with a column map also any delimited text file, or a directory holding the
        map's ``files`` (``None``: the map's ``base_dir``).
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
    p = None if path is None else Path(path)
    lines: np.ndarray | None = None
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
        if _is_parquet(p):
            names, data, meta = _read_parquet_table(p)
            if not meta:
                meta = _read_sidecar(p)
        elif p.suffix.lower() == ".csv":
            names, data, lines = _read_text_table(p, header=True, delimiter=",")
            meta = _read_sidecar(p)
        else:
            raise MeasurementError(
                f"{p}: unsupported file type {p.suffix!r} (use .csv or .parquet, or give a "
                "column_map for other layouts)"
            )
        if "t" not in names:
            raise MissingChannelError(
                f"{p}: no time column 't' (columns: {names[:12]}); pass a column_map to read "
                "other layouts"
            )
        it = names.index("t")
        t = data[:, it]
        cols = {n: data[:, i] for i, n in enumerate(names) if i != it}
        policy = duplicates or "raise"
    rows = np.arange(t.shape[0])
    t, cols, rows, lines, record = _handle_duplicates(t, cols, policy, rows, lines)
    if record is not None:
        meta = dict(meta)
        meta["duplicates"] = record
    m = Measurement(t, cols, meta)
    if check:
        _validate(m, required, max_gap=max_gap, degrees_ok=degrees_ok, rows=rows, lines=lines)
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


def _atomic_target(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)   # mkstemp makes 0600; give the file ordinary permissions
    return Path(tmp)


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
    try:
        if _is_parquet(p):
            pa, pq = _pyarrow()
            table = pa.table({n: m.channel(n) for n in names})
            table = table.replace_schema_metadata({PARQUET_META_KEY: meta_text})
            tmp = _atomic_target(p)
            tmps.append(tmp)
            pq.write_table(table, tmp)
            os.replace(tmp, p)
        else:
            if any(("\n" in n or "\r" in n) for n in names):
                raise MeasurementError("column names must not contain line breaks")
            import io

            buf = io.StringIO()
            csv.writer(buf, lineterminator="\n").writerow(names)
            data = m.to_table().tolist()
            buf.write("".join(",".join(map(repr, row)) + "\n" for row in data))
            tmp = _atomic_target(p)
            tmps.append(tmp)
            _write_text_atomic(buf.getvalue(), tmp)
            side = _sidecar_paths(p)[0]
            tmp_side = _atomic_target(side)
            tmps.append(tmp_side)
            _write_text_atomic(meta_text + "\n", tmp_side)
            os.replace(tmp, p)
            os.replace(tmp_side, side)
    finally:
        for tmp in tmps:
            if tmp.exists():
                tmp.unlink()
    return p


# --------------------------------------------------------------------------------------------
# Resampling, filtering, derivatives
# --------------------------------------------------------------------------------------------


def resample(
    m: Measurement,
    dt: float | None = None,
    *,
    method: str = "linear",
    max_gap: float | None = None,
) -> Measurement:
    """Interpolate an irregularly sampled run onto a uniform grid.

    Parameters
    ----------
    m : Measurement
    dt : float, optional
        Grid step [s]; default the median step of ``m``.
    method : {"linear", "cubic", "pchip"}
        ``np.interp``, a not-a-knot cubic spline or a shape-preserving PCHIP (scipy).
    max_gap : float, optional
        Longest source step interpolated across [s]; default ``10 * dt``; ``math.inf``
        disables the check. Longer steps raise, naming the rows and times.

    Returns
    -------
    Measurement
        Grid ``t[0] + k * dt`` for ``k = 0 .. floor(duration / dt)``; every channel
        interpolated; ``meta["resample"]`` records method, dt, max_gap and the source steps.
    """
    validate(m, degrees_ok=True)
    if len(m) < 2:
        raise MeasurementError(f"resample needs at least 2 samples, got {len(m)}")
    steps = np.diff(m.t)
    src_dt = float(np.median(steps))
    dt = src_dt if dt is None else float(dt)
    if not dt > 0:
        raise MeasurementError(f"resample: dt must be > 0 s, got {dt!r}")
    gap = 10.0 * dt if max_gap is None else float(max_gap)
    if math.isfinite(gap):
        _check_gaps(m.t, gap, str)
    n = int(math.floor(m.duration / dt * (1.0 + 1e-12) + 1e-9)) + 1
    grid = m.t[0] + np.arange(n) * dt
    grid[-1] = min(grid[-1], m.t[-1])  # no extrapolation from rounding
    if not m.columns:
        cols: dict[str, np.ndarray] = {}
    elif method == "linear":
        cols = {k: np.interp(grid, m.t, v) for k, v in m.columns.items()}
    elif method in ("cubic", "pchip"):
        from scipy.interpolate import CubicSpline, PchipInterpolator

        if len(m) < 4 and method == "cubic":
            raise MeasurementError("cubic resampling needs at least 4 samples")
        y = m.stack(m.names)
        f = CubicSpline(m.t, y, axis=0) if method == "cubic" else PchipInterpolator(m.t, y, axis=0)
        yy = f(grid)
        cols = {k: yy[:, i] for i, k in enumerate(m.names)}
    else:
        raise MeasurementError(f"resample: method must be 'linear', 'cubic' or 'pchip', "
                               f"got {method!r}")
    meta = copy.deepcopy(m.meta)
    meta["resample"] = {
        "method": method,
        "dt": dt,
        "t0": float(grid[0]),
        "samples": int(n),
        "max_gap": gap,
        "source_samples": len(m),
        "source_median_dt": src_dt,
        "source_min_dt": float(steps.min()),
        "source_max_dt": float(steps.max()),
    }
    return Measurement(grid, cols, meta)


def _butter_sos(cutoff_hz: float, order: int, dt: float, what: str) -> Any:
    from scipy.signal import butter

    fs = 1.0 / dt
    if not (cutoff_hz is not None and 0 < cutoff_hz < fs / 2):
        raise MeasurementError(
            f"{what}: cutoff_hz must be in (0, {fs / 2:.6g}) Hz (Nyquist at dt = {dt:.6g} s), "
            f"got {cutoff_hz!r}"
        )
    if int(order) < 1:
        raise MeasurementError(f"{what}: order must be >= 1, got {order!r}")
    return butter(int(order), cutoff_hz, btype="low", fs=fs, output="sos")


def _zero_phase(sos: Any, y: np.ndarray, what: str, cutoff_hz: float, dt: float
                ) -> tuple[np.ndarray, int]:
    """Forward-backward filter with odd padding of ~3 cutoff periods -> (filtered, padlen)."""
    from scipy.signal import sosfiltfilt

    n = y.shape[0]
    minimum = 3 * (2 * len(sos) + 1)  # scipy's default padlen
    if n <= minimum:
        raise MeasurementError(f"{what}: {n} samples are too few for the filter "
                               f"(need > {minimum})")
    padlen = min(n - 1, max(minimum, int(math.ceil(3.0 / (cutoff_hz * dt)))))
    return sosfiltfilt(sos, y, axis=0, padtype="odd", padlen=padlen), padlen


def filter_columns(
    m: Measurement,
    names: Iterable[str] | str,
    cutoff_hz: float,
    *,
    order: int = 4,
) -> Measurement:
    """Zero-phase Butterworth low pass of channels (e.g. torques) on a uniform grid.

    ``scipy.signal.butter(output="sos")`` + ``sosfiltfilt`` with odd padding over about three
    periods of the cutoff (``3 / cutoff_hz`` s) to keep the ends free of start-up transients.

    Parameters
    ----------
    m : Measurement
        Uniformly sampled (see :func:`resample`).
    names : iterable of str or str
        Channel names or shell-style patterns (``"*.tau"``).
    cutoff_hz : float
        -3 dB frequency of each pass [Hz] (forward-backward, so the magnitude is squared).
    order : int
        Butterworth order of each pass.

    Returns
    -------
    Measurement
        Copy with the channels replaced; ``meta["column_filter"]`` records what was done.
    """
    dt = uniform_dt(m, what="filter_columns")
    cols = _expand_names(m, names)
    if not cols:
        return m.copy()
    sos = _butter_sos(cutoff_hz, order, dt, "filter_columns")
    y, padlen = _zero_phase(sos, m.stack(cols), "filter_columns", cutoff_hz, dt)
    rec = {"method": "butterworth", "zero_phase": True, "cutoff_hz": float(cutoff_hz),
           "order": int(order), "dt": dt, "columns": cols, "padtype": "odd", "padlen": padlen,
           "implementation": "scipy.signal.butter(output='sos') + sosfiltfilt"}
    meta: dict[str, Any] = {"column_filter": rec}
    if "column_filter" in m.meta:
        meta["column_filter_history"] = [
            *copy.deepcopy(m.meta.get("column_filter_history", [])), m.meta["column_filter"]
        ]
    return m.with_columns({n: y[:, i] for i, n in enumerate(cols)}, meta=meta)


def estimate_derivatives(
    m: Measurement,
    names: Iterable[str] | str | None = None,
    *,
    method: str = "butterworth",
    cutoff_hz: float = 10.0,
    order: int = 4,
    window: int | None = None,
    polyorder: int = 3,
    overwrite: bool = False,
    filter_q: bool = False,
) -> Measurement:
    """Fill ``X.dq`` [rad/s] and ``X.ddq`` [rad/s²] for ``X.q`` channels lacking them.

    Parameters
    ----------
    m : Measurement
        Uniformly sampled (call :func:`resample` first otherwise; the error says so).
    names : iterable of str, optional
        ``.q`` channels (or patterns) to differentiate; default every ``*.q`` lacking its
        ``.dq`` or ``.ddq``.
    method : {"butterworth", "savgol"}
        ``"butterworth"``: zero-phase low pass of q (``butter`` + ``sosfiltfilt``, magnitude
        squared, odd padding over ``3 / cutoff_hz`` s) then central differences
        (``np.gradient``, 2nd-order edges) for dq and again for ddq.
        ``"savgol"``: ``scipy.signal.savgol_filter`` with ``deriv=1`` / ``2``.
    cutoff_hz : float
        Butterworth -3 dB frequency per pass [Hz]; for savgol, sets the default window.
    order : int
        Butterworth order per pass.
    window : int, optional
        Savitzky–Golay window [samples, odd]; default the odd number nearest to one period of
        ``cutoff_hz`` (``fs / cutoff_hz``), at least ``polyorder + 2``.
    polyorder : int
        Savitzky–Golay polynomial order (>= 2 for ddq).
    overwrite : bool
        Recompute ``.dq`` / ``.ddq`` even when present.
    filter_q : bool
        Also replace each ``X.q`` by its filtered version (savgol: ``deriv=0``).

    Returns
    -------
    Measurement
        Copy with the filled channels; ``meta["derivative_filter"]`` records the method, its
        parameters and the channels filled (a previous record moves to
        ``meta["derivative_filter_history"]``).
    """
    if names is None:
        qs = [n for n in m.names if n.endswith(".q")
              and (overwrite or not (m.has(n[:-2] + ".dq") and m.has(n[:-2] + ".ddq")))]
    else:
        qs = _expand_names(m, names)
        bad = [n for n in qs if not n.endswith(".q")]
        if bad:
            raise MeasurementError(f"estimate_derivatives: not angle channels (*.q): {bad}")
    if not qs:
        return m.copy()
    dt = uniform_dt(m, what="estimate_derivatives")
    q = m.stack(qs)
    rec: dict[str, Any] = {"method": method, "dt": dt}
    if method == "butterworth":
        sos = _butter_sos(cutoff_hz, order, dt, "estimate_derivatives")
        qf, padlen = _zero_phase(sos, q, "estimate_derivatives", cutoff_hz, dt)
        dq = np.gradient(qf, dt, axis=0, edge_order=2)
        ddq = np.gradient(dq, dt, axis=0, edge_order=2)
        rec.update(cutoff_hz=float(cutoff_hz), order=int(order), zero_phase=True,
                   padtype="odd", padlen=padlen,
                   differentiation="central differences (np.gradient, edge_order=2)",
                   implementation="scipy.signal.butter(output='sos') + sosfiltfilt on q")
    elif method == "savgol":
        from scipy.signal import savgol_filter

        if window is None:
            w = int(round(1.0 / (dt * cutoff_hz)))
            window = max(w + (w % 2 == 0), polyorder + 2 + (polyorder % 2 == 1))
        window = int(window)
        if window % 2 == 0 or window <= polyorder or window > len(m):
            raise MeasurementError(
                f"estimate_derivatives: savgol window must be odd, > polyorder ({polyorder}) "
                f"and <= {len(m)} samples, got {window}"
            )
        if polyorder < 2:
            raise MeasurementError("estimate_derivatives: savgol polyorder must be >= 2 for ddq")
        kw = {"window_length": window, "polyorder": int(polyorder), "delta": dt, "axis": 0,
              "mode": "interp"}
        qf = savgol_filter(q, deriv=0, **kw)
        dq = savgol_filter(q, deriv=1, **kw)
        ddq = savgol_filter(q, deriv=2, **kw)
        rec.update(window=window, polyorder=int(polyorder), mode="interp",
                   implementation="scipy.signal.savgol_filter(deriv=1, 2)")
    else:
        raise MeasurementError(f"estimate_derivatives: method must be 'butterworth' or 'savgol',"
                               f" got {method!r}")
    new: dict[str, np.ndarray] = {}
    for i, n in enumerate(qs):
        base = n[:-2]
        if overwrite or not m.has(base + ".dq"):
            new[base + ".dq"] = dq[:, i]
        if overwrite or not m.has(base + ".ddq"):
            new[base + ".ddq"] = ddq[:, i]
        if filter_q:
            new[n] = qf[:, i]
    rec["filter_q"] = bool(filter_q)
    rec["sources"] = qs
    rec["columns"] = list(new)
    meta: dict[str, Any] = {"derivative_filter": rec}
    if "derivative_filter" in m.meta:
        meta["derivative_filter_history"] = [
            *copy.deepcopy(m.meta.get("derivative_filter_history", [])),
            m.meta["derivative_filter"],
        ]
    return m.with_columns(new, meta=meta)
