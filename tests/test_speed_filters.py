"""An irregular run's columns interpolated onto its grid by one sparse matrix per window
(``long.chunks._blend_matrix``, issue 30) give :func:`~pfva_dyn.diagnose.long.chunks.blend`'s
numbers bit for bit, and so do the filtered columns of such a run (``_filtered_rows``).

Timings are in ``benchmarks/bench_diagnose.py`` (no timed tests).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter

from pfva_dyn.diagnose.long import chunks


@pytest.mark.parametrize("cols", [1, 2, 12, 255])
@pytest.mark.parametrize("explicit_right", [False, True])
def test_blend_matrix_is_blend(cols, explicit_right):
    rng = np.random.default_rng(cols)
    n = 3000
    x = rng.standard_normal((n, cols)) * 10.0 ** rng.integers(-3, 4, cols)
    x[rng.integers(0, n, 50)] = 0.0
    i = np.sort(rng.integers(0, n - 1, 2900))
    w = rng.uniform(0.0, 1.0, i.size)
    w[::7], w[1::11] = 0.0, 1.0          # grid points on a raw sample, either side
    right = np.minimum(i + 1, n - 1) if explicit_right else None
    want = chunks.blend(x, i, w, right)
    got = chunks._blend_matrix(n, i, w, right) @ x
    assert got.shape == want.shape
    assert np.array_equal(got, want)      # bit for bit
    # a column block (a strided view), as the filter's blocks are
    assert np.array_equal(chunks._blend_matrix(n, i, w, right) @ x[:, : max(cols // 2, 1)],
                          chunks.blend(x[:, : max(cols // 2, 1)], i, w, right))


def test_filtered_rows_of_an_irregular_window_are_blend_then_filter(monkeypatch):
    rng = np.random.default_rng(5)
    n, cols = 4000, 40
    x = rng.standard_normal((n, cols)).cumsum(axis=0)
    i = np.sort(rng.integers(0, n - 1, 3900))
    w = rng.uniform(0.0, 1.0, i.size)
    sos = butter(4, 10.0, fs=1000.0, output="sos")
    rows = np.arange(0, i.size, 10)
    monkeypatch.setattr(chunks, "BLOCK_VALUES", 7 * i.size)   # blocks of 7 columns
    got = chunks._filtered_rows(x, sos, 300, rows, (i, w, None))
    want = chunks.filtfilt(sos, chunks.blend(x, i, w), 300)[rows]
    assert np.array_equal(got, want)
