"""Per-run statistics combined by a reduction: several runs seen as one, wherever they live.

A fit over several runs needs, at every step, a few *global* quantities: Gram sums, residual
sums of squares, counts, lag products, the top order statistics of a quantile. Each is a sum
(or a merge) of per-run parts, computed where the run lives and combined by a pairwise tree
in run order (:func:`tree`), so that the result does not depend on where or in which order
the parts were computed. :class:`Runs` is that interface, with two backends:

* :class:`LocalRuns`: the runs' states in this process (one run: the one-run case; no Dask);
* :class:`DaskRuns`: the runs' states as Dask futures kept on the workers; each part is a
  task on its run's future, the tree is tasks on pairs of parts (``client.submit``), driven
  from the client. A state that changes (a fitted column updated) is a new future computed
  from the old one (:meth:`Runs.update`), so that a worker lost in the middle of a fit is
  replaced and its runs are recomputed from their lineage.

Both backends use the same tree, so they give the same numbers, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["Runs", "LocalRuns", "DaskRuns", "tree", "add", "merge", "any_of"]


def add(a: Any, b: Any) -> Any:
    """``a + b`` leaf by leaf over nested lists, tuples and dicts (arrays, numbers; None
    stays None)."""
    if isinstance(a, dict):
        return {k: add(a[k], b[k]) for k in a}
    if isinstance(a, (list, tuple)):
        out = [add(x, y) for x, y in zip(a, b, strict=True)]
        return type(a)(out) if isinstance(a, tuple) else out
    if a is None:
        return None
    return a + b


def any_of(a: Any, b: Any) -> Any:
    """Logical or leaf by leaf (boolean masks, flags)."""
    if isinstance(a, (list, tuple)):
        return [any_of(x, y) for x, y in zip(a, b, strict=True)]
    return np.logical_or(a, b) if isinstance(a, np.ndarray) else bool(a or b)


def merge(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    """The concatenation of two lists of per-run items (a gather, as a reduction)."""
    return list(a) + list(b)


def tree(parts: Sequence[Any], combine: Callable[[Any, Any], Any] = add) -> Any:
    """Combine ``parts`` (in run order) pairwise: ``((p0 ∘ p1) ∘ (p2 ∘ p3)) ∘ p4`` ..."""
    xs = list(parts)
    if not xs:
        raise ValueError("tree: no parts to combine (expected one per run)")
    while len(xs) > 1:
        xs = [combine(xs[i], xs[i + 1]) if i + 1 < len(xs) else xs[i]
              for i in range(0, len(xs), 2)]
    return xs[0]


class Runs:
    """Several runs' states, and the statistics of them.

    ``fn(state, *args)`` is called once per run, where the run lives; ``args`` are sent to
    every run (small: parameters, a θ, the keys of a fit).
    """

    def __len__(self) -> int:
        raise NotImplementedError

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        """``[fn(state, *args) for each run]``, brought here."""
        raise NotImplementedError

    def reduce(self, fn: Callable[..., Any], *args: Any,
               combine: Callable[[Any, Any], Any] = add) -> Any:
        """``tree([fn(state, *args) for each run], combine)``, computed where the runs are."""
        raise NotImplementedError

    def update(self, fn: Callable[..., Any], *args: Any) -> None:
        """Each run's state becomes ``fn(state, *args)`` (a new state; the old one is let
        go)."""
        raise NotImplementedError


class LocalRuns(Runs):
    """Runs in this process: a list of their states."""

    def __init__(self, states: Sequence[Any]) -> None:
        self.states = list(states)

    def __len__(self) -> int:
        return len(self.states)

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        return [fn(s, *args) for s in self.states]

    def reduce(self, fn: Callable[..., Any], *args: Any,
               combine: Callable[[Any, Any], Any] = add) -> Any:
        return tree(self.map(fn, *args), combine)

    def update(self, fn: Callable[..., Any], *args: Any) -> None:
        self.states = self.map(fn, *args)


class DaskRuns(Runs):
    """Runs on a Dask cluster: a future of each run's state, kept on its worker.

    Parameters
    ----------
    client : distributed.Client
    futures : sequence of distributed.Future
        Each run's state (e.g. ``client.submit(prepare_one, reader)``): read and prepared
        where it lives.
    """

    def __init__(self, client: Any, futures: Sequence[Any]) -> None:
        self.client = client
        self.futures = list(futures)

    def __len__(self) -> int:
        return len(self.futures)

    def _parts(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> list[Any]:
        return [self.client.submit(fn, f, *args, pure=False) for f in self.futures]

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        return self.client.gather(self._parts(fn, args))

    def reduce(self, fn: Callable[..., Any], *args: Any,
               combine: Callable[[Any, Any], Any] = add) -> Any:
        xs = self._parts(fn, args)
        while len(xs) > 1:   # the same pairs as tree(): the same numbers as LocalRuns
            xs = [self.client.submit(combine, xs[i], xs[i + 1], pure=False)
                  if i + 1 < len(xs) else xs[i] for i in range(0, len(xs), 2)]
        return xs[0].result()

    def update(self, fn: Callable[..., Any], *args: Any) -> None:
        self.futures = self._parts(fn, args)
