"""The studies stage: tasks and design studies (how to distribute RSF values along an arm).

:mod:`~.tasks` holds the Appendix D finishing task, :mod:`~.cases` the dissertation's three
design cases on it. RSF distribution studies (``pfva study rsf``): :mod:`~.catalog`
(actuators per ρ and design torque), :mod:`~.space` (grids and ranges), :mod:`~.taskdata`
(a task's joint-space signals, computed once), :mod:`~.objectives` (every design by
vectorized arithmetic), :mod:`~.study` (:class:`Study`), :mod:`~.runner` (chunks on a local
pool or Dask, resumable), :mod:`~.optimize` (NSGA-II), :mod:`~.pareto` (exact non-dominated
filter, chunk by chunk), :mod:`~.constraints` (limits, ``feasible``, the binding constraint),
:mod:`~.finish` (flags and summary in two passes over the chunks), :mod:`~.analysis`.
"""

from . import analysis, catalog, constraints, objectives, pareto, runner, taskdata, tasks
from .cases import PUBLISHED, CaseSummary, design_cases_study, format_summary
from .catalog import Catalog, CatalogError, andantex_catalog, default_catalog
from .constraints import Constraint, evaluate_constraints, parse_constraints
from .objectives import OBJECTIVES, PER_JOINT, DesignModel, TaskData, design_torques, evaluate
from .optimize import OptimizationResult, optimize
from .pareto import FrontMerger, dominates_or_matches, pareto_mask
from .runner import StudyError
from .space import DesignSpace, DesignSpaceError
from .study import (
    DEFAULT_PARETO,
    FLAGS,
    Study,
    StudyResult,
    design_label,
    design_rsf_of,
    load_design,
    load_result,
    study_from_folder,
)
from .taskdata import file_task_data, finishing_task_data, fourier_task_data, joint_task_data
from .tasks import FinishingResult, FinishingTask, run_finishing_task

__all__ = ['CaseSummary', 'design_cases_study', 'format_summary', 'PUBLISHED', 'FinishingTask',
           'FinishingResult', 'run_finishing_task', 'tasks',
           'Catalog', 'CatalogError', 'default_catalog', 'andantex_catalog', 'OBJECTIVES',
           'PER_JOINT', 'DesignModel', 'TaskData', 'design_torques', 'evaluate', 'optimize',
           'OptimizationResult', 'pareto_mask', 'dominates_or_matches', 'StudyError',
           'DesignSpace', 'DesignSpaceError', 'Study', 'StudyResult', 'DEFAULT_PARETO',
           'load_result', 'load_design', 'finishing_task_data', 'fourier_task_data',
           'file_task_data', 'joint_task_data', 'analysis', 'catalog', 'objectives', 'pareto',
           'runner', 'taskdata', 'constraints', 'Constraint', 'parse_constraints',
           'evaluate_constraints', 'FrontMerger', 'design_label', 'design_rsf_of',
           'study_from_folder', 'FLAGS']
