"""Regenerate the figures and numbers of docs/studies.md.

Usage: ``python docs/make_studies_figures.py`` (about a minute); writes
``docs/img/studies_*.png`` and prints every number the page quotes. The optimizer runs with
the defaults of ``pfva study rsf --range`` (40 × 60, ``--seed 0``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pfva_dyn.model import arm3r, example_robot
from pfva_dyn.studies import DesignSpace, Study, design_label, dominates_or_matches, optimize
from pfva_dyn.studies.analysis import best_designs, effect_table
from pfva_dyn.view.study_plots import (
    plot_design_torques,
    plot_main_effects,
    plot_parallel,
    plot_pareto_matrix,
    plot_rsf_profiles,
)

IMG = Path(__file__).resolve().parent / "img"
VALUES = (1.0, 24.3, 255.4)
SHOW = ["fa_share", "peak_torque_fa", "coupling_max", "efficiency_mean", "motor_inertia",
        "futile_power", "pvke_fa", "peak_power_fa", "efficiency_roundtrip"]
ENERGY = ["efficiency_mean", "efficiency_roundtrip", "energy_supplied", "energy_absorbed",
          "efficiency.joint1", "efficiency_roundtrip.joint1", "efficiency_roundtrip_va.joint1",
          "energy_supplied_va.joint1", "energy_absorbed_va.joint1",
          "energy_absorbed_fa.joint1"]
pd.set_option("display.width", 200)
pd.set_option("display.max_columns", 30)


def row(tab, joints, rsf):
    m = np.ones(len(tab), bool)
    for j, v in zip(joints, rsf):
        m &= tab[f"rsf.{j}"].to_numpy() == v
    return tab[m].iloc[0]


def three_r() -> None:
    robot = arm3r.robot(3)
    study = Study(robot, "finishing", DesignSpace.grid(VALUES, robot.joint_names))
    res = study.run(None, progress=False)
    tab, summ = res.table, res.summary
    units = {o["name"]: o["unit"] for o in summ["objectives"]}
    senses = {o["name"]: o["sense"] for o in summ["objectives"]}
    print("== 3R finishing task, 27 designs")
    best = best_designs(tab, summ, SHOW)
    print(best.round(4).to_string(index=False))
    print("pareto designs:", int(tab["pareto"].sum()))
    td = study.task_data()
    p = td.tau * td.dtheta
    print("joint output energy driven / absorbed [J]:", (td.w @ np.clip(p, 0, None)).round(2),
          (td.w @ np.clip(-p, 0, None)).round(2))
    for rsf in ((255.4, 255.4, 255.4), (1, 1, 1), (255.4, 24.3, 1), (255.4, 1, 1), (1, 1, 255.4),
                (255.4, 1, 255.4), (24.3, 24.3, 24.3)):
        r = row(tab, robot.joint_names, rsf)
        J = robot.joint_names
        print(design_label(r["design"], rsf), {k: round(float(r[k]), 4) for k in SHOW},
              "energy", {k: round(float(r[k]), 4) for k in ENERGY},
              "fa_share per joint", [round(float(r[f"fa_share.{j}"]), 3) for j in J],
              "FA peak per joint", [round(float(r[f"peak_torque_fa.{j}"]), 2) for j in J])
    eff = effect_table(tab, study.space, SHOW)
    print("main effects 1 -> 255.4:")
    print(eff.round(4).to_string(index=False))
    print("fa_share gain per N m of FA peak torque:",
          (eff["fa_share"] / eff["peak_torque_fa"]).round(4).tolist())
    print("fa_share gain per kg m^2 of motor inertia:",
          (eff["fa_share"] / eff["motor_inertia"]).round(2).tolist())
    par = ["fa_share", "peak_torque_fa", "coupling_max", "efficiency_mean"]
    best_ids = {int(summ["best"][o]["design"]) for o in par}
    plot_pareto_matrix(tab, par, IMG / "studies_3r_pareto.png", units=units,
                       title="3R finishing task: 27 catalog designs, Pareto set in orange",
                       label=sorted(best_ids))
    hl = {}
    for o in par:
        d = int(summ["best"][o]["design"])
        hl[d] = (hl[d] + ", " + o) if d in hl else f"best {o}: " + design_label(
            d, summ["best"][o]["rsf"])
    plot_parallel(tab[tab["pareto"]], [*[f"rsf.{j}" for j in robot.joint_names], *par],
                  IMG / "studies_3r_parallel.png", units=units, senses=senses, highlight=hl,
                  title="3R finishing task: the 18 Pareto designs")
    # constraints: a motor-inertia budget and the FA peaks within their ratings
    con = Study(robot, study.task_data(), study.space,
                constraints=["motor_inertia<=0.06", "efficiency_roundtrip_va.joint1>=0.5"])
    cres = con.run(None, progress=False)
    ct = cres.table
    print(f"constrained: {int(ct['feasible'].sum())} feasible, {int(ct['pareto'].sum())} on "
          "the front; binding counts:", ct["binding"].value_counts().to_dict())
    print(ct[ct["pareto"]][["design", *[f"rsf.{j}" for j in robot.joint_names], *par,
                            "motor_inertia", "binding", "margin"]].round(4).to_string(
        index=False))
    plot_rsf_profiles(best_designs(tab, summ, SHOW, merge=True), robot.joint_names,
                      IMG / "studies_3r_best.png",
                      title="3R finishing task: best RSF distribution per objective")
    plot_main_effects(eff, ["fa_share", "peak_torque_fa", "motor_inertia", "efficiency_mean",
                            "futile_power"], IMG / "studies_3r_effects.png", units=units,
                      senses=senses, title="3R: change when one joint's RSF goes 1 → 255.4 "
                      "(mean over the other joints' values)")
    chosen = {}
    for rsf, lab in (((255.4, 1, 1), "proximal FA (255.4/1/1)"),
                     ((1, 1, 255.4), "distal FA (1/1/255.4)")):
        chosen[lab] = (study.task_data().t, study.torques(list(rsf)))
    plot_design_torques(chosen, robot.joint_names, IMG / "studies_3r_torques.png",
                        title="3R finishing task: VA and FA torques, proximal vs distal RSF")
    # continuous ranges: NSGA-II seeded with the grid, and unseeded
    cont = Study(robot, study.task_data(), DesignSpace.ranges([(1, 255.4)], robot.joint_names))
    opt = optimize(cont, initial=study.space.designs())   # the CLI's defaults
    raw = optimize(cont)
    cols = list(cont.pareto)
    s4 = ["max", "min", "min", "max"]
    g = tab[tab["pareto"]][cols].to_numpy()
    for name, o in (("seeded", opt), ("unseeded", raw)):
        f = o.pareto[cols].to_numpy()
        ok = dominates_or_matches(f, g, s4, rtol=1e-3)
        new = ~dominates_or_matches(tab[cols].to_numpy(), f, s4, rtol=0)
        print(f"optimizer {name} (seed {o.summary['optimizer']['seed']}): {len(f)} Pareto rows "
              f"({o.summary['optimizer']['pareto_distinct']} distinct designs) of "
              f"{o.summary['optimizer']['evaluated']} evaluated, {o.summary['wall_s']:.2f} s; "
              f"grid front dominated or matched {ok.sum()}/{len(g)}; front rows no grid design "
              f"dominates or matches: {new.sum()}")
    plot_pareto_matrix(tab, cols, IMG / "studies_3r_optimizer.png", units=units,
                       other=opt.pareto, other_label="NSGA-II Pareto set",
                       title="3R: NSGA-II over ρ ∈ [1, 255.4]³ (blue) against the 27-grid front "
                             "(orange)")


def panda() -> None:
    robot = example_robot("panda")
    study = Study(robot, "fourier", DesignSpace.grid(VALUES, robot.joint_names), samples=5000,
                  extrapolate=True)
    res = study.run(None, progress=False)
    tab, summ = res.table, res.summary
    units = {o["name"]: o["unit"] for o in summ["objectives"]}
    senses = {o["name"]: o["sense"] for o in summ["objectives"]}
    print("== Panda, Fourier task, 2187 designs; response per joint [N m/N]:",
          study.task_data().response.round(3).tolist(), "design torques",
          study.task_data().design_torque.tolist())
    print(best_designs(tab, summ, SHOW).round(4).to_string(index=False))
    eff = effect_table(tab, study.space, SHOW)
    print(eff.round(4).to_string(index=False))
    print("fa_share gain per N m of FA peak torque:",
          (eff["fa_share"] / eff["peak_torque_fa"]).round(4).tolist())
    print("fa_share gain per kg m^2 of motor inertia:",
          (eff["fa_share"] / eff["motor_inertia"]).round(2).tolist())
    J = robot.joint_names
    for rsf, lab in (((255.4,) * 4 + (1.0,) * 3, "regional FA"),
                     ((1.0,) * 4 + (255.4,) * 3, "wrist FA"), ((255.4,) * 7, "all"),
                     ((1.0,) * 7, "none")):
        r = row(tab, J, rsf)
        print(lab, rsf, {k: round(float(r[k]), 4) for k in SHOW})
    plot_main_effects(eff, ["fa_share", "peak_torque_fa", "motor_inertia", "efficiency_mean",
                            "futile_power"], IMG / "studies_panda_effects.png", units=units,
                      senses=senses, title="Panda, Fourier task: change when one joint's RSF "
                      "goes 1 → 255.4 (mean over the other 729 combinations)")
    plot_pareto_matrix(tab, ["fa_share", "peak_torque_fa", "motor_inertia", "efficiency_mean"],
                       IMG / "studies_panda_pareto.png", units=units,
                       title="Panda, Fourier task: 2187 designs")


if __name__ == "__main__":
    three_r()
    panda()
