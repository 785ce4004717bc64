"""State estimation: from a measured run to states, torques and noise on one fitting grid.

PySINDy's *differentiation* stage, in the order a run goes through it:

* :mod:`.preparation`: :func:`prepare` (resampling, derivatives, filters, the held-out split,
  several runs as segments) into a :class:`PreparedRun`; :class:`ChannelMap` maps robot inputs
  to measurement columns and units;
* :mod:`.sensors`: what the sensors tell by themselves (encoder resolution and jitter,
  torque-sensor noise, the fusion of PFVA output encoders);
* :mod:`.estimation`: smoothing differentiators, the data-driven cutoff, the filter's
  settling length, irregular sampling;
* :mod:`.noise`: the noise floor per channel (what a perfect model would still leave), bias
  and the verdict.
"""

from . import estimation, noise, sensors
from .estimation import (
    SMOOTHERS,
    StateEstimate,
    default_cutoff,
    estimate_states,
    excitation_bandwidth,
    noise_gains,
    settling_length,
    smooth_derivatives,
)
from .noise import bias, noise_floor, rows_floor, verdict
from .preparation import ChannelMap, PreparedRun, handover, prepare, spilled, split_time
from .sensors import JITTER_FACTOR, encoder_resolution, fuse_output_encoders, raw_noise_std

__all__ = [
    "ChannelMap",
    "PreparedRun",
    "prepare",
    "spilled",
    "handover",
    "split_time",
    "estimation",
    "noise",
    "sensors",
    "SMOOTHERS",
    "StateEstimate",
    "default_cutoff",
    "estimate_states",
    "excitation_bandwidth",
    "noise_gains",
    "settling_length",
    "smooth_derivatives",
    "noise_floor",
    "rows_floor",
    "bias",
    "verdict",
    "JITTER_FACTOR",
    "encoder_resolution",
    "fuse_output_encoders",
    "raw_noise_std",
]
