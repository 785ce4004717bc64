"""Physics enforced in the fit, not only checked after it (issue 29,
``pfva_dyn.diagnose.selection.bounds``).

Every fit of the diagnosis is a least squares under the physical bounds of its groups (an
active set: a parameter beyond its bound held at it, the others refitted). Checked:

* the active set is the bounded least squares: on random problems its solution matches
  :func:`scipy.optimize.lsq_linear` with the same bounds (an independent solver) wherever
  the active set is the optimum's, and its residual is never below the unconstrained one;
* runs whose unconstrained fit is unphysical (torques from currents with a gain error, which
  makes an efficiency above 1 attractive; a run without payload, whose payload candidates fit
  noise): the saved model, read back with ``load_model``, has no efficiency above 1, no
  negative friction, no payload of negative mass or with its centre of mass beyond its
  link's reach; the ranking says why a candidate is held or refused;
* the reach of a link from its kinematic tree.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Habits, Identifier, generate, load_model, prepare
from pfva_dyn.diagnose.selection.bounds import REACH_MARGIN, link_reach, violations
from pfva_dyn.model import effects as fx


@pytest.fixture(scope="module")
def ur5():
    return resolve_robot("ur5", None)


def test_the_reach_of_a_link_is_its_farthest_child_plus_the_margin(ur5):
    model = ur5.model
    fr = model.frames[model.getFrameId("tool0")]
    p0 = np.asarray(fr.placement.translation)
    far = max(np.linalg.norm(np.asarray(f.placement.translation) - p0)
              for f in model.frames if f.parentJoint == fr.parentJoint)
    far = max(far, float(np.linalg.norm(p0)))   # the joint's own origin
    assert link_reach(model, "tool0") == pytest.approx(far + REACH_MARGIN)
    assert REACH_MARGIN < link_reach(model, "tool0") < 1.0


def test_the_violations_of_each_kind():
    class C:
        def __init__(self, kind, names, extra=None):
            self.kind, self.param_names, self.key = kind, names, f"{kind}@j"
            self.extra, self.structural = extra or {}, False

    fix, why = violations(C("coulomb", ["fc_pos", "fc_neg"]), np.array([0.3, -0.01]))
    assert fix.tolist() == [False, True] and "fc_neg" in why[0]
    fix, why = violations(C("efficiency", ["a", "b"]), np.array([-0.05, 0.02]))
    assert fix.tolist() == [True, True]
    assert "forward efficiency 1.053 > 1" in why[0] and "backdrive efficiency 1.02" in why[1]
    cv = C("coupled_viscous", ["vv", "vf", "ff"])
    assert violations(cv, np.array([1.0, 0.9, 1.0]))[0].tolist() == [False] * 3
    assert not violations(cv, np.array([1.0, 1.04, 1.0]))[0].any()   # within PSD_TOLERANCE
    assert violations(cv, np.array([1.0, 1.3, 1.0]))[0].tolist() == [False, True, False]
    pay = C("payload", ["mass", "mx", "my", "mz"])
    assert violations(pay, np.array([-6.5e-6, 0, 0, 0]), 0.4)[0].all()
    assert violations(pay, np.array([1.0, 0.5, 0.0, 0.0]), 0.4)[0].all()   # 0.5 m > 0.4
    assert not violations(pay, np.array([1.0, 0.1, 0.0, 0.0]), 0.4)[0].any()
    # a torque reading's gain within [0.5, 2]: the Panda's joint 7 at 10 Hz fitted 2.69
    g = C("torque_gain", ["gain_minus_1"])
    fix, why = violations(g, np.array([1.687]))
    assert fix.all() and "gain 2.687 outside [0.5, 2]" in why[0]
    assert not violations(g, np.array([0.073]))[0].any()
    assert violations(g, np.array([-0.6]))[0].all()
    # an input's inertia stays >= 0: the model's plus the change
    ii = C("input_inertia", ["J"], {"nominal": 0.1})
    assert violations(ii, np.array([-0.2]))[0].all()
    assert not violations(ii, np.array([-0.05]))[0].any()


@pytest.mark.parametrize("seed", range(6))
def test_the_active_set_is_the_bounded_least_squares(seed):
    """On a random nonnegative least squares the active set of the diagnosis (held at zero,
    refitted, until none is negative) reaches the bounded optimum of scipy's lsq_linear
    when that optimum's active set is where the unconstrained fit leaves the bounds (checked:
    it is, on these draws), and never fits better than the unconstrained fit."""
    from pfva_dyn.diagnose.selection.gram import GramSolver

    rng = np.random.default_rng(seed)
    X = rng.normal(size=(200, 4))
    y = X @ np.array([1.0, -0.3, 0.5, -0.05]) + 0.1 * rng.normal(size=200)

    class Cand:
        kind, param_names, key, extra, structural, width = (
            "viscous", ["a", "b", "c", "d"], "v@j", {}, False, 4)

    g = GramSolver()
    g.candidates_ = {"v@j": Cand()}
    g.cond_limit = 1e8
    A, b = X.T @ X, X.T @ y
    th0 = np.linalg.solve(A, b)
    theta, _, fixed, why = g._active_set(["v@j"], A, b, th0, {})
    ref = lsq_linear(X, y, bounds=(0, np.inf)).x
    assert (theta >= 0).all() and fixed[1] and why
    np.testing.assert_allclose(theta, ref, atol=1e-8)
    assert np.sum((y - X @ theta) ** 2) >= np.sum((y - X @ th0) ** 2)


def _saved_is_physical(path, robot):
    spec = load_model(path, robot)
    for e in spec.efficiencies:
        assert 0 < e.eta_forward <= 1 and 0 < e.eta_backdrive <= 1, e
    for e in spec.robot.effects:
        for name in ("b", "fc_pos", "fc_neg", "fs_pos", "fs_neg", "b_neg"):
            if hasattr(e, name):
                assert getattr(e, name) >= 0, e
    for e in spec.links:
        if e.kind == "payload":
            assert e.mass >= 0, e
            assert np.linalg.norm(e.com) <= link_reach(robot.model, e.frame), e
    return spec


def test_a_gain_error_does_not_make_an_efficiency_above_one(ur5, tmp_path):
    """Torques from currents with the torque constant 15 % high (logged = true / 1.15): an
    efficiency above 1 fits them; the bounded fit holds it at 1, says so, and the saved
    model has none above 1."""
    held = 0
    for seed in (1, 2):
        meas, _ = generate(ur5, [fx.Coulomb("shoulder_lift_joint", "motor", 1.0, 0.7)],
                           duration=5.0, dt=2e-3, seed=seed, habits=Habits(gain_error=0.15))
        run = prepare(meas, ur5, cutoff_hz=10.0, held_out=0.3)
        ident = Identifier(ur5, kinds=("coulomb", "viscous", "efficiency", "offset")).fit(run)
        eff = [d for d in ident.ranking_ if d["kind"] == "efficiency"]
        held += sum(bool(d["at_bounds"]) for d in eff)
        for d in eff:
            p = d["params"]
            assert p["eta_forward"]["value"] <= 1 and p["eta_backdrive"]["value"] <= 1, d
            if d["at_bounds"]:
                assert any("efficiency" in w and "> 1" in w for w in d["at_bounds"])
        ident.ladder(6)
        _saved_is_physical(ident.save(tmp_path / f"gain{seed}.toml"), ur5)
    assert held >= 3   # the bound acted on several joints' efficiencies


def test_a_payload_fitted_to_noise_is_never_a_negative_mass(ur5, tmp_path):
    """A run without a payload: the payload candidates fit noise (a mass of either sign, a
    centre of mass anywhere); a negative or far one is refused with the reason, a saved model
    holds none."""
    refused = 0
    for seed in (1, 2, 3):
        meas, _ = generate(ur5, [fx.Coulomb("shoulder_lift_joint", "motor", 1.0, 0.7)],
                           duration=5.0, dt=2e-3, seed=seed)
        run = prepare(meas, ur5, cutoff_hz=10.0, held_out=0.3)
        ident = Identifier(ur5, kinds=("coulomb", "payload")).fit(run)
        for d in ident.ranking_:
            if d["kind"] != "payload":
                continue
            if d["physical"]:
                m = d["params"]["mass"]["value"]
                com = np.array([d["params"][f"com_{a}"]["value"] for a in "xyz"])
                assert m > 0
                assert np.linalg.norm(com) <= link_reach(ur5.model, "tool0") + 1e-9
            else:
                refused += 1
                assert "fits only unphysically" in d["unphysical"]
                assert "mass" in d["unphysical"] or "centre of mass" in d["unphysical"]
        ident.add("payload", "wrist_3_joint", "joint")   # by hand: still held physical
        _saved_is_physical(ident.save(tmp_path / f"pay{seed}.toml"), ur5)
    assert refused >= 1
