"""Events located during integration: contacts, speed thresholds, user functions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..model import PFVARobot
from .environment import JointObstacle


@dataclass
class Event:
    """A zero crossing to detect: ``fn(t, phi, dphi) -> float``.

    Parameters
    ----------
    name : str
    fn : callable (t, φ (m,), φ̇ (m,)) → float
    terminal : bool
        Stop the run at the event.
    direction : {0, +1, −1}
        Detect only rising (+1) or falling (−1) crossings; 0 both.
    """

    name: str
    fn: Callable[[float, np.ndarray, np.ndarray], float]
    terminal: bool = False
    direction: int = 0

    @classmethod
    def contact(cls, obstacle: JointObstacle, robot: PFVARobot, *,
                terminal: bool = False) -> Event:
        """Contact onset of a joint obstacle (its gap falls through zero)."""
        obstacle.bind(robot)
        tr = robot.transmission

        def gap(t: float, phi: np.ndarray, dphi: np.ndarray) -> float:
            return obstacle.gap(phi @ tr.G.T + tr.offset)

        return cls(f"contact:{obstacle.name}", gap, terminal, -1)

    @classmethod
    def speed_threshold(cls, robot: PFVARobot, input: str, threshold: float, *,
                        terminal: bool = False) -> Event:
        """|φ̇_input| rises through ``threshold`` [rad/s] (e.g. an FA being backdriven)."""
        k = robot.transmission.index(input)
        return cls(f"speed:{input}>{threshold:g}",
                   lambda t, phi, dphi: abs(dphi[k]) - threshold, terminal, 1)


@dataclass
class EventRecord:
    """A detected event: its name, time [s] and the input state (m,) there."""

    name: str
    t: float
    phi: np.ndarray
    dphi: np.ndarray
