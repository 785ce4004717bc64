"""Tests for pfva_dyn.model.effects."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from pfva_dyn.model.effects import (
    EFFECT_KINDS,
    PROTOTYPE_FA_FRICTION,
    ContinuousStribeck,
    Coulomb,
    CoupledViscous,
    Effect,
    Efficiency,
    PositionRipple,
    Stribeck,
    Viscous,
    column,
    effect_from_dict,
    total_torque,
)

NAMES = ("j1.va", "j1.fa", "j2.motor")
M = len(NAMES)

# Velocities that include 0, tiny values and values around the Stribeck scales.
_vel = st.one_of(
    st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, 1e-12, -1e-12, 0.006, -0.006, 1.5708, -1.0472]),
)
_ang = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)


def states(max_t: int = 8):
    """(q, dq) pairs of shape (T, M)."""
    return st.integers(1, max_t).flatmap(
        lambda t: st.tuples(
            hnp.arrays(float, (t, M), elements=_ang),
            hnp.arrays(float, (t, M), elements=_vel),
        )
    )


DISSIPATIVE = [
    Viscous("j1", "fa", b=0.3),
    Coulomb("j1", "va", fc_pos=0.7, fc_neg=0.2),
    Stribeck.prototype_fa("j1"),
    Stribeck("j2", "motor", fs_pos=0.3, fc_pos=0.9, vs_pos=0.1, delta=1.0),  # fs < fc allowed
    ContinuousStribeck("j1", "fa"),
    CoupledViscous("j1", b_k=2.0, g_kv=0.5, g_kf=-1.5),
    CoupledViscous.from_matrix("j1", [[2.0, -1.0], [-1.0, 0.5]]),
]

LINEAR = DISSIPATIVE + [
    PositionRipple("j1", "fa", harmonics=(1, 2), a=(0.05, -0.02), b=(0.01, 0.03)),
]

ALL = LINEAR + [Efficiency("j2", "motor", eta_forward=0.9, eta_backdrive=0.6)]


def _id(e: Effect) -> str:
    return f"{e.kind}-{e.joint}-{e.input}"


# ---------------------------------------------------------------------------------------------
# energy
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("effect", DISSIPATIVE, ids=_id)
@pytest.mark.parametrize("smooth", [None, 1e-3, 0.5])
@settings(max_examples=40, deadline=None)
@given(state=states())
def test_dissipative_effects_never_create_power(effect, smooth, state):
    assert effect.dissipative
    q, dq = state
    tau = effect.torque(q, dq, NAMES, smooth=smooth)
    power = np.sum(tau * dq, axis=1)
    assert np.all(power >= -1e-12)


@settings(max_examples=60, deadline=None)
@given(
    levels=st.lists(st.floats(0.0, 5.0), min_size=4, max_size=4),
    vs=st.lists(st.floats(1e-3, 10.0), min_size=2, max_size=2),
    visc=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2),
    delta=st.floats(0.2, 4.0),
    smooth=st.one_of(st.none(), st.floats(1e-4, 1.0)),
    state=states(),
)
def test_random_stribeck_and_coulomb_are_dissipative(levels, vs, visc, delta, smooth, state):
    q, dq = state
    s = Stribeck(
        "j1", "fa", fs_pos=levels[0], fc_pos=levels[1], vs_pos=vs[0], b=visc[0],
        fs_neg=levels[2], fc_neg=levels[3], vs_neg=vs[1], b_neg=visc[1], delta=delta,
    )  # fmt: skip
    c = Coulomb("j1", "va", fc_pos=levels[0], fc_neg=levels[2])
    for e in (s, c):
        tau = e.torque(q, dq, NAMES, smooth=smooth)
        assert np.all(tau * dq >= -1e-12)


def test_ripple_is_not_dissipative_and_does_no_work_per_revolution():
    r = PositionRipple("j1", "fa", harmonics=(1, 2), a=(0.05, -0.02), b=(0.01, 0.03))
    assert r.dissipative is False
    n = 4096
    phi = 0.3 + np.linspace(0.0, 2 * np.pi, n, endpoint=False)  # uniform, one revolution
    q = np.zeros((n, M))
    q[:, 1] = phi
    dq = np.zeros((n, M))
    dq[:, 1] = 2.0
    tau = r.torque(q, dq, NAMES)
    work = np.sum(tau[:, 1]) * (2 * np.pi / n)  # exact for trig polynomials on a uniform grid
    assert abs(work) < 1e-12
    assert np.max(np.abs(tau[:, 1])) > 0.04  # ...while the ripple itself is not small
    assert np.any(tau[:, 1] * dq[:, 1] < 0.0)  # and it can return energy
    # hand value: phi = pi/4
    t = r.torque([0.0, np.pi / 4, 0.0], [0.0, 1.0, 0.0], NAMES)
    expected = 0.05 * math.sin(np.pi / 4) + 0.01 * math.cos(np.pi / 4) - 0.02 * 1.0 + 0.0
    assert t[1] == pytest.approx(expected, abs=1e-15)


# ---------------------------------------------------------------------------------------------
# regressors and parameters
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("effect", LINEAR, ids=_id)
@pytest.mark.parametrize("smooth", [None, 0.05])
@settings(max_examples=30, deadline=None)
@given(state=states())
def test_regressor_times_params_equals_torque(effect, smooth, state):
    q, dq = state
    Y = effect.regressor(q, dq, NAMES, smooth=smooth)
    p = effect.get_params()
    assert Y.shape == q.shape + (len(effect.param_names),)
    assert p.shape == (len(effect.param_names),)
    np.testing.assert_allclose(
        Y @ p, effect.torque(q, dq, NAMES, smooth=smooth), rtol=1e-12, atol=1e-12
    )


@pytest.mark.parametrize("effect", LINEAR, ids=_id)
def test_scope_and_with_params(effect):
    rng = np.random.default_rng(0)
    q, dq = rng.normal(size=(5, M)), rng.normal(size=(5, M))
    tau = effect.torque(q, dq, NAMES)
    cols = effect.columns(NAMES)
    outside = [i for i in range(M) if i not in cols]
    assert np.all(tau[:, outside] == 0.0)
    assert np.all(effect.regressor(q, dq, NAMES)[:, outside, :] == 0.0)
    assert np.any(tau[:, cols] != 0.0)
    # with_params: new object, torque scales linearly, original untouched
    p = effect.get_params()
    doubled = effect.with_params(2.0 * p)
    assert doubled is not effect
    np.testing.assert_array_equal(effect.get_params(), p)
    np.testing.assert_allclose(doubled.torque(q, dq, NAMES), 2.0 * tau, rtol=1e-12, atol=1e-14)


def test_single_sample_shape():
    e = Viscous("j1", "fa", b=0.5)
    t = e.torque([0.0, 0.0, 0.0], [1.0, 2.0, 3.0], NAMES)
    assert t.shape == (M,)
    np.testing.assert_array_equal(t, [0.0, 1.0, 0.0])
    assert e.regressor([0.0] * 3, [1.0, 2.0, 3.0], NAMES).shape == (M, 1)
    assert total_torque([e], [0.0] * 3, [1.0, 2.0, 3.0], NAMES).shape == (M,)


def test_total_torque_sums_effects():
    rng = np.random.default_rng(1)
    q, dq = rng.normal(size=(6, M)), rng.normal(size=(6, M))
    expected = sum(e.torque(q, dq, NAMES, smooth=0.1) for e in LINEAR)
    np.testing.assert_allclose(total_torque(LINEAR, q, dq, NAMES, smooth=0.1), expected)
    np.testing.assert_array_equal(total_torque([], q, dq, NAMES), np.zeros((6, M)))
    with pytest.raises(TypeError, match="apply"):
        total_torque(ALL, q, dq, NAMES)


# ---------------------------------------------------------------------------------------------
# friction values
# ---------------------------------------------------------------------------------------------


def _one(e: Effect, v, smooth=None) -> np.ndarray:
    """Torque on j1.fa for velocities v (1-D)."""
    v = np.atleast_1d(np.asarray(v, dtype=float))
    dq = np.zeros((v.size, M))
    dq[:, 1] = v
    return e.torque(np.zeros_like(dq), dq, NAMES, smooth=smooth)[:, 1]


def test_continuous_stribeck_is_continuous_at_zero():
    e = ContinuousStribeck("j1", "fa")
    assert _one(e, 0.0)[0] == 0.0
    eps = np.array([1e-6, 1e-9, 1e-12])
    for side in (1.0, -1.0):
        t = _one(e, side * eps)
        assert np.all(np.abs(t) < 1e-2 * eps / 1e-6)  # slope bounded => |tau| = O(|v|)
        assert np.all(np.sign(t) == side)  # still opposing motion
    # Lipschitz: the slope at 0 is b + [n(sigma+tau_c) - sigma]/v_c
    slope = 0.05 + (10 * (0.6858 + 0.5) - 0.6858) / 0.006
    assert _one(e, 1e-9)[0] / 1e-9 == pytest.approx(slope, rel=1e-5)


def test_continuous_stribeck_hand_values():
    e = ContinuousStribeck("j1", "fa")  # b=0.05, tau_c=0.5, sigma=0.6858, n=10, v_c=0.006
    # v = v_c: 0.05*0.006 + 0.5 + 0.6858 e^-1 - 1.1858 e^-10
    v = np.array([0.006, 0.001, -0.003, 1.0, 0.0006])
    expected = [0.7525378855186629, 0.8565984770852023, -0.9081188688794083, 0.55,
                0.6843360599479646]  # fmt: skip
    np.testing.assert_allclose(_one(e, v), expected, rtol=1e-12)
    # smooth is ignored (already continuous)
    np.testing.assert_array_equal(_one(e, v, smooth=0.1), _one(e, v))


def test_continuous_stribeck_peak():
    e = ContinuousStribeck("j1", "fa")
    v = np.linspace(1e-6, 0.05, 200_001)
    t = _one(e, v)
    i = int(np.argmax(t))
    # b = 0 analytic peak location x* = ln(n(sigma+tau_c)/sigma)/(n-1), value 0.94968
    x_star = math.log(10 * 1.1858 / 0.6858) / 9
    assert v[i] == pytest.approx(x_star * 0.006, rel=1e-3)
    assert t[i] == pytest.approx(0.949777, abs=2e-6)
    assert 0.5 < t[i] < 0.6858 + 0.5  # between Coulomb and sigma + tau_c
    assert np.min(_one(e, -v)) == pytest.approx(-t[i], rel=1e-12)  # odd function
    e0 = ContinuousStribeck("j1", "fa", b=0.0)
    assert np.max(_one(e0, v)) == pytest.approx(0.9496815872, abs=1e-8)


def test_stribeck_prototype_values():
    e = Stribeck.prototype_fa("j1")
    assert e.input == "fa"
    assert (e.fs_pos, e.fs_neg, e.fc_pos, e.fc_neg) == (1.008, 0.9705, 0.4792, 0.5804)
    assert (e.b, e.b_neg, e.vs_pos, e.vs_neg) == (0.002, 0.0021, 1.5708, 1.0472)
    assert _one(e, 0.0)[0] == 0.0
    assert _one(e, 1e-9)[0] == pytest.approx(1.008, abs=1e-8)
    assert _one(e, -1e-9)[0] == pytest.approx(-0.9705, abs=1e-8)
    assert _one(e, 20.0)[0] == pytest.approx(0.4792 + 0.002 * 20.0, rel=1e-12)
    assert _one(e, -20.0)[0] == pytest.approx(-0.5804 - 0.0021 * 20.0, rel=1e-12)
    # at v = vs_pos: fc + (fs - fc)/e + b vs
    assert _one(e, 1.5708)[0] == pytest.approx(0.6768762484914587, rel=1e-12)
    # at v = -vs_neg: -(fc_neg + (fs_neg - fc_neg)/e + b_neg vs_neg)
    assert _one(e, -1.0472)[0] == pytest.approx(-0.7261088900009797, rel=1e-12)
    # smoothing: -> stiction level once |v| >> smooth (but << vs); 0 at 0
    assert _one(e, 1e-3, smooth=1e-5)[0] == pytest.approx(1.008, abs=1e-3)
    assert _one(e, 0.0, smooth=1e-5)[0] == 0.0
    assert Stribeck("j1", "fa", **PROTOTYPE_FA_FRICTION) == e


def test_coulomb_asymmetric_and_smoothing():
    e = Coulomb("j1", "fa", fc_pos=0.7, fc_neg=0.2)
    np.testing.assert_array_equal(_one(e, [2.0, -2.0, 0.0]), [0.7, -0.2, 0.0])
    np.testing.assert_allclose(_one(e, [1.0, -1.0], smooth=1e-3), [0.7, -0.2], rtol=1e-12)
    assert _one(e, 0.001, smooth=0.001)[0] == pytest.approx(0.7 * math.tanh(1.0))
    assert Coulomb("j1", "fa", fc_pos=0.4).fc_neg == 0.4


# ---------------------------------------------------------------------------------------------
# coupled viscous
# ---------------------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    b_k=st.floats(0.0, 10.0),
    g=st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)),
    state=states(),
)
def test_coupled_viscous_dense_formula(b_k, g, state):
    q, dq = state
    e = CoupledViscous("j1", b_k=b_k, g_kv=g[0], g_kf=g[1])
    B = b_k * np.array([[g[0] ** 2, g[0] * g[1]], [g[0] * g[1], g[1] ** 2]])
    tau = e.torque(q, dq, NAMES)
    np.testing.assert_allclose(tau[:, :2], dq[:, :2] @ B.T, rtol=1e-12, atol=1e-12)
    assert np.all(tau[:, 2] == 0.0)
    assert np.min(np.linalg.eigvalsh(e.damping_matrix)) >= -1e-12 * max(1.0, b_k)


def test_coupled_viscous_drag_and_zero_va_ratio():
    e = CoupledViscous("j1", b_k=2.0, g_kv=0.25, g_kf=0.8)
    assert e.input is None
    t = e.torque(np.zeros(M), [1.0, 0.0, 0.0], NAMES)  # VA moving, FA held
    assert t[1] == pytest.approx(2.0 * 0.25 * 0.8)  # the VA drags the FA
    e0 = CoupledViscous("j1", b_k=2.0, g_kv=0.0, g_kf=0.8)
    rng = np.random.default_rng(2)
    tau = e0.torque(rng.normal(size=(7, M)), rng.normal(size=(7, M)), NAMES)
    assert np.all(tau[:, 0] == 0.0)
    assert np.any(tau[:, 1] != 0.0)
    # from_matrix with the same rank-one matrix gives the same torques
    same = CoupledViscous.from_matrix("j1", e.damping_matrix)
    dq = rng.normal(size=(7, M))
    np.testing.assert_allclose(same.torque(dq, dq, NAMES), e.torque(dq, dq, NAMES), rtol=1e-12)
    assert same.param_names == ("B_vv", "B_vf", "B_ff")


def test_coupled_viscous_matrix_validation():
    with pytest.raises(ValueError, match="symmetric"):
        CoupledViscous.from_matrix("j1", [[1.0, 0.5], [0.2, 1.0]])
    with pytest.raises(ValueError, match=r"eigenvalue -1\.0"):
        CoupledViscous.from_matrix("j1", [[1.0, 2.0], [2.0, 1.0]])  # eigenvalues -1, 3
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        CoupledViscous.from_matrix("j1", np.eye(3))
    with pytest.raises(ValueError, match="not both"):
        CoupledViscous("j1", b_k=1.0, matrix=((1.0, 0.0), (0.0, 1.0)))
    with pytest.raises(KeyError, match=r"j2\.va.*available inputs"):
        CoupledViscous("j2", b_k=1.0, g_kv=1.0).torque(np.zeros(M), np.zeros(M), NAMES)


# ---------------------------------------------------------------------------------------------
# efficiency
# ---------------------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    eta=st.tuples(st.floats(0.01, 1.0), st.floats(0.01, 1.0)),
    data=hnp.arrays(float, (2, 16), elements=st.floats(-100.0, 100.0)),
)
def test_efficiency_never_creates_energy(eta, data):
    e = Efficiency("j1", "va", eta_forward=eta[0], eta_backdrive=eta[1])
    tau_tr, dq = data
    tau_m = e.apply(tau_tr, dq)
    assert np.all(tau_m * dq >= tau_tr * dq - 1e-9)
    np.testing.assert_allclose(e.loss(tau_tr, dq), tau_m - tau_tr)


def test_efficiency_values_and_zero_velocity_convention():
    e = Efficiency("j1", "va", eta_forward=0.8, eta_backdrive=0.5)
    tau = np.array([2.0, 2.0, -2.0, -2.0, 2.0, 0.0])
    dq = np.array([1.0, -1.0, -1.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(e.apply(tau, dq), [2.5, 1.0, -2.5, -1.0, 2.5, 0.0])
    np.testing.assert_allclose(e.loss(tau, dq), [0.5, -1.0, -0.5, 1.0, 0.5, 0.0])
    np.testing.assert_array_equal(e.driving(tau, dq), [True, False, True, False, True, True])
    with pytest.raises(TypeError, match=r"transmitted torque.*apply"):
        e.torque(np.zeros(M), np.zeros(M), NAMES)
    with pytest.raises(NotImplementedError, match="apply"):
        e.regressor(np.zeros(M), np.zeros(M), NAMES)
    with pytest.raises(ValueError, match="same shape"):
        e.apply(np.zeros(3), np.zeros(4))


# ---------------------------------------------------------------------------------------------
# serialisation
# ---------------------------------------------------------------------------------------------


def test_every_kind_is_covered():
    assert {e.kind for e in ALL} == set(EFFECT_KINDS)


@pytest.mark.parametrize("effect", ALL, ids=_id)
def test_round_trip(effect):
    d = effect.to_dict()
    assert d["kind"] == effect.kind and d["joint"] == effect.joint
    if effect.input is not None:
        assert d["input"] == effect.input
    tomli_w.dumps(d)  # TOML-serialisable (no None)
    back = effect_from_dict(json.loads(json.dumps(d)))
    assert type(back) is type(effect)
    assert back == effect
    assert back.to_dict() == d


def test_from_dict_errors():
    with pytest.raises(ValueError, match="unknown effect kind 'bogus'"):
        effect_from_dict({"kind": "bogus", "joint": "j1"})
    with pytest.raises(ValueError, match="unknown effect kind None"):
        effect_from_dict({"joint": "j1"})
    with pytest.raises(ValueError, match=r"unknown keys \['bb'\]"):
        effect_from_dict({"kind": "viscous", "joint": "j1", "input": "fa", "bb": 1.0})
    with pytest.raises(ValueError, match=r"Viscous\.b.*-1\.0"):
        effect_from_dict({"kind": "viscous", "joint": "j1", "input": "fa", "b": -1.0})


# ---------------------------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "factory, pattern",
    [
        (lambda: Viscous("j1", "fa", b=-0.1), r"Viscous\.b must be .*>= 0.*-0\.1"),
        (lambda: Coulomb("j1", "fa", fc_pos=-1.0), r"Coulomb\.fc_pos .*-1\.0"),
        (lambda: Coulomb("j1", "fa", fc_pos=1.0, fc_neg=-0.5), r"Coulomb\.fc_neg .*-0\.5"),
        (lambda: Stribeck("j1", "fa", 1.0, 0.5, vs_pos=0.0), r"Stribeck\.vs_pos .*> 0.*0\.0"),
        (lambda: Stribeck("j1", "fa", 1.0, 0.5, 1.0, vs_neg=-1.0472), r"vs_neg .*-1\.0472"),
        (lambda: Stribeck("j1", "fa", 1.0, 0.5, 1.0, b=float("nan")), r"Stribeck\.b .*nan"),
        (lambda: Stribeck("j1", "fa", 1.0, 0.5, 1.0, delta=-2), r"Stribeck\.delta .*-2"),
        (lambda: ContinuousStribeck("j1", "fa", v_c=-0.006), r"v_c .*-0\.006"),
        (lambda: ContinuousStribeck("j1", "fa", n=0.5), r"ContinuousStribeck\.n .*0\.5"),
        (lambda: ContinuousStribeck("j1", "fa", sigma=-1), r"sigma .*-1"),
        (lambda: PositionRipple("j1", "fa", harmonics=(1, 1.5)), r"harmonics .*1\.5"),
        (lambda: PositionRipple("j1", "fa", harmonics=(1, 2), a=(1.0,)), r"a must have one"),
        (lambda: CoupledViscous("j1", b_k=-2.0), r"CoupledViscous\.b_k .*-2\.0"),
        (lambda: Efficiency("j1", "va", 0.0, 0.5), r"eta_forward .*\(0, 1\].*0\.0"),
        (lambda: Efficiency("j1", "va", 0.9, 1.2), r"eta_backdrive .*1\.2"),
        (lambda: Viscous("j1", "fb", b=1.0), r"Viscous\.input .*'fb'"),
        (lambda: Viscous("", "fa", b=1.0), r"Viscous\.joint"),
        (lambda: Viscous("j1", "fa", b="1"), r"Viscous\.b .*'1'"),
    ],
)
def test_bad_parameters(factory, pattern):
    with pytest.raises(ValueError, match=pattern):
        factory()


def test_with_params_revalidates_and_checks_length():
    e = Viscous("j1", "fa", b=1.0)
    with pytest.raises(ValueError, match=r"Viscous\.b .*-3\.0"):
        e.with_params([-3.0])
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        e.with_params([1.0, 2.0])


def test_unknown_input_lists_available_names():
    e = Viscous("j3", "fa", b=1.0)
    with pytest.raises(KeyError, match=r"'j3\.fa'.*available inputs.*j1\.va.*j2\.motor"):
        e.torque(np.zeros(M), np.zeros(M), NAMES)
    with pytest.raises(KeyError, match="available inputs"):
        column(NAMES, "j2", "va")
    with pytest.raises(ValueError, match="role"):
        column(NAMES, "j2", "gear")
    assert column(NAMES, "j2", "motor") == 2


def test_wrong_shapes():
    e = Viscous("j1", "fa", b=1.0)
    with pytest.raises(ValueError, match=r"same shape.*\(4, 3\).*\(4, 2\)"):
        e.torque(np.zeros((4, 3)), np.zeros((4, 2)), NAMES)
    with pytest.raises(ValueError, match=r"m=3 .*names has 2"):
        e.torque(np.zeros((4, 3)), np.zeros((4, 3)), NAMES[:2])
    with pytest.raises(ValueError, match=r"\(m,\) or \(T, m\)"):
        e.torque(np.zeros((2, 4, 3)), np.zeros((2, 4, 3)), NAMES)
    with pytest.raises(ValueError, match="duplicates"):
        e.torque(np.zeros(3), np.zeros(3), ("j1.fa", "j1.fa", "j2.motor"))
    with pytest.raises(ValueError, match=r"m=3 .*names has 2"):
        e.regressor(np.zeros((4, 3)), np.zeros((4, 3)), NAMES[:2])
    with pytest.raises(ValueError, match="smooth"):
        e.torque(np.zeros(3), np.zeros(3), NAMES, smooth=0.0)
    with pytest.raises(ValueError, match="smooth"):
        total_torque([e], np.zeros(3), np.zeros(3), NAMES, smooth=-1.0)
