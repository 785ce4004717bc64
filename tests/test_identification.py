"""Hidden-effect tests: every candidate kind, on a PFVA 3R arm and a 6-joint PFVA arm (UR5).

For each case the generator hides one effect; the baseline residual must fail the whiteness
test, the hidden effect must be ranked first at the right joint and input, its parameters must
come back within 10 %, the ladder must end within 1.2x the noise floor (the held-out RMS of the
true model through the same pipeline) and add nothing else.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pfva_dyn.diagnose import Identifier, compare, generate, load_model, prepare
from pfva_dyn.model import arm3r, example_robot
from pfva_dyn.model import effects as fx
from pfva_dyn.model.effects import InertialDelta, Offset, Payload, RatioError

R3 = arm3r.robot(case=3)

# (name, hidden effects, expected key, {param: true value}, generator options)
CASES_3R = [
    ("viscous", [fx.Viscous("joint2", "fa", 0.5)], "viscous@joint2.fa", {"b": 0.5}, {}),
    ("coulomb", [fx.Coulomb("joint2", "fa", 0.8, 0.6)], "coulomb@joint2.fa",
     {"fc_pos": 0.8, "fc_neg": 0.6}, {}),
    ("coulomb_va", [fx.Coulomb("joint1", "va", 0.05, 0.04)], "coulomb@joint1.va",
     {"fc_pos": 0.05, "fc_neg": 0.04}, {}),
    ("offset", [Offset("joint2", "fa", 0.5)], "offset@joint2.fa", {"c": 0.5}, {}),
    ("stribeck", [fx.Stribeck("joint2", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15)],
     "stribeck@joint2.fa", {"fs_pos": 1.5, "fc_pos": 0.6, "fs_neg": 1.5, "fc_neg": 0.6,
                            "vs": 0.15}, {}),
    ("position_ripple", [fx.PositionRipple("joint3", "fa", (1, 2), (0.4, 0.2), (0.1, -0.2))],
     "position_ripple@joint3.fa", {"a_1": 0.4, "a_2": 0.2, "b_1": 0.1, "b_2": -0.2},
     {"trajectory_options": {"joint_speed": 1.5}}),
    ("coupled_viscous", [fx.CoupledViscous("joint2", b_k=0.5, g_kv=0.3, g_kf=1.0)],
     "coupled_viscous@joint2", {"B_vv": 0.045, "B_vf": 0.15, "B_ff": 0.5}, {}),
    ("payload", [Payload("tool", 0.5)], "payload@joint3.joint", {"mass": 0.5}, {}),
    ("inertial", [InertialDelta("joint2", (1.0, 0.3, 0.05, 0, 0, 0, 0, 0, 0, 0.05))],
     "inertial@joint2.joint", {"pi_0": 1.0, "pi_1": 0.3, "pi_2": 0.05, "pi_9": 0.05}, {}),
    ("efficiency", [fx.Efficiency("joint2", "va", 0.8, 0.6)], "efficiency@joint2.va",
     {"eta_forward": 0.8, "eta_backdrive": 0.6}, {}),
    ("ratio", [RatioError("joint2", "fa", 1.03)], "ratio@joint2.fa", {"factor": 1.03},
     {"output_encoder": True}),
]

UR5_CASES = [
    ("viscous", [fx.Viscous("elbow_joint", "fa", 0.5)], "viscous@elbow_joint.fa", {"b": 0.5}),
    ("coulomb", [fx.Coulomb("shoulder_lift_joint", "fa", 1.0, 0.7)],
     "coulomb@shoulder_lift_joint.fa", {"fc_pos": 1.0, "fc_neg": 0.7}),
    ("offset", [Offset("wrist_1_joint", "fa", 0.3)], "offset@wrist_1_joint.fa", {"c": 0.3}),
    ("stribeck", [fx.Stribeck("elbow_joint", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15)],
     "stribeck@elbow_joint.fa", {"fs_pos": 1.5, "fc_pos": 0.6, "vs": 0.15}),
    ("position_ripple", [fx.PositionRipple("shoulder_pan_joint", "fa", (1, 2), (0.3, 0.2),
                                           (0.1, -0.2))],
     "position_ripple@shoulder_pan_joint.fa", {"a_1": 0.3, "a_2": 0.2, "b_1": 0.1, "b_2": -0.2}),
    ("coupled_viscous", [fx.CoupledViscous("elbow_joint", b_k=0.5, g_kv=0.3, g_kf=1.0)],
     "coupled_viscous@elbow_joint", {"B_vv": 0.045, "B_vf": 0.15, "B_ff": 0.5}),
    ("payload", [Payload("tool0", 0.8)], "payload@wrist_3_joint.joint", {"mass": 0.8}),
    ("inertial", [InertialDelta("elbow_joint", (0.8, 0.2, 0.0, 0.0, 0, 0, 0, 0, 0, 0.05))],
     "inertial@elbow_joint.joint", {"pi_0": 0.8}),
    ("efficiency", [fx.Efficiency("shoulder_lift_joint", "va", 0.8, 0.6)],
     "efficiency@shoulder_lift_joint.va", {"eta_forward": 0.8, "eta_backdrive": 0.6}),
    ("ratio", [RatioError("elbow_joint", "fa", 1.03)], "ratio@elbow_joint.fa", {"factor": 1.03}),
]


def _check(robot, hidden, key, truth_params, **gen):
    meas, truth = generate(robot, hidden, duration=20.0, dt=2e-3, seed=1, **gen)
    run = prepare(meas, robot)
    floor = compare(run, truth.model.predict(run))["held_out"]["rms_total"]
    ident = Identifier(robot).fit(run)
    # issue 13: an offset leaves a white but biased residual; the verdict sees both
    assert not ident.diagnostics_["verdict"]["done"], ident.diagnostics_["verdict"]["text"]
    assert ident.baseline_["held_out"]["rms_total"] > 1.05 * floor
    top = ident.ranking_[0]
    assert top["key"] == key, [d["key"] for d in ident.ranking_[:4]]
    for name, v in truth_params.items():
        got = top["params"][name]["value"]
        assert abs(got - v) <= 0.1 * abs(v), (name, got, v)
    rungs = ident.ladder()
    added = [g["added"] for g in rungs[1:]]
    assert added == [key], added
    assert rungs[-1]["rms_total_heldout"] <= 1.2 * floor
    return ident, run, truth


@pytest.mark.parametrize("name,hidden,key,params,gen", CASES_3R, ids=[c[0] for c in CASES_3R])
def test_hidden_effect_3r(name, hidden, key, params, gen):
    _check(R3, hidden, key, params, **gen)


@pytest.fixture(scope="module")
def ur5():
    return example_robot("ur5")


@pytest.mark.parametrize("name,hidden,key,params", UR5_CASES, ids=[c[0] for c in UR5_CASES])
def test_hidden_effect_ur5(ur5, name, hidden, key, params):
    gen = {"trajectory_options": {"joint_speed": 2.5}} if name == "position_ripple" else {}
    if name == "ratio":
        gen = {"output_encoder": True}
    _check(ur5, hidden, key, params, **gen)


def test_a_rich_group_that_won_a_rung_with_a_second_effect_is_replaced(ur5):
    """A payload and an offset hidden together on the UR5: the links' inertial group wins
    the first rung, because it also absorbs part of the offset; once the offset is added it is
    no longer significantly better than the payload nested in it, which replaces it in its
    rung. The ladder ends with the two true effects and their values."""
    hidden = [Payload("tool0", 0.8), Offset("wrist_1_joint", "fa", 0.3)]
    meas, truth = generate(ur5, hidden, duration=20.0, dt=2e-3, seed=1)
    run = prepare(meas, ur5)
    ident = Identifier(ur5).fit(run)
    assert ident.ranking_[0]["key"] == "inertial@all"   # greedy: the rich group first
    rungs = ident.ladder()
    assert [g["added"] for g in rungs[1:]] == ["payload@wrist_3_joint.joint",
                                              "offset@wrist_1_joint.fa"]
    assert rungs[1]["replaces"] == "inertial@all" and "replaces" not in rungs[2]
    fe = {f["key"]: f["params"] for f in ident.fitted_effects()}
    assert abs(fe["payload@wrist_3_joint.joint"]["mass"]["value"] - 0.8) < 0.01
    assert abs(fe["offset@wrist_1_joint.fa"]["c"]["value"] - 0.3) < 0.003
    floor = compare(run, truth.model.predict(run))["held_out"]["rms_total"]
    assert rungs[-1]["rms_total_heldout"] <= 1.2 * floor
    assert ident.verdict_ == "nothing systematic is left"
    # the rung is recomputed: the fit of the payload alone, not of the group it replaced
    alone = ident._solve(["payload@wrist_3_joint.joint"])
    assert rungs[1]["rms_total_heldout"] == pytest.approx(alone.rms_held, rel=1e-12)
    assert rungs[1]["rms_total_heldout"] > 10 * rungs[2]["rms_total_heldout"]


def test_a_coulomb_switch_is_placed_on_the_residual_it_is_fitted_to(ur5):
    """A payload and a Coulomb friction hidden together on the UR5, the friction on an input
    the payload loads. A switch sample near a reversal is placed by the torque residual (the
    velocity leaves it ambiguous); placed on the baseline's residual, which the payload
    dominates, one wrong sample costs tens of noise stds. Whichever is added first, the
    switch follows the residual the other leaves, and the fit ends at the floor."""
    hidden = [Payload("tool0", 0.8), fx.Coulomb("elbow_joint", "fa", 1.0, 0.7)]
    meas, truth = generate(ur5, hidden, duration=20.0, dt=2e-3, seed=1)
    run = prepare(meas, ur5)
    k = run.channels.index("elbow_joint.fa.tau")
    ident = Identifier(ur5).fit(run)
    rungs = ident.ladder()
    assert [g["added"] for g in rungs[1:]] == ["payload@wrist_3_joint.joint",
                                              "coulomb@elbow_joint.fa"]
    assert ident.verdict_ == "nothing systematic is left"
    for order in (("coulomb", "payload"), ("payload", "coulomb")):
        ident = Identifier(ur5).fit(run)
        for kind in order:
            if kind == "coulomb":
                ident.add("coulomb", "elbow_joint", "fa")
            else:
                ident.add("payload", "wrist_3_joint", "joint")
        r = ident.residual()[:, k]
        assert np.sqrt(np.mean(r**2)) < 1.2 * ident._fl[k], order   # 2.8x before
        fe = {f["key"]: f["params"] for f in ident.fitted_effects()}
        assert abs(fe["coulomb@elbow_joint.fa"]["fc_pos"]["value"] - 1.0) < 0.01
        assert abs(fe["payload@wrist_3_joint.joint"]["mass"]["value"] - 0.8) < 0.01


def test_add_one_call_save_load_roundtrip(tmp_path):
    """A user adds an effect by hand, re-identifies, saves and reloads the improved model."""
    hidden = [fx.Coulomb("joint2", "fa", 0.8, 0.6), Offset("joint1", "fa", 0.4)]
    meas, truth = generate(R3, hidden, duration=20.0, dt=2e-3, seed=3)
    run = prepare(meas, R3)
    ident = Identifier(R3).fit(run)
    base = ident.rungs_[0]["rms_total_heldout"]
    ident.add("coulomb", "joint2", "fa")
    assert ident.rungs_[-1]["rms_total_heldout"] < 0.8 * base
    ident.add("offset", "joint1", "fa")
    fe = {f["key"]: f["params"] for f in ident.fitted_effects()}
    assert abs(fe["offset@joint1.fa"]["c"]["value"] - 0.4) < 0.04
    assert abs(fe["coulomb@joint2.fa"]["fc_pos"]["value"] - 0.8) < 0.08
    path = ident.save(tmp_path / "fitted.toml")
    text = path.read_text()
    assert 'kind = "coulomb"' in text and 'kind = "offset"' in text
    model = load_model(path, R3)
    lin = ident.predict()
    exported = run.on_grid(model.predict(run))
    assert np.sqrt(np.mean((lin - exported) ** 2)) < 1e-6 * (1 + np.abs(lin).max())
    with pytest.raises(KeyError, match="no candidate"):
        ident.add("coulomb", "joint9", "fa")


def test_consistent_link_parameters():
    """Exported link parameters are physically consistent (positive definite pseudo-inertia)
    and, where a consistent set predicts the same torques, reach it."""
    from pfva_dyn.diagnose.library import export as I

    rng = np.random.default_rng(0)
    n = 3
    ref = np.concatenate([[2.0, 0.2, 0.0, 0.0, 0.05, 0.0, 0.08, 0.0, 0.0, 0.1]] * n)
    # the search's minimum against the Lagrange dual bound (weak duality: no consistent
    # set has a lower objective than the dual value at any PSD multipliers)
    A = rng.normal(size=(40, 10 * n))
    H = A.T @ A / 40
    H = H / (np.trace(H) / H.shape[0])
    pi = ref + rng.normal(size=10 * n) * 0.3
    assert np.linalg.eigvalsh(I._pseudo_inertia(pi.reshape(n, 10)))[:, 0].min() < 0
    eps = np.full(n, 1e-6)
    p0 = I._raise_eigenvalues(ref.reshape(n, 10), 10 * eps)[0].reshape(-1)
    tie = 1e-2
    out, sol = I._barrier(pi, H, ref, tie, eps, p0)
    Lam = sol["multipliers"]
    assert np.linalg.eigvalsh(Lam)[:, 0].min() >= 0
    f = (out - pi) @ H @ (out - pi) + tie * (out - ref) @ (out - ref)
    low = I.dual_bound(pi, H, ref, tie, eps, Lam)
    assert low <= f <= low + 1e-8 * f
    assert np.linalg.eigvalsh(I._pseudo_inertia(out.reshape(n, 10)))[:, 0].min() >= 1e-6 * 0.999
    # a tiny change of the fit, searched from another start, moves the result as little
    # (a unique minimum: the saved links do not depend on the search's path)
    p1 = I._raise_eigenvalues(ref.reshape(n, 10) * 1.5, 1e3 * eps)[0].reshape(-1)
    out2, _ = I._barrier(pi + 1e-9 * rng.normal(size=pi.size), H, ref, tie, eps, p1)
    assert np.abs(out2 - out).max() < 1e-5 * np.abs(out).max()
    # a consistent fit is returned unchanged
    same, info = I.consistent_link_parameters(ref, H, reference=ref)
    assert not info["moved"] and np.array_equal(same, ref)
    # H sees only 12 directions; move the fit along unseen ones until link 1 is inconsistent
    A = rng.normal(size=(12, 10 * n))
    H = A.T @ A / 12
    null = np.linalg.svd(A)[2][12:].T
    z = np.linalg.lstsq(null[:10], -np.array([3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]), rcond=None)[0]
    bad = ref + null @ z                          # mass of link 1 now negative, same torques
    assert bad[0] < 0
    assert np.linalg.eigvalsh(I._pseudo_inertia(bad[:10])).min() < 0
    out, info = I.consistent_link_parameters(bad, H, reference=ref, tie=1e-8)
    assert info["consistent"]
    assert np.all(np.linalg.eigvalsh(I._pseudo_inertia(out.reshape(n, 10))) > 0)
    assert info["torque_change_rms"] < 1e-3 * np.sqrt(bad @ H @ bad)


def test_consistent_link_parameters_reach_the_minimum_on_random_problems():
    """Random arms of 1–7 links, Gram matrices of 3 to 10 n rows (most directions unseen),
    fits moved off their links by up to three times their size, one massless reference link
    in a few: the export is always consistent and its objective within 2e-5 (relative) of
    the dual bound, a lower bound on any consistent links' objective (weak duality; the bound
    is computed from the barrier's multipliers, (1/t) Z⁻¹, whose precision limits it: 5e-6 at
    worst here; the log-Cholesky L-BFGS the export used before stopped up to 1.7 × above the
    minimum on the Panda runs' exports)."""
    from pfva_dyn.diagnose.library import export as I

    for seed in range(25):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(1, 8))
        ref = []
        for _ in range(n):
            m, c = rng.uniform(0.1, 5.0), rng.normal(size=3) * 0.1
            A = rng.normal(size=(3, 3))
            Io = A @ A.T * 0.01 + 1e-3 * np.eye(3) + m * (c @ c * np.eye(3) - np.outer(c, c))
            ref += [m, *(m * c), Io[0, 0], Io[0, 1], Io[1, 1], Io[0, 2], Io[1, 2], Io[2, 2]]
        ref = np.array(ref)
        if seed % 5 == 0 and n > 1:
            ref[:10] = 0.0
        k = int(rng.integers(3, 10 * n))
        Y = rng.normal(size=(k, 10 * n)) * rng.uniform(0.01, 10.0, size=10 * n)
        pi = ref + rng.normal(size=10 * n) * rng.uniform(0.01, 3.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out, info = I.consistent_link_parameters(pi, Y.T @ Y / k, reference=ref)
        if not info["moved"]:
            continue
        assert info["consistent"], seed
        assert np.linalg.eigvalsh(I._pseudo_inertia(out.reshape(n, 10)))[:, 0].min() > 0
        f, low = info["objective"], info["dual_bound"]
        assert low - 1e-12 <= f <= low + 2e-5 * max(f, 1e-12), (seed, f, low)


def test_nearest_consistent_link_parameters():
    """A URDF's degenerate or indefinite links are replaced by the nearest consistent ones
    (Frobenius norm of the pseudo-inertia), consistent links are left alone."""
    from pfva_dyn.diagnose.library import export as I

    rng = np.random.default_rng(1)
    ok = np.array([2.0, 0.2, 0.0, 0.0, 0.05, 0.0, 0.08, 0.0, 0.0, 0.1])
    point = np.array([1.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0, 0.04])   # a point mass
    skew = ok + np.array([0, 0, 0, 0, 0.2, 0, 0, 0, 0, 0])    # Ixx above Iyy + Izz
    p = np.concatenate([ok, point, skew])
    lam = np.linalg.eigvalsh(I._pseudo_inertia(p.reshape(3, 10)))
    assert lam[0, 0] > 0 and abs(lam[1, 0]) < 1e-12 and lam[2, 0] < 0
    out, moved = I.nearest_consistent(p)
    assert moved.tolist() == [False, True, True]
    assert np.array_equal(out[:10], ok)
    J = I._pseudo_inertia(out.reshape(3, 10))
    lo = np.linalg.eigvalsh(J)
    assert np.all(lo[:, 0] >= 0.999 * I.MARGIN * lo[:, -1])
    # nearest: no consistent pseudo-inertia (eigenvalues >= the floor) nearby is closer
    J0 = I._pseudo_inertia(p.reshape(3, 10))
    for k in (1, 2):
        best = np.linalg.norm(J[k] - J0[k])
        for _ in range(300):
            S = rng.normal(size=(4, 4)) * 0.05
            C = J[k] + (S + S.T) / 2
            w = np.linalg.eigvalsh(C)
            if w[0] >= I.MARGIN * w[-1]:
                assert np.linalg.norm(C - J0[k]) >= best * (1 - 1e-9)


def test_export_from_a_shipped_urdf_with_degenerate_links_warns_not_refuses():
    """TIAGo as shipped: the arm_1 link's pseudo-inertia is singular; an export that must move
    the links ties to the nearest consistent reference, with a warning naming the joint."""
    import warnings as W

    import pinocchio as pin  # noqa: F401  (the model's inertias)

    from pfva_dyn.diagnose.library import export as I
    from pfva_dyn.model import (
        Gear,
        InputSpec,
        example_robot_data_dir,
        load_urdf,
        urdf_joints,
    )

    tiago = example_robot_data_dir() / "robots/tiago_description/robots/tiago.urdf"
    moving = [f"arm_{i}_joint" for i in range(1, 8)]
    lock = {j[0]: None for j in urdf_joints(tiago) if j[0] not in moving}
    with W.catch_warnings():
        W.simplefilter("ignore")
        rob = load_urdf(tiago, locked_joints=lock, check_meshes=False,
                        default=Gear(1.0, InputSpec(inertia=0.0)))
    m = rob.model
    names = [m.names[i] for i in range(1, m.njoints)]
    ref = np.concatenate([m.inertias[i].toDynamicParameters() for i in range(1, m.njoints)])
    lam = np.linalg.eigvalsh(I._pseudo_inertia(ref.reshape(-1, 10)))[:, 0]
    assert names[0] == "arm_1_joint" and lam[0] < 1e-6 * lam[1:].min()
    rng = np.random.default_rng(2)
    A = rng.normal(size=(30, ref.size))
    H = A.T @ A / 30
    fit = ref.copy()
    fit[10 * 3] = -0.5                           # a negative mass on arm_4's link
    with pytest.warns(UserWarning, match=r"link parameters of joint arm_1_joint \(smallest "
                      r"pseudo-inertia eigenvalue .*\) are degenerate or not physically"):
        out, info = I.consistent_link_parameters(fit, H, reference=ref, names=names)
    assert info["consistent"] and info["reference_projected"] == ["arm_1_joint"]
    assert np.linalg.eigvalsh(I._pseudo_inertia(out.reshape(-1, 10)))[:, 0].min() > 0


def test_saved_model_loads_through_the_general_spec_reader(tmp_path):
    """A fitted model saved as a TOML spec (with offset, payload, efficiency entries) loads with
    load_urdf like any transmission spec, and its inverse dynamics equal the fitted model's."""
    from pfva_dyn import dynamics as D
    from pfva_dyn.model import load_urdf

    hidden = [fx.Coulomb("joint2", "fa", 0.8, 0.6), Offset("joint1", "fa", 0.4),
              Payload("tool", 0.5), fx.Efficiency("joint2", "va", 0.8, 0.6)]
    meas, _ = generate(R3, hidden, duration=20.0, dt=2e-3, seed=3)
    run = prepare(meas, R3)
    ident = Identifier(R3).fit(run)
    for kind, joint, inp in (("coulomb", "joint2", "fa"), ("offset", "joint1", "fa"),
                             ("payload", "joint3", "joint"), ("efficiency", "joint2", "va")):
        ident.add(kind, joint, inp)
    path = ident.save(tmp_path / "fitted.toml")
    rob = load_urdf(arm3r.urdf_path(), path, gravity=arm3r.GRAVITY, tool_frame="tool")
    kinds = sorted(e.kind for e in rob.effects)
    assert kinds == ["coulomb", "efficiency", "offset"]
    ref = ident.model_.predict_inputs(run.phi, run.dphi, run.ddphi)
    got = D.inverse_dynamics(rob, run.phi, run.dphi, run.ddphi)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    # the payload went into the link model
    m0 = sum(i.mass for i in R3.model.inertias)
    assert sum(i.mass for i in rob.model.inertias) == pytest.approx(
        m0 + ident.model_.links[0].mass)
