"""The training F-test of a candidate on the channels it acts on (issue 29).

Summed over every channel, the training residual of the others dilutes the test of an effect
on one channel: on generated 7-joint arms with torques stored low-passed (proxies of the
issue's torque-sensing arm) the ladder stopped with a gain or viscous friction on one joint
held-out-significant 4e3 times over and a pooled training F-test p of 0.1–0.4, while effects
were missing on other joints (figure of merit 0.99 x least squares; with the test on the
candidate's channels 0.79 x). The test is the partial F-test of the candidate's parameters
on its channels, or the pooled one where that is lower (a candidate whose refit of shared
parameters helps the other channels).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from pfva_dyn.diagnose.selection.evidence import significance


def _case(loud: float, gain: float, n: float = 7000.0, m: int = 7):
    """χ² per channel (effective samples) before and after a 1-parameter candidate on channel
    0: channel 0 at the noise (n/m), the others ``loud`` times it (an effect missing there),
    the candidate removing ``gain`` on channel 0 (and a held-out gain far above the
    threshold)."""
    per = n / m
    t1 = np.full(m, per * loud)
    t1[0] = per
    t0 = t1.copy()
    t0[0] += gain
    h1 = t1.copy()
    h0 = t0.copy()
    return t0, h0, t1, h1, n


def test_an_effect_on_a_quiet_channel_is_not_drowned_by_the_others():
    t0, h0, t1, h1, n = _case(loud=400.0, gain=30.0)
    pooled = significance(t0, h0, t1, h1, 1, n, 60)
    own = significance(t0, h0, t1, h1, 1, n, 60, channels=[0])
    assert not pooled["significant"] and pooled["p_value"] > 0.1
    assert own["significant"] and own["p_value"] < 1e-6
    # the same numbers as scipy's partial F-test on channel 0 alone
    dof = n / 7 - 60
    F = 30.0 / (t1[0] / dof)
    assert own["f"] == pytest.approx(F, rel=1e-12)
    assert own["p_value"] == pytest.approx(stats.f.sf(F, 1, dof), rel=1e-9)


def test_the_pooled_test_stands_where_it_is_the_lower():
    """A candidate whose columns reach one channel but whose refit of shared parameters
    (the links) also lowers the others' residual: the pooled test, which counts that, is
    kept where it is the more significant."""
    t0, h0, t1, h1, n = _case(loud=1.0, gain=5.0)
    t0[1:] += 40.0   # the other channels improve too
    pooled = significance(t0, h0, t1, h1, 1, n, 60)
    own = significance(t0, h0, t1, h1, 1, n, 60, channels=[0])
    assert own["p_value"] == pooled["p_value"] < 1e-3


@settings(max_examples=60, deadline=None)
@given(loud=st.floats(0.5, 1e3), gain=st.floats(0.0, 200.0), ch=st.integers(0, 6))
def test_never_less_significant_than_pooled_and_every_channel_is_pooled(loud, gain, ch):
    t0, h0, t1, h1, n = _case(loud, gain)
    pooled = significance(t0, h0, t1, h1, 1, n, 60)
    own = significance(t0, h0, t1, h1, 1, n, 60, channels=[ch])
    assert own["p_value"] <= pooled["p_value"]
    every = significance(t0, h0, t1, h1, 1, n, 60, channels=range(7))
    assert every["p_value"] == pooled["p_value"] and every["f"] == pooled["f"]


def test_the_false_alarm_rate_of_pure_noise_stays_near_alpha():
    """Pure noise on 7 channels (χ² of independent Gaussian residuals, 1000 effective samples
    each), a 1-parameter candidate on one channel fitting only noise: its training test is
    significant at α = 0.05 in about α of 4000 draws (at most 2 α: the lower of two tests),
    and no more often than the pooled test plus α."""
    rng = np.random.default_rng(7)
    m, per, alpha, draws = 7, 1000, 0.05, 4000
    n = float(m * per)
    hits_own = hits_pooled = 0
    for _ in range(draws):
        t0 = rng.chisquare(per, m)
        t1 = t0.copy()
        t1[0] -= rng.chisquare(1)   # what one free parameter takes from noise
        h = np.full(m, 1e9)         # (the held-out test passed: the training test alone)
        h1 = h.copy()
        h1[0] -= 1e3
        a = significance(t0, h, t1, h1, 1, n, 1, alpha=alpha, channels=[0])
        b = significance(t0, h, t1, h1, 1, n, 1, alpha=alpha)
        hits_own += a["p_value"] < alpha
        hits_pooled += b["p_value"] < alpha
    rate, pooled = hits_own / draws, hits_pooled / draws
    assert 0.5 * alpha < rate < 2.0 * alpha, rate
    assert rate <= pooled + alpha


def test_a_ladder_on_low_passed_torques_does_not_stop_with_effects_left_out(tmp_path, capsys):
    """Generated 7-joint torque-sensing arms (the xArm 7 with joint-side torques; Coulomb,
    viscous and offset friction on every joint; 1 % sensor noise, torques low-passed at 2 Hz
    by a causal filter before they were stored, 195–205 Hz irregular steps, a 2 ms delay;
    30 s, validated on another 20 s trajectory), three seeds. With the training F-test summed
    over every channel the ladder stopped on seed 2 with viscous friction missing on four
    joints (the best candidate 4e4 times held-out-significant, its pooled p 0.11): 0.99 ×
    least squares (seeds 3, 6: 0.82, 0.64); on the candidate's channels 0.79, 0.51, 0.33.
    Without the stored low pass modelled (``--torque-lowpass 0``: the test of the F-test,
    whatever the low pass's search does)."""
    import json

    from test_prefiltered_torques_merit import _arm_runs

    from pfva_dyn.cli import main

    ratios = []
    for seed in (2, 3, 6):
        train, val = _arm_runs(tmp_path, seed, 30.0, noise=0.01, zero_phase=False,
                               validation=20.0)
        js = tmp_path / "r.json"
        assert main(["diagnose", "--robot", "xarm7", "--transmissions", "direct", "--data",
                     train, "--validate", val, "--torque-lowpass", "0",
                     "--json", str(js)]) == 0
        capsys.readouterr()
        ratios.append(json.loads(js.read_text())["merit"]["ratio_to_least_squares"])
    assert max(ratios) < 0.85, ratios
    assert float(np.exp(np.mean(np.log(ratios)))) < 0.6, ratios
