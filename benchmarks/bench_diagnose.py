"""Time ``pfva diagnose``: the real Panda run end to end, its floor, and the time per rung.

Usage::

    python benchmarks/bench_diagnose.py [--shared DIR] [--repeat 3] [--no-table] [--bytecode]

Prints, in one run:

1. the whole command on the real Panda run of Gaz et al. 2019 (20k samples x 7 joints,
   ``--ladder 20``), each in a fresh child process so that imports count: without the
   report (``--json``) and with the HTML report (``--report``); best of ``--repeat``;
2. beside it, the floor: one ordinary least-squares fit (``numpy.linalg.lstsq``) of the
   final model's columns on the training part, the cost of solving the final model once;
3. ``pfva --version`` (start-up);
4. a table of the time per rung against the number of candidates on generated runs of
   the planar 3R arm, the UR5, the Panda and the all-PFVA Panda (hidden friction on three
   joints), to see how a rung grows with the library.

Not a test: timings depend on the machine and its load (say which when you quote them).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]


def _panda_args(shared: Path, ladder: int) -> list[str]:
    data = shared / "data" / "real" / "panda-gaz2019"
    return ["diagnose", "--robot", "panda", "--data", str(data), "--map", "panda_gaz2019",
            "--held-out", "0.3", "--ladder", str(ladder)]


def child_env(pycache: str | None = None) -> dict[str, str]:
    """The environment of the timed children; with ``pycache`` a folder, the package's
    bytecode is read from there (:func:`compile_package`; as after ``pip install``, which
    compiles the modules), even where ``PYTHONDONTWRITEBYTECODE`` is set (then every run
    compiles the package's modules from source: 0.2-0.5 s on the 2-core machine)."""
    env = {**os.environ, "PFVA_PROGRESS_AFTER": "1e9"}
    if pycache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = pycache
    return env


def compile_package(pycache: str) -> None:
    """Compile the package the children import into ``pycache`` (``PYTHONPYCACHEPREFIX``)."""
    import pfva_dyn

    subprocess.run([sys.executable, "-m", "compileall", "-q", str(Path(pfva_dyn.__file__).parent)],
                   check=True, env=child_env(pycache), stdout=subprocess.DEVNULL)


def command_time(argv: list[str], repeat: int, pycache: str | None = None
                 ) -> tuple[float, float]:
    """Best wall time and best CPU time (user + system, the command's processes) [s] of
    ``python -m pfva_dyn ARGV`` in a fresh process. (On a shared machine the CPU time moves
    less with the load than the wall time.)"""
    import resource

    best, cpu = float("inf"), float("inf")
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pfva_dyn", *argv], check=True,
                       stdout=subprocess.DEVNULL, env=child_env(pycache))
        best = min(best, time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = min(cpu, r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
    return best, cpu


def least_squares_floor(shared: Path, ladder: int, repeat: int) -> tuple[float, int, int]:
    """Best time [s] of one ``lstsq`` of the final model's columns (train part), and the
    shape (rows, parameters) it solves."""
    from pfva_dyn import resolve_robot
    from pfva_dyn.diagnose import Identifier, prepare
    from pfva_dyn.measure import panda_gaz2019_map, read_measurement

    robot = resolve_robot("panda", None)
    meas = read_measurement(shared / "data" / "real" / "panda-gaz2019",
                            panda_gaz2019_map(robot.joint_names[:7]))
    ident = Identifier(robot).fit(prepare(meas, robot, held_out=0.3))
    ident.ladder(ladder)
    state = ident._parts.states[0]               # the run's state holds its columns
    X = state._dense(ident.added_)              # (N, m, p) on the fitting grid
    train = ~np.asarray(ident.run_.held, bool)
    A = X[train].reshape(-1, X.shape[2])
    y = ident.baseline_["residual"][train].reshape(-1)
    from threadpoolctl import threadpool_limits

    best = float("inf")
    with threadpool_limits(limits=1, user_api="blas"):   # (as the command: one BLAS thread;
        for _ in range(max(repeat, 3)):                  # two spin on a busy machine)
            t0 = time.perf_counter()
            np.linalg.lstsq(A, y, rcond=None)
            best = min(best, time.perf_counter() - t0)
    return best, A.shape[0], A.shape[1]


def rung_table(seconds: float = 20.0) -> list[dict[str, float]]:
    """Per robot: candidates at the first rung, and the mean time per rung [s] over the
    first rungs of a ladder on a generated run with hidden friction."""
    from pfva_dyn import arm3r, resolve_robot
    from pfva_dyn.diagnose import Identifier, generate, prepare
    from pfva_dyn.model import effects as fx

    cases = [("planar 3R", arm3r.robot(case=3)),
             ("UR5", resolve_robot("ur5", None)),
             ("Panda", resolve_robot("panda", None)),
             ("Panda all-PFVA", resolve_robot("panda", "pfva"))]
    rows = []
    for name, robot in cases:
        joints = robot.joint_names
        pfva = robot.transmission.is_pfva
        hidden = [fx.Coulomb(j, "fa" if pfva[i] else "motor", 0.6, 0.5)
                  for i, j in enumerate(joints[:3])]
        meas, _ = generate(robot, hidden, duration=seconds, dt=1e-3, seed=1)
        ident = Identifier(robot).fit(prepare(meas, robot, cutoff_hz=10, held_out=0.3))
        times, cands = [], []
        for _ in range(4):
            t0 = time.perf_counter()
            before = len(ident.rungs_)
            ident.ladder(1)
            if len(ident.rungs_) == before:
                break
            times.append(time.perf_counter() - t0)
            cands.append(len(ident.ranking_))
        rows.append({"robot": name, "candidates": float(cands[0]) if cands else 0.0,
                     "rungs": float(len(times)),
                     "per_rung_s": float(np.mean(times)) if times else float("nan")})
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--shared", default=os.environ.get("PFVA_SHARED", str(HERE.parent / "shared")))
    p.add_argument("--ladder", type=int, default=20)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--no-table", action="store_true", help="skip the per-rung table")
    p.add_argument("--bytecode", action="store_true",
                   help="time the children with the package's bytecode compiled once (as "
                   "installed by pip) even where PYTHONDONTWRITEBYTECODE is set")
    a = p.parse_args()
    shared = Path(a.shared)
    with tempfile.TemporaryDirectory() as tmp:
        pyc = None
        if a.bytecode:
            pyc = str(Path(tmp) / "pycache")
            compile_package(pyc)
        base = _panda_args(shared, a.ladder)
        plain = command_time([*base, "--json", str(Path(tmp) / "p.json")], a.repeat, pyc)
        report = command_time([*base, "--json", str(Path(tmp) / "p.json"), "--report", tmp],
                              a.repeat, pyc)
        version = command_time(["--version"], a.repeat, pyc)[0]
    floor, rows, params = least_squares_floor(shared, a.ladder, a.repeat)
    how = ("the package's bytecode compiled once" if a.bytecode else
           "its modules compiled from source at every run" if
           os.environ.get("PYTHONDONTWRITEBYTECODE") else "bytecode as Python caches it")
    print(f"pfva diagnose, real Panda (20k x 7, --ladder {a.ladder}), best of {a.repeat}, "
          f"whole command ({how}):")
    print(f"  without the report (--json)     {plain[0]:6.2f} s   (CPU {plain[1]:.2f} s)")
    print(f"  with the HTML report (--report) {report[0]:6.2f} s   (CPU {report[1]:.2f} s)")
    print(f"  load average at the end: {os.getloadavg()[0]:.2f}")
    print(f"  floor: one lstsq of the final columns ({rows} x {params}) {floor:.4f} s")
    print(f"pfva --version                    {version:6.2f} s")
    if a.no_table:
        return
    print("time per rung against the library (generated runs, 20 s at 1 kHz, cutoff 10 Hz):")
    print(f"  {'robot':16s} {'candidates':>10s} {'rungs':>5s} {'s/rung':>8s} "
          f"{'ms/candidate':>12s}")
    for r in rung_table():
        print(f"  {r['robot']:16s} {r['candidates']:10.0f} {r['rungs']:5.0f} "
              f"{r['per_rung_s']:8.3f} {1e3 * r['per_rung_s'] / max(r['candidates'], 1):12.2f}")


if __name__ == "__main__":
    main()
