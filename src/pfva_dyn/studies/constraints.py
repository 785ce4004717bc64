"""Design constraints: limits on objective columns, a ``feasible`` flag and the binding
constraint of every design.

A constraint bounds one column of the results table from above (``max``) or below
(``min``): ``motor_inertia <= 0.05``, ``coupling_max <= 0.1``,
``efficiency_roundtrip >= 0.9``, per joint ``peak_torque_fa.joint1 <= 30``. The limit
``rated`` bounds a peak input torque by that input's rated torque, the design torque the
catalog sized it for (``design_torque_va.<joint>``, ``design_torque_fa.<joint>``):
``peak_torque_fa.joint2 <= rated``, or ``peak_torque_fa <= rated`` / ``peak_torque <=
rated`` for every FA / every input.

Every design gets ``feasible`` (all limits met), ``binding`` (the constraint with the
least relative margin: the violated one furthest out, or the one closest to its limit) and
``margin`` (that relative margin, ``(limit - value) / |limit|`` for an upper bound; < 0
means violated). A NaN value violates its constraint; an input a design does not have (a
Gear joint's FA) is not constrained by ``rated``.

>>> from pfva_dyn.studies.constraints import parse_constraints
>>> [c.label for c in parse_constraints(max=["motor_inertia=0.05"], min=["fa_share=1.5"])]
['motor_inertia<=0.05', 'fa_share>=1.5']
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["Constraint", "parse_constraints", "check_constraints", "evaluate_constraints"]

RATED = "rated"
_RATED_OF = {"peak_torque_va": ("va",), "peak_torque_fa": ("fa",),
             "peak_torque": ("va", "fa")}


@dataclass(frozen=True)
class Constraint:
    """``column <= limit`` (``bound = "max"``) or ``column >= limit`` (``"min"``).

    ``limit`` is a number in the column's unit, or ``"rated"`` for peak input torques.
    """

    column: str
    bound: str
    limit: float | str

    def __post_init__(self) -> None:
        if self.bound not in ("max", "min"):
            raise ValueError(f"constraint bound {self.bound!r}; expected 'max' or 'min'")
        if isinstance(self.limit, str):
            if self.limit != RATED:
                raise ValueError(f"constraint {self.column}: limit {self.limit!r}; expected a "
                                 f"number or {RATED!r}")
            if self.bound != "max" or self.column.split(".", 1)[0] not in _RATED_OF:
                raise ValueError(f"limit 'rated' bounds a peak input torque from above: "
                                 f"--max peak_torque_va|peak_torque_fa|peak_torque[.JOINT]"
                                 f"=rated, not {'--' + self.bound} {self.column}=rated")
        elif not np.isfinite(float(self.limit)):
            raise ValueError(f"constraint {self.column}: limit {self.limit!r}; expected a "
                             "finite number")

    @property
    def label(self) -> str:
        lim = self.limit if isinstance(self.limit, str) else f"{float(self.limit):g}"
        return f"{self.column}{'<=' if self.bound == 'max' else '>='}{lim}"

    @classmethod
    def parse(cls, text: str, bound: str | None = None) -> Constraint:
        """``"OBJ=V"`` with ``bound`` (the CLI's ``--max``/``--min``), or ``"OBJ<=V"`` /
        ``"OBJ>=V"``."""
        t = str(text).strip()
        m = re.fullmatch(r"\s*([^<>=\s]+)\s*(<=|>=|=)\s*(\S+)\s*", t)
        if m is None or (m.group(2) == "=") != (bound is not None):
            want = "OBJ=VALUE" if bound else "OBJ<=VALUE or OBJ>=VALUE"
            raise ValueError(f"constraint {text!r}; expected {want} (e.g. motor_inertia"
                             f"{'=' if bound else '<='}0.05, peak_torque_fa.joint1"
                             f"{'=' if bound else '<='}rated)")
        col, op, val = m.groups()
        b = bound if op == "=" else ("max" if op == "<=" else "min")
        if val == RATED:
            return cls(col, b, RATED)
        try:
            v = float(val)
        except ValueError:
            raise ValueError(f"constraint {text!r}: limit {val!r} is not a number; expected "
                             f"a number or {RATED!r}") from None
        return cls(col, b, v)

    def checks(self, columns: Sequence[str]) -> list[tuple[str, str | None]]:
        """(value column, limit column or None) pairs this constraint checks."""
        if isinstance(self.limit, str):
            base, _, joint = self.column.partition(".")
            joints = [joint] if joint else [c.split(".", 1)[1] for c in columns
                                            if c.startswith("design_torque_va.")]
            return [(f"peak_torque_{r}.{j}", f"design_torque_{r}.{j}")
                    for j in joints for r in _RATED_OF[base]]
        return [(self.column, None)]


def parse_constraints(max: Iterable[str] = (), min: Iterable[str] = (),
                      constraints: Iterable[str | Constraint] = ()) -> list[Constraint]:
    """Constraints from the CLI's ``--max OBJ=V`` and ``--min OBJ=V`` and from
    ``Constraint`` objects or ``"OBJ<=V"`` / ``"OBJ>=V"`` strings."""
    out = []
    for bound, items in (("max", max), ("min", min)):
        for t in items or ():
            try:
                out.append(Constraint.parse(t, bound))
            except ValueError as e:
                raise ValueError(f"--{bound} {t}: {e}") from None
    out += [c if isinstance(c, Constraint) else Constraint.parse(c) for c in constraints or ()]
    return out


def check_constraints(constraints: Sequence[Constraint], columns: Sequence[str]) -> None:
    """Every column a constraint names exists; else a ValueError naming it and the
    choices."""
    cols = set(columns)
    for c in constraints:
        for v, lim in c.checks(columns):
            if v not in cols or (lim is not None and lim not in cols):
                aggr = [k for k in columns if "." not in k and k != "design"]
                raise ValueError(f"constraint {c.label}: no column {v!r} in the study; "
                                 f"expected an objective {aggr} or <objective>.<joint> "
                                 f"(e.g. peak_torque_fa.{_first_joint(columns)})")


def _first_joint(columns: Sequence[str]) -> str:
    return next((c.split(".", 1)[1] for c in columns if c.startswith("rsf.")), "JOINT")


def evaluate_constraints(table: pd.DataFrame, constraints: Sequence[Constraint]
                         ) -> pd.DataFrame:
    """``feasible`` (bool), ``binding`` (str) and ``margin`` (float) of every row of
    ``table`` (one column set per design; see the module docstring)."""
    D = len(table)
    if not constraints:
        return pd.DataFrame({"feasible": np.ones(D, dtype=bool)}, index=table.index)
    margins, labels = [], []
    for c in constraints:
        for vcol, lcol in c.checks(list(table.columns)):
            v = table[vcol].to_numpy(dtype=float)
            lim = (table[lcol].to_numpy(dtype=float) if lcol is not None
                   else np.full(D, float(c.limit)))
            scale = np.where(np.abs(lim) > 0, np.abs(lim), 1.0)
            with np.errstate(invalid="ignore"):
                m = (lim - v) / scale if c.bound == "max" else (v - lim) / scale
            m = np.where(np.isnan(v), -np.inf, m)
            m = np.where(np.isnan(lim), np.inf, m)         # no such input: unconstrained
            margins.append(m)
            labels.append(c.label if lcol is None else f"{vcol}<={RATED}")
    M = np.stack(margins, axis=1)
    k = np.argmin(M, axis=1)
    mm = M[np.arange(D), k]
    lab = np.array(labels, dtype=object)[k] if D else np.array([], dtype=object)
    return pd.DataFrame({"feasible": mm >= 0, "binding": lab, "margin": mm},
                        index=table.index)
