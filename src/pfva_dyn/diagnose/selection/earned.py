"""Every rung earns its place: the ladder's rungs judged on the figure of merit.

Significance is judged on the fitting band and the held-out part, in units of the noise
floor; a rung can pass it and still make the model's prediction worse in the band of the
figure of merit (:mod:`~.merit`: the held-out RMS of the exported model, :attr:`model_`, in
a fixed band), for example when the floor is too low (torques stored already low-passed)
or the effect is fitted on a training part that the held-out part contradicts. Given a run
prepared in the merit band (:func:`~.merit.merit_run`), :meth:`~.identify.Identifier.ladder`
judges every rung on it (:class:`Earned`, a mixin of the Identifier):

* after a rung is added, the figure of merit of the model with it is computed; if it is
  higher than before the rung, the rung is undone (the Identifier's state restored exactly,
  :meth:`Earned._snapshot`), the candidate is refused for the rest of the ladder
  (:attr:`refused_`, with the reason) and the next significant physical candidate is tried,
  at most :data:`MERIT_TRIES` per rung;
* the replacements of the ladder's simplification (an added group by a simpler one nested
  in it) are undone when the rungs recomputed after them raise the figure of merit.

Every rung records ``merit_rms`` [N·m] (None without a merit run, or when the model cannot be
exported).
"""

from __future__ import annotations

import copy
import warnings
from typing import Any

import numpy as np

from .merit import held_out_merit

#: The most candidates (significant and physical, best first) tried at one rung before the
#: ladder stops because each raises the figure of merit.
MERIT_TRIES = 3

#: How much a simplification may raise the figure of merit (relative) and still be kept:
#: removing a group the training F-test no longer supports, or replacing it by a simpler
#: one, costs a little held-out fit where the group had absorbed part of what the model
#: cannot say (a low pass modelled approximately). On 32 generated runs with real-log
#: habits (UR5, Z1, Panda, xArm 7) the simplifications undone for raising it rose by
#: 0.1–0.9 % (a viscous friction split in two, an inertial group), one by 2.8 %.
SIMPLIFY_TOLERANCE = 0.01

#: What a snapshot of the Identifier's state leaves out: the runs' states (snapshotted by
#: :meth:`~.stats.Runs.snapshot`) and the merit run itself.
_NOT_STATE = ("_parts", "_merit_run")


def _copied(state: dict[str, Any]) -> dict[str, Any]:
    """A copy of the Identifier's attributes deep enough that a trial rung changes none of
    them: arrays (the Grams are added to in place), lists and dicts (one level), and the
    candidates (their ``extra`` is updated in place by a placement or a payload's
    refinement)."""
    out: dict[str, Any] = {}
    for k, v in state.items():
        if k == "candidates_":
            cands = {}
            for kk, c in v.items():
                c2 = copy.copy(c)
                c2.extra = dict(c.extra)
                cands[kk] = c2
            out[k] = cands
        elif isinstance(v, np.ndarray):
            out[k] = v.copy()
        elif isinstance(v, (list, dict)):
            out[k] = copy.copy(v)
        else:
            out[k] = v
    return out


class Earned:
    """Mixin of :class:`~.identify.Identifier`: the figure of merit of each rung."""

    _parts: Any
    model_: Any
    rungs_: list[dict[str, Any]]

    @property
    def refused_(self) -> dict[str, str]:
        """{candidate key: why the ladder refused it} (a rung that raised the figure of
        merit), in the order refused."""
        return self.__dict__.setdefault("_refused", {})

    def _merit_rms(self) -> float | None:
        """The figure of merit [N·m] of the current model (:attr:`model_`) on the merit run
        given to the ladder; None without one, or when the model cannot be exported."""
        run = self.__dict__.get("_merit_run")
        if run is None:
            return None
        with warnings.catch_warnings():  # (the export's warnings: said when it is saved)
            warnings.simplefilter("ignore")
            try:
                spec = self.model_
            except (ValueError, KeyError):
                return None
        v = held_out_merit(spec, run)
        return v if np.isfinite(v) else None

    def _snapshot(self) -> tuple[dict[str, Any], Any]:
        """The Identifier's state (and its runs'), for :meth:`_restore`."""
        state = {k: v for k, v in self.__dict__.items() if k not in _NOT_STATE}
        return _copied(state), self._parts.snapshot()

    def _restore(self, snap: tuple[dict[str, Any], Any]) -> None:
        """The state of :meth:`_snapshot` ``snap`` again (``snap`` can be restored again)."""
        state, parts = snap
        for k in [k for k in self.__dict__ if k not in state and k not in _NOT_STATE]:
            del self.__dict__[k]
        self.__dict__.update(_copied(state))
        self._parts.restore(parts)

    @staticmethod
    def _raises(before: float | None, after: float | None) -> bool:
        """Does ``after`` raise the figure of merit above ``before`` (both known)?"""
        return before is not None and after is not None and after > before

    def _merit_monotone(self) -> bool:
        """No rung's figure of merit above the one before it (unknown ones skipped)."""
        seen = [g.get("merit_rms") for g in self.rungs_]
        known = [v for v in seen if v is not None]
        return all(b <= a for a, b in zip(known[:-1], known[1:]))

    def _refuse(self, key: str, before: float, after: float) -> None:
        self.refused_[key] = (
            f"raises the figure of merit from {before:.4g} to {after:.4g} N·m "
            f"(held-out RMS in the merit band)"
        )

    def _earned_simplify(self, simplify: Any) -> None:
        """Run the ladder's simplification ``simplify()``; undo it when the rungs it
        recomputes raise the figure of merit (more than :data:`SIMPLIFY_TOLERANCE` above the
        model's before it, or one rung above the one before it)."""
        if self.__dict__.get("_merit_run") is None:
            simplify()
            return
        before = self.rungs_[-1].get("merit_rms")
        snap = self._snapshot()
        added = list(getattr(self, "added_", []))
        simplify()
        if list(getattr(self, "added_", [])) == added:
            return
        after = self.rungs_[-1].get("merit_rms")
        if (before is not None and after is not None
                and after > before * (1.0 + SIMPLIFY_TOLERANCE)) or not self._merit_monotone():
            self._restore(snap)

    def _add_earned(self, ok: list[dict[str, Any]]) -> str | None:
        """Add the first candidate of ``ok`` (significant, physical, not refused; best
        first) whose rung does not raise the figure of merit, trying at most
        :data:`MERIT_TRIES`; the others tried are undone and refused. Returns None when one
        was added, else the ladder's stop reason."""
        before = self.rungs_[-1].get("merit_rms")
        if before is None:  # no merit run (or no exportable model): significance alone
            self._add_key(ok[0]["key"])
            self.rungs_.append(self._rung(ok[0]["key"], ok[0]))
            return None
        tried = []
        for best in ok[:MERIT_TRIES]:
            snap = self._snapshot()
            self._add_key(best["key"])
            rung = self._rung(best["key"], best)
            if not self._raises(before, rung["merit_rms"]):
                self.rungs_.append(rung)
                return None
            self._restore(snap)
            self._refuse(best["key"], before, rung["merit_rms"])
            tried.append(best["key"])
        who = (f"each of the {len(tried)} best significant and physical candidates raises"
               if len(tried) > 1 else "the only significant and physical candidate raises")
        return f"{who} the figure of merit above {before:.4g} N·m (refused: {', '.join(tried)})"

    def _refused_words(self) -> str:
        """``"; refused ..."`` naming the candidates refused so far (or "")."""
        r = self.refused_
        return f"; refused for raising the figure of merit: {', '.join(r)}" if r else ""

    def _set_merit(self, merit: Any) -> None:
        """Keep the merit run for the ladder (None: none) and judge the current rung on it."""
        from ..states.preparation import PreparedRun

        if merit is None:
            self.__dict__.pop("_merit_run", None)
            return
        if not isinstance(merit, PreparedRun):
            raise TypeError(
                f"Identifier.ladder: merit = {merit!r:.60} ({type(merit).__name__}); expected "
                "a PreparedRun from merit_run(measurement, robot, ...)"
            )
        mine = tuple(self.run_.channels)  # type: ignore[attr-defined]
        if tuple(merit.channels) != mine:
            raise ValueError(
                f"Identifier.ladder: the merit run's channels {list(merit.channels)[:8]} are "
                f"not the fitted run's {list(mine)[:8]}: prepare it with merit_run from the "
                "same measurement(s) and robot"
            )
        self._merit_run = merit
        if self.rungs_[-1].get("merit_rms") is None:
            self.rungs_[-1]["merit_rms"] = self._merit_rms()
