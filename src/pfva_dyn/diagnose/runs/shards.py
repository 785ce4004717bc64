"""Several runs diagnosed where they live: one Identifier driving reductions of their states.

:func:`fit_shards` fits one model to several runs of a robot without ever putting them
together. Each run is read and prepared where it will live (:mod:`~.placed`: the per-run work
of :func:`~.states.prepare`: resampling, state estimation, filter, edges), in this process or
as a future on a Dask worker, and becomes a *state* (:func:`~.selection.parts.new_part`): it
builds its baseline and candidate columns on its own fitting grid and keeps them. One
:class:`~.identify.Identifier`, here, runs the algorithm: wherever it needs a sum over
samples (the Grams of the normal equations, a residual sum of squares, an autocorrelation, a
quantile, the noise floors) it asks every run for its part and folds the parts in run order
(:class:`~.selection.stats.Runs`); its nonlinear steps (the Stribeck velocity, the switches'
posteriors, the payload's centre of mass, the ratio) are iterations driven from here, each
evaluation a reduction; a change of a run's columns is a new state computed from the old one
(on Dask a new future: a worker lost in the middle of the fit is replaced and its runs are
recomputed from their lineage). Only those parts travel; the columns and the states stay
with their run. Both backends fold alike, so they give the same numbers, bit for bit.

What comes back is that :class:`~.identify.Identifier`, fitted (and laddered), on a *light
run*: the runs' fitting-grid samples one after the other (:class:`LightRun`), from which the
baseline's diagnostics and the report are computed; its prediction and effects are kept, so
they are read after a Dask client is closed.

The numbers equal those of the runs prepared together (:func:`~.states.prepare` of a list)
and fitted as one run, to rounding, with these differences of definition: a run's
autocorrelations (the standard errors' inflation) are summed within each run, not across the
joins; each run's switching columns use its own velocity error; the validation runs' floor is
pooled over them like the fitted runs'.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..long.scratch import spill_words
from ..states.preparation import (
    ChannelMap,
    PreparedRun,
    _no_encoders,
    split_time,
)
from .placed import _import_first, _part_of, _view, placed, sources

__all__ = ["fit_shards", "LightRun"]


@dataclass
class LightRun(PreparedRun):
    """The fitting grid of several runs one after the other (:func:`fit_shards`): ``t``, the
    states and ``tau`` are their fitting-grid samples (``fit_index`` is every sample, no
    filter is left to apply), ``segments`` the runs' ranges; ``raw_dt`` [s] and
    ``raw_samples`` are those of the measured runs, ``grid_samples`` the samples of their
    uniform grids and ``span`` [s] their first and last grid time (one after the other)."""

    raw_dt: float = math.nan
    raw_samples: int = 0
    grid_samples: int = 0
    span: tuple[float, float] = (math.nan, math.nan)

    @property
    def dt(self) -> float:
        """The measured runs' grid step [s] (not the fitting grid's)."""
        return float(self.raw_dt)


@contextlib.contextmanager
def watched(
    ident: Any, progress: Callable[[str], None] | None, prefix: str = "", *, rungs: bool = False
) -> Iterator[Any]:
    """Report what an :class:`~.identify.Identifier` does to ``progress(text)`` while in the
    block: each channel's candidate columns and the regressor's time chunks (samples done of
    the run's), with ``rungs`` also each rung of the ladder as it ranks the candidates.
    ``prefix`` starts every line; nothing is reported with ``progress`` None."""
    if progress is None:
        yield ident
        return
    hooks = {
        "chunk_progress": lambda done, total: progress(
            f"{prefix}regressor columns: {done} of {total} samples done"
        ),
        "stage_progress": lambda text: progress(prefix + text),
    }
    if rungs:
        rank = ident.rank

        def ranked(*a: Any, **k: Any) -> Any:  # the ladder re-ranks once per rung
            last = ident.rungs_[-1]["added"]
            progress(
                f"{prefix}ladder: {len(ident.rungs_) - 1} rung(s)"
                + (f", last added {last}" if last else "")
                + "; ranking the candidates"
            )
            return rank(*a, **k)

        hooks = {"rank": ranked}
    ident.__dict__.update(hooks)
    try:
        yield ident
    finally:
        for k in hooks:
            ident.__dict__.pop(k, None)


def fit_shards(
    runs: Sequence[Any] | Any,
    robot: Any,
    *,
    validation: Sequence[Any] | Any = (),
    client: Any = None,
    ladder: bool = False,
    held_out: float | None = 0.3,
    kinematic: Any = (),
    options: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
    merit: Any = None,
    **prepare_kw: Any,
) -> Any:
    """Fit one model to several runs, each run prepared and kept where it lives (see the
    module).

    Parameters
    ----------
    runs, validation : Measurement or zero-argument callable, or sequences of them
        The runs fitted together and the runs held out whole; a callable (e.g.
        ``functools.partial(read_measurement, path, column_map=...)``) is called where its
        run is prepared (on a worker with ``client``: the file is read there) and must return
        a run of its own, which is emptied column by column as it is prepared.
    robot : PFVARobot or ModelSpec
        The model to improve (as :class:`~.identify.Identifier`'s ``robot``).
    client : dask.distributed.Client, optional
        Prepare and keep the runs on its workers (futures; each statistic a reduction of
        tasks there, a lost worker's runs recomputed from their lineage); without one, here.
    ladder : bool
        Climb the ladder after the fit (:meth:`~.identify.Identifier.ladder`).
    held_out : float in (0, 1)
        Without ``validation``: the fraction of every run held out at its end (not used
        with it).
    kinematic : iterable of str
        Joints with measured angles but no torque (:func:`~.states.prepare`).
    options : dict, optional
        Options of :class:`~.identify.Identifier` (``kinds``, ``max_rungs``, ...).
    progress : callable(str), optional
        Called with each run's preparation and what the fit does (its channels' columns, the
        ladder's rungs), on the caller's thread.
    merit : PreparedRun, optional
        The runs prepared in the band of the figure of merit
        (:func:`~.selection.merit.merit_run`): the ladder's rungs must earn their place on
        it (:meth:`~.identify.Identifier.ladder`'s ``merit``; judged here, on the caller).
    **prepare_kw
        Options of :func:`~.states.prepare` (``cutoff_hz``, ``degrees_ok``, ``max_gap``, ...).

    Returns
    -------
    Identifier
        Fitted (and laddered), on a :class:`LightRun` of all the runs' fitting grids; its
        runs' states (their columns) stay where they live, so it can still rank and add.

    Raises
    ------
    ValueError
        For fewer than one fitted run, or a bad ``held_out``.
    """
    from ..selection.identify import Identifier

    src = sources(
        runs,
        robot,
        validation=validation,
        held_out=held_out,
        kinematic=kinematic,
        prepare_kw=prepare_kw,
        who="fit_shards",
    )
    caller = Identifier(src.spec, **dict(options or {}))  # bad options refused first
    labels = [r[3] for r in src.ranks]
    _import_first()  # (before the fit's threads)
    parts = placed(src, client)
    parts.update(_part_of, caller)
    views = parts.map(_view)
    if progress is not None:
        for label, v in zip(labels, views):
            rec = v["rec"]
            s_ = rec["source"]
            s_ = next(iter(s_.values()), None) if isinstance(s_, dict) else s_
            name = f" ({Path(str(s_)).name})" if isinstance(s_, (str, Path)) else ""
            sp = spill_words(v["meta"])
            progress(
                f"{label}{name}: prepared ({rec['raw_samples']} samples, "
                f"{v['t'].size} on its fitting grid)" + (f"; {sp}" if sp else "")
            )
    light = _light_run(views, src.cmap, src.n_val, src.held_out, len(src.robot.joint_names))
    with watched(caller, progress, f"{labels[0]}: "):
        caller._fit_parts(parts, light)
    if ladder:
        with watched(caller, progress, f"{labels[0]}: ", rungs=True):
            caller.ladder(merit=merit)
    caller.predict(), caller.effect_rms_  # (kept: what a report reads once the runs are gone)
    return caller


def _light_run(
    res: list[dict[str, Any]], cm: ChannelMap, n_val: int, held_out: float, n_joints: int
) -> LightRun:
    """The runs' fitting grids one after the other (each run's :func:`~.placed._view`), with
    their joined split."""
    first = res[0]
    shifts, segs, recs = [], [], []
    t_end = None
    off = 0
    for x in res:
        rc = x["rec"]
        sh = 0.0 if t_end is None else float(t_end - rc["t0"])
        t_end = rc["t_end"] + sh
        shifts.append(sh)
        n = int(x["t"].size)
        segs.append((off, off + n, 0, None))
        recs.append(
            {
                "source": rc["source"],
                "role": rc["role"],
                "time_shift_s": sh,
                "samples": rc["samples"],
                "segment": [off, off + n],
                "fit_grid": rc["fit_grid"],
                "cutoff_hz": rc["cutoff_hz"],
                "noise": rc["noise"],
            }
        )
        off += n

    def cat(k: str) -> np.ndarray:
        return np.concatenate([x[k] for x in res], axis=0)

    t = np.concatenate([x["t"] + sh for x, sh in zip(res, shifts)])
    train, held = cat("train"), cat("held")
    meta = dict(first["meta"])
    n_fit = len(res) - n_val
    split = {
        "held_out": None if n_val else float(held_out),
        "t_split": float(t[segs[n_fit - 1][1] - 1]) if n_val else None,
        "runs": recs,
        "train_samples": int(train.sum()),
        "held_samples": int(held.sum()),
        "ranks": len(res),
    }
    if len(res) == 1:  # one run: its split as prepare records it
        split.pop("runs")
        split["t_split"] = split_time(t, held_out)
    if n_val:
        v = res[n_fit]["rec"]
        split.update(
            {
                "validation": True,
                "validation_time_shift": shifts[n_fit],
                "validation_segment": n_fit,
                "validation_source": v["source"],
                "validation_fit_grid": v["fit_grid"],
                "validation_state_estimation": v["state_estimation"],
                "validation_noise": v["noise"],
            }
        )
    meta["split"] = split
    thetas = [x["theta"] for x in res]
    N = t.size
    theta = (
        _no_encoders(N, n_joints)
        if all(th is None for th in thetas)
        else np.concatenate(
            [
                np.full((x["t"].size, n_joints), np.nan) if th is None else th
                for x, th in zip(res, thetas)
            ]
        )
    )
    light = LightRun(
        t,
        cat("phi"),
        cat("dphi"),
        cat("ddphi"),
        cat("tau"),
        theta,
        cm,
        meta,
        None,
        0,
        np.arange(N),
        train,
        held,
        int(first["white_step"]),
        tuple(segs),
        raw_dt=float(first["rec"]["dt"]),
        raw_samples=int(sum(x["rec"]["raw_samples"] for x in res)),
        grid_samples=int(sum(x["rec"]["samples"] for x in res)),
        span=(
            float(res[0]["rec"]["t0"]),
            float(res[-1]["rec"]["t_end"] + shifts[-1] - res[-1]["rec"]["dt"]),
        ),
    )
    return light
