"""Flags and summary of a results table seen chunk by chunk: constraints, the Pareto front
among the feasible designs and the best design per objective, in two passes that hold one
chunk (and the current front) in memory at a time.

Pass 1 (:meth:`Finisher.scan`): the ``feasible`` flag of each row, the front of the
feasible rows (:class:`~.pareto.FrontMerger`) and the best feasible value of every
objective. Pass 2 (:meth:`Finisher.label`): the ``feasible``, ``binding``, ``margin`` and
``pareto`` columns of each chunk, and the design chosen per objective among ties (within
1e-12 of the best value; ties go to the design best on the Pareto objectives in order,
then the lowest row). The same code runs on a whole in-memory table (one chunk).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from .constraints import Constraint, evaluate_constraints
from .pareto import FrontMerger, to_minimization

__all__ = ["Finisher"]


class Finisher:
    """See the module docstring.

    Parameters
    ----------
    pareto : objectives of the Pareto front
    infos : ``{"name", "sense", ...}`` of every objective column (the ``best`` entries)
    constraints : the study's constraints
    """

    def __init__(self, pareto: Sequence[str], infos: Sequence[dict[str, str]],
                 constraints: Sequence[Constraint] = ()) -> None:
        self.pareto = list(pareto)
        sense = {i["name"]: i["sense"] for i in infos}
        self.senses = [sense[p] for p in self.pareto]
        self.infos = list(infos)
        self.constraints = list(constraints)
        self.merger = FrontMerger(self.senses)
        self.rows = 0
        self.feasible = 0
        self._bestval: dict[str, float] = {}
        self._best: dict[str, tuple] = {}
        self._front: np.ndarray | None = None
        self._row2 = 0
        self._binding: dict[str, int] = {}

    # ------------------------------------------------------------------ pass 1
    def scan(self, frame: pd.DataFrame) -> None:
        """Pass 1 over the next rows of the table."""
        rows = np.arange(self.rows, self.rows + len(frame))
        self.rows += len(frame)
        feas = evaluate_constraints(frame, self.constraints)["feasible"].to_numpy()
        self.feasible += int(feas.sum())
        self.merger.add(rows[feas], frame[self.pareto].to_numpy(dtype=float)[feas])
        for inf in self.infos:
            col = frame[inf["name"]].to_numpy(dtype=float)[feas]
            if not np.isfinite(col).any():
                continue
            b = float(np.nanmax(col) if inf["sense"] == "max" else np.nanmin(col))
            old = self._bestval.get(inf["name"])
            if old is None or (b > old if inf["sense"] == "max" else b < old):
                self._bestval[inf["name"]] = b

    # ------------------------------------------------------------------ pass 2
    def label(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Pass 2: ``frame`` with ``feasible`` (``binding``, ``margin``) and ``pareto``
        columns (frames in the order of pass 1)."""
        if self._front is None:
            self._front = np.sort(self.merger.ids)
        rows = np.arange(self._row2, self._row2 + len(frame))
        self._row2 += len(frame)
        con = evaluate_constraints(frame, self.constraints)
        out = frame.copy()
        for c in con.columns:
            out[c] = con[c].to_numpy()
        out["pareto"] = np.isin(rows, self._front)
        feas = con["feasible"].to_numpy()
        if "binding" in con:
            lab, cnt = np.unique(con["binding"].to_numpy(dtype=str), return_counts=True)
            for a, c in zip(lab.tolist(), cnt.tolist()):
                self._binding[a] = self._binding.get(a, 0) + c
        key = to_minimization(frame[self.pareto].to_numpy(dtype=float), self.senses)
        key = np.where(np.isnan(key), np.inf, key)
        rsf = [c for c in frame.columns if c.startswith("rsf.")]
        for name, b in self._bestval.items():
            col = frame[name].to_numpy(dtype=float)
            cand = np.flatnonzero(feas & (np.abs(col - b) <= 1e-12 * max(1.0, abs(b))))
            if not len(cand):
                continue
            i = int(cand[np.lexsort(key[cand].T[::-1])[0]])
            k = (*key[i].tolist(), int(rows[i]))
            if name not in self._best or k < self._best[name][0]:
                r = frame.iloc[i]
                self._best[name] = (k, {"row": int(rows[i]), "design": int(r["design"]),
                                        "value": float(col[i]),
                                        "rsf": {c[4:]: float(r[c]) for c in rsf}})
        return out

    # ------------------------------------------------------------------ result
    def summary(self) -> dict[str, Any]:
        """``pareto`` (rows), ``best``, ``feasible`` (count), ``constraints`` and
        ``binding`` (how many designs each constraint binds, after pass 2)."""
        front = np.sort(self.merger.ids) if self._front is None else self._front
        return {"pareto": [int(i) for i in front],
                "best": {i["name"]: self._best[i["name"]][1] for i in self.infos
                         if i["name"] in self._best},
                "feasible": self.feasible,
                "constraints": [c.label for c in self.constraints],
                "binding": dict(sorted(self._binding.items(), key=lambda kv: -kv[1]))}
