"""The seed's one-DOF PFVA (Chapter 6 examples, Chapter 7 prototype) as a robot.

Sources and choices (dissertation OCR; illegible values chosen and documented here):

* RSF ρ = 24.27 (Andantex SR-20, Table 6.3, Sec. 7.2.3): g_v = 0.03957, g_f = 0.96043.
* Output link (``urdf/pfva_1dof.urdf``): 5 kg at a radius of gyration of 0.5 m, 1.25 kg·m²
  about the joint (Table 6.3); link length 0.5 m (Example 6.4, footnote 41). Modelled as the
  mass at the tip (own inertia 1e-4 kg·m²), so that the gravity torque is m g L sin θ.
* Total inertia seen at the inputs, I* = Gᵀ I_o G + Π_M (Eq. 6.24):
  I_vf = 0.0511 kg·m² is legible (Example 6.4). I_vv = 0.0383 kg·m² is read from Table 6.3's
  "3.83×10^?" and confirmed by Example 6.4's inertia torque distribution ratio
  τ_f/τ_v = I_vf/I_vv = 1.3362 (0.0511/1.3362 = 0.03824). I_ff = 1.1585 kg·m² is the value
  Table 6.3 prints in the coupling row; it is consistent with the output link alone
  (1.25·g_f² = 1.153) plus a small prime-mover share, so it is taken as I_ff.
  Π_M is what remains after removing the link's reflection; it is split into a gear train
  (I_vf,g, I_vf,g, I_vf,g) carrying the whole coupling and the two prime movers
  (VA ≈ 0.0328, FA ≈ 0.0018 kg·m²); only Π_M's total enters the dynamics.
* Motor limits (Table 6.3): VA 29.42 rad/s, 70.2 rad/s²; FA 83.77 rad/s, 1626.1 rad/s².
  Experiment III: both motors limited to 200 rpm.
* VA timing belt (Sec. 7.2.3, Eq. 7.9–7.11): b_v = 0.4383, used only by the Experiment III
  variant (``belt=True``); Chapter 6's examples have no belt.
* Friction of Example 6.5: continuous Stribeck (Eq. 6.35) on both inputs with b = 0.05
  N·m·s/rad, τ_c = 0.5 N·m, σ = 0.6858 N·m, n = 10, φ̇_c = 0.006 rad/s.
"""

from __future__ import annotations

import math

from .robot import PFVARobot, load_urdf, resource_path
from .transmission import PFVA, InputSpec, rsf_ratios

__all__ = [
    "RSF",
    "VA_BELT",
    "I_VV",
    "I_VF",
    "I_FF",
    "LINK_LENGTH",
    "LIMITS_CH6",
    "RPM",
    "prototype_pfva",
    "prototype_robot",
    "experiment3_null_scale",
    "example_6_5_friction",
]

RSF = 24.27
VA_BELT = 0.4383
I_VV = 0.0383
I_VF = 0.0511
I_FF = 1.1585
LINK_LENGTH = 0.5
#: Table 6.3 limits: velocity [rad/s] and acceleration [rad/s²] per input (va, fa).
LIMITS_CH6 = {"velocity": {"joint1.va": 29.42, "joint1.fa": 83.77},
              "acceleration": {"joint1.va": 70.2, "joint1.fa": 1626.1}}
RPM = 2.0 * math.pi / 60.0
_LINK_INERTIA = 5.0 * 0.5**2 + 1e-4   # about the joint axis, from the URDF [kg·m²]


def prototype_pfva(*, belt: bool = False, rsf: float = RSF,
                   link_inertia: float = _LINK_INERTIA) -> PFVA:
    """The prototype's PFVA spec for ``joint1``.

    Parameters
    ----------
    belt : bool
        Put the 0.4383 timing belt on the VA (Experiment III); Chapter 6 has none.
    rsf : float
        ρ (default 24.27).
    link_inertia : float
        Output inertia about the joint [kg·m²] that the totals I_vv, I_vf, I_ff include.

    Returns
    -------
    PFVA
        With Π_M such that I* = Gᵀ I_o G + Π_M equals (I_vv, I_vf, I_ff) = (0.0383, 0.0511,
        1.1585) kg·m² at ρ = 24.27 without belt. With the belt, the same Π_M is kept (the
        prime movers do not change; the belt changes only the ratio).
    """
    g_v, g_f = (float(x) for x in rsf_ratios(RSF))
    pvv = I_VV - link_inertia * g_v * g_v
    pvf = I_VF - link_inertia * g_v * g_f
    pff = I_FF - link_inertia * g_f * g_f
    c = pvf
    return PFVA(rsf=rsf,
                va=InputSpec(inertia=pvv - c, backend_ratio=VA_BELT if belt else 1.0,
                             efficiency=0.9, backdrive_efficiency=0.69),
                fa=InputSpec(inertia=pff - c, efficiency=0.98, backdrive_efficiency=0.98),
                gear_train=(c, c, c))


def prototype_robot(*, gravity: bool = False, belt: bool = False, rsf: float = RSF
                    ) -> PFVARobot:
    """The 1-DOF PFVA arm (``urdf/pfva_1dof.urdf``) with :func:`prototype_pfva` on joint1.

    Parameters
    ----------
    gravity : bool
        False: no gravity (Examples 6.2–6.4); True: 9.81 m/s² along −x in the joint's plane,
        so θ = 0 hangs down and θ is the angle to the vertical (Example 6.5).
    belt, rsf : see :func:`prototype_pfva`.
    """
    r = load_urdf(resource_path("urdf", "pfva_1dof.urdf"),
                  {"joint1": prototype_pfva(belt=belt, rsf=rsf)}, tool_frame="tip",
                  name="pfva_1dof")
    return r.with_gravity((-9.81, 0.0, 0.0) if gravity else None)


def experiment3_null_scale(rsf: float = RSF) -> float:
    """Null-space speed unit s of Eq. 7.11 for :class:`~pfva_dyn.simulate.NullSpaceVelocity`.

    Eq. 7.11 is illegible. Reading used: the null term is k·s·[−ρ/b_v; 1]/(1+ρ²) with
    s = ρ·(1 rpm), i.e. the VA null speed is k·ρ²/((1+ρ²) b_v) rpm: 113.9 rpm at k = 50,
    which matches the −113.5…−114.5 rpm axis of Fig. 7.16 and the FA at ≈ 2.06 rpm; at the
    "ideal" k = 97 it gives 221 rpm (the text: "corresponding to VA null velocity of 200 rpm").

    Returns
    -------
    float
        s [rad/s].
    """
    return rsf * RPM


def example_6_5_friction(joint: str = "joint1") -> list:
    """Continuous Stribeck friction (Eq. 6.35, seed parameters) on the VA and the FA."""
    from .effects.friction import ContinuousStribeck

    return [ContinuousStribeck(joint=joint, input="va"),
            ContinuousStribeck(joint=joint, input="fa")]
