"""Dask connections for the stages that spread work over a cluster (design studies, the
diagnosis of many runs): one reading of ``--scheduler`` and one way to connect. Like
:mod:`pfva_dyn._atomic` it sits below the stages, so that ``studies`` and ``diagnose``, which
do not import each other, share it.
"""

from __future__ import annotations

from typing import Any

__all__ = ["check_scheduler", "connect"]


def check_scheduler(scheduler: str, error: type[Exception] = ValueError) -> int | None:
    """Check a ``--scheduler`` value without connecting: the N of ``local:N``, or None for a
    scheduler address (``tcp://host:8786``); ``error`` names the value and what was expected."""
    if scheduler.startswith("local:"):
        try:
            nw = int(scheduler.split(":", 1)[1])
        except ValueError:
            nw = 0
        if nw < 1:
            raise error(f"--scheduler {scheduler!r}; expected local:N with N a positive "
                        "integer, or a scheduler address like tcp://host:8786")
        return nw
    if "://" not in scheduler:
        raise error(f"--scheduler {scheduler!r}; expected local:N or a Dask scheduler "
                    "address like tcp://host:8786")
    return None


def connect(scheduler: str, *, timeout: float = 10.0, error: type[Exception] = ValueError,
            missing: type[Exception] = ImportError, hint: str = "") -> tuple[Any, Any]:
    """A :class:`dask.distributed.Client` for ``scheduler``, and the cluster it started.

    Parameters
    ----------
    scheduler : str
        ``local:N`` (a :class:`~dask.distributed.LocalCluster` of N single-threaded worker
        processes, started here) or a scheduler address such as ``tcp://host:8786``.
    timeout : float
        Seconds to wait for a scheduler at an address.
    error : exception class
        Raised, in one line naming the value and what was expected, for a malformed
        ``scheduler`` or one that cannot be reached.
    missing : exception class
        Raised, in one line naming ``pip install 'dask[distributed]'``, without dask.
    hint : str
        Appended to the "cannot reach" message (other ways to run).

    Returns
    -------
    (client, cluster)
        ``cluster`` is the LocalCluster started for ``local:N`` (close it after the client),
        else None.
    """
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as e:
        raise missing(f"--scheduler {scheduler!r} needs dask.distributed ({e}); "
                      "pip install 'dask[distributed]'") from None
    nw = check_scheduler(scheduler, error)
    if nw is not None:
        cluster = LocalCluster(n_workers=nw, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout=timeout), None
    except (OSError, TimeoutError) as e:
        raise error(f"cannot reach the Dask scheduler at {scheduler!r} within {timeout:g} s "
                    f"({type(e).__name__}: {e}); start one with `dask scheduler` (and "
                    f"workers), or use --scheduler local:N{hint}") from None
