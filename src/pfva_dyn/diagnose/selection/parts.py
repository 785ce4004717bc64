"""The per-run parts of the :class:`~.identify.Identifier`'s statistics of the runs.

Each is ``fn(state, *small_args)``, computed where the run lives and combined over the runs by
:class:`~.stats.Runs` (a run's state: its prepared run, its fitting grid's floors, its
baseline residual and candidate columns).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..library.switching import switch_residual
from ..states.noise import own_floor


def _moved(ident: Any, key: str, k: int, rfit: tuple[Any, ...]) -> list[np.ndarray]:
    """A run's (sum of squares, samples) of the change of channel k's residual, from the one
    the switch of ``key`` was placed on to that of the fit ``rfit``."""
    d = switch_residual(ident, k, rfit) - ident.candidates_[key].extra["placed_on"]
    return [np.array([float(np.sum(d**2)), d.size])]


def _counts(ident: Any) -> list[int]:
    """A run's training, held-out and fitting-grid samples."""
    run = ident.run_
    return [int(run.train.sum()), int(run.held.sum()), int(run.fit_index.size)]


def _own_floor(ident: Any, robot: Any) -> tuple[str, int, int, dict[str, Any]]:
    """A run's own noise floor (:func:`~.states.noise.own_floor`)."""
    return own_floor(ident.run_, robot)


def _held_floor_squares(ident: Any) -> np.ndarray:
    """A run's (m,) sums of its held-out rows' squared floors."""
    return np.sum(ident._fl_rows[ident.run_.held] ** 2, axis=0)


def _train_torque_sums(ident: Any) -> list[np.ndarray]:
    """A run's (m,) sums of its training torques and of their squares."""
    yt = ident.run_.tau_fit[ident.run_.train]
    return [yt.sum(axis=0), (yt**2).sum(axis=0)]


def _rung_part(ident: Any, keys: Sequence[str], theta: np.ndarray
               ) -> tuple[np.ndarray, list[Any]]:
    """A run's part of a rung of the fit ``theta`` of ``keys``: its whitened residual on the
    whiteness grid, and its sums (floor², residual, residual², held-out residual², total
    residual², whitened², held-out whitened²)."""
    run = ident.run_
    r = ident._r0 - ident._columns_times(keys, theta)
    flr = ident._fl_rows
    h = run.held
    return (r / flr)[:: run.white_step], [
        np.sum(flr**2, axis=0), np.sum(r, axis=0), np.sum(r**2, axis=0),
        np.sum(r[h] ** 2, axis=0), float(np.sum(r**2)), float(np.sum((r / flr) ** 2)),
        float(np.sum((r[h] / flr[h]) ** 2))]
