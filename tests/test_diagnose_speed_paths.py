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


def test_figures_drawn_side_by_side_are_those_drawn_here(monkeypatch):
    """The report's figures, half drawn in a forked process (report._raster.side_by_side),
    are the figures drawn all in this process: the same ids, records and PNG bytes; a child
    that fails is replaced by drawing its half here."""
    import importlib

    from pfva_dyn.diagnose import Identifier, generate, prepare
    from pfva_dyn.model import arm3r
    from pfva_dyn.model import effects as fx

    figures = importlib.import_module("pfva_dyn.diagnose.report.figures")
    raster = importlib.import_module("pfva_dyn.diagnose.report._raster")
    if not raster.can_fork():
        pytest.skip("no fork here (platform, one core, or other threads running)")
    monkeypatch.setattr(raster, "idle_core", lambda: True)   # (whatever the machine's load)
    R3 = arm3r.robot(case=3)
    m, _ = generate(R3, [fx.Coulomb("joint1", "va", 0.3, 0.3)], duration=5.0, dt=2e-3, seed=8)
    ident = Identifier(R3).fit(prepare(m, R3, held_out=0.3))
    ident.ladder(1)
    forked = figures.figures(ident)
    monkeypatch.setattr(raster, "can_fork", lambda: False)
    here = figures.figures(ident)
    assert [f.id for f in forked] == [f.id for f in here]
    assert {"autocorrelation", "cross_correlation", "residual_time"} <= {f.id for f in here}
    for a, b in zip(forked, here):
        assert a == b, a.id   # (the dataclass: every field, the PNG's base64 included)
    monkeypatch.setattr(raster, "can_fork", lambda: True)
    monkeypatch.setattr(raster, "_draw_second", lambda: 1 / 0)   # the child fails
    assert figures.figures(ident) == here

    class NoFork:   # the fork itself fails
        def __init__(self, *a, **k):
            pass

        def submit(self, *a, **k):
            raise OSError("no processes left")

        def shutdown(self, wait=True):
            pass

    import concurrent.futures

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", NoFork)
    assert figures.figures(ident) == here
