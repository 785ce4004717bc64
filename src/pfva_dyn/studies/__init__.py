"""The studies stage: tasks and design studies (how to distribute RSF values along an arm).

:mod:`~.tasks` holds the Appendix D finishing task, :mod:`~.cases` the dissertation's three
design cases on it.
"""

from . import tasks
from .cases import PUBLISHED, CaseSummary, design_cases_study, format_summary
from .tasks import FinishingResult, FinishingTask, run_finishing_task

__all__ = ['CaseSummary', 'design_cases_study', 'format_summary', 'PUBLISHED', 'FinishingTask',
           'FinishingResult', 'run_finishing_task', 'tasks']
