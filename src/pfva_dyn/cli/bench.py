"""``pfva bench``: the benchmarks of :mod:`pfva_dyn.bench`."""

from __future__ import annotations

from ..bench import add_arguments, run

__all__ = ["add_arguments", "run"]
