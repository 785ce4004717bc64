"""The link-level candidates of a library: inertial groups and payloads, from one regressor.

Pinocchio's joint torque regressor, filtered and on the fitting grid, is computed once per run
(:meth:`LinkCandidates._link_regressor`) and shared by every link-level candidate as a map of
it (:meth:`~.kinds.Candidate.set_factored`): the inertial groups of every link and of each
link (their identifiable, base parameters by pivoted QR of a structural regressor of random
states), the point-mass payload at a frame (linearised at its centre of mass, refined by
Gauss-Newton over all the runs: :meth:`LinkCandidates._refine_payload`) and the full rigid
body nested over it. Beside them, the tilt of the base (:meth:`LinkCandidates._tilt_candidate`):
the gravity torques of gravity turned about two axes across it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ...model import PFVARobot
from ...model.robot import frame_index
from .kinds import _EVIDENCE, Candidate, PackedRegressor, _frame_inertia_map, _identifiable
from .parts import _payload_normals, _with_com

#: Parameters of a full rigid-body payload at a frame (Pinocchio's dynamic-parameter order:
#: mass, first moment m c, inertia at the frame origin in its axes).
_PAYLOAD10 = ("mass", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


class LinkCandidates:
    """Mixin of :class:`~.candidates.CandidateBuilder`: the link-level candidates."""

    run_: Any
    kinds: tuple[str, ...]
    payload_frames: Any
    _grid_chunks: Any  # the host's: columns in time chunks, filtered on the fitting grid
    _fit_scratch: Any
    _reduce: Any  # the host's: per-run parts combined over the runs
    _update: Any  # the host's: every run's state changed
    _gram_solve: Any
    _idx: Any

    def _link_regressor(self, robot: PFVARobot, joint_states: Any, T: int) -> None:
        """This run's joint torque regressor filtered and on its fitting grid (``_regressor``,
        a :class:`~.kinds.PackedRegressor`) and the structural regressor of random states
        it is packed by (``_structural``), for the link-level candidates
        (:meth:`_link_candidates`)."""
        model, data = robot.model, robot.data
        n = robot.n
        # structural base parameters from random states
        rng = np.random.default_rng(12345)
        lo = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -np.pi)
        hi = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, np.pi)
        lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
        R = []
        for _ in range(max(200, 30 * n)):
            q = rng.uniform(lo, hi)
            R.append(
                pin.computeJointTorqueRegressor(
                    model, data, q, rng.normal(size=n), rng.normal(size=n)
                )
            )
        Rm = np.concatenate(R, axis=0)
        # structurally non-zero entries (joint row, parameter) of the regressor
        nzr, nzc = np.nonzero(np.abs(Rm.reshape(-1, n, 10 * n)).max(axis=0) > 0)

        flat = nzr * (10 * n) + nzc

        def regressor(a: int, b: int) -> np.ndarray:
            Yc = np.empty((b - a, nzr.size))
            blk = np.empty((min(b - a, 4096), n, 10 * n))
            reg = pin.computeJointTorqueRegressor
            for s0 in range(a, b, blk.shape[0]):  # whole matrices, then one gather
                s1 = min(b, s0 + blk.shape[0])
                th, dth, ddth = joint_states(slice(s0, s1))
                for k in range(s1 - s0):
                    blk[k] = reg(model, data, th[k], dth[k], ddth[k])
                Yc[s0 - a : s1 - a] = blk[: s1 - s0].reshape(s1 - s0, -1)[:, flat]
            return Yc

        # the joint torque regressor filtered and on the fitting grid, computed in time chunks
        # (filtering commutes with the constant maps Gᵀ and the payload parametrisation)
        # (a spilled run's in a file, written window by window)
        Yc = self._grid_chunks(regressor, T, width=nzr.size, store=self._fit_scratch())
        self._regressor = PackedRegressor(Yc, nzr, nzc, n)
        self._structural = Rm

    def _link_candidates(
        self, robot: PFVARobot, H: np.ndarray, support: np.ndarray, add: Any
    ) -> None:
        """The link-level candidates (inertial groups, payloads) of this run's regressor
        (:meth:`_link_regressor`); ``H`` (10 n, 10 n) the regressor's second moments over
        all the runs (for exporting physically consistent link parameters, see
        consistent_link_parameters), ``support`` (n, 10 n) its entries not zero on some run
        (the channels a link-level candidate reaches)."""
        cm, tr = self.run_.cmap, robot.transmission
        model = robot.model
        n = robot.n
        Y, Rm = self._regressor, self._structural
        links = list(robot.joint_names)

        def base_cols(cols: np.ndarray) -> np.ndarray:
            from scipy.linalg import qr

            A = Rm[:, cols]
            nrm = np.linalg.norm(A, axis=0)
            ok = nrm > 1e-10 * max(1.0, float(nrm.max()))
            cols2 = cols[ok]
            A = A[:, ok] / nrm[ok]
            if A.shape[1] == 0:
                return cols2
            _, Rr, P = qr(A, mode="economic", pivoting=True)
            d = np.abs(np.diag(Rr))
            r = int(np.sum(d > 1e-6 * d[0]))
            return np.sort(cols2[P[:r]])

        G = tr.G[:, cm.index]  # the inputs that have a channel
        sc = cm.torque_scale
        m = len(cm.channels)

        def terms(cols: np.ndarray) -> dict[int, Any]:
            """{channel: (its scale, [(joint, ratio), ...])} of the joints whose regressor
            rows at ``cols`` are not zero: the channels these columns reach."""
            nzrow = support[:, np.asarray(cols, int)].any(axis=1)
            rows = [i for i in range(n) if nzrow[i]]
            out = {}
            for ch in range(m):
                parts = [(i, float(G[i, ch])) for i in rows if G[i, ch] != 0]
                if parts and sc[ch] != 0:
                    out[ch] = (float(sc[ch]), parts)
            return out

        def reflect(c: Candidate, cols: np.ndarray, lin: np.ndarray | None = None) -> Candidate:
            """The candidate with the columns Gᵀ Y[:, :, cols] (@ lin) on its channels, kept
            as a map of Y (every link-level candidate shares it)."""
            c.set_factored(Y, cols, terms(cols), m, lin)
            return c

        frames: list[str] = []
        if "payload" in self.kinds:
            frames = (
                list(self.payload_frames)
                if self.payload_frames is not None
                else (
                    [robot.tool_frame]
                    if robot.tool_frame
                    else [
                        next(
                            f.name
                            for f in reversed(list(model.frames))
                            if f.parentJoint == model.njoints - 1
                        )
                    ]
                )
            )
        # a full rigid-body payload is nested in an inertial group like the point mass
        full_keys = {
            f"payload[full]@{model.names[model.frames[frame_index(model, f)].parentJoint]}.joint"
            for f in frames
        }
        if "inertial" in self.kinds:
            allb = base_cols(np.arange(10 * n))
            extra = {
                "full_index": allb,
                "n_full": 10 * n,
                "link_joints": links,
                "base_count": int(allb.size),
                "H": H,
            }
            add(
                reflect(
                    Candidate(
                        "inertial",
                        None,
                        None,
                        [f"beta_{i}" for i in allb],
                        None,
                        _EVIDENCE["inertial"],
                        {f"inertial@{j}.joint" for j in links} | {"payload@*"} | full_keys,
                        extra,
                    ),
                    allb,
                )
            )
            for i, j in enumerate(links):
                b = base_cols(np.arange(10 * i, 10 * i + 10))
                if b.size == 0:
                    continue
                # a payload (one mass) is simpler than a link's inertial group, and base
                # parameters regroup distal links into proximal ones: every payload is nested;
                # so is the inertia of the joint's input (a rotor's, about the joint's axis,
                # as the link's own inertia about it)
                add(
                    reflect(
                        Candidate(
                            "inertial",
                            j,
                            "joint",
                            [f"pi_{c - 10 * i}" for c in b],
                            None,
                            _EVIDENCE["inertial"],
                            {"payload@*"} | full_keys
                            | {f"input_inertia@{j}.{r}" for r in ("joint", "va", "fa")},
                            {
                                "full_index": b,
                                "n_full": 10 * n,
                                "link_joints": links,
                                "H": H,
                            },
                        ),
                        b,
                    )
                )
        if "payload" in self.kinds:
            for fname in frames:
                fid = frame_index(model, fname)   # (a link's, where a joint shares its name)
                fr = model.frames[fid]
                jid = fr.parentJoint
                li = jid - 1
                jn = model.names[jid]
                link = np.arange(10 * li, 10 * li + 10)
                c = Candidate(
                    "payload",
                    jn,
                    "joint",
                    ["mass", "mx", "my", "mz"],
                    None,
                    _EVIDENCE["payload"],
                    extra={
                        "frame": fname,
                        "com": np.zeros(3),
                        "t": np.array(fr.placement.translation),
                        "R": np.array(fr.placement.rotation),
                        "Y": Y,
                        "link": link,
                        "terms": terms(link),
                        "m": m,
                    },
                )
                self._payload_columns(c)
                add(c)
                # the full rigid body at the frame: mass, first moment and inertia at the
                # frame's origin in its axes (linear), over the point mass by significance;
                # only the combinations the motion can identify (structural regressor)
                P = _frame_inertia_map(fr.placement)
                A = Rm[:, 10 * li : 10 * li + 10] @ P
                sel = _identifiable(A)
                if sel[:4] == [0, 1, 2, 3] and len(sel) > 4:
                    # Y is already filtered and on the fitting grid (linear maps commute)
                    cf = Candidate(
                        "payload",
                        jn,
                        "joint",
                        [_PAYLOAD10[i] for i in sel],
                        None,
                        _EVIDENCE["payload"],
                        {c.key},
                        {"frame": fname, "full": True, "P": P, "sel": sel},
                    )
                    cf.variant = "full"
                    add(reflect(cf, link, P[:, sel]))

    def _tilt_candidate(self, robot: PFVARobot, joint_states: Any, T: int) -> Candidate | None:
        """The base's tilt (``gravity_tilt@all``): gravity g turned by small angles a₁, a₂
        about two axes u₁, u₂ across it, linearised, g' ≈ g + a₁ u₁ × g + a₂ u₂ × g. Its
        columns are the gravity torques of the link model at gravity u_k × g (|g| m/s²) at the
        joint angles, reflected onto the channels (Gᵀ and the channels' scales) and filtered
        like the torques; its parameters the angles [rad]. None without gravity.

        The columns use the model's link parameters: the fitted links move them by a little,
        which changes the tilt's torque by (angle × that change), a second-order term."""
        g = np.asarray(robot.model.gravity.linear, float)
        g0 = float(np.linalg.norm(g))
        if g0 == 0.0:
            return None
        gh = g / g0
        e = np.eye(3)[int(np.argmin(np.abs(gh)))]   # the base axis most across gravity
        u1 = e - float(e @ gh) * gh
        u1 /= np.linalg.norm(u1)
        u2 = np.cross(u1, gh)
        cm, tr = self.run_.cmap, robot.transmission
        G = tr.G[:, cm.index] * cm.torque_scale   # joint torque → channel torque (n, m)
        m = G.shape[1]
        models = []
        for u in (u1, u2):
            md = pin.Model(robot.model)
            md.gravity = pin.Motion(np.cross(u, g), np.zeros(3))
            models.append((md, md.createData()))

        def columns(a: int, b: int) -> np.ndarray:
            th = joint_states(slice(a, b))[0]
            out = np.empty((b - a, 2, m))
            for k, (md, dd) in enumerate(models):
                grav = pin.computeGeneralizedGravity
                tau = np.array([grav(md, dd, th[i]) for i in range(b - a)])
                out[:, k, :] = tau @ G
            return out.reshape(b - a, 2 * m)

        X = self._grid_chunks(columns, T, width=2 * m, progress=False)
        X = np.asarray(X).reshape(-1, 2, m).transpose(0, 2, 1)   # (N, m, 2)
        ch = np.flatnonzero(np.any(X != 0, axis=(0, 2)))
        if ch.size == 0:
            return None
        return Candidate("gravity_tilt", None, None, ["tilt_1", "tilt_2"], (X[:, ch, :], ch, m),
                         _EVIDENCE["gravity_tilt"], extra={"axes": np.array([u1, u2])})

    def _payload_columns(self, c: Candidate) -> None:
        """Columns of a payload (mass m, first moment h = m c at the frame), linearised at the
        current centre-of-mass estimate c₀: π(m, c) ≈ m (u(p₀) − J R c₀) + J R h with u the
        point-mass parameters at p = t + R c, J = ∂u/∂p (exact at c = c₀)."""
        ex = c.extra
        if ex.get("full"):  # linear: nothing to linearise
            return
        t, R, c0 = ex["t"], ex["R"], np.asarray(ex["com"], float)

        def unit(p: np.ndarray) -> np.ndarray:
            return pin.Inertia(1.0, p, np.zeros((3, 3))).toDynamicParameters()

        p0 = t + R @ c0
        J = (
            np.column_stack([(unit(p0 + 1e-4 * e) - unit(p0 - 1e-4 * e)) / 2e-4 for e in np.eye(3)])
            @ R
        )
        P = np.column_stack([unit(p0) - J @ c0, J])  # (10, 4)
        # ex["Y"]: the regressor already filtered and on the fitting grid, ex["link"] the
        # link's columns (linear maps commute with the filter)
        c.set_factored(ex["Y"], ex["link"], ex["terms"], ex["m"], P)

    def _refine_payload(self, c: Candidate, added: Sequence[str], iters: int = 4) -> None:
        """Gauss-Newton on the centre of mass: refit (with ``added``) and re-linearise
        (``extra["refined_with"]`` records the added keys it was refined with)."""
        if c.extra.get("full"):
            return
        c.extra["refined_with"] = tuple(k for k in added if k != c.key)
        keys = [k for k in added if k in self._slices and k != c.key]
        ia = self._idx(keys)
        pa = ia.size
        A = np.zeros((pa + 4, pa + 4))
        b = np.zeros(pa + 4)
        A[:pa, :pa], b[:pa] = self._At[np.ix_(ia, ia)], self._bt[ia]
        for _ in range(iters):  # the weighted normal equations of [added, payload]
            A[:pa, pa:], A[pa:, pa:], b[pa:] = self._reduce(_payload_normals, c.key, keys)
            A[pa:, :pa] = A[:pa, pa:].T
            th = self._gram_solve(A, b)[0][-4:]
            if abs(th[0]) < 1e-9:
                return
            new = th[1:] / th[0]
            if np.linalg.norm(new) > 2.0:  # not a payload at this frame
                return
            step = np.linalg.norm(new - c.extra["com"])
            c.extra["com"] = new
            self._update(_with_com, c.key, new)  # each run's columns at the new com
            if step < 1e-6:
                return
