"""The measure stage: the measurement file format (``shared/design/measurement-format.md``).

:mod:`~.format` holds :class:`Measurement` and its validation, :mod:`~.columns` the column
maps that bring a user's files onto the format, :mod:`~.io` reading and writing (CSV,
whitespace tables, Parquet), :mod:`~.signals` resampling, zero-phase filters and derivative
estimates, :mod:`~.habits` torque columns that are no raw sensor signal (stored low-passed, on
a grid). Nothing here imports another pfva_dyn stage.
"""

from .._atomic import atomic_write, check_writable, temp_path
from .channels import (
    check_length,
    check_run_columns,
    half_logged,
    magnitude_notes,
    unread_columns,
    unread_message,
    warn_doubtful,
)
from .columns import (
    PANDA_GAZ2019_MAP,
    ColumnMap,
    ColumnSpec,
    FileSpec,
    load_column_map,
    panda_gaz2019_map,
)
from .format import (
    DEGREES_MAX_ABS_Q,
    Measurement,
    MeasurementError,
    MissingChannelError,
    check_channels,
    looks_like_degrees,
    require,
    required_channels,
    uniform_dt,
    validate,
)
from .habits import SensorHabits, grid_step, habit_notes, sensor_habits
from .io import read_measurement, write_measurement
from .signals import estimate_derivatives, filter_columns, resample
from .units import motor_side_degrees

__all__ = ['atomic_write', 'check_writable', 'temp_path', 'motor_side_degrees',
           'ColumnMap', 'ColumnSpec', 'DEGREES_MAX_ABS_Q', 'FileSpec', 'Measurement',
           'MeasurementError', 'MissingChannelError', 'PANDA_GAZ2019_MAP', 'check_channels',
           'estimate_derivatives', 'filter_columns', 'load_column_map', 'looks_like_degrees',
           'panda_gaz2019_map', 'read_measurement', 'require', 'required_channels', 'resample',
           'uniform_dt', 'validate', 'write_measurement', 'half_logged', 'magnitude_notes',
           'unread_columns', 'unread_message', 'check_run_columns',
           'warn_doubtful', 'check_length', 'SensorHabits', 'sensor_habits', 'habit_notes',
           'grid_step']
