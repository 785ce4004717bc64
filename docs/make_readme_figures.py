"""Regenerate the README's pictures of the design script, the simulation and the Panda in
meshcat (``docs/img/readme-*.png``).

Usage: ``python docs/make_readme_figures.py`` (about a minute; headless Chromium for the
meshcat screenshot). Each picture is made by the README's own example of that capability.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pfva_dyn import arm3r, resolve_robot, view  # noqa: E402
from pfva_dyn.diagnose import generate  # noqa: E402
from pfva_dyn.measure import write_measurement  # noqa: E402
from pfva_dyn.model.prototype import I_VF, I_VV, prototype_robot  # noqa: E402
from pfva_dyn.simulate import Event, JointObstacle, Simulation, TorqueCommand, trapezoid  # noqa: E402
from pfva_dyn.studies import run_finishing_task  # noqa: E402

IMG = Path(__file__).resolve().parent / "img"


def design() -> Path:
    robot = arm3r.robot(case=3)
    fig, axes = plt.subplots(1, 3, sharey=True, figsize=(10, 3.2), layout="constrained")
    for ax, rsf in zip(axes, ([255.4, 255.4, 255.4], [255.4, 24.3, 1.0], [24.3, 24.3, 24.3])):
        res = run_finishing_task(robot.with_rsf(rsf))
        ax.plot(res.t, res.component("total", "fa"), label=list(robot.joint_names))
        ax.set_title(f"rsf = {rsf}")
        ax.set_xlabel("t [s]")
    axes[0].set_ylabel("FA torque [N·m]")
    axes[0].legend()
    out = IMG / "readme-design.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def simulation() -> Path:
    robot = prototype_robot()
    ref = trapezoid(29.42, 70.219)
    cmd = TorqueCommand(lambda t: np.array([I_VV, I_VF]) * ref(t)[2])
    wall = JointObstacle("joint1", math.radians(50), 94_000.0, lever=0.5)
    sim = Simulation(robot, cmd, environment=[wall], events=[Event.contact(wall, robot)])
    res = sim.run(1.3, integrator="rk4", dt=2.5e-4)
    return res.plot(IMG / "readme-simulation.png")


def panda() -> Path:
    with tempfile.TemporaryDirectory() as d:
        meas, _ = generate(resolve_robot("panda"), duration=4.0, dt=2e-3)
        log = write_measurement(meas, Path(d) / "panda.csv")
        html = Path(d) / "panda.html"
        subprocess.run([sys.executable, "-m", "pfva_dyn", "view", "--robot", "panda", "--run",
                        str(log), "--html", str(html), "--start", "2"], check=True)
        return view.screenshot(html, IMG / "readme-view-panda.png", width=800, height=600)


if __name__ == "__main__":
    for f in (design, simulation, panda):
        print(f())
