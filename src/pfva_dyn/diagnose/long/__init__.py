"""Long runs in pieces: the full-rate arrays in scratch files, the columns in time chunks.

The first room of a diagnosis is the one every later stage stands on when a run is long:

* :mod:`.scratch`: a prepared run's full-rate states and torques written once to scratch
  files and mapped back read-only (:class:`Scratch`), read window by window, their pages given
  back after use (:func:`release`), fitting-grid rows read in pieces (:func:`take`);
* :mod:`.chunks`: columns evaluated, low-passed and sampled on the fitting grid chunk by
  chunk (:func:`grid_columns`, :func:`lowpass`), equal to the whole-run result to rounding.
"""

from . import chunks, scratch
from .chunks import (
    DEFAULT_CHUNK,
    blend,
    filtfilt,
    filtfilt_columns,
    grid_columns,
    lowpass,
    overlap_samples,
    segments_of,
    sparse_columns,
    sparse_on_grid,
    windows,
)
from .scratch import (
    FIELDS,
    SPILL_BYTES,
    SPILL_WORDS,
    Columns,
    Scratch,
    drop,
    mapped,
    read,
    read_store,
    release,
    rows_product,
    spill_record,
    spill_wanted,
    spill_words,
    take,
)

__all__ = [
    "chunks",
    "scratch",
    "DEFAULT_CHUNK",
    "blend",
    "filtfilt",
    "filtfilt_columns",
    "grid_columns",
    "lowpass",
    "overlap_samples",
    "segments_of",
    "sparse_columns",
    "sparse_on_grid",
    "windows",
    "FIELDS",
    "SPILL_BYTES",
    "SPILL_WORDS",
    "Columns",
    "Scratch",
    "drop",
    "mapped",
    "read",
    "read_store",
    "release",
    "rows_product",
    "spill_record",
    "spill_wanted",
    "spill_words",
    "take",
]
