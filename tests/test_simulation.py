"""Integration, energy, events, failure handling, export and plotting (issue #3, 2/3/5–8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfva_dyn import dynamics as dyn
from pfva_dyn.measure import read_measurement
from pfva_dyn.model.chains import serial_chain_robot
from pfva_dyn.model.effects import Coulomb, Efficiency, Viscous
from pfva_dyn.model.prototype import prototype_robot
from pfva_dyn.simulate import (
    PID,
    Event,
    ExternalWrench,
    FrameObstacle,
    JointObstacle,
    Limits,
    Simulation,
    SimulationError,
    TorqueCommand,
    simulate,
)


@pytest.fixture(scope="module")
def chain3():
    return serial_chain_robot(3, seed=2)


def _x0(robot, seed=0, speed=1.0):
    rng = np.random.default_rng(seed)
    g = np.abs(robot.transmission.g)
    return rng.uniform(-0.5, 0.5, robot.m) / g / 3, rng.normal(size=robot.m) * speed / g / 3


@pytest.mark.parametrize("integrator,dt,tol", [("rk4", 2e-3, 2e-6), ("adaptive", None, 1e-6)])
def test_frictionless_unforced_conserves_energy_10s(chain3, integrator, dt, tol):
    phi0, dphi0 = _x0(chain3)
    sim = Simulation(chain3)
    kw = {"dt": dt} if dt else {"output_dt": 0.05, "rtol": 1e-10, "atol": 1e-12}
    res = sim.run(10.0, phi0=phi0, dphi0=dphi0, integrator=integrator, **kw)
    e = res.energy
    assert res.t[-1] == pytest.approx(10.0)
    assert np.ptp(res.kinetic) > 0.1 * e[0]   # energy really moves between E_k and E_p
    assert np.max(np.abs(e - e[0])) < tol * abs(e).max()
    # the null-space motion of the inputs is integrated: it is not zero and θ = G φ
    assert np.abs(res.dphi @ chain3.transmission.N).max() > 1e-3
    np.testing.assert_allclose(res.theta, res.phi @ chain3.transmission.G.T, atol=1e-12)


def test_semi_implicit_euler_bounded_energy_error(chain3):
    phi0, dphi0 = _x0(chain3)
    res = Simulation(chain3).run(2.0, phi0=phi0, dphi0=dphi0, integrator="euler", dt=5e-4)
    e = res.energy
    assert np.max(np.abs(e - e[0])) < 2e-3 * abs(e).max()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(b=st.floats(0.0, 0.05), fc=st.floats(0.0, 0.3), eta_f=st.floats(0.5, 1.0),
       eta_b=st.floats(0.3, 1.0), seed=st.integers(0, 1000), gravity=st.booleans())
def test_friction_and_efficiency_never_create_energy(b, fc, eta_f, eta_b, seed, gravity):
    """Unforced run with viscous + (smoothed) Coulomb friction and power-flow efficiency on
    every input: E_k + E_p never increases (beyond the RK4 error)."""
    r = prototype_robot(gravity=gravity)
    eff = []
    for inp in ("va", "fa"):
        eff += [Viscous(joint="joint1", input=inp, b=b), Coulomb(joint="joint1", input=inp,
                                                                  fc_pos=fc, fc_neg=fc / 2),
                Efficiency(joint="joint1", input=inp, eta_forward=eta_f, eta_backdrive=eta_b)]
    r = r.with_effects(eff)
    rng = np.random.default_rng(seed)
    dphi0 = rng.normal(size=2) * np.array([20.0, 2.0])
    phi0 = rng.uniform(-20, 20, 2)
    res = Simulation(r, efficiency="power_flow", smooth=0.05).run(
        0.5, phi0=phi0, dphi0=dphi0, integrator="rk4", dt=1e-3)
    e = res.energy
    inc = np.diff(e)
    assert inc.max() <= 1e-7 * max(abs(e).max(), 1.0)
    assert (res.dissipated >= -1e-7 * max(abs(e).max(), 1.0)).all()


def test_power_flow_with_unit_efficiency_equals_lossless(chain3):
    phi0, dphi0 = _x0(chain3, 3)
    gam = np.random.default_rng(3).normal(size=chain3.m)
    a = Simulation(chain3, TorqueCommand(gam)).run(0.2, phi0=phi0, dphi0=dphi0, dt=1e-3)
    unit = chain3.with_effects([Efficiency(joint=nm.split(".")[0], input=nm.split(".")[1])
                                for nm in chain3.input_names])
    b = Simulation(unit, TorqueCommand(gam), efficiency="power_flow").run(
        0.2, phi0=phi0, dphi0=dphi0, dt=1e-3)
    np.testing.assert_allclose(b.phi, a.phi, rtol=1e-9, atol=1e-9)


def test_power_flow_losses_reduce_motion():
    """With losses, an FA pushing the output (normal mode) accelerates it less, by η_f."""
    r = prototype_robot()
    r2 = r.with_effects([Efficiency(joint="joint1", input="fa", eta_forward=0.5,
                                    eta_backdrive=0.5)])
    sim = Simulation(r2, TorqueCommand([0.0, 1.0]), efficiency="power_flow")
    a_loss = sim.evaluate(0.0, np.zeros(2), np.array([0.0, 1e-3]), np.array([0.0, 1.0]))[0]
    a_free = Simulation(r).evaluate(0.0, np.zeros(2), np.array([0.0, 1e-3]),
                                    np.array([0.0, 1.0]))[0]
    G = r.transmission.G
    assert 0.3 < (G @ a_loss)[0] / (G @ a_free)[0] < 0.8


def test_limits_clip_torque_and_velocity():
    r = prototype_robot()
    lim = Limits(torque={"joint1.va": 0.5}, velocity={"joint1.va": 5.0})
    res = simulate(r, TorqueCommand([10.0, 0.0]), 1.0, limits=lim, dt=1e-3)
    assert np.abs(res.gamma[:, 0]).max() == pytest.approx(0.5)
    assert res.dphi[:, 0].max() < 5.0 + 0.5 / 0.036 * 1e-3 * 2
    acc = Limits(acceleration={"joint1.va": 10.0})
    res2 = simulate(r, TorqueCommand([10.0, 0.0]), 0.05, limits=acc, dt=1e-3)
    assert res2.gamma[0, 0] == pytest.approx(10.0 * dyn.reflected_inertia(r, np.zeros(2))[0, 0])


def test_pid_position_tracking_and_contact_event():
    r = prototype_robot()
    ref = lambda t: (10.0 * min(t, 1.0), 10.0 if t < 1.0 else 0.0, 0.0)  # noqa: E731
    pid = PID(["joint1.va", "joint1.fa"], [ref, lambda t: (0.0, 0.0, 0.0)],
              kp=[20.0, 50.0], ki=[5.0, 0.0], kd=[2.0, 2.0])
    obs = JointObstacle("joint1", 0.2, 2000.0, damping=5.0)
    res = Simulation(r, pid, environment=[obs], events=[Event.contact(obs, r)]).run(
        2.0, dt=5e-4)
    ev = res.event("contact")
    assert ev is not None and 0.3 < ev.t < 1.5
    assert res.theta[:, 0].max() < 0.2 + 0.05
    assert res.contact["obstacle.joint1"].max() > 0
    # terminal event stops the run at contact
    res2 = Simulation(r, pid, environment=[obs], events=[Event.contact(obs, r, terminal=True)]
                      ).run(2.0, dt=5e-4)
    assert res2.t[-1] == pytest.approx(ev.t, abs=1e-3)
    res3 = Simulation(r, pid, environment=[obs], events=[Event.contact(obs, r, terminal=True)]
                      ).run(2.0, integrator="adaptive", output_dt=0.01, max_step=1e-3)
    assert res3.t[-1] == pytest.approx(ev.t, abs=2e-3)


def test_frame_obstacle_and_time_varying_wrench_and_gravity_switch():
    r = prototype_robot(gravity=True)
    # the hanging link at rest stays at rest with gravity; a constant tip force moves it
    res = simulate(r, None, 0.2, theta0=[0.0], dt=1e-3)
    assert np.abs(res.theta).max() < 1e-12
    push = ExternalWrench("tip", lambda t: [0.0, 5.0 * (t > 0.05), 0, 0, 0, 0])
    wall = FrameObstacle("tip", point=[0.0, 0.1, 0.0], normal=[0.0, -1.0, 0.0],
                         stiffness=5e4, damping=50.0)
    res = simulate(r, None, 1.0, environment=[push, wall], dt=2e-4)
    assert res.theta[:, 0].max() > 0.15      # pushed towards the wall (+y at θ > 0)
    f = res.contact["obstacle.tip"]
    assert f.max() > 0
    # at the end the wall holds the 5 N push plus gravity's share
    assert res.wrenches["tip"][-1, 1] == pytest.approx(5.0 - f[-1], abs=0.5)
    r0 = r.with_gravity(None)
    assert not r0.gravity.any()


def test_divergence_names_time_state_and_cause():
    r = prototype_robot()
    from pfva_dyn.simulate import JointLoad

    spring = JointLoad("joint1", lambda t, th, dth: -5e8 * th[0])   # a stiff bilateral spring
    sim = Simulation(r, TorqueCommand([0.0, 0.5]), environment=[spring])
    with pytest.raises(SimulationError) as ei:
        sim.run(2.0, integrator="euler", dt=5e-3, max_speed=1e3)
    err = ei.value
    msg = str(err)
    assert "diverged at t =" in msg and "step too large (dt = 0.005 s, euler)" in msg
    assert "θ =" in msg and "Nothing was written" in msg
    assert err.partial is not None and not err.partial.complete
    assert 0 < err.t < 2.0
    with pytest.raises(ValueError, match="partial"):
        err.partial.save("/tmp/never_written.csv")


def test_stall_reported_for_stiff_friction():
    r = prototype_robot().with_effects([Coulomb(joint="joint1", input="fa", fc_pos=2.0)])
    sim = Simulation(r, TorqueCommand([0.0, 1.0]))
    with pytest.raises(SimulationError, match="stalled.*stiff friction"):
        sim.run(0.5, integrator="adaptive", method="RK45", max_evals=300, output_dt=0.25,
                rtol=1e-10, atol=1e-12)


def test_non_finite_commands_are_rejected():
    r = prototype_robot()
    with pytest.raises(ValueError, match="finite"):
        TorqueCommand([np.nan, 0.0])
    cmd = TorqueCommand(lambda t: np.array([0.0, np.inf if t > 0.01 else 0.0]))
    with pytest.raises(SimulationError, match="bad command.*inf.*expected 2 finite"):
        simulate(r, cmd, 0.1, dt=1e-3)
    with pytest.raises(ValueError, match="phi0 is not finite"):
        simulate(r, None, 0.1, phi0=[0.0, np.nan])


def test_export_csv_parquet_and_plot(tmp_path):
    r = prototype_robot()
    res = simulate(r, TorqueCommand([0.1, 0.02]), 0.1, dt=1e-3,
                   environment=[JointObstacle("joint1", 1.0, 1e3)])
    for name in ("run.csv", "run.parquet"):
        p = res.save(tmp_path / name)
        m = read_measurement(p)
        np.testing.assert_allclose(m.channel("joint1.fa.dq"), res.dphi[:, 1], rtol=1e-12)
        np.testing.assert_allclose(m.channel("joint1.va.tau"), res.gamma[:, 0])
        np.testing.assert_allclose(m.channel("joint1.q"), res.theta[:, 0])
        assert m.meta["simulated"] is True and m.meta["complete"] is True
    png = res.plot(tmp_path / "run.png")
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:4] == b"\x89PNG"
    # one contact panel per unit: the stop's torque [N·m] apart from its tip force [N]
    assert res.meta["contact_units"] == {"obstacle.joint1": "N·m",
                                         "obstacle.joint1.force": "N"}
    assert res.contact_panels() == [("contact [N·m]", ["obstacle.joint1"]),
                                    ("contact [N]", ["obstacle.joint1.force"])]


def test_progress_bar_only_on_terminal(capsys):
    r = prototype_robot()
    simulate(r, None, 0.05, dt=1e-3)
    assert capsys.readouterr().err == ""   # not a terminal: silent


def test_power_flow_modes_follow_table_4_1():
    r = prototype_robot()
    # VA drives at constant torque, FA free: the VA powers both the output and the FA (a)
    res = simulate(r, TorqueCommand([0.5, 0.0]), 0.05, dt=1e-3)
    assert set(res.modes["joint1"][5:]) == {"a"}
    # both inputs drive a resisting load at constant speed (d)
    from pfva_dyn.simulate import JointLoad

    g = r.transmission.g
    res = simulate(r, TorqueCommand([5.0 * g[0], 5.0 * g[1]]), 0.05, dt=1e-3,
                   dphi0=[10.0, 1.0], environment=[JointLoad("joint1", -5.0)])
    assert set(res.modes["joint1"]) == {"d"}
    np.testing.assert_allclose(res.ddphi, 0.0, atol=1e-9)



def test_bad_arguments_have_clear_errors(chain3):
    sim = Simulation(chain3)
    with pytest.raises(ValueError, match="integrator"):
        sim.run(1.0, integrator="midpoint")
    with pytest.raises(ValueError, match="t_end"):
        sim.run(-1.0)
    with pytest.raises(ValueError, match="multiple of the step"):
        sim.run(0.1, dt=1e-3, output_dt=1.5e-3)
    with pytest.raises(ValueError, match="efficiency"):
        Simulation(chain3, efficiency="dissertation")
    with pytest.raises(ValueError, match="shape"):
        sim.run(0.1, phi0=np.zeros(2))
    assert math.isfinite(sim.run(0.01).energy[-1])


def test_progress_bar_draws_when_enabled(capsys):
    from pfva_dyn.simulate.simulation import _Progress

    bar = _Progress(0.0, 2.0, True, delay=0.0)
    bar(1.0)
    bar.close()
    err = capsys.readouterr().err
    assert "simulating [" in err and " 50.0%" in err and err.endswith("\n")
