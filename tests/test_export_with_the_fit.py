"""The saved model predicts what the fit predicts (issue 29: "export equal to the fit").

Torques from motor currents with a gain error (6 % high), hidden friction, a slow training
run at about 100 Hz and a faster validation run: the ladder explains the gain with several
link-level groups and a payload at once. Their changes are made physically consistent
together (``Identifier.model_``): the saved model's figure of merit on the validation run
stays near the fit's own prediction and below least squares. (Projected group by group,
with the fitted payload in the reference, the same saved model was 180 times worse.)
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Habits, Identifier, generate, load_model, prepare
from pfva_dyn.diagnose.library import export
from pfva_dyn.diagnose.selection.merit import figure_of_merit, least_squares, merit_run
from pfva_dyn.model.effects import Coulomb, Viscous


@pytest.fixture(scope="module")
def fitted():
    rob = resolve_robot("ur5")
    J = rob.joint_names
    hidden = [Coulomb(J[1], "motor", 2.0), Coulomb(J[2], "motor", 1.5),
              Viscous(J[1], "motor", 0.05), Coulomb(J[0], "motor", 1.0)]
    hab = Habits(rate=(90.0, 110.0), gain_error=0.06, torque_quantum=0.05)
    train, _ = generate(rob, hidden, duration=60.0, dt=1e-3, seed=1, habits=hab,
                        trajectory_options={"base_frequency": 0.04, "harmonics": 5})
    val, _ = generate(rob, hidden, duration=20.0, dt=1e-3, seed=2, habits=hab,
                      trajectory_options={"base_frequency": 0.25, "harmonics": 6})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mr = merit_run(train, rob, validation=val)
        ident = Identifier(rob).fit(prepare(train, rob, validation=val, cutoff_hz=10.0))
        ident.ladder(12)
    return rob, ident, mr


def test_several_link_groups_are_saved_as_one_consistent_model(fitted, tmp_path):
    rob, ident, mr = fitted
    kinds = [ident.candidates_[k].kind for k in ident.added_]
    assert kinds.count("inertial") + kinds.count("payload") >= 2, ident.added_
    saved = figure_of_merit(ident.model_, mr)["rms_total"]
    # the fit's own prediction: the same model with the link changes as fitted
    orig = export.consistent_link_parameters
    try:
        export.consistent_link_parameters = lambda pi, H, **kw: (np.asarray(pi, float),
                                                                 orig(pi, H, **kw)[1])
        as_fitted = figure_of_merit(ident.model_, mr)["rms_total"]
    finally:
        export.consistent_link_parameters = orig
    ls = least_squares(rob, mr)["rms_total"]
    assert saved < 1.5 * as_fitted, (saved, as_fitted)
    assert saved < 0.9 * ls, (saved, ls)
    # what is saved is what was judged, and its links are physically consistent
    path = ident.save(tmp_path / "m.toml")
    back = load_model(path, rob)
    assert figure_of_merit(back, mr)["rms_total"] == pytest.approx(saved, rel=1e-9)
    model = back.robot.model
    for j in range(1, model.njoints):
        J = export._pseudo_inertia(model.inertias[j].toDynamicParameters())
        assert np.linalg.eigvalsh(J).min() > 0


def test_a_validation_run_that_moves_faster_raises_the_default_cutoff(tmp_path, capsys):
    """The fitted run is slow (its default cutoff 0.8 Hz), the validation run fast (6 Hz):
    the cutoff covers the motion of the run the model is judged on. (On a like run with two
    more hidden effects, fitted at the fitted run's 0.8 Hz, the saved model predicted the
    validation run at 3.8 times least squares, 16 times before the bounds and the quantized
    floor; at the validation run's 6 Hz at 0.53 times.) Here: below 0.9 times."""
    import json

    from pfva_dyn.cli import main
    from pfva_dyn.measure import write_measurement

    rob = resolve_robot("ur5")
    J = rob.joint_names
    hidden = [Coulomb(J[1], "motor", 2.0), Coulomb(J[2], "motor", 1.5)]
    hab = Habits(rate=(90.0, 110.0), gain_error=0.06, torque_quantum=0.05)
    files = []
    for name, seed, opts, dur in (("train", 1, {"base_frequency": 0.04, "harmonics": 5}, 60.0),
                                  ("val", 2, {"base_frequency": 0.25, "harmonics": 6}, 20.0)):
        m, _ = generate(rob, hidden, duration=dur, dt=1e-3, seed=seed, habits=hab,
                        trajectory_options=opts)
        files.append(str(write_measurement(m, tmp_path / f"{name}.csv")))
    js = tmp_path / "r.json"
    assert main(["diagnose", "--robot", "ur5", "--data", files[0], "--validate", files[1],
                 "--ladder", "12", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    rep = json.loads(js.read_text())
    runs = rep["cutoff_choice"]["default_of_runs_hz"]
    assert runs["fitted"] < 1.5 < 4.0 < runs["validation"]
    assert rep["cutoff_choice"]["cutoff_hz"] >= runs["validation"]
    assert "which moves faster than the fitted run" in out
    merit = rep["merit"]
    assert merit["fitted"]["rms_total"] < 0.3 * merit["given"]["rms_total"], merit
    # issue 29's bar for real logs: at most 0.9 of least squares on the same training data
    assert merit["ratio_to_least_squares"] < 0.9, merit["ratio_to_least_squares"]
