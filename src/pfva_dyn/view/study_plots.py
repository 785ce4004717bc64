"""Figures of RSF design studies (matplotlib, Agg): Pareto scatter matrices, parallel
coordinates of the front, torque distributions of chosen designs, RSF profiles of the best
designs, main effects per joint. Every design shown is named by its number and ρ per joint
(:func:`~pfva_dyn.studies.design_label`). Every function writes one PNG atomically and
returns its path."""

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

__all__ = ["plot_pareto_matrix", "plot_parallel", "plot_design_torques", "plot_rsf_profiles",
           "plot_main_effects", "write_study_figures"]


def _save(fig, path: str | Path, dpi: int = 72) -> Path:
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    finally:
        plt.close(fig)


def _label(name: str, units: Mapping[str, str]) -> str:
    u = units.get(name, "")
    return f"{name} [{u}]" if u and u != "-" else name


def _room_labels(front: pd.DataFrame, rsf_cols: Sequence[str], keep: Sequence[int]
                 ) -> dict[int, str]:
    """Design number → text for the front points there is room to label: all of them with
    their ρ (up to 8 points), all with their number (up to 40), else the ``keep`` designs
    (the best per objective)."""
    if "design" not in front:
        return {}
    if len(front) <= 8:
        return {int(r["design"]): f"{int(r['design'])}: "
                + "/".join(f"{r[c]:g}" for c in rsf_cols) for _, r in front.iterrows()}
    if len(front) <= 40:
        return {int(d): str(int(d)) for d in front["design"]}
    return {int(d): str(int(d)) for d in keep}


def plot_pareto_matrix(table: pd.DataFrame, objectives: Sequence[str], path: str | Path, *,
                       units: Mapping[str, str] | None = None,
                       other: pd.DataFrame | None = None, other_label: str = "optimizer",
                       title: str = "", label: Sequence[int] = (),
                       max_points: int = 20000) -> Path:
    """Scatter matrix of ``objectives``: the designs (grey; infeasible ones pale, if there
    is a ``feasible`` column), the Pareto set (``pareto`` column, orange) and optionally
    another set (e.g. the optimizer's Pareto set, blue). Front points are labelled with
    their design number (and ρ) where there is room, else the designs ``label`` (the best
    per objective). More than ``max_points`` designs: a fixed random sample of them is
    drawn in grey (the front always whole)."""
    units = units or {}
    k = len(objectives)
    fig, axes = plt.subplots(k, k, figsize=(2.3 * k + 1, 2.3 * k + 0.6), squeeze=False)
    front = table[table["pareto"]] if "pareto" in table else table.iloc[:0]
    rest = table
    if len(rest) > max_points:
        rest = rest.iloc[np.sort(np.random.default_rng(0).choice(len(rest), max_points,
                                                                 replace=False))]
    feas = rest["feasible"].to_numpy(bool) if "feasible" in rest else np.ones(len(rest), bool)
    rsf_cols = [c for c in table.columns if c.startswith("rsf.")]
    texts = _room_labels(front, rsf_cols, label)
    sampled = f" (a sample of {len(rest)})" if len(rest) < len(table) else ""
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
                ax.scatter(rest[xo][feas], rest[yo][feas], s=9, c="0.6", lw=0,
                           label=f"all designs{sampled}" if feas.all() else
                           f"feasible designs{sampled}")
                if not feas.all():
                    ax.scatter(rest[xo][~feas], rest[yo][~feas], s=6, c="tab:red",
                               alpha=0.25, lw=0, label="infeasible")
                if len(front):
                    ax.scatter(front[xo], front[yo], s=16, c="tab:orange", lw=0,
                               label="Pareto (grid)" if other is not None else "Pareto")
                    for _, fr in front[front["design"].isin(list(texts))].iterrows() \
                            if texts else ():
                        ax.annotate(texts[int(fr["design"])], (fr[xo], fr[yo]), fontsize=5,
                                    xytext=(2, 2), textcoords="offset points", color="0.15")
            if r == k - 1:
                ax.set_xlabel(_label(xo, units), fontsize=8)
            if c == 0:
                ax.set_ylabel(_label(yo, units), fontsize=8)
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3)
    h, lab = axes[0, 1 if k > 1 else 0].get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="lower center", fontsize=8, markerscale=2, ncol=len(h))
    note = ("labels: design number" + (": ρ per joint" if len(front) <= 8 else "")
            if texts else "")
    fig.suptitle((title or "Pareto scatter matrix") + (f"\n{note}" if note else ""),
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.03, 1, 0.95))
    return _save(fig, path)


def plot_parallel(front: pd.DataFrame, columns: Sequence[str], path: str | Path, *,
                  units: Mapping[str, str] | None = None,
                  senses: Mapping[str, str] | None = None,
                  highlight: Mapping[int, str] | None = None, title: str = "",
                  max_lines: int = 5000) -> Path:
    """Parallel coordinates of the Pareto front: one line per design across ``columns``
    (ρ per joint on a log axis, then the objectives, each scaled to its range over the
    front with its extremes written at the axis ends; "better" marked per objective).
    ``highlight`` maps design numbers to labels drawn in colour (e.g. the best per
    objective). A front of more than ``max_lines`` designs is drawn as a fixed random
    sample of them (the axis ranges are those of the whole front)."""
    from matplotlib.collections import LineCollection

    units, senses, highlight = units or {}, senses or {}, dict(highlight or {})
    cols = list(columns)
    V = front[cols].to_numpy(dtype=float).copy()
    for c, name in enumerate(cols):
        if name.startswith("rsf."):
            V[:, c] = np.log10(np.abs(V[:, c]))
    lo, hi = np.nanmin(V, 0) if len(V) else np.zeros(len(cols)), \
        np.nanmax(V, 0) if len(V) else np.ones(len(cols))
    span = np.where(hi > lo, hi - lo, 1.0)
    Y = (V - lo) / span
    x = np.arange(len(cols))
    fig, ax = plt.subplots(figsize=(1.2 * len(cols) + 2.5, 4.6 + 0.22 * len(highlight)))
    Ys = Y
    if len(Y) > max_lines:
        Ys = Y[np.random.default_rng(0).choice(len(Y), max_lines, replace=False)]
        title = (title or f"Pareto front, {len(front)} designs") + \
            f" (a sample of {max_lines} drawn)"
    if len(Ys):
        seg = np.stack([np.broadcast_to(x, Ys.shape), Ys], axis=-1)
        ax.add_collection(LineCollection(seg, colors="0.55", lw=0.7,
                                         alpha=min(1.0, max(0.03, 30 / len(Ys)))))
    ids = front["design"].to_numpy() if "design" in front else np.arange(len(front))
    for i, (d, text) in enumerate(highlight.items()):
        hit = np.flatnonzero(ids == d)
        if len(hit):
            ax.plot(x, Y[hit[0]], lw=1.8, color=f"C{i % 10}", label=text)
    for c, name in enumerate(cols):
        ax.axvline(c, color="k", lw=0.6)
        for y, v, va in ((-0.06, lo[c], "top"), (1.04, hi[c], "bottom")):
            ax.text(c, y, f"{10 ** v:.3g}" if name.startswith("rsf.") else f"{v:.3g}",
                    ha="center", va=va, fontsize=6)
    labels = []
    for name in cols:
        if name.startswith("rsf."):
            labels.append(f"ρ {name[4:]}\n(log)")
        else:
            s = senses.get(name)
            labels.append(_label(name, units) + ("\nbetter ↑" if s == "max" else
                                                  "\nbetter ↓" if s == "min" else ""))
    ax.set_xticks(x, labels, fontsize=7, rotation=0)
    ax.set_xlim(-0.3, len(cols) - 0.7)
    ax.set_ylim(-0.12, 1.1)
    ax.set_yticks([])
    ax.set_title(title or f"Pareto front, {len(front)} designs", fontsize=10)
    bottom = 0.0
    if highlight:
        fig.legend(fontsize=7, loc="lower center", ncol=1, frameon=False)
        bottom = (0.22 * len(highlight) + 0.1) / fig.get_figheight()
    fig.tight_layout(rect=(0, bottom, 1, 1))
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
        lab = r["objective"] + (f": design {int(r['design'])}" if "design" in r else "")
        ax.plot(x + 0.04 * (k - len(best) / 2), y, marker="o", lw=1.2, label=lab)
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
                        optimizer=None, chosen: Sequence[int] = (),
                        progress: bool = False) -> list[Path]:
    """The standard figures of a study in ``out``: ``pareto_matrix.png``,
    ``pareto_parallel.png`` (parallel coordinates of the front), ``torques_best.png`` (the
    best designs under the first ``designs`` Pareto objectives), ``torques_design-K.png``
    for each design K of ``chosen``, ``rsf_profiles.png`` and, for grids,
    ``main_effects.png``. Reads only the columns it draws (a million-design table is never
    loaded whole)."""
    import sys

    from ..studies import design_label
    from ..studies.analysis import best_designs, effect_table

    out = Path(out)
    summ = result.summary
    units = {o["name"]: o["unit"] for o in summ["objectives"]}
    senses = {o["name"]: o["sense"] for o in summ["objectives"]}
    par = list(summ["pareto_objectives"])
    names = _names(result)
    varied = [f"rsf.{j}" for j in study.space.joints]     # the axes of the figures
    rsf_cols = [c for c in names if c.startswith("rsf.")]  # a design's label: every ρ
    joints = [c[4:] for c in rsf_cols]
    flags = [c for c in ("feasible", "binding", "pareto") if c in names]
    tab = result.columns(["design", *rsf_cols, *dict.fromkeys(par), *flags])
    best = best_designs(tab, summ, par)
    best_ids: dict[int, list[str]] = {}
    for o in par:
        if o in summ["best"]:
            best_ids.setdefault(int(summ["best"][o]["design"]), []).append(o)
    missing = sorted(set(int(d) for d in chosen) - set(tab["design"].tolist()))
    if missing:
        raise ValueError(f"--design {missing[0]} is not in the study (designs "
                         f"{int(tab['design'].min())}..{int(tab['design'].max())})")
    n_fig = (2 + int(bool(best_ids)) + len(chosen) + int(len(best) > 0)
             + int(study.space.is_grid and all(len(v) > 1 for v in study.space.values)))
    paths: list[Path] = []

    def done(p: Path) -> None:
        paths.append(p)
        if progress:
            print(f"figures: {len(paths)}/{n_fig} {p.name}", file=sys.stderr, flush=True)

    feas = (f", {summ['feasible']} feasible ({'; '.join(summ['constraints'])})"
            if summ.get("constraints") else "")
    head = (f"{summ['robot']}, {summ['task']['name']}: {summ['designs']} designs{feas}, "
            f"{len(summ['pareto'])} on the front")
    done(plot_pareto_matrix(tab, par, out / "pareto_matrix.png", units=units,
                            other=None if optimizer is None else optimizer.pareto,
                            title=head, label=list(best_ids)))
    front = tab[tab["pareto"]]
    hl = {d: f"best {', '.join(o)}: {design_label(d, summ['best'][o[0]]['rsf'])}"
          for d, o in best_ids.items()}
    done(plot_parallel(front, [*varied, *par], out / "pareto_parallel.png", units=units,
                       senses=senses, highlight=hl,
                       title=f"Pareto front of {summ['robot']}, {summ['task']['name']}: "
                             f"{len(front)} designs"))
    t = study.task_data().t

    def torques(d: int) -> tuple[str, tuple]:
        row = tab[tab["design"] == d]
        rsf = [float(row[c].iloc[0]) for c in varied]
        return design_label(d, [row[c].iloc[0] for c in rsf_cols]), (t, study.torques(rsf))

    chosen_b = {}
    for d, objs in list(best_ids.items())[:designs]:
        lab, val = torques(d)
        chosen_b[f"best {', '.join(objs)}: {lab}"] = val
    if chosen_b:
        done(plot_design_torques(chosen_b, study.robot.joint_names, out / "torques_best.png",
                                 title=f"VA/FA torques of the best designs, {summ['robot']}, "
                                       f"{summ['task']['name']}"))
    for d in chosen:
        lab, val = torques(int(d))
        row = tab[tab["design"] == int(d)].iloc[0]
        vals = ", ".join(f"{o} {row[o]:.4g}" for o in par)
        flag = (" (Pareto)" if row.get("pareto", False) else "") + \
            (f" (infeasible: {row['binding']})" if not row.get("feasible", True) else "")
        done(plot_design_torques({lab: val}, study.robot.joint_names,
                                 out / f"torques_design-{int(d)}.png",
                                 title=f"{lab}{flag}, {summ['robot']}, "
                                       f"{summ['task']['name']}\n{vals}"))
    if len(best):
        done(plot_rsf_profiles(best, joints, out / "rsf_profiles.png",
                               title=f"Best RSF distribution per objective, {summ['robot']}"))
    if study.space.is_grid and all(len(v) > 1 for v in study.space.values):
        eff = effect_table(tab, study.space, par)
        done(plot_main_effects(eff, par, out / "main_effects.png", units=units,
                               senses=senses))
    return paths


def _names(result) -> list[str]:
    if getattr(result, "_table", None) is not None or result.out is None:
        return list(result.table.columns)
    import pyarrow.parquet as pq

    return list(pq.ParquetFile(Path(result.out) / "results.parquet").schema_arrow.names)
