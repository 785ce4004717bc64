"""
Example 6.5: approach, collision, then force control
====================================================

Example 6.5: approach, collision at the 75 N threshold, then 15 N force control, with
continuous Stribeck friction (Eq. 6.35) on both inputs and gravity.

Seed (Sec. 6.4): Phase I — polynomial motion at the output by VA position control, FA holding
zero position with its torque limited to the safe-contact threshold (75 N at the 0.5 m tip);
Phase II — contact; the torque-limited FA is backdriven; when its backdriving speed exceeds
0.4 rad/s, Phase III — the FA is force controlled to 15 N (torque-sensor feedback) while the
VA holds position. The seed's collision happens at ≈ 1.65 s.

Choices (illegible or unstated in the seed): link hanging at θ = 0 (gravity along −x), a
quintic from 0 to 60° in 2.5 s, obstacle at 47° so that contact falls at ≈ 1.65 s, obstacle
stiffness 5,000 N·m/rad with 20 N·m·s/rad damping, FA torque limit g_f·(75 N · 0.5 m), PID
gains below. Integrated with LSODA (the friction law is stiff near zero speed).

Run: ``python examples/example_6_5.py``.
"""

from __future__ import annotations

import math

import numpy as np

from pfva_dyn.model.prototype import I_VV, LINK_LENGTH, example_6_5_friction, prototype_robot
from pfva_dyn.simulate import (
    PID,
    Event,
    ForceControl,
    JointObstacle,
    PerInput,
    Saturate,
    Simulation,
    Switched,
    contact_sensor,
    quintic,
)

F_SAFE = 75.0          # contact-force threshold [N]
F_HOLD = 15.0          # force-control set point [N]
W_SWITCH = 0.4         # FA backdriving speed that starts force control [rad/s]
THETA_OB = math.radians(47.0)


def run(t_end: float = 3.0, output_dt: float = 2e-3) -> dict:
    """Simulate the three phases and return the checked numbers."""
    robot = prototype_robot(gravity=True).with_effects(example_6_5_friction())
    g_v, g_f = robot.transmission.g
    motion = quintic(0.0, math.radians(60.0), 2.5)
    va_ref = lambda t: tuple(x / g_v for x in motion(t))          # noqa: E731
    hold_fa = lambda t: (0.0, 0.0, 0.0)                            # noqa: E731
    obstacle = JointObstacle("joint1", THETA_OB, 5000.0, damping=20.0, lever=LINK_LENGTH)
    va_pid = PID(["joint1.va"], va_ref, kp=300.0, ki=200.0, kd=20.0, feedforward=I_VV)
    fa_pid = PID(["joint1.fa"], hold_fa, kp=2000.0, kd=60.0)
    fa_limit = g_f * F_SAFE * LINK_LENGTH
    phase1 = Saturate(PerInput({"joint1.va": va_pid, "joint1.fa": fa_pid}),
                      {"joint1.fa": fa_limit})
    held: dict[str, float] = {}

    def backdriven(t: float, phi: np.ndarray, dphi: np.ndarray) -> bool:
        if abs(dphi[1]) > W_SWITCH:
            held["va"], held["t"] = float(phi[0]), t
            return True
        return False

    va_hold = PID(["joint1.va"], lambda t: (held.get("va", 0.0), 0.0, 0.0), kp=300.0,
                  ki=200.0, kd=20.0)
    # gravity share at the FA, from the link model (5 kg at 0.5 m)
    grav = lambda th: 5.0 * 9.81 * LINK_LENGTH * math.sin(th)     # noqa: E731
    tr = robot.transmission
    sim = Simulation(robot, None, environment=[obstacle],
                     events=[Event.contact(obstacle, robot),
                             Event.speed_threshold(robot, "joint1.fa", W_SWITCH)])
    sensor = contact_sensor(sim, "obstacle.joint1.force")
    fa_force = ForceControl("joint1.fa", F_HOLD, sensor, feedforward=g_f * LINK_LENGTH,
                            kp=g_f * LINK_LENGTH * 0.5, ki=g_f * LINK_LENGTH * 10.0,
                            kv=3.0)

    class GravityComp:
        def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
            th = float(phi @ tr.G[0])
            return np.array([0.0, g_f * grav(th)])

    from pfva_dyn.simulate import Sum

    phase3 = PerInput({"joint1.va": va_hold,
                       "joint1.fa": Sum(fa_force, GravityComp())})
    ctrl = Switched([("approach", phase1), ("force", phase3)], [backdriven])
    sim.set_controller(ctrl)
    res = sim.run(t_end, integrator="adaptive", output_dt=output_dt, rtol=1e-7, atol=1e-9)
    f = res.contact["obstacle.joint1.force"]
    ev = res.event("contact")
    t_sw = held.get("t", float("nan"))
    after = res.t > t_sw + 0.8
    approach = res.t < ev.t - 0.05
    err_out = res.theta[approach, 0] - np.array([motion(t)[0] for t in res.t[approach]])
    return {"contact_time_s": ev.t, "switch_time_s": t_sw,
            "peak_force_N": float(f.max()), "fa_torque_limit_Nm": fa_limit,
            "fa_torque_max_phase1_Nm": float(np.abs(res.gamma[res.t < t_sw, 1]).max()),
            "force_final_mean_N": float(np.mean(f[after])),
            "force_final_std_N": float(np.std(f[after])),
            "approach_output_error_max_deg": float(np.degrees(np.abs(err_out).max())),
            "fa_speed_at_switch": float(np.interp(t_sw, res.t, res.dphi[:, 1])),
            "energy_dissipated_J": float(res.dissipated[-1]), "result": res}


if __name__ == "__main__":
    r = run()
    print(f"contact at t = {r['contact_time_s']:.3f} s (seed ~1.65 s); output position error "
          f"during the approach max {r['approach_output_error_max_deg']:.3f} deg")
    print(f"FA torque limited to {r['fa_torque_limit_Nm']:.2f} N·m (75 N at the tip): max "
          f"{r['fa_torque_max_phase1_Nm']:.2f} N·m; backdriven past 0.4 rad/s at t = "
          f"{r['switch_time_s']:.3f} s; peak contact force {r['peak_force_N']:.1f} N")
    print(f"force control: contact force {r['force_final_mean_N']:.2f} ± "
          f"{r['force_final_std_N']:.2f} N (set point 15 N)")

    # the run: its inputs' speeds and torques, the joint angles and the energy balance.
    import matplotlib.pyplot as plt

    fig = r["result"].figure()   # input speeds and torques, angles, energy balance
    fig.suptitle('Example 6.5: approach, collision, then force control')
    plt.show()
