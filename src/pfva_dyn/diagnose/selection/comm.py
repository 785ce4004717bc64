"""Communicators for ranks that run one identification in lockstep (SPMD, no MPI).

Every rank holds some of the measured runs and runs the same algorithm; wherever the
algorithm needs a global quantity (a Gram matrix sum, a residual sum of squares, a
quantile) it calls :meth:`Comm.allreduce` or :meth:`Comm.allgather`. Two communicators (one
run needs none: :class:`~.stats.LocalRuns`), and :class:`CommRuns`, a rank's runs as
:class:`~.stats.Runs` (transitional, until the runs' states live on the workers):

* :func:`thread_group`, ranks in threads of this process;
* :class:`DaskReducer`, ranks in Dask tasks (any workers, any processes), served by a
  background thread on the driver.

Determinism is the point: ``"sum"`` is the left fold in rank order, ``((x0 + x1) + x2) +
...``, whatever order the ranks arrive in, and both group kinds fold with the same function
(:func:`combine`), so a thread group and a Dask reducer give the same results bit for bit.
Every call carries a per-comm sequence number, its kind, tag and op; ranks that disagree
(tag, op, pytree structure, leaf dtypes or shapes) all raise :class:`LockstepError` naming
the call and every rank's view of it. A rank that fails calls :meth:`Comm.abort` and the
others' pending or next call raises ``LockstepError("rank r failed: ...")``; a call that
does not gather every rank within ``timeout`` seconds raises naming the ranks that did not
arrive. After any such error the group is dead: every later call raises the same error.

Payloads are *pytrees*: nested ``dict`` (the same keys in every rank), ``list``, ``tuple``
(named tuples too) of numpy arrays, numpy scalars, Python ``float``/``int``/``bool`` or
``None`` (None in every rank). Results travel pickled (protocol 5), which round-trips numpy
arrays exactly; each rank unpickles its own copy, so it may mutate it freely.

The module is cohesive (over 800 lines): the three communicators share the lockstep
checks, the fold and the error messages, which must stay word for word and bit for bit the
same for every kind of group.
"""

from __future__ import annotations

import asyncio
import functools
import math
import pickle
import threading
import time
import uuid
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .stats import Runs, add, fold

__all__ = ["LockstepError", "Comm", "CommRuns", "thread_group", "DaskReducer", "combine",
           "check_pytree", "OPS"]

#: The reductions of :meth:`Comm.allreduce`.
OPS = ("sum", "max", "min", "any", "all")

# dtype kinds each op accepts (numpy arrays and scalars)
_KINDS = {"sum": "iufc", "max": "biuf", "min": "biuf", "any": "b", "all": "b"}
_UFUNC = {"sum": np.add, "max": np.maximum, "min": np.minimum, "any": np.logical_or,
          "all": np.logical_and}


def _py_fold(op: str) -> Callable[[Any, Any], Any]:
    """The two-argument fold of ``op`` for Python scalars (type kept)."""
    if op == "sum":
        return lambda a, b: a + b
    if op in ("any", "all"):
        return (lambda a, b: a or b) if op == "any" else (lambda a, b: a and b)
    uf = _UFUNC[op]

    def fold(a: Any, b: Any) -> Any:
        if isinstance(a, float):          # numpy semantics: a NaN wins, whatever its rank
            return float(uf(a, b))
        return max(a, b) if op == "max" else min(a, b)   # int/bool: exact, type kept
    return fold


class LockstepError(RuntimeError):
    """The ranks disagree (kind, tag, op, structure, dtype or shape at one call), a rank
    failed (:meth:`Comm.abort`), or a call timed out; raised in every rank."""


class _Mismatch(Exception):
    """Internal: the contributions of one call cannot be combined (message says why)."""


# ---------------------------------------------------------------------------- pytrees


def _path_key(path: str, key: Any) -> str:
    return f"{path}[{key!r}]"


def _describe(v: Any) -> str:
    """A leaf's type as the error messages show it."""
    if isinstance(v, np.ndarray):
        return f"{v.dtype} array {v.shape}"
    if isinstance(v, np.generic):
        return f"numpy {v.dtype} scalar"
    if isinstance(v, dict):
        return f"dict with keys {sorted(map(repr, v))}"
    if isinstance(v, (list, tuple)):
        return f"{type(v).__name__} of {len(v)}"
    return "None" if v is None else type(v).__name__


def _signature(v: Any) -> tuple:
    """What must agree across ranks for one leaf."""
    if isinstance(v, np.ndarray):
        return ("array", v.dtype.str, v.shape)
    if isinstance(v, np.generic):
        return ("scalar", v.dtype.str)
    return (type(v),)


def check_pytree(x: Any, op: str, path: str = "x") -> None:
    """Check that ``x`` is a pytree ``op`` can reduce.

    Parameters
    ----------
    x : pytree
        Nested dict/list/tuple of numpy arrays, numpy scalars, Python float/int/bool, None.
    op : str
        One of :data:`OPS`.
    path : str
        How the messages name ``x``.

    Raises
    ------
    ValueError
        For an unknown ``op``.
    TypeError
        Naming the first leaf ``op`` cannot reduce (a string, an object array, a bool in a
        sum, a float in ``"any"``...).
    """
    if op not in OPS:
        raise ValueError(f"op {op!r}; expected one of {', '.join(map(repr, OPS))}")
    if isinstance(x, dict):
        for k, v in x.items():
            check_pytree(v, op, _path_key(path, k))
        return
    if isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            check_pytree(v, op, f"{path}[{i}]")
        return
    if x is None:
        return
    kinds = _KINDS[op]
    if isinstance(x, (np.ndarray, np.generic)):
        ok = x.dtype.kind in kinds
    elif isinstance(x, bool):
        ok = "b" in kinds
    elif isinstance(x, (int, float)):
        ok = op in ("sum", "max", "min")
    else:
        ok = False
    if not ok:
        want = {"sum": "numbers (not bools: use 'any')", "max": "real numbers",
                "min": "real numbers", "any": "bools", "all": "bools"}[op]
        raise TypeError(f"op {op!r}: {path} is {_describe(x)}; expected a pytree "
                        f"of {want}: numpy arrays or scalars, Python scalars, or None")


def _fold(vals: list[Any], op: str, path: str) -> Any:
    """Left fold of one pytree position over the ranks (rank order)."""
    v0 = vals[0]
    if isinstance(v0, dict):
        keys = set(v0)
        if any(not isinstance(v, dict) or set(v) != keys for v in vals):
            raise _Mismatch(f"{path} differs: " + ", ".join(
                f"rank {r} {_describe(v)}" for r, v in enumerate(vals)))
        return {k: _fold([v[k] for v in vals], op, _path_key(path, k)) for k in v0}
    if isinstance(v0, (list, tuple)):
        if any(type(v) is not type(v0) or len(v) != len(v0) for v in vals):
            raise _Mismatch(f"{path} differs: " + ", ".join(
                f"rank {r} {_describe(v)}" for r, v in enumerate(vals)))
        items = [_fold([v[i] for v in vals], op, f"{path}[{i}]") for i in range(len(v0))]
        return type(v0)(*items) if hasattr(v0, "_fields") else type(v0)(items)
    sig = _signature(v0)
    if any(_signature(v) != sig for v in vals[1:]):
        raise _Mismatch(f"{path} differs: " + ", ".join(
            f"rank {r} {_describe(v)}" for r, v in enumerate(vals)))
    if v0 is None:
        return None
    if isinstance(v0, np.ndarray):
        acc = np.array(v0, copy=True, subok=False)    # a fresh array, 0-d stays 0-d
        uf = _UFUNC[op]
        for v in vals[1:]:
            uf(acc, v, out=acc)
        return acc
    if isinstance(v0, np.generic):
        uf = _UFUNC[op]
        return functools.reduce(lambda a, b: uf(a, b), vals)
    return functools.reduce(_py_fold(op), vals)


def combine(kind: str, op: str | None, values: Sequence[Any], path: str = "x") -> Any:
    """What every rank receives from one collective call.

    Parameters
    ----------
    kind : {"allreduce", "allgather"}
    op : str or None
        One of :data:`OPS` for ``"allreduce"``; ignored for ``"allgather"``.
    values : sequence, length size
        Each rank's contribution, in rank order.
    path : str
        How the error messages name the payload.

    Returns
    -------
    pytree or list
        ``"allreduce"``: a pytree of ``values[0]``'s structure whose leaves are the left
        fold in rank order (``"sum"``: ``((v0 + v1) + v2) + ...``; ``"max"``/``"min"``:
        elementwise :func:`numpy.maximum`/:func:`numpy.minimum`; ``"any"``/``"all"``:
        logical or/and), arrays of the same dtype and shape, freshly allocated.
        ``"allgather"``: ``list(values)``.

    Raises
    ------
    _Mismatch
        (internal) when structures, dtypes or shapes differ, naming the first position.
    """
    if kind == "allgather":
        return list(values)
    return _fold(list(values), op, path)


# ---------------------------------------------------------------------------- comms


class Comm:
    """A rank's communicator: collective calls that every rank makes in the same order.

    Attributes
    ----------
    rank : int
        This rank, 0 <= rank < size.
    size : int
        The number of ranks.
    """

    rank: int
    size: int

    def __init__(self, rank: int, size: int) -> None:
        self.rank = int(rank)
        self.size = int(size)
        self._seq = 0
        self._failure: str | None = None

    def allreduce(self, tag: str, x: Any, op: str = "sum") -> Any:
        """Reduce ``x`` over the ranks; every rank receives the result.

        Parameters
        ----------
        tag : str
            Names the call (checked to be the same in every rank at this call).
        x : pytree
            Nested dict (the same keys in every rank), list or tuple of numpy arrays, numpy
            scalars, Python float/int/bool, or None (None in every rank). Arrays must have
            the same dtype and shape in every rank.
        op : {"sum", "max", "min", "any", "all"}
            ``"sum"``: the left fold in rank order, ``((x0 + x1) + x2) + ...`` (bit for bit
            the same whatever the arrival order); ``"max"``/``"min"``: elementwise
            :func:`numpy.maximum`/:func:`numpy.minimum` (a NaN wins); ``"any"``/``"all"``:
            logical or/and of bools or bool arrays.

        Returns
        -------
        pytree
            The structure of ``x``; each array of the same dtype and shape as in ``x``.
            This rank's own copy.

        Raises
        ------
        LockstepError
            The ranks disagree, a rank failed, or the call timed out (in every rank).
        TypeError, ValueError
            For a leaf ``op`` cannot reduce or an unknown ``op`` (this rank also aborts the
            group, so the others raise :class:`LockstepError` at once).
        """
        self._check_tag(tag)
        try:
            check_pytree(x, op)
        except (TypeError, ValueError) as e:
            msg = f"allreduce {tag!r}: {e}"
            self.abort(msg)
            raise type(e)(msg) from None
        return self._call("allreduce", tag, op, x)

    def allgather(self, tag: str, x: Any) -> list[Any]:
        """Every rank's ``x``, in rank order.

        Parameters
        ----------
        tag : str
            Names the call (checked to be the same in every rank at this call).
        x : object
            Any picklable object (shapes may differ between ranks).

        Returns
        -------
        list, length size
            ``[x_0, x_1, ..., x_{size-1}]``: this rank's own copies.

        Raises
        ------
        LockstepError
            The ranks disagree on the call, a rank failed, or the call timed out.
        """
        self._check_tag(tag)
        return self._call("allgather", tag, None, x)

    def abort(self, message: str) -> None:
        """Declare this rank failed: every other rank's pending or next call raises
        ``LockstepError(f"rank {rank} failed: {message}")``; so do this rank's later calls.
        Call it in an ``except`` around a rank's work; a second failure keeps the first
        message."""
        msg = f"rank {self.rank} failed: {message}"
        if self._failure is None:
            self._failure = msg
        self._abort(msg)

    # -- for subclasses
    def _call(self, kind: str, tag: str, op: str | None, x: Any) -> Any:
        raise NotImplementedError

    def _abort(self, msg: str) -> None:
        raise NotImplementedError

    def _check_tag(self, tag: str) -> None:
        if not isinstance(tag, str):
            raise TypeError(f"tag {tag!r} ({type(tag).__name__}); expected a str naming the "
                            "call")
        if self._failure is not None:
            raise LockstepError(self._failure)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(rank={self.rank}, size={self.size})"


class CommRuns(Runs):
    """The ranks' runs as :class:`~.stats.Runs`, seen from one rank (transitional: until the
    runs' states live on the workers as :class:`~.stats.DaskRuns`' futures): ``state`` this
    rank's; every rank's part is gathered (``allgather``) and the parts are combined by the
    same fold as :class:`~.stats.LocalRuns` and :class:`~.stats.DaskRuns`, so the three give
    the same numbers."""

    def __init__(self, comm: Comm, state: Any) -> None:
        self.comm = comm
        self.state = state

    def __len__(self) -> int:
        return self.comm.size

    @property
    def index(self) -> int:
        """This rank's run's place among the runs."""
        return self.comm.rank

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        return self.comm.allgather(f"runs.{getattr(fn, '__name__', 'part')}",
                                   fn(self.state, *args))

    def reduce(self, fn: Callable[..., Any], *args: Any,
               combine: Callable[[Any, Any], Any] = add) -> Any:
        return fold(self.map(fn, *args), combine)

    def update(self, fn: Callable[..., Any], *args: Any) -> None:
        self.state = fn(self.state, *args)


# ---------------------------------------------------------------------------- messages


def _dumps(x: Any) -> bytes:
    return pickle.dumps(x, protocol=5)


def _call_name(kind: str, tag: str, op: str | None) -> str:
    return f"{kind}({tag!r}, {op!r})" if kind == "allreduce" else f"{kind}({tag!r})"


def _combine_calls(seq: int, calls: list[tuple[str, str, str | None, Any]]) -> Any:
    """The result of call ``seq`` from each rank's (kind, tag, op, x), rank order.

    Raises
    ------
    _Mismatch
        Naming the call and each rank's (kind, tag, op), or the first differing leaf.
    """
    heads = [c[:3] for c in calls]
    if any(h != heads[0] for h in heads):
        raise _Mismatch(f"lockstep broken at call #{seq}: the ranks called " + "; ".join(
            f"rank {r} {_call_name(*h)}" for r, h in enumerate(heads)))
    kind, tag, op = heads[0]
    try:
        out = combine(kind, op, [c[3] for c in calls])
    except _Mismatch as e:
        raise _Mismatch(f"lockstep broken at call #{seq} {_call_name(kind, tag, op)}: "
                        f"{e}") from None
    return out


def _timeout_message(timeout: float, seq: int, head: tuple, arrived: Sequence[int],
                     size: int) -> str:
    missing = [r for r in range(size) if r not in arrived]
    return (f"timed out after {timeout:g} s at call #{seq} {_call_name(*head)}: "
            f"rank(s) {missing} did not arrive (rank(s) {sorted(arrived)} did)")


# ---------------------------------------------------------------------------- threads


class _Failing:
    """A meeting point of ranks that can fail: the first failure is kept, every waiter woken
    (``cond`` and ``failure`` are set by the subclass)."""

    cond: threading.Condition
    failure: str | None

    def fail(self, msg: str) -> None:
        with self.cond:
            if self.failure is None:
                self.failure = msg
            self.cond.notify_all()


class _ThreadHub(_Failing):
    """The meeting point of a :func:`thread_group`."""

    def __init__(self, size: int, timeout: float | None) -> None:
        self.size = size
        self.timeout = timeout
        self.cond = threading.Condition()
        self.calls: dict[int, dict[int, tuple]] = {}
        self.results: dict[int, list] = {}       # seq -> [pickled result, pick-ups left]
        self.failure: str | None = None


    def exchange(self, rank: int, seq: int, call: tuple) -> bytes:
        with self.cond:
            if self.failure is not None:
                raise LockstepError(self.failure)
            arrived = self.calls.setdefault(seq, {})
            if rank in arrived:
                self.failure = (f"rank {rank} called twice at call #{seq} (one comm shared by "
                                "two threads?)")
                self.cond.notify_all()
                raise LockstepError(self.failure)
            arrived[rank] = call
            if len(arrived) == self.size:
                del self.calls[seq]
                try:
                    blob = _dumps(_combine_calls(seq, [arrived[r] for r in range(self.size)]))
                except Exception as e:
                    self.failure = (str(e) if isinstance(e, _Mismatch) else
                                    f"call #{seq} {_call_name(*call[:3])}: cannot combine or "
                                    f"pickle the result ({type(e).__name__}: {e})")
                    self.cond.notify_all()
                    raise LockstepError(self.failure) from None
                self.results[seq] = [blob, self.size]
                self.cond.notify_all()
            deadline = None if self.timeout is None else time.monotonic() + self.timeout
            while seq not in self.results:
                if self.failure is not None:
                    raise LockstepError(self.failure)
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    self.failure = _timeout_message(self.timeout, seq, call[:3],
                                                    list(self.calls.get(seq, {})), self.size)
                    self.cond.notify_all()
                    raise LockstepError(self.failure)
                self.cond.wait(left)
            entry = self.results[seq]
            entry[1] -= 1
            if entry[1] == 0:
                del self.results[seq]
            return entry[0]


class _ThreadComm(Comm):
    def __init__(self, hub: _ThreadHub, rank: int) -> None:
        super().__init__(rank, hub.size)
        self._hub = hub

    def _call(self, kind: str, tag: str, op: str | None, x: Any) -> Any:
        self._seq += 1
        try:
            blob = self._hub.exchange(self.rank, self._seq, (kind, tag, op, x))
        except LockstepError as e:
            self._failure = str(e)
            raise
        return pickle.loads(blob)

    def _abort(self, msg: str) -> None:
        self._hub.fail(msg)


def thread_group(size: int, *, timeout: float | None = 600.0) -> list[Comm]:
    """Communicators for ``size`` ranks run in threads of this process, one comm per thread.

    Parameters
    ----------
    size : int
        Number of ranks (>= 1).
    timeout : float or None
        Seconds a rank waits at a call for the others (None: forever); then every rank
        raises :class:`LockstepError` naming the ranks that did not arrive.

    Returns
    -------
    list of Comm, length size
        ``comms[r].rank == r``. The last rank to arrive at a call combines the
        contributions in rank order (:func:`combine`) and pickles the result once; each
        rank unpickles its own copy.
    """
    if not isinstance(size, (int, np.integer)) or isinstance(size, bool) or size < 1:
        raise ValueError(f"size {size!r}; expected a positive int")
    _check_timeout(timeout)
    hub = _ThreadHub(int(size), timeout)
    return [_ThreadComm(hub, r) for r in range(int(size))]


def _check_timeout(timeout: float | None) -> None:
    if timeout is not None and not (isinstance(timeout, (int, float)) and timeout > 0
                                    and math.isfinite(timeout)):
        raise ValueError(f"timeout {timeout!r}; expected a positive number of seconds or None")


# ---------------------------------------------------------------------------- Dask

# Seconds a Dask rank waits beyond the reducer's timeout before it gives the driver up.
_GRACE = 5.0
# Seconds at most the first rank of a process to arrive at a call waits for the others there
# before its contribution travels alone (a quarter of the timeout if shorter).
_HOLD = 0.25
# The posts of this process, by reducer name (a post lives while a comm of it does).
_POSTS: weakref.WeakValueDictionary[str, _Post] = weakref.WeakValueDictionary()
_POSTS_LOCK = threading.Lock()


class _Post(_Failing):
    """The ranks of one :class:`DaskReducer` that live in this process.

    The ranks that arrive at a call together travel as one message (each rank's call
    pickled on its own: packed, never folded here), sent by the last of them to arrive (or
    by the first after ``hold`` s); the driver answers the process once, into the reply
    queue of its first connected rank (the *leader*), which one waiting rank at a time
    reads; every rank unpickles its own copy. Errors the driver broadcasts reach every
    rank's queue, the leader's too."""

    def __init__(self, name: str, leader: int, client: Any, timeout: float | None) -> None:
        from distributed import Queue

        self.name, self.leader, self.client, self.timeout = name, leader, client, timeout
        self.hold = _HOLD if timeout is None else min(_HOLD, timeout / 4)
        self.inbox = Queue(f"{name}-in", client=client)
        self.outbox = Queue(f"{name}-out-{leader}", client=client)
        self.cond = threading.Condition()
        self.members: set[int] = set()
        self.pending: dict[int, dict[int, bytes]] = {}  # seq -> rank -> pickled call, unsent
        self.since: dict[int, float] = {}               # seq -> first unsent arrival
        self.sent: dict[int, set[int]] = {}             # seq -> ranks sent, not answered
        self.results: dict[int, list] = {}              # seq -> [pickled result, pick-ups]
        self.reading = False
        self.failure: str | None = None


    def _transport(self, msg: list | None, wait: float | None, read: bool) -> Any:
        """Put ``msg`` into the inbound queue and/or read one reply, both at once."""
        async def go() -> Any:
            jobs = ([self.inbox.put(msg)] if msg is not None else []) + (
                [self.outbox.get(timeout=wait)] if read else [])
            out = await asyncio.gather(*jobs)
            return out[-1] if read else None

        return self.client.sync(go)

    def call(self, rank: int, seq: int, blob: bytes, head: tuple) -> bytes:
        """Send this rank's pickled call ``seq``; the pickled result."""
        t0 = time.monotonic()
        wait = (None if self.timeout is None else
                self.hold + self.timeout + max(_GRACE, 0.5 * self.timeout))
        deadline = None if wait is None else t0 + wait
        with self.cond:
            if self.failure is None and (rank in self.pending.get(seq, ())
                                         or rank in self.sent.get(seq, ())):
                self.failure = (f"rank {rank} called twice at call #{seq} (one comm shared "
                                "by two threads?)")
                self._abort_all(self.failure)
            self.pending.setdefault(seq, {})[rank] = blob
            self.since.setdefault(seq, t0)
        while True:
            msg, read = None, False
            with self.cond:
                while True:
                    if self.failure is not None:
                        raise LockstepError(self.failure)
                    now = time.monotonic()
                    entry = self.results.get(seq)
                    if entry is not None:
                        entry[1] -= 1
                        if entry[1] == 0:
                            del self.results[seq]
                        return entry[0]
                    pend = self.pending.get(seq, {})
                    if rank in pend:       # not sent yet: all here, or held long enough
                        if (set(pend) | self.sent.get(seq, set()) >= self.members
                                or now >= self.since[seq] + self.hold):
                            del self.pending[seq], self.since[seq]
                            self.sent.setdefault(seq, set()).update(pend)
                            msg = ["calls", self.leader, seq, list(pend), list(pend.values())]
                            read = not self.reading
                            self.reading = self.reading or read
                            break
                        self.cond.wait(self.since[seq] + self.hold - now)
                    elif not self.reading:
                        self.reading = read = True
                        break
                    elif deadline is not None and now >= deadline:
                        self._no_answer(rank, seq, head, wait)
                    else:
                        self.cond.wait(None if deadline is None else deadline - now)
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                reply = self._transport(msg, left, read)
            except TimeoutError:
                self._no_answer(rank, seq, head, wait)
            except Exception as e:
                self.fail(f"rank {rank}: DaskReducer {self.name!r} unreachable at call "
                          f"#{seq} {_call_name(*head)} ({type(e).__name__}: {e})")
                raise LockstepError(self.failure) from e
            finally:
                if read:
                    with self.cond:
                        self.reading = False
                        self.cond.notify_all()
            if read:
                self._deliver(reply)

    def _deliver(self, reply: list) -> None:
        with self.cond:
            if reply[0] == "error":
                self.failure = self.failure or reply[2]
            elif reply[1] in self.sent:
                self.results[reply[1]] = [reply[2], len(self.sent.pop(reply[1]))]
            else:
                self.failure = self.failure or (f"ranks {sorted(self.members)} got an answer "
                                                f"to call #{reply[1]} they did not make")
            self.cond.notify_all()

    def _no_answer(self, rank: int, seq: int, head: tuple, wait: float | None) -> None:
        self.fail(f"rank {rank}: no answer from the DaskReducer {self.name!r} driver within "
                  f"{wait:g} s at call #{seq} {_call_name(*head)} (is it started, its client "
                  "connected?)")
        raise LockstepError(self.failure)

    def _abort_all(self, msg: str) -> None:
        try:
            self.inbox.put(["abort", None, msg])
        except Exception:      # the rank is failing already; its error wins
            pass


class _DaskComm(Comm):
    """A rank's end of a :class:`DaskReducer`: picklable; it connects lazily, on first use,
    through :func:`distributed.get_client` (the worker's client inside a task)."""

    def __init__(self, name: str, rank: int, size: int, timeout: float | None) -> None:
        super().__init__(rank, size)
        self.name = name
        self.timeout = timeout
        self._post: _Post | None = None

    def __getstate__(self) -> dict:
        return {"name": self.name, "rank": self.rank, "size": self.size,
                "timeout": self.timeout}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["name"], state["rank"], state["size"], state["timeout"])

    def __dask_tokenize__(self) -> tuple:
        return ("pfva-dask-comm", self.name, self.rank, self.size)

    def connect(self, client: Any = None) -> _DaskComm:
        """Connect now (else the first call does): join this process's post of the reducer
        (the ranks in one process share it), made through ``client`` or
        :func:`distributed.get_client` by its first rank. Call it in the task's own thread
        before starting threads that hold further ranks, or start them in
        ``contextvars.copy_context().run`` (a plain thread inside a task on a worker process
        does not see the worker)."""
        if self._post is not None:
            return self
        with _POSTS_LOCK:
            post = _POSTS.get(self.name)
            if post is None:
                if client is None:
                    from distributed import get_client
                    try:
                        client = get_client()
                    except ValueError as e:
                        raise RuntimeError(
                            f"rank {self.rank} of DaskReducer {self.name!r} cannot find a "
                            f"Dask client ({e}); call comm.connect() in the task's own "
                            "thread, or run the rank's thread in "
                            "contextvars.copy_context().run") from None
                post = _POSTS[self.name] = _Post(self.name, self.rank, client, self.timeout)
        with post.cond:
            post.members.add(self.rank)
        self._post = post
        return self

    def _call(self, kind: str, tag: str, op: str | None, x: Any) -> Any:
        self.connect()
        self._seq += 1
        try:
            blob = _dumps((kind, tag, op, x))
        except Exception as e:
            self.abort(f"{kind} {tag!r}: cannot pickle the payload ({type(e).__name__}: {e})")
            raise
        try:
            return pickle.loads(self._post.call(self.rank, self._seq, blob, (kind, tag, op)))
        except LockstepError as e:
            self._failure = str(e)
            raise

    def _abort(self, msg: str) -> None:
        try:
            self.connect()
        except Exception:      # the rank is failing already; its error wins
            return
        self._post.fail(msg)
        self._post._abort_all(msg)


class DaskReducer:
    """Collective calls for ranks run in Dask tasks, served by a thread on the driver.

    Each rank's task holds the comm :meth:`comm` returns (picklable; it connects on the
    worker through :func:`distributed.get_client`). The ranks of one process share a post:
    those that arrive at a call together send their calls (each pickled on its own) as one
    message into one inbound :class:`distributed.Queue`; the driver thread collects the
    ``size`` contributions of a call, folds them in rank order with :func:`combine` (the
    same fold as :func:`thread_group`, so results are equal bit for bit), pickles the result
    once and puts it once per process, into the reply queue of its first rank; each rank
    unpickles its own copy. The queues live on the scheduler, so ranks may run on any
    workers in any processes; several ranks may share a task (threads, one comm each: see
    :meth:`_DaskComm.connect`). Once every rank has connected, a call costs one inbound
    message and one reply per process (:attr:`stats` counts them).

    Every rank task must run at the same time: with fewer free worker threads than rank
    tasks, the tasks should call :func:`distributed.secede` first, else the calls time out
    naming the ranks that never started.

    Parameters
    ----------
    client : distributed.Client
        The driver's client.
    size : int
        Number of ranks.
    timeout : float or None
        Seconds from the first rank's contribution reaching the driver to the last one's
        (the first rank of a process to arrive waits at most ``min(0.25, timeout / 4)`` s
        for the others there); then every rank's call raises :class:`LockstepError` naming
        the missing ranks. A rank gives the driver up after ``timeout + max(5, timeout / 2)``
        s more.
    name : str, optional
        Prefix of the queue names (default: a fresh ``pfva-comm-<uuid>``).

    Attributes
    ----------
    stats : dict
        ``"calls"``: calls completed; ``"messages"``: inbound call messages;
        ``"replies"``: result messages put (errors not counted).

    Examples
    --------
    >>> with DaskReducer(client, 2) as red:                        # doctest: +SKIP
    ...     futs = [client.submit(work, red.comm(r), pure=False) for r in range(2)]
    ...     results = client.gather(futs)
    """

    def __init__(self, client: Any, size: int, *, timeout: float | None = 600.0,
                 name: str | None = None) -> None:
        if not isinstance(size, (int, np.integer)) or isinstance(size, bool) or size < 1:
            raise ValueError(f"size {size!r}; expected a positive int")
        _check_timeout(timeout)
        self.client = client
        self.size = int(size)
        self.timeout = timeout
        self.name = name or f"pfva-comm-{uuid.uuid4().hex}"
        self.failure: str | None = None
        self.error: BaseException | None = None    # the driver thread's own crash, if any
        self.stats = {"calls": 0, "messages": 0, "replies": 0}
        self._thread: threading.Thread | None = None
        self._closed = False
        self._inbox: Any = None
        self._outboxes: list[Any] = []

    def comm(self, rank: int) -> Comm:
        """The picklable comm of ``rank`` (0 <= rank < size), to pass into its task."""
        if not isinstance(rank, (int, np.integer)) or not 0 <= rank < self.size:
            raise ValueError(f"rank {rank!r}; expected an int in [0, {self.size})")
        return _DaskComm(self.name, int(rank), self.size, self.timeout)

    def start(self) -> DaskReducer:
        """Create the queues and start the driver thread (idempotent)."""
        if self._closed:
            raise RuntimeError(f"DaskReducer {self.name!r} is closed; make a new one")
        if self._thread is not None:
            return self
        from distributed import Queue

        self._inbox = Queue(f"{self.name}-in", client=self.client)
        self._outboxes = [Queue(f"{self.name}-out-{r}", client=self.client)
                          for r in range(self.size)]
        self._thread = threading.Thread(target=self._serve, name=f"{self.name}-driver",
                                        daemon=True)
        self._thread.start()
        return self

    def close(self, timeout: float = 10.0) -> None:
        """Stop the driver thread; ranks still waiting, or calling later, raise
        :class:`LockstepError`. Idempotent.

        The queues are not released: a rank that starts after the close still reads the
        close message from its queue (its comm holds a reference to the queues anyway). They
        stay on the scheduler, empty or holding one short message, until it stops."""
        if self._closed:
            return
        self._closed = True
        if self._thread is None:
            return
        try:
            self._inbox.put(["stop"])
        except Exception:      # the client is gone; the thread ends on its own
            pass
        self._thread.join(timeout)

    def __enter__(self) -> DaskReducer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the driver thread
    def _broadcast(self, msg: str) -> None:
        """Fail the group: one error message into every rank's reply queue."""
        if self.failure is not None:
            return
        self.failure = msg
        self._put(range(self.size), ["error", None, msg])

    def _put(self, ranks: Any, reply: list, wait: float | None = None) -> Any:
        """``reply`` into the reply queues of ``ranks`` and, with ``wait``, the next inbound
        message (within ``wait`` s), all at once on the client's loop (a Queue method called
        on the loop returns an awaitable)."""
        async def put_all() -> Any:
            get = None if wait is None else asyncio.ensure_future(self._inbox.get(timeout=wait))
            await asyncio.gather(*(self._outboxes[r].put(reply) for r in ranks))
            return None if get is None else await get

        return self.client.sync(put_all)

    def _serve(self) -> None:
        pending: dict[int, dict[int, tuple]] = {}
        leaders: dict[int, set[int]] = {}
        first: dict[int, float] = {}
        reply: tuple | None = None      # (ranks, message) to put with the next get
        try:
            while True:
                wait = 5.0
                if first and self.timeout is not None and self.failure is None:
                    seq = min(first, key=first.get)
                    left = first[seq] + self.timeout - time.monotonic()
                    if left <= 0:
                        if reply is not None:
                            self._put(*reply)
                            reply = None
                        head = next(iter(pending[seq].values()))[:3]
                        self._broadcast(_timeout_message(self.timeout, seq, head,
                                                         list(pending[seq]), self.size))
                        continue
                    wait = min(wait, left)
                try:
                    if reply is None:
                        msg = self._inbox.get(timeout=wait)
                    else:
                        to, reply = reply, None
                        msg = self._put(*to, wait=wait)
                except TimeoutError:
                    continue
                if msg[0] == "stop":
                    self._broadcast(f"DaskReducer {self.name!r} was closed"
                                    + (f" with call(s) {sorted(pending)} pending"
                                       if pending else ""))
                    return
                if msg[0] == "abort":
                    self._broadcast(msg[2])
                    continue
                _, leader, seq, ranks, blobs = msg
                if self.failure is not None:
                    continue              # every rank has its error message already
                self.stats["messages"] += 1
                arrived = pending.setdefault(seq, {})
                leaders.setdefault(seq, set()).add(leader)
                first.setdefault(seq, time.monotonic())
                twice = [r for r in ranks if r in arrived]
                if twice:
                    self._broadcast(f"rank {twice[0]} called twice at call #{seq} (one comm "
                                    "in two tasks, or a task retried?)")
                    continue
                for r, blob in zip(ranks, blobs):
                    arrived[r] = pickle.loads(blob)
                if len(arrived) < self.size:
                    continue
                del pending[seq], first[seq]
                try:
                    out = _combine_calls(seq, [arrived[r] for r in range(self.size)])
                except _Mismatch as e:
                    self._broadcast(str(e))
                    continue
                to = sorted(leaders.pop(seq))
                reply = (to, ["ok", seq, _dumps(out)])
                self.stats["calls"] += 1
                self.stats["replies"] += len(to)
        except BaseException as e:    # the client went away, or a bug: fail the ranks
            self.error = e
            try:
                self._broadcast(f"DaskReducer {self.name!r} driver failed: "
                                f"{type(e).__name__}: {e}")
            except Exception:  # nothing left to tell them through
                pass
