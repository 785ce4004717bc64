"""
Example 6.4: a collision backdrives the torque-limited FA
=========================================================

Example 6.4: VA on a trapezoid by computed torque, FA compensating the coupling torque and
torque-limited; a collision at 50° with a 94,000 N·m/rad obstacle backdrives the FA.

Seed numbers (Sec. 6.3): ρ = 24.27, I_vf = 0.0511 kg·m², VA acceleration 70.219 rad/s², FA
compensation 3.591 N·m; approach speed ≈ 0.375 m/s at the 0.5 m tip; FA backdriven to ≈ −1.5
rad/s; peak output torque 125.757 N·m, i.e. 120.8 N·m on the FA and 4.98 N·m on the VA.

Run: ``python examples/example_6_4.py`` (prints the checked numbers).
"""

from __future__ import annotations

import math

import numpy as np

from pfva_dyn.dynamics import reflected_inertia
from pfva_dyn.model.prototype import I_VF, I_VV, LINK_LENGTH, prototype_robot
from pfva_dyn.simulate import Event, JointObstacle, Simulation, TorqueCommand, trapezoid

A_VA = 70.219       # VA acceleration [rad/s²] (Example 6.4)
V_VA = 29.42        # VA velocity limit [rad/s] (Table 6.3)
K_OB = 94_000.0     # obstacle stiffness [N·m/rad]
THETA_OB = math.radians(50.0)


def run(obstacle: bool = True, dt: float = 1e-4, t_end: float = 1.3) -> dict:
    """Simulate case (ii) (or case (i) with ``obstacle=False``); return the checked numbers."""
    robot = prototype_robot()
    ref = trapezoid(V_VA, A_VA)
    # τ_v = I_vv φ̈_v,d and τ_f = I_vf φ̈_v,d (model-based, external load not modelled)
    cmd = TorqueCommand(lambda t: np.array([I_VV, I_VF]) * ref(t)[2])
    env = [JointObstacle("joint1", THETA_OB, K_OB, lever=LINK_LENGTH)] if obstacle else []
    events = [Event.contact(env[0], robot)] if obstacle else []
    res = Simulation(robot, cmd, environment=env, events=events).run(t_end, dt=dt)
    g_v, g_f = robot.transmission.g
    out = {"fa_compensation_Nm": I_VF * A_VA, "torque_ratio_fa_va": I_VF / I_VV,
           "fa_max_abs_angle_rad": float(np.abs(res.phi[:, 1]).max()),
           "fa_torque_max_Nm": float(res.gamma[:, 1].max()), "result": res}
    if obstacle:
        c = res.contact["obstacle.joint1"]
        ev = res.event("contact")
        k = int(np.argmax(c))
        peak = float(c[k])
        istar = reflected_inertia(robot, ev.phi)       # I* = Gᵀ M G + Π_M
        G = robot.transmission.G
        i_eff = 1.0 / float((G @ np.linalg.solve(istar, G.T))[0, 0])  # felt at the output
        v0 = float((robot.transmission.G @ ev.dphi)[0])
        va_ref = np.array([ref(t)[1] for t in res.t])
        during = (res.t > ev.t) & (res.t < ev.t + 0.05)
        out.update(
            contact_time_s=ev.t, approach_speed_m_s=v0 * LINK_LENGTH,
            peak_output_torque_Nm=peak, peak_time_s=float(res.t[k]),
            peak_fa_share_Nm=g_f * peak, peak_va_share_Nm=g_v * peak,
            impact_estimate_Nm=v0 * math.sqrt(K_OB * i_eff),
            fa_speed_after_rad_s=float(res.dphi[-1, 1]),
            va_speed_change_during_contact=float(np.abs(res.dphi[during, 0]
                                                        - va_ref[during]).max()
                                                 / V_VA),
            fa_modes_during_contact=sorted(str(x) for x in set(res.modes["joint1"][during])),
            seed_split_fa_va=(g_f * 125.757, g_v * 125.757))
    return out


if __name__ == "__main__":
    free = run(obstacle=False)
    print(f"case (i): FA compensation torque I_vf*a_v = {free['fa_compensation_Nm']:.3f} N·m "
          f"(seed 3.591); tau_f/tau_v = {free['torque_ratio_fa_va']:.4f} (seed 1.3362); "
          f"FA stays still: max |phi_f| = {free['fa_max_abs_angle_rad']:.2e} rad")
    r = run()
    print(f"case (ii): contact at t = {r['contact_time_s']:.4f} s, approach speed "
          f"{r['approach_speed_m_s']:.3f} m/s (seed ~0.375)")
    print(f"  peak output torque {r['peak_output_torque_Nm']:.1f} N·m (impact estimate "
          f"v*sqrt(K*I_eff) = {r['impact_estimate_Nm']:.1f}; seed 125.757), split FA "
          f"{r['peak_fa_share_Nm']:.1f} / VA {r['peak_va_share_Nm']:.2f} N·m")
    fa, va = r["seed_split_fa_va"]
    print(f"  seed peak 125.757 N·m splits as FA {fa:.1f} / VA {va:.2f} N·m (seed 120.8 / 4.98)")
    print(f"  FA backdriven, final FA speed {r['fa_speed_after_rad_s']:.3f} rad/s (seed -1.5); "
          f"VA speed deviation during contact {100 * r['va_speed_change_during_contact']:.2f}% "
          f"of its cruise speed; FA active torque stays {r['fa_torque_max_Nm']:.3f} N·m")

    # the run: its inputs' speeds and torques, the joint angles and the energy balance.
    import matplotlib.pyplot as plt

    fig = r["result"].figure()   # input speeds and torques, angles, energy balance
    fig.suptitle('Example 6.4: a collision backdrives the torque-limited FA')
    plt.show()
