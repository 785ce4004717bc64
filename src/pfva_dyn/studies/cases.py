"""Design studies: the three RSF design cases of Appendix D on the finishing task.

:func:`design_cases_study` runs the task for each case and collects the key numbers;
:func:`format_summary` prints them; the CLI's ``pfva demo`` calls both and writes the plots.
The joint-space part (kinematics, joint torques) is the same for every design: only the split
onto the inputs changes with ρ.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics import metrics
from ..model import arm3r
from .tasks import FinishingResult, FinishingTask, run_finishing_task

# Figures the dissertation reports (Sec. 8.6.3, Table D.3).
PUBLISHED = {
    "case3_fa_load_step_40s": (6.2940, 1.0083, 1.06),
    "case1_fa_va_sensitivity_J1": 1131.0,
    "case1_design_torque_J1": (0.585, 149.415),
    "case2_acceleration_torque_J1_start": 1.75,
    "case1_fa_load_step_J1_as_printed": 8.0,
}


@dataclass
class CaseSummary:
    """Key numbers of one design case (N·m unless stated)."""

    case: int
    rsf: np.ndarray
    g_v: np.ndarray
    g_f: np.ndarray
    coupling: np.ndarray               # μ per joint [-]
    stdr: np.ndarray                   # ρ η_v/η_f with the case's efficiencies [-]
    design_va: np.ndarray              # g_v × design torque
    design_fa: np.ndarray              # g_f × design torque
    step_va: np.ndarray                # load-torque change at 40 s on the VA
    step_fa: np.ndarray                # ... on the FA
    peak_va: np.ndarray                # max |total| over the task
    peak_fa: np.ndarray
    peak_accel_va: np.ndarray          # max |acceleration torque|
    peak_accel_fa: np.ndarray
    pvke_va_mean: float                # mean ε_v over the moving part [-]
    grsf_start: tuple[float, float]    # GRSF (min, max extreme) at the start pose [-]
    modes: dict[str, dict[str, float]]  # joint → {power-flow mode: fraction of the task}
    result: FinishingResult = field(repr=False)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly numbers."""
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                for k, v in self.__dict__.items() if k != "result"}


def design_cases_study(cases: tuple[int, ...] = (1, 2, 3), task: FinishingTask | None = None,
                       *, efficiency: str = "dissertation") -> list[CaseSummary]:
    """Run the finishing task for each design case and summarise it."""
    task = task or FinishingTask()
    out = []
    for case in cases:
        rob = arm3r.robot(case)
        res = run_finishing_task(rob, task, efficiency=efficiency)
        tr = rob.transmission
        n = rob.n
        rsf = tr.rsf
        gv, gf = tr.g[:n], tr.g[n:]
        step = res.load_step(40.0)
        tot = res.torques.total
        acc = res.torques.acceleration
        moving = np.linalg.norm(res.dtheta, axis=1) > 1e-9
        ev, _ = metrics.pvke(rob, res.phi[moving], res.dphi[moving])
        w = np.zeros((len(res.t), 6))
        w[:, :2] = res.force
        modes = metrics.power_flow_modes_of_motion(rob, res.phi, res.dphi, res.ddphi,
                                                   {rob.tool_frame: w})
        frac = {}
        for j, name in enumerate(rob.joint_names):
            letters, counts = np.unique(modes[:, j], return_counts=True)
            frac[name] = {str(k) or "-": float(c) / len(modes) for k, c in zip(letters, counts)}
        g = metrics.grsf(rob, res.phi[0], frame=rob.tool_frame, rows=(0, 1, 5))
        out.append(CaseSummary(
            case=case, rsf=rsf, g_v=gv, g_f=gf, coupling=metrics.coupling_factor(rsf),
            stdr=metrics.stdr(rsf, tr.eta_backdrive[:n], tr.eta_backdrive[n:]),
            design_va=gv * arm3r.DESIGN_TORQUES, design_fa=gf * arm3r.DESIGN_TORQUES,
            step_va=step[0], step_fa=step[1],
            peak_va=np.abs(tot[:, :n]).max(0), peak_fa=np.abs(tot[:, n:]).max(0),
            peak_accel_va=np.abs(acc[:, :n]).max(0), peak_accel_fa=np.abs(acc[:, n:]).max(0),
            pvke_va_mean=float(np.nanmean(ev)),
            grsf_start=(float(g["grsf_min"]), float(g["grsf_max"])), modes=frac, result=res))
    return out


def _row(label: str, v: np.ndarray, fmt: str = "{:>11.4g}") -> str:
    return f"  {label:<34}" + "".join(fmt.format(x) for x in np.atleast_1d(v))


def format_summary(cases: list[CaseSummary]) -> str:
    """Human-readable table of the key numbers, with the published figures alongside."""
    lines = ["Planar 3R PFVA arm, finishing task of Appendix D (efficiency: dissertation's "
             "static-load placement)",
             f"  {'':<34}{'J1':>11}{'J2':>11}{'J3':>11}"]
    for c in cases:
        lines.append(f"Design case {c.case}: rsf = {tuple(float(x) for x in c.rsf)}")
        lines.append(_row("g_v", c.g_v))
        lines.append(_row("g_f", c.g_f))
        lines.append(_row("coupling factor mu [%]", 100 * c.coupling))
        lines.append(_row("STDR rho*eta_v/eta_f", c.stdr))
        lines.append(_row("design torque VA [N m]", c.design_va))
        lines.append(_row("design torque FA [N m]", c.design_fa))
        lines.append(_row("load-torque step at 40 s, VA", c.step_va))
        lines.append(_row("load-torque step at 40 s, FA", c.step_fa))
        lines.append(_row("FA/VA step ratio", c.step_fa / c.step_va))
        lines.append(_row("peak |total| VA [N m]", c.peak_va))
        lines.append(_row("peak |total| FA [N m]", c.peak_fa))
        lines.append(_row("peak |acceleration| VA [N m]", c.peak_accel_va))
        lines.append(_row("peak |acceleration| FA [N m]", c.peak_accel_fa))
        lines.append(f"  {'PVKE of the VA set (mean)':<34}{c.pvke_va_mean:>11.4g}")
        lines.append(f"  {'GRSF at the start (min, max)':<34}{c.grsf_start[0]:>11.4g}"
                     f"{c.grsf_start[1]:>11.4g}")
        modes = "; ".join(f"J{j + 1} " + ", ".join(f"({k}) {100 * v:.0f} %"
                                                   for k, v in sorted(m.items()) if v >= 0.005)
                          for j, m in enumerate(c.modes.values()))
        lines.append(f"  {'power-flow modes (Table 4.1)':<34}{modes}")
    by = {c.case: c for c in cases}
    lines.append("Against the dissertation:")
    if 3 in by:
        pub = PUBLISHED["case3_fa_load_step_40s"]
        got = np.abs(by[3].step_fa)
        lines.append("  case 3 FA load step at 40 s: "
                     + ", ".join(f"J{j + 1} {g:.4f} (published {p}, {100 * (g / p - 1):+.2f} %)"
                                 for j, (g, p) in enumerate(zip(got, pub))))
    if 1 in by:
        c1 = by[1]
        lines.append(f"  case 1 J1 FA/VA sensitivity: {c1.step_fa[0] / c1.step_va[0]:.1f} "
                     f"(published 255.4 x 0.997/0.225 = 1131)")
        lines.append(f"  case 1 J1 design torques VA/FA: {c1.design_va[0]:.4f}/"
                     f"{c1.design_fa[0]:.3f} (published 0.585/149.415)")
        if 3 in by:
            lines.append(f"  case 1 J1 FA step {abs(c1.step_fa[0]):.4f} = case 3 J1 FA step "
                         f"{abs(by[3].step_fa[0]):.4f}: J1 has the same rho and efficiencies in "
                         "both, so the printed '~8 N m' for case 1 cannot hold with case 3's "
                         "6.294; this tool reproduces 6.294")
    if 2 in by:
        lines.append(f"  case 2 J1 peak acceleration torque per input: "
                     f"{by[2].peak_accel_va[0]:.3f} N m (published ~1.75 at the start)")
    return "\n".join(lines)
