"""The weighted least-squares core of :class:`~.identify.Identifier`: Grams and solves.

The candidate columns on the fitting grid are kept by candidate, on the channels each touches
(:attr:`~.library.Candidate.Xc`: most candidates act on one channel, so they take N × (their
parameters per channel), not N × m × p); the normal equations are accumulated channel by
channel on the columns that touch each channel: per channel XᵀX, Xᵀr₀ and r₀ᵀr₀ for the
training and the held-out part, unweighted, and their weighted sums. Every fit
(:meth:`GramSolver._solve`) then costs O(p²) per channel, whatever the run length: its
per-channel χ² and RMS come from the Grams; the standard errors are the sandwich of the
per-channel Grams, each channel with its own residual variance and the autocorrelation
inflation of its own training residual (read on the channels the fit touches). The nonlinear
refinements solve from the same Grams: the payload's Gauss-Newton steps and the ratio score
need only the cross products of the added columns with a new column or residual
(:meth:`GramSolver._cross_part`), the Stribeck covariance with its velocity free one extra column
on one channel. No dense (N, m, p) stack is formed, and a channel's columns are formed
:data:`GRAM_BYTES` at a time (by pieces of the fitting grid; one piece for a short run).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .bounds import bounded, link_reach, violations, within_bounds
from .parts import _with_layout
from .stats import Runs, inflations, lstsq_sets, memo, union_gram

#: Bytes of one channel's columns formed at once, by fitting-grid pieces, for its Grams and
#: cross products (a long run's channel with the link-level candidates has hundreds).
GRAM_BYTES = 1 << 25

#: The largest condition number of a fit's scaled normal matrix solved by the bordered update
#: (:meth:`GramSolver._border_solve`); above it the fit is solved from scratch, as every
#: truncated one: the two agree to 1e-9 only while eps·cond² is well below it (the
#: eigenvalue pseudo-inverse of the solve from scratch rounds so; tests/
#: test_diagnose_same_results.py passes with 3e2, not with 1e3).
BORDER_COND = 3e2

#: The fewest columns of the current model for which a candidate's fit is the bordered update
#: of the model's (below, the update's eigenvalues cost as much as a solve from scratch).
BORDER_MIN = 20

#: Bytes of factored candidates' blocks kept by :meth:`GramSolver._block`.
BLOCK_CACHE_BYTES = 1 << 25

#: The fewest fitting-grid samples in a piece of :data:`GRAM_BYTES`.
GRAM_MIN_ROWS = 4096


@dataclass
class _Fit:
    keys: list[str]
    theta: np.ndarray
    sd: np.ndarray
    sse_train_w: float
    sse_held_w: float
    rms_train: float
    rms_held: float
    cond: float
    collinear: bool
    dropped: int
    chi2_train: np.ndarray | None = None
    chi2_held: np.ndarray | None = None
    #: (p,) the parameters held at their physical bound (zero; :mod:`~.bounds`), and why
    fixed: np.ndarray | None = None
    bounds: tuple[str, ...] = ()


class GramSolver:
    """Mixin of :class:`~.identify.Identifier`: the stacked columns, Grams and solves, and
    the sums over the runs fitted together (:attr:`_runs`, :mod:`~.stats`)."""

    _parts: Runs
    _counts: dict[str, int]
    run_: Any
    candidates_: dict[str, Any]
    w_: np.ndarray
    cond_limit: float
    _fl: np.ndarray
    _fl_held: np.ndarray
    _base_fit: np.ndarray
    #: Solve every fit from scratch (:meth:`_gram_solve`), not a candidate's by the bordered
    #: update of the current model's (:meth:`_border_solve`): the reference the fast scores
    #: are checked against (tests/test_diagnose_same_results.py).
    _fresh_scores: bool = False
    #: Fit under the physical bounds of the candidates (:mod:`~.bounds`); False: the
    #: unconstrained least squares (the check of the bounded fit).
    _bounded: bool = True

    # ------------------------------------------------------------------ linear algebra
    def _assemble(self, channels: Sequence[int] | None = None) -> None:
        """Lay out the columns of all linear candidates (global column indices) and
        accumulate the Grams, channel by channel on the columns that touch each channel;
        ``channels``: only those channels' Grams are recomputed (the columns of candidates on
        them changed, not their widths)."""
        run = self.run_
        if channels is not None:
            ks = [int(k) for k in channels]
            for k, parts in zip(ks, self._channel_parts(ks)[0]):
                self._add_gram(k, self._pc[k], -1.0)  # out with the old columns' Grams
                self._pc[k] = self._add_gram(k, parts, 1.0)
            return
        keys = [k for k, c in self.candidates_.items() if c.width]
        m = len(run.cmap.inputs)
        slices: dict[str, slice] = {}
        off = 0
        touching: list[list[str]] = [[] for _ in range(m)]  # candidates on each channel
        for k in keys:
            c = self.candidates_[k]
            slices[k] = slice(off, off + c.width)
            off += c.width
            for ch in c.channels:
                touching[ch].append(k)
        self._slices = slices
        self._p = off
        self._touching = touching
        self._update(_with_layout, slices, touching, off, self.w_)  # (and their r0)
        p = off
        self._At, self._bt = np.zeros((p, p)), np.zeros(p)
        self._Ah, self._bh = np.zeros((p, p)), np.zeros(p)
        # Grams channel by channel on the columns that touch the channel (most candidates act
        # on one): per channel (nz, XᵀX, Xᵀr0, r0ᵀr0) for train and held-out, unweighted;
        # the weighted totals are their sums. Only one channel's columns at a time.
        self._pc: list[tuple[np.ndarray, tuple[Any, ...], tuple[Any, ...]]] = []
        parts, tot = self._channel_parts(range(m), totals=True)
        for k, part in enumerate(parts):
            self._pc.append(self._add_gram(k, part, 1.0))
        self._ct, self._ch = tot

    def _channel_parts(
        self, ks: Sequence[int], totals: bool = False
    ) -> tuple[list[tuple[np.ndarray, tuple[Any, ...], tuple[Any, ...]]], list[float] | None]:
        """(nz, (XᵀX, Xᵀr0, r0ᵀr0) train, held-out) of the channels ``ks`` on their columns
        that are not zero (on any run), summed over the runs (:attr:`_runs`; a column zero
        on a run adds nothing to its Grams, :func:`_union_channels`); with ``totals``, and
        the weighted r0ᵀr0 of the training and the held-out part (else None)."""
        parts, tot = self._runs.reduce(
            _channel_grams, [int(k) for k in ks], bool(totals), combine=_union_channels
        )
        return [(gidx[nz], pt, ph) for gidx, nz, pt, ph in parts], tot

    def _add_gram(
        self, k: int, parts: tuple[np.ndarray, tuple[Any, ...], tuple[Any, ...]], sign: float
    ) -> tuple[np.ndarray, tuple[Any, ...], tuple[Any, ...]]:
        """Add channel k's Grams ``(nz, train, held-out)`` to the weighted totals with
        ``sign`` (-1: the stored ones taken out); returns them."""
        self._gram_version = getattr(self, "_gram_version", 0) + 1  # the solves' memo key
        nz, pt, ph = parts
        ix = np.ix_(nz, nz)
        w2 = sign * self.w_[k] ** 2
        for (G, g, _c), A, b in zip((pt, ph), (self._At, self._Ah), (self._bt, self._bh)):
            A[ix] += w2 * G
            b[nz] += w2 * g
        return parts

    def _width(self, k: int, keys: Sequence[str] | None = None) -> int:
        """The number of columns on channel k (of ``keys``: see :meth:`_channel_columns`)."""
        want = None if keys is None else set(keys)
        return sum(
            self.candidates_[key].width for key in self._touching[k] if want is None or key in want
        )

    def _pieces(self, q: int) -> list[slice]:
        """Pieces of the fitting grid in which q columns take at most :data:`GRAM_BYTES`
        (at least :data:`GRAM_MIN_ROWS` samples; one piece for a short run)."""
        N = int(self.run_.fit_index.size)
        step = max(GRAM_MIN_ROWS, GRAM_BYTES // (8 * max(int(q), 1)))
        if N <= step:
            return [slice(0, N)]
        return [slice(a, min(N, a + step)) for a in range(0, N, step)]

    def _channel_columns(
        self, k: int, keys: Sequence[str] | None = None, at: slice = slice(None)
    ) -> tuple[np.ndarray, np.ndarray]:
        """(the columns on channel k of every candidate that touches it, or of those among
        ``keys``, (N, q) (at the fitting-grid samples ``at``, a slice); their global column
        indices (q,)), in layout order."""
        blocks, idx = [], []
        want = None if keys is None else set(keys)
        for key in self._touching[k]:
            if want is not None and key not in want:
                continue
            c = self.candidates_[key]
            blocks.append(self._block(key, int(np.searchsorted(c.channels, k)), at))
            sl = self._slices[key]
            idx.append(np.arange(sl.start, sl.stop))
        if not blocks:
            a0, a1, _ = at.indices(int(self.run_.fit_index.size))
            return np.zeros((max(a1 - a0, 0), 0)), np.zeros(0, dtype=int)
        if len(blocks) == 1:
            return blocks[0], idx[0]
        return np.concatenate(blocks, axis=1), np.concatenate(idx)

    def _block(self, key: str, j: int, at: slice) -> np.ndarray:
        """``candidates_[key].block(j, at)``, kept (read-only) for a factored candidate (the
        link-level kinds: its block is gathered from the shared regressor, summed over the
        joints and mapped at every call; the inertial one's at every fit of every rung after
        it), while its factors are the same object (a new placement or build makes new
        ones) and the kept blocks stay under :data:`BLOCK_CACHE_BYTES`; the same array."""
        c = self.candidates_[key]
        fac = c.__dict__.get("_fac")
        if fac is None:   # (columns kept whole: the block is a view of them)
            return c.block(j, at)
        box = self.__dict__.setdefault("_blocks", {})
        ck = (key, j, at.start, at.stop, at.step)
        got = box.get(ck)
        if got is not None and got[0] is fac:
            return got[1]
        out = c.block(j, at)
        size = sum(v[1].nbytes for v in box.values())
        if size + out.nbytes <= BLOCK_CACHE_BYTES:
            out.setflags(write=False)
            box[ck] = (fac, out)
        return out

    def _cross_part(
        self,
        keys: Sequence[str],
        Z: np.ndarray,
        rows: np.ndarray,
        channels: Sequence[int] | None = None,
    ) -> np.ndarray:
        """This run's weighted cross products ``Σ_k w_k² X_kᵀ Z_k`` over the sample ``rows``
        (a mask or indices of its fitting grid) of the columns of ``keys`` (in the order of
        :meth:`_idx`) and ``Z`` (N, m, q), per channel on the columns that touch it
        (``channels``: only those channels; default every channel): (p_keys, q); summed
        over the runs, with ``Z`` the residual r[:, :, None] the right-hand side of the
        normal equations."""
        idx = self._idx(keys)
        pos = np.full(self._p, -1)
        pos[idx] = np.arange(idx.size)
        out = np.zeros((idx.size, Z.shape[2]))
        rows = np.asarray(rows)
        whole = rows.dtype != bool and bool(np.any(np.diff(rows) <= 0))  # (repeated rows)
        for k in range(Z.shape[1]) if channels is None else channels:
            at = self._pieces(self._width(int(k), keys))
            if len(at) == 1 or whole:
                Xs, gidx = self._channel_columns(int(k), keys)
                if gidx.size:
                    out[pos[gidx]] += self.w_[k] ** 2 * (Xs[rows].T @ Z[rows, k, :])
                continue
            mask = np.zeros(Z.shape[0], dtype=bool)  # the rows, piece by piece
            mask[rows] = True
            acc = None
            for r in at:
                Xs, gidx = self._channel_columns(int(k), keys, at=r)
                if gidx.size == 0:
                    break
                mr = mask[r]
                x = Xs[mr].T @ Z[r][mr, k, :]
                acc = x if acc is None else acc + x
            if acc is not None:
                out[pos[gidx]] += self.w_[k] ** 2 * acc
        return out

    def _gram_solve(self, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """θ of the normal equations ``A θ = b``, column-scaled and truncated where the
        scaled A's condition number passes ``cond_limit`` (minimum norm in the directions
        that are not identifiable); also ``Cinv`` (the scaled pseudo-inverse), ``d`` (the
        scales), ``keep``, ``V`` (eigenvectors), ``cond`` and ``wmax`` (the scaled A's largest
        eigenvalue)."""
        d = np.sqrt(np.diag(A))
        d = np.where(d > 0, d, 1.0)
        C = A / np.outer(d, d)
        wv, V = np.linalg.eigh(C)
        wmax = float(wv.max())
        keep = wv > wmax / self.cond_limit**2
        cond = math.sqrt(wmax / max(float(wv.min()), 1e-300))
        Cinv = (V[:, keep] / wv[keep]) @ V[:, keep].T
        theta = (Cinv @ (b / d)) / d
        return theta, {"Cinv": Cinv, "d": d, "keep": keep, "V": V, "cond": cond, "wmax": wmax}

    def _border_solve(
        self, A: np.ndarray, b: np.ndarray, base: tuple[np.ndarray, dict[str, Any]]
    ) -> tuple[np.ndarray, dict[str, Any]] | None:
        """:meth:`_gram_solve` of ``A θ = b`` (n, n) whose first p₀ columns are a fit already
        solved (``base``, its result: the current model of a rung), by the bordered
        (Schur-complement) update of its scaled inverse with the k = n − p₀ new columns,
        O(p₀²k + k³) beside the eigenvalues: E = C₀⁻¹B, S = D − BᵀE, C⁻¹ = [[C₀⁻¹ + E S⁻¹Eᵀ,
        −E S⁻¹], [−S⁻¹Eᵀ, S⁻¹]]. The eigenvalues of the scaled A (without vectors) give the
        condition number as in :meth:`_gram_solve`; None (solve from scratch) where the base
        has fewer than :data:`BORDER_MIN` columns, or the base or this fit has a condition
        number above :data:`BORDER_COND`: a truncated fit (the minimum-norm solution needs
        the eigenvectors) or one whose rounding differs from the solve from scratch by more
        than 1e-9 (the pseudo-inverse from the eigenvalues itself rounds as eps·cond²).

        Returns
        -------
        tuple or None
            θ (n,) and the dict of :meth:`_gram_solve` (``V`` None: nothing is truncated).
        """
        sv0 = base[1]
        p0 = sv0["d"].size
        if p0 < BORDER_MIN or not sv0["keep"].all() or sv0["cond"] > BORDER_COND:
            return None  # (the bordered matrix's condition number is no smaller)
        d = np.sqrt(np.diag(A))
        d = np.where(d > 0, d, 1.0)
        C = A / np.outer(d, d)
        Ci0, B = sv0["Cinv"], C[:p0, p0:]
        E = Ci0 @ B
        S = C[p0:, p0:] - B.T @ E
        # S⁻¹ is a block of C⁻¹ and C₀ one of C: λmin(C) ≤ λmin(S), λmax(C) ≥ λmax(C₀), so a
        # new column nearly in the model's span is sent to the solve from scratch before the
        # eigenvalues of C are computed
        smin = float(np.linalg.eigvalsh(S).min())
        if smin <= 0.0 or sv0["wmax"] / smin > BORDER_COND**2:
            return None
        wv = np.linalg.eigvalsh(C)
        wmax = float(wv.max())
        cond = math.sqrt(wmax / max(float(wv.min()), 1e-300))
        if cond > BORDER_COND:
            return None
        Si = np.linalg.inv(S)
        ESi = E @ Si
        Cinv = np.block([[Ci0 + ESi @ E.T, -ESi], [-ESi.T, Si]])
        z = Cinv @ (b / d)  # refined once: to the rounding of a solve from scratch
        z += Cinv @ (b / d - C @ z)
        theta = z / d
        keep = np.ones(d.size, dtype=bool)
        return theta, {"Cinv": Cinv, "d": d, "keep": keep, "V": None, "cond": cond, "wmax": wmax}

    def _columns_times(
        self, keys: Sequence[str], theta: np.ndarray, channels: Sequence[int] | None = None
    ) -> np.ndarray:
        """The linear prediction ``X[:, :, idx(keys)] @ theta`` (N, m) [channel units],
        candidate by candidate on the channels each touches (``channels``: only those are
        computed, the others are zero)."""
        N = self.run_.fit_index.size
        m = len(self.run_.cmap.inputs)
        out = np.zeros((N, m))
        off = 0
        want = None if channels is None else set(int(c) for c in channels)
        for key in keys:
            c = self.candidates_[key]
            th = np.asarray(theta[off : off + c.width], dtype=float)
            off += c.width
            for j, ch in enumerate(c.channels):
                if want is None or int(ch) in want:
                    for r in self._pieces(c.width):
                        out[r, ch] += self._block(key, j, r) @ th
        return out

    def _fits_times(
        self, fits: Sequence[tuple[Sequence[str], np.ndarray, Sequence[int]]]
    ) -> dict[int, np.ndarray]:
        """:meth:`_columns_times` of several fits ``(keys, θ, channels)`` at once: {channel:
        (N, len(fits)) the fits' predictions on it, column i fit i's (zero where fit i does
        not ask for it)}. A candidate's block on a channel is multiplied once by the θ of
        every fit that has it (a ranking's fits share the current model's columns), the
        products added key by key in each fit's order."""
        nf = len(fits)
        Th = np.zeros((self._p, nf))   # the fits' θ side by side
        jobs: dict[tuple[str, int], list[int]] = {}
        for i, (keys, theta, channels) in enumerate(fits):
            Th[self._idx(keys), i] = theta
            want = {int(ch) for ch in channels}
            for key in keys:
                for j, ch in enumerate(self.candidates_[key].channels):
                    if int(ch) in want:
                        jobs.setdefault((key, j), []).append(i)
        N, out = self.run_.fit_index.size, {}
        for (key, j), cols in jobs.items():
            c = self.candidates_[key]
            acc = out.setdefault(int(c.channels[j]), np.zeros((N, nf)))
            every = len(cols) == nf
            T = Th[self._slices[key]] if every else Th[self._slices[key]][:, cols]
            for r in self._pieces(c.width):
                if every:
                    acc[r] += self._block(key, j, r) @ T
                else:
                    acc[r, cols] += self._block(key, j, r) @ T
        return out

    def _dense(self, keys: Sequence[str]) -> np.ndarray:
        """The dense columns ``X[:, :, idx(keys)]`` (N, m, p_keys) of a few candidates: the
        reference the compact columns are checked against (every solve works from the
        per-channel Grams and :meth:`_cross_part`, none from this stack)."""
        N = self.run_.fit_index.size
        m = len(self.run_.cmap.inputs)
        out = np.zeros((N, m, sum(self.candidates_[k].width for k in keys)))
        off = 0
        for key in keys:
            c = self.candidates_[key]
            out[:, c.channels, off : off + c.width] = c.Xc
            off += c.width
        return out

    def _sse_channels(self, idx: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, ...]:
        """Unweighted residual sums of squares per channel (train, held-out) of the fit
        ``theta`` on the columns ``idx``, from the per-channel Grams."""
        th = np.zeros(self._p)
        th[idx] = theta
        out = np.zeros((2, len(self._pc)))
        for k, (nz, *parts) in enumerate(self._pc):
            tk = th[nz]
            for i, (G, g, c) in enumerate(parts):
                out[i, k] = max(c - 2.0 * tk @ g + tk @ G @ tk, 0.0)
        return out[0], out[1]

    def _train_inflation(
        self, keys: Sequence[str], theta: np.ndarray, channels: Sequence[int]
    ) -> dict[int, float]:
        """{channel: the variance inflation of the autocorrelation of its training residual
        after the fit ``theta`` of ``keys``} (:func:`~.stats.inflation`)."""
        memo = getattr(self, "_nu_memo", {})
        got = [memo.get((tuple(keys), int(k))) for k in channels]
        tb = theta.tobytes()   # (the same θ to the bit: a bytes comparison, not array_equal)
        if all(g is not None and g[0] == tb for g in got):
            return {int(k): g[1] for k, g in zip(channels, got)}  # (fetched with others)
        nus = self._inflations(fits=[(tuple(keys), theta, [int(k) for k in channels])])
        return {int(k): nu for k, nu in zip(channels, nus)}

    def _fetch_inflations(self, keysets: Sequence[Sequence[str]], group: int = 16) -> None:
        """The training-residual inflations of the fits of every key set in ``keysets``, on
        the channels each touches, reduced over the runs ``group`` fits at a time (one
        reduction per fit otherwise) and kept for :meth:`_train_inflation` with the fit's θ
        (the same numbers: each residual's own inflation)."""
        memo: dict[tuple[tuple[str, ...], int], tuple[bytes, float]] = {}
        self._nu_memo = memo
        for i in range(0, len(keysets), group):
            want: list[tuple[tuple[str, ...], int, np.ndarray]] = []
            fits = []
            for ks in keysets[i : i + group]:
                if not len(ks):
                    continue
                f = self._solve(ks, full=False)
                touched = sorted({int(ch) for k in ks for ch in self.candidates_[k].channels})
                fits.append((tuple(ks), f.theta, touched))
                want += [(tuple(ks), k, f.theta) for k in touched]
            for (ks, k, th), nu in zip(want, self._inflations(fits=fits)):
                memo[(ks, k)] = (th.tobytes(), nu)

    def _inflations(
        self,
        *,
        fits: Sequence[tuple[tuple[str, ...], np.ndarray, Sequence[int]]] | None = None,
        part: Any = None,
        arg: Any = None,
        lags: int = 50,
    ) -> list[float]:
        """:func:`~.stats.inflation` of each residual over every run's samples (each run's is one
        residual: lag products are summed within the runs, with the mean of all of them):
        of the training residuals on the channels of each fit of ``fits`` ((keys, θ,
        channels)), or of the residuals ``part(state, arg)`` (a list), computed from each
        run's state."""
        if fits is not None:
            part, arg = _fit_residuals, fits
        return inflations(self._runs, part, arg, lags)

    def _meat(
        self, keys: Sequence[str], idx: np.ndarray, theta: np.ndarray, var: np.ndarray
    ) -> np.ndarray:
        """The middle of the sandwich covariance ``A⁻¹ B A⁻¹`` of the weighted fit ``theta``
        on the columns ``idx`` of ``keys``: B = Σ_k w_k⁴ σ_k² ν_k X_kᵀX_k over the channels the
        columns touch (the others add nothing), σ_k² = ``var[k]`` the channel's residual
        variance [channel units²] and ν_k the variance inflation of the autocorrelation of
        its own training residual; with one whitened variance and no autocorrelation on every
        channel this is σ² A, the homoscedastic covariance."""
        pos = np.full(self._p, -1)
        pos[idx] = np.arange(idx.size)
        touched = sorted({int(ch) for k in keys for ch in self.candidates_[k].channels})
        nus = self._train_inflation(keys, theta, touched)
        B = np.zeros((idx.size, idx.size))
        for k in touched:
            nz, (G, _g, _c), _held = self._pc[k]
            sel = np.flatnonzero(pos[nz] >= 0)
            if sel.size == 0:
                continue
            ib = pos[nz[sel]]
            B[ib[:, None], ib] += self.w_[k] ** 4 * var[k] * nus[k] * G[sel[:, None], sel]
        return B

    def _idx(self, keys: Sequence[str]) -> np.ndarray:
        if not keys:
            return np.zeros(0, dtype=int)
        return np.concatenate(
            [np.arange(self._slices[k].start, self._slices[k].stop) for k in keys]
        )

    def _solve(self, keys: Sequence[str], *, full: bool = True) -> _Fit:
        """Weighted LS on the train part for the columns of ``keys`` (truncated if collinear)."""
        idx = self._idx(keys)
        if idx.size == 0:  # the baseline: its residual's sums over the runs
            (st, nt), (sh, nh), c2t, c2h = self._runs.reduce(
                _baseline_sums, self._fl, self._fl_held
            )
            ws = self.run_.white_step
            return _Fit(
                [],
                np.zeros(0),
                np.zeros(0),
                self._ct,
                self._ch,
                float(np.sqrt(float(st / nt) if nt else math.nan)),
                float(np.sqrt(float(sh / nh) if nh else math.nan)),
                1.0,
                False,
                0,
                c2t / ws,
                c2h / ws,
            )
        # the same keys on the same Grams solve alike: kept until the Grams change (the
        # ranking's inflations and the ladder's simplification solve each set twice)
        memo = self.__dict__.setdefault("_solve_memo", {})
        ver = getattr(self, "_gram_version", 0)
        if memo.get("version") != ver:
            memo.clear()
            memo["version"] = ver
        fk = ("fit", tuple(keys))   # the fit and its sums of squares, kept alike (the
        if fk not in memo:          # ranking asks first without, then with the stds)
            A = self._At[idx[:, None], idx]   # (index arrays: np.ix_'s gather, less cost)
            b = self._bt[idx]
            if tuple(keys) not in memo:
                base = memo.get(tuple(keys[:-1])) if len(keys) > 1 else None
                got = (None if base is None or self._fresh_scores
                       else self._border_solve(A, b, base))
                memo[tuple(keys)] = got or self._gram_solve(A, b)
            theta, sv = memo[tuple(keys)]
            theta = theta.copy()
            fixed, why = None, ()
            if self._bounded:
                got = self._active_set(keys, A, b, theta, memo)
                if got is not None:
                    theta, sv, fixed, why = got
            sse_t = self._ct - 2 * theta @ b + theta @ A @ theta
            Ah, bh = self._Ah[idx[:, None], idx], self._bh[idx]
            sse_h = self._ch - 2 * theta @ bh + theta @ Ah @ theta
            memo[fk] = (theta, sv, fixed, why, sse_t, sse_h, *self._sse_channels(idx, theta))
        theta, sv, fixed, why, sse_t, sse_h, st, sh = memo[fk]
        theta = theta.copy()
        fixed = None if fixed is None else fixed.copy()
        free = np.ones(idx.size, bool) if fixed is None else ~fixed
        Cinv, d, keep, V, cond = sv["Cinv"], sv["d"], sv["keep"], sv["V"], sv["cond"]
        run = self.run_
        ws = run.white_step
        c2t, c2h = st / self._fl**2 / ws, sh / self._fl_held**2 / ws
        m = len(st)
        nt, nh = self._counts["train"], self._counts["held"]
        if not full:
            return _Fit(
                list(keys),
                theta,
                np.full(idx.size, np.nan),
                float(sse_t),
                float(sse_h),
                math.nan,
                math.nan,
                cond,
                bool((~keep).any()),
                int((~keep).sum()),
                c2t,
                c2h,
                fixed,
                why,
            )
        dof = max(1, nt * m - int(keep.sum()))
        Ainv = Cinv / np.outer(d, d)
        var = st * (nt * m / dof / max(nt, 1))
        cov = Ainv @ self._meat(keys, idx[free], theta, var) @ Ainv
        sd_f = np.sqrt(np.clip(np.diag(cov), 0, None))
        if (~keep).any():  # directions not identifiable: no std for the columns involved
            bad = np.abs(V[:, ~keep]).max(axis=1) > 0.1
            sd_f[bad] = np.nan
        sd = np.full(idx.size, np.nan)  # (none for a parameter held at its bound)
        sd[free] = sd_f
        return _Fit(
            list(keys),
            theta,
            sd,
            float(sse_t),
            float(sse_h),
            math.sqrt(st.sum() / max(nt * m, 1)),
            math.sqrt(sh.sum() / max(nh * m, 1)),
            cond,
            bool((~keep).any()),
            int((~keep).sum()),
            c2t,
            c2h,
            fixed,
            why,
        )

    def _reach(self, c: Any) -> float:
        """A payload candidate's reach [m] (:func:`~.bounds.link_reach`; inf for others)."""
        if c.kind != "payload" or "frame" not in c.extra:
            return math.inf
        box = self.__dict__.setdefault("_reaches", {})
        f = c.extra["frame"]
        if f not in box:
            box[f] = link_reach(self.robot.model, f)  # type: ignore[attr-defined]
        return box[f]

    def _active_set(
        self, keys: Sequence[str], A: np.ndarray, b: np.ndarray, theta: np.ndarray, memo: dict
    ) -> tuple[np.ndarray, dict[str, Any], np.ndarray, tuple[str, ...]] | None:
        """The fit ``A θ = b`` of ``keys`` under their physical bounds (:mod:`~.bounds`),
        from the unconstrained ``theta``: the parameters beyond a bound held at it (zero),
        the others refitted, until none is beyond. None when the unconstrained fit is
        physical; else (θ (p,) with zeros where held, the solve's dict (of the free
        columns), the mask held (p,), why)."""
        if within_bounds(self.candidates_, keys, theta, self._reach, memo):
            return None
        fixed = np.zeros(theta.size, bool)
        why: list[str] = []
        sv = None
        for _ in range(theta.size):
            new = np.zeros(theta.size, bool)
            off = 0
            for key in keys:
                c = self.candidates_[key]
                if bounded(c):
                    f, w = violations(c, theta[off : off + c.width], self._reach(c))
                    f &= ~fixed[off : off + c.width]
                    if f.any():
                        new[off : off + c.width] = f
                        why += w
                off += c.width
            if not new.any():
                break
            fixed |= new
            mk = ("bounded", tuple(keys), fixed.tobytes())
            if mk not in memo:
                free = ~fixed
                memo[mk] = (
                    self._gram_solve(A[np.ix_(free, free)], b[free]) if free.any() else (
                        np.zeros(0), {"Cinv": np.zeros((0, 0)), "d": np.ones(0), "cond": 1.0,
                                      "keep": np.zeros(0, bool), "V": np.zeros((0, 0)),
                                      "wmax": 0.0}))
            th_f, sv = memo[mk]
            theta = np.zeros(theta.size)
            theta[~fixed] = th_f
        if sv is None:
            return None
        return theta, sv, fixed, tuple(why)

    # ------------------------------------------------------------------ sums over the runs
    @property
    def _runs(self) -> Runs:
        """The runs fitted together, each run's state where it lives (:mod:`~.parts`); one
        run: the only one of a :class:`~.stats.LocalRuns`."""
        return self._parts

    def _reduce(self, fn: Any, *args: Any, combine: Any = None) -> Any:
        """``fn(state, *args)`` of every run's state, summed over the runs (or combined by
        ``combine``)."""
        if combine is None:
            return self._runs.reduce(fn, *args)
        return self._runs.reduce(fn, *args, combine=combine)

    def _update(self, fn: Any, *args: Any) -> None:
        """Every run's state becomes ``fn(state, *args)`` (:meth:`~.stats.Runs.update`); what
        was kept of the old states (:meth:`_kept`) is let go."""
        self._runs.update(fn, *args)
        self.__dict__.pop("_kept_views", None)

    def _kept(self, key: Any, make: Any) -> Any:
        """``make()`` (something brought here from the runs' states), kept until the states
        change (:meth:`_update`): what the caller reads once the runs are gone (a Dask
        client closed after :func:`~.runs.shards.fit_shards`)."""
        box = self.__dict__.setdefault("_kept_views", {})
        if key not in box:
            box[key] = make()
        return box[key]

    def _memo(self, slot: str, token: Any, make: Any) -> Any:
        """``make()`` of this run, kept in ``slot`` while ``token`` asks again
        (:func:`~.stats.memo`: the working arrays of a placement or a search)."""
        return memo(self, slot, token, make)

    def _forget(self, slot: str) -> None:
        """Let go of the working arrays kept in ``slot`` (:meth:`_memo`)."""
        self.__dict__.pop(f"_memo_{slot}", None)

    def _lstsq_of(
        self, fn: Any, *args: Any, sse: bool = True
    ) -> tuple[list[np.ndarray], list[float]]:
        """Least squares of the runs' ``(Xs, y) = fn(state, *args)`` stacked
        (:func:`~.stats.lstsq_sets`)."""
        return lstsq_sets(self._runs, fn, *args, sse=sse)

    def _collinear_with(self, key: str, others: Sequence[str]) -> list[str]:
        """Added groups whose columns explain ≥ 99 % of the candidate's columns (train): the
        fraction of each column's training sum of squares that the group's least squares
        (minimum norm, rcond 1e-12) explains. The groups' pseudo-inverses are kept while the
        Grams and ``others`` are the same (a ranking asks it of every collinear candidate)."""
        if not others:
            return []
        memo = self.__dict__.setdefault("_collinear_memo", {})
        mk = (getattr(self, "_gram_version", 0), tuple(others))
        if memo.get("key") != mk:
            blocks = [self._idx([o]) for o in others]
            I = np.concatenate(blocks)
            P = np.zeros((I.size, I.size))
            at = np.cumsum([0] + [b.size for b in blocks])
            for b, a0, a1 in zip(blocks, at[:-1], at[1:]):
                try:
                    P[a0:a1, a0:a1] = np.linalg.pinv(self._At[b[:, None], b], rcond=1e-12,
                                                     hermitian=True)
                except np.linalg.LinAlgError:
                    P[a0:a1, a0:a1] = np.nan  # (not judged: not collinear with it)
            memo.clear()
            memo.update(key=mk, I=I, P=P, at=at[:-1])
        ic = self._idx([key])
        B = self._At[memo["I"][:, None], ic]
        cc = self._At[ic, ic]
        expl = np.add.reduceat(B * (memo["P"] @ B), memo["at"], axis=0) / np.where(cc > 0, cc, 1)
        return [o for o, e in zip(others, expl) if np.any(e > 0.99)]


# ---------------------------------------------------------------------------- per-run parts
def _channel_grams(
    ident: Any, ks: Sequence[int], totals: bool
) -> tuple[list[tuple[Any, ...]], list[float] | None]:
    """A run's part of :meth:`GramSolver._channel_parts`: per channel of ``ks`` (its columns'
    global indices, the mask of those not zero on this run, (XᵀX, Xᵀr0, r0ᵀr0) of the
    training and the held-out part on them), and the weighted r0ᵀr0 of both parts."""
    run, r0 = ident.run_, ident._r0
    out = []
    for k in ks:
        at = ident._pieces(ident._width(int(k)))
        if len(at) == 1:  # on the non-zero columns
            Xs, gidx = ident._channel_columns(int(k))
            nzm = np.any(Xs != 0, axis=0)
            Xs = Xs[:, nzm]
            parts = []
            for part in (run.train, run.held):
                Xp, rp = Xs[part], r0[part, int(k)]
                parts.append((Xp.T @ Xp, Xp.T @ rp, float(rp @ rp)))
        else:  # summed over the pieces on every column, then the non-zero ones kept
            acc: list[list[Any]] = []
            for r in at:
                Xs, gidx = ident._channel_columns(int(k), at=r)
                if not acc:
                    q = Xs.shape[1]
                    nzm = np.zeros(q, dtype=bool)
                    acc = [[np.zeros((q, q)), np.zeros(q), 0.0] for _ in range(2)]
                nzm |= np.any(Xs != 0, axis=0)
                for a, part in zip(acc, (run.train[r], run.held[r])):
                    Xp, rp = Xs[part], r0[r][part, int(k)]
                    a[0] += Xp.T @ Xp
                    a[1] += Xp.T @ rp
                    a[2] += float(rp @ rp)
                del Xs
            ix = np.ix_(nzm, nzm)
            parts = [(G[ix], g[nzm], c) for G, g, c in acc]
        out.append((gidx, nzm, parts[0], parts[1]))
    if not totals:
        return out, None
    w = ident.w_[None, :]
    return out, [float(np.sum((r0[run.train] * w) ** 2)), float(np.sum((r0[run.held] * w) ** 2))]


def _union_channels(
    a: tuple[list[tuple[Any, ...]], list[float] | None],
    b: tuple[list[tuple[Any, ...]], list[float] | None],
) -> tuple[list[tuple[Any, ...]], list[float] | None]:
    """Two runs' :func:`_channel_grams` added, each channel's on the union of the columns not
    zero on either (entry by entry the sum of the two, in this order: a fold of these is
    the runs' Grams summed in run order)."""
    out = []
    for (gidx, nza, *pa), (_, nzb, *pb) in zip(a[0], b[0], strict=True):
        both = [union_gram((nza, *x), (nzb, *y)) for x, y in zip(pa, pb, strict=True)]
        out.append((gidx, both[0][0], both[0][1:], both[1][1:]))
    tot = None if a[1] is None else [a[1][0] + b[1][0], a[1][1] + b[1][1]]
    return out, tot


def _fit_residuals(
    ident: Any, fits: Sequence[tuple[tuple[str, ...], np.ndarray, Sequence[int]]]
) -> list[np.ndarray]:
    """A run's training residuals of the fits ``fits`` ((keys, θ, channels)), on each fit's
    channels in turn."""
    tr = ident.run_.train
    r0 = ident._r0[tr]
    pred = {k: v[tr] for k, v in ident._fits_times(fits).items()}
    return [r0[:, k] - pred[int(k)][:, i] if int(k) in pred else r0[:, k]
            for i, (_keys, _theta, channels) in enumerate(fits) for k in channels]


def _baseline_sums(ident: Any, fl: np.ndarray, fl_held: np.ndarray) -> list[Any]:
    """A run's baseline residual's (sum of squares, samples) of the training and the
    held-out part, and their (m,) sums of squares in floors (of the training part's floor
    and the held-out part's)."""
    run, r0 = ident.run_, ident._r0
    rt, rh = r0[run.train], r0[run.held]
    return [*_squares_part(None, [rt, rh]), _chi2_part(None, rt, fl), _chi2_part(None, rh, fl_held)]


def _chi2_part(_state: Any, r: np.ndarray, fl: np.ndarray) -> np.ndarray:
    return np.sum((r / fl) ** 2, axis=0)


def _squares_part(_state: Any, rs: Sequence[np.ndarray]) -> list[np.ndarray]:
    return [np.array([float(np.sum(r**2)), r.size]) for r in rs]
