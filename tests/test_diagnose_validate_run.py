"""A separate validation run (``--validate``): the same held-out figures as fitting, saving,
and evaluating the saved model on the validation run by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.diagnose import compare, generate, load_model, predict_baseline, prepare
from pfva_dyn.measure import read_measurement, write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb, Viscous

HIDDEN = [Coulomb("joint2", "fa", 0.4, 0.4), Viscous("joint1", "va", 0.02)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    rob = arm3r.robot(case=3)
    d = tmp_path_factory.mktemp("val")
    a, _ = generate(rob, HIDDEN, duration=10.0, dt=2e-3, seed=11)
    b, _ = generate(rob, HIDDEN, duration=6.0, dt=2e-3, seed=12)
    return rob, write_measurement(a, d / "ident.csv"), write_measurement(b, d / "val.csv")


def test_validate_equals_saved_model_by_hand(runs, tmp_path, capsys):
    rob, ident, val = runs
    out, model = tmp_path / "out.json", tmp_path / "model.toml"
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(ident), "--validate", str(val),
               "--kinds", "viscous,coulomb", "--ladder", "4", "--json", str(out),
               "--save", str(model)])
    assert rc == 0, capsys.readouterr().err
    rep = json.loads(out.read_text())
    assert rep["split"]["validation"] is True
    assert {g["added"] for g in rep["ladder"][1:3]} == {"coulomb@joint2.fa", "viscous@joint1.va"}
    # by hand: the validation run alone, prepared on its own, the saved model evaluated on it
    run_v = prepare(read_measurement(val), rob, held_out=0.5)
    spec = load_model(model, rob)
    by_hand = compare(run_v, spec.predict(run_v))["all"]
    base = compare(run_v, predict_baseline(rob, run_v))["all"]
    assert rep["split"]["held_samples"] == run_v.fit_index.size
    assert rep["ladder"][0]["rms_total_heldout"] == pytest.approx(base["rms_total"], rel=1e-9)
    assert rep["ladder"][-1]["rms_total_heldout"] == pytest.approx(by_hand["rms_total"],
                                                                    rel=1e-6)
    for ch, v in rep["final"]["rms"].items():
        assert v == pytest.approx(by_hand["rms"][ch], rel=1e-6, abs=1e-12)
    # and the training part is the whole identification run, filtered on its own
    run_i = prepare(read_measurement(ident), rob, held_out=0.5)
    assert rep["split"]["train_samples"] == run_i.fit_index.size


def test_validation_filtered_on_its_own(runs):
    """No jump from one run into the other: the filtered torques of each segment equal
    those of the run prepared alone."""
    rob, ident, val = runs
    a, b = read_measurement(ident), read_measurement(val)
    both = prepare(a, rob, validation=b)
    alone = prepare(b, rob, held_out=0.5)
    np.testing.assert_allclose(both.tau_fit[both.held], alone.tau_fit, rtol=1e-12, atol=1e-12)
    x = np.column_stack([both.t, np.sin(both.t)])
    y = both.on_grid(x)[both.held]
    xa = np.column_stack([alone.t, np.sin(alone.t)])
    np.testing.assert_allclose(y[:, 0] - both.meta["split"]["validation_time_shift"],
                               alone.on_grid(xa)[:, 0], rtol=1e-12, atol=1e-9)
    assert both.train.sum() > 0 and both.held.sum() == alone.fit_index.size


def test_validate_excludes_held_out(runs, capsys):
    _, ident, val = runs
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(ident), "--validate", str(val),
               "--held-out", "0.3"])
    assert rc == 2
    assert "--held-out 0.3 and --validate exclude each other" in capsys.readouterr().err


def test_kinematic_pfva_joint(runs):
    """A PFVA joint logged with its motor angles but no torques: its two inputs drive the
    model, the other joints are identified as usual."""
    from pfva_dyn.diagnose import Identifier

    rob, ident, _ = runs
    m = read_measurement(ident)
    m = m.select([c for c in m.names if c not in ("joint3.va.tau", "joint3.fa.tau")])
    run = prepare(m, rob, kinematic=["joint3"])
    assert run.channels == ("joint1.va.tau", "joint2.va.tau", "joint1.fa.tau", "joint2.fa.tau")
    assert run.phi.shape[1] == 6 and run.cphi.shape[1] == 4
    idf = Identifier(rob, kinds=("viscous", "coulomb", "coupled_viscous", "inertial")).fit(run)
    idf.ladder(2)
    assert {g["added"] for g in idf.rungs_[1:3]} == {"coulomb@joint2.fa", "viscous@joint1.va"}
