"""Partitioned inverse dynamics: dense cross-check, properties (hypothesis), limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfva_dyn import dynamics as D
from pfva_dyn.dynamics import dense, metrics
from pfva_dyn.dynamics import kinematics as K
from pfva_dyn.model import (
    PFVA,
    Gear,
    InputSpec,
    Transmission,
    example_robot,
    random_pfva_transmission,
)
from pfva_dyn.model.chains import serial_chain_robot

SETTINGS = settings(max_examples=25, deadline=None)


def _random_robot(n: int, seed: int):
    rng = np.random.default_rng(seed)
    r = serial_chain_robot(n, seed=seed)
    return r.with_transmission(random_pfva_transmission(r.joint_names, rng)), rng


def _states(rng, T, m, scale=1.0):
    return (rng.normal(size=(T, m)) * scale, rng.normal(size=(T, m)) * scale,
            rng.normal(size=(T, m)) * scale)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_inverse_dynamics_matches_dense_reference(name):
    rng = np.random.default_rng(7)
    r = example_robot(name)
    for trial in range(3):
        rob = r.with_transmission(random_pfva_transmission(r.joint_names, rng))
        phi, dphi, ddphi = _states(rng, 30, rob.m)
        w = {rob.tool_frame: rng.normal(size=(30, 6)) * 20}
        ref = D.dense_inverse_dynamics(rob, phi, dphi, ddphi, w)
        scale = np.abs(ref).max()
        got = D.inverse_dynamics(rob, phi, dphi, ddphi, w)
        part = D.partitioned_inverse_dynamics(rob, phi, dphi, ddphi, w)
        assert np.abs(got - ref).max() <= 1e-9 * scale, trial
        assert np.abs(part.total - ref).max() <= 1e-9 * scale, trial


@SETTINGS
@given(n=st.integers(1, 7), seed=st.integers(0, 10_000))
def test_reflected_inertia_spd_and_energy(n, seed):
    rob, rng = _random_robot(n, seed)
    phi, dphi, _ = _states(rng, 4, rob.m)
    I = D.reflected_inertia(rob, phi)
    np.testing.assert_allclose(I, np.swapaxes(I, 1, 2), atol=1e-12 * np.abs(I).max())
    assert np.all(np.linalg.eigvalsh(I) > 0)
    ek = D.kinetic_energy(rob, phi, dphi)
    np.testing.assert_allclose(ek, 0.5 * np.einsum("ti,tij,tj->t", dphi, I, dphi), rtol=1e-10)


@SETTINGS
@given(n=st.integers(1, 6), seed=st.integers(0, 10_000),
       eff=st.sampled_from(D.EFFICIENCY_MODELS))
def test_components_sum_to_total(n, seed, eff):
    rob, rng = _random_robot(n, seed)
    phi, dphi, ddphi = _states(rng, 5, rob.m)
    w = {rob.joint_names[-1]: rng.normal(size=(5, 6))} if rob.model.existFrame(
        rob.joint_names[-1]) else None
    part = D.partitioned_inverse_dynamics(rob, phi, dphi, ddphi, w, efficiency=eff)
    tot = D.inverse_dynamics(rob, phi, dphi, ddphi, w, efficiency=eff)
    np.testing.assert_allclose(part.total, tot, rtol=1e-10, atol=1e-10 * np.abs(tot).max())
    # own + coupling is I* phi_dd in the lossless model
    if eff == "lossless":
        I = D.reflected_inertia(rob, phi)
        np.testing.assert_allclose(part.own + part.coupling, np.einsum("tij,tj->ti", I, ddphi),
                                   rtol=1e-9, atol=1e-9 * np.abs(tot).max())


@SETTINGS
@given(n=st.integers(1, 6), seed=st.integers(0, 10_000))
def test_lossless_power_balance(n, seed):
    """phi_dot' Gamma = dE_k/dt + gravity power + load power (finite differences in time)."""
    rob, rng = _random_robot(n, seed)
    m = rob.m
    a, w0, b = rng.normal(size=m), rng.uniform(0.5, 2.0, m), rng.uniform(0, 6, m)
    t0, h = 0.3, 1e-5

    def motion(t):
        return a * np.sin(w0 * t + b), a * w0 * np.cos(w0 * t + b), -a * w0**2 * np.sin(w0 * t + b)

    phi, dphi, ddphi = motion(t0)
    frame = rob.model.frames[-1].name
    wrench = rng.normal(size=6) * 5
    gam = D.inverse_dynamics(rob, phi, dphi, ddphi, {frame: wrench}, friction=False)
    ek = [D.kinetic_energy(rob, motion(t)[0], motion(t)[1]) for t in (t0 - h, t0 + h)]
    dek = (ek[1] - ek[0]) / (2 * h)
    ep = [D.potential_energy(rob, motion(t)[0]) for t in (t0 - h, t0 + h)]
    dep = (ep[1] - ep[0]) / (2 * h)
    th = rob.transmission.joint_positions(phi)
    dth = rob.transmission.joint_velocities(dphi)
    load_power = dth @ D.load_torque(rob, th[None], {frame: wrench})[0]
    lhs = dphi @ gam
    rhs = dek + dep + load_power
    assert lhs == pytest.approx(rhs, rel=1e-6, abs=1e-6 * (abs(dek) + abs(dep) + 1))


@SETTINGS
@given(n=st.integers(1, 6), seed=st.integers(0, 10_000))
def test_power_flow_efficiency_never_creates_energy(n, seed):
    rob, rng = _random_robot(n, seed)
    phi, dphi, ddphi = _states(rng, 20, rob.m)
    tr = rob.transmission
    lossless = D.inverse_dynamics(rob, phi, dphi, ddphi, friction=False)
    lossy = D.inverse_dynamics(rob, phi, dphi, ddphi, friction=False, efficiency="power_flow")
    motor = ddphi @ tr.Pi
    # per input: power through the transmission with losses >= lossless power
    assert np.all((lossy - motor) * dphi >= (lossless - motor) * dphi - 1e-9)


def test_dissertation_efficiency_scales_static_loads_only():
    rob, rng = _random_robot(3, 3)
    phi, dphi, ddphi = _states(rng, 6, rob.m)
    w = {rob.model.frames[-1].name: rng.normal(size=(6, 6))}
    a = D.partitioned_inverse_dynamics(rob, phi, dphi, ddphi, w)
    b = D.partitioned_inverse_dynamics(rob, phi, dphi, ddphi, w, efficiency="dissertation")
    eb = rob.transmission.eta_backdrive
    np.testing.assert_allclose(b.gravity, a.gravity * eb)
    np.testing.assert_allclose(b.load, a.load * eb)
    np.testing.assert_allclose(b.own, a.own)
    np.testing.assert_allclose(b.coriolis, a.coriolis)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_large_rsf_reproduces_direct_drive(n):
    """rho -> inf with the VA still: the FA torque is the direct-drive joint torque."""
    rob, rng = _random_robot(n, 11)
    I_f = 0.01
    big = Transmission(rob.joint_names, {j: PFVA(1e9, InputSpec(1e-4), InputSpec(I_f))
                                         for j in rob.joint_names})
    dd = Transmission(rob.joint_names, {j: Gear(1.0, InputSpec(I_f)) for j in rob.joint_names})
    rp, rd = rob.with_transmission(big), rob.with_transmission(dd)
    th, dth, ddth = (rng.normal(size=(8, n)) for _ in range(3))
    z = np.zeros((8, n))
    gp = D.inverse_dynamics(rp, np.hstack([z, th]) / [[1] * n + [big.g[-1]] * n],
                            np.hstack([z, dth / big.g[n:]]), np.hstack([z, ddth / big.g[n:]]))
    gd = D.inverse_dynamics(rd, th, dth, ddth)
    np.testing.assert_allclose(gp[:, n:], gd, rtol=1e-7, atol=1e-7 * np.abs(gd).max())
    # and the VA carries almost nothing of it
    assert np.abs(gp[:, :n]).max() < 1e-6 * np.abs(gd).max() + 1e-4 * np.abs(ddth).max()


@SETTINGS
@given(n=st.integers(2, 6), seed=st.integers(0, 10_000), r=st.floats(1.0, 500.0))
def test_grsf_of_uniform_rsf_is_r(n, seed, r):
    rob, rng = _random_robot(n, seed)
    tr = Transmission(rob.joint_names, {j: PFVA(r, InputSpec(1e-3), InputSpec(1e-2))
                                        for j in rob.joint_names})
    rob = rob.with_transmission(tr)
    phi = rng.normal(size=(3, rob.m))
    frame = rob.model.frames[-1].name
    g = metrics.grsf(rob, phi, frame=frame, rows=(0, 1, 2))
    ok = g["kappa_v"][:, 0] > 1e-6 * g["kappa_v"][:, 1]
    np.testing.assert_allclose(g["grsf_max"], r, rtol=1e-8)
    np.testing.assert_allclose(g["grsf_min"][ok], r, rtol=1e-6)


@SETTINGS
@given(n=st.integers(1, 6), seed=st.integers(0, 10_000), r=st.floats(1.0, 300.0))
def test_pvke_partition(n, seed, r):
    """eps_v + eps_f = 1 always; both in [0, 1] for uniform rho, pseudo-inverse input speeds
    and gear-train coupling of the Appendix D form (I_g g_i g_j >= 0)."""
    rob, rng = _random_robot(n, seed)
    tr = Transmission(rob.joint_names, {j: PFVA(r, InputSpec(1e-4), InputSpec(1e-2),
                                                gear_inertia=0.0146) for j in rob.joint_names})
    rob = rob.with_transmission(tr)
    th = rng.normal(size=(5, n))
    dth = rng.normal(size=(5, n))
    phi, dphi = K.inverse_position(rob, th), K.inverse_velocity(rob, dth)
    ev, ef = metrics.pvke(rob, phi, dphi)
    np.testing.assert_allclose(ev + ef, 1.0)
    assert np.all((ev >= -1e-12) & (ev <= 1 + 1e-12))
    # and for an arbitrary state the identity still holds
    ev2, ef2 = metrics.pvke(rob, phi, rng.normal(size=phi.shape))
    np.testing.assert_allclose(ev2 + ef2, 1.0)


def test_pvke_can_leave_unit_interval_with_null_space_motion():
    """Documented limitation of Eq. 8.86: with opposed inputs the cross term dominates and
    eps_v leaves [0, 1] (the sum stays 1)."""
    rob, _ = _random_robot(1, 0)
    tr = Transmission(rob.joint_names, {rob.joint_names[0]: PFVA(
        2.0, InputSpec(1e-2), InputSpec(1e-2), gear_train=(0.009, 0.009, 0.009))})
    rob = rob.with_transmission(tr)
    t = np.linspace(0.0, 5.0, 501)
    dphi = np.stack([np.ones_like(t), -t], axis=1)
    ev, ef = metrics.pvke(rob, np.zeros_like(dphi), dphi)
    np.testing.assert_allclose(ev + ef, 1.0)
    assert ev.min() < 0.0


def test_gear_joints_mixed_with_pfva_match_dense():
    r = example_robot("panda")
    rng = np.random.default_rng(5)
    specs = {j: (Gear(50.0 + i, InputSpec(inertia=2e-4, viscous=0.01, coulomb=0.02))
                 if i % 2 else PFVA(24.27, InputSpec(1e-4, backend_ratio=0.4383),
                                    InputSpec(5e-3), gear_inertia=0.0146))
             for i, j in enumerate(r.joint_names)}
    rob = r.with_transmission(Transmission(r.joint_names, specs))
    phi, dphi, ddphi = _states(rng, 10, rob.m)
    ref = D.dense_inverse_dynamics(rob, phi, dphi, ddphi)
    np.testing.assert_allclose(D.inverse_dynamics(rob, phi, dphi, ddphi), ref,
                               rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert rob.input_names[1] == "panda_joint2.motor"
    assert rob.input_names[-1] == "panda_joint7.fa"


def test_friction_is_dissipative_and_signed():
    rob, rng = _random_robot(2, 1)
    tr = rob.transmission.replace(rob.joint_names[0], va=InputSpec(1e-4, viscous=0.1,
                                                                     coulomb=0.5,
                                                                     coulomb_neg=0.3))
    rob = rob.with_transmission(tr)
    dphi = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [0.0, 0, 0, 0]])
    f = D.friction_torque(rob, np.zeros_like(dphi), dphi)
    np.testing.assert_allclose(f[:, 0], [0.6, -0.4, 0.0])
    assert np.all(f * dphi >= 0)


def test_single_state_shapes():
    rob, rng = _random_robot(3, 2)
    phi, dphi, ddphi = (rng.normal(size=rob.m) for _ in range(3))
    g = D.inverse_dynamics(rob, phi, dphi, ddphi)
    assert g.shape == (rob.m,)
    p = D.partitioned_inverse_dynamics(rob, phi, dphi, ddphi)
    assert p.own.shape == (rob.m,)
    np.testing.assert_allclose(p.total, g, rtol=1e-10)
    assert D.reflected_inertia(rob, phi).shape == (rob.m, rob.m)
    assert set(p.input(rob.input_names[0])) >= {"own", "total", "gravity"}


def test_example_6_4_fa_compensation_torque():
    """Example 6.4: with I*_vf = 0.0511 kg m^2 (link plus gear-train coupling) and the VA
    accelerating at 70.219 rad/s^2, the FA needs 3.591 N m to stay still; it appears as the
    FA's coupling-acceleration component, and the FA's own component is zero."""
    import pinocchio as pin

    from pfva_dyn.model import PFVARobot

    urdf = """<robot name="one"><link name="base"/><link name="out"><inertial>
      <origin xyz="0 0 0"/><mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.5"/></inertial></link>
      <joint name="joint1" type="revolute"><parent link="base"/><child link="out"/>
      <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>"""
    model = pin.buildModelFromXML(urdf)
    rsf = 24.27
    gv, gf = 1 / (1 + rsf), rsf / (1 + rsf)
    I_link = pin.crba(model, model.createData(), np.zeros(1))[0, 0]
    ivf = 0.0511 - gv * gf * I_link
    tr = Transmission(["joint1"], {"joint1": PFVA(rsf, InputSpec(1e-4), InputSpec(5e-3),
                                                  gear_train=(0.03, ivf, 0.05))})
    rob = PFVARobot(model, tr).with_gravity(None)
    part = D.partitioned_inverse_dynamics(rob, np.zeros(2), np.zeros(2), np.array([70.219, 0]))
    assert part.coupling[1] == pytest.approx(3.591, rel=2e-3)
    assert part.own[1] == 0.0
    assert part.total[1] == pytest.approx(part.coupling[1])


def test_power_flow_modes_of_motion():
    """All six modes of Table 4.1 on J1 of the 3R arm holding its gravity load: rising
    (machine out) or lowering (machine in), with null-space motion reversing one input."""
    from pfva_dyn.model import arm3r

    rob = arm3r.robot(3)
    phi = K.inverse_position(rob, np.deg2rad([[75.0, -20.0, -50.0]]))
    gv = rob.transmission.g[0]
    up, down = np.array([[0.01, 0.0, 0.0]]), np.array([[-0.01, 0.0, 0.0]])
    cases = {"d": (up, 0.0), "a": (up, -10 * 0.01 / gv), "b": (up, 1e-3),
             "c": (down, 0.0), "e": (down, -1e-3), "f": (down, 10 * 0.01 / gv)}
    for mode, (dth, k) in cases.items():
        dphi = K.inverse_velocity(rob, dth, np.array([[k, 0.0, 0.0]]))
        got = metrics.power_flow_modes_of_motion(rob, phi, dphi, 0 * phi)
        assert got[0, 0] == mode, (mode, got)


def test_reflected_inertia_matches_dense_assembly():
    rob, rng = _random_robot(5, 21)
    phi = rng.normal(size=(6, rob.m))
    np.testing.assert_allclose(D.reflected_inertia(rob, phi),
                               dense._dense_reflected_inertia(rob, phi), rtol=1e-12, atol=1e-14)


def test_efficiency_effects_in_inverse_and_forward_dynamics():
    """An effects.Efficiency on an input scales what it transmits by 1/eta_forward where it
    drives and eta_backdrive where it is driven, never creating energy; forward dynamics
    applies it too (the modes solved exactly) and inverts inverse dynamics."""
    from pfva_dyn.model import effects as fx

    rob, rng = _random_robot(3, 4)
    name = rob.input_names[4]
    j, inp = name.split(".")
    lossy = rob.with_effects([fx.Efficiency(j, inp, 0.8, 0.6)])
    phi, dphi, ddphi = _states(rng, 50, rob.m)
    g0 = D.inverse_dynamics(rob, phi, dphi, ddphi, friction=False)
    g1 = D.inverse_dynamics(lossy, phi, dphi, ddphi, friction=False)
    motor = ddphi @ rob.transmission.Pi
    tr0, tr1 = g0 - motor, g1 - motor
    k = 4
    drive = tr0[:, k] * dphi[:, k] >= 0
    np.testing.assert_allclose(tr1[:, k], np.where(drive, tr0[:, k] / 0.8, tr0[:, k] * 0.6))
    np.testing.assert_allclose(np.delete(g1, k, axis=1), np.delete(g0, k, axis=1))
    assert np.all(tr1[:, k] * dphi[:, k] >= tr0[:, k] * dphi[:, k] - 1e-12)
    part = D.partitioned_inverse_dynamics(lossy, phi, dphi, ddphi, friction=False)
    np.testing.assert_allclose(part.total, g1, rtol=1e-10, atol=1e-10 * np.abs(g1).max())
    back = D.forward_dynamics(lossy, phi, dphi, g1, friction=False)
    np.testing.assert_allclose(back, ddphi, rtol=1e-9, atol=1e-9 * np.abs(ddphi).max())


def _mixed_robot(n: int, seed: int):
    """A chain whose every third joint is a plain gear drive, with joint offsets: FA inputs
    drive non-contiguous joints."""
    from pfva_dyn.model import PFVA, Gear, InputSpec, Transmission

    r = serial_chain_robot(n, seed=seed)
    rng = np.random.default_rng(seed)
    specs = {}
    for i, j in enumerate(r.joint_names):
        if i % 3 == 1:
            specs[j] = Gear(reduction=float(rng.uniform(20, 100)),
                            motor=InputSpec(inertia=float(rng.uniform(1e-5, 1e-4))))
        else:
            specs[j] = PFVA(rsf=float(rng.uniform(2, 50)),
                            va=InputSpec(inertia=float(rng.uniform(1e-5, 1e-4))),
                            fa=InputSpec(inertia=float(rng.uniform(1e-5, 1e-4))))
    offsets = dict(zip(r.joint_names, rng.uniform(-1, 1, n)))
    return r.with_transmission(Transmission(r.joint_names, specs, offsets))


@pytest.mark.parametrize("route", ["crba", "rnea"])
@pytest.mark.parametrize("n,T,mixed", [(1, 6, False), (3, 9, False), (3, 2, False),
                                       (6, 7, False), (7, 5, True), (12, 2000, False),
                                       (17, 6, True), (20, 5, False)])
def test_partition_components_match_dense_terms(n, T, mixed, route, monkeypatch):
    """Each component against its own dense definition (full CRBA, I* blocks, nonlinear
    effects less gravity), on every route of FastDynamics.partition_terms (CRBA of the
    gravity-extended model in LOCAL and WORLD convention and in several blocks, batched
    RNEA passes, T < 4 single calls), all-PFVA and mixed with gear joints and offsets."""
    import pinocchio as pin

    from pfva_dyn.dynamics import fast as F

    if route == "rnea":
        monkeypatch.setattr(F, "_CRBA_MAX_N", 0)
    rob = _mixed_robot(n, n) if mixed else _random_robot(n, n)[0]
    if route == "crba" and T >= 4:
        assert D.fast_dynamics(rob)._gravity_ext() is not None
    rng = np.random.default_rng(n + T)
    phi, dphi, ddphi = _states(rng, T, rob.m)
    tr = rob.transmission
    part = D.partitioned_inverse_dynamics(rob, phi, dphi, ddphi, friction=False)
    va = np.arange(rob.m) < n
    ddv, ddf = np.where(va, ddphi, 0.0), np.where(va, 0.0, ddphi)
    th, dth = phi @ tr.G.T + tr.offset, dphi @ tr.G.T
    for k in range(0, T, max(1, T // 10)):
        M = pin.crba(rob.model, rob.data, th[k])
        M = np.triu(M) + np.triu(M, 1).T
        Istar = tr.G.T @ M @ tr.G + tr.Pi
        own = np.where(va, Istar @ ddv[k], Istar @ ddf[k])
        coup = np.where(va, Istar @ ddf[k], Istar @ ddv[k])
        g = pin.computeGeneralizedGravity(rob.model, rob.data, th[k])
        c = pin.nonLinearEffects(rob.model, rob.data, th[k], dth[k]) - g
        scale = np.abs(Istar @ ddphi[k]).max() + np.abs(tr.G.T @ (c + g)).max()
        for got, ref in ((part.own[k], own), (part.coupling[k], coup),
                         (part.coriolis[k], tr.G.T @ c), (part.gravity[k], tr.G.T @ g)):
            assert np.abs(got - ref).max() <= 1e-12 * scale, k
    assert not part.load.any() and not part.friction.any()


@pytest.mark.parametrize("kind", ["pfva", "mixed_offsets", "friction"])
def test_fast_single_forward_matches_dense(kind):
    """fast_dynamics(r).forward (the closure without and with joint offsets, the method
    with friction) against the dense 2n×2n solve; results are fresh arrays."""
    if kind == "mixed_offsets":
        rob = _mixed_robot(7, 3)
    else:
        rob, _ = _random_robot(7, 3)
    if kind == "friction":
        from pfva_dyn.model import PFVA, InputSpec, Transmission

        tr = rob.transmission
        specs = {j: PFVA(rsf=float(3 + k), va=InputSpec(inertia=2e-5, viscous=0.01,
                                                          coulomb=0.02, coulomb_neg=0.03),
                         fa=InputSpec(inertia=1e-5, viscous=0.005, coulomb=0.01))
                 for k, j in enumerate(tr.joint_names)}
        rob = rob.with_transmission(Transmission(tr.joint_names, specs))
        assert D.fast_dynamics(rob).has_friction
    fast = D.fast_dynamics(rob)
    rng = np.random.default_rng(11)
    outs = []
    for _ in range(3):
        phi, dphi, gam = (rng.normal(size=rob.m) for _ in range(3))
        ref = dense.dense_forward_dynamics(rob, phi, dphi, gam)
        got = fast.forward(phi, dphi, gam)
        assert np.abs(got - ref).max() <= 1e-10 * np.abs(ref).max()
        outs.append((got, ref))
    for got, ref in outs:                       # not overwritten by later calls
        assert np.abs(got - ref).max() <= 1e-10 * np.abs(ref).max()
