"""Smoke test of the benchmark runner: structure and sanity of results.json, no timings."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pfva_dyn import bench as benchmark
from pfva_dyn import dynamics


def _ratios(res: dict) -> list[tuple[str, str, dict]]:
    out = [(r, k, v) for r, d in res["robots"].items() for k, v in d["ratios"].items()]
    out += [(r, k, v) for r, d in res.get("mujoco", {}).items() for k, v in d["ratios"].items()]
    return out


def test_quick_runner_writes_valid_json(tmp_path: Path) -> None:
    p = argparse.ArgumentParser()
    benchmark.add_arguments(p)
    try:
        import mujoco  # noqa: F401
        mj = "3r"
    except ImportError:
        mj = "none"
    args = p.parse_args(["--quick", "--out", str(tmp_path), "--robots", "3r", "--T", "20",
                         "--batch", "4", "--repeats", "2", "--min-time", "0.001",
                         "--mujoco-robot", mj, "--mujoco-seconds", "0.2"])
    assert benchmark.run(args) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert (tmp_path / "scaling.png").stat().st_size > 0
    assert {"meta", "robots", "mujoco", "scaling"} <= set(res)
    assert res["meta"]["quick"] is True and res["meta"]["T"] == 20
    r = res["robots"]["3r"]
    assert r["n"] == 3 and r["m"] == 6
    assert set(benchmark.TARGETS) <= set(r["ratios"])
    for op in {v[0] for v in benchmark.TARGETS.values()} | {v[1] for v in
                                                            benchmark.TARGETS.values()}:
        assert math.isfinite(r["times_us"][op]) and r["times_us"][op] > 0
    ratios = _ratios(res)
    assert ratios
    for robot, name, v in ratios:
        assert math.isfinite(v["value"]) and v["value"] > 0, (robot, name, v)
        base = {"value", "target", "kind", "met", "num", "den"}
        if v["target"] is None:
            assert v["met"] is None and set(v) == base
        else:
            assert v["kind"] in ("max", "min") and isinstance(v["met"], bool)
            # a target is checked on back-to-back pairs of its two ops
            assert set(v) == base | {"value_interleaved", "q25", "q75", "pairs"}
            assert v["q25"] <= v["value"] <= v["q75"] and v["pairs"] == 3
            assert math.isfinite(v["value_interleaved"]) and v["value_interleaved"] > 0
    if mj != "none":
        m = res["mujoco"][mj]
        # Simulation.run (euler, rk4; with and without PID) against mj_step, in one run
        assert set(benchmark.SIM_TARGETS) <= set(m["ratios"])
        assert all(m["times_us"][f"sim.{k}"] > 0 for k in ("euler", "euler_pid", "rk4",
                                                           "rk4_pid"))
        for st in m["settings"].values():
            assert math.isfinite(st["acc_rel_err_median"]) and st["ours_drift_rad"] == 0.0
            assert math.isfinite(st["drift_max_rad"])


def test_quick_mode_as_ci_runs_it(tmp_path: Path) -> None:
    """``benchmarks/run.py --quick`` exactly, as documented: every robot of the quick set,
    MuJoCo included when installed (it is in the test extra)."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, str(root / "benchmarks" / "run.py"), "--quick",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    out = json.loads((tmp_path / "results.json").read_text())
    assert out["meta"]["quick"] is True
    assert {"3r", "panda", "chain12", "chain48"} <= set(out["robots"])
    for robot, name, v in _ratios(out):
        assert math.isfinite(v["value"]) and v["value"] > 0, (robot, name, v)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return
    assert out["mujoco"], "MuJoCo is installed but the quick run skipped it"


def test_mujoco_model_matches_exact_model() -> None:
    mujoco = pytest.importorskip("mujoco")
    rd = benchmark.diagonal_coupling(benchmark.make_robot("3r"))
    tr = rd.transmission
    assert np.allclose(tr.Pi, np.diag(np.diag(tr.Pi)))
    stiff = {"solref": (0.002, 1.0), "solimp": (0.9999, 0.9999, 0.001, 0.5, 2)}
    mm = mujoco.MjModel.from_xml_string(benchmark.mujoco_mjcf(rd, **stiff))
    md = mujoco.MjData(mm)
    assert mm.nv == rd.n + rd.m and mm.neq == rd.n
    rng = np.random.default_rng(3)
    phi, dphi, gam = rng.normal(size=rd.m), rng.normal(size=rd.m) * 0.1, rng.normal(size=rd.m)
    md.qpos[:] = np.concatenate([tr.G @ phi, phi])
    md.qvel[:] = np.concatenate([tr.G @ dphi, dphi])
    md.qfrc_applied[:] = np.concatenate([np.zeros(rd.n), gam])
    mujoco.mj_forward(mm, md)
    ref = dynamics.forward_dynamics(rd, phi, dphi, gam)
    assert np.linalg.norm(md.qacc[rd.n:] - ref) < 1e-2 * np.linalg.norm(ref)
