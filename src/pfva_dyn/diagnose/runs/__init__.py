"""Several runs of one robot fitted as one model: where the runs come from and where they live.

* :mod:`.sources`: ``--data`` arguments to one file per run (:func:`run_files`, folders of
  runs), what each run logs (:func:`runs_logging`), :func:`prepare_runs` (the runs prepared
  where a Dask client sends them), the Dask client of ``--scheduler`` (:func:`dask_client`);
* :mod:`.placed`: each run read and prepared where it will live (:func:`place_runs`: in this
  process, or as a Dask future on the worker that read it);
* :mod:`.shards`: :func:`fit_shards`, several runs diagnosed where they live: one
  :class:`~.selection.Identifier` driving reductions of the runs' states.
"""

from .shards import LightRun, fit_shards, watched
from .sources import (
    RUN_SUFFIXES,
    close_client,
    dask_client,
    fit_and_validation_files,
    prepare_runs,
    run_columns,
    run_files,
    runs_logging,
)

__all__ = [
    "prepare_runs",
    "run_files",
    "fit_and_validation_files",
    "run_columns",
    "runs_logging",
    "dask_client",
    "close_client",
    "RUN_SUFFIXES",
    "fit_shards",
    "LightRun",
    "watched",
]
