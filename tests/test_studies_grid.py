"""RSF studies: the catalog, the 27-design 3R grid against the dissertation's cases, and the
vectorized objectives against the per-design partitioned inverse dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.dynamics import metrics, partitioned_inverse_dynamics
from pfva_dyn.dynamics.kinematics import inverse_velocity
from pfva_dyn.model import PFVA, InputSpec, Transmission, arm3r, example_robot, load_urdf
from pfva_dyn.studies import (
    Catalog,
    CatalogError,
    DesignSpace,
    Study,
    andantex_catalog,
    default_catalog,
    run_finishing_task,
)
from pfva_dyn.studies.taskdata import fourier_task_data, mass_matrices

CASES = {1: (255.4, 255.4, 255.4), 2: (1.0, 1.0, 1.0), 3: (255.4, 24.3, 1.0)}


@pytest.fixture(scope="module")
def grid():
    robot = arm3r.robot(3)
    study = Study(robot, "finishing", DesignSpace.grid([1, 24.3, 255.4], robot.joint_names))
    return study, study.run(None, progress=False)


def _row(tab, rsf):
    m = np.ones(len(tab), bool)
    for j, v in zip(arm3r.JOINTS, rsf):
        m &= tab[f"rsf.{j}"].to_numpy() == v
    assert m.sum() == 1
    return tab[m].iloc[0]


def _case_robot(case):
    return load_urdf(arm3r.urdf_path(), str(arm3r.urdf_path().parent / f"planar3r_case{case}.toml"),
                     gravity=arm3r.GRAVITY, tool_frame="tool")


# ------------------------------------------------------------------------------ catalog
def test_default_catalog_reproduces_the_case_specs_exactly(grid):
    study, _ = grid
    for case, rsf in CASES.items():
        mine = study.model().transmission(np.array(rsf))
        ref = _case_robot(case).transmission
        for a in ("G", "Pi", "eta_forward", "eta_backdrive", "armature"):
            assert np.array_equal(getattr(mine, a), getattr(ref, a)), (case, a)


def test_catalog_efficiency_and_inertia_curves():
    cat = default_catalog()
    va, vb = cat.curves["va_efficiency"], cat.curves["va_backdrive_efficiency"]
    for r, f, b in ((66.85, 0.45, 0.22), (37, 0.60, 0.33), (24.27, 0.69, 0.55),
                    (17.61, 0.76, 0.73), (3.7, 0.95, 0.94)):           # Table 5.1
        assert va(np.array(r)) == f and vb(np.array(r)) == b
    assert cat.curves["fa_efficiency"](np.array(37.0)) == 0.98
    # linear in log rho between knots: the geometric mean of 3.7 and 17.61 is half-way
    mid = np.sqrt(3.7 * 17.61)
    assert va(np.array(mid)) == pytest.approx(0.5 * (0.95 + 0.76), rel=1e-12)
    # log-log inertia between the 20 N m (0.0006) and 39.84 N m (0.0014) motors
    I = cat.curves["prime_mover_inertia"]
    t1, t2 = 20.0, 40.0 * 255.4 / 256.4
    tm = np.sqrt(t1 * t2)
    assert I(np.array(tm)) == pytest.approx(np.sqrt(0.0006 * 0.0014), rel=1e-12)
    assert cat.rsf_range == (1.0, 255.4)
    a = cat.actuators(np.array(255.4), np.array(150.0))
    assert a.torque_va == pytest.approx(0.585, abs=1e-3) and a.inertia_va == 9.2436e-6
    assert andantex_catalog().rsf_range == (3.7, 66.85)


def test_catalog_range_errors():
    cat = default_catalog()
    with pytest.raises(CatalogError, match=r"joint 'j2': rsf = 300 is outside .*\[1, 255.4\]"):
        cat.check(np.array([[10.0, 300.0]]), np.array([[50.0, 50.0]]), joints=["j1", "j2"])
    with pytest.raises(CatalogError, match="VA design torque .* prime-mover range"):
        cat.check(np.array([[255.4]]), np.array([[12.0]]), joints=["j5"])
    cat.check(np.array([[300.0]]), np.array([[12.0]]), joints=["j5"], extrapolate=True)
    I = cat.curves["prime_mover_inertia"]
    lo = I.range[0]
    # extrapolation continues the first log-log segment
    x0, x1 = I.x[:2]
    y0, y1 = I.y[:2]
    slope = np.log(y1 / y0) / np.log(x1 / x0)
    assert I(np.array(lo / 2), extrapolate=True) == pytest.approx(y0 * 0.5**slope, rel=1e-12)


@pytest.mark.parametrize("suffix", [".csv", ".toml"])
def test_catalog_file_round_trip(tmp_path, suffix):
    cat = default_catalog()
    p = cat.save(tmp_path / f"cat{suffix}")
    back = Catalog.from_file(p)
    assert back.fingerprint() == cat.fingerprint()
    bad = tmp_path / "bad.csv"
    bad.write_text("quantity,x,value\nva_efficiency,3,0.9\nfa_efficiency,3,1.7\n"
                   "prime_mover_inertia,1,1e-5\n")
    with pytest.raises(CatalogError, match=r"fa_efficiency = 1.7 must lie in \(0, 1\]"):
        Catalog.from_file(bad)
    bad.write_text("quantity,x,value\nspeed,3,0.9\n")
    with pytest.raises(CatalogError, match="quantity = 'speed'"):
        Catalog.from_file(bad)


# ------------------------------------------------------------------------------ the 3R grid
def test_grid_contains_the_three_cases_with_the_published_numbers(grid):
    study, res = grid
    tab = res.table
    assert len(tab) == 27 and tab.filter(like="rsf.").drop_duplicates().shape[0] == 27
    c3 = _row(tab, CASES[3])
    steps = np.array([c3[f"fa_response.{j}"] for j in arm3r.JOINTS])
    np.testing.assert_allclose(steps, [6.294, 1.008, 1.06], rtol=0.02)
    c1 = _row(tab, CASES[1])
    assert c1["sensitivity.joint1"] == pytest.approx(1131, rel=1e-3)
    assert c1["fa_response.joint1"] / c1["va_response.joint1"] == pytest.approx(1131, rel=1e-3)
    assert c1["design_torque_va.joint1"] == pytest.approx(0.585, abs=1e-3)
    assert c1["design_torque_fa.joint1"] == pytest.approx(149.415, abs=1e-3)
    assert _row(tab, CASES[2])["coupling_max"] == 0.25
    assert _row(tab, CASES[3])["coupling.joint2"] == pytest.approx(0.038, abs=1e-3)
    # and they equal the core's finishing task on the case specs (load_step, peaks)
    for case, rsf in CASES.items():
        core = run_finishing_task(_case_robot(case))
        row = _row(tab, rsf)
        step = core.load_step(40.0)
        np.testing.assert_allclose([row[f"fa_response.{j}"] for j in arm3r.JOINTS],
                                   np.abs(step[1]), rtol=1e-10)
        np.testing.assert_allclose([row[f"va_response.{j}"] for j in arm3r.JOINTS],
                                   np.abs(step[0]), rtol=1e-10)
        tot = core.torques.total
        np.testing.assert_allclose([row[f"peak_torque_va.{j}"] for j in arm3r.JOINTS],
                                   np.abs(tot[:, :3]).max(0), rtol=1e-12)
        np.testing.assert_allclose([row[f"peak_torque_fa.{j}"] for j in arm3r.JOINTS],
                                   np.abs(tot[:, 3:]).max(0), rtol=1e-12)


def test_grid_objectives_against_the_metrics_module(grid):
    study, res = grid
    tab = res.table
    td = study.task_data()
    for case, rsf in CASES.items():
        rob = _case_robot(case)
        row = _row(tab, rsf)
        phi = inverse_velocity(rob, td.theta)
        dphi = inverse_velocity(rob, td.dtheta)
        moving = np.linalg.norm(td.dtheta, axis=1) > 1e-9
        ev, ef = metrics.pvke(rob, phi[moving], dphi[moving])
        assert row["pvke_fa"] == pytest.approx(np.mean(ef), rel=1e-9, abs=1e-12)
        g = metrics.grsf(rob, phi[0], frame="tool", rows=(0, 1, 5))
        assert row["grsf_min"] == pytest.approx(g["grsf_min"], rel=1e-9)
        assert row["grsf_max"] == pytest.approx(g["grsf_max"], rel=1e-9)
        tr = rob.transmission
        eta = metrics.overall_efficiency(1 / tr.rsf, tr.rsf, tr.eta_forward[:3],
                                         tr.eta_forward[3:])
        np.testing.assert_allclose([row[f"efficiency.{j}"] for j in arm3r.JOINTS], eta,
                                   rtol=1e-12)
        # futile energy over output energy, from the metrics' definition sample by sample
        tq = partitioned_inverse_dynamics(rob, phi, dphi, inverse_velocity(rob, td.ddtheta),
                                          td.wrenches, efficiency="dissertation")
        P_o = td.tau * td.dtheta
        fpr = metrics.futile_power_ratio(tq.total[:, :3], dphi[:, :3], dphi[:, 3:], P_o)
        fut = np.nan_to_num(fpr * np.abs(P_o))
        assert row["futile_power"] == pytest.approx((td.w @ fut).sum()
                                                    / (td.w @ np.abs(P_o)).sum(), rel=1e-9)


def test_best_designs_and_pareto(grid):
    _, res = grid
    s = res.summary
    assert s["best"]["fa_share"]["rsf"] == {j: 255.4 for j in arm3r.JOINTS}
    assert s["best"]["peak_torque_fa"]["rsf"] == {j: 1.0 for j in arm3r.JOINTS}
    assert s["best"]["coupling_max"]["rsf"] == {j: 255.4 for j in arm3r.JOINTS}
    tab = res.table
    front = tab[tab["pareto"]]
    # no design on the front is dominated by any design of the grid
    cols, sg = ["fa_share", "peak_torque_fa", "coupling_max", "efficiency_mean"], [-1, 1, 1, -1]
    F = tab[cols].to_numpy() * sg
    for i in front.index:
        f = F[i]
        dom = np.all(F <= f, axis=1) & np.any(F < f, axis=1)
        assert not dom.any()
    off = tab[~tab["pareto"]].index
    for i in off:
        f = F[i]
        assert (np.all(F <= f, axis=1) & np.any(F < f, axis=1)).any()


# ------------------------------------------------------------------------------ cross-checks
def _compare(study, rsf_rows, efficiencies=("dissertation", "power_flow", "lossless"),
             rtol=1e-9):
    td = study.task_data()
    M = mass_matrices(study.robot, td.theta)
    for r in rsf_rows:
        tr = study.model().transmission(np.asarray(r))
        rd = study.robot.with_transmission(tr)
        phi = inverse_velocity(rd, td.theta - tr.offset)
        dphi = inverse_velocity(rd, td.dtheta)
        ddphi = inverse_velocity(rd, td.ddtheta)
        P = study.model().params(np.asarray(r)[None, :])
        for eff in efficiencies:
            ref = partitioned_inverse_dynamics(rd, phi, dphi, ddphi, td.wrenches or None,
                                               efficiency=eff)
            from pfva_dyn.studies import design_torques, evaluate

            mine = design_torques(td, P, M, efficiency=eff)
            assert mine.names == ref.names
            for c in ref.components:
                a, b = getattr(mine, c), getattr(ref, c)
                scale = np.abs(ref.total).max()
                np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale, err_msg=(r, eff, c))
            o = evaluate(td, P, efficiency=eff)
            n = rd.n
            pk = np.abs(ref.total).max(0)
            pw = np.abs(ref.total * dphi).max(0)
            for j, nm in enumerate(rd.joint_names):
                assert o[f"peak_torque_va.{nm}"][0] == pytest.approx(pk[j], rel=1e-12)
                assert o[f"peak_power_va.{nm}"][0] == pytest.approx(pw[j], rel=1e-12)
                if tr.is_pfva[j]:
                    k = list(ref.names).index(f"{nm}.fa")
                    assert o[f"peak_torque_fa.{nm}"][0] == pytest.approx(pk[k], rel=1e-12)
                    assert o[f"peak_power_fa.{nm}"][0] == pytest.approx(pw[k], rel=1e-12)
            del n


def test_vectorized_equals_partitioned_inverse_dynamics_3r(grid):
    study, _ = grid
    rng = np.random.default_rng(3)
    rows = [CASES[3], *np.exp(rng.uniform(0, np.log(255.4), (2, 3)))]
    cont = Study(study.robot, study.task_data(), DesignSpace.ranges([(1, 255.4)],
                                                                     arm3r.JOINTS))
    _compare(cont, rows)


def test_vectorized_equals_partitioned_inverse_dynamics_panda_own_actuators():
    """Panda, Fourier task, catalog 'keep': back-end ratios, gear trains, friction, a Gear
    joint held fixed, power-flow and the dissertation's efficiency placement."""
    panda = example_robot("panda")
    rng = np.random.default_rng(0)
    specs = {}
    for k, j in enumerate(panda.joint_names):
        specs[j] = PFVA(rsf=float(rng.uniform(2, 100)),
                        va=InputSpec(inertia=1e-4 * (1 + k), backend_ratio=0.4383,
                                     efficiency=0.8, backdrive_efficiency=0.6, viscous=1e-3,
                                     coulomb=0.02, coulomb_neg=0.03),
                        fa=InputSpec(inertia=5e-3, efficiency=0.97, backdrive_efficiency=0.95,
                                     viscous=2e-3, coulomb=0.3, coulomb_neg=0.2),
                        gear_inertia=0.0146, gear_train=(1e-5, 2e-6, 3e-5))
    from pfva_dyn.model import Gear

    specs["panda_joint7"] = Gear(50.0, InputSpec(inertia=1e-5, efficiency=0.9,
                                                 backdrive_efficiency=0.7, coulomb=0.01))
    robot = panda.with_transmission(Transmission(panda.joint_names, specs))
    td = fourier_task_data(robot, samples=400, duration=4.0)
    study = Study(robot, td, DesignSpace.ranges([(1.5, 300)], panda.joint_names[:6]),
                  catalog="keep")
    rows = np.exp(rng.uniform(np.log(1.5), np.log(300), (2, 6)))
    _compare(study, rows, efficiencies=("dissertation", "power_flow"))


def test_catalog_designs_cross_check_on_panda_with_extrapolation():
    panda = example_robot("panda")
    td = fourier_task_data(panda, samples=300, duration=3.0)
    study = Study(panda, td, DesignSpace.grid([1, 24.3, 255.4], panda.joint_names),
                  extrapolate=True)
    _compare(study, [(255.4, 1, 24.3, 255.4, 1, 24.3, 255.4)], efficiencies=("power_flow",))
