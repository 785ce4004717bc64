"""Learn which effect is missing: a candidate library, ranking, the ladder, fitted models.

The :class:`Identifier` estimator: its fit, ladder and manual additions share one fitted
state; its ranking (:mod:`~.ranking`), normal equations (:mod:`~.gram`) and candidate
columns (:mod:`~.library.candidates`) are mixins in their own modules, as are the candidate
library, the model it changes and the consistent export (:mod:`~.library`).

Estimator style (scikit-learn / PySINDy): an :class:`Identifier` is a plain object with
documented parameters; :meth:`Identifier.fit` takes a prepared run
(:func:`pfva_dyn.diagnose.prepare`) and computes the baseline, the candidate library and its
ranking; :meth:`Identifier.ladder` adds the best candidate, refits everything added so far,
re-ranks, and stops when nothing systematic is left or no candidate is significant (see
*Scoring*); :meth:`Identifier.add` adds an effect by hand. The fitted model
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
input_inertia  d²φ                                                   J [kg·m²]
coupled_viscous [[dφ_v, dφ_f, 0], [0, dφ_v, dφ_f]] on (VA, FA)        B_vv, B_vf, B_ff
 ...[full]     [[dφ_v, dφ_f, 0, 0], [0, 0, dφ_v, dφ_f]] (asymmetric)   B_vv, B_vf, B_fv, B_ff
offset         1                                                     c [N·m]
payload        Gᵀ Y(q, dq, ddq) π(mass and COM offset at a frame)    mass, m·c (3) [kg, kg·m]
inertial       Gᵀ Y_b: Pinocchio's joint torque regressor,           base parameters of one
               identifiable (base) columns by pivoted QR              link, or of all links
gravity_tilt   Gᵀ τ_g(q; u_k × g), u₁, u₂ ⟂ g: the base's tilt          tilt_1, tilt_2 [rad]
efficiency     [τ_tr D, τ_tr (1 − D)], D = (τ_tr dφ ≥ 0)              1/η_f − 1, η_b − 1
ratio          output encoder: θ = Σ g_k φ_k (kinematic fit);         back-end ratio factor
               scored by re-running the dynamics with the new ratio
============== ===================================================== ========================

The Stribeck velocity is fitted by variable projection (``scipy.optimize.minimize_scalar`` on
log vs, linear parameters by least squares). Columns are filtered like the torques and sampled
on the fitting grid (see :mod:`pfva_dyn.diagnose`).

Scoring
-------
Channels are weighted by 1/noise floor (``weighting="noise"``, default; :mod:`~.noise`): the
residuals are whitened, so a VA channel and an FA channel count alike ("none" and "fit",
1/std of the measured torque, remain). A candidate's ``explained`` is the fraction of the
*held-out* weighted residual variance it removes when fitted (on the training part) together
with everything added so far. Whether it is real is decided by :mod:`~.selection`: its
held-out Δχ² per channel (in units of that channel's floor) must exceed the χ² quantile of
the parameters it adds, with an F-test on the training part as overfitting guard (level
``alpha``). A candidate nested in a richer one (offset ⊂ coulomb ⊂ stribeck, viscous ⊂
stribeck, viscous ⊂ coupled_viscous ⊂ coupled_viscous[full], payload ⊂ inertial) is ranked
first unless the richer one is significantly better than it by the same test. The ladder adds
the best significant candidate and stops when none is, or when the residual is at the noise
floor, white and unbiased on every channel ("nothing systematic is left",
:func:`~.noise.verdict`). Collinearity is detected on the scaled normal matrix (condition
number above ``cond_limit``): the solve is then truncated (minimum norm in the unidentifiable
direction), the candidate is flagged ``collinear`` and the groups it is collinear with are
named. Parameter standard deviations come from the least-squares covariance, inflated by the
residual's autocorrelation; a Stribeck candidate's include its velocity (Gauss-Newton
covariance with log vs free), so that fs, fc, b and vs trading off shows.

Switching columns (Coulomb, Stribeck, efficiency) use the conditional expectation of the
switch given the estimated velocity and its error std (Φ(v/σ_v)); an irregularly sampled run
has every column evaluated at its raw sample times and interpolated like the data
(:class:`~.estimation.Sampling`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..._validate import count, real
from ...dynamics import EFFICIENCY_MODELS
from ...measure import Measurement
from ...model import PFVARobot
from ...model.effects import RatioError
from ..library.candidates import CandidateBuilder, resolved_speeds
from ..library.kinds import KINDS
from ..library.modelspec import ModelSpec, _apply_ratio
from ..library.parts import (
    _angle_extremes,
    _regressor_moments,
    _regressor_support,
    _reversal_accels,
    _samples,
    _speeds,
)
from ..long.scratch import release, take
from ..states.noise import (
    bias,
    verdict,
)
from ..states.preparation import PreparedRun
from .earned import Earned
from .evidence import enough_samples
from .gram import GramSolver
from .parts import (
    _alive,
    _base_of,
    _build_finish,
    _build_start,
    _counts,
    _light_candidates,
    _moved,
    _pending_light,
    _rows_floor_of,
    _rung_part,
    _with_placement,
    fit_spread,
    new_part,
    run_floors,
)
from .ranking import Ranking
from .residuals import compare, residual_diagnostics, whiteness_all
from .results import Results
from .simplify import Simplify
from .stats import LocalRuns, Runs, fold, quantiles

#: Channel weightings of :class:`Identifier`.
WEIGHTINGS: tuple[str, ...] = ("noise", "none", "fit")


class _Grid:
    """What :func:`~.residuals.whiteness_all` reads of a run, for a residual already on the
    whiteness grid."""

    white_step = 1

    def __init__(self, channels: tuple[str, ...]) -> None:
        self.channels = channels


# --------------------------------------------------------------------------------------------
# the identifier
# --------------------------------------------------------------------------------------------


class Identifier(Results, Ranking, GramSolver, CandidateBuilder, Earned, Simplify):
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
        Optionally also stop when the best candidate reduces the held-out (weighted) RMS by
        less than this fraction (default 0: significance alone decides).
    max_rungs : int
        At most this many effects are added by :meth:`ladder`.
    parsimony : float
        Kept for compatibility; nested candidates are now chosen by significance.
    cond_limit : float
        Condition number of the column-scaled regressor above which columns are collinear.
    weighting : {"noise", "none", "fit"}
        Channel weights 1/noise floor (default), none, or 1/std(measured torque).
    ripple_harmonics : int
        Harmonics 1..H of the position-ripple candidates.
    stribeck_delta : float
        Stribeck shape exponent (2 = Gaussian).
    payload_frames : sequence of str, optional
        Frames for payload candidates; default the tool frame (or the last body).
    stop_when_white : bool
        Stop the ladder when nothing systematic is left (at the noise floor, white and
        unbiased on every channel).
    efficiency : {"lossless", "power_flow", "dissertation"}
        Efficiency mode of the baseline (:func:`pfva_dyn.dynamics.inverse_dynamics`).
    alpha : float
        Significance level of the ladder and of nested choices (:mod:`~.selection`).
    floor_tolerance : float
        RMS / floor ratio still "at the floor" (raised per channel to the χ² 1 − alpha bound
        of its effective samples).
    chunk : int, optional
        Time-chunk length [samples] of the full-rate regressor columns (:mod:`~.chunks`;
        default from a memory budget, 0: the whole run at once). The result does not depend
        on it (to rounding). ``chunk_progress(done, total)``, if set, is called per chunk;
        ``stage_progress(text)``, if set, as each channel's candidate columns are started.

    Attributes (after :meth:`fit`)
    ------------------------------
    run_ : PreparedRun
    baseline_ : dict
        :func:`pfva_dyn.diagnose.compare` of the robot model.
    diagnostics_ : dict
        :func:`pfva_dyn.diagnose.residual_diagnostics` of the baseline residual.
    candidates_ : dict key → Candidate
        Without their columns (:meth:`~.library.Candidate.light`): those stay with each
        run's state (:mod:`~.parts`).
    ranking_ : list of dict
        Candidates ranked best first (see :meth:`rank`).
    added_ : list of str
        Keys of the effects added (by :meth:`add` or :meth:`ladder`).
    rungs_ : list of dict
        Ladder rungs (the first is the baseline); ``merit_rms`` [N·m] is each rung's figure
        of merit when the ladder was given a merit run (else None).
    removed_ : dict key → str
        Groups the ladder had added and removed once later rungs explained them, with the
        reason (:mod:`~.simplify`).
    refused_ : dict key → str
        Candidates the ladder refused because their rung raised the figure of merit, with
        the reason (:mod:`~.earned`).
    model_ : ModelSpec
        The current fitted model.
    noise_floor_ : dict
        :func:`~.noise.noise_floor` of the run: ``channels``, ``sensor``, ``states``
        {channel: N·m} and ``total`` [N·m].
    verdict_ : str
        ``"nothing systematic is left"`` or what is left (each rung has ``verdict``,
        ``rms_whitened``, ``floor_ratio``, ``bias``, ``bias_z``, ``significance``).
    """

    def __init__(
        self,
        robot: PFVARobot | ModelSpec,
        *,
        kinds: Sequence[str] = KINDS,
        min_improvement: float = 0.0,
        max_rungs: int = 12,
        parsimony: float = 0.15,
        cond_limit: float = 1e5,
        weighting: str = "noise",
        ripple_harmonics: int = 4,
        stribeck_delta: float = 2.0,
        payload_frames: Sequence[str] | None = None,
        stop_when_white: bool = True,
        efficiency: str = "lossless",
        alpha: float = 1e-3,
        floor_tolerance: float = 1.2,
        chunk: int | None = None,
    ) -> None:
        bad = [k for k in kinds if k not in KINDS]
        if bad:
            raise ValueError(f"unknown candidate kind(s) {bad}; kinds are {list(KINDS)}")
        if weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {list(WEIGHTINGS)}, got {weighting!r}")
        if efficiency not in EFFICIENCY_MODELS:
            raise ValueError(
                f"Identifier: efficiency = {efficiency!r}; expected one of "
                f"{list(EFFICIENCY_MODELS)}"
            )
        who = "Identifier"
        alpha = real(who, "alpha", alpha, low=0.0, high=0.5)
        floor_tolerance = real(who, "floor_tolerance", floor_tolerance, positive=True)
        min_improvement = real(who, "min_improvement", min_improvement, nonneg=True, high=1.0)
        max_rungs = count(who, "max_rungs", max_rungs, minimum=0)
        parsimony = real(who, "parsimony", parsimony, nonneg=True)
        cond_limit = real(who, "cond_limit", cond_limit, low=1.0)
        ripple_harmonics = count(who, "ripple_harmonics", ripple_harmonics)
        stribeck_delta = real(who, "stribeck_delta", stribeck_delta, positive=True)
        if chunk is not None:
            chunk = count(who, "chunk", chunk, minimum=0)
        self.alpha = alpha
        self.floor_tolerance = floor_tolerance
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
        self.chunk = chunk

    # ------------------------------------------------------------------ building
    def fit(self, run: PreparedRun) -> Identifier:
        """Compute the baseline, its diagnostics, the candidate library and the ranking.

        The run is the one-run case of several (:func:`~.runs.shards.fit_shards`): its
        state (its columns, its residuals) is kept as the only one of a
        :class:`~.stats.LocalRuns`, and every sum over samples is a reduction of it."""
        if not isinstance(run, PreparedRun):
            got = (
                "is a Measurement"
                if isinstance(run, Measurement)
                else f"= {run!r:.60} ({type(run).__name__})"
            )
            raise TypeError(
                f"Identifier.fit: run {got}; expected a PreparedRun: "
                "prepare(measurement, robot) first"
            )
        names = self.robot.transmission.input_names
        other = [j for j in run.cmap.joints if j not in self.robot.joint_names]
        if other or run.phi.shape[1] != len(names):
            raise ValueError(
                f"Identifier.fit: the run was prepared for another robot (its "
                f"channels {list(run.cmap.channels)[:8]}, {run.phi.shape[1]} "
                f"inputs); expected a run of {self.robot.name} ({len(names)} "
                f"inputs: {list(names)[:8]}): prepare(measurement, robot) with "
                "the Identifier's robot"
            )
        return self._fit_parts(LocalRuns([new_part(self, run, 0)]), run)

    def _fit_parts(self, parts: Runs, joined: PreparedRun) -> Identifier:
        """:meth:`fit` on the runs ``parts`` (each run's state, :func:`~.parts.new_part`, in
        this process or on a Dask cluster): every sum over samples is a reduction of the
        runs' parts; ``joined`` is the run, or the runs' fitting grids one after the other
        (:class:`~.runs.shards.LightRun`), that the baseline is diagnosed on."""
        self._parts = parts
        self.run_ = joined
        self.base_robot_ = self.robot
        self.ratios_: list[RatioError] = []
        self._refused: dict[str, str] = {}  # (refused_)
        nt, nh, nn = self._reduce(_counts)
        enough_samples(joined, nt, nh)
        self._counts = {"train": int(nt), "held": int(nh), "all": int(nn)}
        self.noise_floor_, self._fl_held = run_floors(parts, self.robot, int(nh))
        self._fl = fl = self.noise_floor_["values"]
        self._fl_rows = np.concatenate(parts.map(_rows_floor_of))  # (N, m_c): per run
        if self.weighting == "noise":
            w = 1.0 / fl
        elif self.weighting == "fit":
            sd = fit_spread(parts, int(nt))
            w = 1.0 / np.where(sd > 0, sd, 1.0)
        else:
            w = np.ones(len(joined.channels))
        self.w_ = w
        self._build(self.robot)
        self.added_: list[str] = []
        self.fit_ = self._solve([])
        self.rungs_ = [self._rung(None, None)]
        self._diagnose_baseline(joined, np.concatenate(parts.map(_base_of)))
        self.ranking_ = self.rank()
        self.initial_ranking_ = list(self.ranking_)
        release(joined)
        return self

    def _diagnose_baseline(self, run: PreparedRun, base_fit: np.ndarray) -> None:
        """:attr:`baseline_` and :attr:`diagnostics_` of the baseline prediction ``base_fit``
        (fitting grid) of ``run``; the verdict is the first rung's."""
        self.baseline_ = compare(run, base_fit)
        self.diagnostics_ = residual_diagnostics(
            run, self.baseline_["residual"], floor=self._fl, null_acf=self.noise_floor_.get("acf")
        )
        self.diagnostics_["verdict"] = self.rungs_[0]["verdict"]
        self.diagnostics_["words"] = [
            self._verdict_words(self.rungs_[0], "baseline")
        ] + self.diagnostics_["words"]
        release(run)

    def _verdict_words(self, rung: dict[str, Any], what: str) -> str:
        """One sentence: held-out RMS against the noise floor, and the verdict."""
        nf = self.noise_floor_.get("held_out", self.noise_floor_)  # held-out RMS vs its floor
        us = set(self.run_.cmap.units)
        u = us.pop() if len(us) == 1 else "(mixed units)"
        return (
            f"{what}: held-out RMS {rung['rms_total_heldout']:.3g} {u} against a noise "
            f"floor of {nf['total']:.3g} {u} ({rung['rms_total_heldout'] / nf['total']:.2f}x; "
            f"whitened RMS {rung['rms_whitened_heldout']:.3g}); "
            f"{rung['verdict']['text']}"
        )

    @property
    def verdict_(self) -> str:
        """``"nothing systematic is left"`` when the current residual is at the noise floor,
        white and unbiased on every channel; otherwise what is left."""
        return self.rungs_[-1]["verdict"]["text"]

    def _build(self, robot: PFVARobot) -> None:
        """Baseline prediction and all candidate columns for a robot model, on every run.

        Each run builds its baseline and the columns of its candidates where it lives
        (:meth:`_library_start`, :meth:`_library_finish`), on its fitting grid only: nothing
        of run length is formed at the full rate but the transmitted joint torques of the
        efficiency candidates (T, n; in the run's scratch files when it is spilled), the
        joint states, the baseline torques and every column are computed in time chunks.
        What the library needs of all the runs is reduced in between: each input angle's
        span (ripple), its speed's 99 % quantile (Stribeck), the regressor's moments and
        support, the switches' placements (:meth:`_switching`), the encoders' fits (ratio).
        """
        self.cur_robot_ = robot
        kinds = self.kinds
        alive = self._reduce(_alive, combine=np.logical_or)
        spans = None
        if "position_ripple" in kinds:
            spans = np.sum(self._reduce(_angle_extremes, combine=np.maximum), axis=1)
        if "stribeck" in kinds:
            self._vmax = [x or 1.0 for x in quantiles(self._parts, _speeds, 0.99)]
            self._vres = resolved_speeds(self.run_, quantiles(self._parts, _reversal_accels, 0.5))
        self._update(_build_start, robot, alive, spans)
        link = None
        if "inertial" in kinds or "payload" in kinds:
            stage = getattr(self, "stage_progress", None)
            if stage is not None:
                stage("candidate columns: the joint torque regressor (inertial, payload)")
            # the regressor's second moments at every 1/4000 of all runs' samples (counted
            # from the first run's start), and its entries not zero on some run
            HH, cnt = self._reduce(_regressor_moments, robot, self._parts.map(_samples))
            link = (HH / cnt, self._reduce(_regressor_support, combine=np.logical_or))
        placements = self._switching(self._parts.map(_pending_light)[0])
        ratios: list[Any] = []
        if "ratio" in kinds:
            self._ratio_candidates(robot, ratios.append)
        self._update(_build_finish, robot, placements, link, ratios)
        self.candidates_ = self._parts.map(_light_candidates)[0]
        self._assemble()
        pays = [c for c in self.candidates_.values() if c.kind == "payload"]
        if pays:
            for c in pays:
                self._refine_payload(c, getattr(self, "added_", []))
            self._assemble()

    def _joint_states(self, robot: PFVARobot) -> Any:
        """``rows → (θ, dθ, ddθ)`` of ``robot`` at the sample rows (a slice or indices) of
        :meth:`_states`."""
        phi, dphi, ddphi = self._states()
        tr = robot.transmission
        Gt = tr.G.T
        run = self.run_

        def joint_states(rows: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            if not isinstance(rows, slice):  # sample indices: a spilled run's in pieces
                p, d, dd = (take(run, x, rows) for x in (phi, dphi, ddphi))
                return p @ Gt + tr.offset, d @ Gt, dd @ Gt
            return phi[rows] @ Gt + tr.offset, dphi[rows] @ Gt, ddphi[rows] @ Gt

        return joint_states

    def _transmitted(self, robot: PFVARobot) -> np.ndarray:
        """The transmitted (lossless) joint torques (T, n) of ``robot`` at the sample times of
        :meth:`_states` (one RNEA per sample, in time chunks of the joint states)."""
        joint_states = self._joint_states(robot)
        T = self._states()[0].shape[0]
        sc = self._fit_scratch()  # a spilled run's: in a file, block by block
        w = None if sc is None else sc.column("transmitted")
        out = np.empty((T if w is None else min(T, 1 << 16), robot.n))
        model, data = robot.model, robot.data
        for a in range(0, T, 1 << 16):
            b = min(T, a + (1 << 16))
            th, dth, ddth = joint_states(slice(a, b))
            o = 0 if w is not None else a
            for k in range(b - a):
                out[o + k] = pin.rnea(model, data, th[k], dth[k], ddth[k])
            if w is not None:
                w.write(out[: b - a])
            release(self.run_)  # a spilled run's pages of this chunk
        return out if w is None else w.done().reshape(T, robot.n)

    def _base_inputs(self, robot: PFVARobot, rows: Any = slice(None)) -> np.ndarray:
        """Baseline input torques (rows, m) [N·m] of ``robot`` at the sample ``rows`` of
        :meth:`_states`, with the base model's efficiencies when it has any, else with the
        ``efficiency`` mode (a chunk is computed alone: a Coulomb friction's presliding starts
        it saturated, and rows that are not a slice get the velocity's switch)."""
        phi, dphi, ddphi = self._states()
        st = (phi[rows], dphi[rows], ddphi[rows])
        bs = self.base_spec
        from ...dynamics import inverse_dynamics

        series = isinstance(rows, slice) and rows.step in (None, 1)
        if bs.efficiencies or bs.gains:
            return inverse_dynamics(ModelSpec(robot, bs.efficiencies, gains=bs.gains)
                                    .prediction_robot(), *st, series=series)
        return inverse_dynamics(robot, *st, efficiency=self.efficiency, series=series)

    def _states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(φ, dφ, ddφ) at the measured sample times: the grid states, or for an irregular
        run the states at its raw times (see :class:`~.estimation.Sampling`)."""
        from ..states.estimation import sample_states

        return sample_states(self.run_)

    def _grid(self, x: np.ndarray, select: np.ndarray | None = None) -> np.ndarray:
        """Columns at the sample times → resampled like the data, filtered like the torques,
        on the fitting grid (``select``: only those of its samples)."""
        from ..states.estimation import to_run_grid

        return self.run_.on_grid(to_run_grid(self.run_, x), chunk=self.chunk, select=select)

    # ------------------------------------------------------------------ adding and ladder
    def _rung(self, added: str | None, ranked: dict[str, Any] | None) -> dict[str, Any]:
        f = self.fit_
        run = self.run_
        # whitened by each row's floor: runs with their own noise levels are tested as one
        # (several runs: their whiteness-grid residuals one after the other)
        parts = self._runs.map(_rung_part, f.keys, f.theta)
        rw = np.concatenate([p[0] for p in parts])
        S = fold([p[1] for p in parts])
        wt = whiteness_all(_Grid(run.channels), rw, null=self.noise_floor_.get("acf"))
        ch = run.channels
        m = len(ch)
        N, nh = self._counts["all"], self._counts["held"]
        fl = np.sqrt(S[0] / N)  # pooled over the segments (one run: the floor)
        n_eff = N / run.white_step
        bi = bias(None, fl, n_eff, mean=S[1] / N)
        rms = np.sqrt(S[2] / N)
        rms_h = np.sqrt(S[3] / nh)
        from scipy.stats import chi2

        tol = max(self.floor_tolerance, math.sqrt(chi2.ppf(1.0 - self.alpha, n_eff) / n_eff))
        v = verdict(rms, fl, wt["channels"], bi["biased"], ch, tolerance=tol)
        return {
            "added": added,
            "kind": ranked["kind"] if ranked else None,
            "joint": ranked["joint"] if ranked else None,
            "input": ranked["input"] if ranked else None,
            "rms_total": f.rms_train,
            "rms_total_heldout": f.rms_held,
            "rms_total_all": float(np.sqrt(S[4] / (N * m))),
            "rms_heldout": dict(zip(ch, rms_h.tolist())),
            "rms_whitened": float(np.sqrt(S[5] / (N * m))),
            "rms_whitened_heldout": float(np.sqrt(S[6] / (nh * m))),
            "floor_ratio": v["ratio"],
            "bias": dict(zip(ch, bi["mean"].tolist())),
            "bias_z": dict(zip(ch, bi["z"].tolist())),
            "white": wt["white"],
            "white_channels": wt["channels"],
            "verdict": v,
            "significance": ranked.get("significance") if ranked else None,
            "explained": ranked["explained"] if ranked else None,
            "merit_rms": self._merit_rms(),
        }

    def _add_key(self, key: str) -> None:
        c = self.candidates_[key]
        if c.structural:
            e = RatioError(c.joint or "", c.input or "", c.extra["factor"])
            self.ratios_.append(e)
            added = list(self.added_)
            rob = self.cur_robot_.with_transmission(_apply_ratio(self.cur_robot_.transmission, e))
            self._build(rob)
            self.added_ = [k for k in added if k in self.candidates_]
            self.ratio_added_ = getattr(self, "ratio_added_", []) + [(key, c)]
            self._backfit()  # the rebuilt switches were placed on the new baseline's residual
        else:
            if c.kind in ("stribeck", "coulomb", "efficiency") and self.added_:
                # the switch (and a Stribeck velocity) placed again on the residual it is now
                # fitted to: the one the effects added so far leave (the build placed it on
                # the baseline's, which another effect may dominate)
                self._place_switch(key, self.added_)
            if c.kind == "payload":
                self._refine_payload(c, self.added_)
                self._assemble()
            self.added_.append(key)
            self._backfit(key)
        self.fit_ = self._solve(self.added_)

    def _place_switch(self, key: str, others: Sequence[str]) -> None:
        """Place a switching candidate's switch (a Stribeck candidate's velocity too) on its
        channel's residual left by the fit of ``others``; its channel's Grams follow. Kept
        when that residual differs from the one it was placed on (``extra["placed_on"]``) by
        less than a tenth of the channel's noise floor (RMS): the switch would not move."""
        c = self.candidates_[key]
        k = c.extra["channel"]
        f = self._solve([o for o in others if o != key], full=False)
        rfit = (tuple(f.keys), f.theta)
        ((a, n),) = self._reduce(_moved, key, k, rfit)
        if math.sqrt(float(a / n) if n else math.nan) < 0.1 * self._fl[k]:
            return
        self._update(_with_placement, key, self._placement(c, rfit))
        self._assemble(channels=[k])

    def _backfit(self, new: str | None = None) -> None:
        """Place the switches of the added Coulomb and efficiency candidates again, each on
        the residual the other added effects leave (``new``: the key just added, placed
        already): a switch placed before an effect on its channel was added was placed on a
        residual that effect dominated (a Coulomb friction added before a payload), and one
        wrong sample at a reversal with a large jump costs tens of noise stds."""
        for key in list(self.added_):
            c = self.candidates_[key]
            if (
                key != new
                and c.kind in ("coulomb", "efficiency")
                and any(
                    self.candidates_[o].channels.size
                    and c.extra["channel"] in self.candidates_[o].channels
                    for o in self.added_
                    if o != key
                )
            ):
                self._place_switch(key, self.added_)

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
        self._fitted("add")
        if kind not in KINDS:
            raise ValueError(f"Identifier.add: kind = {kind!r}; expected one of {list(KINDS)}")
        cands = [
            c
            for c in self.candidates_.values()
            if c.kind == kind
            and c.joint == joint
            and (c.public_input() == input or c.input == input)
        ]
        if not cands:
            avail = sorted(k for k, c in self.candidates_.items() if c.kind == kind) or (
                f"none of kind {kind!r} (kinds of this Identifier: {list(self.kinds)})"
            )
            raise KeyError(
                f"no candidate {kind!r} at joint {joint!r}, input {input!r}; available: {avail}"
            )
        key = cands[0].key
        entry = next((d for d in self.rank() if d["key"] == key), None)
        self._add_key(key)
        self.rungs_.append(self._rung(key, entry))
        self.ranking_ = self.rank()
        return self

    def ladder(
        self, max_rungs: int | None = None, *, merit: PreparedRun | None = None
    ) -> list[dict[str, Any]]:
        """Add the best candidate, refit all added, re-rank; repeat.

        Stops when the residual is white on every channel (``stop_when_white``), when the
        best candidate improves the held-out weighted RMS by less than ``min_improvement``,
        or after ``max_rungs`` rungs.

        Parameters
        ----------
        max_rungs : int, optional
            At most this many rungs (default the Identifier's ``max_rungs``).
        merit : PreparedRun, optional
            The fitted run(s) prepared in the band of the figure of merit
            (:func:`~.merit.merit_run`, the same measurements, robot and held-out part or
            validation runs; channels (m_c,) as the fitted run's). With it every rung must
            earn its place (:mod:`~.earned`): a rung whose model predicts the held-out part
            worse in that band [N·m] is undone and its candidate refused (:attr:`refused_`),
            and the next significant physical candidate tried; each rung records
            ``merit_rms``. The run is not kept after the ladder.

        Returns
        -------
        list of dict
            :attr:`rungs_` (the first is the baseline): ``added``, ``kind``, ``joint``,
            ``input``, ``rms_total`` (train) and ``rms_total_heldout`` [N·m], ``white``,
            ``explained``; :attr:`stop_reason_` says why it stopped.
        """
        self._fitted("ladder")
        if max_rungs is not None and (
            isinstance(max_rungs, bool)
            or not isinstance(max_rungs, (int, np.integer))
            or max_rungs < 0
        ):
            raise ValueError(
                f"Identifier.ladder: max_rungs = {max_rungs!r}; expected a whole "
                "number >= 0 (0: the baseline alone)"
            )
        n = self.max_rungs if max_rungs is None else int(max_rungs)
        self._set_merit(merit)
        try:
            self._climb(n)
        finally:
            self.__dict__.pop("_merit_run", None)
        self.ranking_ = self.rank()
        return self.rungs_

    def _climb(self, n: int) -> None:
        """The ladder's rungs, at most ``n`` (see :meth:`ladder`)."""
        self.stop_reason_ = f"reached {n} rungs"
        start = len(self.rungs_)   # (a rung removed by the simplification is climbed again)
        for _ in range(2 * n):
            if len(self.rungs_) - start >= n:
                break
            if self.stop_when_white and self.rungs_[-1]["verdict"]["done"]:
                self.stop_reason_ = (
                    "nothing systematic is left: at the noise floor, white and "
                    "unbiased on every channel"
                )
                break
            ranked = self.rank()
            self.ranking_ = ranked
            if not ranked:
                self.stop_reason_ = "no candidates left"
                break
            ok = [
                d for d in ranked
                if d["significant"] and d["physical"] and d["key"] not in self.refused_
                and d["key"] not in self.removed_
            ]
            if not ok:
                top = ranked[0]["significance"]
                self.stop_reason_ = (
                    f"no candidate is significant and physical (best {ranked[0]['key']}: "
                    f"held-out Δχ² "
                    f"{top['delta_chi2_heldout'][top['best_channel']]:.3g} on "
                    f"{top['best_channel']} vs {top['threshold']:.3g}, training F-test p = "
                    f"{top['p_value_train']:.2g}, α = {self.alpha:g})" + self._refused_words()
                )
                break
            best = ok[0]
            cur = self._solve(self.added_, full=False).sse_held_w
            gain = 1.0 - math.sqrt(max(best["sse_heldout_w"], 0.0) / cur) if cur > 0 else 0.0
            if gain < self.min_improvement:
                self.stop_reason_ = (
                    f"best candidate {best['key']} improves the held-out RMS "
                    f"by {100 * gain:.2f} % < {100 * self.min_improvement:g} %"
                )
                break
            stop = self._add_earned(ok)
            if stop is not None:
                self.stop_reason_ = stop
                break
            self._earned_simplify(self._simplify)
