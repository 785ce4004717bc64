"""Benchmarks of the core against bare Pinocchio, a dense reference and MuJoCo (``pfva bench``).

The runner (:mod:`~.runner`) may import every stage but the CLI; ``benchmarks/run.py`` and
``pfva bench`` call it.
"""

from .runner import (
    ROBOTS,
    SIM_TARGETS,
    TARGETS,
    add_arguments,
    benchmark_robot,
    diagonal_coupling,
    main,
    make_robot,
    measure,
    mujoco_comparison,
    mujoco_mjcf,
    paired_ratio,
    run,
)

__all__ = ['ROBOTS', 'TARGETS', 'SIM_TARGETS', 'add_arguments', 'run', 'main', 'make_robot',
           'measure', 'paired_ratio', 'benchmark_robot', 'mujoco_mjcf', 'diagonal_coupling',
           'mujoco_comparison']
