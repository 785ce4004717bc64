"""Windowed free-run comparison: simulate from measured torques, compare joint angles."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...model import PFVARobot
from ..states.preparation import PreparedRun

# --------------------------------------------------------------------------------------------
# free run
# --------------------------------------------------------------------------------------------


def free_run(
    robot: PFVARobot,
    run: PreparedRun,
    *,
    window: float = 0.2,
    substeps: int = 1,
    max_windows: int | None = 20,
    smooth: float = 1e-2,
    efficiency: str = "lossless",
    diverge_rad: float = 1.0,
) -> dict[str, Any]:
    """Free-run (simulation) residual: integrate the model from the measured torques.

    An open-loop robot drifts away within seconds, so the run is cut into windows of
    ``window`` seconds; each window starts from the measured state and is integrated by
    semi-implicit Euler on the run's grid (``substeps`` per sample) driven by the measured
    input torques. The joint-angle error at the end of each window and its RMS over the window
    are reported.

    Parameters
    ----------
    robot : PFVARobot
        The model (its effects are included, Coulomb terms smoothed by ``smooth`` [rad/s]).
    run : PreparedRun
    window : float
        Window length [s].
    substeps : int
        Integration substeps per grid step.
    max_windows : int, optional
        At most this many windows, evenly spread (cost control).
    diverge_rad : float
        A window stops where a joint angle error exceeds this [rad] or the state is not
        finite; it is listed under ``diverged`` with the time, and its RMS covers the samples
        before.

    Returns
    -------
    dict
        ``window_s``, ``t0`` (start of each window [s]), ``rms_joint`` ((windows, n) joint
        angle RMS error [rad]), ``rms_total`` [rad], ``final_error`` ((windows, n) [rad]),
        ``diverged`` (list of {``t0``, ``t``}: windows whose simulation ran away, and when).
    """
    from ...dynamics import forward_dynamics

    tr = robot.transmission
    dt = run.dt / substeps
    nw = int(window / run.dt)
    starts = np.arange(0, run.t.size - nw - 1, nw)
    if max_windows is not None and starts.size > max_windows:
        starts = starts[np.linspace(0, starts.size - 1, max_windows).astype(int)]
    if run.cmap.kinematic:
        raise ValueError(
            f"free_run simulates with the measured torque of every joint; the "
            f"kinematic joints {list(run.cmap.kinematic)} have none (leave out "
            "--free-run, or log their torques)"
        )
    gamma = run.tau / run.cmap.torque_scale
    rms, fin, t0, diverged = [], [], [], []
    for s in starts:
        phi = run.phi[s].copy()
        dphi = run.dphi[s].copy()
        err = []
        t_div = None
        for k in range(nw):
            for _ in range(substeps):
                dd = forward_dynamics(robot, phi, dphi, gamma[s + k], smooth=smooth)
                dphi = dphi + dt * dd
                phi = phi + dt * dphi
            e = tr.joint_positions(phi) - tr.joint_positions(run.phi[s + k + 1])
            if not (
                np.all(np.isfinite(phi))
                and np.all(np.isfinite(dphi))
                and np.abs(e).max() < diverge_rad
            ):
                t_div = float(run.t[s + k + 1])  # the open-loop model ran away: stop here
                break
            err.append(e)
        if t_div is not None:
            diverged.append({"t0": float(run.t[s]), "t": t_div})
        if not err:
            continue
        err = np.array(err)
        rms.append(np.sqrt(np.mean(err**2, axis=0)))
        fin.append(err[-1])
        t0.append(float(run.t[s]))
    rms_a = np.array(rms)
    return {
        "window_s": float(nw * run.dt),
        "t0": t0,
        "rms_joint": rms_a.tolist(),
        "final_error": np.array(fin).tolist(),
        "rms_total": float(np.sqrt(np.mean(rms_a**2))) if rms_a.size else None,
        "diverged": diverged,
        "diverge_rad": diverge_rad,
        "joints": list(tr.joint_names),
        "efficiency": efficiency,
    }
