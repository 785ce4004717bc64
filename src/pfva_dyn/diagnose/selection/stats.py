"""Per-run statistics combined by a reduction: several runs seen as one, wherever they live.

A fit over several runs needs, at every step, a few *global* quantities: Gram sums, residual
sums of squares, counts, lag products, the top order statistics of a quantile. Each is a sum
(or a merge) of per-run parts, computed where the run lives and combined in run order
(:func:`fold`, ``((p0 ∘ p1) ∘ p2) ∘ ...``), so that the result does not depend on where or in
which order the parts were computed. (A left fold, not a pairwise tree: the same sums, bit
for bit, as the lockstep exchanges it replaced; the Stribeck velocity's grid solves normal
equations ill-conditioned enough that a tree's other order of four runs' sums moved its
velocity and its fit's conditioning by 1e-10 relative.)

:class:`Runs` is that interface, with two backends:

* :class:`LocalRuns`: the runs' states in this process (one run: the one-run case; no Dask);
* :class:`DaskRuns`: the runs' states as Dask futures kept on the workers; each part is a
  task on its run's future, the parts (small) are gathered and folded on the client. A
  state that changes (a fitted column updated) is a new future computed from the old one
  (:meth:`Runs.update`), so that a worker lost in the middle of a fit is replaced and its
  runs are recomputed from their lineage.

Both backends fold alike, so they give the same numbers, bit for bit.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "Runs",
    "LocalRuns",
    "DaskRuns",
    "fold",
    "add",
    "merge",
    "any_of",
    "quantile",
    "quantiles",
    "span",
    "lstsq",
    "lstsq_sets",
    "gram_parts",
    "union_gram",
    "top_count",
    "from_top",
    "scaled_solve",
    "memo",
    "inflation",
    "inflations",
]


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


def fold(parts: Sequence[Any], combine: Callable[[Any, Any], Any] = add) -> Any:
    """Combine ``parts`` (in run order) from the left: ``((p0 ∘ p1) ∘ p2) ∘ p3`` ..."""
    xs = list(parts)
    if not xs:
        raise ValueError("fold: no parts to combine (expected one per run)")
    acc = xs[0]
    for x in xs[1:]:
        acc = combine(acc, x)
    return acc


class Runs:
    """Several runs' states, and the statistics of them.

    ``fn(state, *args)`` is called once per run, where the run lives; ``args`` are sent to
    every run (small: parameters, a θ, the keys of a fit). :attr:`drivers`: how many
    independent chains of reductions (the channels' searches) are best driven at once.
    """

    drivers: int = 2

    def __len__(self) -> int:
        raise NotImplementedError

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        """``[fn(state, *args) for each run]``, brought here."""
        raise NotImplementedError

    def reduce(
        self, fn: Callable[..., Any], *args: Any, combine: Callable[[Any, Any], Any] = add
    ) -> Any:
        """``fold([fn(state, *args) for each run], combine)``, computed where the runs are."""
        raise NotImplementedError

    def update(self, fn: Callable[..., Any], *args: Any) -> None:
        """Each run's state becomes ``fn(state, *args)``, a new state: ``fn`` must not change
        ``state`` (on Dask the old state is still what the new one is recomputed from when
        its worker is lost)."""
        raise NotImplementedError

    def snapshot(self) -> Any:
        """The runs' states as they are now (cheap: the states are never changed in place,
        :meth:`update` makes new ones), for :meth:`restore`."""
        raise NotImplementedError

    def restore(self, snap: Any) -> None:
        """The runs' states become those of :meth:`snapshot` ``snap`` again."""
        raise NotImplementedError


class LocalRuns(Runs):
    """Runs in this process: a list of their states."""

    def __init__(self, states: Sequence[Any]) -> None:
        self.states = list(states)

    def __len__(self) -> int:
        return len(self.states)

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        return [fn(s, *args) for s in self.states]

    def reduce(
        self, fn: Callable[..., Any], *args: Any, combine: Callable[[Any, Any], Any] = add
    ) -> Any:
        return fold(self.map(fn, *args), combine)

    def update(self, fn: Callable[..., Any], *args: Any) -> None:
        self.states = self.map(fn, *args)

    def snapshot(self) -> list[Any]:
        return list(self.states)

    def restore(self, snap: list[Any]) -> None:
        self.states = list(snap)


class DaskRuns(Runs):
    """Runs on a Dask cluster: a future of each run's state, kept on its worker.

    Parameters
    ----------
    client : distributed.Client
    futures : sequence of distributed.Future
        Each run's state (e.g. ``client.submit(prepare_one, reader)``): read and prepared
        where it lives.
    """

    #: (a reduction's time is mostly its round trip: the channels' searches side by side)
    drivers = 8

    def __init__(self, client: Any, futures: Sequence[Any]) -> None:
        self.client = client
        self.futures = list(futures)

    def __len__(self) -> int:
        return len(self.futures)

    def _parts(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> list[Any]:
        return [self.client.submit(fn, f, *args, pure=False) for f in self.futures]

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        return self.client.gather(self._parts(fn, args))

    def reduce(
        self, fn: Callable[..., Any], *args: Any, combine: Callable[[Any, Any], Any] = add
    ) -> Any:
        # the parts (small: sums, Grams) computed where the runs live and folded here, in
        # run order as fold(): the same numbers as LocalRuns, in one round trip (a chain of
        # combining tasks took one scheduler round trip per run)
        return fold(self.map(fn, *args), combine)

    def update(self, fn: Callable[..., Any], *args: Any) -> None:
        self.futures = self._parts(fn, args)

    def snapshot(self) -> list[Any]:
        return list(self.futures)   # (held: the states stay on their workers)

    def restore(self, snap: list[Any]) -> None:
        self.futures = list(snap)


# ------------------------------------------------------------------ statistics of the runs
# Each is a reduction of per-run parts: ``fn(state, *args)`` gives the run's array (its
# column, its residual, its regressor and target), the part is computed where the run lives.


def _sizes(state: Any, fn: Callable[..., Any], args: tuple[Any, ...]) -> list[int]:
    return [int(np.asarray(x).size) for x in fn(state, *args)]


def _top_of(x: np.ndarray, k: int) -> np.ndarray:
    x = np.asarray(x, float).ravel()
    if k >= x.size:
        return np.sort(x)
    return np.sort(np.partition(x, x.size - k)[x.size - k :])  # (the top k, in O(n))


def _tops(
    state: Any, fn: Callable[..., Any], args: tuple[Any, ...], ks: Sequence[int]
) -> list[np.ndarray]:
    return [_top_of(x, k) for x, k in zip(fn(state, *args), ks, strict=True)]


def _tops_merge(
    a: Sequence[np.ndarray], b: Sequence[np.ndarray], ks: Sequence[int]
) -> list[np.ndarray]:
    return [np.sort(np.concatenate([x, y]))[-k:] for x, y, k in zip(a, b, ks, strict=True)]


def quantiles(runs: Runs, fn: Callable[..., Any], q: float, *args: Any) -> list[float]:
    """``np.quantile`` of each of the runs' arrays ``fn(state, *args)`` (an iterable of
    arrays, the same number on every run), each put together over the runs (exact: the
    order statistics it interpolates, the top ``n (1 − q)`` values of the runs, are merged by
    the reduction; two rounds for all the arrays, the counts and the tops)."""
    ns = list(runs.reduce(_sizes, fn, args))
    ks = [top_count(n, q) for n in ns]
    tops = runs.reduce(_tops, fn, args, ks, combine=functools.partial(_tops_merge, ks=ks))
    return [from_top(t, n, q) for t, n in zip(tops, ns, strict=True)]


def _one(state: Any, fn: Callable[..., Any], *args: Any) -> list[Any]:
    return [fn(state, *args)]


def quantile(runs: Runs, fn: Callable[..., Any], q: float, *args: Any) -> float:
    """``np.quantile`` of the runs' arrays ``fn(state, *args)`` put together (exact;
    :func:`quantiles` of one array)."""
    return quantiles(runs, _one, q, fn, *args)[0]


def top_count(n: int, q: float) -> int:
    """How many of the largest of ``n`` values the ``q`` quantile interpolates between."""
    return n - int(math.floor((n - 1) * q))


def from_top(top: np.ndarray, n: int, q: float) -> float:
    """``np.quantile`` of ``n`` values, ``q`` in [0, 1], from their ``top_count(n, q)``
    largest (sorted): numpy's linear interpolation, in its order of operations."""
    h = (n - 1) * q
    lo = int(math.floor(h))
    k = n - lo
    a, b = float(top[-k]), float(top[-k:][min(1, k - 1)])
    t = h - lo
    return a + (b - a) * t if t < 0.5 else b - (b - a) * (1.0 - t)


def _extremes(state: Any, fn: Callable[..., Any], args: tuple[Any, ...]) -> np.ndarray:
    x = np.asarray(fn(state, *args), float)
    return np.array([np.max(x), -np.min(x)]) if x.size else np.array([-np.inf, -np.inf])


def span(runs: Runs, fn: Callable[..., Any], *args: Any) -> float:
    """max − min of the runs' arrays ``fn(state, *args)`` together."""
    hi, neg_lo = runs.reduce(_extremes, fn, args, combine=np.maximum)
    return float(hi + neg_lo)


def _one_set(
    state: Any, fn: Callable[..., Any], args: tuple[Any, ...]
) -> tuple[list[np.ndarray], np.ndarray]:
    X, y = fn(state, *args)
    return [X], y


def lstsq(runs: Runs, fn: Callable[..., Any], *args: Any) -> tuple[np.ndarray, float]:
    """Least squares of the runs' ``(X, y) = fn(state, *args)`` stacked: (θ, the residual sum
    of squares); :func:`lstsq_sets` of one column set."""
    (th,), (sse,) = lstsq_sets(runs, _one_set, fn, args)
    return th, float(sse)


def memo(state: Any, slot: str, token: Any, make: Callable[[], Any]) -> Any:
    """``make()``, kept on ``state`` in its one ``slot`` while the same ``token`` asks again
    (a cache of what the state gives, not a change of it: a state recomputed from its
    lineage, or one without attributes, just makes it again)."""
    box = getattr(state, "__dict__", None)
    if box is None:
        return make()
    got = box.get(f"_memo_{slot}")
    if got is not None and got[0] == token:
        return got[1]
    box[f"_memo_{slot}"] = None  # (the old value let go before the new one is made)
    out = make()
    box[f"_memo_{slot}"] = (token, out)
    return out


def _sets(state: Any, fn: Callable[..., Any], args: tuple[Any, ...], token: str | None) -> Any:
    """``fn(state, *args)``, made once for both passes of :func:`lstsq_sets` (one pass:
    ``token`` None, not kept)."""
    if token is None:
        return fn(state, *args)
    return memo(state, f"lstsq{token}", token, lambda: fn(state, *args))


def _normals(
    state: Any, fn: Callable[..., Any], args: tuple[Any, ...], token: str | None
) -> list[Any]:
    Xs, y = _sets(state, fn, args, token)
    return [[X.T @ X, X.T @ y] for X in Xs]


def _own_lstsq(
    state: Any, fn: Callable[..., Any], args: tuple[Any, ...], token: str | None
) -> list[np.ndarray]:
    Xs, y = _sets(state, fn, args, token)
    return [np.linalg.lstsq(X, y, rcond=None)[0] for X in Xs]


def _sses(
    state: Any, fn: Callable[..., Any], args: tuple[Any, ...], token: str, ths: Sequence[np.ndarray]
) -> list[float]:
    Xs, y = _sets(state, fn, args, token)
    box = getattr(state, "__dict__", None)
    if box is not None:
        box.pop(f"_memo_lstsq{token}", None)  # (the last pass: let go of the columns)
    out = []
    for X, th in zip(Xs, ths, strict=True):
        e = y - X @ th
        out.append(float(e @ e))
    return out


def lstsq_sets(
    runs: Runs, fn: Callable[..., Any], *args: Any, sse: bool = True
) -> tuple[list[np.ndarray], list[float]]:
    """Least squares of the runs' ``y`` on each of several column sets, ``(Xs, y) =
    fn(state, *args)`` stacked: (θ of each, the residual sums of squares of each; empty when
    ``sse`` is False). One run: its own ``np.linalg.lstsq`` (orthogonal, not the normal
    equations' squared condition number); several: the column-scaled normal equations
    summed over the runs (:func:`scaled_solve`). ``fn`` is called once per run (its
    columns kept on the state, :func:`memo`, for the residuals' pass)."""
    import uuid

    tok = uuid.uuid4().hex if sse else None
    if len(runs) == 1:
        ths = runs.map(_own_lstsq, fn, args, tok)[0]
    else:
        ths = [scaled_solve(A, b) for A, b in runs.reduce(_normals, fn, args, tok)]
    return ths, (list(runs.reduce(_sses, fn, args, tok, ths)) if sse else [])


def scaled_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """θ of the normal equations ``A θ = b`` (A = XᵀX, b = Xᵀy), solved column-scaled (the
    minimum-norm least squares of the scaled system)."""
    d = np.sqrt(np.diag(A))
    d = np.where(d > 0, d, 1.0)
    return np.linalg.lstsq(A / np.outer(d, d), b / d, rcond=None)[0] / d


def gram_parts(X: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """One run's part of a Gram on its columns that are not all zero: (mask of those of
    ``X``'s columns, XᵀX and Xᵀr on them, rᵀr); see :func:`union_gram`."""
    nz = np.any(X != 0, axis=0)
    Xn = X[:, nz]
    return nz, Xn.T @ Xn, Xn.T @ r, float(r @ r)


def union_gram(a: tuple[Any, ...], b: tuple[Any, ...]) -> tuple[Any, ...]:
    """Two Gram parts (:func:`gram_parts`) added on the union of their non-zero columns (a
    column zero on a run adds nothing to its Gram): associative, so a reduction gives
    the Gram of the runs stacked on the columns not zero on any run."""
    nz = a[0] | b[0]
    q = int(nz.sum())
    G, g = np.zeros((q, q)), np.zeros(q)
    for part in (a, b):
        pos = np.flatnonzero(part[0][nz])
        G[np.ix_(pos, pos)] += part[1]
        g[pos] += part[2]
    return nz, G, g, a[3] + b[3]


#: The longest residual whose lag products :func:`inflation` forms in one call
#: (the fits of a short run's ranking: thousands of residuals of a few hundred samples, whose
#: lag-by-lag dot products cost their calls more than their arithmetic).
LAGS_AT_ONCE = 1024


def inflation(r: np.ndarray, lags: int = 50) -> float:
    """Variance inflation 1 + 2 Σ ρ_l of an autocorrelated residual (≥ 1)."""
    if r.size < 4:
        return 1.0
    x = r - r.mean()
    d = float(x @ x)
    if d == 0:
        return 1.0
    s = 0.0
    n, K = x.size, min(lags, x.size - 1) - 1   # the lags 1 … K
    if n <= LAGS_AT_ONCE and K > 0:  # a short residual: every lag product in one call
        xp = np.zeros(n + K)                 # (x then K zeros: Σ_t xp[t + k] x[t] is lag k's)
        xp[:n] = x
        for rho in (np.correlate(xp, x, "valid")[1:] / d).tolist():
            if rho <= 0.05:
                break
            s += rho
        return 1.0 + 2.0 * s
    for k in range(1, K + 1):
        rho = float(x[:-k] @ x[k:]) / d
        if rho <= 0.05:
            break
        s += rho
    return 1.0 + 2.0 * s


def inflations(runs: Runs, part: Callable[..., Any], arg: Any, lags: int = 50) -> list[float]:
    """:func:`inflation` of each of the runs' residuals ``part(state, arg)`` (a list, the same
    number on every run) over every run's samples: each run's is one residual, its lag
    products summed within the run, with the mean of all of them. One run: its own at once;
    several: the lag products reduced a block of lags at a time."""
    if len(runs) == 1:  # its own autocorrelation, at once
        return [inflation(r, lags) for r in runs.map(part, arg)[0]]
    # one reduction per block of lags: the raw lag products and the sums their centring
    # needs (Σ (x_t − μ)(x_t+k − μ) = Σ x_t x_t+k − μ (A_k + B_k) + n_k μ², A_k and B_k
    # the sums of the first and the last n_k = n − k samples), the mean with the first
    k0, block = 1, 8  # (the sum stops at the first ρ ≤ 0.05)
    first = runs.reduce(_lags_first, part, arg, k0, block)
    n = [float(f[1]) for f in first]
    mu = [float(f[0]) / m if m else 0.0 for f, m in zip(first, n)]
    c0 = [float(f[2]) - m * u * u for f, m, u in zip(first, n, mu)]
    Ls = [max(1, min(lags, int(m) - 1)) for m in n]
    live = [m >= 4 and d > 0 for m, d in zip(n, c0)]
    acc = [0.0] * len(first)
    sums = [f[3:] for f in first]
    while True:
        for i, cs in enumerate(sums):
            if not live[i]:
                continue
            for j in range(block):
                k = k0 + j
                if k >= Ls[i]:
                    live[i] = False
                    break
                p, A, B, nk = cs[4 * j : 4 * j + 4]
                rho = (float(p) - mu[i] * (float(A) + float(B)) + float(nk) * mu[i] ** 2) / c0[i]
                if rho <= 0.05:
                    live[i] = False
                    break
                acc[i] += rho
        k0 += block
        if not any(live):
            break
        sums = runs.reduce(_lags_block, part, arg, live, k0, block)
    return [1.0 + 2.0 * a for a in acc]


def _raw_lags(x: np.ndarray, ks: range) -> np.ndarray:
    """(Σ x_t x_t+k, the sums of the first and the last n − k samples, n − k) per lag k."""
    out = []
    for k in ks:
        if k < x.size:
            out += [
                float(x[: x.size - k] @ x[k:]),
                float(x[: x.size - k].sum()),
                float(x[k:].sum()),
                float(x.size - k),
            ]
        else:
            out += [0.0, 0.0, 0.0, 0.0]
    return np.array(out)


def _lags_first(state: Any, part: Any, arg: Any, k0: int, block: int) -> list[np.ndarray]:
    """A run's residuals' sums, sizes, sums of squares and first block of lags."""
    return [
        np.concatenate(
            [[float(r.sum()), float(r.size), float(r @ r)], _raw_lags(r, range(k0, k0 + block))]
        )
        for r in part(state, arg)
    ]


def _lags_block(
    state: Any, part: Any, arg: Any, live: Sequence[bool], k0: int, block: int
) -> list[np.ndarray]:
    """A run's residuals' next block of lags (zeros for those done)."""
    return [
        _raw_lags(r, range(k0, k0 + block)) if ok else np.zeros(4 * block)
        for r, ok in zip(part(state, arg), live, strict=True)
    ]
