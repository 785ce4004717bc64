"""Several runs diagnosed where they live: one rank per run, the ranks in lockstep.

:func:`fit_shards` fits one model to several runs of a robot without ever putting them
together. Each run is a *rank*: it reads and prepares its run (:func:`~.states.prepare`'s
per-run work: resampling, state estimation, filter, edges), builds its baseline and candidate
columns on its own fitting grid and keeps them; the :class:`~.identify.Identifier` then runs
the same algorithm on every rank, and wherever it needs a sum over samples (the Grams of the
normal equations, a residual sum of squares, an autocorrelation, a quantile, the noise
floors) the ranks exchange their runs' sums through a communicator (:mod:`~.comm`) and go on
with the total. Only those statistics travel; the columns and the states stay with their run.
Ranks run in threads here, or in tasks on a Dask cluster (``client``), several ranks per task
when the cluster has fewer threads than runs; a rank's sums are added in rank order, so both
give the same numbers, bit for bit.

What comes back to the caller is an :class:`~.identify.Identifier` with the fitted model, the
ranking and the ladder of rank 0 (every rank holds the same), and a *light run*: the runs'
fitting-grid samples one after the other (:class:`LightRun`: times, states, torques and the
baseline and fitted predictions), from which the baseline's diagnostics and the report are
computed. It cannot add effects (its columns stayed with the ranks): everything is done on the
ranks, ``ladder`` included.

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

from ... import measure as _meas
from ..long.scratch import spill_words, take
from ..states.preparation import (
    PART_ARRAYS,
    ChannelMap,
    PreparedRun,
    _no_encoders,
    _prepare_one,
    _prepare_source,
    prepare,
    split_time,
)

__all__ = ["fit_shards", "LightRun"]

#: Sample-length arrays of a candidate's ``extra`` that stay with its rank.
_RUN_LENGTH = ("placed_on", "t_input", "D_grid", "Y")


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


def _prepare_defaults() -> dict[str, Any]:
    """:func:`~.states.prepare`'s defaults of the options each run is prepared with."""
    import inspect

    per_run = inspect.signature(_prepare_one).parameters
    return {k: p.default for k, p in inspect.signature(prepare).parameters.items()
            if k in per_run and p.kind is p.KEYWORD_ONLY}


def _prepare_rank(rank: int, src: Any, role: str, label: str, robot: Any, cm: ChannelMap,
                  kw: dict[str, Any], held_out: float, n_val: int, comm: Any
                  ) -> tuple[PreparedRun, dict[str, Any]]:
    """This rank's run prepared as :func:`~.states.prepare` prepares each of several runs
    (:func:`prepare_part`), with the first run's cutoff exchanged through ``comm``."""
    if rank == 0:
        out = prepare_part(rank, src, role, label, robot, cm, kw, held_out, n_val)
        comm.allgather("prepare.cutoff", out[1]["cutoff_hz"])
        return out
    cut = comm.allgather("prepare.cutoff", None)
    return prepare_part(rank, src, role, label, robot, cm, kw, held_out, n_val, cut[0])


def prepare_part(rank: int, src: Any, role: str, label: str, robot: Any, cm: ChannelMap,
                 kw: dict[str, Any], held_out: float, n_val: int,
                 first_cutoff: float | None = None) -> tuple[PreparedRun, dict[str, Any]]:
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
    except ValueError as e:   # run 1's cutoff above this run's Nyquist frequency
        if not (inherited and "cutoff_hz must be" in str(e)):
            raise
        raise ValueError(f"{e}: the cutoff is run 1's ({first_cutoff:.4g} Hz, chosen from "
                         "its data), used for every fitted run; give one below every run's "
                         "Nyquist frequency (--cutoff HZ, cutoff_hz=)") from None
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
    meta["split"] = {"role": role, "rank": rank, "train_samples": int((~held).sum()),
                     "held_samples": int(held.sum())}
    run = PreparedRun(part["t"], part["phi"], part["dphi"], part["ddphi"], part["tau"],
                      part["theta"], cm, meta, part["sos"], part["padlen"], idx, ~held, held,
                      part["wstep"], sampling=part["sampling"])
    for f in PART_ARRAYS:   # the run holds them (in files when spilled): not the part
        part.pop(f)
    rec = {"source": (source.meta or {}).get("source_files"), "role": role,
           "samples": int(part["t"].size), "fit_grid": meta["fit_grid"],
           "cutoff_hz": float(part["cutoff_hz"]), "noise": meta["noise"],
           "state_estimation": meta["state_estimation"], "t0": float(part["t"][0]),
           "t_end": float(part["t"][-1] + part["dt"]), "dt": float(part["dt"]),
           "raw_samples": int(part["t_raw"].size if part["t_raw"] is not None
                              else part["t"].size)}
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


@contextlib.contextmanager
def watched(ident: Any, progress: Callable[[str], None] | None, prefix: str = "", *,
            rungs: bool = False) -> Iterator[Any]:
    """Report what an :class:`~.identify.Identifier` does to ``progress(text)`` while in the
    block: each channel's candidate columns and the regressor's time chunks (samples done of
    the run's), with ``rungs`` also each rung of the ladder as it ranks the candidates.
    ``prefix`` starts every line; nothing is reported with ``progress`` None."""
    if progress is None:
        yield ident
        return
    hooks = {"chunk_progress": lambda done, total: progress(
                 f"{prefix}regressor columns: {done} of {total} samples done"),
             "stage_progress": lambda text: progress(prefix + text)}
    if rungs:
        rank = ident.rank

        def ranked(*a: Any, **k: Any) -> Any:   # the ladder re-ranks once per rung
            last = ident.rungs_[-1]["added"]
            progress(f"{prefix}ladder: {len(ident.rungs_) - 1} rung(s)"
                     + (f", last added {last}" if last else "") + "; ranking the candidates")
            return rank(*a, **k)

        hooks = {"rank": ranked}
    ident.__dict__.update(hooks)
    try:
        yield ident
    finally:
        for k in hooks:
            ident.__dict__.pop(k, None)


#: The last line a Dask rank 0 publishes: the caller stops listening when it has it.
_DONE = "\x00pfva-diagnose: done"


class _Publisher:
    """``progress(text)`` of the ranks in a Dask task: an event of ``topic`` logged by the
    task's worker (:meth:`distributed.Worker.log_event`), which the caller subscribes to and
    prints (:func:`fit_shards`). :meth:`bind` it in the task, on its worker."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self._worker: Any = None

    def bind(self) -> _Publisher:
        """This publisher on the worker running the calling task."""
        from distributed import get_worker

        out = _Publisher(self.topic)
        out._worker = get_worker()
        return out

    def __call__(self, text: str) -> None:
        if self._worker is not None:   # thread-safe: the worker's loop sends it
            self._worker.log_event(self.topic, text)


def _light_state(ident: Any) -> dict[str, Any]:
    """What the caller's :class:`~.identify.Identifier` needs of rank 0's: its fitted state,
    with the candidates' columns (and sample-length extras) left on the rank."""
    import copy

    cands = {}
    for key, c in ident.candidates_.items():
        d = copy.copy(c)
        d.__dict__.pop("_fac", None)
        d.__dict__.pop("Xc", None)
        d.__dict__["extra"] = {k: v for k, v in c.extra.items() if k not in _RUN_LENGTH}
        cands[key] = d
    keep = ("base_robot_", "ratios_", "noise_floor_", "_fl", "_fl_held", "w_", "_counts",
            "added_", "fit_", "rungs_", "ranking_", "initial_ranking_", "stop_reason_",
            "cur_robot_", "_slices", "_p")
    out = {k: getattr(ident, k) for k in keep if hasattr(ident, k)}
    out["ratio_added_"] = [(k, cands.get(k, c)) for k, c in getattr(ident, "ratio_added_", [])]
    out["candidates_"] = cands
    return out


def _rank_main(rank: int, src: Any, role: str, label: str, robot: Any, cm: ChannelMap,
               kw: dict[str, Any], held_out: float, n_val: int, spec: Any,
               options: dict[str, Any], ladder: bool, comm: Any,
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """One rank: prepare its run, fit (and climb the ladder) in lockstep with the others;
    returns its run's fitting-grid samples and predictions (rank 0: the fitted state too)."""
    from ..selection.identify import Identifier

    try:
        run, rec = _prepare_rank(rank, src, role, label, robot, cm, kw, held_out, n_val, comm)
        if progress is not None:
            src_ = rec["source"]
            src_ = next(iter(src_.values()), None) if isinstance(src_, dict) else src_
            name = f" ({Path(str(src_)).name})" if isinstance(src_, (str, Path)) else ""
            sp = spill_words(run.meta)
            progress(f"{label}{name}: prepared ({rec['raw_samples']} samples, "
                     f"{run.fit_index.size} on its fitting grid)" + (f"; {sp}" if sp else ""))
        ident = Identifier(spec, comm=comm, **options)
        prog = progress if rank == 0 else None
        with watched(ident, prog, f"{label}: "):
            ident.fit(run)
        if ladder:
            with watched(ident, prog, f"{label}: ", rungs=True):
                ident.ladder()
        fi = run.fit_index
        theta = run.theta_meas
        out = {"rec": rec, "t": run.t[fi], "phi": take(run, run.phi, fi),
               "dphi": take(run, run.dphi, fi), "ddphi": take(run, run.ddphi, fi),
               "tau": run.tau_fit,
               "theta": None if theta.strides == (0, 0) else take(run, theta, fi),
               "base": ident._base_fit, "pred": ident.predict(), "train": run.train,
               "held": run.held, "fl_rows": ident._fl_rows, "white_step": run.white_step,
               "meta": run.meta if rank == 0 else None}
        # what each added effect changes, per channel (RMS over every run's fitting grid)
        eff = {}
        for fe in ident.fitted_effects():
            if fe["key"] in ident._slices:
                c = ident._columns_times([fe["key"]], fe["theta"])
                eff[fe["key"]] = np.sum(c**2, axis=0)
        eff = comm.allreduce("effects", eff)
        if rank == 0:
            out["state"] = _light_state(ident)
            n = max(ident._counts["all"], 1)
            out["effect_rms"] = {k: np.sqrt(v / n) for k, v in eff.items()}
            if isinstance(progress, _Publisher):
                progress(_DONE)   # the caller waits for this last line
        return out
    except BaseException as e:
        comm.abort(f"{type(e).__name__}: {e}")
        raise


def _task(ranks: list[tuple[Any, ...]], robot: Any, cm: ChannelMap, kw: dict[str, Any],
          held_out: float, n_val: int, spec: Any, options: dict[str, Any], ladder: bool,
          comms: list[Any], progress: Any = None) -> list[dict[str, Any]]:
    """The ranks ``ranks`` ((rank, source, role, label)) in threads of this process, with one
    BLAS thread each (the ranks' linear algebra is small and they run side by side: BLAS
    threads of their own made the 3-run UR5 ladder 3.5 times slower)."""
    from threadpoolctl import threadpool_limits

    if isinstance(progress, _Publisher):
        progress = progress.bind()
    _import_first()
    with threadpool_limits(limits=1, user_api="blas"):
        return _threads(ranks, robot, cm, kw, held_out, n_val, spec, options, ladder, comms,
                        progress)


#: What the ranks import lazily, imported before they start: modules imported for the first
#: time by several threads at once can meet half-initialized (in a fresh Dask worker, one
#: rank of four failed with "cannot import name 'PytestTester' from partially initialized
#: module 'scipy._lib._testutils'", another with KeyError: 'scipy').
_RANK_IMPORTS = ("scipy.interpolate", "scipy.linalg", "scipy.ndimage", "scipy.optimize",
                 "scipy.signal", "scipy.sparse.linalg", "scipy.special", "scipy.stats")


def _import_first() -> None:
    import importlib

    for name in _RANK_IMPORTS:
        importlib.import_module(name)


def _threads(ranks: list[tuple[Any, ...]], robot: Any, cm: ChannelMap, kw: dict[str, Any],
             held_out: float, n_val: int, spec: Any, options: dict[str, Any], ladder: bool,
             comms: list[Any], progress: Any = None) -> list[dict[str, Any]]:
    from concurrent.futures import ThreadPoolExecutor

    if len(ranks) == 1:
        r, src, role, label = ranks[0]
        return [_rank_main(r, src, role, label, robot, cm, kw, held_out, n_val, spec,
                           options, ladder, comms[0], progress)]
    import contextvars

    with ThreadPoolExecutor(len(ranks)) as ex:   # each thread in a copy of this context
        futs = [ex.submit(contextvars.copy_context().run, _rank_main, r, src, role, label,
                          robot, cm, kw, held_out, n_val, spec, options, ladder, c, progress)
                for (r, src, role, label), c in zip(ranks, comms)]
        _raise_cause([f.exception() for f in futs])
        return [f.result() for f in futs]


def _raise_cause(errors: list[BaseException | None]) -> None:
    """Raise the error of the rank that failed first-hand, not the others' stop
    (:class:`~.comm.LockstepError` naming it), if any rank failed."""
    from ..selection.comm import LockstepError

    errs = [e for e in errors if e is not None]
    if errs:
        raise next((e for e in errs if not isinstance(e, LockstepError)), errs[0])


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


def sources(runs: Sequence[Any] | Any, robot: Any, *, validation: Sequence[Any] | Any = (),
            held_out: float | None = 0.3, kinematic: Any = (),
            prepare_kw: dict[str, Any] | None = None, who: str = "fit_shards") -> Sources:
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

    def listed(x: Any) -> list[Any]:   # one run, as prepare takes it, or several
        return [x] if isinstance(x, _meas.Measurement) or callable(x) else list(x)

    runs, vals = listed(runs), listed(validation)
    if not runs:
        raise ValueError(f"{who}: no run given (expected one or more runs of the robot)")
    if not vals and (held_out is None or not 0.0 < float(held_out) < 1.0):
        raise ValueError(f"held_out = {held_out!r}; expected a fraction in (0, 1) of every run "
                         "held out at its end (or validation runs)")
    for what, xs in (("runs", runs), ("validation", vals)):
        bad = [type(x).__name__ for x in xs
               if not (isinstance(x, _meas.Measurement) or callable(x))]
        if bad:
            raise TypeError(f"{who}: {what} must be Measurement objects or callables "
                            f"that read one (functools.partial(read_measurement, path) reads "
                            f"a file where its run is prepared), got {bad}")
    rob = robot.robot if isinstance(robot, ModelSpec) else robot
    if not isinstance(rob, PFVARobot):
        raise TypeError(f"{who}: robot must be a PFVARobot or ModelSpec, got "
                        f"{type(robot).__name__}")
    cm = ChannelMap.from_robot(rob, kinematic)
    kw = _prepare_defaults()
    unknown = sorted(set(prepare_kw or {}) - set(kw))
    if unknown:
        raise TypeError(f"{who}: unknown preparation option(s) {unknown}; options are "
                        f"{sorted(kw)}")
    kw.update(prepare_kw or {})
    n_fit, n_val = len(runs), len(vals)
    # each run in a box emptied once it is prepared (the caller should not keep the runs
    # either: readers are best, and the raw runs are freed as they are used)
    ranks = [(i, [src], "fit" if i < n_fit else "validation",
              f"run {i + 1} of {n_fit}" if i < n_fit
              else f"validation run {i - n_fit + 1} of {n_val}")
             for i, src in enumerate(runs + vals)]
    del runs[:], vals[:]   # (this function's lists: the runs are in their boxes now)
    return Sources(ranks, rob, robot, cm, kw, n_val,
                   math.nan if n_val else float(held_out))  # type: ignore[arg-type]


def fit_shards(runs: Sequence[Any] | Any, robot: Any, *, validation: Sequence[Any] | Any = (),
               client: Any = None, ladder: bool = False, held_out: float | None = 0.3,
               kinematic: Any = (), options: dict[str, Any] | None = None,
               progress: Callable[[str], None] | None = None, timeout: float = 3600.0,
               **prepare_kw: Any) -> Any:
    """Fit one model to several runs, each run a rank holding its own data (see the module).

    Parameters
    ----------
    runs, validation : Measurement or zero-argument callable, or sequences of them
        The runs fitted together and the runs held out whole; a callable (e.g.
        ``functools.partial(read_measurement, path, column_map=...)``) is called by its rank
        (on a worker with ``client``: the file is read there) and must return a run of its
        own, which the rank empties column by column as it prepares it.
    robot : PFVARobot or ModelSpec
        The model to improve (as :class:`~.identify.Identifier`'s ``robot``).
    client : dask.distributed.Client, optional
        Run the ranks in tasks on its cluster (at most one task per worker thread, several
        ranks per task when there are more runs); without one, in threads here.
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
        Called with each rank's preparation and what rank 0 does (its channels' columns,
        its regressor's time chunks, the ladder's rungs); on a Dask cluster the lines come
        as the workers' events (called on the client's thread).
    timeout : float
        Seconds a rank waits for the others at one exchange before it gives up.
    **prepare_kw
        Options of :func:`~.states.prepare` (``cutoff_hz``, ``degrees_ok``, ``max_gap``, ...).

    Returns
    -------
    Identifier
        Fitted (and laddered), on a :class:`LightRun` of all the runs' fitting grids.

    Raises
    ------
    ValueError
        For fewer than one fitted run, or a bad ``held_out``.
    """
    from ..selection.comm import DaskReducer, thread_group
    from ..selection.identify import Identifier

    src = sources(runs, robot, validation=validation, held_out=held_out, kinematic=kinematic,
                  prepare_kw=prepare_kw, who="fit_shards")
    opts = dict(options or {})
    caller = Identifier(src.spec, comm=None, **opts)   # bad options refused before any work
    ranks, rob, spec, cm, kw, n_val = src.ranks, src.robot, src.spec, src.cmap, src.kw, src.n_val
    held_out, R = src.held_out, len(src.ranks)
    args = (rob, cm, kw, held_out, n_val, spec, opts, bool(ladder))
    if client is None:
        comms = thread_group(R, timeout=timeout)
        res = _task(ranks, *args, comms, progress)
    else:
        slots = max(1, int(sum(client.nthreads().values())))
        ntask = min(R, slots)
        groups = [list(range(R))[i::ntask] for i in range(ntask)]
        with DaskReducer(client, R, timeout=timeout) as red, _listen(client, progress) as pub:
            shared = client.scatter(list(args[:1]) + [args[5]], broadcast=False, hash=False)
            futs = [client.submit(_task, [ranks[r] for r in g], shared[0], cm, kw,
                                  held_out, n_val, shared[1], opts, bool(ladder),
                                  [red.comm(r) for r in g], pub, pure=False)
                    for g in groups]
            from distributed import wait

            wait(futs)
            _raise_cause([f.exception() if f.status == "error" else None for f in futs])
            out = client.gather(futs)
        res = [None] * R
        for g, rs in zip(groups, out):
            for r, x in zip(g, rs):
                res[r] = x
    return _caller_identifier(caller, res, cm, n_val, held_out)


@contextlib.contextmanager
def _listen(client: Any, progress: Callable[[str], None] | None
            ) -> Iterator[_Publisher | None]:
    """The Dask ranks' progress lines handed to ``progress`` while in the block (a topic of
    this call's own); gives the ranks' publisher (None without ``progress``). On leaving
    without an error it waits (up to 10 s) for rank 0's last line, so that no line comes
    after the result."""
    if progress is None:
        yield None
        return
    import threading
    import uuid

    topic = f"pfva-diagnose-{uuid.uuid4().hex}"
    done = threading.Event()

    def handler(event: tuple[float, Any]) -> None:
        if event[1] == _DONE:
            done.set()
        else:
            progress(str(event[1]))

    client.subscribe_topic(topic, handler)
    try:
        yield _Publisher(topic)
        done.wait(10.0)
    finally:
        client.unsubscribe_topic(topic)


def _caller_identifier(ident: Any, res: list[dict[str, Any]], cm: ChannelMap, n_val: int,
              held_out: float) -> Any:
    """The caller's Identifier: rank 0's fitted state on the light run of every rank's grid."""
    first = res[0]
    for k, v in first["state"].items():
        setattr(ident, k, v)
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
        recs.append({"source": rc["source"], "role": rc["role"], "time_shift_s": sh,
                     "samples": rc["samples"], "segment": [off, off + n],
                     "fit_grid": rc["fit_grid"], "cutoff_hz": rc["cutoff_hz"],
                     "noise": rc["noise"]})
        off += n

    def cat(k: str) -> np.ndarray:
        return np.concatenate([x[k] for x in res], axis=0)

    t = np.concatenate([x["t"] + sh for x, sh in zip(res, shifts)])
    train, held = cat("train"), cat("held")
    meta = dict(first["meta"])
    n_fit = len(res) - n_val
    split = {"held_out": None if n_val else float(held_out),
             "t_split": float(t[segs[n_fit - 1][1] - 1]) if n_val else None,
             "runs": recs, "train_samples": int(train.sum()), "held_samples": int(held.sum()),
             "ranks": len(res)}
    if len(res) == 1:   # one run: its split as prepare records it
        split.pop("runs")
        split["t_split"] = split_time(t, held_out)
    if n_val:
        v = res[n_fit]["rec"]
        split.update({"validation": True, "validation_time_shift": shifts[n_fit],
                      "validation_segment": n_fit, "validation_source": v["source"],
                      "validation_fit_grid": v["fit_grid"],
                      "validation_state_estimation": v["state_estimation"],
                      "validation_noise": v["noise"]})
    meta["split"] = split
    thetas = [x["theta"] for x in res]
    N = t.size
    theta = (_no_encoders(N, len(ident.robot.joint_names)) if all(th is None for th in thetas)
             else np.concatenate([np.full((x["t"].size, len(ident.robot.joint_names)), np.nan)
                                  if th is None else th for x, th in zip(res, thetas)]))
    light = LightRun(t, cat("phi"), cat("dphi"), cat("ddphi"), cat("tau"), theta, cm, meta,
                     None, 0, np.arange(N), train, held, int(first["white_step"]), tuple(segs),
                     raw_dt=float(first["rec"]["dt"]),
                     raw_samples=int(sum(x["rec"]["raw_samples"] for x in res)),
                     grid_samples=int(sum(x["rec"]["samples"] for x in res)),
                     span=(float(res[0]["rec"]["t0"]),
                           float(res[-1]["rec"]["t_end"] + shifts[-1] - res[-1]["rec"]["dt"])))
    ident.effect_rms_ = first["effect_rms"]
    ident.run_ = light
    ident._base_fit = cat("base")
    ident._pred_light = cat("pred")
    ident._fl_rows = cat("fl_rows")
    ident._r0 = light.tau_fit - ident._base_fit
    ident._diagnose_baseline(light, ident._base_fit)
    for lst in (ident.ranking_, ident.initial_ranking_):
        for d in lst:
            c = ident.candidates_.get(d["key"])
            if c is not None:
                d["evidence"] = ident._evidence(c)
    return ident
