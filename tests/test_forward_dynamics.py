"""Forward dynamics of the coupled 2n-input system (issue #3, point 1).

``dynamics.forward_dynamics`` reduces the 2n coupled equations to one ABA with the effective
armature; these tests check it against the dense 2n×2n solve and against inverse dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn import dynamics as dyn
from pfva_dyn.model import Gear, InputSpec, example_robot, random_pfva_transmission
from pfva_dyn.model.chains import serial_chain_robot, serial_chain_urdf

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
