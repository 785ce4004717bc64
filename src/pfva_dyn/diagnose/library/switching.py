"""The switch of the switching columns (Coulomb, Stribeck, efficiency) of a candidate library.

A switching column switches at a velocity reversal. Its switch is the conditional expectation
Φ(v/σ_v) given the estimated velocity (:meth:`SwitchColumns._sign_parts`), updated by the
measured torque where the velocity leaves it ambiguous (:meth:`SwitchColumns._switch_posterior`).
Every full-rate quantity (the velocity error std, the prior, the columns) is evaluated at the
rows asked for, window by window: nothing of the run's length is formed but the ambiguous
samples' indices and values.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..long.scratch import release


class SwitchColumns:
    """Mixin of :class:`~.candidates.CandidateBuilder`: the switch of its switching columns."""

    run_: Any
    _runs: Any         # the host's: this run among the runs (selection.stats.Runs)
    _sum: Any          # the host's: summed over the runs
    _grid_of: Any      # the host's: columns at rows -> filtered on the fitting grid
    _lstsq_sse: Any    # the host's: least squares over the runs
    _states: Any
    _velocity_std: Any

    def _switch_std_at(self, sv: float, T: int) -> Any:
        """``rows →`` the velocity error std of the switching columns at the sample ``rows``
        (a slice or indices; never formed for the whole run of T samples): ``sv`` on the
        identification run, 0 (the hard switch of the saved model) on a separate validation
        run, so that its held-out figures are those of the saved model."""
        run = self.run_
        start = T
        if (run.meta.get("split") or {}).get("role") == "validation":   # a rank's (shards)
            start = 0
        iv = (run.meta.get("split") or {}).get("validation_segment")
        if iv is not None and len(run.segments) > iv:
            smp = run.sampling
            start = run.segments[iv][0] if smp is None else smp.parts[iv][1].start
        sv = float(sv)

        def at(rows: Any) -> np.ndarray:
            r = np.arange(*rows.indices(T)) if isinstance(rows, slice) else np.asarray(rows)
            return np.where(r >= start, 0.0, sv) if start < T else np.full(r.shape, sv)

        return at

    @staticmethod
    def _sign_parts(v: np.ndarray, sv: Any) -> tuple[np.ndarray, np.ndarray]:
        """(max(sgn v, 0), min(sgn v, 0)) given the estimate v of a velocity with error std
        ``sv`` (a number or one per sample): their conditional expectations Φ(v/σ) and
        Φ(v/σ) − 1, so that a switch at a velocity reversal is not placed by the noise of the
        estimate; the hard switch where σ = 0."""
        s = np.sign(v)
        hp, hn = np.maximum(s, 0), np.minimum(s, 0)
        sv = np.broadcast_to(np.asarray(sv, float), np.shape(v))
        pos = sv > 0
        if not np.any(pos):
            return hp, hn
        from scipy.special import ndtr

        p = ndtr(v / np.where(pos, sv, 1.0))
        return np.where(pos, p, hp), np.where(pos, p - 1.0, hn)

    def _switch_posterior(self, k: int, D: Any, cols: Any, r_fit: np.ndarray,
                          T: int | None = None, iters: int = 3) -> tuple[Any, np.ndarray]:
        """The switch of a switching candidate on channel k given the estimated velocity
        *and* the measured torque.

        ``D(rows)`` is the prior switch at the sample ``rows`` (a slice or indices; a (T,)
        array is taken too), ``T`` the samples (default ``D.size``). The columns are
        ``C0 + C1 D`` (T, c) in input units, ``cols(rows)`` → (C0, C1) at the sample
        ``rows`` (never formed for the whole run, nor is D). Where the velocity estimate
        leaves a switch ambiguous (0 < D < 1: samples within a few σ_v of a reversal), the
        prior D ~ Bernoulli(Φ) is updated by the channel's filtered residual ``r_fit``
        (fitting grid, channel units): a linear-Gaussian (Kalman) update of the switch mass of
        each group of ambiguous samples, with the jump ``C1 θ`` of the current fit of the
        candidate alone and the channel's noise floor as measurement noise; θ is refitted
        with the updated switch (``iters`` times). A jump much larger than the torque noise (a
        high load at an input reversal) thus switches where the torque says it did, a small
        one stays at its prior.

        Returns
        -------
        (amb, D_amb) : (indices, values)
            The ambiguous samples and their switch (the prior elsewhere).
        X : (N, c) array
            The columns ``(C0 + C1 D)`` in channel units, filtered on the fitting grid (the
            prior's columns filtered once, plus the change of the switch as impulses).
        """
        run = self.run_
        if not callable(D):
            Darr = np.asarray(D)
            T = Darr.size if T is None else T

            def D(rows: Any) -> np.ndarray:
                return Darr[rows]
        if T is None:
            raise TypeError("_switch_posterior: a prior given as rows -> D needs T")
        fl = getattr(self, "_fl", None)
        # the ambiguous samples (0 < D < 1), window by window
        found = [np.zeros(0, dtype=int)]
        for a in range(0, T, 1 << 16):
            d = D(slice(a, min(T, a + (1 << 16))))
            found.append(a + np.flatnonzero(d * (1.0 - d) > 1e-6))
            release(run)   # a spilled run's pages of this window
        amb = np.concatenate(found)
        Da = self._at_rows(D, amb)
        var = Da * (1.0 - Da)    # at the ambiguous samples
        sc = float(run.cmap.torque_scale[k])

        def prior(rows: Any) -> np.ndarray:
            c0, c1 = cols(rows)
            return (c0 + c1 * D(rows)[:, None]) * sc

        if fl is None or not all(self._sum([amb.size, int(run.train.sum())])):
            return (amb, Da), self._grid_of(prior, T)
        cuts = np.flatnonzero(np.diff(amb) > 1) + 1
        groups = np.split(np.arange(amb.size), cuts) if amb.size else []   # positions in amb
        R = float(fl[k]) ** 2 * max(1, int(run.white_step))  # noise per fitting sample
        V = np.array([var[g].sum() for g in groups])
        tr_ = run.train
        Dc = Da.copy()
        from scipy.sparse import diags
        from scipy.sparse.linalg import spsolve

        from ..long.chunks import sparse_columns, sparse_on_grid

        # the prior's columns filtered once; a change of the switch (and the posterior's
        # group columns) is zero but at the ambiguous samples: filtered as impulses
        # (linearity: the same numbers as filtering the whole columns, to ~1e-13)
        base = self._grid_of(prior, T)
        gid = np.concatenate([np.full(g.size, e) for e, g in enumerate(groups)]
                             + [np.zeros(0, dtype=int)])
        C1a = self._at_rows(lambda rows: cols(rows)[1], amb)

        def columns(Dn: np.ndarray) -> np.ndarray:   # (C0 + C1 Dn) filtered on the grid
            dD = Dn - Da
            return base + sparse_on_grid(run, amb, C1a * (dD * sc)[:, None]) \
                if np.any(dD) else base

        for _ in range(iters):
            X = columns(Dc)
            th = self._lstsq_sse([X[tr_]], r_fit[tr_], sse=False)[0][0]
            Ja = C1a @ th                                # jump of the prediction per unit D
            if len(self._runs) == 1 and not np.any(Ja):   # (several: every run updates)
                return (amb, Da), base
            if amb.size == 0:   # nothing ambiguous on this rank's run
                continue
            # (N, groups), sparse: a group's column is zero beyond the filter's reach (dense,
            # it would grow with the square of the run length: a group per reversal)
            Q = sparse_columns(run, amb, var / V[gid] * Ja * sc, gid, len(groups))
            e0 = r_fit - base @ th
            # only where the torque tells more about the switch than the velocity does
            # (information ratio |q|² V / R ≥ 1); elsewhere the update would fit the noise
            use = np.asarray(Q.multiply(Q).sum(axis=0)).ravel() * V / R >= 1.0
            u = np.zeros(len(groups))
            if use.any():
                Qu = Q[:, np.flatnonzero(use)]
                # banded: groups overlap only with their neighbours within the filter's reach
                A = (Qu.T @ Qu).tocsc() / R + diags(1.0 / V[use], format="csc")
                u[use] = np.atleast_1d(spsolve(A, Qu.T @ e0 / R))   # switch mass per group
            Dc = Da.copy()
            for e, g in enumerate(groups):
                Dc[g] = Da[g] + var[g] / V[e] * u[e]
            np.clip(Dc, 0.0, 1.0, out=Dc)
        return (amb, Dc), columns(Dc)

    def _at_rows(self, fn: Any, idx: np.ndarray) -> np.ndarray:
        """``fn(idx)`` (an array of rows) at increasing sample indices ``idx``, evaluated
        :data:`~.scratch.TAKE_ROWS` samples of the run at a time, a spilled run's pages
        released after each (samples spread over the whole run touch every page); the same
        numbers (``fn`` is pointwise)."""
        from ..long.scratch import TAKE_ROWS

        run = self.run_
        if idx.size == 0:
            return fn(idx)
        cuts = np.searchsorted(idx, np.arange(0, int(idx[-1]) + TAKE_ROWS + 1, TAKE_ROWS))
        parts = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b > a:
                parts.append(fn(idx[a:b]))
                release(run)
        return np.concatenate(parts, axis=0)

    def _switch_inputs(self, k: int) -> tuple[np.ndarray, Any]:
        """(the velocity (T,) of channel k's input at the sample times (a view), ``rows →``
        the error std of its switching columns there, :meth:`_switch_std_at`)."""
        v = self._states()[1][:, self.run_.cmap.index[k]]
        return v, self._switch_std_at(self._velocity_std()[k], v.size)
