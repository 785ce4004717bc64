"""Transmission layer: matrices, variants, spec round trips (TOML and URDF), bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfva_dyn import dynamics as D
from pfva_dyn.model import (
    PFVA,
    Gear,
    InputSpec,
    Transmission,
    TransmissionError,
    arm3r,
    example_robot,
    example_robot_data_dir,
    load_urdf,
)
from pfva_dyn.model.spec import (
    read_toml,
    read_urdf_transmissions,
    transmission_from_dict,
    transmission_to_dict,
    urdf_with_transmissions,
    write_toml,
)

J3 = ("joint1", "joint2", "joint3")


def test_matrices_of_case3():
    tr = arm3r.transmission(3)
    rsf = np.array([255.4, 24.3, 1.0])
    np.testing.assert_allclose(tr.G_v, np.diag(1 / (1 + rsf)))
    np.testing.assert_allclose(tr.G_f, np.diag(rsf / (1 + rsf)))
    np.testing.assert_allclose(tr.G.sum(axis=1), 1.0)   # g_v + g_f = 1
    # Table D.3 reflected gear-train inertias: 0.0146 g_i g_j
    gv, gf = 1 / 256.4, 255.4 / 256.4
    assert tr.Pi[0, 3] == pytest.approx(0.0146 * gv * gf)
    assert tr.Pi[3, 3] == pytest.approx(0.0641 + 0.0146 * gf**2)
    assert tr.Pi[0, 0] == pytest.approx(9.2436e-6 + 0.0146 * gv**2)
    np.testing.assert_allclose(tr.Pi @ tr.Pi_inv, np.eye(6), atol=1e-9)
    # null space leaves the joints still, G G+ = I
    np.testing.assert_allclose(tr.G @ tr.N, 0.0, atol=1e-15)
    np.testing.assert_allclose(tr.G @ tr.G_pinv, np.eye(3), atol=1e-14)
    # design note: G+ = [1; rho](1+rho)/(1+rho^2), N ∝ [-rho; 1]
    np.testing.assert_allclose(tr.G_pinv[[1, 4], 1], np.array([1, 24.3]) * 25.3 / (1 + 24.3**2))
    assert tr.N[1, 1] / tr.N[4, 1] == pytest.approx(-24.3)


def test_backend_ratio_enters_motor_side_ratios():
    tr = Transmission(["j"], {"j": PFVA(24.27, InputSpec(1e-4, backend_ratio=0.4383),
                                        InputSpec(5e-3))})
    gv, gf = 1 / 25.27, 24.27 / 25.27
    np.testing.assert_allclose(tr.g, [gv * 0.4383, gf])
    assert tr.g[1] / tr.g[0] == pytest.approx(55.367, rel=2e-4)


def test_with_rsf_variants():
    tr = arm3r.transmission(1)
    t3 = tr.with_rsf([255.4, 24.3, 1.0])
    np.testing.assert_allclose(t3.rsf, [255.4, 24.3, 1.0])
    # gear-train term is re-reflected, prime movers are kept
    assert t3.Pi[1, 4] == pytest.approx(0.0146 * (1 / 25.3) * (24.3 / 25.3))
    assert t3.Pi[4, 4] == pytest.approx(0.0306 + 0.0146 * (24.3 / 25.3) ** 2)
    assert tr.with_rsf(10.0).rsf.tolist() == [10.0] * 3
    assert tr.with_rsf({"joint2": -5.0}).rsf.tolist() == [255.4, -5.0, 255.4]
    rob = arm3r.robot(1)
    r2 = rob.with_rsf([1, 1, 1])
    assert r2.model is rob.model
    assert r2.transmission.rsf.tolist() == [1.0] * 3
    with pytest.raises(TransmissionError, match="expected 1, n = 3"):
        tr.with_rsf([1.0, 2.0])
    with pytest.raises(TransmissionError, match="not PFVA joints"):
        tr.with_rsf({"joint9": 3.0})


@pytest.mark.parametrize("make, match", [
    (lambda: PFVA(-1.0, InputSpec(1), InputSpec(1)), r"rsf = -1.0 is singular"),
    (lambda: PFVA(0.5, InputSpec(1), InputSpec(1)), r"rsf = 0.5 has \|rsf\| < 1.*allow_low_rsf"),
    (lambda: PFVA(float("nan"), InputSpec(1), InputSpec(1)),
     r"rsf = nan; expected a finite real number"),
    (lambda: PFVA(10.0, InputSpec(1, efficiency=1.2), InputSpec(1)),
     r"efficiency = 1.2 must lie"),
    (lambda: PFVA(10.0, InputSpec(1, viscous=-0.1), InputSpec(1)),
     r"viscous = -0.1 must be >= 0"),
    (lambda: PFVA(10.0, InputSpec(1), InputSpec(1), gear_train=(1.0, 2.0, 1.0)),
     r"gear_train = \(1.0, 2.0, 1.0\) is not positive semidefinite"),
    (lambda: Gear(0.0), r"reduction = 0 is not a transmission"),
    (lambda: Gear(10.0, InputSpec(1, backend_ratio=2.0)), r"backend_ratio = 2.0"),
    (lambda: PFVA(rsf=-1), r"^PFVA: rsf = -1 is singular"),
    (lambda: InputSpec(efficiency=1.5), r"^InputSpec: efficiency = 1.5 must lie in \(0, 1\]"),
    (lambda: InputSpec(inertia="1"), r"^InputSpec: inertia = '1'; expected a real number"),
])
def test_bad_specs_refused_where_made(make, match):
    """A spec is refused by its constructor, naming the field, the value and what was
    expected (not later, where it is used)."""
    with pytest.raises(TransmissionError, match=match):
        make()


def test_bad_spec_of_a_joint_names_the_joint():
    with pytest.raises(TransmissionError, match=r"'j' \(PFVA\): Pi_M block .* not positive"):
        Transmission(["j"], {"j": PFVA(10.0, InputSpec(0.0), InputSpec(1))})
    tr = Transmission(["j"], {"j": PFVA(10.0, InputSpec(1), InputSpec(1))})
    with pytest.raises(TransmissionError, match=r"joint 'j': PFVA: rsf = -1.0 is singular"):
        tr.with_rsf(-1.0)
    with pytest.raises(TransmissionError, match=r"joint 'j': PFVA: gear_inertia = -1"):
        tr.replace("j", gear_inertia=-1.0)


def test_low_rsf_opt_in_and_negative_ratio():
    tr = Transmission(["j"], {"j": PFVA(0.5, InputSpec(1e-3), InputSpec(1e-3),
                                        allow_low_rsf=True)})
    assert tr.g[1] / tr.g[0] == pytest.approx(0.5)
    neg = Transmission(["j"], {"j": PFVA(-24.3, InputSpec(1e-3), InputSpec(1e-3))})
    assert neg.g.sum() == pytest.approx(1.0)
    assert neg.g[1] / neg.g[0] == pytest.approx(-24.3)


def test_unknown_and_missing_joints():
    with pytest.raises(TransmissionError, match=r"unknown joint\(s\) \['jx'\].*joint1"):
        Transmission(J3, {**arm3r.design_case(3), "jx": Gear()})
    with pytest.raises(TransmissionError, match=r"no transmission spec for joint\(s\) "
                                                r"\['joint3'\]"):
        Transmission(J3, {k: v for k, v in arm3r.design_case(3).items() if k != "joint3"})
    with pytest.raises(KeyError, match="unknown input 'joint1.xx'"):
        arm3r.transmission(3).index("joint1.xx")


def _mixed() -> Transmission:
    return Transmission(J3, {
        "joint1": PFVA(255.4, InputSpec(9e-6, efficiency=0.3, backdrive_efficiency=0.225,
                                        viscous=0.01, coulomb=0.1, coulomb_neg=0.12),
                       InputSpec(0.0641, efficiency=0.997), gear_inertia=0.0146),
        "joint2": PFVA(-24.3, InputSpec(4e-5, backend_ratio=0.4383),
                       InputSpec(0.03), gear_train=(1e-5, 2e-5, 3e-4)),
        "joint3": Gear(100.0, InputSpec(2e-4, efficiency=0.8, viscous=0.02), gear_inertia=1e-5),
    }, offsets={"joint2": 0.1})


def _same(a: Transmission, b: Transmission) -> None:
    assert a.specs == b.specs
    np.testing.assert_array_equal(a.offset, b.offset)
    np.testing.assert_array_equal(a.Pi, b.Pi)


def test_toml_round_trip(tmp_path):
    tr = _mixed()
    p = write_toml(tmp_path / "spec.toml", tr)
    back, eff = read_toml(p, J3)
    _same(tr, back)
    assert eff == []
    assert "[joints.joint1.va]" in p.read_text()


def test_urdf_transmission_round_trip(tmp_path):
    tr = _mixed()
    text = urdf_with_transmissions(arm3r.urdf_path().read_text(), tr)
    f = tmp_path / "arm.urdf"
    f.write_text(text)
    specs, offsets = read_urdf_transmissions(f)
    _same(tr, Transmission(J3, specs, offsets))
    rob = load_urdf(f, gravity=arm3r.GRAVITY, tool_frame="tool")
    _same(tr, rob.transmission)
    # and TOML -> URDF -> TOML
    d1 = transmission_to_dict(rob.transmission)
    _same(transmission_from_dict(d1, J3)[0], tr)


@settings(max_examples=30, deadline=None)
@given(rsf=st.lists(st.one_of(st.floats(1.0, 1e4), st.floats(-1e4, -1.01)), min_size=3,
                    max_size=3),
       iv=st.floats(1e-7, 1.0), i_f=st.floats(1e-7, 1.0), eta=st.floats(0.05, 1.0))
def test_spec_round_trip_property(tmp_path_factory, rsf, iv, i_f, eta):
    tr = Transmission(J3, {j: PFVA(r, InputSpec(iv, efficiency=eta), InputSpec(i_f),
                                   gear_inertia=0.0146) for j, r in zip(J3, rsf)})
    d = tmp_path_factory.mktemp("rt")
    back, _ = read_toml(write_toml(d / "s.toml", tr), J3)
    _same(tr, back)
    specs, offs = read_urdf_transmissions(d / "x.urdf", text=urdf_with_transmissions(
        arm3r.urdf_path().read_text(), tr))
    _same(tr, Transmission(J3, specs, offs))


def test_committed_case_specs_match_code():
    for case in (1, 2, 3):
        back, _ = read_toml(arm3r.urdf_path().with_name(f"planar3r_case{case}.toml"), J3)
        _same(arm3r.transmission(case), back)
    specs, offs = read_urdf_transmissions(arm3r.urdf_path())
    _same(arm3r.transmission(3), Transmission(J3, specs, offs))


def test_toml_errors(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[joints.joint1]\ntype = "pfva"\nrsf = 24.3\nspeed = 3\n')
    with pytest.raises(TransmissionError, match=r"joints.joint1: unknown key\(s\) \['speed'\]"):
        read_toml(f)
    f.write_text('[joints.joint1]\ntype = "hydraulic"\n')
    with pytest.raises(TransmissionError, match="type = 'hydraulic'; expected 'pfva' or 'gear'"):
        read_toml(f)
    f.write_text("[joints.joint1\n")
    with pytest.raises(TransmissionError, match="not valid TOML"):
        read_toml(f)
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        read_toml(tmp_path / "nope.toml")


def test_urdf_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.urdf"):
        load_urdf(tmp_path / "missing.urdf")
    text = arm3r.urdf_path().read_text().replace(
        '<geometry><sphere radius="0.02"/></geometry>',
        '<geometry><mesh filename="meshes/tool.stl"/></geometry>')
    f = tmp_path / "mesh.urdf"
    f.write_text(text)
    with pytest.raises(FileNotFoundError, match=r"mesh 'meshes/tool.stl' of link 'tool'"):
        load_urdf(f, arm3r.transmission(3), check_meshes=True)
    with pytest.warns(UserWarning, match=r"mesh 'meshes/tool.stl' of link 'tool' not found "
                      r"\(meshes do not matter for dynamics"):
        rob = load_urdf(f, arm3r.transmission(3))      # default: one warning line
    with pytest.raises(FileNotFoundError, match=r"mesh 'meshes/tool.stl'"):
        rob.check_meshes()                             # where geometry is drawn
    with pytest.raises(TransmissionError, match=r"joint\(s\) \['elbow'\] that the URDF"):
        load_urdf(arm3r.urdf_path(), {**arm3r.design_case(3), "elbow": Gear()})


def test_example_robot_data_by_name():
    root = example_robot_data_dir()
    assert (root / "robots").is_dir()
    assert "site-packages" in str(root) or root.exists()
    ur5 = example_robot("ur5")
    assert ur5.n == 6 and ur5.m == 12
    panda = example_robot("panda")
    assert panda.n == 7 and "panda_finger_joint1" not in panda.joint_names
    with pytest.raises(KeyError, match="unknown example robot 'r2d2'"):
        example_robot("r2d2")


def test_nan_and_shape_errors():
    rob = arm3r.robot(3)
    z = np.zeros(6)
    with pytest.raises(ValueError, match=r"dphi is not finite at sample 0, joint2.va: nan"):
        D.inverse_dynamics(rob, z, np.array([0, np.nan, 0, 0, 0, 0]), z)
    with pytest.raises(ValueError, match=r"phi has shape \(5,\); expected \(6,\) or \(T, 6\)"):
        D.inverse_dynamics(rob, np.zeros(5), z, z)
    with pytest.raises(ValueError, match="efficiency = 'magic'"):
        D.inverse_dynamics(rob, z, z, z, efficiency="magic")
    with pytest.raises(KeyError, match="frame 'hand' is not in the model"):
        D.inverse_dynamics(rob, z, z, z, {"hand": np.ones(6)})
    with pytest.raises(ValueError, match=r"wrench at 'tool' is not finite"):
        D.inverse_dynamics(rob, z, z, z, {"tool": np.full(6, np.inf)})
