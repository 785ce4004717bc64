"""The figure of merit (held-out error in a fixed band), least squares beside it, and the
cutoff chosen for prediction (``pfva_dyn.diagnose.selection.merit``, issue 29).

Cross-checks: the textbook columns times the model's own link parameters are the model's
prediction (an independent path: Pinocchio's regressor against the toolkit's RNEA); the
figure of merit is what ``pfva diagnose --transmissions SAVED --ladder 0 --cutoff 10``
reports as its held-out error; least squares reaches the noise when the truth is in its
class, on runs with the habits of real logs; a default cutoff far too low is replaced.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.cli import main
from pfva_dyn.diagnose import Habits, generate
from pfva_dyn.diagnose.report.words import num
from pfva_dyn.diagnose.selection.merit import (
    MERIT_BAND_HZ,
    choose_cutoff,
    figure_of_merit,
    held_out_merit,
    least_squares,
    least_squares_columns,
    merit_band,
    merit_run,
)
from pfva_dyn.measure import write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb, Viscous


@pytest.fixture(scope="module")
def ur5():
    return resolve_robot("ur5", "direct")   # joint-side torques, no rotor inertia


def test_the_band_is_fixed_unless_the_sampling_rate_cannot_carry_it():
    assert merit_band(1e-3) == MERIT_BAND_HZ == 10.0
    assert merit_band(1 / 100) == 10.0
    assert merit_band(1 / 20) == pytest.approx(4.0)


def test_textbook_columns_times_the_link_parameters_are_the_model_prediction(ur5):
    """Pinocchio's regressor (reflected and filtered on the grid) times the URDF's dynamic
    parameters equals the toolkit's own prediction of the same run, filtered alike."""
    m, _ = generate(ur5, [], duration=6.0, dt=2e-3, seed=5)
    run = merit_run(m, ur5, held_out=0.3)
    X, names = least_squares_columns(ur5, run)
    n = ur5.n
    pi = np.concatenate([ur5.model.inertias[j].toDynamicParameters() for j in range(1, n + 1)])
    via_regressor = X[:, :, : 10 * n] @ pi
    from pfva_dyn.diagnose import ModelSpec

    via_rnea = run.on_grid(ModelSpec(ur5).predict(run))
    scale = np.abs(via_rnea).max()
    assert np.abs(via_regressor - via_rnea).max() < 1e-9 * scale
    assert len(names) == X.shape[2] == 10 * n + 3 * len(run.channels)
    assert names[10 * n:10 * n + 3] == [f"{run.channels[0]}.coulomb",
                                         f"{run.channels[0]}.viscous",
                                         f"{run.channels[0]}.offset"]


@pytest.mark.parametrize("case", ["held-out 30 %", "irregular, gains", "validation run",
                                  "held-out 10 %, two runs"])
def test_the_held_out_merit_is_the_whole_runs_figure(ur5, case):
    """The ladder's figure of merit of every rung, predicted only in windows around the
    held-out samples (:func:`held_out_merit`), is the whole run's (:func:`figure_of_merit`)
    to rounding: on a regular run, an irregular one with efficiencies and a reading gain in
    the model, a separate validation run, and two runs (two filtered segments)."""
    from dataclasses import replace

    from pfva_dyn.diagnose import ModelSpec, apply_effects
    from pfva_dyn.model.effects import Efficiency, TorqueGain

    hidden = [Coulomb("shoulder_lift_joint", "motor", 1.5), Viscous("elbow_joint", "motor", 0.8)]
    habits = Habits(rate=(150.0, 250.0)) if case.startswith("irregular") else None
    m, _ = generate(ur5, hidden, duration=8.0, dt=2e-3, seed=4, habits=habits)
    kw = {"held_out": 0.1 if "10 %" in case else 0.3}
    if case == "validation run":
        kw = {"validation": generate(ur5, hidden, duration=4.0, dt=2e-3, seed=9)[0]}
    if "two runs" in case:   # two runs: two filtered segments
        m = [m, generate(ur5, hidden, duration=5.0, dt=2e-3, seed=6)[0]]
    run = merit_run(m, ur5, **kw)
    if "two runs" in case:
        assert len(run.segments) == 2
    spec = apply_effects(ur5, hidden[:1])
    assert isinstance(spec, ModelSpec)
    if case.startswith("irregular"):
        spec = replace(spec, efficiencies=(Efficiency("elbow_joint", "motor", 0.8, 0.9),),
                       gains=(TorqueGain("wrist_1_joint", "motor", 1.05),))
    whole = figure_of_merit(spec, run)["rms_total"]
    assert held_out_merit(spec, run) == pytest.approx(whole, rel=1e-11)
    other = figure_of_merit(ur5, run)["rms_total"]
    assert abs(other - whole) > 1e-3 * whole   # (the models differ: the test can tell)
    assert held_out_merit(ur5, run) == pytest.approx(other, rel=1e-11)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_least_squares_reaches_the_noise_when_the_truth_is_in_its_class(ur5, seed):
    """Coulomb and viscous friction hidden on a direct-drive UR5, current-like torques with
    a gain error and irregular steps: least squares ends near the model's own error with
    the truth (the figure of merit of the true model), far below the nominal model."""
    hidden = [Coulomb("shoulder_lift_joint", "motor", 1.5),
              Viscous("elbow_joint", "motor", 0.8)]
    m, truth = generate(ur5, hidden, duration=10.0, dt=2e-3, seed=seed,
                        habits=Habits(gain_error=0.05, rate=(200.0, 250.0)))
    run = merit_run(m, ur5, held_out=0.3)
    ls = least_squares(ur5, run)
    given = figure_of_merit(ur5, run)
    from pfva_dyn.diagnose import apply_effects

    true = figure_of_merit(apply_effects(ur5, hidden), run)
    assert ls["band_hz"] == given["band_hz"] == 10.0
    assert ls["rms_total"] < 0.2 * given["rms_total"], (ls, given)
    # the gain error is absorbed by the links' scale in least squares, not by the truth
    assert ls["rms_total"] < 1.3 * true["rms_total"], (ls["rms_total"], true["rms_total"])
    assert ls["samples"] == int(run.held.sum()) > 100


def test_the_figure_of_merit_is_what_the_saved_model_shows_at_the_band(tmp_path, capsys):
    """`pfva diagnose` reports the saved model's figure of merit; judging the saved model
    with --transmissions SAVED --ladder 0 --cutoff 10 gives the same held-out error."""
    robot = arm3r.robot(case=3)
    m, _ = generate(robot, [Coulomb("joint2", "fa", 0.4)], duration=8.0, dt=2e-3,
                    seed=7)
    f = str(write_measurement(m, tmp_path / "run.csv"))
    js, saved = tmp_path / "fit.json", tmp_path / "fit.toml"
    assert main(["diagnose", "--robot", "arm3r", "--data", f, "--ladder", "3",
                 "--json", str(js), "--save", str(saved)]) == 0
    out = capsys.readouterr().out
    rep = json.loads(js.read_text())
    merit = rep["merit"]
    assert merit["band_hz"] == 10.0
    assert "figure of merit (held-out RMS in the 10 Hz band" in out
    assert f"fitted model {num(merit['fitted']['rms_total'])} N·m" in out
    assert merit["ratio_to_least_squares"] == pytest.approx(
        merit["fitted"]["rms_total"] / merit["least_squares"]["rms_total"])
    js2 = tmp_path / "judge.json"
    assert main(["diagnose", "--robot", "arm3r", "--transmissions", str(saved), "--data", f,
                 "--ladder", "0", "--cutoff", "10", "--json", str(js2)]) == 0
    capsys.readouterr()
    judged = json.loads(js2.read_text())
    assert judged["baseline"]["rms_total"] == pytest.approx(merit["fitted"]["rms_total"],
                                                             rel=1e-6)
    # judged again: the saved model, as given, has the same figure
    assert judged["merit"]["given"]["rms_total"] == pytest.approx(
        merit["fitted"]["rms_total"], rel=1e-6)


@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_a_default_cutoff_far_too_low_is_replaced_and_the_best_predicting_taken(ur5, seed):
    """Cross-validation on the training part: a default of 0.3 Hz leaves too few samples
    for the fit and is replaced; otherwise the cutoff taken is the lowest of those within
    2 % of the best cross-validated error, the data's default among the candidates."""
    hidden = [Coulomb("wrist_1_joint", "motor", 0.5)]
    m, _ = generate(ur5, hidden, duration=20.0, dt=2e-3, seed=seed)
    run = merit_run(m, ur5, held_out=0.3)
    X = least_squares_columns(ur5, run)[0]
    fc, rec = choose_cutoff(ur5, run, 0.3, columns=X)   # too few samples to fit
    assert fc >= 1.2 and "independent training samples" in dict(rec["skipped"])[0.3], rec
    for default in (0.8, run.meta["state_estimation"]["cutoff"]["default_hz"]):
        fc, rec = choose_cutoff(ur5, run, default, columns=X)
        scores = dict(rec["scores"])
        best = min(scores.values())
        assert default in scores
        assert fc == min(c for c, v in scores.items() if v <= 1.02 * best), rec
        assert {c for c, _ in rec["scores"]} <= {default * 2**k for k in range(6)} | {10.0}


@pytest.mark.parametrize("seed", [3, 4])
def test_cutoffs_above_the_corner_of_torques_stored_low_passed_are_cross_validated(
        tmp_path, capsys, seed):
    """Torques low-passed at 2 Hz before they were stored: the merit band judges the model
    on those same torques, so cutoffs above the corner are candidates like the others, and
    of those within 2 % of the best the highest is taken; the JSON records the corner and
    the words say why."""
    robot = arm3r.robot(case=3)
    m, _ = generate(robot, [], duration=6.0, dt=2e-3, seed=seed,
                    habits=Habits(prefilter=2.0, prefilter_order=4))
    f = str(write_measurement(m, tmp_path / "run.csv"))
    js = tmp_path / "r.json"
    assert main(["diagnose", "--robot", "arm3r", "--data", f, "--ladder", "0",
                 "--json", str(js)]) == 0
    out = capsys.readouterr().out
    rec = json.loads(js.read_text())["cutoff_choice"]
    assert 1.0 < rec["torque_corner_hz"] < 3.0, rec
    assert any(c > 2 * rec["torque_corner_hz"] for c, _ in rec["scores"]), rec
    scores = dict(rec["scores"])
    assert rec["low_passed"] is True
    assert rec["cutoff_hz"] == max(c for c, v in scores.items()
                                   if v <= 1.02 * min(scores.values()))
    assert (f"the torques look low-passed at about {rec['torque_corner_hz']:.3g} Hz, so the "
            "highest cutoff within 2 % of the best") in out


def test_a_run_too_long_to_judge_in_memory_says_so(tmp_path, capsys, monkeypatch):
    """Beyond MAX_MERIT_SAMPLES the merit band's second copy is not made: the diagnosis runs
    at the data's cutoff, the JSON has no figure of merit, and a note says why and what to
    give instead."""
    from pfva_dyn.cli import _merit

    monkeypatch.setattr(_merit, "MAX_MERIT_SAMPLES", 1000)
    robot = arm3r.robot(case=3)
    m, _ = generate(robot, [], duration=4.0, dt=2e-3, seed=1)
    f = str(write_measurement(m, tmp_path / "run.csv"))
    js = tmp_path / "r.json"
    assert main(["diagnose", "--robot", "arm3r", "--data", f, "--ladder", "0",
                 "--json", str(js)]) == 0
    err = capsys.readouterr().err
    rep = json.loads(js.read_text())
    assert rep["merit"] is None and rep["cutoff_choice"] is None
    assert "no figure of merit and no cutoff chosen for prediction: the run has 2,001 " \
           "samples, more than the 1,000" in err
    assert "give --cutoff" in rep["setup"]["merit_note"]
