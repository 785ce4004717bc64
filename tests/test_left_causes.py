"""Signatures of effects outside the library in a residual (``selection.residuals._causes``):
a delay between the torque and angle channels, backlash at torque reversals, friction drift.
The generated sweeps with each habit are in tests/test_synthetic_habits.py; here each
signature is checked on a residual built to have it, and against the others'."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.diagnose.selection.residuals import _causes, cause_signatures, cause_words

T = np.linspace(0.0, 10.0, 2001)
RNG = np.random.default_rng(0)
TAU = 3.0 * np.sin(2 * np.pi * 0.7 * T) + np.sin(2 * np.pi * 1.9 * T + 0.4)
V = np.cos(2 * np.pi * 0.45 * T + 0.3)


@pytest.mark.parametrize("delay", [0.002, 0.005, -0.004])
def test_a_delay_is_named_with_its_size(delay):
    r = -delay * np.gradient(TAU, T) + 0.002 * RNG.normal(size=T.size)
    c = _causes(r, TAU, V, T)
    assert c["delay_s"] == pytest.approx(delay, rel=0.05)
    assert cause_signatures(c) == ["timing"]
    (w,) = cause_words(c)
    assert f"about {abs(delay) * 1e3:.2g} ms" in w
    assert ("behind" if delay > 0 else "ahead of") in w


def test_friction_drift_and_backlash_are_told_apart():
    drift = 0.3 * np.sign(V) * (T - T.mean()) / np.ptp(T) + 0.01 * RNG.normal(size=T.size)
    assert cause_signatures(_causes(drift, TAU, V, T)) == ["drift"]
    near_zero = np.abs(TAU) < np.quantile(np.abs(TAU), 0.08)
    backlash = np.where(near_zero, 0.5 * RNG.normal(size=T.size), 0.0)
    backlash += 0.01 * RNG.normal(size=T.size)
    assert cause_signatures(_causes(backlash, TAU, V, T)) == ["torque_reversal"]
    white = 0.05 * RNG.normal(size=T.size)
    assert cause_signatures(_causes(white, TAU, V, T)) == []
    # a torque that never changes sign has no reversal to concentrate at
    c = _causes(backlash, np.abs(TAU) + 0.1, V, T)
    assert c["torque_reversal_share"] is None
