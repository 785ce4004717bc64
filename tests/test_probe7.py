"""Several runs diagnosed as a new user brings them (probe 7): what broke or misled, one test
per fix.

* Runs sampled at different rates: each run's longest accepted step is its own (10 of its
  steps), not the first run's.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfva_dyn.cli.diagnose import main
from pfva_dyn.diagnose import generate
from pfva_dyn.measure import Measurement, MeasurementError, write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Viscous

HIDDEN = [Viscous("joint2", "fa", 0.05)]
KINDS = ["--kinds", "viscous,offset", "--ladder", "2"]


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


def test_runs_at_different_rates_each_keep_their_own_gap_limit(robot, tmp_path):
    # a 1 kHz run first, then a 100 Hz run: the first run's 10 ms limit made every step of
    # the second a "gap" (501 of them), though neither run has one
    fast = generate(robot, HIDDEN, duration=5.0, dt=1e-3, seed=1)[0]
    slow = generate(robot, HIDDEN, duration=8.0, dt=1e-2, seed=2, jitter=0.1)[0]
    files = [str(write_measurement(m, tmp_path / f"r{i}.csv")) for i, m in enumerate((fast, slow))]
    js = tmp_path / "r.json"
    assert main(["--robot", "arm3r", "--data", *files, *KINDS, "--json", str(js)]) == 0
    rep = json.loads(js.read_text())
    assert [r["source"]["main"] for r in rep["split"]["runs"]] == files
    assert "viscous@joint2.fa" in [g["added"] for g in rep["ladder"]]
    # a real gap is still refused, naming the run (10 of its own steps: 0.1 s here)
    a, b = slow.time_slice(None, 3.0), slow.time_slice(3.5, None)
    gappy = Measurement(np.concatenate([a.t, b.t]),
                        {k: np.concatenate([a.channel(k), b.channel(k)]) for k in slow.names})
    write_measurement(gappy, tmp_path / "r1.csv")
    with pytest.raises(MeasurementError, match=r"r1\.csv: 1 gap\(s\) longer than max_gap"):
        main(["--robot", "arm3r", "--data", *files, *KINDS])
