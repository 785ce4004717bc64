"""Time and peak memory of ``pfva diagnose`` on a long generated run (issue 14).

The run: the Panda of example-robot-data (fingers locked) with every joint a PFVA (the
benchmarks' random PFVA layer, seed 0: 14 torque channels), driven along the exciting
trajectory of :func:`pfva_dyn.diagnose.synthetic.generate` for ``--minutes`` at 1 kHz, with
the generator's sensor model (16-bit motor encoders, torque noise 0.5 % of each
channel's std + 1 mN·m, uniform sampling) and one hidden effect (viscous friction
0.05 N·m·s/rad on the FA of joint 4) for the ladder to find. The run is written as Parquet
(and, with ``--csv``, CSV) in ``--work`` (kept, so a second run skips the generation), then
diagnosed by the command line in a child process::

    python -m pfva_dyn diagnose --robot panda --transmissions panda_pfva.toml \\
        --data run.parquet --ladder 12 --json DIR/run.json [--report DIR]

Printed: wall and CPU time of the command, peak resident memory of the child
(``ru_maxrss`` of its ``os.wait4``), the fitting grid, the ladder. Not a
test: the targets (issue 14) are under 60 s and under 3 GB on the 2-core development machine
for a 10-minute run.

Usage: ``python benchmarks/bench_long.py [--minutes 10] [--work DIR] [--csv]
[--spill auto|always|never]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def make_run(work: Path, minutes: float, csv: bool = False) -> tuple[Path, Path]:
    """Generate (once) the run and the PFVA spec; returns (data file, spec file)."""
    from pfva_dyn.bench.runner import make_robot
    from pfva_dyn.diagnose import ModelSpec, save_model, synthetic
    from pfva_dyn.measure import write_measurement
    from pfva_dyn.model.effects import Viscous

    work.mkdir(parents=True, exist_ok=True)
    tag = f"panda_pfva_{minutes:g}min"
    data = work / (tag + (".csv" if csv else ".parquet"))
    spec = work / "panda_pfva.toml"
    robot = make_robot("panda", seed=0)
    # the kept run is reused only with the model it was generated for: a changed PFVA layer
    # (make_robot) would otherwise be diagnosed against a stale run
    fresh = work / "panda_pfva.new.toml"
    save_model(fresh, ModelSpec(robot))
    if not spec.exists() or spec.read_text() != fresh.read_text():
        fresh.replace(spec)
        for old in work.glob("panda_pfva_*min.*"):
            old.unlink()
    else:
        fresh.unlink()
    if not data.exists():
        j = robot.joint_names[3]
        m, _ = synthetic.generate(robot, [Viscous(j, "fa", 0.05)], duration=60.0 * minutes,
                                  dt=1e-3, seed=1, jitter=0.0)
        write_measurement(m, data)
    return data, spec


def bench(data: Path, spec: Path, ladder: int = 12, html: bool = False,
          spill: str = "auto") -> dict:
    """Run the command in a child process; wall time [s], peak RSS [GB], the JSON report."""
    with tempfile.TemporaryDirectory() as tmp:
        js = Path(tmp) / "run.json"
        cmd = [sys.executable, "-m", "pfva_dyn", "diagnose", "--robot", "panda",
               "--transmissions", str(spec), "--data", str(data), "--ladder", str(ladder),
               "--json", str(js), "--spill", spill] + (["--report", tmp] if html else [])
        env = dict(os.environ, PFVA_PROGRESS_AFTER="0")
        t0 = time.perf_counter()
        with tempfile.TemporaryFile("w+") as fe:
            p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=fe, text=True)
            _, status, ru = os.wait4(p.pid, 0)   # this child's own resource usage
            p.returncode = os.waitstatus_to_exitcode(status)
            wall = time.perf_counter() - t0
            fe.seek(0)
            stderr = fe.read()
        if p.returncode != 0:
            raise SystemExit(f"pfva diagnose failed ({p.returncode}):\n{stderr[-3000:]}")
        rss = ru.ru_maxrss / 2**20   # kB → GB
        rep = json.loads(js.read_text())
    return {"wall_s": wall, "peak_rss_gb": rss, "cpu_s": ru.ru_utime + ru.ru_stime,
            "report": rep, "stderr": stderr, "load": os.getloadavg()}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "pfva_bench_long"))
    ap.add_argument("--csv", action="store_true", help="read the run from CSV, not Parquet")
    ap.add_argument("--ladder", type=int, default=12)
    ap.add_argument("--html", action="store_true", help="also write the HTML report")
    ap.add_argument("--spill", choices=("auto", "always", "never"), default="auto",
                    help="pfva diagnose --spill (full-rate arrays in files; auto: above 1 GB)")
    ap.add_argument("--generate-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.generate_only:
        make_run(Path(a.work), a.minutes, a.csv)
        raise SystemExit(0)
    # generated in a child of its own: the command's peak RSS (ru_maxrss of the children) would
    # otherwise include this process's generation peak (a vfork child reports its parent's)
    subprocess.run([sys.executable, __file__, "--generate-only", "--minutes", str(a.minutes),
                    "--work", a.work] + (["--csv"] if a.csv else []), check=True)
    data, spec = make_run(Path(a.work), a.minutes, a.csv)
    r = bench(data, spec, a.ladder, a.html, a.spill)
    rep = r["report"]
    print(r["stderr"][-4000:])
    print(f"pfva diagnose, Panda all-PFVA, {a.minutes:g} min at 1 kHz "
          f"({data.suffix[1:]}): {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU (user + "
          f"system), {r['peak_rss_gb']:.2f} GB peak RSS; load average after "
          f"{r['load'][0]:.1f} on {os.cpu_count()} cores")
    print("fitting grid:", json.dumps(rep["filters"]["fit_grid"]),
          f"cutoff {rep['filters']['torque_filter']['cutoff_hz']:.3g} Hz")
    print("ladder:", [g["added"] for g in rep["ladder"]])
    print("timing:", json.dumps(rep.get("timing_s")))
