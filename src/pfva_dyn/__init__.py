"""pfva-dyn: dynamics of robot arms driven by Parallel Force/Velocity Actuators.

Data flows one way, one subpackage per stage::

    model, measure  →  dynamics  →  simulate  →  diagnose | studies  →  view  →  bench  →  cli

>>> from pfva_dyn import arm3r, dynamics
>>> robot = arm3r.robot(case=3)             # the Appendix D arm, rho = (255.4, 24.3, 1)
>>> other = robot.with_rsf([24.3, 24.3, 24.3])
"""

from . import dynamics
from .dynamics import kinematics, metrics
from .model import (
    PFVA,
    Gear,
    InputSpec,
    PFVARobot,
    Transmission,
    TransmissionError,
    arm3r,
    effects,
    example_robot,
    load_urdf,
    resolve_robot,
)

__version__ = "0.1.0"

__all__ = [
    "PFVA",
    "Gear",
    "InputSpec",
    "Transmission",
    "TransmissionError",
    "PFVARobot",
    "load_urdf",
    "example_robot",
    "resolve_robot",
    "arm3r",
    "dynamics",
    "effects",
    "kinematics",
    "metrics",
]
