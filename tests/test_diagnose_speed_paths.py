"""The fast paths of the diagnosis (issue 30) give the numbers of the code they replace, bit
for bit: the zero-phase filter against ``scipy.signal.sosfiltfilt``.

The timings are in ``benchmarks/bench_diagnose.py`` (not here: no timed tests).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from pfva_dyn.diagnose.long.chunks import zero_phase


@pytest.mark.parametrize("fc,fs", [(1.52, 1000.0), (10.0, 1000.0), (3.0, 100.0)])
@pytest.mark.parametrize(
    "shape,pad",
    [
        ((4000,), 3000),
        ((4000, 1), 2000),
        ((4000, 2), 1500),
        ((3000, 12), 700),
        ((2041, 63), 24),
        ((3000, 3, 4), 500),
        ((300, 2), 0),
        ((50,), 49),
    ],
)
def test_zero_phase_is_sosfiltfilt(fc, fs, shape, pad):
    sos = butter(4, fc, fs=fs, output="sos")
    x = np.random.default_rng(len(shape) * 1000 + pad).standard_normal(shape)
    want = sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=pad)
    got = zero_phase(sos, x, pad)
    assert got.shape == want.shape
    assert np.array_equal(got, want)   # bit for bit
    # the input is not changed, and a strided view filters alike
    assert np.array_equal(zero_phase(sos, x[::-1], pad),
                          sosfiltfilt(sos, x[::-1], axis=0, padtype="odd", padlen=pad))


def test_zero_phase_errors_are_scipys():
    sos = butter(2, 5.0, fs=100.0, output="sos")
    with pytest.raises(ValueError, match="padlen"):
        zero_phase(sos, np.zeros(10), 10)   # padlen not below the length: sosfiltfilt's error
    # integer input: sosfiltfilt's own conversion, the same numbers
    xi = np.arange(40) % 7
    assert np.array_equal(zero_phase(sos, xi, 5),
                          sosfiltfilt(sos, xi, axis=0, padtype="odd", padlen=5))
