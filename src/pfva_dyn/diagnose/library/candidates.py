"""Building the candidate library of an :class:`~.identify.Identifier` on a prepared run.

The columns of every candidate kind (see :mod:`~.identify`), evaluated at the measured sample
times (:meth:`CandidateBuilder._states`), resampled like the data and filtered like the
torques (:meth:`CandidateBuilder._grid`); the nonlinear parts: the Stribeck velocity (variable
projection), the payload's centre of mass (Gauss-Newton), the ratio (kinematic fit), and the
Stribeck stds with the velocity free.

A payload at a frame comes twice: a point mass off the frame's origin (mass and first moment,
4 parameters, ``payload@J.joint``) and, nested over it, the full rigid body
(``payload[full]@J.joint``: mass, first moment and the inertia at the frame, the combinations
of the 10 the motion can identify), chosen by significance like every nested pair; the full
one is exported as the change of its link's dynamic parameters (an ``InertialDelta``).

Switching columns (Coulomb, Stribeck, efficiency) switch at a velocity reversal. The switch is
the conditional expectation Φ(v/σ_v) given the estimated velocity, updated by the measured
torque where the velocity leaves it ambiguous (:mod:`~.switching`): a
load of tens of N·m on an input makes a power-flow loss jump by a large fraction of it at a
reversal, and one sample on the wrong side of it, a velocity error of a few σ_v, would cost
tens of noise stds of the filtered residual.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...model import PFVA, PFVARobot
from ..long.scratch import Scratch, mapped, release, rows_product
from .kinds import _EVIDENCE, Candidate
from .links import LinkCandidates
from .parts import (
    _encoder_gaps,
    _forget,
    _ratio_sums,
    _ratio_xy,
    _stribeck_at,
    _stribeck_gradient,
    _stribeck_grid,
    _stribeck_residual,
)
from .switching import SwitchColumns, switch_columns

#: Channels whose candidate columns are built at once (threads: the zero-phase filter and the
#: least squares release the GIL; each channel's full-rate temporaries are held meanwhile).
CHANNEL_THREADS = 2


#: The least span [rad] of an input angle over the runs for a position ripple candidate on
#: it: below a half turn the ripple is one harmonic (see :meth:`CandidateBuilder._library_start`).
MIN_RIPPLE_SPAN = 0.5

#: A spilled run's candidate columns of at least this many bytes are kept in its scratch
#: files (:meth:`CandidateBuilder._keep`).
KEEP_BYTES = 1 << 16


class CandidateBuilder(SwitchColumns, LinkCandidates):
    """Mixin of :class:`~.identify.Identifier`: the candidate library and its columns."""

    run_: Any
    kinds: tuple[str, ...]
    candidates_: dict[str, Candidate]

    def _library_start(self, robot: PFVARobot, alive: np.ndarray, spans: np.ndarray | None) -> None:
        """This run's candidates of :attr:`kinds` (``_pending``, in the library's order),
        the switching ones (Coulomb, Stribeck, efficiency) without their columns yet: they
        are placed over all the runs (:meth:`_switching`) and given their columns by
        :meth:`_library_finish`; also this run's inputs' transmitted torques
        (``_t_input``, for the efficiency kind) and its joint torque regressor (for the
        link-level kinds). ``alive`` (m,): the channels whose torque is not constant on
        some run; ``spans`` (m,): each input angle's span over all the runs (ripple)."""
        run, cm, tr = self.run_, self.run_.cmap, robot.transmission
        self._fit_scratch()  # (made here, before the channel threads use it)
        phi, dphi, ddphi = self._states()  # columns of the channels' inputs: cm.index
        T, m, N = phi.shape[0], len(cm.channels), run.fit_index.size
        cands: dict[str, Candidate] = {}
        kinds = self.kinds
        joint_states = self._joint_states(robot)
        trq = (self._transmitted(robot)
               if "efficiency" in kinds or "torque_gain" in kinds else None)
        self._t_input = {}
        # the velocity error std of each channel's input: the switch of its frictions, in the
        # fit (switching) and in the saved model (their transition)
        sv = self._velocity_std()
        ps = self._presliding()   # the Coulomb frictions' presliding, where the run has it

        def single(k: int, cols: Any) -> tuple[np.ndarray, np.ndarray, int]:
            """Columns on channel k, ``cols(rows)`` (rows, c) at the sample ``rows`` (a slice)
            → filtered on the grid, on channel k only (:meth:`_grid_of`)."""
            sc = cm.torque_scale[k]
            return (self._grid_of(lambda rows: cols(rows) * sc, T)[:, None, :], np.array([k]), m)

        def add(c: Candidate) -> None:  # (a spilled run's columns to its files at once)
            cands[c.key] = self._keep(c)

        def channel(k: int) -> list[Candidate]:
            """The candidates of channel k (independent of the other channels)."""
            out: list[Candidate] = []

            def add(c: Candidate) -> None:  # (a spilled run's columns to its files at once)
                out.append(self._keep(c))

            j, role = cm.joints[k], cm.roles[k]
            v, q = dphi[:, cm.index[k]], phi[:, cm.index[k]]  # views
            if not alive[k]:  # a constant torque (a dead sensor): no evidence
                return out
            if "viscous" in kinds:
                add(
                    Candidate(
                        "viscous",
                        j,
                        role,
                        ["b"],
                        single(k, lambda rows: v[rows, None]),
                        _EVIDENCE["viscous"],
                    )
                )
            if "input_inertia" in kinds:
                acc = ddphi[:, cm.index[k]]  # (a view)
                add(
                    Candidate(
                        "input_inertia",
                        j,
                        role,
                        ["J"],
                        single(k, lambda rows: acc[rows, None]),
                        _EVIDENCE["input_inertia"],
                        extra={"nominal": _nominal_inertia(tr, j, role)},
                    )
                )
            if "coulomb" in kinds:
                add(
                    Candidate(
                        "coulomb",
                        j,
                        role,
                        ["fc_pos", "fc_neg"],
                        None,
                        _EVIDENCE["coulomb"],
                        {f"offset@{j}.{role}"},
                        {"channel": k, "transition": float(sv[k]),
                         **({"presliding": float(ps[k])} if ps[k] > 0 else {})},
                    )
                )
            if "offset" in kinds:
                add(
                    Candidate(
                        "offset",
                        j,
                        role,
                        ["c"],
                        single(k, lambda rows: np.ones((v[rows].shape[0], 1))),
                        _EVIDENCE["offset"],
                    )
                )
            if "stribeck" in kinds:
                add(
                    Candidate(
                        "stribeck",
                        j,
                        role,
                        ["fc_pos", "fc_neg", "fs_pos", "fs_neg", "b", "b_neg"],
                        None,
                        _EVIDENCE["stribeck"],
                        {f"viscous@{j}.{role}", f"coulomb@{j}.{role}", f"offset@{j}.{role}"},
                        {"channel": k, "delta": self.stribeck_delta,
                         "transition": float(sv[k])},
                    )
                )
            if (
                "position_ripple" in kinds
                and spans is not None
                and float(spans[k]) > MIN_RIPPLE_SPAN
            ):
                # over less than a turn only the first harmonic: a torque that changes
                # smoothly with the angle (a spring, cables), told from an offset by its span
                hs = list(range(1, (self.ripple_harmonics if float(spans[k]) > math.pi
                                    else 1) + 1))

                def ripple(rows: Any) -> np.ndarray:
                    ang = q[rows, None] * np.array(hs, float)
                    return np.column_stack([np.sin(ang), np.cos(ang)])

                add(
                    Candidate(
                        "position_ripple",
                        j,
                        role,
                        [f"a_{h}" for h in hs] + [f"b_{h}" for h in hs],
                        single(k, ripple),
                        _EVIDENCE["position_ripple"],
                        extra={"harmonics": hs, "span": float(spans[k])},
                    )
                )
            if trq is not None:
                self._t_input[k] = rows_product(
                    trq, tr.G[:, cm.index[k]], self._fit_scratch()
                )  # (T,), kept
            if "torque_gain" in kinds:
                t_in = self._t_input[k]
                add(
                    Candidate(
                        "torque_gain",
                        j,
                        role,
                        ["gain_minus_1"],
                        single(k, lambda rows: np.asarray(t_in[rows])[:, None]),
                        _EVIDENCE["torque_gain"],
                    )
                )
            if "efficiency" in kinds:
                add(
                    Candidate(
                        "efficiency",
                        j,
                        role,
                        ["inv_eta_forward_minus_1", "eta_backdrive_minus_1"],
                        None,
                        _EVIDENCE["efficiency"],
                        {f"ratio@{j}.{role}", f"torque_gain@{j}.{role}"},
                        {"channel": k, "transition": float(sv[k])},
                    )
                )
            release(self.run_)  # a spilled run's pages read for this channel
            return out

        # the channels' candidates are independent: built two at a time (the filter and the
        # least squares release the GIL), added in channel order, so the same library
        from concurrent.futures import ThreadPoolExecutor

        from threadpoolctl import threadpool_limits

        # the cores shared among the channel threads' BLAS (its own threads beside them
        # oversubscribed two cores: 10 % more CPU, the same numbers)
        nth = max(1, min(CHANNEL_THREADS, m))
        with (
            threadpool_limits(limits=max(1, _cores() // nth), user_api="blas"),
            ThreadPoolExecutor(nth) as ex,
        ):
            for group in ex.map(channel, range(m)):
                for c in group:
                    cands[c.key] = c
        trq = None  # full-rate temporary: only the fitting grid is kept
        if "coupled_viscous" in kinds:
            for i in tr.pfva_joint:
                j = tr.joint_names[i]
                if j in cm.kinematic:  # no channel
                    continue
                kv, kf = cm.channel_of(j, "va"), cm.channel_of(j, "fa")
                vv = self._grid(dphi[:, cm.index[kv]])
                vf = self._grid(dphi[:, cm.index[kf]])
                # on the two channels, whatever the data (every run the same channels)
                lo, hi = sorted((kv, kf))
                X = np.zeros((N, 2, 3))
                X[:, int(kv == hi), 0], X[:, int(kv == hi), 1] = vv, vf
                X[:, int(kf == hi), 1], X[:, int(kf == hi), 2] = vv, vf
                add(
                    Candidate(
                        "coupled_viscous",
                        j,
                        None,
                        ["B_vv", "B_vf", "B_ff"],
                        (X, [lo, hi], m),
                        _EVIDENCE["coupled_viscous"],
                        {f"viscous@{j}.va", f"viscous@{j}.fa"},
                    )
                )
                # the full (asymmetric) coupling: B_vf and B_fv separately
                X4 = np.zeros((N, 2, 4))
                X4[:, int(kv == hi), 0], X4[:, int(kv == hi), 1] = vv, vf
                X4[:, int(kf == hi), 2], X4[:, int(kf == hi), 3] = vv, vf
                c4 = Candidate(
                    "coupled_viscous",
                    j,
                    None,
                    ["B_vv", "B_vf", "B_fv", "B_ff"],
                    (X4, [lo, hi], m),
                    _EVIDENCE["coupled_viscous"],
                    {f"viscous@{j}.va", f"viscous@{j}.fa", f"coupled_viscous@{j}"},
                    {"asymmetric": True},
                )
                c4.variant = "full"
                add(c4)
        if "inertial" in kinds or "payload" in kinds:
            self._link_regressor(robot, joint_states, T)
        if "gravity_tilt" in kinds:
            tilt = self._tilt_candidate(robot, joint_states, T)
            if tilt is not None:
                add(tilt)
        self._pending = cands
        release(self.run_)

    def _library_finish(
        self,
        robot: PFVARobot,
        placements: dict[str, tuple[Any, ...]],
        link: tuple[np.ndarray, np.ndarray] | None,
        ratios: Sequence[Candidate],
    ) -> None:
        """This run's library (``candidates_``): the pending candidates of
        :meth:`_library_start`, the switching ones with the columns of their
        ``placements`` (:meth:`_placed`), then the link-level candidates (``link`` = (H,
        support), :meth:`_link_candidates`) and the ``ratios`` (no columns)."""
        cands = {
            key: self._placed(c, placements[key]) if key in placements else c
            for key, c in self._pending.items()
        }

        def add(c: Candidate) -> None:
            cands[c.key] = self._keep(c)

        if link is not None:
            self._link_candidates(robot, *link, add)
        for c in ratios:
            cands[c.key] = c
        self.candidates_ = cands
        for k in ("_pending", "_regressor", "_structural"):
            self.__dict__.pop(k, None)
        release(self.run_)

    def _placed(self, c: Candidate, placement: tuple[Any, ...]) -> Candidate:
        """A copy of the switching candidate ``c`` with the columns of its ``placement`` =
        (spec, rfit, θ, floor, extra) (:meth:`_placement`) on this run; ``extra["placed_on"]``
        the residual it was placed on."""
        import copy

        spec, rfit, th, flk, extra = placement
        out = copy.copy(c)
        out.extra = {**c.extra, **extra}
        X, r_fit = switch_columns(self, spec, rfit, th, flk)
        out.set_columns(X[:, None, :], [int(spec[1])], len(self.run_.cmap.channels))
        self._keep(out)
        out.extra["placed_on"] = r_fit
        return out

    def _switching(self, pending: dict[str, Candidate]) -> dict[str, tuple[Any, ...]]:
        """The placements of the switching candidates among ``pending`` (light copies of the
        runs' pending ones, :meth:`_library_start`) over all the runs (:meth:`_placement`),
        channel by channel, two at a time (each placement a chain of reductions; the
        library's order does not depend on it)."""
        from concurrent.futures import ThreadPoolExecutor

        from threadpoolctl import threadpool_limits

        cm = self.run_.cmap
        m = len(cm.channels)
        stage = getattr(self, "stage_progress", None)
        rfit = ((), np.zeros(0))  # on the baseline's residual
        want: dict[int, list[Candidate]] = {}
        for c in pending.values():
            if c.kind in ("coulomb", "stribeck", "efficiency"):
                want.setdefault(int(c.extra["channel"]), []).append(c)

        def channel(k: int) -> list[tuple[str, tuple[Any, ...]]]:
            if stage is not None:
                stage(f"candidate columns: channel {k + 1} of {m} ({cm.channels[k]})")
            return [(c.key, self._placement(c, rfit)) for c in want.get(k, [])]

        out: dict[str, tuple[Any, ...]] = {}
        nth = max(1, min(getattr(self._runs, "drivers", CHANNEL_THREADS), m))
        with (
            threadpool_limits(limits=max(1, _cores() // nth), user_api="blas"),
            ThreadPoolExecutor(nth) as ex,
        ):
            for got in ex.map(channel, range(m)):
                out.update(got)
        return out

    def _fit_scratch(self) -> Scratch | None:
        """The :class:`~.scratch.Scratch` of this fit's arrays of a spilled run (in its
        folder; made once), else None."""
        sp = self.run_.meta.get("spilled")
        if not sp:
            return None
        got = self.__dict__.get("_scratch_of")
        if got is None or got[0] is not self.run_:
            got = self.__dict__["_scratch_of"] = (self.run_, Scratch(sp["folder"]))
        return got[1]

    def _keep(self, c: Candidate) -> Candidate:
        """``c`` with its columns (:attr:`~.library.Candidate.Xc`) moved to a file of a
        spilled run (:meth:`_fit_scratch`; read back piece by piece by
        :meth:`~.library.Candidate.block`): a long run's library is then not in memory."""
        sc = self._fit_scratch()
        Xc = c.__dict__.get("Xc")
        if (
            sc is not None
            and isinstance(Xc, np.ndarray)
            and Xc.nbytes >= KEEP_BYTES
            and not mapped(Xc)
        ):
            c.set_columns(sc.put("columns", Xc), c.channels, c.m)
        return c

    def _grid_chunks(
        self,
        fn: Any,
        T: int,
        select: np.ndarray | None = None,
        progress: bool = True,
        width: int = 1,
        store: Any = None,
    ) -> np.ndarray:
        """``self._grid(fn(0, T), select)`` in time chunks (:func:`~.chunks.grid_columns`;
        ``fn(a, b)``: the columns at the samples a .. b - 1 of :meth:`_states`; ``store``: a
        :class:`~.scratch.Scratch` to write the result to)."""
        from ..long.chunks import grid_columns

        return grid_columns(
            self.run_,
            fn,
            chunk=getattr(self, "chunk", None),
            select=select,
            width=width,
            store=store,
            progress=getattr(self, "chunk_progress", None) if progress else None,
        )

    def _grid_of(self, cols: Any, T: int, select: np.ndarray | None = None) -> np.ndarray:
        """``self._grid(cols(slice(0, T)), select)`` window by window: ``cols(rows)`` the
        columns (rows, c) at the sample ``rows`` (a slice) of :meth:`_states`. The windows
        are those of :meth:`_grid` (the same numbers, bit for bit), and no (T, c) array of
        the run's length is formed."""
        return self._grid_chunks(lambda a, b: cols(slice(a, b)), T, select, progress=False)

    def _presliding(self) -> np.ndarray:
        """Presliding displacement x_s per channel's input [rad] (0: none) of its Coulomb
        friction: ``run.meta["presliding"]`` {channel: x_s}
        (:func:`~.selection.presliding.friction_presliding`)."""
        got = self.run_.meta.get("presliding") or {}
        return np.array([float(got.get(ch, 0.0)) for ch in self.run_.cmap.channels])

    def _presliding_switch(self, k: int) -> np.ndarray:
        """(T,) the presliding switch u of channel k's input over the run's samples
        (:func:`~pfva_dyn.model.effects.presliding_switch` of its angle, kept)."""
        from ...model.effects import presliding_switch

        xs = float(self._presliding()[k])

        def make() -> np.ndarray:
            u = presliding_switch(self._states()[0][:, self.run_.cmap.index[k]], xs)
            u.setflags(write=False)
            return u

        return self._memo(f"presliding{k}", (xs, id(self.run_)), make)

    def _velocity_std(self) -> np.ndarray:
        """Velocity estimation error std per channel's input [rad/s] (0 when unknown)."""
        se = self.run_.meta.get("state_estimation") or {}
        sv = se.get("velocity_std")
        cm = self.run_.cmap
        if sv is None or len(sv) != len(cm.all_inputs):
            return np.zeros(len(cm.channels))
        return np.asarray(sv, float)[cm.index]

    def _placement(self, c: Candidate, rfit: tuple[Any, ...]) -> tuple[Any, ...]:
        """The placement of the switching candidate ``c`` on its channel's residual of the
        fit ``rfit`` = (keys, θ) over all the runs: (its columns' spec
        (:func:`~.switching.switch_parts`), ``rfit``, the θ of the switch's update
        (:meth:`_switch_posterior`), its channel's floor, what it adds to ``c.extra``),
        which each run's columns are made of (:meth:`_placed`). A Stribeck candidate's
        velocity is searched first (:meth:`_stribeck_search`); ``c.extra`` (this caller's)
        gets what the placement adds."""
        k = int(c.extra["channel"])
        extra: dict[str, Any] = {}
        if c.kind == "stribeck":
            extra = self._stribeck_search(c, rfit)
            spec: tuple[Any, ...] = ("stribeck", k, extra["vs"], float(c.extra["delta"]))
        else:
            spec = (c.kind, k)
        th = self._switch_posterior(spec, rfit)
        fl = getattr(self, "_fl", None)
        c.extra.update(extra)
        return spec, rfit, th, 0.0 if fl is None else float(fl[k]), extra

    def _stribeck_search(self, c: Candidate, rfit: tuple[Any, ...]) -> dict[str, Any]:
        """Select the Stribeck velocity by variable projection on the channel's residual of
        the fit ``rfit`` = (keys, θ), over all the runs: each evaluation of the search is a
        least squares of the runs' parts (a grid of 14 velocities in one), driven from
        here. Returns ``vs`` and ``vs_std`` (curvature of the profile SSE)."""
        from scipy.optimize import minimize_scalar

        k = int(c.extra["channel"])
        delta = float(c.extra["delta"])
        vmax = self._vmax[k]  # (of all the runs, set by the caller)
        memo: dict[float, float] = {}

        def sse(lv: float) -> float:  # the search needs the training samples only
            lv = float(lv)
            if lv not in memo:
                memo[lv] = self._lstsq_of(_stribeck_at, k, rfit, lv, delta)[1][0]
            return memo[lv]

        # 2 % to half of the 99 % speed, without the velocities below the lowest the band
        # resolves (:func:`resolved_speeds`; the points stay those of the whole grid, so a
        # bound that moves by rounding moves no point; at least the top four are kept)
        grid = np.linspace(math.log(vmax * 0.02), math.log(vmax * 0.5), 14)
        grid = grid[min(int(np.searchsorted(grid, math.log(max(self._vres[k], 1e-300)))), 10):]
        vals = self._lstsq_of(_stribeck_grid, k, rfit, grid, delta)[1]
        i = int(np.argmin(vals))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        res = minimize_scalar(sse, bounds=(lo, hi), method="bounded", options={"xatol": 1e-3})
        # rounded well inside the search's tolerance (1e-3): sums in another order (a run
        # in chunks) move the flat optimum in its last bits, not the velocity taken
        lv = round(float(res.x), 4)
        # curvature-based std of vs (profile SSE): var(lv) ≈ 2 σ² / SSE''
        h = 0.02
        f0, fp, fm = sse(lv), sse(lv + h), sse(lv - h)
        curv = (fp + fm - 2 * f0) / h**2
        dof = max(1, self._counts["train"] - 6)
        s2 = f0 / dof * self._inflations(part=_stribeck_residual, arg=(k, rfit))[0]
        self._runs.map(_forget, f"stribeck{k}")
        return {
            "vs": math.exp(lv),
            "vs_std": (float(math.exp(lv) * math.sqrt(2 * s2 / curv)) if curv > 0 else None),
        }

    def _ratio_candidates(self, robot: PFVARobot, add: Any) -> None:
        """Kinematic fit θ = Σ g_k φ_k + c where an output encoder exists."""
        run, tr = self.run_, robot.transmission
        for i, j in enumerate(tr.joint_names):
            if (
                not isinstance(tr.specs[j], PFVA)
                or j in run.cmap.kinematic
                or self._reduce(_encoder_gaps, i)
            ):
                continue
            kv, kf = run.cmap.input_of(j, "va"), run.cmap.input_of(j, "fa")
            (th_,), (sse,) = self._lstsq_of(_ratio_xy, i, kv, kf)
            n_all, AtA, before = self._reduce(_ratio_sums, i, kv, kf, tr.G[i], tr.offset[i])
            n_all = int(n_all)
            s2 = sse / max(1, n_all - 3)
            cov = s2 * np.linalg.inv(AtA)
            for kk, col in ((kv, 0), (kf, 1)):
                g0 = tr.g[kk]
                f = float(th_[col] / g0)
                sd = math.sqrt(cov[col, col]) / abs(g0)
                if abs(f - 1) > max(10 * sd, 1e-3):
                    role = "va" if kk == kv else "fa"
                    add(
                        Candidate(
                            "ratio",
                            j,
                            role,
                            ["factor"],
                            None,
                            _EVIDENCE["ratio"],
                            extra={
                                "factor": f,
                                "std": sd,
                                "channel": run.cmap.channel_of(j, role),
                                "kinematic_rms_before": float(
                                    np.sqrt(float(before[0] / before[1]) if before[1] else math.nan)
                                ),
                                "kinematic_rms_after": float(np.sqrt(sse / n_all)),
                            },
                        )
                    )

    def _stribeck_sd(self, key: str, f: Any, sd_lin: np.ndarray) -> np.ndarray:
        """Stds of a Stribeck candidate's parameters with its velocity free (the Gauss-Newton
        covariance of the linear parameters and log vs together: the profile curvature), so
        that the trade-off of fs, fc and b with vs shows in every std; sets ``vs_std``."""
        c = self.candidates_[key]
        k = c.extra["channel"]
        vs = float(c.extra["vs"])
        W = self.w_
        idx = self._idx(f.keys)
        p = idx.size
        st, _ = self._sse_channels(idx, f.theta)
        m = st.size
        var = st * m / max(1, self._counts["train"] * m - p - 1)
        # the sandwich covariance of J = [X, g], g = ∂prediction/∂ log vs on channel k only,
        # from the per-channel Grams: each channel with its own residual variance and
        # autocorrelation inflation (as :meth:`GramSolver._meat`)
        xg, gg = self._reduce(_stribeck_gradient, key, f.keys, f.theta[-6:])
        xg, gg = xg[:, 0], float(gg)  # w_k² X_kᵀ g, gᵀg
        A = np.zeros((p + 1, p + 1))
        A[:p, :p] = self._At[np.ix_(idx, idx)]
        A[:p, p] = A[p, :p] = xg
        A[p, p] = W[k] ** 2 * gg
        s_k = W[k] ** 2 * var[k] * self._train_inflation(f.keys, f.theta, [k])[k]
        B = np.zeros((p + 1, p + 1))
        B[:p, :p] = self._meat(f.keys, idx, f.theta, var)
        B[:p, p] = B[p, :p] = s_k * xg
        B[p, p] = W[k] ** 2 * s_k * gg
        dd = np.sqrt(np.where(np.diag(A) > 0, np.diag(A), 1.0))
        C = np.linalg.pinv(A / np.outer(dd, dd), rcond=1.0 / self.cond_limit**2)
        Ainv = C / np.outer(dd, dd)
        sd = np.sqrt(np.clip(np.diag(Ainv @ B @ Ainv), 0, None))
        c.extra["vs_std"] = float(vs * sd[-1])
        c.extra["std_method"] = "Gauss-Newton covariance with log vs free (profile curvature)"
        out = sd[p - 6 : p]
        return np.where(np.isfinite(sd_lin), out, np.nan)

    def _evidence(self, c: Candidate) -> str:
        """Evidence sentence: the generic signature plus the diagnostic value that shows it."""
        ev = _EVIDENCE[c.kind]
        if not hasattr(self, "diagnostics_"):  # (before the baseline is diagnosed)
            return ev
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
                    ev += f" (mean {dd['mean']:.3g} {cm.units[cm.channels.index(ch)]} on {ch})"
                elif c.kind == "position_ripple":
                    sp = dd["spatial_spectrum"]
                    if sp["amplitude"]:
                        h = int(np.argmax(sp["amplitude"])) + 1
                        ev += f" (peak at {h} cycle(s)/rev, {max(sp['amplitude']):.3g} N·m)"
                elif c.kind == "ratio":
                    ev += (
                        f" (kinematic RMS {c.extra['kinematic_rms_before']:.3g} rad → "
                        f"{c.extra['kinematic_rms_after']:.3g} rad)"
                    )
            elif c.kind == "coupled_viscous" and c.joint:
                ch = cm.channels[cm.channel_of(c.joint, "fa")]
                ov = d[ch]["corr_other_velocity"]
                if ov is not None:
                    ev += f" (corr. of {ch} with the VA velocity {ov:.2f})"
        except (KeyError, ValueError):
            pass
        return ev


def resolved_speeds(run: Any, accels: Sequence[float]) -> list[float]:
    """The lowest Stribeck velocity [input units/s] each channel's fitting band resolves.

    Near a reversal the velocity runs through zero at the acceleration ``a``: a Stribeck
    term exp(−(v/v_s)^δ) lasts about v_s / |a| there. A pulse shorter than the smoother's
    time scale 1 / (2π f_c) is smeared by it: only its area is seen, so a narrow, tall
    breakaway and a wide, low one fit alike (on a generated Panda with current-based torques
    the search then took the narrowest velocity it was offered, 0.031 rad/s with a
    breakaway 9 × the true one, and predicted the 10 Hz band 3 × worse than least squares).
    The bound is |a| / (2π f_c), ``a`` the median |acceleration| at the channel's
    reversals (``accels``), ``f_c`` the run's cutoff (``meta["state_estimation"]["cutoff"]``;
    0 without one)."""
    fc = ((run.meta.get("state_estimation") or {}).get("cutoff") or {}).get("cutoff_hz")
    if not fc or not math.isfinite(float(fc)) or fc <= 0:
        return [0.0] * len(accels)
    return [float(a) / (2 * math.pi * float(fc)) if math.isfinite(a) else 0.0
            for a in accels]


def _nominal_inertia(tr: Any, joint: str, role: str) -> float:
    """The inertia [kg·m²] the transmission gives an input about its shaft (rotor and what
    turns with it)."""
    s = tr.specs[joint]
    return float(getattr(s, role if role in ("va", "fa") else "motor").inertia)


def _cores() -> int:
    """The cores this process may run on."""
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
