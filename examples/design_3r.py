"""
Design script: three RSF choices for the 3R arm on the finishing task
=====================================================================

The planar 3R arm of Appendix D with three RSF distributions (all 255.4, design case 3's
(255.4, 24.3, 1) and all 24.3) on the finishing task: the FA load-torque step at t = 40 s
(case 3 gives 6.274 / −1.012 / −1.059 N·m against the published magnitudes 6.294 / 1.008 /
1.06), the
coupling factor and the peak FA torque per joint, then the FA torques of each design.

Run: ``python examples/design_3r.py``.
"""

import matplotlib.pyplot as plt
import numpy as np

from pfva_dyn import arm3r, metrics
from pfva_dyn.studies import run_finishing_task

robot = arm3r.robot(case=3)
designs = {"all 255.4": [255.4, 255.4, 255.4], "case 3": [255.4, 24.3, 1.0],
           "all 24.3": [24.3, 24.3, 24.3]}
results = {}
for label, rsf in designs.items():
    res = run_finishing_task(robot.with_rsf(rsf))     # IK onto VA/FA + partitioned ID
    results[label] = res
    step = res.load_step(40.0)                        # (VA, FA) x joints [N·m]
    print(f"{label:10s} FA step {step[1].round(3)} N·m, coupling "
          f"{metrics.coupling_factor(rsf).round(4)}, peak FA "
          f"{np.abs(res.component('total', 'fa')).max(0).round(2)} N·m")

# %%
# The FA torque of each joint over the task, one panel per design.
fig, axes = plt.subplots(1, 3, sharey=True, figsize=(10, 3.5), layout="constrained")
for ax, (label, res) in zip(axes, results.items()):
    ax.plot(res.t, res.component("total", "fa"), label=list(robot.joint_names))
    ax.set_title(label)
    ax.set_xlabel("t [s]")
axes[0].set_ylabel("FA torque [N·m]")
axes[0].legend()
plt.show()
