"""Forward dynamics of the coupled 2n-input system (issue #3, point 1).

``dynamics.forward_dynamics`` reduces the 2n coupled equations to one ABA with the effective
armature; these tests check it against the dense 2n×2n solve and against inverse dynamics.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfva_dyn import dynamics as dyn
from pfva_dyn.model import PFVA, Gear, InputSpec, example_robot, random_pfva_transmission
from pfva_dyn.model import effects as fx
from pfva_dyn.model.chains import serial_chain_robot, serial_chain_urdf
from pfva_dyn.model.prototype import prototype_robot

RTOL = 1e-9


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Norm-wise relative difference per sample (max over samples)."""
    a2, b2 = np.atleast_2d(a), np.atleast_2d(b)
    return float(np.max(np.linalg.norm(a2 - b2, axis=-1) / np.linalg.norm(b2, axis=-1)))


def _robot(name: str, seed: int):
    rng = np.random.default_rng(seed)
    if name == "chain24":
        return serial_chain_robot(24, seed=seed)
    r = example_robot(name)
    return r.with_transmission(random_pfva_transmission(r.joint_names, rng))


def _state(robot, rng, T: int | None = None):
    shape = (robot.m,) if T is None else (T, robot.m)
    g = robot.transmission.g
    # input angles/speeds scaled so that joint angles/speeds are O(1)
    phi = rng.uniform(-1, 1, shape) / np.abs(g) / 2
    dphi = rng.normal(size=shape) / np.abs(g) / 2
    gamma = rng.normal(size=shape) * 5.0
    return phi, dphi, gamma


@pytest.mark.parametrize("name", ["ur5", "panda", "chain24"])
@pytest.mark.parametrize("seed", [0, 1])
def test_forward_equals_dense_solve(name: str, seed: int) -> None:
    robot = _robot(name, seed)
    assert robot.m == 2 * robot.n
    rng = np.random.default_rng(100 + seed)
    phi, dphi, gamma = _state(robot, rng)
    a = dyn.forward_dynamics(robot, phi, dphi, gamma)
    b = dyn.dense_forward_dynamics(robot, phi, dphi, gamma)
    assert a.shape == (robot.m,)
    assert _rel(a, b) < RTOL
    # the null-space part of φ̈ is not trivially zero
    assert np.linalg.norm(a @ robot.transmission.N) > 1e-6 * np.linalg.norm(a)


@pytest.mark.parametrize("name", ["ur5", "panda", "chain24"])
def test_forward_batched_and_with_wrench(name: str) -> None:
    robot = _robot(name, 3)
    rng = np.random.default_rng(7)
    phi, dphi, gamma = _state(robot, rng, T=4)
    frame = robot.tool_frame
    w = rng.normal(size=(4, 6)) * np.array([20, 20, 20, 2, 2, 2])
    a = dyn.forward_dynamics(robot, phi, dphi, gamma, {frame: w})
    b = dyn.dense_forward_dynamics(robot, phi, dphi, gamma, {frame: w})
    assert a.shape == (4, robot.m)
    assert _rel(a, b) < RTOL
    single = dyn.forward_dynamics(robot, phi[2], dphi[2], gamma[2], {frame: w[2]})
    np.testing.assert_allclose(single, a[2], rtol=1e-12, atol=1e-12 * np.abs(a[2]).max())


@pytest.mark.parametrize("name", ["ur5", "panda", "chain24"])
def test_inverse_of_forward_returns_commanded_torques(name: str) -> None:
    robot = _robot(name, 5)
    rng = np.random.default_rng(11)
    phi, dphi, gamma = _state(robot, rng, T=3)
    dd = dyn.forward_dynamics(robot, phi, dphi, gamma)
    back = dyn.inverse_dynamics(robot, phi, dphi, dd)
    assert _rel(back, gamma) < RTOL
    back_dense = dyn.dense_inverse_dynamics(robot, phi, dphi, dd)
    assert _rel(back_dense, gamma) < RTOL


def test_forward_with_friction_and_mixed_gear_joints() -> None:
    robot = _robot("ur5", 2)
    tr = robot.transmission
    tr = tr.replace("elbow_joint", Gear(100.0, motor=InputSpec(inertia=2e-4, viscous=0.01)))
    tr = tr.replace("shoulder_pan_joint",
                    va=InputSpec(inertia=1e-4, viscous=0.003, coulomb=0.05, coulomb_neg=0.04))
    robot = robot.with_transmission(tr)
    assert robot.m == 2 * robot.n - 1
    rng = np.random.default_rng(5)
    phi, dphi, gamma = _state(robot, rng, T=3)
    a = dyn.forward_dynamics(robot, phi, dphi, gamma)
    b = dyn.dense_forward_dynamics(robot, phi, dphi, gamma)
    assert _rel(a, b) < RTOL
    back = dyn.inverse_dynamics(robot, phi, dphi, a)
    assert _rel(back, gamma) < RTOL


def test_joint_acceleration_is_G_times_input_acceleration_and_lambda() -> None:
    """θ̈ = G φ̈ and λ is the joint torque satisfying M θ̈ + h = λ (lossless, no wrench)."""
    import pinocchio as pin

    robot = _robot("panda", 4)
    tr = robot.transmission
    rng = np.random.default_rng(9)
    phi, dphi, gamma = _state(robot, rng)
    dd, lam = dyn.forward_dynamics(robot, phi, dphi, gamma, return_lambda=True)
    th, dth = tr.joint_positions(phi), tr.joint_velocities(dphi)
    ddth = tr.joint_velocities(dd)
    tau = pin.rnea(robot.model, robot.data, th, dth, ddth)
    assert _rel(tau, lam) < RTOL
    # input equations: Π φ̈ + Gᵀ λ = Γ
    assert _rel(tr.Pi @ dd + tr.G.T @ lam, gamma) < RTOL


def test_serial_chain_generator_is_deterministic_and_alternates_axes() -> None:
    a, b = serial_chain_urdf(6, seed=3), serial_chain_urdf(6, seed=3)
    assert a == b and a != serial_chain_urdf(6, seed=4)
    assert a.count('<joint name="joint') == 6
    assert a.count('<axis xyz="0 0 1"/>') == 3 and a.count('<axis xyz="0 1 0"/>') == 3
    r = serial_chain_robot(6, seed=3)
    assert r.n == 6 and r.m == 12 and r.tool_frame == "tool"
    assert all(r.transmission.is_pfva)
    with pytest.raises(ValueError, match="positive integer"):
        serial_chain_urdf(0)


# ---------------------------------------------------------------- efficiencies (issue 10)
PLACEMENTS = ("lossless", "dissertation", "power_flow")
_ROBOTS: dict = {}


def _lossy_robot(name: str, seed: int):
    key = (name, seed)
    if key not in _ROBOTS:
        if name == "chain":
            r = serial_chain_robot(5, seed=seed)
        else:
            r = example_robot(name)
            r = r.with_transmission(random_pfva_transmission(r.joint_names,
                                                             np.random.default_rng(seed)))
        # a Gear joint and an Efficiency effect on top of the placement, too
        r = r.with_transmission(r.transmission.replace(r.joint_names[-1], Gear(50.0)))
        nm = r.input_names[r.n]                                 # the first FA
        _ROBOTS[key] = r.with_effects([fx.Efficiency(*nm.split("."), 0.8, 0.6)])
    return _ROBOTS[key]


def _null_state(robot, rng, null: float):
    """Random input state with null-space motion ``null`` times the joint motion."""
    tr = robot.transmission
    th = rng.uniform(-2, 2, tr.n)

    def lift(j):
        return j @ tr.G_pinv.T + null * rng.normal(size=tr.p) @ tr.N.T

    return lift(th), lift(rng.normal(size=tr.n)), lift(3 * rng.normal(size=tr.n))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(["chain", "ur5"]), seed=st.integers(0, 3),
       placement=st.sampled_from(PLACEMENTS), state=st.integers(0, 10_000),
       null=st.floats(1.0, 50.0), wrench=st.booleans())
def test_forward_inverts_inverse_for_every_placement(name, seed, placement, state, null,
                                                      wrench):
    """FD(ID(x)) = x to 1e-9 on random states with large null-space motion, every placement
    (the power-flow modes solved exactly, an Efficiency effect and a Gear joint included)."""
    robot = _lossy_robot(name, seed)
    rng = np.random.default_rng(state)
    phi, dphi, ddphi = _null_state(robot, rng, null)
    w = {robot.model.frames[-1].name: rng.normal(size=6) * 5} if wrench else None
    gamma = dyn.inverse_dynamics(robot, phi, dphi, ddphi, w, efficiency=placement)
    back = dyn.forward_dynamics(robot, phi, dphi, gamma, w, efficiency=placement)
    assert np.abs(back - ddphi).max() <= 1e-9 * max(1.0, np.abs(ddphi).max())


@pytest.mark.parametrize("placement", PLACEMENTS)
def test_forward_inverse_trajectory_and_lambda(placement):
    robot = _lossy_robot("ur5", 1)
    rng = np.random.default_rng(5)
    x = [np.array(a) for a in zip(*[_null_state(robot, rng, 20.0) for _ in range(30)])]
    gamma = dyn.inverse_dynamics(robot, *x, efficiency=placement)
    back, lam = dyn.forward_dynamics(robot, x[0], x[1], gamma, efficiency=placement,
                                     return_lambda=True)
    np.testing.assert_allclose(back, x[2], rtol=1e-9, atol=1e-9 * np.abs(x[2]).max())
    # λ is the joint torque RNEA gives for the recovered motion
    tr = robot.transmission
    th, dth, ddth = x[0] @ tr.G.T + tr.offset, x[1] @ tr.G.T, back @ tr.G.T
    tau = np.array([pin.rnea(robot.model, robot.data, th[k], dth[k], ddth[k])
                    for k in range(30)])
    np.testing.assert_allclose(lam, tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())
    # the power-flow modes agree with the sign conditions: lossy ≠ lossless there
    if placement != "lossless":
        lossless = dyn.forward_dynamics(robot, x[0], x[1], gamma)
        assert np.abs(lossless - back).max() > 1e-3 * np.abs(back).max()


def _ambiguous_robot():
    """1-DOF PFVA with a large gear-train cross inertia and a very inefficient VA: the
    power-flow map λ ↦ β(λ)λ is not monotone, so two or no mode assignments fit."""
    spec = PFVA(rsf=24.0, va=InputSpec(inertia=1e-3, efficiency=0.05, backdrive_efficiency=0.9),
                fa=InputSpec(inertia=1e-3, efficiency=0.9, backdrive_efficiency=0.5),
                gear_train=(0.3, 0.5, 1.0))
    r = prototype_robot()
    return r.with_transmission(r.transmission.replace("joint1", spec))


def test_power_flow_two_solutions_max_dissipation_or_raise():
    from pfva_dyn.dynamics.modes import mode_solver

    r = _ambiguous_robot()
    assert not mode_solver(r, "power_flow").well_posed
    assert mode_solver(_lossy_robot("ur5", 0), "power_flow").well_posed
    phi, dphi = np.zeros(2), np.array([1.0, -1.0])   # VA forward, FA backward
    gamma = np.array([0.0, -1.0])
    sols = mode_solver(r, "power_flow").solutions(phi, dphi, gamma)
    assert len(sols) == 2
    for dd, _lam, _q, diss in sols:
        # each is an exact inverse of inverse dynamics and dissipates (never creates)
        np.testing.assert_allclose(dyn.inverse_dynamics(r, phi, dphi, dd, efficiency="power_flow"),
                                   gamma, atol=1e-12)
        assert diss >= 0
    assert sols[0][1][0] * sols[1][1][0] < 0          # one with λ > 0, one with λ < 0
    best = max(sols, key=lambda s: s[3])
    np.testing.assert_allclose(dyn.forward_dynamics(r, phi, dphi, gamma,
                                                    efficiency="power_flow"), best[0])
    with pytest.raises(ValueError, match="2 mode assignments are consistent"):
        dyn.forward_dynamics(r, phi, dphi, gamma, efficiency="power_flow", ambiguous="raise")
    # the opposite drive has no consistent assignment at all
    with pytest.raises(ValueError, match="no assignment of driving/driven modes"):
        dyn.forward_dynamics(r, phi, dphi, -gamma, efficiency="power_flow")
    with pytest.raises(ValueError, match="ambiguous"):
        dyn.forward_dynamics(r, phi, dphi, gamma, efficiency="power_flow", ambiguous="first")
