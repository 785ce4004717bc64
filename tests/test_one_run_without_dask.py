"""A diagnosis of one run never imports Dask: the one-run case of the several-run API (its
state the only one of a LocalRuns) runs in this process, and Dask is an optional dependency
(``pip install 'dask[distributed]'``)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

SCRIPT = textwrap.dedent("""
    import sys
    from pfva_dyn.cli.diagnose import main
    from pfva_dyn.diagnose import Identifier, generate, prepare
    from pfva_dyn.measure import write_measurement
    from pfva_dyn.model import arm3r
    from pfva_dyn.model.effects import Viscous

    robot = arm3r.robot(case=3)
    m = generate(robot, [Viscous("joint2", "fa", 0.05)], duration=4.0, dt=2e-3, seed=3)[0]
    idf = Identifier(robot, kinds=("viscous", "offset")).fit(prepare(m, robot))
    idf.ladder()
    write_measurement(m, sys.argv[1] + "/one.csv")
    rc = main(["--robot", "arm3r", "--data", sys.argv[1] + "/one.csv",
               "--kinds", "viscous,offset", "--json", sys.argv[1] + "/one.json",
               "--report", sys.argv[1]])
    dask = sorted({k for k in sys.modules if k.split(".")[0] in ("dask", "distributed")})
    print(rc, idf.rungs_[1]["added"], len(dask), dask[:5])
""")


def test_one_run_diagnosis_does_not_import_dask(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True,
                         text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    # the API and the command line both diagnosed (the hidden friction found), without Dask
    assert res.stdout.split("\n")[-2] == "0 viscous@joint2.fa 0 []", res.stdout[-2000:]
    assert (tmp_path / "one.json").is_file() and (tmp_path / "report.html").is_file()
