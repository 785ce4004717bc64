"""The candidate library: effect kinds, candidate groups and their evidence."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..._scratch import mapped, pieces
from ...model import PFVARobot
from ...model import effects as fx
from ...model.effects import (
    GravityTilt,
    InertialDelta,
    InputInertia,
    Offset,
    Payload,
    RatioError,
    TorqueGain,
)
from ...model.effects.model_level import GAIN_RANGE
from ..states.preparation import ChannelMap

#: Candidate kinds, in the order they are listed.
KINDS: tuple[str, ...] = (
    "viscous",
    "coulomb",
    "stribeck",
    "position_ripple",
    "input_inertia",
    "coupled_viscous",
    "offset",
    "payload",
    "inertial",
    "gravity_tilt",
    "torque_gain",
    "efficiency",
    "ratio",
)


# --------------------------------------------------------------------------------------------
# candidates
# --------------------------------------------------------------------------------------------


class PackedRegressor:
    """The joint torque regressor on the fitting grid, (N, n, 10 n), without its structural
    zeros (a joint's row is zero for the parameters of the links before it): only the
    (N, nz) entries that can be non-zero are kept (about half on a serial arm).

    Parameters
    ----------
    packed : (N, nz) array
        The entries ``Y[:, rows[k], cols[k]]`` (a file mapping for a spilled run: its pages
        are given back after each read).
    rows, cols : (nz,) int arrays
        Their joint row and parameter column.
    n : int
        Joints.
    """

    def __init__(self, packed: np.ndarray, rows: np.ndarray, cols: np.ndarray, n: int) -> None:
        self.packed = packed
        self.pos = np.full((int(n), 10 * int(n)), -1, dtype=int)
        self.pos[np.asarray(rows, int), np.asarray(cols, int)] = np.arange(len(rows))
        self.shape = (int(packed.shape[0]), int(n), 10 * int(n))

    @property
    def nbytes(self) -> int:
        return int(self.packed.nbytes)

    def rows(self, n: int, sel: np.ndarray, at: slice = slice(None)) -> np.ndarray:
        """``Y[at, n, sel]``, (len(at), len(sel)): the values of the dense regressor at the
        fitting-grid samples ``at`` (a slice, default all)."""
        p = self.pos[int(n), np.asarray(sel, int)]
        a0, a1, _ = at.indices(self.shape[0])
        out = np.zeros((max(a1 - a0, 0), p.size))
        ok = p >= 0
        for r in pieces(self.packed, at):  # in a file (a spilled run's): piece by piece
            out[r.start - a0 : r.stop - a0, ok] = self.packed[r, p[ok]]
        return out

    def support(self) -> np.ndarray:
        """(n, 10 n) bool: the (joint row, parameter) entries not zero at some sample
        (``support()[:, sel].any(axis=1)`` is :meth:`nonzero_rows`)."""
        nz = np.zeros(self.packed.shape[1], dtype=bool)
        for r in pieces(self.packed):
            nz |= np.any(self.packed[r] != 0, axis=0)
        out = np.zeros(self.pos.shape, dtype=bool)
        ok = self.pos >= 0
        out[ok] = nz[self.pos[ok]]
        return out

    def nonzero_rows(self, sel: np.ndarray) -> np.ndarray:
        """(n,) bool: the joints whose row has a non-zero value at the columns ``sel``."""
        out = np.zeros(self.shape[1], dtype=bool)
        for i in range(self.shape[1]):
            p = self.pos[i, np.asarray(sel, int)]
            p = p[p >= 0]
            out[i] = bool(p.size) and any(
                bool(np.any(self.packed[r, p] != 0)) for r in pieces(self.packed)
            )
        return out

    def dense(self) -> np.ndarray:
        """The (N, n, 10 n) regressor."""
        out = np.zeros(self.shape)
        r, c = np.nonzero(self.pos >= 0)
        out[:, r, c] = self.packed[:, self.pos[r, c]]
        return out


@dataclass
class Candidate:
    """One candidate effect: a group of regressor columns and how to turn parameters into an
    effect object.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    joint : str or None
        Joint the effect is scoped to (``None``: all links, for ``inertial``).
    input : str or None
        Role ``va``/``fa``/``motor``, ``"joint"`` (acts at joint level: payload, inertial of
        a link) or ``None`` (both inputs: coupled_viscous; all joints: inertial).
    param_names : list of str
    X : (N, m, k) array
        Columns on the fitting grid, filtered like the torques (channel units); given dense
        or as ``(Xc, channels, m)`` (see :meth:`set_columns`). Stored by
        the channels it touches only (:attr:`channels`, :attr:`Xc`): most candidates act on
        one channel of m, so the library's memory is N × (its parameters on each channel),
        not N × m × p; reading ``X`` builds the dense array. The link-level candidates keep
        theirs as maps of the one joint torque regressor they share (:meth:`set_factored`).
    evidence : str
        Which diagnostic shows this kind of effect.
    contains : set of str
        Keys of candidates nested in this one (parsimony).
    extra : dict
        Structural data (Stribeck velocity, harmonics, frame, base columns ...).
    variant : str
        Distinguishes candidates of one kind at one place (``"full"``: the asymmetric
        coupled_viscous, B_vf and B_fv separately); the key then reads ``kind[variant]@joint``.
    """

    kind: str
    joint: str | None
    input: str | None
    param_names: list[str]
    X: np.ndarray | None
    evidence: str
    contains: set[str] = field(default_factory=set)
    extra: dict[str, Any] = field(default_factory=dict)
    variant: str = ""

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "X":  # stored by the channels it touches (see the class docstring)
            if value is None:
                self.__dict__.pop("_fac", None)
                object.__setattr__(self, "Xc", None)
                object.__setattr__(self, "channels", np.zeros(0, dtype=int))
                object.__setattr__(self, "m", 0)
                return
            if isinstance(value, tuple):  # the compact form (Xc, channels, m)
                self.set_columns(*value)
                return
            X = np.asarray(value, dtype=float)
            if X.ndim != 3:
                raise ValueError(f"candidate columns must be (N, m, k), got shape {X.shape}")
            ch = np.flatnonzero(np.any(X != 0, axis=(0, 2)))
            self.set_columns(X[:, ch, :], ch, X.shape[1])
            return
        object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> Any:  # only for attributes not set: the dense X
        if name == "X":
            Xc = self.Xc
            if Xc is None:
                return None
            out = np.zeros((Xc.shape[0], self.m, Xc.shape[2]))
            out[:, self.channels, :] = Xc
            return out
        if name == "Xc" and "_fac" in self.__dict__:  # factored columns, built on request
            return np.stack([self.block(j) for j in range(self.channels.size)], axis=1)
        raise AttributeError(name)

    def set_factored(
        self,
        source: np.ndarray,
        sel: Any,
        terms: dict[int, list[Any]],
        m: int,
        lin: np.ndarray | None = None,
    ) -> None:
        """Keep the columns as maps of a shared array instead of copies: on each channel ``c``
        of ``terms`` (the channels it touches), ``(Σ_(n, g) source[:, n, sel] g) s @ lin``
        for ``terms[c] = (s, [(n, g), ...])`` (``lin`` (len(sel), k), default the identity).
        The link-level candidates share the joint torque regressor on the fitting grid
        ``source`` (N, n, 10 n) this way: a joint's torque reaches each of its inputs' channels
        with the ratio g and the channel's scale s, so the library holds the regressor once,
        not once per candidate and channel."""
        ch = sorted(int(c) for c in terms)
        if ch and (ch[0] < 0 or ch[-1] >= m):
            raise ValueError(f"channels {ch} must be in 0..{m - 1}")
        object.__setattr__(
            self, "_fac", (source, np.asarray(sel, dtype=int), [terms[c] for c in ch], lin)
        )
        object.__setattr__(self, "channels", np.asarray(ch, dtype=int))
        object.__setattr__(self, "m", int(m))
        self.__dict__.pop("Xc", None)
        self.__dict__.pop("_width", None)

    def block(self, j: int, at: slice = slice(None)) -> np.ndarray:
        """The columns (N, k) on the j-th channel it touches (``channels[j]``), at the
        fitting-grid samples ``at`` (a slice, default all)."""
        fac = self.__dict__.get("_fac")
        if fac is None:
            Xc = self.__dict__["Xc"]
            if not mapped(Xc):
                return Xc[at, j, :]
            a0, a1, _ = at.indices(Xc.shape[0])
            out = np.empty((max(a1 - a0, 0),) + Xc.shape[2:])  # in a file: a copy, in pieces
            for r in pieces(Xc, at):
                out[r.start - a0 : r.stop - a0] = Xc[r, j, :]
            return out
        src, sel, terms, lin = fac
        s, parts = terms[j]
        out = None
        for n, g in parts:  # in the order of the joints, summed before the scale
            b = (src.rows(n, sel, at) if isinstance(src, PackedRegressor) else src[at, n, sel]) * g
            out = b if out is None else out + b
        assert out is not None
        out = out * s
        return out if lin is None else out @ lin

    def set_columns(self, Xc: np.ndarray, channels: Any, m: int) -> None:
        """Set the columns by the channels they touch: ``Xc`` (N, len(channels), k) on the
        channels ``channels`` of m (the other channels are zero)."""
        ch = np.asarray(channels, dtype=int).reshape(-1)
        Xc = np.ascontiguousarray(Xc, dtype=float)
        if Xc.ndim != 3 or Xc.shape[1] != ch.size:
            raise ValueError(f"columns of shape {Xc.shape} for {ch.size} channel(s)")
        if ch.size and (ch.min() < 0 or ch.max() >= m or np.any(np.diff(ch) <= 0)):
            raise ValueError(f"channels {ch.tolist()} must be increasing, in 0..{m - 1}")
        object.__setattr__(self, "Xc", Xc)
        object.__setattr__(self, "channels", ch)
        object.__setattr__(self, "m", int(m))
        self.__dict__.pop("_fac", None)
        self.__dict__.pop("_width", None)

    def light(self, drop: Sequence[str] = ("placed_on", "D_grid", "Y")) -> Candidate:
        """A copy without its columns (their width, channels and m kept) and without the
        sample-length items ``drop`` of its ``extra``: what a caller that solves from the
        Grams needs of a candidate whose columns stay with their run."""
        import copy

        out = copy.copy(self)
        w = self.width
        for k in ("Xc", "_fac"):
            out.__dict__.pop(k, None)
        out.__dict__["_width"] = w
        out.__dict__["extra"] = {k: v for k, v in self.extra.items() if k not in drop}
        return out

    @property
    def width(self) -> int:
        """Number of columns k (0 without columns)."""
        if "_width" in self.__dict__:  # (a light copy)
            return int(self.__dict__["_width"])
        fac = self.__dict__.get("_fac")
        if fac is not None:
            return int(fac[1].size if fac[3] is None else fac[3].shape[1])
        Xc = self.__dict__.get("Xc")
        return 0 if Xc is None else int(Xc.shape[2])

    def __post_init__(self) -> None:
        # one naming of inputs in every output: keys use the public input (``joint`` for a
        # single-input joint, never ``motor``), also in the nested keys given by the library
        self.contains = {
            k[: -len(".motor")] + ".joint" if k.endswith(".motor") else k for k in self.contains
        }

    @property
    def key(self) -> str:
        """``kind@joint.input`` with the public input (unique in a library)."""
        j = self.joint or "all"
        v = f"[{self.variant}]" if self.variant else ""
        inp = self.public_input()
        return f"{self.kind}{v}@{j}" + (f".{inp}" if inp else "")

    @property
    def structural(self) -> bool:
        """True for candidates that change the model structure (ratio)."""
        return self.kind == "ratio"

    def public_input(self) -> str | None:
        """Input as reported: ``va``, ``fa``, ``joint`` or ``None``."""
        return "joint" if self.input == "motor" else self.input

    def to_effects(self, theta: np.ndarray) -> list[Any]:
        """Effect objects for fitted parameters (physically clipped where the classes demand
        it; clipping is recorded in ``extra["clipped"]``)."""
        k, j, r, th = self.kind, self.joint, self.input, np.asarray(theta, float)
        clipped: list[str] = []

        def nn(name: str, v: float) -> float:
            if v < 0:
                clipped.append(f"{name}={v:.4g}")
                return 0.0
            return float(v)

        out: list[Any]
        if k == "viscous":
            out = [fx.Viscous(j, r, nn("b", th[0]))]
        elif k == "offset":
            out = [Offset(j, r, float(th[0]))]
        elif k == "coulomb":
            fp, fn = float(th[0]), float(th[1])
            tr_ = float(self.extra.get("transition", 0.0))  # (the switch the fit had)
            ps = float(self.extra.get("presliding", 0.0))
            if fp >= 0 and fn >= 0:
                out = [fx.Coulomb(j, r, fp, fn, transition=tr_, presliding=ps)]
            else:
                mean, c = 0.5 * (fp + fn), 0.5 * (fp - fn)
                out = [fx.Coulomb(j, r, nn("fc", mean), transition=tr_, presliding=ps),
                       Offset(j, r, c)]
        elif k == "stribeck":
            fcp, fcn, fsp, fsn, bp, bn = (float(x) for x in th)
            vs = float(self.extra["vs"])
            out = [
                fx.Stribeck(
                    j,
                    r,
                    fs_pos=nn("fs_pos", fsp),
                    fc_pos=nn("fc_pos", fcp),
                    vs_pos=vs,
                    b=nn("b", bp),
                    fs_neg=nn("fs_neg", fsn),
                    fc_neg=nn("fc_neg", fcn),
                    vs_neg=vs,
                    delta=float(self.extra["delta"]),
                    transition=float(self.extra.get("transition", 0.0)),
                    b_neg=nn("b_neg", bn),
                )
            ]
        elif k == "position_ripple":
            h = tuple(self.extra["harmonics"])
            out = [fx.PositionRipple(j, r, h, tuple(th[: len(h)]), tuple(th[len(h) :]))]
        elif k == "coupled_viscous" and len(th) == 4:
            B = np.array([[th[0], th[1]], [th[2], th[3]]])
            S = 0.5 * (B + B.T)
            w, V = np.linalg.eigh(S)
            if w.min() < 0:
                clipped.append(f"eigenvalue of the symmetric part={w.min():.4g}")
                B = B - S + (V * np.clip(w, 0, None)) @ V.T
            out = [fx.CoupledViscous.from_matrix(j, B, symmetric=False)]
        elif k == "coupled_viscous":
            B = np.array([[th[0], th[1]], [th[1], th[2]]])
            w, V = np.linalg.eigh(B)
            if w.min() < 0:
                clipped.append(f"eigenvalue={w.min():.4g}")
                B = (V * np.clip(w, 0, None)) @ V.T
            out = [fx.CoupledViscous.from_matrix(j, B)]
        elif k == "efficiency":
            ef = 1.0 / (1.0 + th[0]) if th[0] > -1 else 1.0
            eb = 1.0 + th[1]
            if not 0 < ef <= 1:
                clipped.append(f"eta_forward={ef:.4g}")
                ef = min(max(ef, 1e-3), 1.0)
            if not 0 < eb <= 1:
                clipped.append(f"eta_backdrive={eb:.4g}")
                eb = min(max(eb, 1e-3), 1.0)
            out = [fx.Efficiency(j, r, ef, eb,
                                 transition=float(self.extra.get("transition", 0.0)))]
        elif k == "payload" and self.extra.get("full"):
            full = np.zeros(10)
            full[self.extra["sel"]] = th
            out = [InertialDelta(j or "", tuple(float(x) for x in self.extra["P"] @ full))]
        elif k == "payload":
            m_ = float(th[0])
            com = tuple(float(x) for x in (th[1:4] / m_ if m_ != 0 else np.zeros(3)))
            out = [Payload(self.extra["frame"], m_, j or "", com=com)]
        elif k == "inertial":
            # the fitted change as given: made physically consistent with the other link
            # changes by the fitted model's export (:func:`~.selection.results._consistent_links`)
            full = np.zeros(self.extra["n_full"])
            full[self.extra["full_index"]] = th
            names = self.extra["link_joints"]
            out = [
                InertialDelta(names[i], tuple(full[10 * i : 10 * i + 10]))
                for i in range(len(names))
                if np.any(full[10 * i : 10 * i + 10])
            ]
        elif k == "ratio":
            out = [RatioError(j, r, float(th[0]))]
        elif k == "input_inertia":
            d, nom = float(th[0]), float(self.extra.get("nominal", 0.0))
            if nom + d < 0:
                clipped.append(f"inertia={nom + d:.4g}")
                d = -nom
            out = [InputInertia(j or "", r or "", d)]
        elif k == "torque_gain":
            lo, hi = GAIN_RANGE
            out = [TorqueGain(j or "", r or "", float(min(max(1.0 + th[0], lo), hi)))]
        elif k == "gravity_tilt":
            out = [GravityTilt(tuple(float(x) for x in th[:2] @ self.extra["axes"]))]
        else:  # pragma: no cover
            raise ValueError(k)
        if clipped:
            self.extra["clipped"] = clipped
        return out

    def physical_params(self, theta: np.ndarray, sd: np.ndarray) -> dict[str, Any]:
        """Parameters as reported: {name: {"value", "std"}} (efficiencies as η, Stribeck with
        its velocity)."""
        out: dict[str, Any] = {}
        for n, v, s in zip(self.param_names, theta, sd):
            out[n] = {"value": float(v), "std": None if not np.isfinite(s) else float(s)}
        if self.kind == "efficiency":
            a, b = float(theta[0]), float(theta[1])
            ok = 1.0 + a != 0  # a = -1: a zero transmitted torque (no finite η_forward)
            out = {
                "eta_forward": {
                    "value": 1.0 / (1.0 + a) if ok else math.inf,
                    "std": _finite(sd[0] / (1.0 + a) ** 2) if ok else None,
                },
                "eta_backdrive": {"value": 1.0 + b, "std": _finite(sd[1])},
            }
        if self.kind == "stribeck":
            out["vs"] = {"value": float(self.extra["vs"]), "std": self.extra.get("vs_std")}
        if self.kind == "payload":
            m_ = float(theta[0])
            for i, ax in enumerate("xyz"):
                c = float(theta[1 + i] / m_) if m_ != 0 else 0.0
                s_ = (
                    math.hypot(float(sd[1 + i]), c * float(sd[0])) / abs(m_)
                    if m_ != 0 and np.isfinite(sd[1 + i]) and np.isfinite(sd[0])
                    else None
                )
                out[f"com_{ax}"] = {"value": c, "std": s_}
            if self.extra.get("full") and len(theta) == 10 and m_ != 0:
                # inertia about the centre of mass, in the frame's axes
                Ixx, Ixy, Iyy, Ixz, Iyz, Izz = (float(x) for x in theta[4:])
                c = np.asarray(theta[1:4], float) / m_
                Ic = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]]) - m_ * (
                    float(c @ c) * np.eye(3) - np.outer(c, c)
                )
                for nm, (a, b) in zip(
                    ("Icxx", "Icxy", "Icyy", "Icxz", "Icyz", "Iczz"),
                    ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)),
                ):
                    out[nm] = {"value": float(Ic[a, b]), "std": None}
        if self.kind == "ratio":
            out["factor"] = {"value": float(theta[0]), "std": self.extra.get("std")}
        if self.kind == "torque_gain":
            out = {"gain": {"value": 1.0 + float(theta[0]), "std": _finite(sd[0])}}
        if self.kind == "gravity_tilt":
            a = float(math.hypot(float(theta[0]), float(theta[1])))
            s_ = (math.hypot(float(theta[0] * sd[0]), float(theta[1] * sd[1])) / a
                  if a > 0 and np.all(np.isfinite(sd[:2])) else None)
            out["angle_deg"] = {"value": math.degrees(a),
                                "std": None if s_ is None else math.degrees(s_)}
        return out


def _frame_inertia_map(placement: Any) -> np.ndarray:
    """(10, 10) linear map of dynamic parameters at a frame (its axes, its origin) to those
    at its parent joint, ``placement`` the frame in the joint (``jMf.act`` on inertias, which
    is linear in the parameters: solved exactly on random inertias)."""
    rng = np.random.default_rng(7)
    basis = []
    for _ in range(14):
        L = rng.normal(size=(3, 3))
        basis.append(
            pin.Inertia(float(rng.uniform(0.5, 2.0)), rng.normal(size=3), L @ L.T + np.eye(3))
        )
    Pi = np.array([b.toDynamicParameters() for b in basis]).T
    F = np.array([placement.act(b).toDynamicParameters() for b in basis]).T
    return F @ np.linalg.pinv(Pi)


def _identifiable(A: np.ndarray, tol: float = 1e-6) -> list[int]:
    """Columns of A, in order, that each add a direction the earlier ones do not span."""
    nrm = np.linalg.norm(A, axis=0)
    scale = float(nrm.max()) if nrm.size else 0.0
    keep: list[int] = []
    Q = np.zeros((A.shape[0], 0))
    for i in range(A.shape[1]):
        if nrm[i] <= tol * max(scale, 1e-300):
            continue
        a = A[:, i] / nrm[i]
        r = a - Q @ (Q.T @ a)
        if np.linalg.norm(r) > tol**0.5:
            keep.append(i)
            Q = np.column_stack([Q, r / np.linalg.norm(r)])
    return keep


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


_EVIDENCE = {
    "viscous": "residual correlates with the input's velocity",
    "coulomb": "residual correlates with sign(dφ), sign-dependent",
    "stribeck": "residual concentrated at low velocity, sign-dependent",
    "position_ripple": "spatial spectrum of the residual against shaft angle",
    "input_inertia": "residual correlates with the input's acceleration",
    "coupled_viscous": "residual correlates with the other input's velocity",
    "offset": "residual has a non-zero mean",
    "payload": "residual correlates with gravity and acceleration of the links",
    "inertial": "residual correlates with accelerations and configuration",
    "gravity_tilt": "residual correlates with the gravity torques of a tilted base",
    "torque_gain": "residual proportional to the transmitted torque, either power flow",
    "efficiency": "residual proportional to transmitted torque, depends on power flow",
    "ratio": "output-encoder angle differs from G φ (kinematic residual)",
}


def channel_map(robot: PFVARobot) -> ChannelMap:
    """Shortcut for :meth:`pfva_dyn.diagnose.ChannelMap.from_robot`."""
    return ChannelMap.from_robot(robot)
