"""Torques the lab stored low-passed: the cutoff is chosen for the figure of merit, above
the torques' corner when that predicts better (issue 29's 7-joint torque-sensing arm: 200 Hz,
torques stored low-passed at 2 Hz, validated on another trajectory).

Generated 7-joint arms (the xArm 7 with joint-side torques), Coulomb, viscous and offset
friction on every joint, torques low-passed at 2 Hz forwards and backwards after 5 % sensor
noise, irregular steps at 195–205 Hz and a 2 ms delay; a separate validation run. With the
cutoff held at or below the corner the fitted model predicted the 10 Hz band up to 1.13 ×
worse than least squares (seed 2); with the corner a candidate like the others, 0.88 ×.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.cli import main
from pfva_dyn.diagnose import Habits, generate
from pfva_dyn.measure import write_measurement
from pfva_dyn.model.effects import Coulomb, Offset, Viscous


def _arm_runs(tmp_path, seed: int, duration: float, *, noise: float = 0.05,
              zero_phase: bool = True, validation: float | None = None):
    """Training and validation files of the generated 7-joint arm (the validation run half
    as long unless ``validation`` [s] says)."""
    rob = resolve_robot("xarm7", "direct")
    rng = np.random.default_rng(seed)
    hidden = []
    for i, j in enumerate(rob.joint_names):
        fc = rng.uniform(0.3, 1.5) * (1.0 if i < 4 else 0.4)
        hidden += [Coulomb(j, "motor", fc, fc * rng.uniform(0.7, 1.0)),
                   Viscous(j, "motor", rng.uniform(0.1, 0.8)),
                   Offset(j, "motor", rng.uniform(-0.3, 0.3))]
    hab = Habits(prefilter=2.0, prefilter_zero_phase=zero_phase, rate=(195, 205), delay=0.002)
    files = []
    vdur = duration / 2 if validation is None else validation
    for name, s, dur in (("train", seed, duration), ("val", seed + 100, vdur)):
        m, _ = generate(rob, hidden, duration=dur, dt=5e-3, seed=s, torque_noise=noise,
                        habits=hab)
        files.append(str(write_measurement(m, tmp_path / f"{name}.csv")))
    return files


@pytest.mark.parametrize("seed,duration", [(2, 40.0), (4, 40.0), (4, 30.0)])
def test_prefiltered_torques_fitted_model_beats_least_squares(tmp_path, capsys, seed, duration):
    train, val = _arm_runs(tmp_path, seed, duration)
    js = tmp_path / "r.json"
    assert main(["diagnose", "--robot", "xarm7", "--transmissions", "direct", "--data", train,
                 "--validate", val, "--json", str(js)]) == 0
    out = capsys.readouterr().out
    rep = json.loads(js.read_text())
    corner = rep["cutoff_choice"]["torque_corner_hz"]
    assert corner is not None and corner < 10.0    # seen as stored low-passed
    assert rep["merit"]["ratio_to_least_squares"] < 0.95, out[-600:]


def test_low_passed_torques_fit_in_the_band_they_are_judged_in(tmp_path, capsys):
    """Where least squares cannot tell the cutoffs apart on low-passed torques, the highest
    of them is taken: a generated Unitree Z1 with Stribeck friction on joint 3 and viscous on
    joint 2, torques low-passed at 3 Hz causally or at 2 Hz forwards and backwards. With the
    lowest of the tied cutoffs (2–4 Hz) the ladder's model predicted the 10 Hz band up to
    1.38 × worse than least squares (a Stribeck fitted where the stored torques no longer
    show its edges); with the highest, at most 1.01 ×."""
    from pfva_dyn.model import effects as fx

    rob = resolve_robot("z1")
    n = rob.joint_names
    hidden = [fx.Stribeck(n[2], "motor", fs_pos=1.2, fc_pos=0.6, vs_pos=0.1),
              fx.Viscous(n[1], "motor", 0.4)]
    ratios = []
    for seed in (3, 4):
        for hab in (Habits(prefilter=3.0), Habits(prefilter=2.0, prefilter_zero_phase=True)):
            m, _ = generate(rob, hidden, duration=20.0, dt=2e-3, seed=seed, habits=hab)
            f = str(write_measurement(m, tmp_path / "run.csv"))
            js = tmp_path / "r.json"
            assert main(["diagnose", "--robot", "z1", "--data", f, "--held-out", "0.3",
                         "--json", str(js)]) == 0
            capsys.readouterr()
            rep = json.loads(js.read_text())
            assert rep["cutoff_choice"]["low_passed"] is True
            ratios.append(rep["merit"]["ratio_to_least_squares"])
    assert max(ratios) < 1.05, ratios
    assert sum(r < 0.95 for r in ratios) >= 2, ratios
