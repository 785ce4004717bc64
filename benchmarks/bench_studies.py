"""Time RSF distribution studies (``pfva study rsf``) against recomputing the partitioned
inverse dynamics per design.

Usage: ``python benchmarks/bench_studies.py [--samples 5000] [--per-design 20]``. For the
Panda (3⁷ = 2187 designs over {1, 24.3, 255.4}), the UR5 (3⁶ = 729) on Fourier tasks and the
3R arm (27) on the finishing task it prints:

* ``task``: the joint-space work, once (Pinocchio: RNEA passes, Jacobians);
* ``grid``: evaluating every design of the grid in this process (structure: per-input
  objectives once per distinct (joint, ρ), PVKE as one product over all designs);
* ``random``: as many designs with random continuous ρ (no two share a value: the
  per-design O(n·T) cost without any sharing);
* ``study``: the whole ``Study.run`` on a local process pool of 2 (chunks written as Parquet,
  manifest, summary), i.e. what the command costs after start-up;
* ``per-design ID``: ``partitioned_inverse_dynamics`` of each design's robot on its input
  motion, timed on ``--per-design`` designs and scaled to the grid (objectives not even
  computed), and the speed-up of ``task + grid`` and ``task + random`` over it.

Not a test: the target is the Panda grid over a 5,000-sample trajectory in < 5 s.

``--scale panda78k`` and ``--scale million`` run the whole command instead (``pfva study
rsf`` in a subprocess, Pareto step and figures included) on the grids of issue 31 and
report the wall clock, the summary's ``wall_s`` and phases, the peak resident memory of the
command's whole process tree (sampled every 0.2 s: the command, its pool or Dask workers)
and the load average before and after:

* ``panda78k``: the Panda, 5 values on 7 joints (78,125 designs), 5,000 samples, a local
  pool of 2 (target < 60 s);
* ``million``: the Panda, 10 values on joints 1-6 (1,000,000 designs; joint 7 keeps its
  spec), 5,000 samples, ``--scheduler local:2`` (target < 10 min, < 4 GB).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from pfva_dyn.dynamics import partitioned_inverse_dynamics
from pfva_dyn.dynamics.kinematics import inverse_velocity
from pfva_dyn.model import arm3r, example_robot
from pfva_dyn.studies import DesignSpace, Study
from pfva_dyn.studies.runner import ChunkContext, table

VALUES = (1.0, 24.3, 255.4)


def _time(f, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def bench(robot, task: str, samples: int, per_design: int) -> dict:
    """Times [s] of one robot's study (see the module docstring)."""
    space = DesignSpace.grid(VALUES, robot.joint_names)
    kw = dict(samples=samples) if task == "fourier" else {}
    mk = lambda: Study(robot, task, space, extrapolate=True, **kw)  # noqa: E731
    t_task = _time(lambda: mk().task_data(), repeat=2)
    study = mk()
    td = study.task_data()
    ctx = ChunkContext(td, study.model(), space, study.efficiency, space.size, study.columns())
    ctx.basis()
    grid = space.designs()
    t_grid = _time(lambda: table(ctx, np.arange(len(grid)), grid))
    rng = np.random.default_rng(0)
    rand = np.exp(rng.uniform(0, np.log(255.4), grid.shape))
    t_rand = _time(lambda: table(ctx, np.arange(len(rand)), rand))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = mk().run(Path(tmp) / "s", workers=2, progress=False)
        t_study = time.perf_counter() - t0
    pick = grid[rng.choice(len(grid), size=min(per_design, len(grid)), replace=False)]
    t0 = time.perf_counter()
    for r in pick:
        rd = robot.with_transmission(study.model().transmission(r))
        phi = inverse_velocity(rd, td.theta - rd.transmission.offset)
        partitioned_inverse_dynamics(rd, phi, inverse_velocity(rd, td.dtheta),
                                     inverse_velocity(rd, td.ddtheta), td.wrenches or None,
                                     efficiency=study.efficiency)
    t_one = (time.perf_counter() - t0) / len(pick)
    t_id = t_one * len(grid)
    return {"robot": robot.name, "n": robot.n, "designs": len(grid), "samples": len(td.t),
            "task_s": t_task, "grid_s": t_grid, "random_s": t_rand, "study_s": t_study,
            "study_chunks": res.summary["chunks"], "per_design_id_s": t_one,
            "all_designs_id_s": t_id, "speedup_grid": t_id / (t_task + t_grid),
            "speedup_random": t_id / (t_task + t_rand)}


PANDA = ["--robot", "panda", "--task", "fourier", "--samples", "5000", "--extrapolate"]
SCALE = {
    "panda78k": [*PANDA, "--values", "1", "5", "24.3", "100", "255.4", "--workers", "2"],
    "million": [*PANDA, "--values", "1", "2", "3.7", "7", "12", "24.3", "50", "100", "170",
                "255.4", "--joints", *[f"panda_joint{i}" for i in range(1, 7)],
                "--scheduler", "local:2"],
}


def scale(name: str, out: Path) -> dict:
    """Run ``pfva study rsf`` on grid ``name`` (see the module docstring) into ``out``."""
    import os
    import subprocess
    import sys

    import psutil

    cmd = [sys.executable, "-m", "pfva_dyn", "study", "rsf", *SCALE[name], "--out", str(out)]
    load0 = os.getloadavg()
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(f"{out}.log", "w") as log:
        t0 = time.perf_counter()
        proc = psutil.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        peak = 0
        while proc.poll() is None:
            rss = 0
            for q in [proc, *proc.children(recursive=True)]:
                try:
                    rss += q.memory_info().rss
                except psutil.Error:
                    pass
            peak = max(peak, rss)
            time.sleep(0.2)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}); see {out}.log")
    s = json.loads((out / "summary.json").read_text())
    return {"grid": name, "designs": s["designs"], "pareto": len(s["pareto"]),
            "wall_clock_s": wall, "wall_s": s["wall_s"], "phases": s["phases"],
            "peak_rss_gb": peak / 1e9, "load_before": load0, "load_after": os.getloadavg(),
            "command": " ".join(cmd[2:])}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--samples", type=int, default=5000)
    p.add_argument("--per-design", type=int, default=20)
    p.add_argument("--json", default=None, help="write the figures to this JSON file")
    p.add_argument("--scale", choices=sorted(SCALE), default=None,
                   help="run the whole command on a large grid instead (see above)")
    p.add_argument("--out", default="out/bench-studies",
                   help="folder of the --scale study (must not hold one)")
    a = p.parse_args()
    if a.scale:
        r = scale(a.scale, Path(a.out) / a.scale)
        print(json.dumps(r, indent=1))
        if a.json:
            Path(a.json).write_text(json.dumps(r, indent=1))
        return
    rows = [bench(example_robot("panda"), "fourier", a.samples, a.per_design),
            bench(example_robot("ur5"), "fourier", a.samples, a.per_design),
            bench(arm3r.robot(3), "finishing", a.samples, a.per_design)]
    print(f"{'robot':<16}{'designs':>8}{'T':>6}{'task':>8}{'grid':>8}{'random':>8}"
          f"{'study':>8}{'ID/design':>10}{'ID all':>9}{'x grid':>9}{'x random':>9}")
    for r in rows:
        print(f"{r['robot']:<16}{r['designs']:>8}{r['samples']:>6}{r['task_s']:>8.3f}"
              f"{r['grid_s']:>8.3f}{r['random_s']:>8.3f}{r['study_s']:>8.2f}"
              f"{r['per_design_id_s'] * 1e3:>8.1f}ms{r['all_designs_id_s']:>8.1f}s"
              f"{r['speedup_grid']:>9.0f}{r['speedup_random']:>9.0f}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
