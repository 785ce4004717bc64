"""Reading a grid study: main effects per joint (which joint's RSF moves an objective), the
best designs per objective, and the proximal-versus-distal comparison.

A full-factorial grid allows the classical main-effect estimate: for joint j and each of its
values, the mean of an objective over all designs with that value (every combination of the
other joints equally represented). The effect of raising joint j from its lowest to its
highest value is the difference of those two means.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .space import DesignSpace

__all__ = ["main_effects", "effect_table", "best_designs", "proximal_distal"]


def main_effects(table: pd.DataFrame, space: DesignSpace, objective: str) -> np.ndarray:
    """(k, L) mean of ``objective`` per joint and value of a grid study (NaN for a joint
    with fewer values than L)."""
    if not space.is_grid:
        raise ValueError("main effects need a grid design space")
    L = max(len(v) for v in space.values)
    out = np.full((len(space.joints), L), np.nan)
    y = table[objective].to_numpy(dtype=float)
    for c, (j, vals) in enumerate(zip(space.joints, space.values)):
        col = table[f"rsf.{j}"].to_numpy()
        for i, v in enumerate(vals):
            out[c, i] = np.nanmean(y[col == v])
    return out


def effect_table(table: pd.DataFrame, space: DesignSpace, objectives: Sequence[str]
                 ) -> pd.DataFrame:
    """Per joint: the change of each objective when the joint goes from its lowest to its
    highest value (averaged over the other joints' values)."""
    rows = []
    for c, j in enumerate(space.joints):
        lo, hi = int(np.argmin(space.values[c])), int(np.argmax(space.values[c]))
        r = {"joint": j, "from": space.values[c][lo], "to": space.values[c][hi]}
        for o in objectives:
            me = main_effects(table, space, o)
            r[o] = me[c, hi] - me[c, lo]
        rows.append(r)
    return pd.DataFrame(rows)


def best_designs(table: pd.DataFrame, summary: dict, objectives: Sequence[str], *,
                 merge: bool = False) -> pd.DataFrame:
    """The best design (its ρ per joint and the objective values) per objective; with
    ``merge`` one row per distinct design, ``objective`` listing those it is best under."""
    rsf = [c for c in table.columns if c.startswith("rsf.")]
    rows: list[dict] = []
    seen: dict[int, dict] = {}
    for o in objectives:
        b = summary["best"].get(o)
        if b is None:
            continue
        if merge and b["row"] in seen:
            seen[b["row"]]["objective"] += f", {o}"
            continue
        r = table.iloc[b["row"]]
        d = {"objective": o, "design": int(b.get("design", b["row"])),
             **{c: float(r[c]) for c in rsf},
             **{p: float(r[p]) for p in objectives}}
        seen[b["row"]] = d
        rows.append(d)
    return pd.DataFrame(rows)


def proximal_distal(table: pd.DataFrame, space: DesignSpace, benefit: str, costs: Sequence[str],
                    ) -> pd.DataFrame:
    """Per joint: the benefit (e.g. ``fa_share``) bought by raising its RSF from lowest to
    highest, the costs it incurs, and the benefit per unit of each cost (the joints ordered
    from the base)."""
    eff = effect_table(table, space, [benefit, *costs])
    for c in costs:
        with np.errstate(invalid="ignore", divide="ignore"):
            eff[f"{benefit}_per_{c}"] = eff[benefit] / eff[c]
    return eff
