"""Real data: the Franka Emika Panda excitation run of Gaz et al. (2019), read through a map.

The data live outside the repository (``Path(repo)/../shared`` or env ``PFVA_SHARED``); the
test skips with the reason when they are absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pfva_dyn import measure as M
from pfva_dyn.diagnose import Identifier, prepare
from pfva_dyn.diagnose.selection.merit import merit_run
from pfva_dyn.model import Gear, InputSpec, example_robot

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PFVA_SHARED", REPO.parent / "shared"))
DATA = SHARED / "data" / "real" / "panda-gaz2019"


@pytest.fixture(scope="module")
def panda_ladder():
    if not (DATA / "exciting_traj_torques.txt").is_file():
        pytest.skip(f"Panda gaz2019 data not found at {DATA} (set PFVA_SHARED)")
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    robot = example_robot("panda", transmissions={j: Gear(1.0, InputSpec(inertia=0.0))
                                                  for j in joints})
    meas = M.read_measurement(DATA, column_map=M.panda_gaz2019_map())
    run = prepare(meas, robot, cutoff_hz=10.0, held_out=0.3)
    ident = Identifier(robot, max_rungs=20).fit(run)
    # every rung earns its place on the figure of merit, as `pfva diagnose` has it (issue 29)
    ident.ladder(merit=merit_run(meas, robot, held_out=0.3))
    return ident


def test_panda_baseline_and_ladder(panda_ladder):
    ident = panda_ladder
    assert ident.run_.channels[0] == "panda_joint1.tau"
    assert ident.run_.meta["derivative_filter"]["method"] == "butterworth"
    base = ident.baseline_["held_out"]["rms_total"]
    assert 1.6 < base < 2.1  # README: about 1.8 N·m for the URDF-only model
    rungs = ident.rungs_
    assert rungs[-1]["rms_total_heldout"] <= 0.2
    added = [g["added"] for g in rungs[1:]]
    assert added[0] == "inertial@all"  # the link inertial base parameters matter most
    assert sum(a.startswith(("coulomb@", "stribeck@", "viscous@", "offset@")) for a in added) >= 5
    # every rung lowers the figure of merit (it earned its place), and the held-out error in
    # the fit's own band falls with it (a rung chosen on the channels' weighted χ² may raise
    # the unweighted RMS in that band by a little: at most 1 %)
    merit = [g["merit_rms"] for g in rungs]
    assert all(b < a for a, b in zip(merit, merit[1:])), merit
    ho = [g["rms_total_heldout"] for g in rungs]
    assert all(b < 1.01 * a for a, b in zip(ho, ho[1:])), ho
    assert ho[-1] < 0.7 * ho[1]


def test_panda_words_name_channels(panda_ladder):
    words = " ".join(panda_ladder.diagnostics_["words"])
    assert "panda_joint2.tau" in words and "not white" in words


def test_panda_fitted_model_is_consistent_and_simulates_better(panda_ladder):
    """The exported model (not only the linear fit) keeps the held-out RMS under 0.2 N·m,
    has physically consistent links (a positive definite mass matrix along the run) and
    tracks the measured motion better than the URDF model when simulated from the measured
    torques (windowed free run)."""
    import numpy as np
    import pinocchio as pin

    from pfva_dyn.diagnose import compare, free_run

    ident = panda_ladder
    run = ident.run_
    model = ident.model_
    held = compare(run, run.on_grid(model.predict(run)))["held_out"]["rms_total"]
    assert held <= 0.2
    rob = model.robot
    th = run.phi @ rob.transmission.G.T
    for q in th[:: len(th) // 20]:
        M = pin.crba(rob.model, rob.data, q)
        assert np.linalg.eigvalsh(np.triu(M) + np.triu(M, 1).T).min() > 0
    nominal = free_run(ident.robot, run, window=0.2, max_windows=8)
    fitted = free_run(rob, run, window=0.2, max_windows=8)
    assert len(fitted["diverged"]) <= len(nominal["diverged"])
    assert fitted["rms_total"] < 0.8 * nominal["rms_total"]
