"""One design of a design study's results table, rebuilt and played on its task.

A study folder holds ``results.parquet`` (or ``results.csv``): one row per design, with a
column ``rsf.<joint>`` per PFVA joint it varies (plus objectives), and optionally
``summary.json``. :func:`design_robot` reads row K and rebuilds the design with
``robot.with_rsf``; :func:`design_playback` runs it on the study's task (the finishing
task unless ``summary.json`` names another; a ``fourier`` or trajectory-``file`` task is
rebuilt from the summary's task record and played with the minimum-norm input motion, as
the study evaluated it, see :func:`design_task_playback`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["read_results", "design_rsf", "design_robot", "study_robot", "design_task",
           "design_task_playback", "TASKS"]

TASKS = ("finishing", "fourier", "file")
"""Tasks a study design can be played on."""


def read_results(folder: str | Path, only_rsf: bool = False) -> dict[str, np.ndarray]:
    """The results table of a study folder as columns (name → (N,) array); with
    ``only_rsf`` only the design number and ``rsf.<joint>`` columns (a parquet table of a
    million designs is then not read whole)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"study folder {str(folder)!r} not found")
    pq_path, csv_path = folder / "results.parquet", folder / "results.csv"
    if pq_path.is_file():
        try:
            import pyarrow.parquet as pq
        except ImportError:
            raise ImportError("reading results.parquet needs pyarrow: pip install "
                              "'pfva-dyn[parquet]'") from None
        names = pq.ParquetFile(pq_path).schema_arrow.names
        keep = [c for c in names if not only_rsf or c.startswith("rsf.")
                or c in ("design", "design_id", "id")]
        table = pq.read_table(pq_path, columns=keep)
        return {name: np.asarray(table.column(name).to_numpy(zero_copy_only=False))
                for name in table.column_names}
    if csv_path.is_file():
        import csv

        with csv_path.open(newline="") as f:
            rows = list(csv.reader(f))
        if not rows:
            raise ValueError(f"{csv_path} is empty; expected a header row and one row per "
                             "design")
        head, body = rows[0], rows[1:]
        cols: dict[str, np.ndarray] = {}
        for i, name in enumerate(head):
            vals = [r[i] if i < len(r) else "" for r in body]
            try:
                cols[name] = np.array([float(v) if v != "" else np.nan for v in vals])
            except ValueError:
                cols[name] = np.array(vals, dtype=object)
        return cols
    raise FileNotFoundError(f"study folder {folder} has neither results.parquet nor "
                            "results.csv")


def _row_index(cols: dict[str, np.ndarray], k: int, folder: Path) -> int:
    n = len(next(iter(cols.values()))) if cols else 0
    for key in ("design", "design_id", "id"):
        if key in cols:
            try:
                ids = np.asarray(cols[key], dtype=float)
            except (TypeError, ValueError):
                continue
            hit = np.flatnonzero(ids == k)
            if len(hit):
                return int(hit[0])
    if not 0 <= k < n:
        raise ValueError(f"--design {k}: the study in {folder} has {n} designs (rows 0.."
                         f"{n - 1})")
    return int(k)


def design_rsf(folder: str | Path, k: int, robot: Any) -> dict[str, float]:
    """The RSF values ``{joint: ρ}`` of design ``k`` (its ``design``/``id`` column value,
    else its row number, from 0) for the PFVA joints of ``robot`` the table names."""
    folder = Path(folder)
    cols = read_results(folder, only_rsf=True)
    i = _row_index(cols, int(k), folder)
    tr = robot.transmission
    pf = [tr.joint_names[j] for j in tr.pfva_joint]
    out = {}
    for name, col in cols.items():
        if not name.startswith("rsf."):
            continue
        joint = name[4:]
        if joint not in robot.joint_names:
            raise ValueError(f"{folder}: column {name!r} names joint {joint!r}, which robot "
                             f"{robot.name!r} does not have; its joints are "
                             f"{list(robot.joint_names)} (give the study's --robot)")
        if joint not in pf:
            continue
        v = float(col[i])
        if not np.isfinite(v):
            raise ValueError(f"{folder}: design {k} has {name} = {col[i]!r}; expected a "
                             "finite RSF")
        out[joint] = v
    if not out:
        raise ValueError(f"{folder}: the results table has no rsf.<joint> column for the "
                         f"PFVA joints {pf} of {robot.name!r}; columns are {sorted(cols)}")
    return out


def study_robot(folder: str | Path, robot: Any) -> Any:
    """``robot`` as the study in ``folder`` ran it: a PFVA on each varied joint (an
    ``rsf.J`` column) that has none (:func:`pfva_dyn.model.with_pfvas`), as ``pfva study``
    gives it."""
    from ..model import with_pfvas

    varied = [c[4:] for c in read_results(folder) if c.startswith("rsf.")]
    return with_pfvas(robot, [j for j in varied if j in robot.joint_names])


def design_robot(folder: str | Path, k: int, robot: Any) -> Any:
    """``robot`` with the drive of design ``k`` (:func:`pfva_dyn.studies.load_design`),
    named by its URDF robot, the design number and its ρ per joint (``"planar3r, design 13
    (ρ 24.3/24.3/24.3)"``, not the name of the drive it replaced, such as
    ``planar3r-case3``): the page title, the legend and every label of ``pfva view --study
    DIR --design K`` carry it."""
    from ..studies import design_label, load_design

    robot = study_robot(folder, robot)   # a varied joint without a PFVA gets one first
    rsf = design_rsf(folder, k, robot)
    design = load_design(folder, k, robot)
    design.name = f"{robot.model.name or robot.name}, {design_label(k, rsf)}"
    return design


def design_task(folder: str | Path) -> str:
    """The task a study ran its designs on (``summary.json``'s ``task``; default
    ``"finishing"``)."""
    p = Path(folder) / "summary.json"
    if not p.is_file():
        return "finishing"
    try:
        summary = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}: not valid JSON ({e})") from None
    task = summary.get("task", "finishing") if isinstance(summary, dict) else "finishing"
    if isinstance(task, dict):
        task = task.get("name", "finishing")
    task = str(task)
    if isinstance(summary, dict) and isinstance(summary.get("task"), dict):
        task = str(summary["task"].get("kind", task))
    if task not in TASKS:
        raise ValueError(f"{p}: task {task!r} cannot be played back; known tasks: "
                         f"{list(TASKS)}")
    return task


def design_task_playback(folder: str | Path, design: Any, robot: Any) -> Any:
    """A :class:`~pfva_dyn.view.playback.Playback` of ``design`` on the ``fourier`` or
    ``file`` task of the study in ``folder``.

    The task is rebuilt on ``robot`` (the study's robot) from ``summary.json``'s task record
    (seed, samples, duration; the file's path); the inputs follow the minimum-norm inverse
    φ = G⁺θ of the design, as the study evaluates designs, and the input torques are the
    design's inverse dynamics with the study's efficiency placement and the task's wrenches.
    """
    from ..dynamics import inverse_dynamics
    from ..dynamics.kinematics import inverse_position, inverse_velocity
    from ..studies import file_task_data, fourier_task_data
    from .playback import Playback, modes_from_powers

    p = Path(folder) / "summary.json"
    summary = json.loads(p.read_text())
    info = summary.get("task") if isinstance(summary, dict) else None
    if not isinstance(info, dict) or info.get("kind") not in ("fourier", "file"):
        raise ValueError(f"{p}: no fourier or file task record; found {info!r}")
    robot = study_robot(folder, robot)
    frame = info.get("frame") or robot.tool_frame
    if frame != robot.tool_frame:            # the study's --tool-frame
        robot = type(robot)(robot.model, robot.transmission, effects=robot.effects,
                            name=robot.name, urdf_path=robot.urdf_path, tool_frame=frame,
                            package_dirs=robot.package_dirs)
    tau_d = summary.get("design_torque")
    if info["kind"] == "fourier":
        td = fourier_task_data(robot, samples=int(info["samples"]),
                               duration=float(info["duration"]), seed=int(info["seed"]),
                               design_torque=tau_d)
    else:
        td = file_task_data(robot, info["path"], samples=info.get("samples"),
                            design_torque=tau_d)
    phi = inverse_position(design, td.theta)
    dphi = inverse_velocity(design, td.dtheta)
    ddphi = inverse_velocity(design, td.ddtheta)
    eff = str(summary.get("efficiency", "dissertation"))
    gamma = inverse_dynamics(design, phi, dphi, ddphi, td.wrenches or None, efficiency=eff)
    return Playback(td.t, td.theta, gamma, dphi, modes_from_powers(design, gamma, dphi),
                    dict(td.wrenches), frame,
                    label=f"{info['kind']} task of {Path(folder).name}, {design.name}")
