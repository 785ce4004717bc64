"""The seed's scenarios (Examples 6.2–6.5, Experiment III), run through the examples/ scripts.

Parameters that the seed leaves illegible are chosen in :mod:`pfva_dyn.model.prototype` and in each
example's docstring; each test says what is checked against which seed number.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from pfva_dyn.dynamics import reflected_inertia
from pfva_dyn.model.prototype import I_FF, I_VF, I_VV, RSF, prototype_robot

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"_ex_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_prototype_inertias_match_the_seed():
    """I* at the inputs equals Table 6.3 / Example 6.4: (I_vv, I_vf, I_ff) = (0.0383, 0.0511,
    1.1585) kg·m² with the 1.25 kg·m² link; ρ = 24.27."""
    r = prototype_robot()
    istar = reflected_inertia(r, np.zeros(2))
    np.testing.assert_allclose(istar, [[I_VV, I_VF], [I_VF, I_FF]], rtol=1e-12)
    assert r.transmission.rsf[0] == RSF
    assert r.transmission.g[1] == pytest.approx(0.9604, abs=1e-4)
    rb = prototype_robot(belt=True)
    assert RSF / rb.transmission.specs["joint1"].va.backend_ratio == pytest.approx(55.367,
                                                                                 rel=2e-4)


def test_example_6_2_fa_disturbed_only_while_accelerating():
    """Seed: the FA (zero torque) is disturbed through I_vf only in the acceleration phases.
    Check: φ̈_f = −(I_vf/I_ff)·70.2 = −3.096 rad/s² while the VA accelerates, +3.096 while it
    decelerates, ≈ 0 at cruise; mode (a) of Table 4.1 (VA in, FA and machine out)."""
    r = _load("example_6_2").run(dt=1e-3)
    assert r["fa_acc_accel_phase"] == pytest.approx(r["fa_acc_expected"], rel=0.01)
    assert r["fa_acc_expected"] == pytest.approx(-3.096, abs=1e-3)
    assert r["fa_acc_decel_phase"] == pytest.approx(-r["fa_acc_expected"], rel=0.01)
    assert r["fa_acc_cruise_max"] < 0.01 * abs(r["fa_acc_expected"])
    assert r["modes_accel"] == ["a"]


def test_example_6_3_output_held_speed_ratio_is_minus_rho():
    """Seed (Fig. 6.15): with the output held, VA/FA speed ratio ≈ −ρ = −24.27."""
    r = _load("example_6_3").run(dt=5e-4)
    assert r["ratio_mean"] == pytest.approx(-RSF, rel=1e-3)
    assert r["ratio_min"] > -RSF * 1.01 and r["ratio_max"] < -RSF * 0.99
    assert r["output_speed_max"] < 1e-3 * r["va_speed_max"] * 0.04


def test_example_6_4_compensation_and_collision():
    """Seed: I_vf·a_v = 0.0511 × 70.219 = 3.591 N·m keeps the FA still (case i); collision at
    50° with 94,000 N·m/rad: approach ≈ 0.375 m/s, the FA is backdriven to ≈ −1.5 rad/s, the
    output torque stays bounded, the VA is hardly affected; the peak splits FA/VA = g_f/g_v
    (125.757 N·m → 120.8 / 4.98 N·m).

    Not reproduced: the seed's peak value 125.757 N·m. This model's peak (≈ 256 N·m) equals
    the impact estimate v₀·√(K·I_eff) with I_eff = 1/(G I*⁻¹ Gᵀ) = 1.256 kg·m² (the inertia
    felt at the output), to 3 %; the seed's figure is about half of that (possibly an
    under-sampled peak or another effective inertia). The test checks the estimate instead.
    """
    ex = _load("example_6_4")
    free = ex.run(obstacle=False, dt=5e-4)
    assert free["fa_compensation_Nm"] == pytest.approx(3.591, rel=2e-3)
    assert free["torque_ratio_fa_va"] == pytest.approx(1.3362, rel=2e-3)
    assert free["fa_max_abs_angle_rad"] < 1e-9
    r = ex.run(dt=2.5e-4)
    assert r["approach_speed_m_s"] == pytest.approx(0.375, rel=0.02)
    assert r["fa_speed_after_rad_s"] == pytest.approx(-1.5, rel=0.05)
    assert r["peak_output_torque_Nm"] == pytest.approx(r["impact_estimate_Nm"], rel=0.03)
    assert r["peak_output_torque_Nm"] < 300.0                       # bounded
    fa, va = r["seed_split_fa_va"]
    assert fa == pytest.approx(120.8, abs=0.05) and va == pytest.approx(4.98, abs=0.01)
    assert r["peak_fa_share_Nm"] / r["peak_va_share_Nm"] == pytest.approx(RSF, rel=1e-9)
    assert r["va_speed_change_during_contact"] < 0.02              # VA hardly affected
    assert r["fa_torque_max_Nm"] == pytest.approx(3.588, abs=1e-3)  # FA active torque only
    # the obstacle (machine side) drives power into the differential during the contact:
    # modes c/e/f of Table 4.1 (here f: the VA is braking in the deceleration phase)
    modes = set(r["fa_modes_during_contact"])
    assert modes & {"e", "f"}


def test_experiment_3_null_space_speeds():
    """Seed: 0.25 rpm output at 0.1 Hz, ρ = 24.27, belt 0.4383 (gross 55.367), limits 200 rpm,
    k = 50: both motors run about 10× faster than either alone (13.75 and 0.25 rpm) and never
    cross zero. Check: factor between 5 and 15 for both, no zero crossing, output tracked.
    The VA alone needs 0.25 rpm/(g_v b_v) = 14.41 rpm; the seed's 13.75 = 55 × 0.25 applies
    the gross scaling ρ/b_v to the output speed and drops the factor (1 + ρ)/ρ."""
    r = _load("experiment_3").run(t_end=10.0, dt=2e-3)
    assert r["gross_ratio"] == pytest.approx(55.367, rel=2e-4)
    assert r["va_alone_rpm"] == pytest.approx(0.25 * (1 + 24.27) / 0.4383, rel=1e-9)
    assert r["va_alone_rpm"] == pytest.approx(13.75, rel=0.05)
    assert r["fa_alone_rpm"] == pytest.approx(0.25 * (1 + 24.27) / 24.27, rel=1e-9)
    assert 5.0 < r["va_factor"] < 15.0 and 5.0 < r["fa_factor"] < 15.0
    assert not r["va_crosses_zero"] and not r["fa_crosses_zero"]
    assert max(abs(x) for x in r["va_rpm_range"]) < 200.0
    assert r["va_rpm_range"][0] == pytest.approx(-113.9, abs=0.5)
    assert r["output_rms_error_rpm"] < 0.01 * 0.25 * 10


def test_example_6_5_approach_collision_force_control():
    """Seed: contact ≈ 1.65 s, FA torque-limited at the 75 N threshold and backdriven, switch to
    force control once the FA exceeds 0.4 rad/s, then 15 N held, with Stribeck friction and
    gravity. Check: contact time ±0.05 s, FA torque never above g_f·37.5 N·m before the switch,
    switch within 0.1 s of contact, final force 15 ± 0.5 N, approach tracking < 1°, and the
    friction dissipates energy."""
    r = _load("example_6_5").run(t_end=2.6, output_dt=5e-3)
    assert r["contact_time_s"] == pytest.approx(1.65, abs=0.05)
    assert r["fa_torque_max_phase1_Nm"] <= r["fa_torque_limit_Nm"] + 1e-9
    assert r["fa_torque_limit_Nm"] == pytest.approx(0.9604 * 75 * 0.5, rel=1e-3)
    assert 0 < r["switch_time_s"] - r["contact_time_s"] < 0.1
    assert abs(r["fa_speed_at_switch"]) == pytest.approx(0.4, rel=0.1)
    assert r["force_final_mean_N"] == pytest.approx(15.0, abs=0.5)
    assert r["force_final_std_N"] < 0.5
    assert r["approach_output_error_max_deg"] < 1.0
    assert r["energy_dissipated_J"] > 0
    assert math.isfinite(r["peak_force_N"])
