"""Chunked execution of a grid study: a local process pool, or a Dask cluster, with every
finished chunk written at once and a resumable manifest.

Layout of the output folder::

    DIR/manifest.json              what the study is (fingerprint), its chunks, those done
    DIR/chunks/chunk-00000.parquet one file per finished chunk (written atomically)

A chunk file is the truth: a chunk counts as done when its file exists with the expected
rows (it is written to a unique temporary name in the same folder, then renamed), so a study
killed at any instant resumes without recomputing finished chunks, and without losing or
duplicating rows. The manifest is rewritten (atomically) after each chunk for humans and
progress. Chunks are evaluated where the executor runs them and written by this process,
so a Dask cluster needs no shared file system.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import multiprocessing as mp
import os
import sys
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pandas as pd

from .._atomic import atomic_write
from .objectives import DesignModel, TaskData, evaluate
from .space import DesignSpace

__all__ = ["StudyError", "ChunkContext", "evaluate_chunk", "Executor", "open_executor",
           "run_chunks", "Progress", "fingerprint", "check_output_folder", "chunk_path"]

MANIFEST = "manifest.json"
CHUNKS = "chunks"


class StudyError(ValueError):
    """A study that cannot run: names what is wrong and what to do."""


def fingerprint(definition: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of a study definition."""
    return hashlib.sha256(json.dumps(definition, sort_keys=True, default=str).encode()
                          ).hexdigest()


def _umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m


def check_output_folder(out: str | Path) -> Path:
    """Create ``out`` if needed and prove it can be written; :class:`StudyError` if not."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", dir=out)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise StudyError(f"output folder {str(out)!r} cannot be written ({e.strerror or e}); "
                         "expected a folder this user can create files in (--out)") from None
    return out


# ----------------------------------------------------------------------------- chunks
@dataclass
class ChunkContext:
    """Everything a worker needs to evaluate any chunk (numpy data only, no Pinocchio)."""

    task: TaskData
    model: DesignModel
    space: DesignSpace
    efficiency: str
    chunk_size: int
    columns: tuple[str, ...]
    _basis: Any = field(default=None, repr=False)

    def __getstate__(self) -> dict:
        d = dict(self.__dict__)
        d["_basis"] = None
        return d

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.space.size / self.chunk_size)

    def bounds(self, k: int) -> tuple[int, int]:
        a = k * self.chunk_size
        return a, min(a + self.chunk_size, self.space.size)

    def basis(self):
        if self._basis is None:
            self._basis = self.task.basis(self.efficiency)
        return self._basis


def table(ctx: ChunkContext, ids: np.ndarray, rsf: np.ndarray) -> pd.DataFrame:
    """The result rows of designs ``ids`` with varied-joint ρ ``rsf`` (D, k)."""
    P = ctx.model.params(rsf)
    vals = evaluate(ctx.task, P, efficiency=ctx.efficiency, basis=ctx.basis())
    cols: dict[str, np.ndarray] = {"design": np.asarray(ids, dtype=np.int64)}
    for j, nm in enumerate(ctx.model.joint_names):
        if P.pfva[j]:
            cols[f"rsf.{nm}"] = P.rsf[:, j]
    for c in ctx.columns:
        cols[c] = vals[c]
    return pd.DataFrame(cols)


def evaluate_chunk(ctx: ChunkContext, k: int) -> pd.DataFrame:
    """The result rows of chunk ``k``."""
    a, b = ctx.bounds(k)
    return table(ctx, np.arange(a, b), ctx.space.designs(a, b))


_WORKER_CTX: ChunkContext | None = None


def _init_worker(ctx: ChunkContext) -> None:
    global _WORKER_CTX
    _WORKER_CTX = ctx


def _pool_chunk(k: int) -> tuple[int, pd.DataFrame]:
    assert _WORKER_CTX is not None
    return k, evaluate_chunk(_WORKER_CTX, k)


def _dask_chunk(ctx: ChunkContext, k: int) -> tuple[int, pd.DataFrame]:
    return k, evaluate_chunk(ctx, k)


# ----------------------------------------------------------------------------- executors
class Executor:
    """Where chunks run: ``"serial"`` (this process), ``"pool"`` (local processes) or
    ``"dask"`` (a :class:`dask.distributed.Client`)."""

    def __init__(self, kind: str, workers: int = 1, client: Any = None, cluster: Any = None,
                 address: str | None = None) -> None:
        self.kind, self.workers, self.client, self.cluster = kind, workers, client, cluster
        self.address = address

    def describe(self) -> str:
        if self.kind == "dask":
            return f"dask {self.address} ({self.workers} workers)"
        return f"{self.kind} ({self.workers} worker{'s' if self.workers != 1 else ''})"

    def map(self, ctx: ChunkContext, todo: Iterable[int]) -> Iterable[tuple[int, pd.DataFrame]]:
        """Evaluate chunks ``todo``, yielding (k, rows) as each finishes."""
        todo = list(todo)
        if not todo:
            return
        if self.kind == "serial" or (self.kind == "pool" and (self.workers <= 1
                                                              or len(todo) == 1)):
            for k in todo:
                yield k, evaluate_chunk(ctx, k)
        elif self.kind == "pool":
            method = "fork" if "fork" in mp.get_all_start_methods() else None
            with cf.ProcessPoolExecutor(max_workers=min(self.workers, len(todo)),
                                        mp_context=mp.get_context(method),
                                        initializer=_init_worker, initargs=(ctx,)) as ex:
                futs = {ex.submit(_pool_chunk, k) for k in todo}
                while futs:            # done futures are dropped: no results pile up
                    done, futs = cf.wait(futs, return_when=cf.FIRST_COMPLETED)
                    for f in done:
                        yield f.result()
        else:
            from dask.distributed import as_completed

            c = self.client
            ctx_f = c.scatter(ctx, broadcast=True, hash=False)
            ac = as_completed([c.submit(_dask_chunk, ctx_f, k, pure=False) for k in todo])
            for f in ac:
                r = f.result()
                f.release()            # the worker forgets the chunk once it is here
                yield r

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def open_executor(scheduler: str | None = None, *, workers: int | None = None,
                  timeout: float = 10.0) -> Executor:
    """Connect to where chunks will run; errors before any work if that is impossible.

    Parameters
    ----------
    scheduler : None, ``"serial"``, ``"local:N"`` or a Dask address (``tcp://host:8786``)
        ``None``: a local process pool of ``workers`` processes (default: the CPU count);
        ``"local:N"``: a :class:`dask.distributed.LocalCluster` with N worker processes.
    timeout : seconds to wait for a Dask scheduler
    """
    if scheduler is None or scheduler == "serial":
        w = int(workers) if workers else (os.cpu_count() or 1)
        if w < 1:
            raise StudyError(f"workers = {workers!r}; expected a positive integer")
        return Executor("serial" if scheduler == "serial" else "pool", w)
    from .._dask import connect

    client, cluster = connect(scheduler, timeout=timeout, error=StudyError, missing=StudyError,
                              hint=", or omit --scheduler for a local process pool")
    if cluster is not None:   # local:N
        return Executor("dask", len(cluster.workers), client, cluster, address=scheduler)
    nw = len(client.scheduler_info().get("workers", {}))
    return Executor("dask", nw, client, address=scheduler)


# ----------------------------------------------------------------------------- progress
class Progress:
    """A text progress bar on ``stream``: chunks done and time left. On a terminal it
    redraws one line; otherwise it prints a line at most every ``every`` seconds."""

    def __init__(self, total: int, done: int = 0, *, stream: TextIO | None = None,
                 enabled: bool = True, every: float = 2.0, label: str = "study",
                 unit: str = "chunks") -> None:
        self.total, self.done0, self.done = total, done, done
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every, self.label, self.unit = every, label, unit
        self.t0 = time.perf_counter()
        self._last = -math.inf

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        new = self.done - self.done0
        left = (self.total - self.done) * el / new if new else float("nan")
        w = 24
        fill = int(round(w * self.done / self.total)) if self.total else w
        eta = f"~{left:.1f} s left" if math.isfinite(left) else "time left unknown"
        return (f"{self.label}: [{'#' * fill}{'.' * (w - fill)}] {self.done}/{self.total} "
                f"{self.unit}, {el:.1f} s, {eta}")

    def update(self, k: int = 1) -> None:
        self.done += k
        if not self.enabled:
            return
        now = time.perf_counter()
        final = self.done >= self.total
        if self.tty:
            self.stream.write("\r" + self.line() + ("\n" if final else ""))
            self.stream.flush()
        elif final or now - self._last >= self.every:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last = now


# ----------------------------------------------------------------------------- the run
def chunk_path(out: Path, k: int) -> Path:
    return out / CHUNKS / f"chunk-{k:05d}.parquet"


def _chunk_done(path: Path, rows: int) -> bool:
    if not path.is_file():
        return False
    try:
        import pyarrow.parquet as pq

        return pq.ParquetFile(path).metadata.num_rows == rows
    except Exception:
        return False


def run_chunks(ctx: ChunkContext, out: Path, definition: dict[str, Any], executor: Executor, *,
               resume: bool = False, progress: bool = True,
               stream: TextIO | None = None) -> dict[str, Any]:
    """Evaluate every chunk not yet on disk, write each as it finishes (its file,
    :func:`chunk_path`, is the truth), and return run statistics."""
    out = Path(out)
    fp = fingerprint(definition)
    man_path = out / MANIFEST
    if man_path.exists():
        try:
            old = json.loads(man_path.read_text())
        except (OSError, ValueError) as e:
            raise StudyError(f"{str(man_path)!r} cannot be read ({e}); remove it or choose "
                             "another --out") from None
        if not resume:
            raise StudyError(f"{str(out)!r} already holds a study ({MANIFEST}); pass --resume "
                             "to continue it, or choose an empty --out folder")
        if old.get("fingerprint") != fp:
            raise StudyError(f"the study in {str(out)!r} is a different one (robot, task, "
                             "design space, catalog or options differ); --resume needs the "
                             "same command, or choose another --out folder")
    (out / CHUNKS).mkdir(exist_ok=True)
    for stale in (out / CHUNKS).glob(".chunk-*.tmp"):
        stale.unlink()
    n = ctx.n_chunks
    done = [k for k in range(n) if _chunk_done(chunk_path(out, k),
                                               ctx.bounds(k)[1] - ctx.bounds(k)[0])]
    manifest = {"version": 1, "fingerprint": fp, "definition": definition, "chunks": n,
                "chunk_size": ctx.chunk_size, "designs": ctx.space.size, "done": done}
    atomic_write(man_path, json.dumps(manifest, indent=1, default=str))
    todo = [k for k in range(n) if k not in set(done)]
    bar = Progress(n, len(done), stream=stream, enabled=progress)
    t0 = time.perf_counter()
    computed = []
    for k, df in executor.map(ctx, todo):
        atomic_write(chunk_path(out, k), lambda p, df=df: df.to_parquet(p, index=False))
        computed.append(k)
        manifest["done"] = sorted(set(manifest["done"]) | {k})
        atomic_write(man_path, json.dumps(manifest, indent=1, default=str))
        bar.update()
    compute_s = time.perf_counter() - t0
    return {"chunks": n, "chunks_resumed": len(done), "chunks_computed": computed,
            "compute_s": compute_s, "executor": executor.describe()}
