"""A friction's switch over the velocity estimate's error (``transition``).

The diagnosis fits a Coulomb or Stribeck friction with the switch Φ(v/σ_v), the expectation of
the sign of a velocity whose estimate v has error std σ_v. The saved model keeps σ_v as the
friction's ``transition``, so that it predicts what the fit predicted: at rest, where a
filtered velocity is ±1e-8 rad/s, the hard sign would flip the whole friction from sample to
sample. A point-to-point validation run (rests between moves, as real arms' validation runs
are) is then predicted better than with the hard switch (by a quarter on these runs) and than
the textbook least squares (whose Coulomb column is the hard sign), within 15 % of the true
frictions with the same switch.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from scipy.special import ndtr

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Identifier, apply_effects, generate, prepare
from pfva_dyn.diagnose.selection.merit import figure_of_merit, least_squares, merit_run
from pfva_dyn.dynamics.trajectories import exciting_trajectory
from pfva_dyn.model import effects as fx


def test_the_switch_over_a_transition_is_the_expected_sign() -> None:
    c = fx.Coulomb("j", "motor", 1.0, 0.6, transition=0.01)
    v = np.array([-1.0, -0.01, 0.0, 0.004, 0.01, 1.0])
    p = ndtr(v / 0.01)
    assert np.allclose(c._local_torque(v, v, None), 1.0 * p + 0.6 * (p - 1.0))
    assert c._local_torque(np.zeros(1), np.zeros(1), None)[0] == pytest.approx(0.2)
    # far from zero it is the hard friction; linear in the levels like its regressor
    assert c._local_torque(v, v, None)[[0, -1]] == pytest.approx([-0.6, 1.0])
    R = c._local_regressor(v, v, None)
    assert np.allclose(R @ c.get_params(), c._local_torque(v, v, None))
    hard = fx.Coulomb("j", "motor", 1.0, 0.6)
    assert hard._local_torque(v, v, None)[2] == 0.0 and hard.transition == 0.0
    s = fx.Stribeck("j", "motor", fs_pos=1.2, fc_pos=0.8, vs_pos=0.1, b=0.1, transition=0.02)
    R = s._local_regressor(v, v, None)
    assert np.allclose(R @ s.get_params(), s._local_torque(v, v, None))
    assert s._local_torque(np.zeros(1), np.zeros(1), None)[0] == pytest.approx(0.0)
    # the power flow's switch likewise: at rest the mean of driving and driven
    e = fx.Efficiency("j", "motor", 0.8, 0.7, transition=0.01)
    tau = np.full(v.size, 2.0)
    w = ndtr(v / 0.01)
    assert np.allclose(e.apply(tau, v), 2.0 * (w / 0.8 + (1 - w) * 0.7))
    assert e.apply(tau, v)[[0, -1]] == pytest.approx([2.0 * 0.7, 2.0 / 0.8])
    assert fx.Efficiency("j", "motor", 0.8, 0.7).apply(tau, v)[2] == pytest.approx(2.0 / 0.8)
    # saved and read back; refused when negative, naming the field
    assert fx.effect_from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match=r"Coulomb.transition"):
        fx.Coulomb("j", "motor", 1.0, transition=-1e-3)


class _PointToPoint:
    """Moves between random poses of a reference trajectory's range (quintic in time), with
    rests between them: how a validation run of an industrial arm is often recorded."""

    def __init__(self, ref, seed: int, seconds: float) -> None:
        rng = np.random.default_rng(seed)
        q = ref(np.linspace(0.0, seconds, 2001))[0]
        lo, hi = q.min(0), q.max(0)
        self.knots, self.poses, t = [0.0], [0.5 * (lo + hi)], 0.0
        while t < seconds + 3.0:
            t += rng.uniform(1.0, 2.0)
            self.knots.append(t)
            self.poses.append(rng.uniform(lo, hi))
            t += rng.uniform(0.3, 0.8)
            self.knots.append(t)
            self.poses.append(self.poses[-1])
        self.knots, self.poses = np.array(self.knots), np.array(self.poses)

    def __call__(self, t):
        t = np.asarray(t, float)
        k = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, self.knots.size - 2)
        T = self.knots[k + 1] - self.knots[k]
        s = np.clip((t - self.knots[k]) / T, 0.0, 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        d = self.poses[k + 1] - self.poses[k]
        return self.poses[k] + d * p[:, None], d * dp[:, None], d * ddp[:, None]


@pytest.mark.parametrize("seed", range(3))
def test_a_point_to_point_validation_run_is_predicted_with_the_fit_s_switch(seed) -> None:
    robot = resolve_robot("ur5")
    n = robot.joint_names
    hidden = [fx.Coulomb(n[0], "motor", 1.5, 1.2), fx.Coulomb(n[2], "motor", 1.0, 1.0),
              fx.Viscous(n[2], "motor", 0.8)]
    train, _ = generate(robot, hidden, duration=12.0, dt=2e-3, seed=seed)
    ref = exciting_trajectory(robot, seed=seed, duration=12.0)
    val, _ = generate(robot, hidden, duration=10.0, dt=2e-3, seed=seed + 10,
                      trajectory=_PointToPoint(ref, seed, 10.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ident = Identifier(robot, max_rungs=4).fit(prepare(train, robot, validation=val))
        ident.ladder()
        mr = merit_run(train, robot, validation=val)
    spec = ident.model_
    trans = [e.transition for e in spec.robot.effects if e.kind == "coulomb"]
    assert len(trans) == 2 and all(t > 0 for t in trans)
    # the same model with the hard sign
    hard = replace(spec, robot=_hard_robot(spec.robot))
    smooth_rms = figure_of_merit(spec, mr)["rms_total"]
    hard_rms = figure_of_merit(hard, mr)["rms_total"]
    ls_rms = least_squares(robot, mr)["rms_total"]
    # the true frictions with the same switch: what the fit can reach (0.15-0.17 N·m here;
    # with the hard switch 0.21-0.25, as least squares)
    truth = apply_effects(robot, [replace(e, transition=trans[0]) if e.kind == "coulomb"
                                  else e for e in hidden])
    truth_rms = figure_of_merit(truth, mr)["rms_total"]
    assert smooth_rms < 0.85 * hard_rms
    assert smooth_rms < 0.85 * ls_rms
    assert smooth_rms < 1.15 * truth_rms


def _hard_robot(robot):
    """The robot with its Coulomb frictions' switch hard (transition 0)."""
    from pfva_dyn.model import PFVARobot

    effs = tuple(replace(e, transition=0.0) if e.kind == "coulomb" else e
                 for e in robot.effects)
    return PFVARobot(robot.model, robot.transmission, effects=effs, name=robot.name,
                     urdf_path=robot.urdf_path, tool_frame=robot.tool_frame,
                     package_dirs=robot.package_dirs)
