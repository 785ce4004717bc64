"""Plots (matplotlib, Agg backend: files, no screen needed).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .._atomic import atomic_write  # noqa: E402

if TYPE_CHECKING:
    from ..studies import CaseSummary, FinishingResult

_ROWS = (("acceleration", "Acceleration torques"), ("coriolis", "Velocity torques"),
         ("load", "Load torques"), ("gravity", "Gravity torques"))


def plot_torque_distribution(res: FinishingResult, path: str | Path, title: str = "") -> Path:
    """Distribution of acceleration, velocity, load and gravity torques on each joint's VA
    (left) and FA (right) over the task — the equivalent of Fig. 8.16–8.18.

    Parameters
    ----------
    res : FinishingResult
    path : output PNG file
    title : figure title

    Returns
    -------
    The written path.
    """
    path = Path(path)
    fig, axes = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    names = res.robot.joint_names
    for r, (comp, label) in enumerate(_ROWS):
        for c, role in enumerate(("va", "fa")):
            ax = axes[r, c]
            y = res.component(comp, role)
            for j, name in enumerate(names):
                ax.plot(res.t, y[:, j], lw=1.2, label=f"J{j + 1} ({name})")
            ax.set_title(f"{label}, {role.upper()}", fontsize=9)
            ax.set_ylabel(f"{role.upper()} (N·m)", fontsize=8)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("Time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title or res.robot.name)
    fig.tight_layout()
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    finally:
        plt.close(fig)


def write_plots(cases: list[CaseSummary], out: str | Path) -> list[Path]:
    """One PNG per case (Fig. 8.16–8.18 equivalents) in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for c in cases:
        title = (f"Design case {c.case}: rsf = {tuple(float(x) for x in c.rsf)} — VA/FA torque "
                 "distribution, finishing task")
        paths.append(plot_torque_distribution(c.result, out / f"case{c.case}_torques.png", title))
    return paths
