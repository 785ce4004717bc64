"""Power-flow efficiency in every integrator (issue 10, point 3).

The driving/driven switch of an input is a discontinuity where its speed reverses: the
adaptive integrator locates the reversals as events and holds the modes between them, RK4
locates them inside its steps and splits the step there (simulate.switching); the
joint-torque signs are solved exactly at every evaluation (dynamics.modes).
"""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.model import example_robot, random_pfva_transmission
from pfva_dyn.model.chains import serial_chain_robot
from pfva_dyn.simulate import Simulation


def _ur5():
    r = example_robot("ur5")
    return r.with_transmission(random_pfva_transmission(r.joint_names, np.random.default_rng(0)))


def _never_decreases(d: np.ndarray, scale: float) -> bool:
    return bool(np.diff(d).min() >= -1e-9 * scale)


def test_ur5_power_flow_adaptive_5s_agrees_with_rk4():
    """A PFVA UR5 falling under gravity with zero input torque (it used to stall at 0.67 s
    with a VA at −2.3e-3 rad/s)."""
    sim = Simulation(_ur5(), efficiency="power_flow")
    res = sim.run(5.0, integrator="adaptive", output_dt=0.01)
    assert res.complete and res.t[-1] == pytest.approx(5.0)
    scale = np.abs(res.energy).max()
    assert res.dissipated[-1] > 1.0 and _never_decreases(res.dissipated, scale)
    assert abs(res.meta["energy_error"]) < 1e-5
    ref = sim.run(5.0, integrator="rk4", dt=1e-4, output_dt=0.01)
    assert _never_decreases(ref.dissipated, scale)
    # RK4 splits its steps at the switches: 1.9e-6 rad from this run (rtol 1e-8) and 9e-9
    # from one at rtol 1e-11; stepping over them it was 4e-5 off
    assert np.abs(res.theta[-1] - ref.theta[-1]).max() < 1e-5
    # inputs reversed many times on the way: the events were needed
    assert (np.diff(np.sign(res.dphi), axis=0) != 0).sum() > 20


def test_chain7_power_flow_adaptive_5s():
    """The 7-joint chain (it used to stall at 1.62 s): the 5 s run completes and never
    creates energy; integrators are compared up to 1.5 s, because the motion is chaotic.

    Evidence (this chain, zero input torque, gravity on, from rest): two adaptive runs at
    rtol 1e-12 whose initial input angles differ by 1e-8 rad separate as
    1.2e-8 (0.5 s), 7e-8 (1 s), 9.5e-7 (2 s), 5.7e-5 (3 s), 6.4e-2 (4 s), 2.9 rad (5 s):
    largest Lyapunov exponent ≈ 4.3 /s (log-linear fit over 1.1–3.8 s, ×74 per second).
    The same chain lossless (no switch at all) gives ≈ 4.8 /s: the chaos is the 7-link
    pendulum's, not an artefact of the driving/driven switch. Accordingly adaptive runs at
    rtol 1e-10 and 1e-12 agree to 5e-9 rad at 1.5 s but only to 3.7e-4 at 5 s (1e-8 vs
    1e-12: 0.96 rad), and a 1e-4 rad agreement at 5 s would need errors below ≈ 1e-11 rad
    from the start on both sides. RK4 locates the switches inside its steps and splits the
    steps there: against rtol 1e-12 it is off by 3e-11 rad at 0.25 s, 8.6e-10 at 1 s (1.2e-10
    at dt = 5e-5: about third order; the joint-torque signs still change inside steps, where
    the vector field is continuous but not smooth) and 3.3e-10 at 1.5 s for dt = 1e-4, then
    by 2.4e-7 (2 s), 1.5e-5 (3 s), 3.9e-4 (3.5 s), 0.74 rad (5 s), and RK4 at 1e-4 and 5e-5
    end 1.6 rad apart: the growth of any error, not the integrator. (Stepping over the
    switches, RK4 was first-order: 6.9e-7 rad off at 0.25 s, 2.2e-6 at 1.5 s.) The chaos
    part is asserted below on a 4 s pair, RK4 at 2 s.
    """
    sim = Simulation(serial_chain_robot(7), efficiency="power_flow")
    res = sim.run(5.0, integrator="adaptive", output_dt=0.01)
    assert res.complete and res.t[-1] == pytest.approx(5.0)
    scale = np.abs(res.energy).max()
    assert res.dissipated[-1] > 1.0 and _never_decreases(res.dissipated, scale)
    assert abs(res.meta["energy_error"]) < 1e-5
    short = sim.run(1.5, integrator="adaptive", output_dt=0.01)
    np.testing.assert_allclose(short.theta, res.theta[: short.t.size], atol=1e-6)
    # chaos: 1e-8 rad apart at the start, tight tolerance; separation ×1e4 within 3 s
    phi0, _ = sim.initial_state()
    kw = dict(integrator="adaptive", output_dt=0.01, rtol=1e-12, atol=1e-14)
    a = sim.run(4.0, phi0=phi0, **kw)
    ref = sim.run(2.0, integrator="rk4", dt=1e-4, output_dt=0.01)
    assert _never_decreases(ref.dissipated, scale)
    err = np.abs(ref.theta - a.theta[: ref.t.size]).max(axis=1)
    assert err[ref.t <= 1.5].max() < 1e-8 and err[-1] < 1e-5
    assert np.abs(short.theta[-1] - ref.theta[150]).max() < 1e-6
    b = sim.run(4.0, phi0=phi0 + 1e-8 * np.random.default_rng(1).normal(size=phi0.size),
                **kw)
    sep = np.abs(a.theta - b.theta).max(axis=1)
    assert sep[a.t <= 1.0].max() < 1e-6 and sep[-1] > 1e-2
    fit = (sep > 1e-7) & (sep < 1e-2)
    lyap = np.polyfit(a.t[fit], np.log(sep[fit]), 1)[0]
    assert 3.0 < lyap < 7.0, lyap


@pytest.mark.parametrize("transition", [None, 0.05])
def test_power_flow_fixed_step_and_transition_width(transition):
    """Euler and RK4 with the sharp switch or a transition width never create energy; with
    a width the adaptive run needs no events and agrees with RK4 too."""
    r = serial_chain_robot(3, seed=1)
    sim = Simulation(r, efficiency="power_flow", transition=transition)
    ref = sim.run(1.0, integrator="rk4", dt=2e-4, output_dt=0.01)
    scale = np.abs(ref.energy).max()
    assert _never_decreases(ref.dissipated, scale) and ref.dissipated[-1] > 0.01
    eu = sim.run(1.0, integrator="euler", dt=2e-4, output_dt=0.01)
    assert abs(eu.meta["energy_error"]) < 0.05
    ad = sim.run(1.0, integrator="adaptive", output_dt=0.01)
    assert np.abs(ad.theta[-1] - ref.theta[-1]).max() < 1e-5
    if transition is not None:
        sharp = Simulation(r, efficiency="power_flow").run(1.0, integrator="adaptive",
                                                           output_dt=0.01)
        assert np.abs(sharp.theta[-1] - ad.theta[-1]).max() > 1e-6   # the width matters


def test_transition_validation():
    with pytest.raises(ValueError, match="transition"):
        Simulation(serial_chain_robot(2), efficiency="power_flow", transition=-1.0)


def test_stuck_inputs_hold_then_slip():
    """Held at rest by the lossless torque shares, both inputs stick (each passes a torque
    between its backdriven and its driving one: the power-flow self-locking band) and the
    link does not move; as the FA command ramps up past 1/η_f of its share, the FA slips
    forward at t = (1/0.98 − 1)/0.2 s. RK4 holds and slips like the adaptive run (the
    switches are located inside its steps): against the continuous command it differs by
    the command's zero-order hold over each step, first order in dt (1.1e-4 rad at
    dt = 1e-4, 5.5e-5 at 5e-5); with the same hold (adaptive ``control_dt`` = dt, tight
    tolerance) the two agree to 1e-8. Without the located restart the held adaptive run
    never slipped (the band margin jumps below zero at a control instant)."""
    from pfva_dyn import dynamics as dyn
    from pfva_dyn.model.prototype import prototype_robot
    from pfva_dyn.simulate import TorqueCommand

    r = prototype_robot(gravity=True)
    phi0, _ = Simulation(r).initial_state(theta0=[0.5])
    hold = dyn.inverse_dynamics(r, phi0, np.zeros(2), np.zeros(2), friction=False)
    still = Simulation(r, TorqueCommand(hold), efficiency="power_flow").run(
        0.2, integrator="adaptive", phi0=phi0, output_dt=0.01)
    assert np.abs(still.dphi).max() == 0.0 and still.theta[-1, 0] == pytest.approx(0.5)
    cmd = TorqueCommand(lambda t: np.array([hold[0], hold[1] * (1.0 + 0.2 * t)]))
    sim = Simulation(r, cmd, efficiency="power_flow")
    a = sim.run(1.0, integrator="adaptive", phi0=phi0, output_dt=0.01)
    t_slip = a.t[np.argmax(np.abs(a.dphi[:, 1]) > 0)]
    assert t_slip == pytest.approx((1 / 0.98 - 1) / 0.2, abs=0.011)
    assert a.dphi[-1, 1] * hold[1] > 0                       # forward, in the driving sense
    assert _never_decreases(a.dissipated, np.abs(a.energy).max())
    b = sim.run(1.0, integrator="rk4", dt=1e-4, phi0=phi0, output_dt=0.01)
    assert np.abs(a.theta - b.theta).max() < 2e-4
    assert np.abs(b.dphi[:, 1]).max() > 0.1 and _never_decreases(b.dissipated, 1.0)
    c = sim.run(1.0, integrator="rk4", dt=1e-3, phi0=phi0, output_dt=0.01)
    d = sim.run(1.0, integrator="adaptive", control_dt=1e-3, rtol=1e-11, atol=1e-13,
                phi0=phi0, output_dt=0.01)
    assert d.t[np.argmax(np.abs(d.dphi[:, 1]) > 0)] == pytest.approx(t_slip, abs=0.011)
    assert np.abs(c.theta - d.theta).max() < 1e-6
