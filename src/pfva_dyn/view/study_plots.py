"""Figures of RSF design studies (matplotlib, Agg): Pareto scatter matrices, torque
distributions of chosen designs, RSF profiles of the best designs, main effects per joint.
Every function writes one PNG atomically and returns its path."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from .._atomic import atomic_write
from ..dynamics import InputTorques  # noqa: E402

__all__ = ["plot_pareto_matrix", "plot_design_torques", "plot_rsf_profiles",
           "plot_main_effects", "write_study_figures"]


def _save(fig, path: str | Path, dpi: int = 72) -> Path:
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    finally:
        plt.close(fig)


def _label(name: str, units: Mapping[str, str]) -> str:
    u = units.get(name, "")
    return f"{name} [{u}]" if u and u != "-" else name


def plot_pareto_matrix(table: pd.DataFrame, objectives: Sequence[str], path: str | Path, *,
                       units: Mapping[str, str] | None = None,
                       other: pd.DataFrame | None = None, other_label: str = "optimizer",
                       title: str = "") -> Path:
    """Scatter matrix of ``objectives``: every design (grey), the Pareto set (``pareto``
    column, orange) and optionally another set (e.g. the optimizer's Pareto set, blue)."""
    units = units or {}
    k = len(objectives)
    fig, axes = plt.subplots(k, k, figsize=(2.3 * k + 1, 2.3 * k + 0.6), squeeze=False)
    front = table[table["pareto"]] if "pareto" in table else table.iloc[:0]
    for r, yo in enumerate(objectives):
        for c, xo in enumerate(objectives):
            ax = axes[r, c]
            if r == c:
                ax.hist(table[xo].dropna(), bins=20, color="0.7")
                if len(front):
                    ax.hist(front[xo].dropna(), bins=20, color="tab:orange", alpha=0.7)
            else:
                if other is not None and len(other):
                    ax.scatter(other[xo], other[yo], s=5, c="tab:blue", alpha=0.35, lw=0,
                               label=other_label)
                ax.scatter(table[xo], table[yo], s=9, c="0.6", lw=0, label="all designs")
                if len(front):
                    ax.scatter(front[xo], front[yo], s=16, c="tab:orange", lw=0,
                               label="Pareto (grid)" if other is not None else "Pareto")
            if r == k - 1:
                ax.set_xlabel(_label(xo, units), fontsize=8)
            if c == 0:
                ax.set_ylabel(_label(yo, units), fontsize=8)
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3)
    h, lab = axes[0, 1 if k > 1 else 0].get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="upper right", fontsize=8, markerscale=2)
    fig.suptitle(title or "Pareto scatter matrix", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return _save(fig, path)


def plot_design_torques(designs: Mapping[str, tuple[np.ndarray, InputTorques]],
                        joint_names: Sequence[str], path: str | Path, *, title: str = "") -> Path:
    """Total VA (left) and FA (right) torque per joint over the task for each chosen design
    (one row per design); ``designs`` maps a label to (t, InputTorques)."""
    rows = len(designs)
    fig, axes = plt.subplots(rows, 2, figsize=(10, 2.1 * rows + 0.8), squeeze=False,
                             sharex=True)
    n = len(joint_names)
    for r, (label, (t, tq)) in enumerate(designs.items()):
        tot = tq.total
        for c, (role, sl) in enumerate((("VA", slice(0, n)), ("FA", slice(n, None)))):
            ax = axes[r, c]
            y = tot[:, sl]
            names = [nm.rsplit(".", 1)[0] for nm in tq.names[sl]]
            for j in range(y.shape[1]):
                ax.plot(t, y[:, j], lw=1.0, label=names[j])
            ax.set_title(f"{label}: {role}", fontsize=8)
            ax.set_ylabel(f"{role} (N·m)", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("Time (s)", fontsize=8)
    axes[0, 1].legend(fontsize=6, ncol=2)
    fig.suptitle(title or "Torque distribution of chosen designs", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return _save(fig, path)


def plot_rsf_profiles(best: pd.DataFrame, joint_names: Sequence[str], path: str | Path, *,
                      title: str = "") -> Path:
    """RSF along the arm (log scale, base to tip) of the best design per objective, the
    view of Fig. 8.13–8.14; ``best`` has ``objective`` and ``rsf.<joint>`` columns."""
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(1, len(joint_names) + 1)
    for k, (_, r) in enumerate(best.iterrows()):
        y = [r[f"rsf.{j}"] for j in joint_names]
        ax.plot(x + 0.04 * (k - len(best) / 2), y, marker="o", lw=1.2, label=r["objective"])
    ax.set_yscale("log")
    ax.set_xticks(x, [f"J{i}" for i in x])
    ax.set_xlabel("joint (base → tip)")
    ax.set_ylabel("RSF ρ (log)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "Best RSF distribution per objective", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_main_effects(effects: pd.DataFrame, objectives: Sequence[str], path: str | Path, *,
                      units: Mapping[str, str] | None = None,
                      senses: Mapping[str, str] | None = None, title: str = "") -> Path:
    """Bars per joint (base → tip): the change of each objective when that joint's RSF goes
    from its lowest to its highest value, averaged over the other joints (main effects);
    green where the change improves the objective (``senses``), red where it worsens it."""
    units = units or {}
    senses = senses or {}
    k = len(objectives)
    fig, axes = plt.subplots(1, k, figsize=(3.1 * k + 0.5, 3.3), squeeze=False)
    x = np.arange(len(effects))
    labels = [f"J{i + 1}" for i in x]
    for c, o in enumerate(objectives):
        ax = axes[0, c]
        v = effects[o].to_numpy(dtype=float)
        up = senses.get(o, "max") == "max"
        ax.bar(x, v, color=["tab:green" if (a >= 0) == up else "tab:red" for a in v])
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_title(_label(o, units) + (f" ({senses[o]})" if o in senses else ""),
                     fontsize=8)
        ax.axhline(0, color="k", lw=0.6)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title or "Change when one joint's RSF goes from lowest to highest",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return _save(fig, path)


def write_study_figures(study, result, out: str | Path, *, designs: int = 3,
                        optimizer=None) -> list[Path]:
    """The standard figures of a study in ``out``: ``pareto_matrix.png``,
    ``torques_best.png`` (the best designs under the first ``designs`` Pareto objectives),
    ``rsf_profiles.png`` and, for grids, ``main_effects.png``."""
    from ..studies.analysis import best_designs, effect_table

    out = Path(out)
    tab, summ = result.table, result.summary
    units = {o["name"]: o["unit"] for o in summ["objectives"]}
    par = list(summ["pareto_objectives"])
    paths = [plot_pareto_matrix(tab, par, out / "pareto_matrix.png", units=units,
                                other=None if optimizer is None else optimizer.table,
                                title=f"{summ['robot']}, {summ['task']['name']}: "
                                      f"{summ['designs']} designs")]
    joints = [c[4:] for c in tab.columns if c.startswith("rsf.")]
    best = best_designs(tab, summ, par)
    groups: dict[tuple[float, ...], list[str]] = {}
    for _, r in best.iterrows():
        groups.setdefault(tuple(float(r[f"rsf.{j}"]) for j in study.space.joints),
                          []).append(r["objective"])
    chosen = {}
    for rsf, objs in list(groups.items())[:designs]:
        label = f"best {', '.join(objs)}: ρ = " + "/".join(f"{v:g}" for v in rsf)
        chosen[label] = (study.task_data().t, study.torques(list(rsf)))
    if chosen:
        paths.append(plot_design_torques(chosen, study.robot.joint_names,
                                         out / "torques_best.png"))
    if len(best):
        paths.append(plot_rsf_profiles(best, joints, out / "rsf_profiles.png"))
    if study.space.is_grid and all(len(v) > 1 for v in study.space.values):
        eff = effect_table(tab, study.space, par)
        senses = {o["name"]: o["sense"] for o in summ["objectives"]}
        paths.append(plot_main_effects(eff, par, out / "main_effects.png", units=units,
                                       senses=senses))
    return paths
