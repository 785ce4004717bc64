"""Standard errors of the least-squares core (:class:`~pfva_dyn.diagnose.selection.GramSolver`).

The parameter stds are the sandwich of the per-channel Grams: each channel with its own
residual variance and the autocorrelation inflation of its own residual. Checked by Monte
Carlo on channels of different noise (white on one, AR(1) on the other): the reported std of
a parameter shared by both channels matches the spread of its estimates over noise draws,
and a parameter on one channel does not see the other channel's noise.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.signal import lfilter

from pfva_dyn.diagnose.library import Candidate
from pfva_dyn.diagnose.selection.gram import GramSolver
from pfva_dyn.diagnose.selection.stats import LocalRuns

N = 4000   # fitting-grid samples
RHO = 0.8  # AR(1) coefficient of the second channel's noise


class _Solver(GramSolver):
    """The least-squares core on given columns and torques (two channels, unit floors);
    unconstrained (its "viscous" column stands for any column: a negative coefficient is
    fitted as such, not held at the physical bound)."""

    _bounded = False

    def __init__(self, cands: dict[str, Candidate], y: np.ndarray) -> None:
        train = np.zeros(N, bool)
        train[: int(0.7 * N)] = True
        self.run_ = SimpleNamespace(fit_index=np.arange(N), cmap=SimpleNamespace(inputs=("a", "b")),
                                    tau_fit=y, train=train, held=~train, white_step=1)
        self.candidates_ = cands
        self.w_ = np.ones(2)
        self._fl = self._fl_held = np.ones(2)
        self._base_fit = np.zeros_like(y)
        self.cond_limit = 1e5
        self._parts = LocalRuns([self])   # one run: its own state
        self._counts = {"train": int(train.sum()), "held": int((~train).sum()), "all": N}
        self._assemble()


def _smooth(rng: np.random.Generator) -> np.ndarray:
    """A slowly varying regressor (AR(1), 0.99), unit std: like a filtered column."""
    x = lfilter([1.0], [1.0, -0.99], rng.normal(size=N + 500))[500:]
    return x / x.std()


def _noise(rng: np.random.Generator) -> np.ndarray:
    """(N, 2) unit-variance noise: white on channel 0, AR(1) with ``RHO`` on channel 1."""
    e1 = lfilter([1.0], [1.0, -RHO], rng.normal(size=N + 200))[200:] * np.sqrt(1 - RHO**2)
    return np.column_stack([rng.normal(size=N), e1])


def _candidates(x: np.ndarray) -> dict[str, Candidate]:
    shared = Candidate("offset", "j", "va", ["s"], (np.stack([x, x], 1)[:, :, None], [0, 1], 2),
                       "")
    own0 = Candidate("offset", "j", "fa", ["a"], (x[:, None, None], [0], 2), "")
    own1 = Candidate("viscous", "j", "fa", ["b"], (x[:, None, None], [1], 2), "")
    return {c.key: c for c in (shared, own0, own1)}


def test_std_of_a_parameter_shared_by_two_channels_matches_its_spread():
    """Monte Carlo over noise draws, one regressor: the reported std is the spread of the
    estimates (within the sampling error of 300 draws and the conservative inflation)."""
    rng = np.random.default_rng(3)
    x = _smooth(rng)
    est, sds = [], []
    for _ in range(300):
        y = np.column_stack([0.5 * x, 0.5 * x]) + _noise(rng)
        s = _Solver(_candidates(x), y)
        f = s._solve(["offset@j.va"])
        est.append(f.theta[0])
        sds.append(f.sd[0])
    spread = float(np.std(est))
    assert np.mean(est) == pytest.approx(0.5, abs=3 * spread / np.sqrt(300))
    # the homoscedastic std with the white channel's inflation would be ≈ 0.5× the spread
    assert 0.85 < float(np.median(sds)) / spread < 1.25


def test_std_on_one_channel_ignores_the_other_channels_noise():
    """A parameter on the white channel gets the white std, whatever the other channel's
    noise; one on the AR(1) channel is inflated by its own autocorrelation."""
    rng = np.random.default_rng(5)
    x = _smooth(rng)
    sd0, sd1, est1 = [], [], []
    for _ in range(200):
        y = np.column_stack([0.2 * x, -0.3 * x]) + _noise(rng)
        s = _Solver(_candidates(x), y)
        sd0.append(s._solve(["offset@j.fa"]).sd[0])
        f1 = s._solve(["viscous@j.fa"])
        sd1.append(f1.sd[0])
        est1.append(f1.theta[0])
    white = 1.0 / np.sqrt(np.sum(x[: int(0.7 * N)] ** 2))   # σ (XᵀX)^-1/2, σ = 1
    assert float(np.median(sd0)) == pytest.approx(white, rel=0.1)
    assert 0.85 < float(np.median(sd1)) / float(np.std(est1)) < 1.25
    assert float(np.median(sd1)) > 2.0 * white
