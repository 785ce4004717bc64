"""Learn which effect is missing: a candidate library, ranking, the ladder, fitted models.

This module is one cohesive thing, the :class:`Identifier` estimator: its fit, ranking,
ladder and manual additions share one fitted state, so it is kept whole (the candidate
library, the model it changes and the consistent export live in their own modules).

Estimator style (scikit-learn / PySINDy): an :class:`Identifier` is a plain object with
documented parameters; :meth:`Identifier.fit` takes a prepared run
(:func:`pfva_dyn.diagnose.prepare`) and computes the baseline, the candidate library and its
ranking; :meth:`Identifier.ladder` adds the best candidate, refits everything added so far,
re-ranks, and stops when the residual is white or nothing improves the held-out error by more
than ``min_improvement``; :meth:`Identifier.add` adds an effect by hand. The fitted model
(:attr:`Identifier.model_`) predicts, and saves to / loads from the transmission/effects TOML spec
(:func:`save_model`, :func:`load_model`).

Candidate kinds
---------------
Each candidate is scoped to a joint and an input (role ``va``/``fa``/``motor``; ``motor`` is
reported as ``joint`` for a single-input joint) and contributes a group of regressor columns
(T, m, k) in channel units, linear in its parameters:

============== ===================================================== ========================
kind           columns                                               parameters
============== ===================================================== ========================
viscous        dφ                                                    b [N·m·s/rad]
coulomb        [max(sgn dφ, 0), min(sgn dφ, 0)] (asymmetric)         fc_pos, fc_neg [N·m]
stribeck       Stribeck columns of :class:`~.effects.Stribeck` fc±, fs±, b± + vs (nonlin.)
position_ripple sin(hφ), cos(hφ), h = 1..H cycles/rev                a_h, b_h [N·m]
coupled_viscous [[dφ_v, dφ_f, 0], [0, dφ_v, dφ_f]] on (VA, FA)        B_vv, B_vf, B_ff
offset         1                                                     c [N·m]
payload        Gᵀ Y(q, dq, ddq) π(point mass at a frame)             mass [kg]
inertial       Gᵀ Y_b: Pinocchio's joint torque regressor,           base parameters of one
               identifiable (base) columns by pivoted QR              link, or of all links
efficiency     [τ_tr D, τ_tr (1 − D)], D = (τ_tr dφ ≥ 0)              1/η_f − 1, η_b − 1
ratio          output encoder: θ = Σ g_k φ_k (kinematic fit);         back-end ratio factor
               scored by re-running the dynamics with the new ratio
============== ===================================================== ========================

The Stribeck velocity is fitted by variable projection (``scipy.optimize.minimize_scalar`` on
log vs, linear parameters by least squares). Columns are filtered like the torques and sampled
on the fitting grid (see :mod:`pfva_dyn.diagnose`).

Scoring
-------
Channels are weighted by 1/std of their measured torque (``weighting="fit"``, the same
normalisation as fit %). A candidate's score is the fraction of the *held-out* weighted residual
variance it removes when fitted (on the training part) together with everything added so far.
A candidate nested in a richer one (offset ⊂ coulomb ⊂ stribeck, viscous ⊂ stribeck, viscous ⊂
coupled_viscous, payload ⊂ inertial) is ranked first unless the richer one removes
``parsimony`` more of the remaining held-out variance. Collinearity is detected on the scaled
normal matrix (condition number above ``cond_limit``): the solve is then truncated (minimum
norm in the unidentifiable direction), the candidate is flagged ``collinear`` and the groups it
is collinear with are named. Parameter standard deviations come from the least-squares
covariance, inflated by the residual's autocorrelation (a filtered residual carries fewer
independent samples than grid points).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..model import PFVA, PFVARobot
from ..model.effects import RatioError
from .library import _EVIDENCE, KINDS, Candidate
from .modelspec import ModelSpec, _apply_ratio, apply_effects, save_model
from .residuals import compare, residual_diagnostics, whiteness
from .states import PreparedRun

# --------------------------------------------------------------------------------------------
# the identifier
# --------------------------------------------------------------------------------------------


@dataclass
class _Fit:
    keys: list[str]
    theta: np.ndarray
    sd: np.ndarray
    sse_train_w: float
    sse_held_w: float
    rms_train: float
    rms_held: float
    cond: float
    collinear: bool
    dropped: int


class Identifier:
    """Rank candidate effects and climb the ladder.

    Parameters
    ----------
    robot : PFVARobot or ModelSpec
        The model to improve (its transmission friction and effects are the baseline). A
        :class:`ModelSpec` (e.g. from :func:`load_model`, a model fitted and saved before)
        keeps its efficiencies in the baseline and its link changes and efficiencies in
        :attr:`model_`, so a saved model can be improved and saved again without losing them.
    kinds : sequence of str
        Candidate kinds to consider (default :data:`KINDS`).
    min_improvement : float
        The ladder stops when the best candidate reduces the held-out (weighted) RMS by less
        than this fraction.
    max_rungs : int
        At most this many effects are added by :meth:`ladder`.
    parsimony : float
        A richer candidate ranks above a nested simpler one only if it removes this fraction
        more of the remaining held-out variance.
    cond_limit : float
        Condition number of the column-scaled regressor above which columns are collinear.
    weighting : {"fit", "none"}
        Channel weights 1/std(measured torque) or none.
    ripple_harmonics : int
        Harmonics 1..H of the position-ripple candidates.
    stribeck_delta : float
        Stribeck shape exponent (2 = Gaussian).
    payload_frames : sequence of str, optional
        Frames for payload candidates; default the tool frame (or the last body).
    stop_when_white : bool
        Stop the ladder when the residual passes the whiteness test on every channel.
    efficiency : {"lossless", "power_flow", "dissertation"}
        Efficiency mode of the baseline (:func:`pfva_dyn.dynamics.inverse_dynamics`).

    Attributes (after :meth:`fit`)
    ------------------------------
    run_ : PreparedRun
    baseline_ : dict
        :func:`pfva_dyn.diagnose.compare` of the robot model.
    diagnostics_ : dict
        :func:`pfva_dyn.diagnose.residual_diagnostics` of the baseline residual.
    candidates_ : dict key → Candidate
    ranking_ : list of dict
        Candidates ranked best first (see :meth:`rank`).
    added_ : list of str
        Keys of the effects added (by :meth:`add` or :meth:`ladder`).
    rungs_ : list of dict
        Ladder rungs (the first is the baseline).
    model_ : ModelSpec
        The current fitted model.
    """

    def __init__(self, robot: PFVARobot | ModelSpec, *, kinds: Sequence[str] = KINDS,
                 min_improvement: float = 0.01, max_rungs: int = 12, parsimony: float = 0.15,
                 cond_limit: float = 1e5, weighting: str = "none", ripple_harmonics: int = 4,
                 stribeck_delta: float = 2.0, payload_frames: Sequence[str] | None = None,
                 stop_when_white: bool = True, efficiency: str = "lossless") -> None:
        bad = [k for k in kinds if k not in KINDS]
        if bad:
            raise ValueError(f"unknown candidate kind(s) {bad}; kinds are {list(KINDS)}")
        self.base_spec = robot if isinstance(robot, ModelSpec) else ModelSpec(robot)
        self.robot = self.base_spec.robot
        self.kinds = tuple(kinds)
        self.min_improvement = float(min_improvement)
        self.max_rungs = int(max_rungs)
        self.parsimony = float(parsimony)
        self.cond_limit = float(cond_limit)
        self.weighting = weighting
        self.ripple_harmonics = int(ripple_harmonics)
        self.stribeck_delta = float(stribeck_delta)
        self.payload_frames = payload_frames
        self.stop_when_white = bool(stop_when_white)
        self.efficiency = efficiency

    # ------------------------------------------------------------------ building
    def fit(self, run: PreparedRun) -> Identifier:
        """Compute the baseline, its diagnostics, the candidate library and the ranking."""
        self.run_ = run
        self.base_robot_ = self.robot
        self.ratios_: list[RatioError] = []
        y = run.tau_fit
        sd = np.std(y[run.train], axis=0)
        w = 1.0 / np.where(sd > 0, sd, 1.0) if self.weighting == "fit" else np.ones(y.shape[1])
        self.w_ = w
        self._build(self.robot)
        self.baseline_ = compare(run, self._base_fit)
        self.diagnostics_ = residual_diagnostics(run, self.baseline_["residual"])
        self.added_: list[str] = []
        self.fit_ = self._solve([])
        self.rungs_ = [self._rung(None, None)]
        self.ranking_ = self.rank()
        self.initial_ranking_ = list(self.ranking_)
        return self

    def _build(self, robot: PFVARobot) -> None:
        """Baseline prediction and all candidate columns for a robot model."""
        run = self.run_
        self.cur_robot_ = robot
        tr = robot.transmission
        cm = run.cmap
        th = run.phi @ tr.G.T + tr.offset
        dth = run.dphi @ tr.G.T
        ddth = run.ddphi @ tr.G.T
        T = run.t.size
        tau = np.empty((T, robot.n))
        for k in range(T):
            tau[k] = pin.rnea(robot.model, robot.data, th[k], dth[k], ddth[k])
        self._tau_link = tau
        base = cm.to_channels(self._base_inputs(robot))
        self._base_full = base
        self._base_fit = run.on_grid(base)
        self.candidates_ = self._library(robot, th, dth, ddth)
        self._assemble()

    def _base_inputs(self, robot: PFVARobot) -> np.ndarray:
        """Baseline input torques (T, m) [N·m] of ``robot`` on the run, with the base model's
        efficiencies when it has any, else with the ``efficiency`` mode."""
        run = self.run_
        if self.base_spec.efficiencies:
            return ModelSpec(robot, self.base_spec.efficiencies).predict_inputs(
                run.phi, run.dphi, run.ddphi)
        from ..dynamics import inverse_dynamics

        return inverse_dynamics(robot, run.phi, run.dphi, run.ddphi, efficiency=self.efficiency)

    def _library(self, robot: PFVARobot, th: np.ndarray, dth: np.ndarray, ddth: np.ndarray
                 ) -> dict[str, Candidate]:
        run, cm, tr = self.run_, self.run_.cmap, robot.transmission
        T, m, N = run.t.size, len(cm.channels), run.fit_index.size
        phi, dphi = run.cphi, run.cdphi  # inputs of the channels
        cands: dict[str, Candidate] = {}
        kinds = self.kinds

        def single(k: int, cols: np.ndarray) -> np.ndarray:
            """(T, c) columns on input k → (N, m, c) filtered on the grid."""
            X = np.zeros((N, m, cols.shape[1]))
            X[:, k, :] = run.on_grid(cols * cm.torque_scale[k])
            return X

        def add(c: Candidate) -> None:
            cands[c.key] = c

        trq = cm.to_channels(self._tau_link @ tr.G)  # transmitted (lossless), channel units
        for k in range(m):
            j, role = cm.joints[k], cm.roles[k]
            v, q = dphi[:, k], phi[:, k]
            s = np.sign(v)
            p_, n_ = np.maximum(s, 0), np.minimum(s, 0)
            if "viscous" in kinds:
                add(Candidate("viscous", j, role, ["b"], single(k, v[:, None]),
                              _EVIDENCE["viscous"]))
            if "coulomb" in kinds:
                add(Candidate("coulomb", j, role, ["fc_pos", "fc_neg"],
                              single(k, np.column_stack([p_, n_])), _EVIDENCE["coulomb"],
                              {f"offset@{j}.{role}"}))
            if "offset" in kinds:
                add(Candidate("offset", j, role, ["c"], single(k, np.ones((T, 1))),
                              _EVIDENCE["offset"]))
            if "stribeck" in kinds:
                c = Candidate("stribeck", j, role,
                              ["fc_pos", "fc_neg", "fs_pos", "fs_neg", "b", "b_neg"], None,
                              _EVIDENCE["stribeck"],
                              {f"viscous@{j}.{role}", f"coulomb@{j}.{role}",
                               f"offset@{j}.{role}"},
                              {"channel": k, "delta": self.stribeck_delta})
                self._stribeck_columns(c, run.tau_fit[:, k] - self._base_fit[:, k])
                add(c)
            if "position_ripple" in kinds and np.ptp(q) > math.pi:
                hs = list(range(1, self.ripple_harmonics + 1))
                ang = q[:, None] * np.array(hs, float)
                add(Candidate("position_ripple", j, role, [f"a_{h}" for h in hs]
                              + [f"b_{h}" for h in hs],
                              single(k, np.column_stack([np.sin(ang), np.cos(ang)])),
                              _EVIDENCE["position_ripple"], extra={"harmonics": hs}))
            if "efficiency" in kinds:
                t_ = trq[:, k]
                D = (t_ * v >= 0).astype(float)
                cols = np.column_stack([t_ * D, t_ * (1 - D)]) / cm.torque_scale[k]
                add(Candidate("efficiency", j, role, ["inv_eta_forward_minus_1",
                                                      "eta_backdrive_minus_1"],
                              single(k, cols), _EVIDENCE["efficiency"],
                              {f"ratio@{j}.{role}"}))
        if "coupled_viscous" in kinds:
            for i in tr.pfva_joint:
                j = tr.joint_names[i]
                if j in cm.kinematic:   # no channel
                    continue
                kv, kf = cm.channel_of(j, "va"), cm.channel_of(j, "fa")
                X = np.zeros((N, m, 3))
                vv = run.on_grid(dphi[:, kv])
                vf = run.on_grid(dphi[:, kf])
                X[:, kv, 0], X[:, kv, 1] = vv, vf
                X[:, kf, 1], X[:, kf, 2] = vv, vf
                add(Candidate("coupled_viscous", j, None, ["B_vv", "B_vf", "B_ff"], X,
                              _EVIDENCE["coupled_viscous"], {f"viscous@{j}.va",
                                                             f"viscous@{j}.fa"}))
        if "inertial" in kinds or "payload" in kinds:
            self._link_candidates(robot, th, dth, ddth, add)
        if "ratio" in kinds:
            self._ratio_candidates(robot, add)
        return cands

    def _stribeck_columns(self, c: Candidate, r_fit: np.ndarray) -> None:
        """Select the Stribeck velocity by variable projection on the channel's residual."""
        from scipy.optimize import minimize_scalar

        run = self.run_
        k = c.extra["channel"]
        v = run.cdphi[:, k]
        a = np.abs(v)
        s = np.sign(v)
        p_, n_ = np.maximum(s, 0), np.minimum(s, 0)
        sc = run.cmap.torque_scale[k]
        fixed = run.on_grid(np.column_stack([p_, n_, np.maximum(v, 0), np.minimum(v, 0)]) * sc)
        tr_ = run.train
        delta = c.extra["delta"]
        vmax = float(np.quantile(a, 0.99)) or 1.0

        def cols(lv: float) -> np.ndarray:
            e = np.exp(-((a / math.exp(lv)) ** delta))
            return run.on_grid(np.column_stack([p_ * e, n_ * e]) * sc)

        def sse(lv: float) -> float:
            X = np.column_stack([fixed, cols(lv)])[tr_]
            th, *_ = np.linalg.lstsq(X, r_fit[tr_], rcond=None)
            e = r_fit[tr_] - X @ th
            return float(e @ e)

        grid = np.linspace(math.log(vmax * 0.02), math.log(vmax * 0.5), 14)
        vals = [sse(g) for g in grid]
        i = int(np.argmin(vals))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        res = minimize_scalar(sse, bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-3})
        lv = float(res.x)
        E = cols(lv)
        # columns in the Stribeck class order: p(1-e), n(1-e), p e, n e, v+, v-
        X = np.column_stack([fixed[:, 0] - E[:, 0], fixed[:, 1] - E[:, 1], E[:, 0], E[:, 1],
                             fixed[:, 2], fixed[:, 3]])
        N, m = run.fit_index.size, run.cmap.inputs.__len__()
        full = np.zeros((N, m, 6))
        full[:, k, :] = X
        c.X = full
        c.extra["vs"] = math.exp(lv)
        # curvature-based std of vs (profile SSE): var(lv) ≈ 2 σ² / SSE''
        h = 0.02
        f0, fp, fm = sse(lv), sse(lv + h), sse(lv - h)
        curv = (fp + fm - 2 * f0) / h**2
        dof = max(1, int(tr_.sum()) - 6)
        s2 = f0 / dof * self._inflation(r_fit[tr_])
        c.extra["vs_std"] = (float(math.exp(lv) * math.sqrt(2 * s2 / curv)) if curv > 0
                             else None)

    def _link_candidates(self, robot: PFVARobot, th: np.ndarray, dth: np.ndarray,
                         ddth: np.ndarray, add: Any) -> None:
        run, cm, tr = self.run_, self.run_.cmap, robot.transmission
        model, data = robot.model, robot.data
        n = robot.n
        T = th.shape[0]
        Y = np.empty((T, n, 10 * n))
        for k in range(T):
            Y[k] = pin.computeJointTorqueRegressor(model, data, th[k], dth[k], ddth[k])
        # structural base parameters from random states
        rng = np.random.default_rng(12345)
        lo = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -np.pi)
        hi = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, np.pi)
        lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
        R = []
        for _ in range(max(200, 30 * n)):
            q = rng.uniform(lo, hi)
            R.append(pin.computeJointTorqueRegressor(model, data, q, rng.normal(size=n),
                                                     rng.normal(size=n)))
        Rm = np.concatenate(R, axis=0)
        links = list(robot.joint_names)
        # for exporting physically consistent link parameters (see consistent_link_parameters)
        sub = Y[:: max(1, T // 4000)]
        Yf = sub.reshape(-1, 10 * n)
        H = Yf.T @ Yf / sub.shape[0]
        pi0 = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, n + 1)])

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

        G = tr.G[:, cm.index]   # the inputs that have a channel
        sc = cm.torque_scale

        def reflect(cols: np.ndarray) -> np.ndarray:
            Z = np.einsum("tnc,nm->tmc", Y[:, :, cols], G) * sc[None, :, None]
            T_, m_, c_ = Z.shape
            return run.on_grid(Z.reshape(T_, m_ * c_)).reshape(-1, m_, c_)

        if "inertial" in self.kinds:
            allb = base_cols(np.arange(10 * n))
            extra = {"full_index": allb, "n_full": 10 * n, "link_joints": links,
                     "base_count": int(allb.size), "H": H, "pi0": pi0}
            add(Candidate("inertial", None, None, [f"beta_{i}" for i in allb], reflect(allb),
                          _EVIDENCE["inertial"], {f"inertial@{j}.joint" for j in links}
                          | {"payload@*"}, extra))
            for i, j in enumerate(links):
                b = base_cols(np.arange(10 * i, 10 * i + 10))
                if b.size == 0:
                    continue
                # a payload (one mass) is simpler than a link's inertial group, and base
                # parameters regroup distal links into proximal ones: every payload is nested
                add(Candidate("inertial", j, "joint", [f"pi_{c - 10 * i}" for c in b],
                              reflect(b), _EVIDENCE["inertial"], {"payload@*"},
                              {"full_index": b, "n_full": 10 * n, "link_joints": links,
                               "H": H, "pi0": pi0}))
        if "payload" in self.kinds:
            frames = self.payload_frames
            if frames is None:
                frames = [robot.tool_frame] if robot.tool_frame else [
                    next(f.name for f in reversed(list(model.frames))
                         if f.parentJoint == model.njoints - 1)]
            for fname in frames:
                fid = model.getFrameId(fname)
                fr = model.frames[fid]
                jid = fr.parentJoint
                unit = pin.Inertia(1.0, np.array(fr.placement.translation),
                                   np.zeros((3, 3))).toDynamicParameters()
                li = jid - 1
                col = np.einsum("tnc,c->tn", Y[:, :, 10 * li: 10 * li + 10], unit)
                Z = (col @ G) * sc
                X = run.on_grid(Z)[:, :, None]
                jn = model.names[jid]
                add(Candidate("payload", jn, "joint", ["mass"], X, _EVIDENCE["payload"],
                              extra={"frame": fname}))

    def _ratio_candidates(self, robot: PFVARobot, add: Any) -> None:
        """Kinematic fit θ = Σ g_k φ_k + c where an output encoder exists."""
        run, tr = self.run_, robot.transmission
        for i, j in enumerate(tr.joint_names):
            thm = run.theta_meas[:, i]
            if (not isinstance(tr.specs[j], PFVA) or not np.all(np.isfinite(thm))
                    or j in run.cmap.kinematic):
                continue
            kv, kf = run.cmap.input_of(j, "va"), run.cmap.input_of(j, "fa")
            A = np.column_stack([run.phi[:, kv], run.phi[:, kf], np.ones_like(thm)])
            th_, *_ = np.linalg.lstsq(A, thm, rcond=None)
            e = thm - A @ th_
            s2 = float(e @ e) / max(1, thm.size - 3)
            cov = s2 * np.linalg.inv(A.T @ A)
            for kk, col in ((kv, 0), (kf, 1)):
                g0 = tr.g[kk]
                f = float(th_[col] / g0)
                sd = math.sqrt(cov[col, col]) / abs(g0)
                if abs(f - 1) > max(10 * sd, 1e-3):
                    role = "va" if kk == kv else "fa"
                    add(Candidate("ratio", j, role, ["factor"], None, _EVIDENCE["ratio"],
                                  extra={"factor": f, "std": sd,
                                         "channel": run.cmap.channel_of(j, role),
                                         "kinematic_rms_before": float(np.sqrt(np.mean(
                                             (thm - run.phi @ tr.G[i] - tr.offset[i]) ** 2))),
                                         "kinematic_rms_after": float(np.sqrt(np.mean(e**2)))}))

    # ------------------------------------------------------------------ linear algebra
    def _assemble(self) -> None:
        """Stack the columns of all linear candidates; weighted Grams for train/held."""
        run = self.run_
        keys = [k for k, c in self.candidates_.items() if c.X is not None]
        self._slices: dict[str, slice] = {}
        mats = []
        off = 0
        for k in keys:
            X = self.candidates_[k].X
            assert X is not None
            self._slices[k] = slice(off, off + X.shape[2])
            off += X.shape[2]
            mats.append(X)
        N, m = run.fit_index.size, run.cmap.inputs.__len__()
        Xall = np.concatenate(mats, axis=2) if mats else np.zeros((N, m, 0))
        W = self.w_[None, :, None]
        self._X = Xall
        r0 = run.tau_fit - self._base_fit
        self._r0 = r0
        Xw = Xall * W
        rw = r0 * self.w_[None, :]
        t, h = run.train, run.held
        Xt = Xw[t].reshape(-1, Xall.shape[2])
        Xh = Xw[h].reshape(-1, Xall.shape[2])
        self._At, self._bt, self._ct = Xt.T @ Xt, Xt.T @ rw[t].ravel(), float(
            np.sum(rw[t] ** 2))
        self._Ah, self._bh, self._ch = Xh.T @ Xh, Xh.T @ rw[h].ravel(), float(
            np.sum(rw[h] ** 2))

    @staticmethod
    def _inflation(r: np.ndarray, lags: int = 50) -> float:
        """Variance inflation 1 + 2 Σ ρ_l of an autocorrelated residual (≥ 1)."""
        if r.size < 4:
            return 1.0
        x = r - r.mean()
        d = float(x @ x)
        if d == 0:
            return 1.0
        s = 0.0
        for k in range(1, min(lags, x.size - 1)):
            rho = float(x[:-k] @ x[k:]) / d
            if rho <= 0.05:
                break
            s += rho
        return 1.0 + 2.0 * s

    def _idx(self, keys: Sequence[str]) -> np.ndarray:
        if not keys:
            return np.zeros(0, dtype=int)
        return np.concatenate([np.arange(self._slices[k].start, self._slices[k].stop)
                               for k in keys])

    def _solve(self, keys: Sequence[str], *, full: bool = True) -> _Fit:
        """Weighted LS on the train part for the columns of ``keys`` (truncated if collinear)."""
        idx = self._idx(keys)
        if idx.size == 0:
            rt = self._r0[self.run_.train]
            rh = self._r0[self.run_.held]
            return _Fit([], np.zeros(0), np.zeros(0), self._ct, self._ch,
                        float(np.sqrt(np.mean(rt**2))), float(np.sqrt(np.mean(rh**2))), 1.0,
                        False, 0)
        A = self._At[np.ix_(idx, idx)]
        b = self._bt[idx]
        d = np.sqrt(np.diag(A))
        d = np.where(d > 0, d, 1.0)
        C = A / np.outer(d, d)
        wv, V = np.linalg.eigh(C)
        wmax = float(wv.max())
        keep = wv > wmax / self.cond_limit**2
        cond = math.sqrt(wmax / max(float(wv.min()), 1e-300))
        Cinv = (V[:, keep] / wv[keep]) @ V[:, keep].T
        theta = (Cinv @ (b / d)) / d
        sse_t = self._ct - 2 * theta @ b + theta @ A @ theta
        Ah, bh = self._Ah[np.ix_(idx, idx)], self._bh[idx]
        sse_h = self._ch - 2 * theta @ bh + theta @ Ah @ theta
        if not full:
            return _Fit(list(keys), theta, np.full(idx.size, np.nan), float(sse_t), float(sse_h),
                        math.nan, math.nan, cond, bool((~keep).any()), int((~keep).sum()))
        run = self.run_
        X = self._X[:, :, idx]
        r = self._r0 - X @ theta
        rt, rh = r[run.train], r[run.held]
        dof = max(1, rt.size - int(keep.sum()))
        rw = (rt * self.w_[None, :]).ravel()
        s2 = float(sse_t) / dof * self._inflation(rw[:: run.cmap.inputs.__len__()])
        cov = s2 * (Cinv / np.outer(d, d))
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        if (~keep).any():  # directions not identifiable: no std for the columns involved
            bad = np.abs(V[:, ~keep]).max(axis=1) > 0.1
            sd[bad] = np.nan
        return _Fit(list(keys), theta, sd, float(sse_t), float(sse_h),
                    float(np.sqrt(np.mean(rt**2))), float(np.sqrt(np.mean(rh**2))), cond,
                    bool((~keep).any()), int((~keep).sum()))

    def _collinear_with(self, key: str, others: Sequence[str]) -> list[str]:
        """Added groups whose columns explain ≥ 99 % of the candidate's columns (train)."""
        out = []
        ic = self._idx([key])
        for o in others:
            io = self._idx([o])
            A = self._At[np.ix_(io, io)]
            B = self._At[np.ix_(io, ic)]
            cc = np.diag(self._At[np.ix_(ic, ic)])
            try:
                sol = np.linalg.lstsq(A, B, rcond=1e-12)[0]
            except np.linalg.LinAlgError:
                continue
            expl = np.einsum("ij,ij->j", B, sol) / np.where(cc > 0, cc, 1)
            if np.any(expl > 0.99):
                out.append(o)
        return out

    # ------------------------------------------------------------------ ranking
    def _score_ratio(self, c: Candidate, added: Sequence[str]) -> _Fit:
        """Held-out score of a ratio change: recompute the baseline with the corrected
        transmission and refit the added columns (kept from the current build)."""
        run = self.run_
        rob = self.cur_robot_
        tr = _apply_ratio(rob.transmission, RatioError(c.joint or "", c.input or "",
                                                       c.extra["factor"]))
        rob2 = rob.with_transmission(tr)
        base = run.on_grid(run.cmap.to_channels(self._base_inputs(rob2)))
        r0 = run.tau_fit - base
        idx = self._idx(added)
        X = self._X[:, :, idx]
        W = self.w_
        theta = np.zeros(0)
        if idx.size:
            Xt = (X[run.train] * W[None, :, None]).reshape(-1, idx.size)
            rt = (r0[run.train] * W).ravel()
            theta = np.linalg.lstsq(Xt, rt, rcond=None)[0]
        r = r0 - X @ theta
        sse_t = float(np.sum((r[run.train] * W) ** 2))
        sse_h = float(np.sum((r[run.held] * W) ** 2))
        return _Fit(list(added), theta, np.full(idx.size, np.nan), sse_t, sse_h,
                    float(np.sqrt(np.mean(r[run.train] ** 2))),
                    float(np.sqrt(np.mean(r[run.held] ** 2))), 1.0, False, 0)

    def rank(self, added: Sequence[str] | None = None) -> list[dict[str, Any]]:
        """Rank the candidates not yet added by held-out variance removed.

        Returns
        -------
        list of dict, best first
            ``key, kind, joint, input, explained`` (fraction of the current held-out weighted
            residual variance removed), ``rms_total_heldout_after`` [N·m], ``params``
            ({name: {value, std}}), ``collinear`` (bool), ``collinear_with`` (keys),
            ``cond``, ``evidence``.
        """
        added = list(self.added_ if added is None else added)
        cur = self._solve(added, full=False)
        out = []
        for key, c in self.candidates_.items():
            if key in added:
                continue
            if c.structural:
                f = self._score_ratio(c, added)
                theta = np.array([c.extra["factor"]])
                sd = np.array([c.extra["std"]])
            else:
                f = self._solve(added + [key])
                sl = slice(len(f.theta) - (self._slices[key].stop - self._slices[key].start),
                           None)
                theta, sd = f.theta[sl], f.sd[sl]
            expl = 1.0 - f.sse_held_w / cur.sse_held_w if cur.sse_held_w > 0 else 0.0
            colw = self._collinear_with(key, added) if (f.collinear and not c.structural) \
                else []
            out.append({"key": key, "kind": c.kind, "joint": c.joint,
                        "input": c.public_input(), "explained": float(expl),
                        "sse_heldout_w": f.sse_held_w,
                        "rms_total_heldout_after": f.rms_held,
                        "rms_total_train_after": f.rms_train,
                        "params": c.physical_params(theta, sd), "collinear": f.collinear,
                        "collinear_with": colw, "cond": f.cond,
                        "evidence": self._evidence(c)})
        out.sort(key=lambda d: -d["explained"])
        return self._parsimony(out)

    def _parsimony(self, ranked: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """Move a nested simpler candidate ahead of a richer one that barely beats it."""
        for _ in range(len(ranked)):
            moved = False
            pos = {d["key"]: i for i, d in enumerate(ranked)}
            for i, rich in enumerate(ranked):
                c = self.candidates_[rich["key"]]
                nested = [pos[k] for k in self._nested_keys(c) if k in pos and pos[k] > i]
                best = None
                for jpos in nested:
                    simple = ranked[jpos]
                    if (rich["sse_heldout_w"] > simple["sse_heldout_w"] * (1 - self.parsimony)
                            and simple["explained"] >= 0.5 * rich["explained"]):
                        if best is None or ranked[jpos]["explained"] > ranked[best]["explained"]:
                            best = jpos
                if best is not None:
                    ranked.insert(i, ranked.pop(best))
                    moved = True
                    break
            if not moved:
                break
        return ranked

    def _nested_keys(self, c: Candidate) -> list[str]:
        out = []
        for k in c.contains:
            if k == "payload@*":
                out += [kk for kk in self.candidates_ if kk.startswith("payload@")]
            else:
                out.append(k)
        return out

    def _evidence(self, c: Candidate) -> str:
        """Evidence sentence: the generic signature plus the diagnostic value that shows it."""
        ev = _EVIDENCE[c.kind]
        d = self.diagnostics_["channels"]
        cm = self.run_.cmap
        try:
            if c.input in ("va", "fa", "motor") and c.joint:
                ch = cm.channels[cm.channel_of(c.joint, c.input)]
                dd = d[ch]
                if c.kind == "viscous":
                    ev += f" (corr. {dd['corr_velocity']:.2f} on {ch})"
                elif c.kind in ("coulomb", "stribeck"):
                    ev += f" (corr. with sign(dφ) {dd['corr_sign']:.2f} on {ch}"
                    vz = dd["velocity_zone"]
                    if vz["low_velocity"] is not None and c.kind == "stribeck":
                        ev += f"; concentrated below {vz['low_velocity']:.3g} rad/s"
                    ev += ")"
                elif c.kind == "offset":
                    ev += f" (mean {dd['mean']:.3g} N·m on {ch})"
                elif c.kind == "position_ripple":
                    sp = dd["spatial_spectrum"]
                    if sp["amplitude"]:
                        h = int(np.argmax(sp["amplitude"])) + 1
                        ev += f" (peak at {h} cycle(s)/rev, {max(sp['amplitude']):.3g} N·m)"
                elif c.kind == "ratio":
                    ev += (f" (kinematic RMS {c.extra['kinematic_rms_before']:.3g} rad → "
                           f"{c.extra['kinematic_rms_after']:.3g} rad)")
            elif c.kind == "coupled_viscous" and c.joint:
                ch = cm.channels[cm.channel_of(c.joint, "fa")]
                ov = d[ch]["corr_other_velocity"]
                if ov is not None:
                    ev += f" (corr. of {ch} with the VA velocity {ov:.2f})"
        except (KeyError, ValueError):
            pass
        return ev

    # ------------------------------------------------------------------ adding and ladder
    def _rung(self, added: str | None, ranked: dict[str, Any] | None) -> dict[str, Any]:
        f = self.fit_
        run = self.run_
        X = self._X[:, :, self._idx(f.keys)]
        r = self._r0 - X @ f.theta
        wt = whiteness_all(run, r)
        return {"added": added, "kind": ranked["kind"] if ranked else None,
                "joint": ranked["joint"] if ranked else None,
                "input": ranked["input"] if ranked else None,
                "rms_total": f.rms_train, "rms_total_heldout": f.rms_held,
                "white": wt["white"], "white_channels": wt["channels"],
                "explained": ranked["explained"] if ranked else None}

    def _add_key(self, key: str) -> None:
        c = self.candidates_[key]
        if c.structural:
            e = RatioError(c.joint or "", c.input or "", c.extra["factor"])
            self.ratios_.append(e)
            added = list(self.added_)
            rob = self.cur_robot_.with_transmission(
                _apply_ratio(self.cur_robot_.transmission, e))
            self._build(rob)
            self.added_ = [k for k in added if k in self.candidates_]
            self.ratio_added_ = getattr(self, "ratio_added_", []) + [(key, c)]
        else:
            if c.kind == "stribeck":  # re-select vs on the residual without this candidate
                f = self._solve(self.added_)
                k = c.extra["channel"]
                r = self._r0 - self._X[:, :, self._idx(f.keys)] @ f.theta
                self._stribeck_columns(c, r[:, k])
                self._assemble()
            self.added_.append(key)
        self.fit_ = self._solve(self.added_)

    def add(self, kind: str, joint: str | None = None, input: str | None = None) -> Identifier:
        """Add one effect by hand and re-identify everything added so far.

        Parameters
        ----------
        kind : str
            One of :data:`KINDS`.
        joint : str, optional
            Joint (``None`` for ``inertial`` of all links).
        input : str, optional
            ``va``, ``fa``, ``joint`` (single-input joint or link level) or ``None``.

        Returns
        -------
        Identifier
            ``self``; :attr:`rungs_` gains a rung and :attr:`ranking_` is recomputed.
        """
        cands = [c for c in self.candidates_.values()
                 if c.kind == kind and c.joint == joint
                 and (c.public_input() == input or c.input == input)]
        if not cands:
            avail = sorted(k for k, c in self.candidates_.items() if c.kind == kind)
            raise KeyError(f"no candidate {kind!r} at joint {joint!r}, input {input!r}; "
                           f"available: {avail}")
        key = cands[0].key
        entry = next((d for d in self.rank() if d["key"] == key), None)
        self._add_key(key)
        self.rungs_.append(self._rung(key, entry))
        self.ranking_ = self.rank()
        return self

    def ladder(self, max_rungs: int | None = None) -> list[dict[str, Any]]:
        """Add the best candidate, refit all added, re-rank; repeat.

        Stops when the residual is white on every channel (``stop_when_white``), when the
        best candidate improves the held-out weighted RMS by less than ``min_improvement``,
        or after ``max_rungs`` rungs.

        Returns
        -------
        list of dict
            :attr:`rungs_` (the first is the baseline): ``added``, ``kind``, ``joint``,
            ``input``, ``rms_total`` (train) and ``rms_total_heldout`` [N·m], ``white``,
            ``explained``; :attr:`stop_reason_` says why it stopped.
        """
        n = self.max_rungs if max_rungs is None else int(max_rungs)
        self.stop_reason_ = f"reached {n} rungs"
        for _ in range(n):
            if self.stop_when_white and self.rungs_[-1]["white"]:
                self.stop_reason_ = "residual white on every channel"
                break
            ranked = self.rank()
            self.ranking_ = ranked
            if not ranked:
                self.stop_reason_ = "no candidates left"
                break
            best = ranked[0]
            cur = self._solve(self.added_, full=False).sse_held_w
            gain = 1.0 - math.sqrt(max(best["sse_heldout_w"], 0.0) / cur) if cur > 0 else 0.0
            if gain < self.min_improvement:
                self.stop_reason_ = (f"best candidate {best['key']} improves the held-out RMS "
                                     f"by {100 * gain:.2f} % < {100 * self.min_improvement:g} %")
                break
            self._add_key(best["key"])
            self.rungs_.append(self._rung(best["key"], best))
        self.ranking_ = self.rank()
        return self.rungs_

    # ------------------------------------------------------------------ results
    def fitted_effects(self) -> list[dict[str, Any]]:
        """The added effects with their fitted parameters: key, kind, joint, input, params."""
        f = self.fit_
        out = []
        off = 0
        for key in f.keys:
            c = self.candidates_[key]
            k = self._slices[key].stop - self._slices[key].start
            th, sd = f.theta[off: off + k], f.sd[off: off + k]
            off += k
            out.append({"key": key, "kind": c.kind, "joint": c.joint,
                        "input": c.public_input(), "params": c.physical_params(th, sd),
                        "theta": th, "std": sd})
        for key, c in getattr(self, "ratio_added_", []):
            out.append({"key": key, "kind": "ratio", "joint": c.joint,
                        "input": c.public_input(),
                        "params": c.physical_params(np.array([c.extra["factor"]]),
                                                    np.array([c.extra["std"]])),
                        "theta": np.array([c.extra["factor"]]), "std": np.array([c.extra["std"]])})
        return out

    @property
    def model_(self) -> ModelSpec:
        """The fitted model: the robot with every added effect (physically clipped)."""
        objs: list[Any] = []
        for fe in self.fitted_effects():
            if fe["kind"] == "ratio":
                continue
            objs += self.candidates_[fe["key"]].to_effects(fe["theta"])
        base = self.cur_robot_
        ms = apply_effects(base, objs)
        bs = self.base_spec
        ms.efficiencies = tuple(bs.efficiencies) + tuple(ms.efficiencies)
        ms.links = tuple(bs.links) + tuple(ms.links)
        ms.ratios = tuple(bs.ratios) + tuple(self.ratios_)
        return ms

    def predict(self, run: PreparedRun | None = None) -> np.ndarray:
        """Channel torques of the linear fitted model on the fitting grid (N, m) [N·m].

        With another run, the exported :attr:`model_` predicts it on its full grid (T, m).
        """
        if run is None or run is self.run_:
            f = self.fit_
            return self._base_fit + self._X[:, :, self._idx(f.keys)] @ f.theta
        return self.model_.predict(run)

    def score(self, run: PreparedRun | None = None) -> dict[str, Any]:
        """:func:`pfva_dyn.diagnose.compare` of the fitted model."""
        run = self.run_ if run is None else run
        return compare(run, self.predict(run))

    def residual(self) -> np.ndarray:
        """Residual of the current fit on the fitting grid (N, m) [N·m]."""
        return self.run_.tau_fit - self.predict()

    def save(self, path: str | Path) -> Path:
        """Save :attr:`model_` (transmission + effects TOML); see :func:`save_model`."""
        return save_model(path, self.model_)


def whiteness_all(run: PreparedRun, r: np.ndarray, max_lag: int = 25) -> dict[str, Any]:
    """Whiteness of every channel of a (N, m) residual on the whiteness grid."""
    ws = run.white_step
    ch = {c: whiteness(r[::ws, k], max_lag)["white"] for k, c in enumerate(run.channels)}
    return {"white": all(ch.values()), "channels": ch}
