"""RSF distribution studies: a robot, a task and a design space, evaluated on objectives.

>>> from pfva_dyn.model import arm3r
>>> from pfva_dyn.studies import Study, DesignSpace
>>> robot = arm3r.robot(3)
>>> study = Study(robot, "finishing", DesignSpace.grid([1, 24.3, 255.4], robot.joint_names))
>>> res = study.run("out/study")            # results.parquet, summary.json, chunks/
>>> res.table.loc[res.best("fa_share"), "rsf.joint1"]   # 255.4

:meth:`Study.run` validates everything first (joints, catalog ranges, design torques, the
output folder, the scheduler), then computes the task's joint-space signals once, then
evaluates the designs in chunks (:mod:`.runner`). :meth:`Study.evaluate` evaluates designs in
this process and returns the table directly.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._atomic import atomic_write
from .._validate import count, real
from ..dynamics import EFFICIENCY_MODELS, InputTorques
from ..model import PFVARobot
from .catalog import Catalog, default_catalog
from .constraints import Constraint, check_constraints, parse_constraints
from .finish import Finisher
from .objectives import (
    OBJECTIVES,
    DesignModel,
    TaskData,
    design_torques,
    objective_info,
    objective_names,
)
from .runner import (
    ChunkContext,
    Progress,
    StudyError,
    check_output_folder,
    chunk_path,
    open_executor,
    run_chunks,
    table,
)
from .space import DesignSpace
from .taskdata import (
    TASK_KINDS,
    check_finishing_robot,
    file_task_data,
    finishing_task_data,
    fourier_task_data,
    mass_matrices,
)
from .tasks import FinishingTask

__all__ = ["Study", "StudyResult", "DEFAULT_PARETO", "FLAGS", "load_result", "load_design",
           "study_from_folder", "design_label", "design_rsf_of"]

# The objectives the Pareto flag and the optimizer use by default: the backdriveability the
# FA buys, what it costs in FA size, how much the two inputs fight, and the losses.
DEFAULT_PARETO = ("fa_share", "peak_torque_fa", "coupling_max", "efficiency_mean")
FLAGS = ("feasible", "binding", "margin", "pareto")
"""The columns a study adds to the objectives (``binding``, ``margin`` with constraints)."""


class StudyResult:
    """The outcome of a study.

    Attributes
    ----------
    table : DataFrame, one row per design: ``design``, ``rsf.<joint>``, every objective,
        ``feasible`` (and ``binding``, ``margin`` with constraints), ``pareto``. A study
        written to a folder reads it from ``results.parquet`` when first asked for.
    summary : dict (the content of ``summary.json``)
    out : output folder or None
    """

    def __init__(self, table: pd.DataFrame | None, summary: dict[str, Any],
                 out: Path | None = None) -> None:
        self._table, self.summary, self.out = table, summary, out

    @property
    def table(self) -> pd.DataFrame:
        if self._table is None:
            if self.out is None:
                raise ValueError("this study result holds no table and no folder")
            self._table = pd.read_parquet(Path(self.out) / "results.parquet")
        return self._table

    def columns(self, names: Sequence[str]) -> pd.DataFrame:
        """Only the columns ``names`` of the table (read from the folder alone if the
        whole table is not in memory: a million designs need not be loaded)."""
        if self._table is None and self.out is not None:
            return pd.read_parquet(Path(self.out) / "results.parquet", columns=list(names))
        return self.table[list(names)]

    def best(self, objective: str) -> int:
        """Row index of the best (feasible) design under ``objective``."""
        return int(self.summary["best"][objective]["row"])

    @property
    def pareto(self) -> pd.DataFrame:
        """The Pareto-optimal rows."""
        return self.table[self.table["pareto"]]


def load_result(out: str | Path) -> StudyResult:
    """A finished study folder (``summary.json``; ``results.parquet`` is read when its
    ``table`` is first asked for, or only some :meth:`StudyResult.columns`)."""
    out = Path(out)
    for f in ("summary.json", "results.parquet"):
        if not (out / f).is_file():
            raise FileNotFoundError(f"{str(out / f)!r} not found; expected a finished study "
                                    "folder (pfva study rsf --out DIR; --resume a killed one)")
    return StudyResult(None, json.loads((out / "summary.json").read_text()), out)


def load_design(out: str | Path, k: int, robot: PFVARobot) -> PFVARobot:
    """``robot`` with the exact drive of design ``k`` of a study folder (its ``design``
    value, else its row): the varied joints get their ρ and, for a catalog study, the
    catalog's actuators for the study's design torques; the other joints keep ``robot``'s
    spec (give the study's robot). A results table without a ``pfva study`` summary (no
    design space recorded) changes only ρ (:meth:`PFVARobot.with_rsf`)."""
    import pyarrow.parquet as pq

    out = Path(out)
    names = pq.ParquetFile(out / "results.parquet").schema_arrow.names
    tab = pd.read_parquet(out / "results.parquet", columns=[
        c for c in names if c == "design" or c.startswith("rsf.")])   # not the whole table
    sp = out / "summary.json"
    s = json.loads(sp.read_text()) if sp.is_file() else {}
    ids = tab["design"].to_numpy() if "design" in tab else np.arange(len(tab))
    hit = np.flatnonzero(ids == k)
    if not len(hit):
        raise ValueError(f"design {k} is not in {str(out)!r} (designs "
                         f"{int(ids.min())}..{int(ids.max())})")
    row = tab.iloc[int(hit[0])]
    if not isinstance(s, dict) or "space" not in s or "design_torque" not in s:
        pf = [robot.joint_names[j] for j in robot.transmission.pfva_joint]
        return robot.with_rsf({c[4:]: float(row[c]) for c in tab.columns
                               if c.startswith("rsf.") and c[4:] in pf})
    joints = list(s["space"]["joints"])
    unknown = [j for j in joints if j not in robot.joint_names]
    if unknown:
        raise ValueError(f"{str(out)!r} varies joint(s) {unknown} that robot {robot.name!r} "
                         f"does not have; give the study's robot (the study ran on "
                         f"{s.get('robot')!r}; pfva view --robot URDF)")
    pts = s.get("catalog_points", "keep")
    cat = None if pts == "keep" else Catalog.from_fingerprint(pts, name=str(s.get("catalog")))
    model = DesignModel(robot.transmission, joints, np.asarray(s["design_torque"], float), cat,
                        bool(s.get("extrapolate", False)))
    rsf = np.array([float(row[f"rsf.{j}"]) for j in joints])
    return robot.with_transmission(model.transmission(rsf))


def design_label(k: int, rsf: dict[str, float] | Sequence[float]) -> str:
    """``"design 13 (ρ 24.3/24.3/24.3)"``: a design's number and its ρ per joint (the
    table's ``rsf.<joint>`` values, base to tip), as every figure, page and CLI line names
    it."""
    vals = list(rsf.values()) if isinstance(rsf, dict) else list(rsf)
    return f"design {int(k)} (ρ {'/'.join(f'{float(v):g}' for v in vals)})"


def design_rsf_of(out: str | Path, k: int) -> dict[str, float]:
    """``{joint: ρ}`` of design ``k`` of a study folder (its ``design`` value)."""
    import pyarrow.parquet as pq

    out = Path(out)
    pf = pq.ParquetFile(out / "results.parquet")
    cols = [c for c in pf.schema_arrow.names if c == "design" or c.startswith("rsf.")]
    tab = pd.read_parquet(out / "results.parquet", columns=cols,
                          filters=[("design", "==", int(k))])
    if not len(tab):
        ids = pd.read_parquet(out / "results.parquet", columns=["design"])["design"]
        raise ValueError(f"design {k} is not in {str(out)!r} (designs "
                         f"{int(ids.min())}..{int(ids.max())})")
    return {c[4:]: float(tab[c].iloc[0]) for c in cols if c.startswith("rsf.")}


def study_from_folder(out: str | Path, robot: PFVARobot) -> Study:
    """The :class:`Study` a ``pfva study rsf`` folder was made by, rebuilt on ``robot``
    (the study's robot): task, design space, catalog, efficiency, design torques,
    objectives and constraints from ``summary.json``. Its :meth:`Study.torques` then give
    any design's partitioned input torques."""
    out = Path(out)
    p = out / "summary.json"
    if not p.is_file():
        raise FileNotFoundError(f"{str(p)!r} not found; expected a folder written by "
                                "pfva study rsf")
    s = json.loads(p.read_text())
    o = s.get("options")
    if not isinstance(o, dict) or o.get("task") is None:
        raise ValueError(f"{str(p)!r} records no task options (a study run from Python on "
                         "its own TaskData, or by an older pfva-dyn); rebuild the Study in "
                         "Python")
    sp = s["space"]
    space = DesignSpace(tuple(sp["joints"]),
                        values=None if sp["values"] is None else tuple(map(tuple, sp["values"])),
                        bounds=None if sp["bounds"] is None else tuple(map(tuple, sp["bounds"])))
    pts = s.get("catalog_points", "keep")
    cat = "keep" if pts == "keep" else Catalog.from_fingerprint(pts, name=str(s.get("catalog")))
    return Study(robot, o["task"], space, catalog=cat, efficiency=s["efficiency"],
                 samples=o["samples"], duration=o["duration"], seed=o["seed"],
                 design_torque=o["design_torque"], extrapolate=bool(s["extrapolate"]),
                 pareto=tuple(s["pareto_objectives"]),
                 constraints=tuple(s.get("constraints", ())))


@dataclass
class Study:
    """A design study.

    Parameters
    ----------
    robot : PFVARobot
        The arm; its transmission gives the joints held fixed.
    task : "finishing", "fourier", a measurement file path, or a :class:`TaskData`
    space : DesignSpace
    catalog : Catalog, "default", "keep" or a path
        Catalog actuators on the varied joints (default: :func:`default_catalog`);
        ``"keep"`` changes only ρ and keeps each joint's own actuators.
    efficiency : {"dissertation", "power_flow", "lossless"}
    samples : samples of the task: a Fourier task (default 5000), the finishing task (default
        5011, dt = 0.01 s) or a file (resampled; default its own)
    duration, seed : of a Fourier task [s]
    design_torque : (n,) joint design torques [N·m]; default the URDF effort limits
    extrapolate : allow catalog queries outside its ranges
    pareto : objectives of the ``pareto`` flag (and of the optimizer)
    chunk_size : designs per chunk (default: about 16 chunks, 64 to 4096 designs each)
    constraints : limits on objective columns, :class:`~.constraints.Constraint` or
        ``"OBJ<=V"`` / ``"OBJ>=V"`` strings (``V`` a number, or ``rated`` for peak input
        torques); the ``pareto`` flag and ``best`` are then among the feasible designs.
        They do not enter the resume fingerprint: a finished study can be resumed with
        other constraints and only its flags are recomputed.
    """

    robot: PFVARobot
    task: str | Path | TaskData
    space: DesignSpace
    catalog: Catalog | str | Path | None = "default"
    efficiency: str = "dissertation"
    samples: int | None = None
    duration: float = 20.0
    seed: int = 0
    design_torque: Sequence[float] | None = None
    extrapolate: bool = False
    pareto: Sequence[str] = DEFAULT_PARETO
    chunk_size: int | None = None
    constraints: Sequence[Constraint | str] = ()
    _task_data: TaskData | None = field(default=None, repr=False)
    _model: DesignModel | None = field(default=None, repr=False)
    _ctx: ChunkContext | None = field(default=None, repr=False)
    _M: np.ndarray | None = field(default=None, repr=False)

    # ---------------------------------------------------------------- validation
    def __post_init__(self) -> None:
        if self.efficiency not in EFFICIENCY_MODELS:
            raise StudyError(f"efficiency = {self.efficiency!r}; expected one of "
                             f"{EFFICIENCY_MODELS}")
        if isinstance(self.catalog, (str, Path)) and str(self.catalog) not in ("default",
                                                                               "keep"):
            self.catalog = Catalog.from_file(self.catalog)
        elif self.catalog == "default" or self.catalog is None:
            self.catalog = default_catalog()
        self.space.validate(self.robot.joint_names)
        if isinstance(self.task, TaskData):
            self._task_data = self.task
        elif str(self.task) == "finishing":
            check_finishing_robot(self.robot)
        elif isinstance(self.task, Path) or str(self.task) not in TASK_KINDS:
            p = Path(self.task)
            if not p.is_file():
                raise StudyError(f"task {str(self.task)!r} is neither one of {TASK_KINDS} nor "
                                 "a trajectory file in the measurement format")
        # checked, not replaced: the resume fingerprint keeps the values as given
        real("Study", "duration", self.duration, positive=True, error=StudyError)
        if self.chunk_size is not None:
            count("Study", "chunk_size", self.chunk_size, error=StudyError)
        if self.samples is not None and int(self.samples) < 3:
            raise StudyError(f"samples = {self.samples!r}; expected an integer >= 3")
        if self.design_torque is not None:
            d = np.asarray(self.design_torque, dtype=float).ravel()
            if d.shape != (self.robot.n,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
                raise StudyError(f"design_torque = {d.tolist()}; expected {self.robot.n} "
                                 f"positive numbers [N m], one per joint "
                                 f"{list(self.robot.joint_names)}")
        names = objective_names(self.robot.joint_names)
        bad = [p for p in self.pareto if p not in names]
        if bad or not self.pareto:
            raise StudyError(f"pareto objectives {bad or list(self.pareto)} unknown or empty; "
                             f"expected names from {list(OBJECTIVES)} or <objective>.<joint>")
        try:
            self.constraints = parse_constraints(constraints=self.constraints)
            check_constraints(self.constraints, ["design", *[f"rsf.{j}" for j in
                                                             self.space.joints], *names])
        except ValueError as e:
            raise StudyError(str(e)) from None
        if self.robot.effects:
            raise StudyError(f"robot {self.robot.name!r} carries effects "
                             f"{[type(e).__name__ for e in self.robot.effects]}; design studies "
                             "model the transmission only (friction and efficiencies come from "
                             "the spec or the catalog)")
        self._check_catalog()

    def _design_torque_guess(self) -> np.ndarray | None:
        """τ_D if known before the task is computed (explicit, or finite URDF limits)."""
        if self.design_torque is not None:
            return np.asarray(self.design_torque, dtype=float)
        if self._task_data is not None:
            return self._task_data.design_torque
        lim = np.asarray(self.robot.model.effortLimit, dtype=float)[: self.robot.n]
        return lim if np.all(np.isfinite(lim) & (lim > 0)) else None

    def _check_catalog(self) -> None:
        """ρ and input design torques of every value inside the catalog (before any work)."""
        if not isinstance(self.catalog, Catalog):
            return
        tD = self._design_torque_guess()
        idx = [self.robot.joint_names.index(j) for j in self.space.joints]
        vals = self.space.values if self.space.is_grid else self.space.bounds
        for c, j in enumerate(self.space.joints):
            for v in vals[c]:
                self.catalog.check(np.array([[v]]),
                                   None if tD is None else np.array([[tD[idx[c]]]]),
                                   joints=[j], extrapolate=self.extrapolate)

    # ---------------------------------------------------------------- pieces
    def task_data(self) -> TaskData:
        """The task's joint-space signals (computed once, with Pinocchio)."""
        if self._task_data is None:
            kind = str(self.task)
            if kind == "finishing":
                task = None
                if self.samples is not None:        # the same task on another time grid
                    base = FinishingTask()
                    task = FinishingTask(dt=base.duration / (int(self.samples) - 1))
                td = finishing_task_data(self.robot, task, design_torque=self.design_torque)
            elif kind == "fourier":
                td = fourier_task_data(self.robot, samples=self.samples or 5000,
                                       duration=self.duration, seed=self.seed,
                                       design_torque=self.design_torque)
            else:
                td = file_task_data(self.robot, self.task, samples=self.samples,
                                    design_torque=self.design_torque)
            self._task_data = td
            self._check_catalog()
        return self._task_data

    def model(self) -> DesignModel:
        """The :class:`DesignModel` mapping ρ vectors to drive parameters."""
        if self._model is None:
            cat = None if self.catalog == "keep" else self.catalog
            self._model = DesignModel(self.robot.transmission, self.space.joints,
                                      self.task_data().design_torque, cat, self.extrapolate)
        return self._model

    def columns(self) -> tuple[str, ...]:
        return tuple(objective_names(self.robot.joint_names))

    def definition(self) -> dict[str, Any]:
        """What the study is, JSON-friendly (the resume fingerprint hashes it)."""
        cat = self.catalog
        tr = self.robot.transmission
        if isinstance(self.task, TaskData):
            task = {"data": hashlib.sha256(b"".join(
                np.ascontiguousarray(a).tobytes() for a in (
                    self.task.t, self.task.theta, self.task.dtheta, self.task.ddtheta,
                    self.task.tau_load, self.task.response, self.task.design_torque))
            ).hexdigest()}
        elif str(self.task) in TASK_KINDS:
            task = str(self.task)
        else:
            p = Path(self.task)
            task = {"file": str(p.resolve()),
                    "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
        return {
            "robot": self.robot.name, "joints": list(self.robot.joint_names),
            "gravity": self.robot.gravity.tolist(),
            "masses": [float(i.mass) for i in self.robot.model.inertias],
            "transmission": {a: np.asarray(getattr(tr, a), float).tolist() for a in (
                "G", "Pi", "eta_forward", "eta_backdrive", "viscous", "coulomb_pos",
                "coulomb_neg", "offset")},
            "task": task,
            "samples": self.samples, "duration": self.duration, "seed": self.seed,
            "space": self.space.as_dict(), "efficiency": self.efficiency,
            "catalog": cat if isinstance(cat, str) else cat.fingerprint(),
            "design_torque": None if self.design_torque is None else list(self.design_torque),
            "extrapolate": self.extrapolate, "chunk_size": self._chunk_size(),
        }

    def _chunk_size(self) -> int:
        if self.chunk_size is not None:
            if int(self.chunk_size) < 1:
                raise StudyError(f"chunk_size = {self.chunk_size!r}; expected >= 1")
            return int(self.chunk_size)
        N = max(self.space.size, 1)
        return int(min(max(-(-N // 16), 64), 4096))

    # ---------------------------------------------------------------- evaluation
    def evaluate(self, rsf: np.ndarray | None = None) -> pd.DataFrame:
        """Objectives of designs ``rsf`` (D, k) (default: the whole grid), in this process."""
        ctx = self._context()
        if rsf is None:
            rsf = self.space.designs()
        rsf = np.atleast_2d(np.asarray(rsf, dtype=float))
        return table(ctx, np.arange(len(rsf)), rsf)

    def torques(self, rsf: Sequence[float]) -> InputTorques:
        """Partitioned input torques (Fig. 8.9) of one design, from the task data."""
        td = self.task_data()
        P = self.model().params(np.asarray(rsf, dtype=float)[None, :])
        if self._M is None:
            self._M = mass_matrices(self.robot, td.theta)
        return design_torques(td, P, self._M, efficiency=self.efficiency)

    def _context(self) -> ChunkContext:
        if self._ctx is None:
            self._ctx = ChunkContext(self.task_data(), self.model(), self.space,
                                     self.efficiency, self._chunk_size(), self.columns())
        return self._ctx

    def _infos(self) -> list[dict[str, str]]:
        unit = self.task_data().response_unit
        return [objective_info(c, unit) for c in self.columns()]

    def finisher(self) -> Finisher:
        """The two-pass flagging of this study's tables (:mod:`.finish`)."""
        return Finisher(self.pareto, self._infos(), self.constraints)

    def summarize(self, tab: pd.DataFrame, *, wall_s: float, chunks: int,
                  extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """Add the ``feasible`` (``binding``, ``margin``) and ``pareto`` columns to ``tab``
        (in memory) and build the summary dict."""
        for c in FLAGS:
            if c in tab:
                del tab[c]
        f = self.finisher()
        f.scan(tab)
        lab = f.label(tab)
        for c in FLAGS:
            if c in lab:
                tab[c] = lab[c].to_numpy()
        return self._summary(f, wall_s=wall_s, chunks=chunks, extra=extra)

    def _summary(self, f: Finisher, *, wall_s: float, chunks: int,
                 extra: dict[str, Any] | None = None) -> dict[str, Any]:
        cat = self.catalog
        td = self.task_data()
        return {
            "designs": int(f.rows),
            "objectives": [{k: i[k] for k in ("name", "unit", "sense")} for i in self._infos()],
            **f.summary(),
            "pareto_objectives": list(self.pareto),
            "wall_s": float(wall_s), "chunks": int(chunks),
            "robot": self.robot.name, "task": td.info | {"name": td.name},
            "space": self.space.as_dict(), "efficiency": self.efficiency,
            "catalog": cat if isinstance(cat, str) else cat.name,
            "catalog_points": cat if isinstance(cat, str) else cat.fingerprint(),
            "extrapolate": self.extrapolate,
            "design_torque": td.design_torque.tolist(),
            "options": self._options(),
            **(extra or {}),
        }

    def _options(self) -> dict[str, Any]:
        """What :func:`study_from_folder` needs to rebuild this study on its robot."""
        task = self.task
        return {"task": None if isinstance(task, TaskData) else str(task),
                "samples": self.samples, "duration": self.duration, "seed": self.seed,
                "design_torque": None if self.design_torque is None
                else [float(x) for x in self.design_torque], "chunk_size": self.chunk_size}

    def run(self, out: str | Path | None = None, *, scheduler: str | None = None,
            workers: int | None = None, resume: bool = False, progress: bool = True,
            timeout: float = 10.0, stream=None) -> StudyResult:
        """Evaluate the whole grid in chunks and write the results.

        Parameters
        ----------
        out : output folder (``results.parquet``, ``summary.json``, ``manifest.json``,
            ``chunks/``); ``None`` evaluates in this process and writes nothing
        scheduler : None (local process pool), "serial", "local:N" or a Dask address
        workers : processes of the local pool (default: the CPU count)
        resume : continue the study already in ``out``
        progress : show progress (stderr) in every phase: task, chunks, Pareto, write
        timeout : seconds to wait for a Dask scheduler

        The summary's ``wall_s`` covers the whole call; ``phases`` gives its parts [s]
        (``executor``: starting and stopping the pool or cluster, ``task``, ``evaluate``,
        ``pareto``, ``write``). With ``out`` the table is not
        held in memory: the Pareto step and the final ``results.parquet`` go chunk by
        chunk (``StudyResult.table`` reads the file when asked).
        """
        t0 = time.perf_counter()
        if workers is not None:
            workers = count("Study.run", "workers", workers, error=StudyError)
        if not self.space.is_grid:
            raise StudyError("a continuous design space is explored by the optimizer: use "
                             "pfva_dyn.studies.optimize (pfva study rsf --range ...)")
        if self.space.size == 0:
            raise StudyError("the design space is empty")
        if out is None:
            tab = self.evaluate()
            summ = self.summarize(tab, wall_s=time.perf_counter() - t0, chunks=1)
            return StudyResult(tab, summ, None)
        created = not Path(out).exists()
        out = check_output_folder(out)
        if not resume and (out / "manifest.json").exists():
            raise StudyError(f"{str(out)!r} already holds a study (manifest.json); pass "
                             "--resume to continue it, or choose an empty --out folder")
        t = time.perf_counter()
        try:
            ex = open_executor(scheduler, workers=workers, timeout=timeout)
        except BaseException:
            if created:                      # leave no trace of a study that never started
                try:
                    out.rmdir()
                except OSError:
                    pass
            raise
        phases: dict[str, float] = {"executor": time.perf_counter() - t}
        try:
            t = time.perf_counter()
            _say(progress, stream, f"study: {self.space.size} designs; computing the task's "
                                   "joint-space signals")
            ctx = self._context()
            phases["task"] = time.perf_counter() - t
            t = time.perf_counter()
            stats = run_chunks(ctx, out, self.definition(), ex, resume=resume,
                               progress=progress, stream=stream)
            phases["evaluate"] = time.perf_counter() - t
        finally:
            t = time.perf_counter()
            ex.close()
            phases["executor"] = phases["executor"] + time.perf_counter() - t
        n = stats["chunks"]
        f = self.finisher()
        t = time.perf_counter()
        bar = Progress(n, stream=stream, enabled=progress, label="pareto")
        for k in range(n):
            f.scan(_read_chunk(ctx, out, k))
            bar.update()
        phases["pareto"] = time.perf_counter() - t
        t = time.perf_counter()
        bar = Progress(n, stream=stream, enabled=progress, label="write")

        def write(tmp: Path) -> None:
            import pyarrow as pa
            import pyarrow.parquet as pq

            writer = None
            try:
                for k in range(n):
                    at = pa.Table.from_pandas(f.label(_read_chunk(ctx, out, k)),
                                              preserve_index=False)
                    if writer is None:
                        writer = pq.ParquetWriter(tmp, at.schema)
                    writer.write_table(at)
                    bar.update()
            finally:
                if writer is not None:
                    writer.close()

        atomic_write(out / "results.parquet", write)
        phases["write"] = time.perf_counter() - t
        summ = self._summary(f, wall_s=time.perf_counter() - t0, chunks=n,
                             extra={"run": stats, "phases": phases})
        atomic_write(out / "summary.json", json.dumps(summ, indent=1))
        return StudyResult(None, summ, out)


def _say(enabled: bool, stream, text: str) -> None:
    if enabled:
        import sys

        print(text, file=stream or sys.stderr, flush=True)


def _read_chunk(ctx: ChunkContext, out: Path, k: int) -> pd.DataFrame:
    """Chunk ``k`` of a study folder, checked to hold exactly its designs."""
    df = pd.read_parquet(chunk_path(out, k))
    a, b = ctx.bounds(k)
    if not np.array_equal(df["design"].to_numpy(), np.arange(a, b)):
        raise StudyError(f"{str(chunk_path(out, k))!r} does not hold designs {a}..{b - 1} "
                         "exactly; remove the folder and rerun")
    return df
