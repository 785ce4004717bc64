"""Several runs read and prepared where they will live, and the statistics a fit needs of them.

:func:`place_runs` prepares every run as :func:`~.states.prepare` prepares each of several
runs (:func:`~.shards.prepare_part`) and keeps it where it was prepared: in this process
(:class:`~.selection.stats.LocalRuns`; one run is the one-run case) or, with a Dask client, as
a future on the worker that read it (:class:`~.selection.stats.DaskRuns`). The first run's
cutoff, which the other fitted runs are filtered with, is an explicit step driven from here:
run 1 is prepared first, its cutoff read, then the others are prepared with it.

Each state is a :class:`Placed`: the prepared run, its record for the joined split and its
own noise floor. The statistics of the runs are reductions over the states
(:func:`counts`, :func:`pooled_floor`): each run's part is computed where it lives and the
parts are combined pairwise in run order, so both backends give the same numbers; on Dask a
worker lost after the preparation is replaced and its runs are prepared again from their
lineage (their readers), with the same result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..selection.stats import DaskRuns, LocalRuns, Runs, merge
from ..states.noise import own_floor, pool_floors, run_rows_floor
from ..states.preparation import PreparedRun
from .shards import prepare_part, sources

__all__ = ["Placed", "place_runs", "counts", "pooled_floor", "rows_floors"]


@dataclass
class Placed:
    """One run where it lives: ``run`` prepared, ``rec`` its record for the joined split,
    ``floor`` its own noise floor (:func:`~.states.noise.own_floor`)."""

    run: PreparedRun
    rec: dict[str, Any]
    floor: tuple[str, int, int, dict[str, Any]]


def _placed(rank: int, box: list[Any], role: str, label: str, robot: Any, cm: Any,
            kw: dict[str, Any], held_out: float, n_val: int, first_cutoff: float | None
            ) -> Placed:
    run, rec = prepare_part(rank, box, role, label, robot, cm, kw, held_out, n_val,
                            first_cutoff)
    return Placed(run, rec, own_floor(run, robot))


def _same(x: Any) -> Any:
    return x


def _cutoff(p: Placed) -> float:
    return float(p.rec["cutoff_hz"])


def place_runs(runs: Any, robot: Any, *, validation: Any = (), client: Any = None,
               held_out: float | None = 0.3, kinematic: Any = (), **prepare_kw: Any) -> Runs:
    """Read and prepare every run where it will live.

    Parameters
    ----------
    runs, validation : Measurement or zero-argument callable, or sequences of them
        The runs fitted together and the runs held out whole (as
        :func:`~.shards.fit_shards` takes them); a reader is called where its run is
        prepared (on a worker with ``client``).
    robot : PFVARobot or ModelSpec
    client : distributed.Client, optional
        Prepare and keep the runs on its workers; without one, here.
    held_out, kinematic, **prepare_kw
        As :func:`~.shards.fit_shards`.

    Returns
    -------
    Runs
        One :class:`Placed` state per run, in run order (fitted runs first).
    """
    src = sources(runs, robot, validation=validation, held_out=held_out, kinematic=kinematic,
                  prepare_kw=prepare_kw, who="place_runs")
    args = (src.robot, src.cmap, src.kw, src.held_out, src.n_val)
    first, rest = src.ranks[0], src.ranks[1:]
    if client is None:
        out = LocalRuns([_placed(*first, *args, None)])
        cut = out.map(_cutoff)[0]
        out.states += [_placed(*r, *args, cut) for r in rest]
        return out
    # the robot once in the graph (not inside every task's) and as a task, not scattered
    # data: a worker that held it can be lost, and it is recomputed like the runs
    rob = client.submit(_same, src.robot, pure=False)
    args = (rob, *args[1:])
    f0 = client.submit(_placed, *first, *args, None, pure=False)
    cut = client.submit(_cutoff, f0, pure=False).result()
    return DaskRuns(client, [f0] + [client.submit(_placed, *r, *args, cut, pure=False)
                                    for r in rest])


def _counts(p: Placed) -> np.ndarray:
    run = p.run
    return np.array([int(run.train.sum()), int(run.held.sum()), int(run.fit_index.size)])


def counts(runs: Runs) -> dict[str, int]:
    """The training, held-out and fitting-grid samples of all the runs."""
    nt, nh, nn = runs.reduce(_counts)
    return {"train": int(nt), "held": int(nh), "all": int(nn)}


def _floor_rec(p: Placed) -> list[tuple[str, int, int, dict[str, Any]]]:
    return [p.floor]


def pooled_floor(runs: Runs) -> dict[str, Any]:
    """The noise floor of all the runs: each run's own, gathered (a reduction that
    concatenates, in run order) and pooled (:func:`~.states.noise.pool_floors`)."""
    return pool_floors(runs.reduce(_floor_rec, combine=merge))


def _rows_floor(p: Placed, pooled: dict[str, Any]) -> np.ndarray:
    return run_rows_floor(pooled, p.floor)


def rows_floors(runs: Runs, pooled: dict[str, Any]) -> list[np.ndarray]:
    """Each run's (N, m_c) floor of its fitting-grid rows in the pooled floor."""
    return runs.map(_rows_floor, pooled)
