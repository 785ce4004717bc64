"""The view stage: figures (matplotlib, files) and meshcat scenes of every other stage's results.

* :func:`show` — a live meshcat viewer of a robot playing back a run (returns a
  :class:`Viewer`); :func:`export_html` — the same scene as one standalone, offline HTML
  file; :func:`screenshot` — a PNG of such a file through headless Chromium.
* What can be played back (:func:`playback`): a simulated ``Result``, a ``Measurement``, a
  finishing-task result, a design of a study (:mod:`~.study`), a ``(t, theta)`` trajectory.
* RSF design-study figures (:mod:`~.study_plots`): Pareto scatter matrices, torque
  distributions of chosen designs, RSF profiles, main effects per joint.
"""

from .browser import find_chromium, screenshot
from .html import external_urls
from .overlays import COLORS, MODE_COLORS, OverlayStyle
from .playback import Playback, playback
from .plotting import plot_torque_distribution, write_plots
from .scene import SceneRecorder
from .server import PortInUseError, SceneServer
from .study import design_robot, design_rsf
from .study_plots import (
    plot_design_torques,
    plot_main_effects,
    plot_pareto_matrix,
    plot_rsf_profiles,
    write_study_figures,
)
from .viewer import Scene, Viewer, build_scene, export_html, recorded_scene, show

__all__ = ['plot_torque_distribution', 'write_plots', 'show', 'export_html', 'screenshot',
           'find_chromium', 'build_scene', 'recorded_scene', 'Scene', 'Viewer', 'Playback',
           'playback', 'SceneRecorder', 'SceneServer', 'PortInUseError', 'OverlayStyle',
           'COLORS', 'MODE_COLORS', 'design_robot', 'design_rsf', 'external_urls',
           'plot_pareto_matrix', 'plot_design_torques', 'plot_rsf_profiles', 'plot_main_effects',
           'write_study_figures']
