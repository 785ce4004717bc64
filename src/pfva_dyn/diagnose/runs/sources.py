"""Many runs of one robot: read and prepare them on Dask workers, fit one model.

:func:`prepare_runs` is :func:`~.states.prepare` for several runs whose per-run work (reading
the file, resampling, state estimation, filtering, edge trimming) runs where a Dask client
sends it; the results are joined on the caller's side exactly as :func:`~.states.prepare`
joins them (each run its own segment, nothing filtered across a join), so the diagnosis is
the same as a local one, number for number. :func:`run_files` expands ``--data`` arguments
(files, or a folder of runs) into one path per run.

A folder is a *folder of runs* when it is given without a column map: every ``.csv``,
``.parquet`` and ``.pq`` file directly in it is one run, in name order. With a column map a
folder is one measurement (the map's ``files``), as for :func:`pfva_dyn.measure.read_measurement`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..states.preparation import PreparedRun, prepare

__all__ = [
    "prepare_runs",
    "run_files",
    "fit_and_validation_files",
    "run_columns",
    "runs_logging",
    "dask_client",
    "close_client",
    "RUN_SUFFIXES",
]

#: File suffixes of the runs in a folder of runs.
RUN_SUFFIXES = (".csv", ".parquet", ".pq")


def run_files(
    paths: Sequence[str | Path], *, column_map: Any = None, skipped: list[Path] | None = None
) -> list[Path]:
    """One path per run from ``--data``-style arguments.

    A file is one run; a folder without a column map is a folder of runs (its ``.csv``,
    ``.parquet`` and ``.pq`` files in name order); a folder with a column map is one run.
    The other files of a folder of runs are appended to ``skipped`` when it is given (the
    command line names them in a warning).

    Raises
    ------
    FileNotFoundError
        For a path that does not exist, or a folder of runs with no run file.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such file or folder")
        if p.is_dir() and column_map is None:
            inside = sorted(f for f in p.iterdir() if f.is_file())
            files = [f for f in inside if f.suffix.lower() in RUN_SUFFIXES]
            if skipped is not None:  # neither a run nor a run's metadata sidecar
                from ...measure.io import _sidecar_paths

                side = {s for f in files for s in _sidecar_paths(f)}
                skipped += [
                    f for f in inside if f.suffix.lower() not in RUN_SUFFIXES and f not in side
                ]
            if not files:
                raise FileNotFoundError(
                    f"{p}: a folder given without a column map is a folder of runs, but it "
                    f"holds no {'/'.join(RUN_SUFFIXES)} file; give the run files, or --map "
                    "for a folder that is one measurement"
                )
            out += files
        else:
            out.append(p)
    return out


def fit_and_validation_files(
    data: Sequence[str | Path],
    validation: Sequence[str | Path] = (),
    *,
    column_map: Any = None,
    skipped: list[Path] | None = None,
    notes: list[str] | None = None,
) -> tuple[list[Path], list[Path]]:
    """The fitted and the validation runs' files (:func:`run_files` of each), each file once.

    A file of a ``data`` folder that is also a validation run is held out, not fitted (a line
    appended to ``notes`` says so); any other file named twice (in both, or twice in one,
    however its path is spelled) is refused: it would be fitted twice, or fitted and held out.

    Raises
    ------
    ValueError
        Naming the two arguments that are the same file, or when no run is left to fit.
    """

    def expand(paths: Sequence[str | Path]) -> list[tuple[Path, str, bool]]:
        return [
            (f, str(p), f != Path(p))
            for p in paths
            for f in run_files([p], column_map=column_map, skipped=skipped)
        ]

    def once(runs: list[tuple[Path, str, bool]], opt: str) -> dict[Path, str]:
        seen: dict[Path, str] = {}
        for f, arg, in_folder in runs:
            name, r = str(f) if in_folder else arg, f.resolve()
            if r in seen:
                raise ValueError(
                    f"{opt} {seen[r]} and {name} are the same file: each run is given once"
                )
            seen[r] = name
        return seen

    val = expand(validation)
    vals = once(val, "--validate")
    fit: list[tuple[Path, str, bool]] = []
    for f, arg, in_folder in expand(data):
        r = f.resolve()
        if r not in vals:
            fit.append((f, arg, in_folder))
        elif in_folder:
            if notes is not None:
                notes.append(
                    f"{f} of --data {arg} is the --validate run {vals[r]}: held out, not fitted"
                )
        else:
            raise ValueError(
                f"--data {arg} and --validate {vals[r]} are the same file: a run "
                "is fitted or held out, not both"
            )
    once(fit, "--data")
    if data and not fit:
        raise ValueError("--data: every run is also a --validate run; nothing is left to fit")
    return [f for f, _, _ in fit], [f for f, _, _ in val]


def run_columns(path: str | Path) -> list[str]:
    """The column names of a CSV or Parquet run, from its header alone ([] when unreadable)."""
    import csv

    p = Path(path)
    try:
        if p.suffix.lower() in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            return list(pq.read_schema(p).names)
        with open(p, newline="") as f:
            first = next((ln for ln in f if ln.strip() and not ln.startswith("#")), "")
        delim = max(",;\t|", key=first.count)
        return [c.strip() for c in next(csv.reader([first], delimiter=delim))]
    except (OSError, ValueError, ImportError, StopIteration):
        return []


def runs_logging(
    paths: Sequence[str | Path],
    *,
    angles: Sequence[str] = (),
    torques: Sequence[str] = (),
    outputs: Sequence[str] = (),
) -> tuple[dict[str, list[str]], ...]:
    """Which runs (files, by their headers) log the angle of each joint in ``angles``, the
    torque of each joint in ``torques`` (``J.q``/``J.tau``, or both ``J.va.*`` and
    ``J.fa.*``) and the output encoder ``J.q`` of each (PFVA) joint in ``outputs``.

    Returns
    -------
    ({joint: [path]}, {joint: [path]}, {joint: [path]})
        The runs logging each angle, each torque and each output encoder (joints no run logs
        left out).
    """
    found: tuple[dict[str, list[str]], ...] = ({}, {}, {})
    for p in paths:
        cols = set(run_columns(p))
        for out, joints, k in (
            (found[0], angles, "q"),
            (found[1], torques, "tau"),
            (found[2], outputs, ""),
        ):
            for j in joints:
                if f"{j}.{k or 'q'}" in cols or k and {f"{j}.va.{k}", f"{j}.fa.{k}"} <= cols:
                    out.setdefault(j, []).append(str(p))
    return found


def dask_client(scheduler: str, *, timeout: float = 10.0) -> Any:
    """A :class:`dask.distributed.Client` for ``scheduler``: ``local:N`` (a LocalCluster of N
    worker processes, closed with the client by :func:`close_client`) or a scheduler address
    ``tcp://host:8786``.

    Raises
    ------
    ImportError
        One line naming ``pip install 'dask[distributed]'`` when dask is missing.
    ValueError
        For a malformed scheduler or one that cannot be reached.
    """
    from ..._dask import connect

    client, cluster = connect(scheduler, timeout=timeout)
    client._pfva_cluster = cluster  # started here: closed with the client
    return client


def close_client(client: Any) -> None:
    """Close a :func:`dask_client` client, and the LocalCluster it started."""
    cluster = getattr(client, "_pfva_cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()


def _dask_map(client: Any) -> Callable[[Any, list[Any]], list[Any]]:
    def mapper(fn: Any, items: list[Any]) -> list[Any]:
        if not items:
            return []
        # what every item of a call shares (the robot model, the options; with one item, all
        # but its numbers and strings) is scattered once, not put inside every task's graph
        # (the robot would be a graph of tens of MB); a worker that needs it fetches it from
        # its peer. Per call: prepare changes the options between its two calls.
        if all(isinstance(it, tuple) and len(it) == len(items[0]) for it in items):
            shared = {
                i
                for i, x in enumerate(items[0])
                if not isinstance(x, (str, int, float, type(None)))
                and all(it[i] is x for it in items)
            }
            sent = {i: client.scatter(items[0][i], hash=False) for i in shared}
            items = [tuple(sent.get(i, x) for i, x in enumerate(it)) for it in items]
        futs = [client.submit(fn, it, pure=False) for it in items]
        return client.gather(futs)

    return mapper


def prepare_runs(
    runs: Sequence[Any],
    robot: Any,
    *,
    validation: Sequence[Any] = (),
    client: Any = None,
    **kw: Any,
) -> PreparedRun:
    """:func:`~.states.prepare` of several runs, each prepared where ``client`` sends it.

    Parameters
    ----------
    runs, validation : sequences of Measurement or zero-argument callables
        The runs fitted together and the runs held out whole. A callable (e.g.
        ``functools.partial(read_measurement, path, column_map=...)``) is called on the
        worker, so the file is read there.
    robot : PFVARobot
    client : dask.distributed.Client, optional
        Without one, the runs are prepared one after the other here.
    **kw
        Options of :func:`~.states.prepare` (``cutoff_hz``, ``held_out``, ``kinematic``, ...).

    Returns
    -------
    PreparedRun
        The same as :func:`~.states.prepare` on the same runs.
    """
    mapper = None if client is None else _dask_map(client)
    return prepare(list(runs), robot, validation=list(validation) or None, _map=mapper, **kw)
