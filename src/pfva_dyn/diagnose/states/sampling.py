"""Parallel resampling: how an irregularly sampled run was brought onto its uniform grid.

:class:`Sampling` (one run) and :class:`SegmentedSampling` (runs prepared together) resample a
prediction evaluated at the raw sample times as the data was resampled;
:func:`sample_states` gives a prepared run's states at its measured sample times and
:func:`to_run_grid` brings values there back to its grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Sampling:
    """How an irregularly sampled run was brought onto its uniform grid (linear
    interpolation), so that predictions can be resampled the same way ("parallel
    resampling"): a torque that jumps between two raw samples is blended by the
    interpolation, and a prediction evaluated at the raw sample times and interpolated
    identically is blended alike.

    Attributes
    ----------
    t_raw : (T_raw,) array
        The measured sample times [s].
    index : (T,) int array
        Left raw neighbour of every grid point.
    weight : (T,) array
        Interpolation weight of the right neighbour.
    """

    t_raw: np.ndarray
    index: np.ndarray
    weight: np.ndarray

    @classmethod
    def linear(cls, t_raw: np.ndarray, grid: np.ndarray) -> Sampling:
        """The weights of ``np.interp(grid, t_raw, ·)``."""
        t_raw = np.asarray(t_raw, float)
        i = np.clip(np.searchsorted(t_raw, grid, side="right") - 1, 0, t_raw.size - 2)
        w = np.clip((grid - t_raw[i]) / (t_raw[i + 1] - t_raw[i]), 0.0, 1.0)
        return cls(t_raw, i, w)

    def to_grid(self, x: np.ndarray) -> np.ndarray:
        """Values at the raw times (T_raw, ...) → the uniform grid (T, ...), like the data."""
        from ..long.chunks import blend

        return blend(np.asarray(x), self.index, self.weight)

    def at_raw(self, t: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
        """Smooth grid signals (T, k) evaluated at the raw times (cubic spline)."""
        return [_spline_at(t, a, self.t_raw) for a in arrays]


@dataclass
class SegmentedSampling:
    """The :class:`Sampling` of a run made of independently resampled segments (an
    identification run and a separate validation run): each segment is mapped on its own, a
    uniform segment by the identity.

    Attributes
    ----------
    parts : list of (grid slice, raw slice, Sampling or None)
    t_raw : (T_raw,) array
        Raw sample times of all segments (shifted like the run's time) [s].
    """

    parts: list[tuple[slice, slice, Sampling | None]]
    t_raw: np.ndarray

    @classmethod
    def of(cls, segs: list[tuple[Sampling | None, np.ndarray, np.ndarray]]) -> SegmentedSampling:
        """From (sampling or None, grid times, raw times) per segment, in order."""
        parts, traw = [], []
        g0 = r0 = 0
        for smp, tg, tr_ in segs:
            nr = tr_.size if smp is not None else tg.size
            parts.append((slice(g0, g0 + tg.size), slice(r0, r0 + nr), smp))
            traw.append(tr_ if smp is not None else tg)
            g0 += tg.size
            r0 += nr
        return cls(parts, np.concatenate(traw))

    def to_grid(self, x: np.ndarray) -> np.ndarray:
        """Values at the raw times of all segments → the run's grid, segment by segment."""
        return np.concatenate(
            [x[r] if s is None else s.to_grid(x[r]) for _, r, s in self.parts], axis=0
        )

    def at_raw(self, t: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
        """Grid signals at the raw times, segment by segment (no spline across segments)."""
        return [
            np.concatenate(
                [
                    a[g] if s is None else _spline_at(t[g], a[g], self.t_raw[r])
                    for g, r, s in self.parts
                ],
                axis=0,
            )
            for a in arrays
        ]


def _spline_at(t: np.ndarray, a: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``CubicSpline(t, a, axis=0)(at)`` column by column: the coefficients of one column at
    a time (four times its size) instead of all columns' (the same numbers: the spline's
    banded solve treats every column alike)."""
    from scipy.interpolate import CubicSpline

    a = np.asarray(a)
    if a.ndim == 1:
        return CubicSpline(t, a)(at)
    out = np.empty((np.size(at),) + a.shape[1:], dtype=np.result_type(a, float))
    flat, of = a.reshape(a.shape[0], -1), out.reshape(out.shape[0], -1)
    for k in range(flat.shape[1]):
        of[:, k] = CubicSpline(t, flat[:, k])(at)
    return out


def sample_states(run: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(φ, dφ, ddφ) of a prepared run at its measured sample times: the grid states, or for an
    irregular run (``run.sampling``) the states at its raw times (cached on the run)."""
    if getattr(run, "sampling", None) is None:
        return run.phi, run.dphi, run.ddphi
    key = "raw_states"
    if key not in run._cache:
        st = tuple(run.sampling.at_raw(run.t, run.phi, run.dphi, run.ddphi))
        from ..long.scratch import Scratch, mapped

        sp = run.meta.get("spilled")  # a spilled run keeps these in files too
        if mapped(run.phi) and sp:
            sc = Scratch(sp["folder"])
            st = tuple(sc.put(f"raw_{k}", x) for k, x in zip(("phi", "dphi", "ddphi"), st))
        run._cache[key] = st
    return run._cache[key]


def to_run_grid(run: Any, x: np.ndarray) -> np.ndarray:
    """Values at the sample times of :func:`sample_states` → the run's uniform grid (T, ...),
    interpolated like the data (identity for a uniform run)."""
    if getattr(run, "sampling", None) is None:
        return np.asarray(x)
    return run.sampling.to_grid(np.asarray(x))
