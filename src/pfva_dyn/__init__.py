"""pfva-dyn: dynamics of robot arms driven by Parallel Force/Velocity Actuators.

Data flows one way: robot + transmission → dynamics → simulation / diagnosis / studies →
reports.

>>> from pfva_dyn import arm3r, dynamics
>>> robot = arm3r.robot(case=3)             # the Appendix D arm, rho = (255.4, 24.3, 1)
>>> other = robot.with_rsf([24.3, 24.3, 24.3])
"""

from .robot import PFVARobot, example_robot, load_urdf
from .transmission import PFVA, Gear, InputSpec, Transmission, TransmissionError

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
]
