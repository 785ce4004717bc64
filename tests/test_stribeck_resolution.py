"""The Stribeck velocity is searched only where the fitting band resolves it.

Near a reversal a Stribeck term lasts about v_s / |a|; shorter than the smoother's time scale
1 / (2π f_c) it is smeared, and a narrow tall breakaway fits like a wide low one. On
generated Panda runs with current-based torques (a gain error, quantized, irregular steps)
the search took the narrowest velocity offered (0.031 rad/s, breakaway 9 × the true one) and
the fitted model predicted the 10 Hz band 3 × worse than least squares.
"""

from __future__ import annotations

import math
import warnings

import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Habits, Identifier, generate, prepare
from pfva_dyn.diagnose.library.candidates import resolved_speeds
from pfva_dyn.diagnose.selection.merit import figure_of_merit, least_squares, merit_run
from pfva_dyn.model import effects as fx

TRUE = {"fs": 1.0, "fc": 0.5, "vs": 0.1}


@pytest.fixture(scope="module")
def panda():
    return resolve_robot("panda")


def test_resolved_speed_is_the_acceleration_over_the_band(panda):
    m, _ = generate(panda, [], duration=4.0, dt=2e-3, seed=1)
    run = prepare(m, panda, cutoff_hz=2.0, held_out=0.3)
    assert resolved_speeds(run, [0.8, 0.0]) == pytest.approx([0.8 / (4 * math.pi), 0.0])
    run.meta["state_estimation"]["cutoff"].pop("cutoff_hz")
    assert resolved_speeds(run, [0.8]) == [0.0]


def _run(panda, seed: int, duration: float):
    hidden = [fx.Stribeck("panda_joint4", "motor", fs_pos=TRUE["fs"], fc_pos=TRUE["fc"],
                          vs_pos=TRUE["vs"])]
    m, _ = generate(panda, hidden, duration=duration, dt=2e-3, seed=seed,
                    habits=Habits(gain_error=0.05, torque_quantum=0.02, rate=(150, 250)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ident = Identifier(panda).fit(prepare(m, panda, held_out=0.3))
        ident.ladder(6)
        mr = merit_run(m, panda, held_out=0.3)
    return ident, mr


@pytest.mark.parametrize("duration", [12.0, 20.0])
def test_current_based_stribeck_is_found_where_the_band_resolves_it(panda, duration):
    found, ratios = 0, []
    for seed in (1, 2, 3, 4):
        ident, mr = _run(panda, seed, duration)
        keys = [k for k in ident.added_ if k.startswith("stribeck@panda_joint4")]
        fit = figure_of_merit(ident.model_, mr)["rms_total"]
        ratios.append(fit / least_squares(panda, mr)["rms_total"])
        if not keys:
            continue
        c = ident.candidates_[keys[0]]
        vs = float(c.extra["vs"])
        lo = ident._vres[c.extra["channel"]]
        assert vs >= lo * 0.999          # never below what the band resolves
        sd = c.extra.get("vs_std") or 0.0
        found += abs(vs - TRUE["vs"]) <= max(0.2 * TRUE["vs"], 2 * sd)
    assert found >= 3, (found, ratios)
    assert max(ratios) < 1.0, ratios   # never worse than the textbook fit in the merit band
