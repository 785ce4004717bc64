"""Pareto fronts of a study table: an exact non-dominated filter for any number of
objectives, on one table or merged over chunks.

A row *dominates* another if it is no worse in every objective and strictly better in one
(exact comparisons, so dominance is transitive and a front can be built chunk by chunk).
Duplicated rows do not dominate each other: all copies of a non-dominated row are on the
front. Rows with a NaN or infinite value are never on the front.

:func:`pareto_mask` uses moocore's ``is_nondominated`` (the C library pymoo's
non-dominated sorting calls; O(D log D) for 2 and 3 objectives, dimension sweeps above):
0.05 s for 78,125 designs of four objectives, 1 s for a million. :class:`FrontMerger`
keeps the front of the rows added so far (chunk by chunk), so a study of a million designs
needs in memory only one chunk and the current front, never the whole table.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["to_minimization", "pareto_mask", "FrontMerger", "dominates_or_matches"]


def _nondominated(F: np.ndarray) -> np.ndarray:
    """Mask (D,) of the non-dominated rows of a finite minimization array F (D, k), all
    copies of duplicated rows kept (moocore, the library pymoo sorts with)."""
    if len(F) == 0:
        return np.zeros(0, dtype=bool)
    import moocore

    return np.asarray(moocore.is_nondominated(F, keep_weakly=True), dtype=bool)


def to_minimization(values: np.ndarray, senses: Sequence[str]) -> np.ndarray:
    """Columns of ``values`` (D, k) negated where the sense is ``"max"``."""
    v = np.array(values, dtype=float)
    if v.ndim != 2 or v.shape[1] != len(senses):
        raise ValueError(f"values of shape {v.shape}; expected (D, {len(senses)}), one "
                         "column per sense")
    for c, s in enumerate(senses):
        if s == "max":
            v[:, c] = -v[:, c]
        elif s != "min":
            raise ValueError(f"sense {s!r}; expected 'min' or 'max'")
    return v


def pareto_mask(values: np.ndarray, senses: Sequence[str]) -> np.ndarray:
    """Boolean (D,) mask of the non-dominated rows of ``values`` (D, k).

    ``senses`` gives ``"min"`` or ``"max"`` per column. Exact comparisons; duplicated rows
    are all kept; rows with NaN or inf are never on the front.
    """
    v = to_minimization(values, senses)
    ok = np.all(np.isfinite(v), axis=1)
    mask = np.zeros(len(v), dtype=bool)
    mask[ok] = _nondominated(v[ok])
    return mask


class FrontMerger:
    """The Pareto front of rows added chunk by chunk.

    >>> m = FrontMerger(["min", "max"])
    >>> m.add(np.array([0, 1]), np.array([[1.0, 1.0], [2.0, 0.5]]))
    >>> m.add(np.array([7]), np.array([[0.5, 2.0]]))
    >>> m.ids.tolist()
    [7]

    Each :meth:`add` keeps the chunk's own front; those wait until they outnumber the
    current front (and at least ``batch`` rows), then all are filtered together, so the
    front is re-filtered O(log) times, not once per chunk. Memory holds the front, the
    waiting chunk fronts and one chunk.
    """

    def __init__(self, senses: Sequence[str], batch: int = 65536) -> None:
        self.senses = list(senses)
        self.batch = int(batch)
        self._ids = np.zeros(0, dtype=np.int64)
        self._F = np.empty((0, len(self.senses)))
        self._wait: list[tuple[np.ndarray, np.ndarray]] = []
        self._n_wait = 0

    def add(self, ids: np.ndarray, values: np.ndarray) -> None:
        """Add rows ``ids`` (c,) with objective ``values`` (c, k)."""
        ids = np.asarray(ids, dtype=np.int64)
        F = to_minimization(values, self.senses)
        ok = np.all(np.isfinite(F), axis=1)
        ids, F = ids[ok], F[ok]
        m = _nondominated(F)
        self._wait.append((ids[m], F[m]))
        self._n_wait += int(m.sum())
        if self._n_wait > max(len(self._ids), self.batch):
            self._flush()

    def _flush(self) -> None:
        if not self._wait:
            return
        ids = np.concatenate([self._ids, *(i for i, _ in self._wait)])
        F = np.vstack([self._F, *(f for _, f in self._wait)])
        m = _nondominated(F)
        self._ids, self._F = ids[m], F[m]
        self._wait, self._n_wait = [], 0

    @property
    def ids(self) -> np.ndarray:
        """(F,) ids of the front rows (in the order added)."""
        self._flush()
        return self._ids

    @property
    def values(self) -> np.ndarray:
        """(F, k) objective values of the front, in the original senses."""
        self._flush()
        s = np.where(np.array(self.senses) == "max", -1.0, 1.0)
        return self._F * s


def dominates_or_matches(a: np.ndarray, b: np.ndarray, senses: Sequence[str], *,
                         rtol: float = 1e-3) -> np.ndarray:
    """For each row of ``b`` (B, k): does some row of ``a`` (A, k) dominate or match it
    (no worse in every objective within ``rtol`` of |b|)?"""
    A, B = to_minimization(a, senses), to_minimization(b, senses)
    tol = rtol * np.maximum(np.abs(B), 1e-12)
    return np.any(np.all(A[:, None, :] <= B[None, :, :] + tol[None], axis=2), axis=0)
