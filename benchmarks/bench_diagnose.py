"""Time ``pfva diagnose`` on the real Panda run (20k samples x 7 joints).

Usage: ``python benchmarks/bench_diagnose.py [--shared DIR]``; prints the wall time of the
whole command (read, prepare, rank, ladder, HTML + JSON report). Not a test: the target is
under 60 s on the 2-core development machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from pfva_dyn.cli.diagnose import main


def bench(shared: Path, ladder: int = 20) -> float:
    """Run the command once and return its wall time [s]."""
    data = shared / "data" / "real" / "panda-gaz2019"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        main(["--robot", "panda", "--data", str(data), "--map", "panda_gaz2019",
              "--held-out", "0.3", "--ladder", str(ladder), "--report", tmp,
              "--json", str(Path(tmp) / "panda.json")])
        return time.perf_counter() - t0


if __name__ == "__main__":
    here = Path(__file__).resolve().parents[1]
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--shared", default=os.environ.get("PFVA_SHARED", str(here.parent / "shared")))
    p.add_argument("--ladder", type=int, default=20)
    a = p.parse_args()
    dt = bench(Path(a.shared), a.ladder)
    print(f"pfva diagnose (Panda, 20k x 7, ladder {a.ladder}): {dt:.1f} s")
