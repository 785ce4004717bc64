"""The view stage: figures (matplotlib, files) of every other stage's results."""

from .plotting import plot_torque_distribution, write_plots

__all__ = ['plot_torque_distribution', 'write_plots']
