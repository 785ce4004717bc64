"""pfva-dyn: dynamics of robot arms driven by Parallel Force/Velocity Actuators.

Data flows one way, one subpackage per stage::

    model, measure  →  dynamics  →  simulate  →  diagnose | studies  →  view  →  bench  →  cli

>>> from pfva_dyn import arm3r, dynamics
>>> robot = arm3r.robot(case=3)             # the Appendix D arm, rho = (255.4, 24.3, 1)
>>> other = robot.with_rsf([24.3, 24.3, 24.3])
"""

import importlib
from typing import Any

# Names are imported when first used (PEP 562), so that ``pfva --version`` and a command's
# ``--help`` do not pay for Pinocchio, matplotlib and the stages they do not use.
_SUBMODULES = {"dynamics": ".dynamics", "kinematics": ".dynamics.kinematics",
               "metrics": ".dynamics.metrics", "arm3r": ".model.arm3r",
               "effects": ".model.effects"}
_FROM_MODEL = ("PFVA", "Gear", "InputSpec", "PFVARobot", "Transmission", "TransmissionError",
               "example_robot", "load_urdf", "resolve_robot")


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        value = importlib.import_module(_SUBMODULES[name], __name__)
    elif name in _FROM_MODEL:
        value = getattr(importlib.import_module(".model", __name__), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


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
