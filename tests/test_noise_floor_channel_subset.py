"""Issue 13's noise floor and state estimation on issue 11's channel subset and segments:
kinematic joints have no channel (and no floor), and a separate validation run is estimated,
resampled, filtered and given a noise floor on its own, exactly as when prepared alone."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.diagnose import Identifier, generate, noise_floor, predict_baseline, prepare
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb

HIDDEN = [Coulomb("joint2", "fa", 0.4, 0.4)]


@pytest.fixture(scope="module")
def runs():
    rob = arm3r.robot(case=3)
    a, _ = generate(rob, HIDDEN, duration=8.0, dt=2e-3, seed=21)
    b, _ = generate(rob, HIDDEN, duration=5.0, dt=2e-3, seed=22)
    assert not a.is_uniform(rtol=1e-6)   # jittered: the parallel resampling is exercised
    return rob, a, b


def test_validation_segment_estimated_on_its_own(runs):
    rob, a, b = runs
    both = prepare(a, rob, validation=b)
    alone = prepare(b, rob, held_out=0.5)
    assert both.sampling is not None and len(both.sampling.parts) == 2
    # the validation run's own state estimate, cutoff and edges
    sp = both.meta["split"]
    assert sp["validation_state_estimation"]["cutoff"] == alone.meta["state_estimation"]["cutoff"]
    assert sp["validation_fit_grid"] == alone.meta["fit_grid"]
    T = both.segments[0][1]
    np.testing.assert_allclose(both.phi[T:], alone.phi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(both.ddphi[T:], alone.ddphi, rtol=0, atol=1e-9)
    # predictions at the raw sample times, resampled segment by segment (no spline across)
    p_both = both.on_grid(predict_baseline(rob, both))[both.held]
    p_alone = alone.on_grid(predict_baseline(rob, alone))
    np.testing.assert_allclose(p_both, p_alone, rtol=1e-9, atol=1e-9)


def test_validation_run_has_its_own_noise_floor(runs):
    rob, a, b = runs
    both = prepare(a, rob, validation=b)
    nf = noise_floor(both, rob)
    own = noise_floor(prepare(b, rob, held_out=0.5), rob)
    ident_only = noise_floor(prepare(a, rob, held_out=0.5), rob)
    for ch in both.channels:
        assert nf["held_out"]["channels"][ch] == pytest.approx(own["channels"][ch], rel=1e-9)
        assert nf["channels"][ch] == pytest.approx(ident_only["channels"][ch], rel=0.05)
    idf = Identifier(rob, kinds=("coulomb", "viscous", "offset")).fit(both)
    # held-out chi² and the report headline use the validation run's floor
    np.testing.assert_allclose(idf._fl_rows[both.held][0], nf["held_out"]["values"])
    np.testing.assert_allclose(idf._fl_rows[both.train][0], nf["values"])
    idf.ladder(3)
    assert idf.rungs_[1]["added"] == "coulomb@joint2.fa"
    from pfva_dyn.diagnose import build_report

    rep = build_report(idf)
    assert rep["noise_floor"]["held_out"]["channels"] == pytest.approx(own["channels"])
    assert rep["summary"]["noise_floor"]["channels"] == pytest.approx(own["channels"])


def test_kinematic_joint_no_channel_no_floor(runs):
    """A kinematic PFVA joint: no channel, no floor, no weight; its inputs' state errors still
    reach the other channels through the inertia (the floor's state part is not smaller)."""
    rob, a, _ = runs
    m = a.select([c for c in a.names if c not in ("joint3.va.tau", "joint3.fa.tau")])
    run = prepare(m, rob, kinematic=["joint3"])
    full = prepare(a, rob)
    nf, nff = noise_floor(run, rob), noise_floor(full, rob)
    assert tuple(nf["channels"]) == run.channels and nf["values"].shape == (4,)
    assert np.all(np.isfinite(nf["values"])) and np.all(nf["values"] > 0)
    for ch in run.channels:   # same run, same encoders: the same floor on the shared channels
        assert nf["channels"][ch] == pytest.approx(nff["channels"][ch], rel=1e-9)
    # per-input records keep every input (kinematic ones included), named publicly
    se = run.meta["state_estimation"]
    assert len(se["velocity_std"]) == 6 and set(se["input_encoders"]) == set(
        rob.transmission.input_names)
    idf = Identifier(rob, kinds=("coulomb", "viscous")).fit(run)
    assert idf.w_.shape == (4,) and idf._fl_rows.shape == (run.fit_index.size, 4)
    idf.ladder(2)
    assert idf.rungs_[1]["added"] == "coulomb@joint2.fa"
