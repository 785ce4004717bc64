"""
Example 6.3: output held, VA/FA speed ratio ≈ −ρ
================================================

Example 6.3: as Example 6.2, with the output held by a load motor (a stiff position loop on
the joint): the FA moves to cancel the VA so that VA/FA speed ratio ≈ −ρ (Fig. 6.15).

The load motor is modelled as a joint torque −K_L θ − B_L θ̇ with K_L = 1e5 N·m/rad and
B_L = 2e3 N·m·s/rad (choice: "rigidly holding the output").

Run: ``python examples/example_6_3.py``.
"""

from __future__ import annotations

import numpy as np

from pfva_dyn.model.prototype import I_VV, LIMITS_CH6, RSF, prototype_robot
from pfva_dyn.simulate import PID, JointLoad, PerInput, Simulation, TorqueCommand, trapezoid

A_VA = LIMITS_CH6["acceleration"]["joint1.va"]
V_VA = LIMITS_CH6["velocity"]["joint1.va"]


def run(dt: float = 2e-4) -> dict:
    """Simulate and return the checked numbers."""
    robot = prototype_robot()
    ref = trapezoid(V_VA, A_VA)
    tf = ref.duration
    va = PID(["joint1.va"], ref, kp=400.0, kd=40.0, feedforward=I_VV)
    ctrl = PerInput({"joint1.va": va, "joint1.fa": TorqueCommand([0.0, 0.0])})
    hold = JointLoad("joint1", lambda t, th, dth: -1e5 * th[0] - 2e3 * dth[0],
                     name="load_motor")
    res = Simulation(robot, ctrl, environment=[hold]).run(tf, dt=dt)
    moving = (res.t > 0.1 * tf) & (res.t < 0.9 * tf)
    ratio = res.dphi[moving, 0] / res.dphi[moving, 1]
    return {"ratio_mean": float(np.mean(ratio)), "ratio_min": float(ratio.min()),
            "ratio_max": float(ratio.max()), "rsf": RSF,
            "output_speed_max": float(np.abs(res.dtheta[:, 0]).max()),
            "va_speed_max": float(np.abs(res.dphi[:, 0]).max()),
            "holding_torque_max": float(np.abs(res.contact["load_motor"]).max()),
            "result": res}


if __name__ == "__main__":
    r = run()
    print(f"VA/FA speed ratio while moving: mean {r['ratio_mean']:.3f}, range "
          f"[{r['ratio_min']:.3f}, {r['ratio_max']:.3f}] (-rho = {-r['rsf']:.2f})")
    print(f"output speed max {r['output_speed_max']:.2e} rad/s while the VA reaches "
          f"{r['va_speed_max']:.2f} rad/s; load-motor torque max {r['holding_torque_max']:.2f} N·m")

    # the run: its inputs' speeds and torques, the joint angles and the energy balance.
    import matplotlib.pyplot as plt

    fig = r["result"].figure()   # input speeds and torques, angles, energy balance
    fig.suptitle('Example 6.3: output held, VA/FA speed ratio ≈ −ρ')
    plt.show()
