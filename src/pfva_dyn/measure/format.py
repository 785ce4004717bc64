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

import copy
import fnmatch
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import InitVar, dataclass, field
from typing import Any

import numpy as np

from .._scratch import drop

#: Joint-side angle columns (``J.q``) whose largest magnitude exceeds this [rad] (two full
#: turns) are taken to be in degrees unless ``degrees_ok``.
DEGREES_MAX_ABS_Q = 4.0 * math.pi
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
        A run may hold time that does not increase and NaN/inf cells until it is validated:
        ``read_measurement(check=False)`` keeps a broken file to inspect it, and the reader
        builds the run before :func:`validate` names the bad file line. Call
        :func:`validate` on a run built by hand; ``prepare`` (the diagnosis) refuses an
        invalid run.
    columns : dict[str, array_like (T,)]
        Channels keyed by the format's names (``joint1.va.q``, ``joint4.tau``,
        ``wrench.tool.fx``, ...), SI units. Stored as float64 copies, in insertion order.
    meta : dict
        JSON-serialisable run metadata: robot file, transmission spec, noise levels and, when
        velocities/accelerations were estimated, ``meta["derivative_filter"]``.
    copy_arrays : bool
        Store copies of ``t`` and the columns (default). ``False`` keeps arrays that already
        are float64 as they are, for a caller that hands over arrays nobody else holds (a
        reader of a long run: a copy would double its peak memory).
    """

    t: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    copy_arrays: InitVar[bool] = True

    def __post_init__(self, copy_arrays: bool = True) -> None:
        as_float = (lambda x: np.array(x, dtype=float)) if copy_arrays else \
            (lambda x: np.asarray(x, dtype=float))
        t = as_float(self.t)
        if t.ndim != 1:
            raise MeasurementError(f"time 't' must be 1-D, got shape {t.shape}")
        cols: dict[str, np.ndarray] = {}
        for name, values in dict(self.columns).items():
            if not isinstance(name, str) or not name:
                raise MeasurementError(f"column names must be non-empty strings, got {name!r}")
            if name == "t":
                raise MeasurementError("'t' is the time vector, not a column")
            v = as_float(values)
            if v.shape != t.shape:
                raise MeasurementError(
                    f"column {name!r} has shape {v.shape}, time 't' has shape {t.shape}; "
                    f"expected shape {t.shape}, one value per time"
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

    @classmethod
    def from_pandas(cls, df: Any, *, time: str = "t",
                    meta: Mapping[str, Any] | None = None) -> Measurement:
        """Build a run from a pandas DataFrame (one column per channel).

        Parameters
        ----------
        df : pandas.DataFrame
            Channels as columns; the time [s] in column ``time``, or the index when the index
            is named ``time``. ``df.attrs["pfva_meta"]`` (as written by :meth:`to_pandas`) is
            taken as the meta unless ``meta`` is given.
        time : str
            Name of the time column (or index).
        meta : mapping, optional
            Run metadata.

        Returns
        -------
        Measurement
            Not validated; use :func:`read_measurement` (which accepts a DataFrame) for the
            checks.
        """
        if df.index.name == time and time not in df.columns:
            df = df.reset_index()
        if time not in df.columns:
            raise MissingChannelError(f"DataFrame has no time column {time!r}; columns are "
                                      f"{[str(c) for c in df.columns][:12]}")
        cols = {}
        for c in df.columns:
            if c == time:
                continue
            try:
                cols[str(c)] = np.asarray(df[c].to_numpy(), dtype=float)
            except (TypeError, ValueError):
                raise MeasurementError(f"DataFrame column {c!r} is not numeric "
                                       f"({df[c].dtype})") from None
        m = dict(df.attrs.get("pfva_meta", {})) if meta is None else dict(meta)
        return cls(np.asarray(df[time].to_numpy(), dtype=float), cols, m)

    def to_pandas(self) -> Any:
        """A pandas DataFrame: column ``t`` [s], then the channels; meta in
        ``attrs["pfva_meta"]`` (round-trips through :meth:`from_pandas`)."""
        import pandas as pd

        df = pd.DataFrame(self.to_dict())
        df.attrs["pfva_meta"] = copy.deepcopy(self.meta)
        return df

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

    named = []   # each missing channel once, with the similar present names after it
    for i, m in enumerate(missing):
        close = difflib.get_close_matches(m, present, n=2) if i < _MAX_LISTED else []
        named.append(f"{m!r} (similar: {', '.join(map(repr, close))})" if close else repr(m))
    msg = f"missing required channel(s): {', '.join(named)}"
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
            "column 't' repeats time stamps (pass duplicates='drop' or 'first' to "
            "read_measurement): "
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
        drop(v)   # a column in a file: its pages given back once read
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
            drop(v)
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
