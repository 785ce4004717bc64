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

#: Bytes of a switching candidate's filtered impulses (:func:`_impulses`) kept from one of its
#: placements to the next (a long run's with a reversal every few samples are made again).
IMPULSE_BYTES = 1 << 22


class SwitchColumns:
    """Mixin of :class:`~.candidates.CandidateBuilder`: the switch of its switching columns."""

    run_: Any
    _runs: Any  # the host's: this run among the runs (selection.stats.Runs)
    _reduce: Any  # the host's: per-run parts combined over the runs
    _grid_of: Any  # the host's: columns at rows -> filtered on the fitting grid
    _lstsq_of: Any  # the host's: least squares of per-run parts over the runs
    _states: Any
    _velocity_std: Any

    def _switch_std_at(self, sv: float, T: int) -> Any:
        """``rows →`` the velocity error std of the switching columns at the sample ``rows``
        (a slice or indices; never formed for the whole run of T samples): ``sv``, on the
        identification run and on a separate validation run alike (the saved model's
        frictions switch over it, their ``transition``), so that the validation run's held-out
        figures are those of the saved model."""
        sv = float(sv)

        def at(rows: Any) -> np.ndarray:
            n = len(range(*rows.indices(T))) if isinstance(rows, slice) else np.size(rows)
            return np.full(n, sv)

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

    def _switch_posterior(
        self, spec: tuple[Any, ...], rfit: tuple[Any, ...], iters: int = 3
    ) -> np.ndarray | None:
        """The switch of a switching candidate given the estimated velocity *and* the
        measured torque, over all the runs: the θ its columns are placed with
        (:func:`switch_columns`), None for the prior's columns.

        ``spec`` names the candidate's columns ``C0 + C1 D`` (T, c) in input units and its
        prior switch D (:func:`switch_parts`), ``rfit`` = (keys, θ) the fit whose residual on
        the candidate's channel (fitting grid) the switch is placed on
        (:func:`switch_residual`). Where the velocity estimate leaves a switch ambiguous
        (0 < D < 1: samples within a few σ_v of a reversal), the prior D ~ Bernoulli(Φ) is
        updated by the channel's filtered residual: a linear-Gaussian (Kalman) update of the
        switch mass of each group of ambiguous samples, with the jump ``C1 θ`` of the current
        fit of the candidate alone and the channel's noise floor as measurement noise; θ is
        refitted (least squares over the runs) with the updated switch (``iters`` times). A
        jump much larger than the torque noise (a high load at an input reversal) thus
        switches where the torque says it did, a small one stays at its prior. Each step is
        a reduction of the runs' parts (:func:`_posterior_sets`), driven from here."""
        fl = getattr(self, "_fl", None)
        if fl is None:
            return None
        flk = float(fl[int(spec[1])])
        if not all(self._reduce(_posterior_counts, spec, rfit)):
            return None
        th = None
        for _ in range(iters):
            th = self._lstsq_of(_posterior_sets, spec, rfit, flk, th, sse=False)[0][0]
            if not self._reduce(_posterior_jumps, spec, rfit, th, combine=_either):
                return None  # no jump on any run: the prior's columns
        return th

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


# ---------------------------------------------------------------------------- per-run parts
def switch_parts(host: Any, spec: tuple[Any, ...]) -> tuple[Any, Any, int]:
    """A run's (``D(rows)`` the prior switch, ``cols(rows)`` → (C0, C1), T samples) of the
    switching columns ``spec``: ("coulomb", k), ("efficiency", k) (with the input's
    transmitted torque ``host._t_input[k]``) or ("stribeck", k, vs, δ), evaluated at the
    sample ``rows`` asked for (a slice or indices; never formed for the whole run)."""
    kind, k = spec[0], int(spec[1])
    v, svk = host._switch_inputs(k)
    sign = host._sign_parts
    if kind == "efficiency":
        t_ = host._t_input[k]

        def D(rows: Any) -> np.ndarray:  # the power-flow prior
            s, tr_, vr = svk(rows), t_[rows], v[rows]
            return np.where(s > 0, sign(np.sign(tr_) * vr, s)[0], (tr_ * vr >= 0).astype(float))

        def cols(rows: Any) -> tuple[np.ndarray, np.ndarray]:  # C0 + C1 D
            tr_ = t_[rows]
            return np.column_stack([np.zeros(tr_.size), tr_]), np.column_stack([tr_, -tr_])

        return D, cols, v.size

    def D(rows: Any) -> np.ndarray:  # Φ(v/σ_v)
        return sign(v[rows], svk(rows))[0]

    if kind == "coulomb":
        if host._presliding()[k] > 0:   # the switch of a friction with presliding
            u = host._presliding_switch(k)

            def D(rows: Any) -> np.ndarray:  # noqa: F811 (u along the run, not Φ(v/σ_v))
                return u[rows]

        def cols(rows: Any) -> tuple[np.ndarray, np.ndarray]:
            n = v[rows].shape[0]
            return np.column_stack([np.zeros(n), -np.ones(n)]), np.ones((n, 2))

        return D, cols, v.size
    vs, delta = float(spec[2]), float(spec[3])

    # in the Stribeck class order: p(1-e), n(1-e), p e, n e, v+, v-, with p = D, n = D - 1
    def cols(rows: Any) -> tuple[np.ndarray, np.ndarray]:
        e = np.exp(-((np.abs(v[rows]) / vs) ** delta))
        z = np.zeros_like(e)
        return (
            np.column_stack([z, e - 1.0, z, -e, np.maximum(v[rows], 0), np.minimum(v[rows], 0)]),
            np.column_stack([1.0 - e, 1.0 - e, e, e, z, z]),
        )

    return D, cols, v.size


def fit_token(rfit: tuple[Any, ...]) -> tuple[Any, ...]:
    """A key of the fit ``rfit`` = (keys, θ)."""
    return tuple(rfit[0]), np.asarray(rfit[1], float).tobytes()


def switch_residual(host: Any, k: int, rfit: tuple[Any, ...]) -> np.ndarray:
    """A run's residual on channel k (fitting grid) of the fit ``rfit`` = (keys, θ) of its
    added columns (no keys: the baseline's)."""
    r = host.run_.tau_fit[:, k] - host._base_fit[:, k]
    keys, theta = rfit
    if len(keys):
        r = r - host._columns_times(list(keys), theta, channels=[k])[:, k]
    return r


def _posterior_prior(host: Any, spec: tuple[Any, ...]) -> Any:
    """A run's ambiguous samples, their prior switch and the prior's columns filtered on the
    grid, of the switching columns ``spec``: they depend on the run and ``spec`` alone, so
    they are kept from one placement of the candidate to the next (the backfit places a
    switch again at every rung) up to :data:`IMPULSE_BYTES`."""
    from types import SimpleNamespace

    def make() -> Any:
        run = host.run_
        k = int(spec[1])
        D, cols, T = switch_parts(host, spec)
        found = [np.zeros(0, dtype=int)]  # the ambiguous samples (0 < D < 1), by windows
        # (a presliding switch is no estimate of a sign: it is not placed by the torque)
        preslide = spec[0] == "coulomb" and host._presliding()[k] > 0
        for a in range(0, 0 if preslide else T, 1 << 16):
            d = D(slice(a, min(T, a + (1 << 16))))
            found.append(a + np.flatnonzero(d * (1.0 - d) > 1e-6))
            release(run)  # a spilled run's pages of this window
        amb = np.concatenate(found)
        Da = host._at_rows(D, amb)
        sc = float(run.cmap.torque_scale[k])

        def prior(rows: Any) -> np.ndarray:
            c0, c1 = cols(rows)
            return (c0 + c1 * D(rows)[:, None]) * sc

        # the prior's columns filtered once; a change of the switch (and the posterior's
        # group columns) is zero but at the ambiguous samples: filtered as impulses
        # (linearity: the same numbers as filtering the whole columns, to ~1e-13)
        base = host._grid_of(prior, T)
        cuts = np.flatnonzero(np.diff(amb) > 1) + 1
        groups = np.split(np.arange(amb.size), cuts) if amb.size else []  # positions in amb
        var = Da * (1.0 - Da)  # at the ambiguous samples
        C1a = host._at_rows(lambda rows: cols(rows)[1], amb) if amb.size else None
        for a in (amb, Da, base, var) + (() if C1a is None else (C1a,)):
            a.setflags(write=False)   # (shared by the placements)
        return SimpleNamespace(
            run=run,   # (the run they are of, kept while they are: its id is in the token)
            amb=amb,
            Da=Da,
            var=var,
            sc=sc,
            base=base,
            groups=groups,
            V=np.array([var[g].sum() for g in groups]),
            gid=np.concatenate(
                [np.full(g.size, e) for e, g in enumerate(groups)] + [np.zeros(0, dtype=int)]
            ),
            C1a=C1a,
        )

    slot = f"prior_{spec[0]}{int(spec[1])}"
    got = host._memo(slot, (spec, id(host.run_)), make)
    if sum(a.nbytes for a in (got.amb, got.Da, got.base, got.var)) > IMPULSE_BYTES:
        host._forget(slot)  # (a long run's: made again at its next placement)
    return got


def _posterior_setup(host: Any, spec: tuple[Any, ...], rfit: tuple[Any, ...]) -> Any:
    """A run's ambiguous samples, their prior switch and the prior's columns filtered on the
    grid (:func:`_posterior_prior`) with the residual of ``rfit`` the switching columns
    ``spec`` are placed on (made once per placement, :meth:`~.selection.gram.GramSolver._memo`)."""
    from types import SimpleNamespace

    def make() -> Any:
        p = _posterior_prior(host, spec)
        return SimpleNamespace(
            **{k: v for k, v in vars(p).items() if k != "run"},
            r_fit=switch_residual(host, int(spec[1]), rfit),
            impulses=None,  # (made at the first update, :func:`_impulses`)
            slot=f"{spec[0]}{int(spec[1])}",
        )

    return host._memo(f"posterior_{spec[0]}{int(spec[1])}", (spec, fit_token(rfit)), make)


def _posterior_counts(host: Any, spec: tuple[Any, ...], rfit: tuple[Any, ...]) -> list[int]:
    """A run's ambiguous samples and training samples."""
    return [int(_posterior_setup(host, spec, rfit).amb.size), int(host.run_.train.sum())]


def _posterior_switch(host: Any, w: Any, th: np.ndarray | None, flk: float) -> np.ndarray:
    """A run's switch at its ambiguous samples after the update with the fit θ (its prior
    for θ None or nothing ambiguous)."""
    Da = w.Da
    if th is None or w.amb.size == 0:
        return Da
    from scipy.sparse import csc_matrix, diags
    from scipy.sparse.linalg import spsolve

    run = host.run_
    R = flk**2 * max(1, int(run.white_step))  # noise per fitting sample
    groups, V, var, gid = w.groups, w.V, w.var, w.gid
    Ja = w.C1a @ th  # jump of the prediction per unit D
    # (N, groups), sparse: a group's column is zero beyond the filter's reach (dense, it
    # would grow with the square of the run length: a group per reversal); the sum of its
    # samples' impulse responses
    s = w.amb.size
    Q = _impulses(host, w) @ csc_matrix(
        (var / V[gid] * Ja * w.sc, (np.arange(s), gid)), shape=(s, len(groups))
    )
    e0 = w.r_fit - w.base @ th
    # only where the torque tells more about the switch than the velocity does (information
    # ratio |q|² V / R ≥ 1); elsewhere the update would fit the noise
    use = np.asarray(Q.multiply(Q).sum(axis=0)).ravel() * V / R >= 1.0
    u = np.zeros(len(groups))
    if use.any():
        Qu = Q[:, np.flatnonzero(use)]
        # banded: groups overlap only with their neighbours within the filter's reach
        A = (Qu.T @ Qu).tocsc() / R + diags(1.0 / V[use], format="csc")
        u[use] = np.atleast_1d(spsolve(A, Qu.T @ e0 / R))  # switch mass per group
    Dc = Da.copy()
    for e, g in enumerate(groups):
        Dc[g] = Da[g] + var[g] / V[e] * u[e]
    np.clip(Dc, 0.0, 1.0, out=Dc)
    return Dc


def _posterior_columns(host: Any, w: Any, Dn: np.ndarray) -> np.ndarray:
    """A run's columns (C0 + C1 Dn) filtered on the grid (the prior's plus the change)."""
    dD = Dn - w.Da
    return w.base + _impulses(host, w) @ (w.C1a * (dD * w.sc)[:, None]) if np.any(dD) else w.base


def _impulses(host: Any, w: Any) -> Any:
    """The filtered unit impulses of a run's ambiguous samples on the fitting grid, (N, s)
    sparse (:func:`~.long.chunks.sparse_columns`, a column per sample: zero beyond the
    filter's reach): the posterior's group columns and a change of the switch are their
    combinations (the filter is linear). They depend on the samples alone: kept from one
    placement of the candidate to the next (the backfit places a switch again on every
    rung) up to :data:`IMPULSE_BYTES`."""
    if w.impulses is None:
        from ..long.chunks import sparse_columns

        s = w.amb.size
        slot = f"impulses_{w.slot}"
        w.impulses = host._memo(
            slot,
            w.amb.tobytes(),
            lambda: sparse_columns(host.run_, w.amb, np.ones(s), np.arange(s), s),
        )
        if w.impulses.data.nbytes > IMPULSE_BYTES:
            host._forget(slot)  # (a long run's: made again at its next placement)
    return w.impulses


def _posterior_sets(
    host: Any, spec: tuple[Any, ...], rfit: tuple[Any, ...], flk: float, th: np.ndarray | None
) -> tuple[list[np.ndarray], np.ndarray]:
    """A run's training rows of the columns with the switch updated by the last fit θ
    (the prior's at first) and of its residual: the next least squares."""
    w = _posterior_setup(host, spec, rfit)
    X = _posterior_columns(host, w, _posterior_switch(host, w, th, flk))
    tr = host.run_.train
    return [X[tr]], w.r_fit[tr]


def _posterior_jumps(
    host: Any, spec: tuple[Any, ...], rfit: tuple[Any, ...], th: np.ndarray
) -> bool:
    """Whether the fit θ makes the prediction jump at one of a run's ambiguous samples."""
    w = _posterior_setup(host, spec, rfit)
    return bool(w.amb.size and np.any(w.C1a @ th))


def switch_columns(
    host: Any, spec: tuple[Any, ...], rfit: tuple[Any, ...], th: np.ndarray | None, flk: float
) -> tuple[np.ndarray, np.ndarray]:
    """A run's columns (N, c) in channel units, filtered on the fitting grid, of the switch
    placed with θ (:meth:`SwitchColumns._switch_posterior`; None: the prior's), and the
    residual they were placed on; the placement's working arrays let go."""
    w = _posterior_setup(host, spec, rfit)
    X = w.base if th is None else _posterior_columns(host, w, _posterior_switch(host, w, th, flk))
    host._forget(f"posterior_{spec[0]}{int(spec[1])}")
    return (X.copy() if X is w.base else X), w.r_fit   # (the prior's are kept: a copy)


def _either(a: bool, b: bool) -> bool:
    return bool(a or b)
