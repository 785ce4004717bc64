"""
Experiment III: both inputs in velocity mode with null-space speeds
===================================================================

Experiment III (Sec. 7.2.3): both inputs in velocity mode with null-space speeds.

Output velocity: a 0.25 rpm amplitude sinusoid at 0.1 Hz; ρ = 24.27, VA timing belt 0.4383
(gross FA/VA scaling 55.367), motor limits 200 rpm, null-space scaling k = 50. Alone, the VA
would need 13.75 rpm (55 × 0.25) and the FA 0.26 rpm; with the null-space speeds both run
about 10× faster and never cross zero speed (Fig. 7.16).

The null term of Eq. 7.11 is illegible; see
:func:`pfva_dyn.model.prototype.experiment3_null_scale` for the reading (VA ≈ −113.9 rpm at k = 50).
Each motor runs a velocity PI loop (gains chosen here, not from the seed).

Run: ``python examples/experiment_3.py``.
"""

from __future__ import annotations

import math

import numpy as np

from pfva_dyn.model.prototype import RPM, RSF, VA_BELT, experiment3_null_scale, prototype_robot
from pfva_dyn.simulate import Limits, NullSpaceVelocity, Simulation

AMP = 0.25 * RPM       # output velocity amplitude [rad/s]
FREQ = 0.1             # [Hz]
K_NULL = 50.0


def run(t_end: float = 10.0, dt: float = 1e-3, k: float = K_NULL) -> dict:
    """Simulate one period (10 s) and return the checked numbers."""
    robot = prototype_robot(belt=True)

    def thd(t: float) -> np.ndarray:
        return np.array([AMP * math.sin(2 * math.pi * FREQ * t)])

    ctrl = NullSpaceVelocity(thd, k, experiment3_null_scale(), kp=[0.5, 20.0],
                             ki=[10.0, 400.0])
    lim = Limits(velocity=200 * RPM)
    sim = Simulation(robot, ctrl, limits=lim)
    res = sim.run(t_end, dphi0=ctrl.desired(0.0), integrator="euler", dt=dt)
    gross = RSF / VA_BELT
    # Each motor alone (the other still): θ̇ = g_v b_v φ̇_v, resp. θ̇ = g_f φ̇_f. The seed's
    # "13.75 (= 55 x 0.25) rpm" for the VA applies the gross scaling ρ/b_v to the output speed,
    # which drops the factor (1 + ρ)/ρ; the exact figure is 14.41 rpm.
    alone_va = AMP / robot.transmission.g[0]
    alone_fa = AMP / robot.transmission.g[1]
    va_rpm = res.dphi[:, 0] / RPM
    fa_rpm = res.dphi[:, 1] / RPM
    thd_all = np.array([thd(t)[0] for t in res.t])
    return {"gross_ratio": gross, "va_alone_rpm": alone_va / RPM, "fa_alone_rpm": alone_fa / RPM,
            "va_rpm_range": (float(va_rpm.min()), float(va_rpm.max())),
            "fa_rpm_range": (float(fa_rpm.min()), float(fa_rpm.max())),
            "va_factor": float(np.abs(va_rpm).min() / (alone_va / RPM)),
            "fa_factor": float(np.abs(fa_rpm).min() / (alone_fa / RPM)),
            "va_crosses_zero": bool(va_rpm.min() < 0 < va_rpm.max()),
            "fa_crosses_zero": bool(fa_rpm.min() < 0 < fa_rpm.max()),
            "output_rms_error_rpm": float(np.sqrt(np.mean((res.dtheta[:, 0] - thd_all) ** 2))
                                          / RPM),
            "va_rms_error_rpm": float(np.sqrt(np.mean(
                (res.dphi[:, 0] - np.array([ctrl.desired(t)[0] for t in res.t])) ** 2)) / RPM),
            "result": res}


if __name__ == "__main__":
    r = run()
    print(f"gross FA/VA scaling rho/b_v = {r['gross_ratio']:.3f} (seed 55.367); alone: VA "
          f"{r['va_alone_rpm']:.2f} rpm, FA {r['fa_alone_rpm']:.3f} rpm (seed ~13.75, 0.25)")
    print(f"with k = {K_NULL:g}: VA {r['va_rpm_range'][0]:.2f}..{r['va_rpm_range'][1]:.2f} rpm, "
          f"FA {r['fa_rpm_range'][0]:.3f}..{r['fa_rpm_range'][1]:.3f} rpm")
    print(f"  min speed / single-input peak speed: VA {r['va_factor']:.1f}x, FA "
          f"{r['fa_factor']:.1f}x (seed: about 10x); zero crossings: VA {r['va_crosses_zero']}, "
          f"FA {r['fa_crosses_zero']}")
    print(f"  output velocity RMS error {r['output_rms_error_rpm']:.4f} rpm; VA tracking RMS "
          f"error {r['va_rms_error_rpm']:.3f} rpm")

    # the run: its inputs' speeds and torques, the joint angles and the energy balance.
    import matplotlib.pyplot as plt

    fig = r["result"].figure()   # input speeds and torques, angles, energy balance
    fig.suptitle('Experiment III: both inputs in velocity mode with null-space speeds')
    plt.show()
