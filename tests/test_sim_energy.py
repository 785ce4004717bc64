"""The energy watchdog of every integrator (issue 10, point 2), and Radau/BDF (point 4)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from pfva_dyn.model.chains import serial_chain_robot
from pfva_dyn.model.effects import Coulomb, Efficiency, Viscous
from pfva_dyn.model.prototype import I_VF, I_VV, prototype_robot
from pfva_dyn.simulate import (
    PID,
    JointObstacle,
    Simulation,
    SimulationError,
    TorqueCommand,
    trapezoid,
)


def _stiff_wall_sim(stiffness: float = 1e9) -> Simulation:
    """Example 6.4's run against a very stiff stop (the issue's reproduction)."""
    r = prototype_robot()
    ref = trapezoid(29.42, 70.219)
    cmd = TorqueCommand(lambda t: np.array([I_VV, I_VF]) * ref(t)[2])
    wall = JointObstacle("joint1", math.radians(50), stiffness, lever=0.5)
    return Simulation(r, cmd, environment=[wall])


@pytest.mark.parametrize("integrator,dt", [("euler", 1e-2), ("rk4", 1e-3)])
def test_stiff_wall_raises_energy_error_with_stable_step(integrator, dt):
    sim = _stiff_wall_sim()
    with pytest.raises(SimulationError) as ei:
        sim.run(1.3, integrator=integrator, dt=dt)
    err = ei.value
    msg = str(err)
    assert "created energy at t =" in msg and "J created" in msg
    # the stiffest element and a stable step: ω = sqrt(K / I_eff) for the 1e9 stop
    assert "stiffness 1e+09 N·m/rad" in msg and "estimated stable step" in msg
    h_eu = float(msg.split("estimated stable step ")[1].split(" s")[0])
    assert 3e-5 < h_eu < 2e-4
    assert 0.4 < err.t < 1.3 and err.partial is not None and not err.partial.complete
    # the run without the check ends with far more kinetic energy than the work put in
    res = sim.run(1.3, integrator=integrator, dt=dt, energy_check="off")
    assert res.kinetic[-1] > 10 * res.work_input[-1]
    assert res.meta["energy_error"] == 0.0          # not checked
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        res = sim.run(1.3, integrator=integrator, dt=dt, energy_check="warn")
    assert res.complete and any("energy balance violated" in str(x.message) for x in w)
    assert res.meta["energy_error"] > 0.05


def test_stiff_wall_at_a_stable_step_passes():
    """The same wall with the step the error suggests: no false alarm, spring energy counted
    as stored (not as work)."""
    sim = _stiff_wall_sim(1e6)
    res = sim.run(1.3, integrator="rk4", dt=2.5e-4, output_dt=1e-3)
    assert res.contact["obstacle.joint1"].max() > 100           # it hit the wall
    assert abs(res.meta["energy_error"]) < 1e-3


@pytest.mark.parametrize("integrator,kw,tol", [
    ("euler", {"dt": 5e-4}, 2e-2), ("rk4", {"dt": 2e-3}, 1e-6),
    ("adaptive", {"output_dt": 0.05}, 1e-6)])
def test_lossless_free_motion_passes_with_drift_below_tolerance(integrator, kw, tol):
    chain = serial_chain_robot(3, seed=2)
    rng = np.random.default_rng(0)
    g = np.abs(chain.transmission.g)
    phi0, dphi0 = rng.uniform(-0.5, 0.5, chain.m) / g / 3, rng.normal(size=chain.m) / g / 3
    res = Simulation(chain).run(4.0, phi0=phi0, dphi0=dphi0, integrator=integrator, **kw)
    e = res.energy
    drift = np.abs(e - e[0]).max() / np.abs(e).max()
    assert drift < tol                                          # energy conserved
    assert abs(res.meta["energy_error"]) < tol                  # and the watchdog sees it
    assert res.meta["energy_tol"] == 0.05 and drift < res.meta["energy_tol"]


@pytest.mark.parametrize("integrator", ["euler", "rk4", "adaptive"])
def test_watchdog_dissipation_is_independent_and_matches(integrator):
    """Friction, efficiency, a PID and gravity: the watchdog's own dissipation (from the
    friction and loss torques) equals Result.dissipated (the residual of the energies and
    the input work); a damped stop does not raise a false alarm."""
    r = prototype_robot(gravity=True).with_effects([
        Viscous(joint="joint1", input="fa", b=0.02),
        Coulomb(joint="joint1", input="va", fc_pos=0.02, fc_neg=0.01),
        Efficiency(joint="joint1", input="va", eta_forward=0.7, eta_backdrive=0.5)])
    pid = PID(["joint1.fa"], lambda t: (np.sin(2 * t), 2 * np.cos(2 * t), 0.0), kp=5.0, ki=1.0,
              kd=0.5)
    kw = {"dt": 5e-4} if integrator != "adaptive" else {"output_dt": 0.01}
    sim = Simulation(r, pid, efficiency="power_flow", smooth=0.05)
    res = sim.run(1.0, integrator=integrator, theta0=[0.2], **kw)
    tol = 0.05 if integrator == "euler" else 1e-3
    assert abs(res.meta["energy_error"]) < tol
    bal = res.meta["energy_balance"]
    assert bal["t"] == pytest.approx(1.0) and bal["dissipated"] > 0.05
    if integrator != "euler":
        # Result's works are trapezoids over the recorded samples (cruder under a ZOH loop)
        assert bal["dissipated"] == pytest.approx(res.dissipated[-1], rel=5e-2)
        assert bal["work_input"] == pytest.approx(res.work_input[-1], rel=5e-2)
    wall = JointObstacle("joint1", 0.3, 5e3, damping=2.0)
    res = Simulation(r, pid, environment=[wall], efficiency="power_flow", smooth=0.05).run(
        1.0, integrator=integrator, theta0=[0.2], **kw)
    assert res.contact["obstacle.joint1"].max() > 0
    assert abs(res.meta["energy_error"]) < tol


def test_radau_and_bdf_complete_the_reproduction():
    """``method="Radau"`` used to raise scipy's 'first_step exceeds bounds'."""
    r = prototype_robot(gravity=True)
    ref = Simulation(r).run(0.5, integrator="rk4", dt=1e-4, theta0=[0.5])
    for method in ("Radau", "BDF"):
        res = Simulation(r).run(0.5, integrator="adaptive", method=method, theta0=[0.5])
        assert res.complete and res.t[-1] == pytest.approx(0.5)
        tol = 1e-6 if method == "Radau" else 1e-4
        np.testing.assert_allclose(res.theta[-1], ref.theta[-1], atol=tol)
        assert abs(res.meta["energy_error"]) < 1e-2
