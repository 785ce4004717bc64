"""The ladder's simplification: a rung replaced by a simpler one, or removed, once later rungs
explain what it was added for.

The ladder is greedy. A rich group (the links' inertial parameters) can win a rung by also
absorbing part of a second effect (an offset) that a later rung then explains, where the first
effect was a simple one (a payload); and a group can win a rung for an effect a later rung
names better (a transmission efficiency, whose loss grows with the torque, standing in for a
Coulomb friction on the same joint until the friction is added: its efficiencies then go to 1
and it does nothing). After each rung, with everything else added,

- an added group is **replaced** by the simplest group nested in it that is not significantly
  worse and is physical, in its rung (``replaces`` names the one replaced);
- an added group is **removed** when the model without it is not significantly worse
  (:attr:`removed_` says which and why; the rungs after it move up one).

Both use the ranking's test (held-out Δχ² per channel in units of its floor and a training
F-test, :mod:`~.evidence`); the simplest change wins (removal first, then fewer parameters,
then the least held-out residual), the rungs from there on are recomputed, and the check
repeats until nothing changes. Not done once a ratio has been added (its rung changes the
baseline, not the added columns). The ladder undoes a simplification whose rungs raise the
figure of merit (:meth:`~.earned.Earned._earned_simplify`); a removal whose model alone
already predicts the merit run worse is not tried (:meth:`Simplify._raises_without`: one
export instead of recomputing every rung after it, 1-1.5 s of the real Panda's ladder).
"""

from __future__ import annotations

from typing import Any

from .earned import SIMPLIFY_TOLERANCE


class Simplify:
    """Mixin of :class:`~.identify.Identifier`: the ladder's simplification."""

    added_: list[str]
    rungs_: list[dict[str, Any]]
    candidates_: dict[str, Any]
    fit_: Any

    @property
    def removed_(self) -> dict[str, str]:
        """{candidate key: why the ladder removed it} (added at a rung, not significant once
        the later rungs were added), in the order removed."""
        return self.__dict__.setdefault("_removed", {})

    def _simplify(self) -> None:
        """Replace an added group by a simpler one nested in it, or remove it, when with
        everything else added it is no longer significantly better (see the module)."""
        kept: set[str] = set()
        for _ in range(2 * len(self.added_)):
            if [g["added"] for g in self.rungs_[1:]] != self.added_:
                return  # a ratio rung (or a manual change): the rungs are not the columns
            best = self._simpler(kept)
            if best is None:
                return
            _, key, sk, why = best
            if sk is None and self._raises_without(key):
                kept.add(key)   # (its rungs would be recomputed to be undone)
                continue
            at = self.added_.index(key)
            richer = next((r for r in self.added_[at + 1 :]
                           if key in self._nested_keys(self.candidates_[r])), None)
            if sk is None and richer is not None:
                # a later rung's richer kind on the same joint holds it (a Coulomb friction
                # then a Stribeck friction): that kind takes its rung, so the rungs between
                # are not judged without what it explains
                self.added_.remove(richer)
                self.added_[at] = richer
                self._backfit()
                self._replay(at + 1, {at + 1: key})
            elif sk is None:
                del self.added_[at]
                self.removed_[key] = why
                self._replay(at + 1, {})  # (the switches stay where they were placed)
            else:
                self.added_[at] = sk
                self._backfit()
                self._replay(at + 1, {at + 1: key})

    def _raises_without(self, key: str) -> bool:
        """Does the model without the added group ``key`` predict the merit run worse than
        the current one (the last rung's figure of merit)? Its removal would then be undone
        (:meth:`~.earned.Earned._earned_simplify`): it is not tried. False without a merit
        run; the exports' warm starts are left as they were."""
        before = self.rungs_[-1].get("merit_rms") if self.rungs_ else None
        if before is None or self.__dict__.get("_merit_run") is None:
            return False
        starts = self.__dict__.get("_export_starts")
        saved = (list(self.added_), self.fit_, None if starts is None else dict(starts))
        try:
            self.added_ = [k for k in self.added_ if k != key]
            self.fit_ = self._solve(self.added_)
            after = self._merit_rms()  # type: ignore[attr-defined]
        finally:
            self.added_, self.fit_ = saved[0], saved[1]
            if saved[2] is None:
                self.__dict__.pop("_export_starts", None)
            else:
                self.__dict__["_export_starts"] = saved[2]
        return after is not None and after > before * (1.0 + SIMPLIFY_TOLERANCE)

    def _simpler(self, kept: set[str] = frozenset()  # type: ignore[assignment]
                 ) -> tuple[tuple[int, int, float], str, str | None, str] | None:
        """The simplest change of the added groups that is not significantly worse:
        ((parameters, −parameters removed, held-out weighted SSE), key, the nested key or
        None to remove it, why in words); ``kept``: groups not to remove. Of two groups
        that could each go, the one with more parameters goes first (a Stribeck friction
        whose Coulomb part is not significant beside a viscous friction on its joint, not
        the viscous friction it holds)."""
        best = None
        f1 = self.fit_
        for key in self.added_:
            rich = self.candidates_[key]
            if not rich.structural and len(self.added_) > 1 and key not in kept:
                trial = [k for k in self.added_ if k != key]
                f0 = self._solve(trial, full=False)  # from the Grams: cheap
                sig = self._significance(f0, f1, max(rich.width, 1), key)
                if not sig["significant"]:
                    ch = sig["best_channel"]
                    why = (
                        "not significant once the later rungs were added (what it adds to "
                        f"them: held-out Δχ² {sig['held_gain'][ch]:.3g} on "
                        f"{self.run_.channels[ch]}, significant above {sig['threshold']:.3g}; "
                        f"training F-test p = {sig['p_value']:.2g})"
                    )
                    rank = (0, -rich.width, f0.sse_held_w)   # (the richest first)
                    if best is None or rank < best[0]:
                        best = (rank, key, None, why)
            for sk in self._nested_keys(rich):
                simple = self.candidates_.get(sk)
                if (simple is None or sk in self.added_ or sk in self.removed_
                        or simple.structural or not simple.width):
                    continue
                trial = [sk if k == key else k for k in self.added_]
                if simple.kind == "payload":  # its centre of mass given the others
                    others = tuple(k for k in trial if k != sk)
                    if simple.extra.get("refined_with") != others:
                        self._refine_payload(simple, list(others))
                        self._assemble()
                f0 = self._solve(trial, full=False)
                if self._significance(f0, f1, max(len(f1.theta) - len(f0.theta), 1), key)[
                    "significant"
                ]:
                    continue
                f0 = self._solve(trial)  # with the stds, for the physical check
                off = sum(self.candidates_[k].width for k in trial[: trial.index(sk)])
                sl = slice(off, off + simple.width)
                if not self._physical(sk, f0.theta[sl], f0.sd[sl]):
                    continue
                rank = (simple.width, 0, f0.sse_held_w)
                if best is None or rank < best[0]:
                    best = (rank, key, sk, "")
        return best

    def _replay(self, start: int, replaces: dict[int, str]) -> None:
        """Recompute the rungs from ``start`` on (rung i adds ``added_[i - 1]``), after the
        added list changed there; ``replaces`` {rung: the key its candidate replaced}."""
        rungs = self.rungs_[:start]
        if start > len(self.added_):  # the last rung's group removed
            self.fit_ = self._solve(self.added_)
        for i in range(start, len(self.added_) + 1):
            key = self.added_[i - 1]
            c = self.candidates_[key]
            prev = self._solve(self.added_[: i - 1], full=False)
            self.fit_ = self._solve(self.added_[:i])
            sig = self._significance(prev, self.fit_, c.width, key)
            rung = self._rung(
                key,
                {
                    "kind": c.kind,
                    "joint": c.joint,
                    "input": c.public_input(),
                    "significance": self._sig_record(sig),
                    "explained": (
                        1.0 - self.fit_.sse_held_w / prev.sse_held_w if prev.sse_held_w > 0 else 0.0
                    ),
                },
            )
            old = next((g for g in self.rungs_[1:] if g["added"] == key), {})
            if i in replaces or old.get("replaces"):
                rung["replaces"] = was = replaces.get(i, old.get("replaces"))
                rung["replaces_why"] = (
                    f"this effect, added at a later rung, holds {was}, which is not "
                    "significant beside it"
                    if was in self._nested_keys(c) else
                    "it is not significantly better once the later rungs were added")
            rungs.append(rung)
        self.rungs_ = rungs
