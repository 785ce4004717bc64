"""Compare and diagnose: channel map, metrics, whiteness, words, free run."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.diagnose import (
    ChannelMap,
    compare,
    free_run,
    generate,
    metrics,
    predict_baseline,
    prepare,
    residual_diagnostics,
    whiteness,
)
from pfva_dyn.model import Gear, InputSpec, arm3r, example_robot
from pfva_dyn.model import effects as fx

R3 = arm3r.robot(case=3)


def test_channel_map_pfva_and_gear():
    cm = ChannelMap.from_robot(R3)
    assert cm.channels[:2] == ("joint1.va.tau", "joint2.va.tau")
    assert cm.channels[3] == "joint1.fa.tau"
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    panda = example_robot("panda", transmissions={j: Gear(1.0, InputSpec(inertia=0.0))
                                                  for j in joints})
    cp = ChannelMap.from_robot(panda)
    assert cp.channels[0] == "panda_joint1.tau" and cp.inputs[0] == "panda_joint1.motor"
    assert cp.public_input("motor") == "joint"


def test_metrics_fit_percent_matlab_convention():
    y = np.sin(np.linspace(0, 10, 500))[:, None]
    m = metrics(y, 0.9 * y, ["a"])
    # ‖y − 0.9y‖ / ‖y − ȳ‖ = 0.1 ‖y‖/‖y − ȳ‖
    expect = 100 * (1 - 0.1 * np.linalg.norm(y) / np.linalg.norm(y - y.mean()))
    assert m["fit_percent"]["a"] == pytest.approx(expect)
    assert m["rms_total"] == pytest.approx(0.1 * np.sqrt(np.mean(y**2)))


def test_whiteness_white_noise_and_sine():
    rng = np.random.default_rng(0)
    assert whiteness(rng.normal(size=2000))["white"]
    w = whiteness(np.sin(np.arange(2000) * 0.05))
    assert not w["white"] and w["outside"] == 25
    assert w["bound"] == pytest.approx([1.96 / np.sqrt(2000)] * 25, rel=1e-3)


@pytest.fixture(scope="module")
def stribeck_run():
    hidden = [fx.Stribeck("joint2", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15)]
    meas, truth = generate(R3, hidden, duration=20.0, dt=2e-3, seed=2)
    # the default cutoff now comes from the data (issue 13); these tests are about a given
    # 10 Hz filter, as before
    return prepare(meas, R3, cutoff_hz=10.0), truth


def test_prepare_records_filter_and_split(stribeck_run):
    run, _ = stribeck_run
    assert run.meta["derivative_filter"]["method"] == "butterworth"
    assert run.meta["torque_filter"]["cutoff_hz"] == 10.0
    tt = run.t[run.fit_index]
    assert tt[run.held].min() > tt[run.train].max()  # contiguous, held-out at the end
    assert abs(run.held.mean() - 0.3) < 0.02


def test_residual_words_low_velocity_sign_dependent(stribeck_run):
    run, truth = stribeck_run
    pred = predict_baseline(R3, run)
    rep = compare(run, pred)
    assert rep["held_out"]["rms"]["joint2.fa.tau"] > 5 * rep["held_out"]["rms"]["joint1.va.tau"]
    diag = residual_diagnostics(run, rep["residual"])
    d = diag["channels"]["joint2.fa.tau"]
    assert not d["whiteness"]["white"]
    assert d["corr_sign"] > 0.8
    vz = d["velocity_zone"]
    assert vz["low_velocity"] is not None and vz["low_velocity"] < 0.6
    sentence = next(w for w in diag["words"] if w.startswith("joint2.fa.tau"))
    assert "sign-dependent" in sentence and "concentrated below" in sentence
    # the true model leaves a much smaller residual
    true = compare(run, truth.model.predict(run))
    assert true["held_out"]["rms_total"] < 0.3 * rep["held_out"]["rms_total"]


def test_free_run_true_model_tracks_better(stribeck_run):
    run, truth = stribeck_run
    good = free_run(truth.model.robot, run, window=0.2, max_windows=4)
    bad = free_run(R3, run, window=0.2, max_windows=4)
    assert good["rms_total"] < bad["rms_total"]
