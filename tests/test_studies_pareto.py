"""The exact non-dominated filter against brute force: a 20,000-design study table, random
tables with ties, duplicated rows and NaN (hypothesis), and the chunk-by-chunk merge equal
to the whole-table front."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pfva_dyn.model import example_robot
from pfva_dyn.studies import DesignSpace, FrontMerger, Study, pareto_mask
from pfva_dyn.studies.pareto import to_minimization


def brute(values, senses):
    """Row i is on the front iff it is finite and no row is <= everywhere and < somewhere."""
    F = to_minimization(values, senses)
    ok = np.all(np.isfinite(F), axis=1)
    out = np.zeros(len(F), dtype=bool)
    G = F[ok]
    idx = np.flatnonzero(ok)
    for a in range(0, len(idx), 1024):            # all pairs, 1024 candidates at a time
        f = F[idx[a: a + 1024]]
        le = np.ones((len(f), len(G)), dtype=bool)
        lt = np.zeros((len(f), len(G)), dtype=bool)
        for c in range(F.shape[1]):
            le &= G[None, :, c] <= f[:, None, c]
            lt |= G[None, :, c] < f[:, None, c]
        out[idx[a: a + 1024]] = ~np.any(le & lt, axis=1)
    return out


@pytest.fixture(scope="module")
def panda_table():
    """20,000 Panda designs of a 5-value grid on a short Fourier task: real objective
    columns, with the ties a grid makes (e.g. coupling_max equal over many designs)."""
    robot = example_robot("panda")
    space = DesignSpace.grid([1, 5, 24.3, 100, 255.4], robot.joint_names)
    study = Study(robot, "fourier", space, samples=200, extrapolate=True)
    return study.evaluate(space.designs(30000, 50000))


@pytest.mark.parametrize("cols, senses", [
    (["fa_share", "peak_torque_fa", "coupling_max", "efficiency_mean"],
     ["max", "min", "min", "max"]),
    (["fa_share", "motor_inertia"], ["max", "min"]),
    (["coupling_max", "efficiency_roundtrip", "peak_torque_va"], ["min", "max", "min"]),
])
def test_front_of_20000_designs_equals_brute_force(panda_table, cols, senses):
    v = panda_table[cols].to_numpy()
    assert len(v) == 20000
    ref = brute(v, senses)
    assert 0 < ref.sum() < len(v)
    assert np.array_equal(pareto_mask(v, senses), ref)
    for batch in (1, 65536):                      # chunk by chunk, uneven chunks
        m = FrontMerger(senses, batch=batch)
        for a, b in ((0, 4096), (4096, 4100), (4100, 13000), (13000, 20000)):
            m.add(np.arange(a, b), v[a:b])
        assert np.array_equal(np.sort(m.ids), np.flatnonzero(ref))


# small integer values make ties and duplicated rows common
tables = st.integers(1, 4).flatmap(lambda k: arrays(
    np.float64, st.tuples(st.integers(0, 60), st.just(k)),
    elements=st.one_of(st.integers(0, 4).map(float), st.just(np.nan),
                       st.floats(-1e3, 1e3, allow_nan=False))))


@settings(max_examples=300, deadline=None)
@given(v=tables, data=st.data())
def test_front_equals_brute_force_with_ties_duplicates_and_nan(v, data):
    senses = data.draw(st.lists(st.sampled_from(["min", "max"]), min_size=v.shape[1],
                                max_size=v.shape[1]))
    dup = data.draw(st.lists(st.integers(0, max(len(v) - 1, 0)), max_size=20)) if len(v) else []
    v = np.vstack([v, v[dup]]) if dup else v      # duplicated rows
    ref = brute(v, senses)
    mask = pareto_mask(v, senses)
    assert np.array_equal(mask, ref)
    # duplicates share their flag
    for i in dup:
        same = np.all((v == v[i]) | (np.isnan(v) & np.isnan(v[i])), axis=1)
        assert len(set(mask[same])) == 1
    cut = sorted(data.draw(st.lists(st.integers(0, len(v)), max_size=4)))
    for batch in (1, 7, 65536):                   # re-filtered after every chunk, ..., once
        m = FrontMerger(senses, batch=batch)
        for a, b in zip([0, *cut], [*cut, len(v)]):
            m.add(np.arange(a, b), v[a:b])
        assert np.array_equal(np.sort(m.ids), np.flatnonzero(ref))


def test_front_basics():
    v = np.array([[1.0, 2.0], [1.0, 2.0], [2.0, 1.0], [2.0, 2.0], [np.nan, 0.0],
                  [0.0, np.inf]])
    assert pareto_mask(v, ["min", "min"]).tolist() == [True, True, True, False, False, False]
    assert pareto_mask(v, ["max", "max"]).tolist() == [False, False, False, True, False, False]
    assert pareto_mask(np.empty((0, 3)), ["min"] * 3).tolist() == []
    with pytest.raises(ValueError, match="sense 'best'"):
        pareto_mask(v, ["min", "best"])
    with pytest.raises(ValueError, match="one column per sense"):
        pareto_mask(v, ["min"])
