"""Shared by the tests of the diagnosis's candidate kinds: the ladder on a generated run."""

from __future__ import annotations

from typing import Any

from pfva_dyn.diagnose import Identifier, generate, prepare


def generated_ladder(robot: Any, hidden: Any, seed: int, seconds: float, *,
                     max_rungs: int = 6, habits: Any = None) -> Any:
    """The :class:`~pfva_dyn.diagnose.Identifier` after its ladder on a run of ``robot`` with
    the ``hidden`` effects (and the log's ``habits``) generated at a 2 ms step for
    ``seconds`` s, the last 30 % held out."""
    m, _ = generate(robot, hidden, duration=seconds, dt=2e-3, seed=seed, habits=habits)
    ident = Identifier(robot, max_rungs=max_rungs).fit(prepare(m, robot, held_out=0.3))
    ident.ladder()
    return ident
