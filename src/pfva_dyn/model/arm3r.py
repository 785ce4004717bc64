"""The planar 3R PFVA-driven arm of Appendix D and its three RSF design cases (Table D.3).

Geometry and links (Tables D.1–D.2, ``urdf/planar3r.urdf``): L₁ = L₂ = 0.5 m, tool point
0.34 m along link 3, masses 10, 10, 5 kg, centres of mass at half link length, gravity
(0, −g, 0) in the arm's x-y plane.

Design cases (Table D.3): ρ = (255.4, 255.4, 255.4), (1, 1, 1), (255.4, 24.3, 1); design
torques 150, 100, 40 N·m; backdriving efficiencies VA/FA 0.225/0.997 at ρ = 255.4,
0.69/0.988 at ρ = 24.3, 0.995/0.983 at ρ = 1 (the seed takes forward = backdriving); gear-train
inertia 0.0146 kg·m² reflected as 0.0146·g_i·g_j.

Values chosen where the source is illegible (documented choices)
----------------------------------------------------------------
* Links 1 and 2 I_zz = 0.25 kg·m² (printed "2.5×10^?"; 0.25 is close to a slender 10 kg,
  0.5 m rod's mL²/12 = 0.208). Link 3 I_zz = 1.0×10⁻³ (legible); its centre of mass at
  0.17 m (half the tool distance; illegible).
* VA prime-mover inertias: only the mantissas 9.2436, 4.624, 1.261 (case 1) and 9.2436,
  4.6496 (case 3) are legible. The OCR renders 10⁻⁵ as "10°" for the case-3 J2 gear-train
  entry 2.286×10⁻⁵ = 0.0146·0.0395², so case 3 J2 is 4.6496×10⁻⁵ kg·m² (a 3.95 N·m motor);
  motors for 0.585, 0.39 and 0.156 N·m must be smaller, so the case-1 values are taken as
  9.2436×10⁻⁶, 4.624×10⁻⁶, 1.261×10⁻⁶ kg·m² (monotone in rated torque with the legible
  0.0006 kg·m² of a 20 N·m motor).
* Effect on the published figures: none on the static (gravity, load) torques, hence none
  on the hard-spot load-torque steps and the 1131 sensitivity factor; the VA inertias only
  scale the tiny VA acceleration torques of this slow task.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .robot import PFVARobot, load_urdf, resource_path
from .transmission import PFVA, InputSpec, Transmission

__all__ = [
    "JOINTS",
    "DESIGN_TORQUES",
    "CASE_RSF",
    "GEAR_TRAIN_INERTIA",
    "GRAVITY",
    "design_case",
    "transmission",
    "robot",
    "urdf_path",
]

JOINTS = ("joint1", "joint2", "joint3")
DESIGN_TORQUES = np.array([150.0, 100.0, 40.0])   # N·m, Table D.3
GEAR_TRAIN_INERTIA = 0.0146                        # kg·m², Appendix D
GRAVITY = (0.0, -9.81, 0.0)                        # m/s², world frame of Fig. D.1
CASE_RSF = {1: (255.4, 255.4, 255.4), 2: (1.0, 1.0, 1.0), 3: (255.4, 24.3, 1.0)}

# Backdriving (= forward, as the seed assumes) efficiencies VA/FA by RSF (Table D.3).
EFFICIENCY_BY_RSF = {255.4: (0.225, 0.997), 24.3: (0.69, 0.988), 1.0: (0.995, 0.983)}

# Prime-mover inertias [kg·m²] (VA, FA) per joint; see the module docstring for choices.
PRIME_MOVERS = {
    1: ((9.2436e-6, 0.0641), (4.624e-6, 0.0306), (1.261e-6, 0.0014)),
    2: ((0.0141, 0.0141), (0.0018, 0.0018), (0.0006, 0.0006)),
    3: ((9.2436e-6, 0.0641), (4.6496e-5, 0.0282), (0.0006, 0.0006)),
}


def design_case(case: int) -> dict[str, PFVA]:
    """PFVA specs of design case 1, 2 or 3 (Table D.3), keyed by joint name."""
    if case not in CASE_RSF:
        raise ValueError(f"case = {case!r}; expected 1, 2 or 3 (Table D.3)")
    specs = {}
    for j, r, (iv, i_f) in zip(JOINTS, CASE_RSF[case], PRIME_MOVERS[case]):
        ev, ef = EFFICIENCY_BY_RSF[r]
        specs[j] = PFVA(rsf=r,
                        va=InputSpec(inertia=iv, efficiency=ev, backdrive_efficiency=ev),
                        fa=InputSpec(inertia=i_f, efficiency=ef, backdrive_efficiency=ef),
                        gear_inertia=GEAR_TRAIN_INERTIA)
    return specs


def transmission(case: int) -> Transmission:
    """The :class:`Transmission` of design case ``case``."""
    return Transmission(JOINTS, design_case(case))


def urdf_path() -> Path:
    """Path of ``urdf/planar3r.urdf``."""
    return resource_path("urdf", "planar3r.urdf")


def robot(case: int = 3) -> PFVARobot:
    """The Appendix D arm with design case ``case`` (gravity (0, −9.81, 0), tool frame
    ``"tool"``)."""
    return load_urdf(urdf_path(), transmission(case), gravity=GRAVITY, tool_frame="tool",
                     name=f"planar3r-case{case}")
