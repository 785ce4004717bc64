"""The tilt of the base (issue 29): gravity turned against the model, a candidate kind.

A robot mounted a fraction of a degree off level has gravity torques on joints the model has
vertical, which no change of the link parameters can mimic (on the real Panda log the tilt
takes a fifth of the first joint's least-squares residual). Checked here: the effect against
the rotation it stands for, its saved form, its columns against finite differences of the
gravity torques, and on generated runs of two arms over seeds and lengths: a hidden tilt named
with its angle, none named where there is none (rates).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from _ladders import generated_ladder

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Identifier, generate, load_model, prepare, save_model
from pfva_dyn.model import apply_link_effects
from pfva_dyn.model.effects import Coulomb, GravityTilt, model_effect_from_dict

RUNS = [(0, 12.0), (1, 20.0), (2, 16.0)]
TILT = (0.004, -0.003, 0.0)   # 0.29 degrees


def test_the_tilt_is_the_rotation_of_gravity():
    g = np.array([0.0, 0.0, -9.81])
    w = np.array([0.003, -0.002, 0.001])
    got = GravityTilt(tuple(w)).apply(g)
    # Rodrigues against the rotation matrix of pinocchio's exponential map
    assert np.allclose(got, pin.exp3(w) @ g, atol=1e-14)
    assert math.isclose(np.linalg.norm(got), 9.81, rel_tol=1e-14)
    # to first order, g + w × g
    assert np.allclose(got, g + np.cross(w, g), atol=1e-4)


@pytest.mark.parametrize("bad, what", [((0.1, 0.2), "3 finite"), ((0.0, float("nan"), 0.0),
                                                                 "3 finite"),
                                       ((0.6, 0.0, 0.0), "not a mounting tilt")])
def test_a_bad_tilt_is_refused_naming_it(bad, what):
    with pytest.raises(ValueError, match=what):
        GravityTilt(bad)
    with pytest.raises(ValueError, match=what):
        model_effect_from_dict({"kind": "gravity_tilt", "rotation": list(bad)})


def test_a_saved_tilt_is_applied_to_the_gravity_loaded(tmp_path):
    robot = resolve_robot("ur5", None)
    model, _ = apply_link_effects(robot.model, [GravityTilt(TILT)])
    assert np.allclose(model.gravity.linear, GravityTilt(TILT).apply([0, 0, -9.81]))
    assert np.allclose(robot.model.gravity.linear, [0, 0, -9.81])   # a copy was changed
    from pfva_dyn.diagnose import apply_effects

    path = save_model(tmp_path / "m.toml", apply_effects(robot, [GravityTilt(TILT)]))
    assert 'kind = "gravity_tilt"' in path.read_text()
    back = load_model(path, robot)
    assert np.allclose(back.robot.gravity, GravityTilt(TILT).apply([0, 0, -9.81]))
    # through the robot loader, the tilt turns the gravity given (not replaced by it)
    again = resolve_robot("ur5", path, gravity=(0.0, 0.0, -9.0))
    assert np.allclose(again.gravity, GravityTilt(TILT).apply([0, 0, -9.0]))


def test_the_columns_are_the_derivative_of_the_gravity_torques():
    robot = resolve_robot("ur5", None)
    m, _ = generate(robot, [], duration=4.0, dt=2e-3, seed=3)
    ident = Identifier(robot, kinds=("gravity_tilt",), max_rungs=1).fit(
        prepare(m, robot, held_out=0.3))
    c = ident._parts.states[0].candidates_["gravity_tilt@all"]   # the run's: its columns
    X = c.X                                             # (N, m, 2), filtered, on the grid
    run = ident.run_
    th = run.phi[run.fit_index] @ robot.transmission.G.T + robot.transmission.offset
    axes = c.extra["axes"]
    md, dd = pin.Model(robot.model), None
    dd = md.createData()
    eps = 1e-6
    for k in range(2):
        # finite differences of the gravity torques in the angle about axis k, at the grid's
        # states: the filter is linear and the angles move slowly, so the grid's columns
        # match the unfiltered derivative away from the run's ends
        g1 = GravityTilt(tuple(eps * axes[k])).apply(robot.gravity)
        md.gravity = pin.Motion(g1, np.zeros(3))
        tp = np.array([pin.computeGeneralizedGravity(md, dd, q) for q in th])
        md.gravity = pin.Motion(robot.gravity, np.zeros(3))
        t0 = np.array([pin.computeGeneralizedGravity(md, dd, q) for q in th])
        fd = (tp - t0) / eps
        mid = slice(len(th) // 5, -len(th) // 5)
        err = np.abs(X[mid, :, k] - fd[mid]).max() / np.abs(fd[mid]).max()
        assert err < 2e-3, err


def _named(robot, hidden, seed, seconds):
    ident = generated_ladder(robot, hidden, seed, seconds)
    tilt = [e for e in ident.model_.links if e.kind == "gravity_tilt"]
    return ident, (tilt[0] if tilt else None)


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_a_hidden_tilt_is_named_with_its_angle(arm):
    robot = resolve_robot(arm, None)
    j = robot.joint_names[1]
    right = 0
    for seed, seconds in RUNS:
        ident, tilt = _named(robot, [GravityTilt(TILT), Coulomb(j, "motor", 0.5, 0.4)],
                                seed, seconds)
        if tilt is None:
            continue
        got, want = np.asarray(tilt.rotation), np.asarray(TILT)
        # the angle and its direction within 20 %
        right += np.linalg.norm(got - want) <= 0.2 * np.linalg.norm(want)
    assert right == len(RUNS)


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_no_tilt_is_named_where_there_is_none(arm):
    robot = resolve_robot(arm, None)
    j = robot.joint_names[2]
    named = 0
    for seed, seconds in RUNS:
        ident, tilt = _named(robot, [Coulomb(j, "motor", 0.5, 0.4)], seed, seconds)
        named += tilt is not None
    assert named == 0
