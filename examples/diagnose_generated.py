"""
Diagnosis: find a hidden Coulomb friction in a generated run
============================================================

A run of the 3R arm (design case 3) is generated with a Coulomb friction hidden on the FA of
joint 2, with sensor noise, encoder quantization and sampling jitter. :func:`prepare
<pfva_dyn.diagnose.prepare>` estimates the states and holds out 30 % of the run; the
:class:`~pfva_dyn.diagnose.Identifier` ranks the candidate effects and the ladder adds them
one at a time until nothing systematic is left.

Run: ``python examples/diagnose_generated.py``.
"""

import matplotlib.pyplot as plt

from pfva_dyn import arm3r
from pfva_dyn import effects as fx
from pfva_dyn.diagnose import Identifier, generate, prepare

robot = arm3r.robot(case=3)
meas, truth = generate(robot, [fx.Coulomb("joint2", "fa", 0.8, 0.6)])
run = prepare(meas, robot, cutoff_hz=10, held_out=0.3)
ident = Identifier(robot).fit(run)
best = ident.ranking_[0]
print("first candidate:", best["kind"], best["joint"], best["input"])
rungs = ident.ladder()
print("verdict:", ident.verdict_)

# %%
# The held-out RMS error per rung of the ladder, against the noise floor.
labels = [r["added"] or "baseline" for r in rungs]
fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
ax.bar(range(len(rungs)), [r["rms_total_heldout"] for r in rungs])
ax.set_xticks(range(len(rungs)), labels)
ax.set_ylabel("held-out RMS [N·m]")
ax.set_title("Ladder: the error per rung")
plt.show()
