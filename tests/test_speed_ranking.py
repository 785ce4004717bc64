"""The ranking's fast paths (issue 30) give the numbers of the loops they replace.

* :func:`~pfva_dyn.diagnose.selection.stats.inflation`: a short residual's lag products in
  one ``np.correlate`` against the lag-by-lag dot products (the same variance inflation, to
  rounding, on residuals of every colour and length, the break at the first ρ ≤ 0.05 alike);
* ``GramSolver._fits_times`` (the training residuals of many fits at once) against each
  fit's ``_columns_times``;
* ``GramSolver._collinear_with`` (each added group's pseudo-inverse, kept) against a
  ``lstsq`` per group;
* :func:`~pfva_dyn.diagnose.selection.bounds.within_bounds` against
  :func:`~pfva_dyn.diagnose.selection.bounds.violations` candidate by candidate.

Timings are in ``benchmarks/bench_diagnose.py`` (no timed tests).
"""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.diagnose.selection import stats
from pfva_dyn.diagnose.selection.bounds import bounded, violations, within_bounds


def _inflation_lag_by_lag(r: np.ndarray, lags: int = 50) -> float:
    """The variance inflation as it was computed: one dot product per lag."""
    if r.size < 4:
        return 1.0
    x = r - r.mean()
    d = float(x @ x)
    if d == 0:
        return 1.0
    s = 0.0
    for k in range(1, min(lags, x.size - 1)):
        rho = float(x[:-k] @ x[k:]) / d
        if rho <= 0.05:
            break
        s += rho
    return 1.0 + 2.0 * s


@pytest.mark.parametrize("n", [3, 4, 5, 7, 52, 182, stats.LAGS_AT_ONCE, stats.LAGS_AT_ONCE + 1,
                               3000])
@pytest.mark.parametrize("a", [0.0, 0.6, 0.95, 1.0])
@pytest.mark.parametrize("lags", [50, 3, 1])
def test_inflation_is_the_lag_by_lag_sum(n, a, lags):
    rng = np.random.default_rng(n + int(100 * a))
    e = rng.standard_normal(n)
    r = np.zeros(n)
    for t in range(n):   # AR(1) of coefficient a: ρ_k = a^k, the sum stops at a^k ≤ 0.05
        r[t] = (a * r[t - 1] if t else 0.0) + e[t]
    want = _inflation_lag_by_lag(r, lags)
    assert stats.inflation(r, lags) == pytest.approx(want, rel=1e-12)
    if a == 0.95 and n >= 182 and lags == 50:
        assert want > 5.0   # (a residual whose sum runs over many lags)


def test_inflation_of_constant_and_alternating_residuals():
    assert stats.inflation(np.full(100, 2.5)) == 1.0
    alt = np.tile([1.0, -1.0], 60)   # ρ_1 = −1: stops at once
    assert stats.inflation(alt) == _inflation_lag_by_lag(alt) == 1.0


@pytest.fixture(scope="module")
def laddered():
    """An Identifier after three rungs on a generated planar 3R run (Stribeck friction and
    an offset hidden)."""
    from pfva_dyn.diagnose import Identifier, generate, prepare
    from pfva_dyn.model import arm3r
    from pfva_dyn.model import effects as fx
    from pfva_dyn.model.effects import Offset

    robot = arm3r.robot(case=3)
    hidden = [fx.Stribeck("joint2", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15),
              Offset("joint1", "fa", 0.3)]
    meas, _ = generate(robot, hidden, duration=6.0, dt=2e-3, seed=3)
    ident = Identifier(robot).fit(prepare(meas, robot, cutoff_hz=10.0, held_out=0.3))
    ident.ladder(3)
    assert len(ident.added_) >= 2
    return ident


def _candidate_fits(ident):
    added = list(ident.added_)
    out = []
    for key, c in ident.candidates_.items():
        if key in added or c.structural or not c.width:
            continue
        keys = added + [key]
        f = ident._solve(keys, full=False)
        touched = sorted({int(ch) for k in keys for ch in ident.candidates_[k].channels})
        out.append((keys, f.theta, touched))
    return out


def test_fits_times_is_each_fits_prediction(laddered):
    ident = laddered
    fits = _candidate_fits(ident)
    assert len(fits) > 10
    (state,) = ident._runs.states   # (the run's state holds its columns)
    got = state._fits_times(fits)
    for i, (keys, theta, channels) in enumerate(fits):
        want = state._columns_times(keys, theta, channels=channels)
        for k in channels:
            scale = max(float(np.abs(want[:, k]).max()), 1e-300)
            assert np.abs(got[k][:, i] - want[:, k]).max() <= 1e-12 * scale, (keys[-1], k)


def test_collinear_with_is_the_lstsq_of_each_group(laddered):
    ident = laddered
    added = list(ident.added_)
    At = ident._At
    seen = 0
    for key, c in ident.candidates_.items():
        if key in added or c.structural or not c.width:
            continue
        ic = ident._idx([key])
        want = []
        for o in added:
            io = ident._idx([o])
            sol = np.linalg.lstsq(At[io[:, None], io], At[io[:, None], ic], rcond=1e-12)[0]
            cc = At[ic, ic]
            expl = np.einsum("ij,ij->j", At[io[:, None], ic], sol) / np.where(cc > 0, cc, 1)
            if np.any(expl > 0.99):
                want.append(o)
        assert ident._collinear_with(key, added) == want, key
        seen += bool(want)
    assert ident._collinear_with(next(iter(ident.candidates_)), []) == []
    assert seen > 0   # (candidates collinear with an added group: the test judges some)


def test_within_bounds_is_no_violation(laddered):
    ident = laddered
    rng = np.random.default_rng(0)
    plan: dict = {}
    judged = {True: 0, False: 0}
    for keys, theta, _ in _candidate_fits(ident):
        for th in (theta, theta * rng.choice([-1.0, 1.0], theta.size)):
            want, off = True, 0
            for key in keys:
                c = ident.candidates_[key]
                if bounded(c) and violations(c, th[off : off + c.width], ident._reach(c))[0].any():
                    want = False
                off += c.width
            assert within_bounds(ident.candidates_, keys, th, ident._reach, plan) is want
            judged[want] += 1
    assert judged[True] > 0 and judged[False] > 0
