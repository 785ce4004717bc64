"""Ranking the candidate library of an :class:`~.identify.Identifier`: significance and nesting.

:meth:`Ranking.rank` fits every candidate not yet added together with the effects added so
far (from the Grams of :mod:`~.gram`), scores it by the held-out weighted variance it removes
and its significance (:mod:`~.evidence`: held-out Δχ² per channel against the χ² quantile of
the parameters it adds, with the training F-test as guard), and puts a nested simpler
candidate first unless the richer one is significantly better (:meth:`Ranking._parsimony`).
A ratio candidate (structural: it changes the baseline) is scored by re-running the
dynamics with the corrected transmission (:meth:`Ranking._score_ratio`).

A mixin of :class:`~.identify.Identifier`: it reads the fitted state the Identifier keeps
(``run_``, ``candidates_``, ``added_``, ``w_``, the Grams).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ...model.effects import RatioError
from ..library.kinds import Candidate
from ..library.modelspec import _apply_ratio
from .bounds import bounded, tolerated, violations
from .evidence import significance
from .gram import _Fit


class NotFittedError(ValueError, AttributeError):
    """A method of an :class:`~.identify.Identifier` that needs its ``fit`` first
    (scikit-learn's convention: also a ValueError and an AttributeError)."""


class Ranking:
    """The ranking of an :class:`~.identify.Identifier` (a mixin)."""

    def _fitted(self, method: str) -> None:
        if not hasattr(self, "run_"):
            raise NotFittedError(
                f"Identifier.{method}: not fitted yet; call fit(run) first "
                "(run = prepare(measurement, robot))"
            )

    def _score_ratio(self, c: Candidate, added: Sequence[str]) -> _Fit:
        """Held-out score of a ratio change: recompute the baseline with the corrected
        transmission and refit the added columns (kept from the current build)."""
        ratio = (c.joint or "", c.input or "", float(c.extra["factor"]))
        idx = self._idx(added)
        theta = np.zeros(0)
        if idx.size:  # the weighted normal equations: the Grams of the build, a new r0
            b = self._reduce(_ratio_cross, ratio, list(added))[:, 0]
            theta = self._gram_solve(self._At[np.ix_(idx, idx)], b)[0]
        (sse_t, sse_h), ms, c2t, c2h = self._reduce(
            _ratio_score, ratio, list(added), theta, self._fl, self._fl_held
        )
        self._runs.map(_forget_ratio)
        ms = [float(a / n) if n else np.nan for a, n in ms]
        ws = self.run_.white_step
        return _Fit(
            list(added),
            theta,
            np.full(idx.size, np.nan),
            float(sse_t),
            float(sse_h),
            float(np.sqrt(ms[0])),
            float(np.sqrt(ms[1])),
            1.0,
            False,
            0,
            c2t / ws,
            c2h / ws,
        )

    def rank(self, added: Sequence[str] | None = None) -> list[dict[str, Any]]:
        """Rank the candidates not yet added by held-out variance removed.

        Returns
        -------
        list of dict, best first
            ``key, kind, joint, input, explained`` (fraction of the current held-out weighted
            residual variance removed), ``rms_total_heldout_after`` [N·m], ``params``
            ({name: {value, std}}), ``collinear`` (bool), ``collinear_with`` (keys),
            ``cond``, ``evidence``.
        """
        self._fitted("rank")
        added = list(self.added_ if added is None else added)
        cur = self._solve(added, full=False)
        self._fits: dict[str, _Fit] = {"": cur}
        # the candidates' training-residual inflations, a few fits per reduction
        self._fetch_inflations(
            [
                added + [k]
                for k, c in self.candidates_.items()
                if k not in added and not c.structural
            ]
        )
        out = []
        for key, c in self.candidates_.items():
            if key in added:
                continue
            held = np.zeros(0, bool)
            if c.structural:
                f = self._score_ratio(c, added)
                theta = np.array([c.extra["factor"]])
                sd = np.array([c.extra["std"]])
            else:
                f = self._solve(added + [key])
                sl = slice(len(f.theta) - (self._slices[key].stop - self._slices[key].start), None)
                theta, sd = f.theta[sl], f.sd[sl]
                held = np.zeros(theta.size, bool) if f.fixed is None else f.fixed[sl]
            expl = 1.0 - f.sse_held_w / cur.sse_held_w if cur.sse_held_w > 0 else 0.0
            colw = self._collinear_with(key, added) if (f.collinear and not c.structural) else []
            self._fits[key] = f
            k_new = 1 if c.structural else max(int(np.count_nonzero(~held)), 1)
            sig = self._significance(cur, f, k_new, key)
            at = [w.split(": ", 1)[1] for w in f.bounds if w.startswith(key + ":")]
            unphysical = None if c.structural else self._unphysical(key, theta, held, at, sd)
            if c.kind == "stribeck" and not c.structural:
                sd = self._stribeck_sd(key, f, sd)
            out.append(
                {
                    "key": key,
                    "kind": c.kind,
                    "joint": c.joint,
                    "input": c.public_input(),
                    "explained": float(expl),
                    "significant": sig["significant"],
                    "physical": unphysical is None,
                    "unphysical": unphysical,
                    "at_bounds": at,
                    "significance": self._sig_record(sig),
                    "sse_heldout_w": f.sse_held_w,
                    "rms_total_heldout_after": f.rms_held,
                    "rms_total_train_after": f.rms_train,
                    "params": c.physical_params(theta, sd),
                    "collinear": f.collinear,
                    "collinear_with": colw,
                    "cond": f.cond,
                    "evidence": self._evidence(c),
                }
            )
        out.sort(key=lambda d: -d["explained"])
        return self._parsimony(out)

    def _significance(self, f0: _Fit, f1: _Fit, k: int, key: str | None = None
                      ) -> dict[str, Any]:
        """:func:`~.evidence.significance` of going from fit ``f0`` to ``f1`` (``k`` more
        parameters), its training F-test on the channels of candidate ``key`` (the one
        that makes the difference; default every channel)."""
        run = self.run_
        c = self.candidates_.get(key) if key is not None else None
        chans = None if c is None or not np.size(c.channels) else c.channels
        n_train = float(self._counts["train"]) * len(run.channels) / run.white_step
        assert f0.chi2_train is not None and f0.chi2_held is not None
        assert f1.chi2_train is not None and f1.chi2_held is not None
        return significance(
            f0.chi2_train,
            f0.chi2_held,
            f1.chi2_train,
            f1.chi2_held,
            k,
            n_train,
            len(f1.theta),
            alpha=self.alpha,
            channels=chans,
        )

    def _sig_record(self, sig: dict[str, Any]) -> dict[str, Any]:
        ch = self.run_.channels
        return {
            "significant": sig["significant"],
            "delta_chi2_heldout": dict(zip(ch, np.round(sig["held_gain"], 3).tolist())),
            "delta_chi2_heldout_total": sig["held_gain_total"],
            "best_channel": ch[sig["best_channel"]],
            "threshold": sig["threshold"],
            "f_train": sig["f"],
            "p_value_train": sig["p_value"],
            "alpha": sig["alpha"],
        }

    def _parsimony(self, ranked: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """Move a nested simpler candidate ahead of a richer one unless the richer one is
        significantly better than it (noise-weighted held-out Δχ² and training F-test, see
        :mod:`~.selection`)."""
        for _ in range(len(ranked)):
            moved = False
            pos = {d["key"]: i for i, d in enumerate(ranked)}
            for i, rich in enumerate(ranked):
                c = self.candidates_[rich["key"]]
                nested = [pos[k] for k in self._nested_keys(c) if k in pos and pos[k] > i]
                best = None
                for jpos in nested:
                    simple = ranked[jpos]
                    if simple["explained"] >= 0.5 * rich["explained"] and (
                        not rich["physical"]
                        or not self._richer_significant(rich["key"], simple["key"])
                    ):
                        if best is None or ranked[jpos]["explained"] > ranked[best]["explained"]:
                            best = jpos
                if best is None and rich["physical"]:
                    best = self._set_wins(rich, ranked, nested)
                if best is not None:
                    ranked.insert(i, ranked.pop(best))
                    moved = True
                    break
            if not moved:
                break
        return ranked

    def _set_wins(self, rich: dict[str, Any], ranked: list[dict[str, Any]],
                  nested: list[int]) -> int | None:
        """The position in ``ranked`` of the best member of the set of simpler kinds nested in
        ``rich`` when ``rich`` is not significantly better than that set fitted together
        (Coulomb and viscous friction against a Stribeck friction that contains both), else
        None. The set is the nested candidates not themselves nested in another member (an
        offset inside a Coulomb friction is left out); it must hold two or more and explain at
        least half of what ``rich`` explains."""
        keys = [ranked[j]["key"] for j in nested]
        inner = {k for kk in keys for k in self._nested_keys(self.candidates_[kk])}
        members = [j for j, k in zip(nested, keys) if k not in inner]
        if len(members) < 2 or any(k.startswith("payload@") for k in keys):
            return None
        f1 = self._fits.get(rich["key"])
        cur = self._fits.get("")
        if f1 is None or cur is None:
            return None
        # (its sums of squares and χ² only: no standard deviations)
        f0 = self._solve(list(cur.keys) + [ranked[j]["key"] for j in members], full=False)
        expl = 1.0 - f0.sse_held_w / cur.sse_held_w if cur.sse_held_w > 0 else 0.0
        if expl < 0.5 * rich["explained"]:
            return None
        k = max(len(f1.theta) - len(f0.theta), 1)
        if self._significance(f0, f1, k, rich["key"])["significant"]:
            return None
        return max(members, key=lambda j: ranked[j]["explained"])

    def _physical(self, key: str, theta: np.ndarray, sd: np.ndarray | None = None) -> bool:
        """Are the fitted (bounded) parameters of candidate ``key`` physical
        (:meth:`_unphysical`)?"""
        return self._unphysical(key, theta, sd=sd) is None

    def _unphysical(
        self,
        key: str,
        theta: np.ndarray,
        held: np.ndarray | None = None,
        why: Sequence[str] = (),
        sd: np.ndarray | None = None,
    ) -> str | None:
        """Why the candidate's fitted parameters ``theta`` (its fit under the bounds of
        :mod:`~.bounds`, ``held`` the mask held at a bound) are not physical: beyond a bound
        (a fit without the bounds), or every one held at its bound (it fits only
        unphysically, ``why`` the bounds its unconstrained fit broke); None when they are
        physical. Link-level kinds are made consistent on export: None. (An unconstrained
        fit, ``_bounded`` False: :func:`~.bounds.tolerated` with the stds ``sd``.)"""
        c = self.candidates_[key]
        if not bounded(c):
            return None
        th = np.asarray(theta, float)
        if not self._bounded:  # type: ignore[attr-defined]
            ok = tolerated(c, th, np.full(th.size, np.nan) if sd is None else np.asarray(sd))
            return None if ok else "beyond its physical bounds (an unconstrained fit)"
        if th.size and (bool(np.all(held)) if held is not None and held.size else
                        not np.any(th)):
            return ("fits only unphysically" + (f" ({'; '.join(why)})" if why else "")
                    + ": every parameter held at its physical bound")
        got = violations(c, th, self._reach(c))[1]
        return "; ".join(w.split(": ", 1)[1] for w in got) if got else None

    def _richer_significant(self, rich: str, simple: str) -> bool:
        """Is the richer of two nested candidates significantly better than the simpler?"""
        f1, f0 = self._fits.get(rich), self._fits.get(simple)
        if f1 is None or f0 is None:
            return True
        k = max(len(f1.theta) - len(f0.theta), 1)
        return bool(self._significance(f0, f1, k, rich)["significant"])

    def _nested_keys(self, c: Candidate) -> list[str]:
        out = []
        for k in c.contains:
            if k == "payload@*":
                out += [kk for kk in self.candidates_ if kk.startswith("payload@")]
            else:
                out.append(k)
        return out


# ---------------------------------------------------------------------------- per-run parts
def _ratio_residual(host: Any, ratio: tuple[str, str, float]) -> np.ndarray:
    """A run's baseline residual (N, m) with the transmission's ratio changed by ``ratio``
    = (joint, input, factor) (made once per score, :meth:`~.gram.GramSolver._memo`)."""

    def make() -> np.ndarray:
        run, rob = host.run_, host.cur_robot_
        rob2 = rob.with_transmission(_apply_ratio(rob.transmission, RatioError(*ratio)))
        base = host._grid_chunks(
            lambda a, b: run.cmap.to_channels(host._base_inputs(rob2, slice(a, b))),
            host._states()[0].shape[0],
            progress=False,
        )
        return run.tau_fit - base

    return host._memo("ratio", ratio, make)


def _ratio_cross(host: Any, ratio: tuple[str, str, float], added: Sequence[str]) -> np.ndarray:
    """A run's part of the right-hand side of the added columns' normal equations on the
    residual of the changed ratio (:func:`_ratio_residual`)."""
    return host._cross_part(added, _ratio_residual(host, ratio)[:, :, None], host.run_.train)


def _ratio_score(
    host: Any,
    ratio: tuple[str, str, float],
    added: Sequence[str],
    theta: np.ndarray,
    fl: np.ndarray,
    fl_held: np.ndarray,
) -> list[Any]:
    """A run's sums of the fit θ of ``added`` on the residual of the changed ratio: weighted
    sums of squares (training, held-out), (sum of squares, samples) of each part, and the
    (m,) sums of squares in floors of each."""
    run = host.run_
    r = _ratio_residual(host, ratio) - host._columns_times(added, theta)
    W = host.w_
    rt, rh = r[run.train], r[run.held]
    return [
        [float(np.sum((rt * W) ** 2)), float(np.sum((rh * W) ** 2))],
        [np.array([float(np.sum(x**2)), x.size]) for x in (rt, rh)],
        np.sum((rt / fl) ** 2, axis=0),
        np.sum((rh / fl_held) ** 2, axis=0),
    ]


def _forget_ratio(host: Any) -> None:
    host._forget("ratio")
