"""Words, units and numbers of the report: rounding, physical words, prismatic channels in N,
gear-ratio conversion to joint side, the noise floor when the identifier gives one."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from pfva_dyn.diagnose import Identifier, build_report, generate, prepare, summary_text
from pfva_dyn.diagnose.report import figures, noise_floor, summarise
from pfva_dyn.diagnose.report.words import (
    ChannelUnits,
    compact,
    effect_words,
    num,
    param_units,
    physical_params,
    rounded,
    with_std,
)
from pfva_dyn.model import Gear, InputSpec, load_urdf
from pfva_dyn.model import effects as fx

SLIDE_URDF = """<?xml version="1.0"?>
<robot name="slide_turn">
  <link name="base_link"/>
  <link name="carriage"><inertial><origin xyz="0 0 0"/><mass value="4.0"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.2 0 0"/><mass value="1.5"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="base_link"/><child link="carriage"/>
    <axis xyz="1 0 0"/><limit lower="-0.4" upper="0.4" effort="200" velocity="1.0"/></joint>
  <joint name="turn" type="revolute"><parent link="carriage"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="50" velocity="3.0"/></joint>
</robot>
"""


def _units(where: str = "panda_joint4", torque_scale: float = 1.0, angle_scale: float = 1.0,
           prismatic: bool = False) -> ChannelUnits:
    u = ("N", "m", "m/s", "m/s²", "N·s/m") if prismatic else \
        ("N·m", "rad", "rad/s", "rad/s²", "N·m·s/rad")
    return ChannelUnits(f"{where}.tau", where, "motor", where, *u, prismatic, torque_scale,
                        angle_scale)


def test_numbers_rounded_to_meaningful_digits():
    assert rounded(0.2198, 0.0356) == "0.22"                   # digits the std supports
    assert rounded(0.2198, 0.0356, std_digits=2) == "0.220"
    assert rounded(-0.7609, 0.0264, sign=True) == "−0.76"       # a real minus sign
    assert rounded(0.7609, 0.0264, sign=True) == "+0.76"
    assert rounded(123.456, 1e-9) == "123.5"                    # at most 4 significant
    assert rounded(0.2198, 5.0) == "0.22"                       # at least 2 significant
    assert rounded(0.0660, None, sig=2) == "0.066"
    assert with_std(-0.2553, 0.0045) == "−0.2553 ± 0.0045"
    assert num(0.16964) == "0.170" and num(1.8472) == "1.85" and num(21000) == "21000"
    assert num(0.0009999999999994458, 4, trim=True) == "0.001"  # the filter dt, readable
    assert num(1.2e-5) == "1.20×10⁻⁵" and num(float("nan")) == "–" and num(None) == "–"


def test_effects_in_physical_words():
    u = _units()
    p = physical_params("coulomb", {"fc_pos": {"value": 0.2198, "std": 0.0356},
                                    "fc_neg": {"value": 0.7609, "std": 0.0264}}, u)
    assert effect_words("coulomb", u.where, p) == \
        "Coulomb friction on panda_joint4: +0.22 / −0.76 N·m"
    p = physical_params("viscous", {"b": {"value": 0.0312, "std": 0.001}}, u)
    assert effect_words("viscous", "joint2 FA", p) == \
        "viscous friction on joint2 FA: 0.031 N·m·s/rad"
    p = physical_params("efficiency", {"eta_forward": {"value": 0.9282, "std": 0.0112},
                                       "eta_backdrive": {"value": 0.85, "std": None}}, u)
    assert effect_words("efficiency", u.where, p) == \
        "transmission efficiency on panda_joint4: forward η 0.93, backdriving η 0.85"
    # a Stribeck friction is worded by what its levels say: a drop from a breakaway above
    # the Coulomb level, or (both directions at or below it) a smoothed switch
    def stribeck(fs, fc):
        raw = {"fs_pos": fs[0], "fs_neg": fs[1], "fc_pos": fc[0], "fc_neg": fc[1], "b": 0.1,
               "b_neg": 0.1, "vs": 0.1}
        return effect_words("stribeck", u.where, physical_params(
            "stribeck", {k: {"value": v, "std": 0.001} for k, v in raw.items()}, u))
    assert "breakaway +1.000 / −0.900 N·m above Coulomb +0.500 / −0.400 N·m" in \
        stribeck((1.0, 0.9), (0.5, 0.4))
    assert "without a drop from rest: friction rising from 0 ± 0.001 / −0.100 N·m at rest to the " \
        "Coulomb level +0.500 / −0.400 N·m over 0.100 rad/s (a smoothed switch" in \
        stribeck((0.0, 0.1), (0.5, 0.4))
    assert "breakaway +1.000 / −0.100 N·m against Coulomb" in stribeck((1.0, 0.1), (0.5, 0.4))
    # a poorly determined value carries its uncertainty in the words
    p = physical_params("offset", {"c": {"value": 0.28, "std": 0.36}}, u)
    assert effect_words("offset", u.where, p) == "torque offset on panda_joint4: +0.28 ± 0.4 N·m"
    assert compact(["panda_joint4", "panda_joint5", "panda_joint6", "panda_joint7"]) == \
        "panda_joint4–7"
    assert compact(["panda_joint1", "panda_joint3"]) == "panda_joint1 and panda_joint3"
    assert compact(["joint2 VA", "joint1 FA", "joint3 FA"]) == "joint2 VA, joint1 FA and joint3 FA"


def test_geared_joint_parameters_are_joint_side():
    """A Gear of ratio 100 (g = 1/100): the channel is the joint torque, φ = 100 θ. A Coulomb
    level of 0.1 N·m at the motor is 10 N·m at the joint; a viscous 1e-4 N·m·s/rad at the motor
    (per motor rad/s) is 1 N·m·s/rad at the joint; a Stribeck velocity of 50 rad/s at the
    motor is 0.5 rad/s at the joint."""
    u = _units("j", torque_scale=100.0, angle_scale=100.0)
    p = physical_params("stribeck", {"fc_pos": {"value": 0.1, "std": None},
                                     "b": {"value": 1e-4, "std": None},
                                     "vs": {"value": 50.0, "std": 5.0}}, u)
    assert p["fc_pos"]["value"] == pytest.approx(10.0) and p["fc_pos"]["unit"] == "N·m"
    assert p["b"]["value"] == pytest.approx(1.0) and p["b"]["unit"] == "N·m·s/rad"
    assert p["vs"]["value"] == pytest.approx(0.5) and p["vs"]["std"] == pytest.approx(0.05)
    pu = param_units("viscous", ["b"], _units("s", prismatic=True))
    assert pu == [("b", "N·s/m", 1.0)]
    inert = param_units("inertial", ["beta_12", "beta_0"], None, ["l1", "l2"])
    assert inert == [("l2 m·c_y", "kg·m", 1.0), ("l1 m", "kg", 1.0)]


@pytest.fixture(scope="module")
def slide_ident(tmp_path_factory):
    p = tmp_path_factory.mktemp("slide") / "slide.urdf"
    p.write_text(SLIDE_URDF)
    rob = load_urdf(p, None, default=Gear(1.0, InputSpec(inertia=0.0)), check_meshes=False)
    meas, _ = generate(rob, [fx.Coulomb("slide", "motor", 3.0, 2.0)], duration=12.0, dt=2e-3,
                       seed=1)
    run = prepare(meas, rob, held_out=0.3)
    ident = Identifier(rob, max_rungs=3).fit(run)
    ident.ladder()
    return ident


def test_prismatic_channel_is_in_newton(slide_ident):
    rep = build_report(slide_ident)
    s = rep["summary"]
    assert rep["units"] == {"slide.tau": "N", "turn.tau": "N·m"}
    assert s["baseline"]["unit"] == "mixed"
    assert set(s["baseline"]["by_unit"]) == {"N", "N·m"}
    # per-unit totals are the channel RMS (one channel per unit here)
    assert s["final"]["by_unit"]["N"] == pytest.approx(s["final"]["rms"]["slide.tau"])
    a = s["added"][0]
    assert a["key"] == "coulomb@slide.joint"
    assert a["params"]["fc_pos"]["unit"] == "N"
    assert a["words"].startswith("Coulomb friction on slide: +3.0") and a["words"].endswith(" N")
    assert "N·m" not in a["words"]
    slide_words = [w for w in rep["words"] + rep["final"]["words"] if w.startswith("slide.tau")]
    assert slide_words and all("N·m" not in w and " N," in w for w in slide_words)
    assert " N, " in s["headline"] and "N·m held-out RMS" in s["headline"]
    text = summary_text(rep)
    assert " N, " in text.splitlines()[1] and "mixed units" in text
    figs = {f.id: f for f in figures(slide_ident, s)}
    vel = figs["residual_velocity"].axis_labels
    assert vel[0] == ["dθ [m/s]", "residual [N]"] and vel[1][0] == "dθ [rad/s]"
    assert re.fullmatch(r"residual \[(10[⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+ )?N·m\]", vel[1][1]), vel[1][1]
    assert figs["residual_angle"].axis_labels[0][0] == "θ [m]"
    assert any("linear joint" in n and "slide" in n for n in figs["spatial_spectrum"].notes)
    assert "slide.tau" not in figs["spatial_spectrum"].channels
    for f in figs.values():
        assert f.png is None or f.data_panels == f.panels > 0


class _WithoutFloor:
    """The identifier as the report first knew it: no noise floor, no verdict of its own
    (attributes set on the wrapper shadow the identifier's)."""

    def __init__(self, ident):
        object.__setattr__(self, "_ident", ident)

    def __getattr__(self, name):
        if name in ("noise_floor_", "verdict_"):
            raise AttributeError(name)
        return getattr(self._ident, name)


def test_noise_floor_units_when_the_identifier_gives_them(slide_ident):
    ch = slide_ident.run_.channels
    # issue 13: the identifier estimates one per channel, in the channels' units
    nf = noise_floor(slide_ident, ch)
    assert nf == pytest.approx(slide_ident.noise_floor_["channels"]) and list(nf) == list(ch)
    assert summarise(slide_ident)["noise_floor"]["channels"] == pytest.approx(nf)
    ident = _WithoutFloor(slide_ident)
    assert noise_floor(ident, ch) is None           # without one
    s0 = summarise(ident)
    assert s0["noise_floor"] is None and s0["baseline"]["noise_units"] is None
    fin = s0["final"]["rms"]
    try:
        # a floor at the final residual: nothing above 1.2 floors
        ident.noise_floor_ = {c: fin[c] for c in ch}
        s = summarise(ident)
        assert s["noise_floor"]["channels"] == pytest.approx(fin)
        assert s["final"]["noise_units"] == pytest.approx(1.0)
        b = s["baseline"]["rms"]
        assert s["baseline"]["noise_units"] == pytest.approx(
            math.sqrt(np.mean([(b[c] / fin[c]) ** 2 for c in ch])))
        assert s["verdict"]["at_floor"] is True
        assert "× the noise floor" in s["headline"]
        # a floor ten times lower, as a sequence in channel order: above the floor everywhere
        ident.noise_floor_ = np.array([fin[c] / 10 for c in ch])
        s = summarise(ident)
        assert s["final"]["noise_units"] == pytest.approx(10.0)
        assert s["verdict"]["nothing_left"] is False
        assert s["verdict"]["channels_above_floor"] == list(ch)
        tol = max(1.2, ident.rungs_[-1]["verdict"]["tolerance"])   # the identifier's, if wider
        assert f"above {tol:.2g}× the noise floor" in s["verdict"]["words"]
        # nested form, and a malformed one that is ignored
        ident.noise_floor_ = {"channels": {c: {"rms": fin[c]} for c in ch}, "total": 1.0}
        assert noise_floor(ident, ch) == pytest.approx(fin)
        ident.noise_floor_ = [1.0]
        assert noise_floor(ident, ch) is None
        # the identifier's own verdict takes precedence
        ident.noise_floor_ = None
        plain = summarise(ident)["verdict"]        # the report's own
        assert plain["source"] == "report"
        opposite = not plain["nothing_left"]
        ident.verdict_ = {"words": "the identifier's verdict", "nothing_left": opposite}
        v = summarise(ident)["verdict"]
        assert v["words"] == "the identifier's verdict" and v["nothing_left"] is opposite
        assert v["source"] == "identifier" and v["report_words"] == plain["words"]
        # where they agree, the identifier decides and the report's words (where, what) stand
        ident.verdict_ = {"words": "agreeing", "nothing_left": plain["nothing_left"]}
        v = summarise(ident)["verdict"]
        assert v["words"] == plain["words"] and v["source"] == "identifier"
        ident.verdict_ = "nothing systematic is left"   # the string form, as Identifier gives
        assert summarise(ident)["verdict"]["nothing_left"] is True
    finally:
        for a in ("noise_floor_", "verdict_"):
            if a in vars(ident):
                delattr(ident, a)


def test_mixed_units_headline_and_rank_only_report(slide_ident, tmp_path):
    from pfva_dyn.diagnose import write_html

    rep = build_report(slide_ident)
    html = write_html(slide_ident, tmp_path / "mixed.html", rep).read_text(encoding="utf-8")
    h1 = re.sub(r"<[^>]+>", "", html[html.index('id="headline-errors"'):html.index("</h1>")])
    by = rep["summary"]["baseline"]["by_unit"], rep["summary"]["final"]["by_unit"]
    assert f"{num(by[0]['N'])} → {num(by[1]['N'])} N, " in h1
    assert f"{num(by[0]['N·m'])} → {num(by[1]['N·m'])} N·m held-out RMS error" in h1
    # rank only (no ladder): nothing added, final = baseline, the report still complete
    ident = Identifier(slide_ident.robot).fit(slide_ident.run_)
    rep = build_report(ident)
    s = rep["summary"]
    assert s["added"] == [] and "(nothing added)" in s["headline"]
    assert s["final"]["rms_total"] == s["baseline"]["rms_total"]
    assert "added: nothing" in summary_text(rep)
    html = write_html(ident, tmp_path / "rank.html", rep).read_text(encoding="utf-8")
    assert "Nothing added to the baseline model" in html
    assert all(f["data_panels"] == f["panels"] for f in rep["figures"])


def test_run_words_count_the_measured_samples_of_an_irregular_run():
    """An irregular run is resampled to a uniform grid; the summary counts the samples the
    file holds, not the grid's."""
    from pfva_dyn.diagnose.report.summary import _run_words
    from pfva_dyn.model import arm3r

    r = arm3r.robot()
    m, _ = generate(r, duration=5.0, dt=2e-3, seed=0, jitter=0.5)
    run = prepare(m, r)
    assert run.sampling is not None and run.t.size != m.t.size
    assert _run_words(Identifier(r, kinds=("viscous",)).fit(run))["samples"] == m.t.size


def test_prismatic_joint_contact_is_in_newton(tmp_path):
    """A stop and a load on a prismatic joint record forces [N] (a revolute one's are N·m),
    and a simulation result keeps each contact value's unit for its plot."""
    from pfva_dyn.simulate import JointLoad, JointObstacle

    p = tmp_path / "slide.urdf"
    p.write_text(SLIDE_URDF)
    rob = load_urdf(p, None, default=Gear(1.0, InputSpec(inertia=0.0)), check_meshes=False)
    assert JointObstacle("slide", 0.1, 1e3).contact_units(rob) == {
        "obstacle.slide": "N", "obstacle.slide.force": "N"}
    assert JointLoad("slide", 2.0).contact_units(rob) == {"load.slide": "N"}
    from pfva_dyn.model import is_prismatic

    assert [is_prismatic(rob.model, j) for j in ("slide", "turn", "nope")] == [True, False,
                                                                               False]
    assert JointLoad("turn", 2.0).contact_units(rob) == {"load.turn": "N·m"}
    from pfva_dyn.simulate import TorqueCommand, simulate

    res = simulate(rob, TorqueCommand([0.5, 0.5]), 0.05, dt=1e-3,
                   environment=[JointLoad("slide", 1.0)])
    assert res.contact_panels() == [("contact [N]", ["load.slide"])]
    assert res.plot(tmp_path / "slide.png").read_bytes()[:4] == b"\x89PNG"
