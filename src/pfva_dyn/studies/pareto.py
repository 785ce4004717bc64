"""Pareto fronts of a study table."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["to_minimization", "pareto_mask", "dominates_or_matches"]


def to_minimization(values: np.ndarray, senses: Sequence[str]) -> np.ndarray:
    """Columns of ``values`` (D, k) negated where the sense is ``"max"``."""
    v = np.array(values, dtype=float)
    for c, s in enumerate(senses):
        if s == "max":
            v[:, c] = -v[:, c]
        elif s != "min":
            raise ValueError(f"sense {s!r}; expected 'min' or 'max'")
    return v


def pareto_mask(values: np.ndarray, senses: Sequence[str], *, rtol: float = 1e-12
                ) -> np.ndarray:
    """Boolean (D,) mask of the non-dominated rows of ``values`` (D, k).

    A row is dominated if another row is no worse in every objective (within ``rtol`` of
    the column's spread) and strictly better in one. Rows with NaN are never on the front.
    Duplicated rows are all kept. O(D² k) in blocks, fine for tens of thousands of rows.
    """
    v = to_minimization(values, senses)
    D = v.shape[0]
    ok = np.all(np.isfinite(v), axis=1)
    mask = ok.copy()
    if D == 0:
        return mask
    spread = np.nanmax(v, 0) - np.nanmin(v, 0) if ok.any() else np.zeros(v.shape[1])
    tol = rtol * np.where(spread > 0, spread, 1.0)
    vv = v[ok]
    idx = np.flatnonzero(ok)
    for a in range(0, len(vv), 512):
        blk = vv[a: a + 512]                                   # candidates (b, k)
        le = np.all(vv[None, :, :] <= blk[:, None, :] + tol, axis=2)
        lt = np.any(vv[None, :, :] < blk[:, None, :] - tol, axis=2)
        dominated = np.any(le & lt, axis=1)
        mask[idx[a: a + 512]] = ~dominated
    return mask


def dominates_or_matches(a: np.ndarray, b: np.ndarray, senses: Sequence[str], *,
                         rtol: float = 1e-3) -> np.ndarray:
    """For each row of ``b`` (B, k): does some row of ``a`` (A, k) dominate or match it
    (no worse in every objective within ``rtol`` of |b|)?"""
    A, B = to_minimization(a, senses), to_minimization(b, senses)
    tol = rtol * np.maximum(np.abs(B), 1e-12)
    return np.any(np.all(A[:, None, :] <= B[None, :, :] + tol[None], axis=2), axis=0)
