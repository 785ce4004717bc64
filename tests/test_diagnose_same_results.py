"""The diagnosis gives the same rungs, parameters and verdicts however its fits are computed
(issue 30: candidates scored by updates of the current fit).

Two references, both able to fail:

* the fits from scratch: :class:`~pfva_dyn.diagnose.Identifier` keeps its old path, every
  candidate of every rung solved by a fresh eigendecomposition of the whole normal matrix
  (the private ``_fresh_scores``); the ladder with the fast scores and with the fresh ones
  give the same rungs, θ, standard deviations and verdict words, to 1e-9 relative;
* the numbers recorded before the change (``tests/data/same_results.json``, written by
  ``python tests/test_diagnose_same_results.py --write``, with the fits from scratch: first
  with main's ``src`` before issue 30's fast paths, 754239d; again when the library gained
  the base's tilt and the one-harmonic position torque, and when the ladder gained the
  removal of groups later rungs explain, issue 29): the same to 1e-9 relative,
  which also guards the library build and the nonlinear searches (switch placement, Stribeck
  velocity) that both paths share.
  They were made before the fits were bounded by physics (issue 29): they are compared with
  the fast ladder without the bounds (the private ``_bounded`` False, the tolerant physical
  check of then); the bounded ladder is checked against its own fits from scratch.

"To 1e-9 relative": a parameter vector to 1e-9 of its largest entry, an explained fraction to
1e-9 absolute, and a truncated (collinear) candidate's values and fraction to
:data:`RTOL_TRUNCATED`, as those of a candidate that is not significant and predicts the
held-out part worse than no fit by more than the baseline's error (a value without a
standard deviation is not compared: the data do not determine it).

The runs: generated runs of the suite (the planar 3R arm with Stribeck friction and an
offset, the geared UR5 with Coulomb friction and a payload, the all-PFVA Panda with friction
on three joints), a few seconds each, and the real Panda log of Gaz et al. 2019 read from
``../shared`` (skipped when absent).
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pfva_dyn import resolve_robot
from pfva_dyn.diagnose import Identifier, generate, prepare
from pfva_dyn.model import arm3r
from pfva_dyn.model import effects as fx
from pfva_dyn.model.effects import Offset, Payload

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PFVA_SHARED", REPO.parent / "shared"))
PANDA = SHARED / "data" / "real" / "panda-gaz2019"
RECORDED = Path(__file__).with_name("data") / "same_results.json"
RTOL = 1e-9
#: A truncated (collinear) candidate's parameters and held-out fraction: its fit keeps
#: eigenvalues down to 1/cond_limit² (1e-10) of the largest, so a rounding of its columns
#: (1e-16) moves them by up to eps·cond_limit² ≈ 2e-6 relative, however they are computed.
RTOL_TRUNCATED = 2e-5


def _case(name: str) -> tuple[Any, Any, int]:
    """(robot, prepared run, rungs) of one of the suite's runs."""
    if name == "3r":
        robot = arm3r.robot(case=3)
        hidden = [fx.Stribeck("joint2", "fa", fs_pos=1.5, fc_pos=0.6, vs_pos=0.15),
                  Offset("joint1", "fa", 0.3)]
        meas, _ = generate(robot, hidden, duration=8.0, dt=2e-3, seed=3)
        return robot, prepare(meas, robot, cutoff_hz=10.0), 4
    if name == "ur5":
        robot = resolve_robot("ur5", None)
        hidden = [fx.Coulomb("shoulder_lift_joint", "motor", 1.0, 0.7), Payload("tool0", 0.8)]
        meas, _ = generate(robot, hidden, duration=5.0, dt=2e-3, seed=1)
        return robot, prepare(meas, robot, cutoff_hz=10.0, held_out=0.3), 3
    if name == "panda_pfva":
        robot = resolve_robot("panda", "pfva")
        hidden = [fx.Coulomb(j, "fa", 0.6, 0.5) for j in robot.joint_names[:3]]
        meas, _ = generate(robot, hidden, duration=4.0, dt=2e-3, seed=1)
        return robot, prepare(meas, robot, cutoff_hz=10.0, held_out=0.3), 3
    if name == "panda_real":
        from pfva_dyn.measure import panda_gaz2019_map, read_measurement

        if not (PANDA / "exciting_traj_torques.txt").is_file():
            pytest.skip(f"Panda gaz2019 data not found at {PANDA} (set PFVA_SHARED)")
        robot = resolve_robot("panda", None)
        meas = read_measurement(PANDA, panda_gaz2019_map(robot.joint_names[:7]))
        # the recorded numbers are of the angles' derivatives (this test guards the scoring
        # paths, not the states: tests/test_logged_velocities.py has the logged velocities)
        return robot, prepare(meas, robot, held_out=0.3, velocities="angles"), 20
    raise KeyError(name)


CASES = ["3r", "ur5", "panda_pfva", "panda_real"]


def _num(x: Any) -> float:
    return math.nan if x is None else float(x)


def _numbers(ident: Identifier) -> dict[str, Any]:
    """What must not change: per rung its key, RMS and verdict words; the final fit's keys,
    θ and standard deviations; the last ranking's candidates, their explained fractions,
    parameters (values, stds: the values that have a std) and significant/physical/collinear
    words; the stop reason."""
    f = ident.fit_
    return {
        "rungs": [
            {"added": g["added"], "rms_total": g["rms_total"],
             "rms_total_heldout": g["rms_total_heldout"], "explained": g["explained"],
             "verdict": g["verdict"]["text"]}
            for g in ident.rungs_
        ],
        "keys": list(f.keys),
        "theta": [float(x) for x in f.theta],
        "sd": [float(x) for x in f.sd],
        # by key: two candidates of the same columns (a payload and the link's inertia)
        # explain alike, and rounding orders such ties either way
        "ranking": {
            d["key"]: {
                "explained": d["explained"], "significant": d["significant"],
                "physical": d["physical"], "collinear": d["collinear"],
                "collinear_with": list(d["collinear_with"]),
                # a truncated (collinear) fit's values without a std: the minimum-norm
                # solution in directions the data do not determine, moved by any rounding
                "value": [
                    _num(v["value"]) if math.isfinite(_num(v["std"])) else math.nan
                    for v in d["params"].values()
                ],
                "std": [_num(v["std"]) for v in d["params"].values()],
                "names": list(d["params"]),
            }
            for d in sorted(ident.ranking_, key=lambda d: d["key"])
        },
        "stop_reason": ident.stop_reason_,
    }


def _diagnose(name: str, fresh: bool, bounded: bool = True) -> dict[str, Any]:
    """The numbers of a case's ladder, with every candidate fit solved from scratch
    (``fresh``) or by the bordered update wherever it can be (whatever the current model's
    width: :data:`~pfva_dyn.diagnose.selection.gram.BORDER_MIN` set to 1, so that the small
    models of the generated runs use it too); under the physical bounds (``bounded``, the
    default of the diagnosis, issue 29) or unconstrained with the tolerant physical check,
    as the recorded numbers were made."""
    from pfva_dyn.diagnose.selection import gram

    robot, run, rungs = _case(name)
    ident = Identifier(robot)
    ident._fresh_scores = fresh
    ident._bounded = bounded
    least, gram.BORDER_MIN = gram.BORDER_MIN, 1
    try:
        ident.fit(run)
        ident.ladder(rungs)
    finally:
        gram.BORDER_MIN = least
    return _numbers(ident)


def _same(a: Any, b: Any, where: str = "", rtol: float = RTOL) -> None:
    """``a`` and ``b`` equal: strings, flags and keys exactly, numbers to :data:`RTOL`
    relative (a parameter vector to RTOL of its largest entry, a truncated candidate's to
    :data:`RTOL_TRUNCATED`, the explained fractions absolute; NaN where the other is NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), (where, list(a), list(b))
        # a candidate predicting the held-out part worse than no fit by more than the
        # baseline's own error (explained < -1, e.g. a Stribeck friction on a PFVA arm's
        # joint 7 at -2e13, its levels 9063 ± 118634 N·m) extrapolates combinations the
        # training part barely determines: rounding moves it like a truncated fit (its
        # numbers moved by 4e-8 between numpy builds)
        loose = (a.get("collinear") is True and b.get("collinear") is True) or (
            isinstance(a.get("explained"), float) and isinstance(b.get("explained"), float)
            and max(a["explained"], b["explained"]) < -1.0 and a.get("significant") is False)
        for k in a:
            tol = RTOL_TRUNCATED if loose and k in ("value", "std", "explained") else rtol
            _same(a[k], b[k], f"{where}.{k}", tol)
    elif isinstance(a, list) and a and all(isinstance(x, float) for x in a + b):
        # a parameter vector: norm-wise, to RTOL of its largest entry (an entry near 0 is
        # known to the rounding of the largest, by any solver)
        assert len(a) == len(b), (where, a, b)
        x, y = np.array(a), np.array(b)
        assert np.array_equal(np.isnan(x), np.isnan(y)), (where, a, b)
        ok = ~np.isnan(x)
        scale = max(float(np.abs(x[ok]).max(initial=0.0)), float(np.abs(y[ok]).max(initial=0.0)))
        err = float(np.abs(x[ok] - y[ok]).max(initial=0.0))
        assert err <= rtol * scale, (where, err / max(scale, 1e-300), a, b)
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), (where, a, b)
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]", rtol)
    elif isinstance(a, float) and not isinstance(b, bool):
        assert isinstance(b, (float, int)), (where, a, b)
        if math.isnan(a) or math.isnan(b):
            assert math.isnan(a) and math.isnan(b), (where, a, b)
        else:
            # a fraction of the variance (1 − SSE/SSE₀, cancelling near 0): to RTOL absolute
            scale = max(abs(a), abs(b), 1.0 if where.endswith(".explained") else 0.0)
            assert abs(a - b) <= rtol * scale + 1e-300, (where, a, b)
    else:
        assert a == b, (where, a, b)


@pytest.fixture(scope="module", params=CASES)
def both(request):
    return request.param, _diagnose(request.param, False), _diagnose(request.param, True)


@pytest.fixture(scope="module", params=CASES)
def unbounded(request):
    """A case's fast ladder without the physical bounds (the recorded numbers' fit)."""
    return request.param, _diagnose(request.param, False, bounded=False)


def test_fast_scores_are_the_fits_from_scratch(both):
    name, fast, fresh = both
    assert len(fast["rungs"]) >= 2, name  # something was added: the scores were used
    _same(fast, fresh, name)


def test_the_numbers_recorded_before_the_fast_paths(unbounded):
    name, fast = unbounded
    recorded = json.loads(RECORDED.read_text())[name]
    _same(fast, recorded, name)


def test_the_comparison_sees_a_perturbed_parameter(both):
    """The check can fail: the largest θ moved by 1e-8 relative, a verdict changed."""
    name, fast, _ = both
    bad = json.loads(json.dumps(fast))
    i = int(np.argmax(np.abs(fast["theta"])))
    bad["theta"][i] *= 1 + 1e-8
    with pytest.raises(AssertionError):
        _same(fast, bad)
    bad = json.loads(json.dumps(fast))
    bad["rungs"][-1]["verdict"] += " "
    with pytest.raises(AssertionError):
        _same(fast, bad)
    assert np.isfinite(fast["theta"]).all()


if __name__ == "__main__" and "--write" in sys.argv:
    RECORDED.parent.mkdir(exist_ok=True)
    out = {name: _diagnose(name, True, bounded=False) for name in CASES}
    RECORDED.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {RECORDED}")
