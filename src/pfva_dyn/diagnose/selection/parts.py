"""A run's state in a fit, and the per-run parts of the :class:`~.identify.Identifier`'s work.

A run's state (:func:`new_part`) is an Identifier of the fit's options holding one run: its
prepared run, its baseline and residual on its fitting grid, its candidates with their columns,
its rows' noise floor. The fitting Identifier (on the client) holds the runs' states as
:class:`~.stats.Runs` and drives everything from their parts: ``fn(state, *small_args)``,
computed where the run lives and combined over the runs (:meth:`~.stats.Runs.reduce`), or a
new state (:meth:`~.stats.Runs.update`: the ``_with_*`` and ``_build_*`` functions copy the
state and change the copy, never the state itself: on Dask the old state is what a lost
worker's replacement recomputes the new one from).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..library.switching import switch_residual
from ..states.noise import noise_floor, own_floor, pool_floors, rows_floor, run_rows_floor

#: What a run's state takes of the fitting Identifier: its options (and progress hooks).
_OPTIONS = (
    "alpha",
    "floor_tolerance",
    "base_spec",
    "robot",
    "kinds",
    "min_improvement",
    "max_rungs",
    "parsimony",
    "cond_limit",
    "weighting",
    "ripple_harmonics",
    "stribeck_delta",
    "payload_frames",
    "stop_when_white",
    "efficiency",
    "chunk",
    "stage_progress",
    "chunk_progress",
)


def new_part(ident: Any, run: Any, index: int, *, hooks: bool = True) -> Any:
    """A run's state: an Identifier of ``ident``'s options (with its progress hooks, unless
    ``hooks`` is False) holding ``run``, the ``index``-th of the runs."""
    out = type(ident).__new__(type(ident))
    keep = _OPTIONS if hooks else _OPTIONS[:-2]
    out.__dict__.update({k: v for k, v in ident.__dict__.items() if k in keep})
    out.run_ = run
    out._index = int(index)
    return out


def _copy(part: Any) -> Any:
    import copy

    return copy.copy(part)


def _alive(part: Any) -> np.ndarray:
    """(m,) bool: a run's channels whose measured torque is not constant (a dead sensor's
    is: it has no evidence)."""
    tau = part.run_.tau_fit
    return np.array([float(np.ptp(tau[:, k])) != 0.0 for k in range(tau.shape[1])])


def _build_start(part: Any, robot: Any, alive: np.ndarray, spans: Any) -> Any:
    """A run's state with the baseline of ``robot`` on its fitting grid and its pending
    candidates (:meth:`~.library.candidates.CandidateBuilder._library_start`)."""
    p = _copy(part)
    p.cur_robot_ = robot
    cm = p.run_.cmap
    T = p._states()[0].shape[0]
    p._base_fit = p._grid_chunks(  # (a spilled run's in a file)
        lambda a, b: cm.to_channels(p._base_inputs(robot, slice(a, b))),
        T,
        progress=False,
        store=p._fit_scratch(),
    )
    p._library_start(robot, alive, spans)
    return p


def _build_finish(
    part: Any, robot: Any, placements: dict[str, Any], link: Any, ratios: Sequence[Any]
) -> Any:
    """A run's state with its library (:meth:`~.library.candidates.CandidateBuilder.
    _library_finish`)."""
    p = _copy(part)
    p._library_finish(robot, placements, link, ratios)
    return p


def _pending_light(part: Any) -> dict[str, Any]:
    """A run's pending candidates without their columns."""
    return {k: c.light() for k, c in part._pending.items()}


def _light_candidates(part: Any) -> dict[str, Any]:
    """A run's candidates without their columns (their widths and channels kept)."""
    return {k: c.light() for k, c in part.candidates_.items()}


def _with_placement(part: Any, key: str, placement: tuple[Any, ...]) -> Any:
    """A run's state with the switch of ``key`` placed again (its new columns)."""
    p = _copy(part)
    p.candidates_ = dict(part.candidates_)
    p.candidates_[key] = p._placed(part.candidates_[key], placement)
    return p


def _with_layout(
    part: Any, slices: dict[str, slice], touching: list[list[str]], width: int, w: np.ndarray
) -> Any:
    """A run's state with the columns' layout, the channel weights and its baseline
    residual r₀ (N, m)."""
    p = _copy(part)
    p._slices, p._touching, p._p, p.w_ = slices, touching, width, w
    p._r0 = p.run_.tau_fit - p._base_fit
    return p


def _prediction(part: Any, keys: Sequence[str], theta: np.ndarray) -> np.ndarray:
    """A run's prediction (N, m) of the fit θ of ``keys`` on its fitting grid."""
    return part._base_fit + part._columns_times(list(keys), theta)


def _base_of(part: Any) -> np.ndarray:
    return part._base_fit


def _rows_floor_of(part: Any) -> np.ndarray:
    return part._fl_rows


def _effect_squares(part: Any, effects: Sequence[tuple[str, np.ndarray]]) -> dict[str, Any]:
    """A run's (m,) sums of squares of what each added effect (key, θ) changes."""
    return {k: np.sum((part.candidates_[k].X @ th) ** 2, axis=0) for k, th in effects}


def _with_own_noise_floor(part: Any, robot: Any) -> Any:
    """One run's state with its noise floor (its segments, prepared together, pooled) and
    its rows' floor."""
    p = _copy(part)
    p._nf = noise_floor(p.run_, robot)
    p._fl_rows = rows_floor(p._nf, p.run_)  # (N, m_c): per segment
    return p


def _own_noise_floor(part: Any) -> tuple[dict[str, Any], np.ndarray]:
    """One run's floor and its held-out rows' floor (one of them if they are all alike)."""
    fl = part._nf["values"]
    flh = part._fl_rows[part.run_.held]
    return part._nf, (
        fl
        if flh.size == 0
        else flh[0]
        if np.all(flh == flh[0])
        else np.sqrt(np.mean(flh**2, axis=0))
    )


def _with_rows_floor(part: Any, pooled: dict[str, Any], owns: Sequence[Any]) -> Any:
    """A run's state with its rows' floor in the runs' pooled floor."""
    p = _copy(part)
    p._fl_rows = run_rows_floor(pooled, owns[part._index])
    return p


def run_floors(parts: Any, robot: Any, n_held: int) -> tuple[dict[str, Any], np.ndarray]:
    """The noise floor of the runs and the held-out rows' floor (m,); each run's state gets
    its rows' floor (``_fl_rows``). One run: its own (:func:`~.states.noise.noise_floor`,
    its segments pooled); several: each run's own floor, pooled over the runs."""
    if len(parts) == 1:
        parts.update(_with_own_noise_floor, robot)
        return parts.map(_own_noise_floor)[0]
    owns = parts.map(_own_floor, robot)
    pooled = pool_floors(owns)
    parts.update(_with_rows_floor, pooled, owns)
    fl = pooled["values"]
    return pooled, (fl if n_held == 0 else np.sqrt(parts.reduce(_held_floor_squares) / n_held))


def _train_std(part: Any) -> np.ndarray:
    run = part.run_
    return np.std(run.tau_fit[run.train], axis=0)


def fit_spread(parts: Any, n_train: int) -> np.ndarray:
    """The std (m,) of the measured torques of the runs' training samples (weighting
    ``"fit"``): one run's own, or from the runs' sums."""
    if len(parts) == 1:
        return parts.map(_train_std)[0]
    s1, s2 = parts.reduce(_train_torque_sums)
    n = max(n_train, 1)
    return np.sqrt(np.maximum(s2 / n - (s1 / n) ** 2, 0.0))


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
    """A run's own noise floor (:func:`~.states.noise.own_floor`; the one it was placed with,
    if any)."""
    own = getattr(ident, "_own", None)
    return own if own is not None else own_floor(ident.run_, robot)


def _held_floor_squares(ident: Any) -> np.ndarray:
    """A run's (m,) sums of its held-out rows' squared floors."""
    return np.sum(ident._fl_rows[ident.run_.held] ** 2, axis=0)


def _train_torque_sums(ident: Any) -> list[np.ndarray]:
    """A run's (m,) sums of its training torques and of their squares."""
    yt = ident.run_.tau_fit[ident.run_.train]
    return [yt.sum(axis=0), (yt**2).sum(axis=0)]


def _rung_part(ident: Any, keys: Sequence[str], theta: np.ndarray) -> tuple[np.ndarray, list[Any]]:
    """A run's part of a rung of the fit ``theta`` of ``keys``: its whitened residual on the
    whiteness grid, and its sums (floor², residual, residual², held-out residual², total
    residual², whitened², held-out whitened²)."""
    run = ident.run_
    r = ident._r0 - ident._columns_times(keys, theta)
    flr = ident._fl_rows
    h = run.held
    return (r / flr)[:: run.white_step], [
        np.sum(flr**2, axis=0),
        np.sum(r, axis=0),
        np.sum(r**2, axis=0),
        np.sum(r[h] ** 2, axis=0),
        float(np.sum(r**2)),
        float(np.sum((r / flr) ** 2)),
        float(np.sum((r[h] / flr[h]) ** 2)),
    ]
