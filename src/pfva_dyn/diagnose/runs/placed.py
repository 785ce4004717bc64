"""Several runs read and prepared where they will live, and the statistics a fit needs of them.

:func:`place_runs` prepares every run as :func:`~.states.prepare` prepares each of several
runs (:func:`prepare_part`) and keeps it where it was prepared: in this process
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

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ... import measure as _meas
from ..long.scratch import take
from ..selection.stats import DaskRuns, LocalRuns, Runs, merge
from ..states.noise import own_floor, pool_floors, run_rows_floor
from ..states.preparation import (
    PART_ARRAYS,
    ChannelMap,
    PreparedRun,
    _prepare_one,
    _prepare_source,
    prepare,
    split_time,
)

__all__ = ["Placed", "place_runs", "counts", "pooled_floor", "rows_floors"]


def _prepare_defaults() -> dict[str, Any]:
    """:func:`~.states.prepare`'s defaults of the options each run is prepared with."""
    import inspect

    per_run = inspect.signature(_prepare_one).parameters
    return {
        k: p.default
        for k, p in inspect.signature(prepare).parameters.items()
        if k in per_run and p.kind is p.KEYWORD_ONLY
    }


def prepare_part(
    rank: int,
    src: Any,
    role: str,
    label: str,
    robot: Any,
    cm: ChannelMap,
    kw: dict[str, Any],
    held_out: float,
    n_val: int,
    first_cutoff: float | None = None,
) -> tuple[PreparedRun, dict[str, Any]]:
    """Run ``rank`` prepared as :func:`~.states.prepare` prepares each of several runs: the
    fitted runs with the first one's cutoff ``first_cutoff`` (unless one is given in
    ``kw``), the validation runs each with its own; held out the validation runs whole, or
    without them the last ``held_out`` of every run. Returns the run and its record (for the
    joined split). ``src`` is a one-item list holding the run (or its reader), emptied once
    it is prepared: the raw run is not kept while the runs are fitted."""
    src = _Once(src)
    k = dict(kw)
    inherited = rank > 0 and role == "fit" and kw.get("cutoff_hz") is None
    if inherited:
        k["cutoff_hz"] = first_cutoff
    try:
        part = _prepare_source((src, robot, cm, k, label))
    except ValueError as e:  # run 1's cutoff above this run's Nyquist frequency
        if not (inherited and "cutoff_hz must be" in str(e)):
            raise
        raise ValueError(
            f"{e}: the cutoff is run 1's ({first_cutoff:.4g} Hz, chosen from "
            "its data), used for every fitted run; give one below every run's "
            "Nyquist frequency (--cutoff HZ, cutoff_hz=)"
        ) from None
    src.clear()
    source = part.pop("source")
    idx = part["idx"]
    tt = part["t"][idx]
    if role != "fit":
        held = np.ones(idx.size, bool)
    elif n_val:
        held = np.zeros(idx.size, bool)
    else:
        held = tt >= split_time(tt, held_out)
    meta = part["meta"]
    meta["kinematic_joints"] = list(cm.kinematic)
    meta["split"] = {
        "role": role,
        "rank": rank,
        "train_samples": int((~held).sum()),
        "held_samples": int(held.sum()),
    }
    run = PreparedRun(
        part["t"],
        part["phi"],
        part["dphi"],
        part["ddphi"],
        part["tau"],
        part["theta"],
        cm,
        meta,
        part["sos"],
        part["padlen"],
        idx,
        ~held,
        held,
        part["wstep"],
        sampling=part["sampling"],
    )
    for f in PART_ARRAYS:  # the run holds them (in files when spilled): not the part
        part.pop(f)
    rec = {
        "source": (source.meta or {}).get("source_files"),
        "role": role,
        "samples": int(part["t"].size),
        "fit_grid": meta["fit_grid"],
        "cutoff_hz": float(part["cutoff_hz"]),
        "noise": meta["noise"],
        "state_estimation": meta["state_estimation"],
        "t0": float(part["t"][0]),
        "t_end": float(part["t"][-1] + part["dt"]),
        "dt": float(part["dt"]),
        "raw_samples": int(part["t_raw"].size if part["t_raw"] is not None else part["t"].size),
    }
    return run, rec


class _Once:
    """A run handed to its rank once: ``()`` gives it (read when it is a reader), and the
    holder it came in (a one-item list) is emptied by :meth:`clear`."""

    def __init__(self, box: list[Any]) -> None:
        self.box = box
        # a reader's run is the rank's own: its columns are dropped as they are used
        self.own = bool(box) and callable(box[0]) and not isinstance(box[0], _meas.Measurement)

    def __call__(self) -> Any:
        x = self.box[0]
        return x() if callable(x) and not isinstance(x, _meas.Measurement) else x

    def clear(self) -> None:
        self.box.clear()


@dataclass
class Sources:
    """Several runs checked and numbered for their preparation (:func:`sources`).

    ``ranks``: (index, [run or reader], role, label) per run, the fitted ones first, each in
    a box emptied once its run is prepared; ``robot`` the PFVARobot of ``spec`` (the model to
    improve), ``cmap`` its channels, ``kw`` the preparation options, ``held_out`` NaN with
    validation runs."""

    ranks: list[tuple[int, list[Any], str, str]]
    robot: Any
    spec: Any
    cmap: ChannelMap
    kw: dict[str, Any]
    n_val: int
    held_out: float


def sources(
    runs: Sequence[Any] | Any,
    robot: Any,
    *,
    validation: Sequence[Any] | Any = (),
    held_out: float | None = 0.3,
    kinematic: Any = (),
    prepare_kw: dict[str, Any] | None = None,
    who: str = "fit_shards",
) -> Sources:
    """The runs and options of a several-run fit checked (``who`` names the caller in the
    errors) and numbered, each run in its box.

    Raises
    ------
    ValueError
        For no fitted run, or a ``held_out`` outside (0, 1) without validation runs.
    TypeError
        For a run that is neither a Measurement nor a reader, a robot that is neither a
        PFVARobot nor a ModelSpec, or an unknown preparation option.
    """
    from ...model import PFVARobot
    from ..library.modelspec import ModelSpec

    def listed(x: Any) -> list[Any]:  # one run, as prepare takes it, or several
        return [x] if isinstance(x, _meas.Measurement) or callable(x) else list(x)

    runs, vals = listed(runs), listed(validation)
    if not runs:
        raise ValueError(f"{who}: no run given (expected one or more runs of the robot)")
    if not vals and (held_out is None or not 0.0 < float(held_out) < 1.0):
        raise ValueError(
            f"held_out = {held_out!r}; expected a fraction in (0, 1) of every run "
            "held out at its end (or validation runs)"
        )
    for what, xs in (("runs", runs), ("validation", vals)):
        bad = [
            type(x).__name__ for x in xs if not (isinstance(x, _meas.Measurement) or callable(x))
        ]
        if bad:
            raise TypeError(
                f"{who}: {what} must be Measurement objects or callables "
                f"that read one (functools.partial(read_measurement, path) reads "
                f"a file where its run is prepared), got {bad}"
            )
    rob = robot.robot if isinstance(robot, ModelSpec) else robot
    if not isinstance(rob, PFVARobot):
        raise TypeError(
            f"{who}: robot must be a PFVARobot or ModelSpec, got {type(robot).__name__}"
        )
    cm = ChannelMap.from_robot(rob, kinematic)
    kw = _prepare_defaults()
    unknown = sorted(set(prepare_kw or {}) - set(kw))
    if unknown:
        raise TypeError(f"{who}: unknown preparation option(s) {unknown}; options are {sorted(kw)}")
    kw.update(prepare_kw or {})
    n_fit, n_val = len(runs), len(vals)
    # each run in a box emptied once it is prepared (the caller should not keep the runs
    # either: readers are best, and the raw runs are freed as they are used)
    ranks = [
        (
            i,
            [src],
            "fit" if i < n_fit else "validation",
            f"run {i + 1} of {n_fit}"
            if i < n_fit
            else f"validation run {i - n_fit + 1} of {n_val}",
        )
        for i, src in enumerate(runs + vals)
    ]
    del runs[:], vals[:]  # (this function's lists: the runs are in their boxes now)
    return Sources(ranks, rob, robot, cm, kw, n_val, math.nan if n_val else float(held_out))  # type: ignore[arg-type]


#: What the fit imports lazily, imported before its threads start: modules imported for the
#: first time by several threads at once can meet half-initialized (in a fresh Dask worker,
#: one rank of four failed with "cannot import name 'PytestTester' from partially initialized
#: module 'scipy._lib._testutils'", another with KeyError: 'scipy').
_RANK_IMPORTS = (
    "scipy.interpolate",
    "scipy.linalg",
    "scipy.ndimage",
    "scipy.optimize",
    "scipy.signal",
    "scipy.sparse.linalg",
    "scipy.special",
    "scipy.stats",
    "threadpoolctl",
)


def _import_first() -> None:
    import importlib

    for name in _RANK_IMPORTS:
        importlib.import_module(name)


@dataclass
class Placed:
    """One run where it lives: ``run`` prepared, ``rec`` its record for the joined split,
    ``floor`` its own noise floor (:func:`~.states.noise.own_floor`)."""

    run: PreparedRun
    rec: dict[str, Any]
    floor: tuple[str, int, int, dict[str, Any]]
    index: int = 0


def _placed(
    rank: int,
    box: list[Any],
    role: str,
    label: str,
    robot: Any,
    cm: Any,
    kw: dict[str, Any],
    held_out: float,
    n_val: int,
    first_cutoff: float | None,
) -> Placed:
    run, rec = prepare_part(rank, box, role, label, robot, cm, kw, held_out, n_val, first_cutoff)
    return Placed(run, rec, own_floor(run, robot), int(rank))


def _same(x: Any) -> Any:
    return x


def _cutoff(p: Placed) -> float:
    return float(p.rec["cutoff_hz"])


def place_runs(
    runs: Any,
    robot: Any,
    *,
    validation: Any = (),
    client: Any = None,
    held_out: float | None = 0.3,
    kinematic: Any = (),
    **prepare_kw: Any,
) -> Runs:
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
    return placed(
        sources(
            runs,
            robot,
            validation=validation,
            held_out=held_out,
            kinematic=kinematic,
            prepare_kw=prepare_kw,
            who="place_runs",
        ),
        client,
    )


def placed(src: Any, client: Any = None) -> Runs:
    """The runs of ``src`` (:func:`sources`) read and prepared where they will
    live (:func:`place_runs`)."""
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
    return DaskRuns(
        client, [f0] + [client.submit(_placed, *r, *args, cut, pure=False) for r in rest]
    )


def _part_of(p: Placed, template: Any) -> Any:
    """A placed run's state in the fit of the Identifier ``template`` (its options,
    :func:`~.selection.parts.new_part`; no progress hooks: they stay with the caller)."""
    from ..selection.parts import new_part

    _import_first()  # (a fresh worker's first task: before the fit's threads)
    out = new_part(template, p.run, p.index, hooks=False)
    out._rec, out._own = p.rec, p.floor
    return out


def _view(part: Any) -> dict[str, Any]:
    """What the caller's joined view of the runs (:class:`~.shards.LightRun`) takes of a
    run's state: its fitting-grid samples, its split and its record."""
    run = part.run_
    fi = run.fit_index
    theta = run.theta_meas
    return {
        "rec": part._rec,
        "t": run.t[fi],
        "phi": take(run, run.phi, fi),
        "dphi": take(run, run.dphi, fi),
        "ddphi": take(run, run.ddphi, fi),
        "tau": run.tau_fit,
        "theta": None if theta.strides == (0, 0) else take(run, theta, fi),
        "train": run.train,
        "held": run.held,
        "white_step": run.white_step,
        "meta": run.meta,
    }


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
