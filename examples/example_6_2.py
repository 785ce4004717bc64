"""
Example 6.2: the FA disturbed only while the VA accelerates
===========================================================

Example 6.2: VA on a trapezoidal velocity profile, FA at zero torque (no gravity, no
friction, no load): the FA is disturbed through I_vf only during the acceleration phases.

With the VA following the profile, the FA's equation I_vf φ̈_v + I_ff φ̈_f = 0 (Eq. 6.25)
gives φ̈_f = −(I_vf/I_ff) φ̈_v = −3.10 rad/s² while the VA accelerates at 70.2 rad/s², and
φ̈_f = 0 at cruise. Power-flow mode (a) of Table 4.1 while accelerating: VA in, FA and
machine out.

Run: ``python examples/example_6_2.py``.
"""

from __future__ import annotations

import numpy as np

from pfva_dyn.model.prototype import I_FF, I_VF, I_VV, LIMITS_CH6, prototype_robot
from pfva_dyn.simulate import PID, PerInput, Simulation, TorqueCommand, trapezoid

A_VA = LIMITS_CH6["acceleration"]["joint1.va"]   # 70.2 rad/s²
V_VA = LIMITS_CH6["velocity"]["joint1.va"]       # 29.42 rad/s


def run(dt: float = 5e-4) -> dict:
    """Simulate and return the checked numbers."""
    robot = prototype_robot()
    ref = trapezoid(V_VA, A_VA)
    tf = ref.duration
    va = PID(["joint1.va"], ref, kp=400.0, kd=40.0, feedforward=I_VV)   # position loop + ff
    ctrl = PerInput({"joint1.va": va, "joint1.fa": TorqueCommand([0.0, 0.0])})
    res = Simulation(robot, ctrl).run(tf + 0.2, dt=dt)
    t = res.t
    acc = (t > 0.05 * tf) & (t < 0.3 * tf)
    cruise = (t > 0.4 * tf) & (t < 0.6 * tf)
    dec = (t > 0.72 * tf) & (t < 0.95 * tf)
    return {"fa_acc_accel_phase": float(np.mean(res.ddphi[acc, 1])),
            "fa_acc_cruise_max": float(np.abs(res.ddphi[cruise, 1]).max()),
            "fa_acc_decel_phase": float(np.mean(res.ddphi[dec, 1])),
            "fa_acc_expected": -I_VF / I_FF * A_VA,
            "fa_speed_cruise_span": float(np.ptp(res.dphi[cruise, 1])),
            "va_speed_error_max": float(np.abs(res.dphi[:, 0]
                                               - [ref(x)[1] for x in t]).max()),
            "modes_accel": sorted(str(x) for x in set(res.modes["joint1"][acc])), "result": res}


if __name__ == "__main__":
    r = run()
    print(f"FA acceleration while the VA accelerates: {r['fa_acc_accel_phase']:.3f} rad/s² "
          f"(-I_vf/I_ff*a_v = {r['fa_acc_expected']:.3f}); while it decelerates "
          f"{r['fa_acc_decel_phase']:.3f}; at cruise max |.| = {r['fa_acc_cruise_max']:.2e}")
    print(f"FA speed constant at cruise (span {r['fa_speed_cruise_span']:.2e} rad/s); VA "
          f"tracking error max {r['va_speed_error_max']:.3f} rad/s; modes while accelerating "
          f"{r['modes_accel']}")

    # the run: its inputs' speeds and torques, the joint angles and the energy balance.
    import matplotlib.pyplot as plt

    fig = r["result"].figure()   # input speeds and torques, angles, energy balance
    fig.suptitle('Example 6.2: the FA disturbed only while the VA accelerates')
    plt.show()
