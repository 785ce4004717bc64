"""Actuator catalog: what a PFVA of a given RSF and design torque is made of.

Given ρ and a joint's design torque τ_D, the catalog gives each input's design torque, its
forward and backdriving efficiencies, its prime-mover inertia, and the gear-train inertia.

The default catalog (:func:`default_catalog`), and every choice in it
------------------------------------------------------------------------
* **Input design torques** are the lossless static split of the joint's design torque,
  τ_v = g_v τ_D and τ_f = g_f τ_D (Table D.3: 150 N·m at ρ = 255.4 gives 0.585/149.415).
* **Efficiencies** are curves over ρ, piecewise linear in log ρ through these points:

  - the Andantex SR points of Table 5.1: ρ = 3.7, 17.61, 24.27, 37, 66.85 with VA forward
    95, 76, 69, 60, 45 % and VA backdriving 94, 73, 55, 33, 22 %; the FA 98 % both ways;
  - the Table D.3 points of the three design cases (``urdf/planar3r_case{1,2,3}.toml``):
    ρ = 1, 24.3, 255.4 with VA 0.995, 0.69, 0.225 and FA 0.983, 0.988, 0.997, used for both
    directions as the dissertation does.

  The two sources disagree next to each other: Table D.3's 0.69 at ρ = 24.3 is Table 5.1's
  *forward* efficiency at 24.27, and the dissertation uses it for backdriving too. The
  default catalog keeps both as printed, so the VA backdriving curve rises from 0.55 at
  24.27 to 0.69 at 24.3 (and the FA from 0.98 to 0.988). :func:`andantex_catalog` holds
  Table 5.1 alone (smooth, ρ ∈ [3.7, 66.85]).
* **Prime-mover inertia** is a curve over the input design torque, piecewise linear in
  log-log through the legible Table D.3 points (the eleven distinct (torque, inertia) pairs
  of the three cases, with the VA exponents chosen in :mod:`pfva_dyn.model.arm3r`): from
  1.261e-6 kg·m² at 0.156 N·m to 0.0641 kg·m² at 149.4 N·m. VA and FA motors share the
  curve (the 20 N·m and 75 N·m motors of Table D.3 are the same on both inputs).
* **Gear-train inertia** 0.0146 kg·m², reflected as 0.0146·g gᵀ (Appendix D).
* No friction data: catalog actuators have none (the efficiencies carry the losses).

Hence a 3R grid over ρ ∈ {1, 24.3, 255.4} lies inside the catalog and reproduces the three
design cases exactly (their torques are knots of the inertia curve, their ρ knots of the
efficiency curves). Outside a curve's range the catalog refuses unless ``extrapolate=True``
(then the end segments are extended, in the same log scales).

Your own catalog
----------------
:meth:`Catalog.from_file` reads a tidy table, CSV or TOML, one point per row::

    quantity,x,value,source
    va_efficiency,3.7,0.95,Table 5.1
    va_backdrive_efficiency,3.7,0.94,Table 5.1
    fa_efficiency,3.7,0.98,
    fa_backdrive_efficiency,3.7,0.98,
    prime_mover_inertia,0.156,1.261e-06,Table D.3
    gear_inertia,,0.0146,Appendix D

(x is ρ for the efficiencies and the input design torque [N·m] for the inertia). TOML:
``gear_inertia = 0.0146`` and ``[[point]]`` tables with the same keys. Missing backdriving
curves default to the forward ones. :meth:`Catalog.save` writes either form.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..model import PFVA, InputSpec, arm3r, rsf_ratios

__all__ = [
    "CatalogError",
    "Curve",
    "Catalog",
    "ActuatorData",
    "QUANTITIES",
    "default_catalog",
    "andantex_catalog",
    "input_design_torques",
]

# quantity → (x name, x unit, value unit, log x, log y)
QUANTITIES: dict[str, tuple[str, str, str, bool, bool]] = {
    "va_efficiency": ("rsf", "-", "-", True, False),
    "va_backdrive_efficiency": ("rsf", "-", "-", True, False),
    "fa_efficiency": ("rsf", "-", "-", True, False),
    "fa_backdrive_efficiency": ("rsf", "-", "-", True, False),
    "prime_mover_inertia": ("design torque", "N m", "kg m^2", True, True),
}

# Table 5.1 (Andantex SR): rho, VA forward, VA backdriving.
TABLE_5_1 = ((66.85, 0.45, 0.22), (37.0, 0.60, 0.33), (24.27, 0.69, 0.55),
             (17.61, 0.76, 0.73), (3.7, 0.95, 0.94))
FA_EFFICIENCY_5_1 = 0.98


class CatalogError(ValueError):
    """A catalog, or a query outside it: names the quantity, the value and the range."""


def input_design_torques(rsf: np.ndarray, joint_torque: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Design torques of the VA and FA, τ_v = |g_v| τ_D and τ_f = |g_f| τ_D [N·m].

    ``rsf`` and ``joint_torque`` broadcast; the same arithmetic builds the catalog's
    Table D.3 knots, so a design-case query hits them exactly.
    """
    gv, gf = rsf_ratios(rsf)
    tau = np.asarray(joint_torque, dtype=float)
    return np.abs(gv) * tau, np.abs(gf) * tau


@dataclass(frozen=True)
class Curve:
    """One catalog quantity as a function of one variable, interpolated piecewise linearly
    (in log x and/or log y as :data:`QUANTITIES` says).

    Attributes
    ----------
    quantity : key of :data:`QUANTITIES`
    x, y : (k,) strictly increasing knots and their values
    sources : (k,) where each point comes from
    """

    quantity: str
    x: np.ndarray
    y: np.ndarray
    sources: tuple[str, ...] = ()

    @property
    def range(self) -> tuple[float, float]:
        """(min, max) of the knots."""
        return float(self.x[0]), float(self.x[-1])

    def __call__(self, x: np.ndarray, *, extrapolate: bool = False) -> np.ndarray:
        """Values at ``x`` (any shape). Knots return their stored value exactly."""
        _, _, _, lx, ly = QUANTITIES[self.quantity]
        x = np.asarray(x, dtype=float)
        if not extrapolate:
            lo, hi = self.range
            bad = (x < lo) | (x > hi) | ~np.isfinite(x)
            if np.any(bad):
                v = float(x[bad].flat[0])
                raise CatalogError(f"{self.quantity}: {QUANTITIES[self.quantity][0]} = {v:g} "
                                   f"is outside the catalog's range [{lo:g}, {hi:g}]; "
                                   "expected a value inside it, or allow extrapolation")
        if np.any(x <= 0) and lx:
            raise CatalogError(f"{self.quantity}: {QUANTITIES[self.quantity][0]} = "
                               f"{float(x[x <= 0].flat[0]):g} must be > 0")
        xs, ys = (np.log(self.x), np.log(x)) if lx else (self.x, x)
        fy = np.log(self.y) if ly else self.y
        if len(self.x) == 1:
            out = np.full(x.shape, self.y[0])
        else:
            out = np.interp(ys, xs, fy)
            if extrapolate:
                lo_s = (fy[1] - fy[0]) / (xs[1] - xs[0])
                hi_s = (fy[-1] - fy[-2]) / (xs[-1] - xs[-2])
                out = np.where(ys < xs[0], fy[0] + lo_s * (ys - xs[0]), out)
                out = np.where(ys > xs[-1], fy[-1] + hi_s * (ys - xs[-1]), out)
            if ly:
                out = np.exp(out)
        # exact knot values (exp(log(y)) may differ by an ulp)
        k = np.searchsorted(self.x, x)
        kc = np.clip(k, 0, len(self.x) - 1)
        hit = self.x[kc] == x
        return np.where(hit, self.y[kc], out)


@dataclass
class ActuatorData:
    """Catalog actuators for an array of (ρ, joint design torque) pairs, all arrays of one
    shape.

    Attributes
    ----------
    rsf, joint_torque : the query [-], [N·m]
    torque_va, torque_fa : input design torques [N·m]
    eta_va, eta_va_back, eta_fa, eta_fa_back : efficiencies [-]
    inertia_va, inertia_fa : prime-mover inertias [kg·m²]
    gear_inertia : float, gear-train inertia reflected as I_g g gᵀ [kg·m²]
    """

    rsf: np.ndarray
    joint_torque: np.ndarray
    torque_va: np.ndarray
    torque_fa: np.ndarray
    eta_va: np.ndarray
    eta_va_back: np.ndarray
    eta_fa: np.ndarray
    eta_fa_back: np.ndarray
    inertia_va: np.ndarray
    inertia_fa: np.ndarray
    gear_inertia: float


@dataclass
class Catalog:
    """Efficiency and inertia curves of a PFVA product range (see the module docstring).

    Parameters
    ----------
    curves : mapping quantity → Curve
        ``va_efficiency``, ``fa_efficiency`` and ``prime_mover_inertia`` are required; the
        backdriving curves default to the forward ones.
    gear_inertia : float
        Gear-train inertia I_g [kg·m²] reflected as I_g g gᵀ.
    name : str
    """

    curves: dict[str, Curve]
    gear_inertia: float = arm3r.GEAR_TRAIN_INERTIA
    name: str = "catalog"
    path: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for q in ("va_efficiency", "fa_efficiency", "prime_mover_inertia"):
            if q not in self.curves:
                raise CatalogError(f"catalog {self.name!r} has no {q!r} points; expected at "
                                   f"least one point for each of va_efficiency, fa_efficiency, "
                                   "prime_mover_inertia")
        for q, fwd in (("va_backdrive_efficiency", "va_efficiency"),
                       ("fa_backdrive_efficiency", "fa_efficiency")):
            if q not in self.curves:
                c = self.curves[fwd]
                self.curves[q] = Curve(q, c.x, c.y, c.sources)
        for q, c in self.curves.items():
            if q.endswith("efficiency") and (np.any(c.y <= 0) or np.any(c.y > 1)):
                bad = float(c.y[(c.y <= 0) | (c.y > 1)][0])
                raise CatalogError(f"catalog {self.name!r}: {q} = {bad!r} must lie in (0, 1]")
            if q == "prime_mover_inertia" and np.any(c.y <= 0):
                raise CatalogError(f"catalog {self.name!r}: prime_mover_inertia = "
                                   f"{float(c.y[c.y <= 0][0])!r} must be > 0 kg m^2")
        if not (math.isfinite(self.gear_inertia) and self.gear_inertia >= 0):
            raise CatalogError(f"catalog {self.name!r}: gear_inertia = {self.gear_inertia!r} "
                               "must be a finite number >= 0")

    # ---------------------------------------------------------------- ranges
    @property
    def rsf_range(self) -> tuple[float, float]:
        """The ρ range every efficiency curve covers."""
        cs = [self.curves[q] for q in QUANTITIES if q.endswith("efficiency")]
        return max(c.range[0] for c in cs), min(c.range[1] for c in cs)

    @property
    def torque_range(self) -> tuple[float, float]:
        """The input design-torque range of the inertia curve [N·m]."""
        return self.curves["prime_mover_inertia"].range

    def check(self, rsf: np.ndarray, joint_torque: np.ndarray | None, *,
              joints: Sequence[str], extrapolate: bool = False) -> None:
        """Raise :class:`CatalogError` naming the joint, the value and the range if a
        design (``rsf`` (..., k)) or its input design torques leave the catalog
        (``joint_torque=None`` checks ρ only)."""
        if extrapolate:
            r = np.asarray(rsf, dtype=float)
            if np.any(r <= 0):
                j = int(np.argwhere(r <= 0)[0][-1])
                raise CatalogError(f"joint {joints[j]!r}: rsf = {float(r[r <= 0].flat[0]):g}; "
                                   "the catalog's curves are over rho > 0 (log scale)")
            return
        r = np.atleast_2d(np.asarray(rsf, dtype=float))
        lo, hi = self.rsf_range
        bad = (r < lo * (1 - 1e-12)) | (r > hi * (1 + 1e-12))
        if np.any(bad):
            d, j = np.argwhere(bad)[0]
            raise CatalogError(
                f"joint {joints[j]!r}: rsf = {r[d, j]:g} is outside the catalog {self.name!r} "
                f"range [{lo:g}, {hi:g}]; expected values inside it, or allow extrapolation "
                "(--extrapolate, extrapolate=True)")
        if joint_torque is None:
            return
        tv, tf = input_design_torques(r, np.asarray(joint_torque, dtype=float))
        lo, hi = self.torque_range
        for role, t in (("VA", tv), ("FA", tf)):
            bad = (t < lo * (1 - 1e-12)) | (t > hi * (1 + 1e-12))
            if np.any(bad):
                d, j = np.argwhere(bad)[0]
                tj = np.broadcast_to(joint_torque, r.shape)[d, j]
                raise CatalogError(
                    f"joint {joints[j]!r}: the {role} design torque {t[d, j]:.4g} N m (rsf = "
                    f"{r[d, j]:g}, joint design torque {tj:g} N m) is outside the catalog "
                    f"{self.name!r} prime-mover range "
                    f"[{lo:g}, {hi:g}] N m; expected a torque inside it, or allow extrapolation "
                    "(--extrapolate, extrapolate=True), or give other --design-torque values")

    # ---------------------------------------------------------------- queries
    def actuators(self, rsf: np.ndarray, joint_torque: np.ndarray, *,
                  extrapolate: bool = False) -> ActuatorData:
        """Catalog data for each (ρ, joint design torque) pair (arrays broadcast)."""
        r = np.asarray(rsf, dtype=float)
        tD = np.broadcast_to(np.asarray(joint_torque, dtype=float), r.shape)
        tv, tf = input_design_torques(r, tD)
        c = self.curves
        ex = extrapolate
        eta = {q: np.clip(c[q](np.abs(r), extrapolate=ex), 1e-3, 1.0)
               for q in QUANTITIES if q.endswith("efficiency")}
        return ActuatorData(
            rsf=r, joint_torque=tD, torque_va=tv, torque_fa=tf,
            eta_va=eta["va_efficiency"], eta_va_back=eta["va_backdrive_efficiency"],
            eta_fa=eta["fa_efficiency"], eta_fa_back=eta["fa_backdrive_efficiency"],
            inertia_va=c["prime_mover_inertia"](tv, extrapolate=ex),
            inertia_fa=c["prime_mover_inertia"](tf, extrapolate=ex),
            gear_inertia=float(self.gear_inertia))

    def pfva(self, rsf: float, joint_torque: float, *, extrapolate: bool = False) -> PFVA:
        """The catalog PFVA spec of one joint (for transmissions, cross-checks, export)."""
        a = self.actuators(np.array(float(rsf)), np.array(float(joint_torque)),
                           extrapolate=extrapolate)
        return PFVA(rsf=float(rsf),
                    va=InputSpec(inertia=float(a.inertia_va), efficiency=float(a.eta_va),
                                 backdrive_efficiency=float(a.eta_va_back)),
                    fa=InputSpec(inertia=float(a.inertia_fa), efficiency=float(a.eta_fa),
                                 backdrive_efficiency=float(a.eta_fa_back)),
                    gear_inertia=float(a.gear_inertia))

    # ---------------------------------------------------------------- files
    def points(self) -> list[dict[str, object]]:
        """The catalog as tidy rows (quantity, x, value, source)."""
        rows: list[dict[str, object]] = []
        for q, c in self.curves.items():
            src = c.sources or ("",) * len(c.x)
            rows += [{"quantity": q, "x": float(x), "value": float(y), "source": s}
                     for x, y, s in zip(c.x, c.y, src)]
        rows.append({"quantity": "gear_inertia", "x": None, "value": float(self.gear_inertia),
                     "source": ""})
        return rows

    def fingerprint(self) -> list[list[object]]:
        """A JSON-friendly exact description (study manifests and summaries); the inverse
        is :meth:`from_fingerprint`."""
        return [[r["quantity"], r["x"], r["value"]] for r in self.points()]

    @classmethod
    def from_fingerprint(cls, rows: Sequence[Sequence[object]], name: str = "catalog"
                         ) -> Catalog:
        """The catalog of :meth:`fingerprint` rows ``[quantity, x, value]``."""
        pts: dict[str, list[tuple[float, float, str]]] = {}
        gear = arm3r.GEAR_TRAIN_INERTIA
        for q, x, v in rows:
            if q == "gear_inertia":
                gear = float(v)  # type: ignore[arg-type]
            else:
                pts.setdefault(str(q), []).append((float(x), float(v), ""))  # type: ignore
        return _from_points(pts, name=name, gear_inertia=gear)

    def save(self, path: str | Path) -> Path:
        """Write the catalog as CSV (``.csv``) or TOML (``.toml``), atomically."""
        path = Path(path)
        rows = self.points()
        if path.suffix.lower() == ".csv":
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(["quantity", "x", "value", "source"])
            for r in rows:
                w.writerow([r["quantity"], "" if r["x"] is None else repr(r["x"]),
                            repr(r["value"]), r["source"]])
            text = buf.getvalue()
        elif path.suffix.lower() == ".toml":
            lines = [f"# pfva-dyn actuator catalog {self.name!r}",
                     f"gear_inertia = {self.gear_inertia!r}", ""]
            for r in rows:
                if r["quantity"] == "gear_inertia":
                    continue
                lines += ["[[point]]", f'quantity = "{r["quantity"]}"', f"x = {r['x']!r}",
                          f"value = {r['value']!r}", f'source = "{r["source"]}"', ""]
            text = "\n".join(lines)
        else:
            raise CatalogError(f"catalog file {str(path)!r}: suffix {path.suffix!r}; expected "
                               "'.csv' or '.toml'")
        return atomic_write(path, text)

    @classmethod
    def from_file(cls, path: str | Path) -> Catalog:
        """Read a catalog table (CSV or TOML, see the module docstring)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"catalog file {str(path)!r} not found")
        suffix = path.suffix.lower()
        rows: list[dict[str, object]] = []
        gear = None
        if suffix == ".csv":
            with path.open(newline="") as f:
                rd = csv.DictReader(f)
                need = {"quantity", "x", "value"}
                if rd.fieldnames is None or not need <= set(rd.fieldnames):
                    raise CatalogError(f"catalog {str(path)!r}: header {rd.fieldnames}; "
                                       f"expected columns {sorted(need)} (and optional source)")
                for k, r in enumerate(rd, start=2):
                    rows.append({"line": k, **r})
        elif suffix == ".toml":
            try:
                import tomllib
            except ImportError:  # Python < 3.11
                import tomli as tomllib

            try:
                doc = tomllib.loads(path.read_text())
            except tomllib.TOMLDecodeError as e:
                raise CatalogError(f"catalog {str(path)!r}: {e}") from None
            unknown = set(doc) - {"gear_inertia", "point", "name"}
            if unknown:
                raise CatalogError(f"catalog {str(path)!r}: unknown key(s) {sorted(unknown)}; "
                                   "expected gear_inertia, name and [[point]] tables")
            gear = doc.get("gear_inertia")
            for k, r in enumerate(doc.get("point", []), start=1):
                rows.append({"line": f"point {k}", **r})
        else:
            raise CatalogError(f"catalog file {str(path)!r}: suffix {path.suffix!r}; expected "
                               "'.csv' or '.toml'")
        pts: dict[str, list[tuple[float, float, str]]] = {}
        for r in rows:
            q = str(r.get("quantity", "")).strip()
            where = f"catalog {str(path)!r} {r['line']}"
            try:
                v = float(r.get("value"))  # type: ignore[arg-type]
            except (TypeError, ValueError):
                raise CatalogError(f"{where}: value = {r.get('value')!r} is not a number") \
                    from None
            if q == "gear_inertia":
                gear = v
                continue
            if q not in QUANTITIES:
                raise CatalogError(f"{where}: quantity = {q!r}; expected one of "
                                   f"{sorted(QUANTITIES) + ['gear_inertia']}")
            try:
                x = float(r.get("x"))  # type: ignore[arg-type]
            except (TypeError, ValueError):
                raise CatalogError(f"{where}: x = {r.get('x')!r} is not a number") from None
            if not (math.isfinite(x) and math.isfinite(v)):
                raise CatalogError(f"{where}: x = {x!r}, value = {v!r} must be finite")
            pts.setdefault(q, []).append((x, v, str(r.get("source") or "")))
        cat = _from_points(pts, name=path.stem,
                           gear_inertia=arm3r.GEAR_TRAIN_INERTIA if gear is None else float(gear))
        cat.path = str(path)
        return cat


def _from_points(pts: Mapping[str, Sequence[tuple[float, float, str]]], *, name: str,
                 gear_inertia: float) -> Catalog:
    curves = {}
    for q, ps in pts.items():
        by_x: dict[float, tuple[float, str]] = {}
        for x, y, s in ps:
            if x in by_x and by_x[x][0] != y:
                raise CatalogError(f"catalog {name!r}: {q} has two values at x = {x!r} "
                                   f"({by_x[x][0]!r} and {y!r}); expected one")
            by_x.setdefault(x, (y, s))
        xs = np.array(sorted(by_x))
        curves[q] = Curve(q, xs, np.array([by_x[x][0] for x in xs]),
                          tuple(by_x[x][1] for x in xs))
    return Catalog(curves, gear_inertia=gear_inertia, name=name)


def _table_d3_points() -> dict[str, list[tuple[float, float, str]]]:
    pts: dict[str, list[tuple[float, float, str]]] = {}
    for case, rsf in arm3r.CASE_RSF.items():
        for j, r in enumerate(rsf):
            src = f"Table D.3 case {case} J{j + 1}"
            ev, ef = arm3r.EFFICIENCY_BY_RSF[r]
            for q, v in (("va_efficiency", ev), ("va_backdrive_efficiency", ev),
                         ("fa_efficiency", ef), ("fa_backdrive_efficiency", ef)):
                pts.setdefault(q, []).append((float(r), v, src))
            tv, tf = input_design_torques(np.array(r), np.array(arm3r.DESIGN_TORQUES[j]))
            iv, i_f = arm3r.PRIME_MOVERS[case][j]
            pts.setdefault("prime_mover_inertia", []).extend(
                [(float(tv), iv, src + " VA"), (float(tf), i_f, src + " FA")])
    return pts


def _table_5_1_points() -> dict[str, list[tuple[float, float, str]]]:
    pts: dict[str, list[tuple[float, float, str]]] = {}
    for r, fwd, back in TABLE_5_1:
        src = "Table 5.1 (Andantex SR)"
        for q, v in (("va_efficiency", fwd), ("va_backdrive_efficiency", back),
                     ("fa_efficiency", FA_EFFICIENCY_5_1),
                     ("fa_backdrive_efficiency", FA_EFFICIENCY_5_1)):
            pts.setdefault(q, []).append((r, v, src))
    return pts


def default_catalog() -> Catalog:
    """Table 5.1 efficiencies plus the Table D.3 design cases (module docstring)."""
    pts = _table_5_1_points()
    d3 = _table_d3_points()
    for q, ps in d3.items():
        pts.setdefault(q, []).extend(ps)
    return _from_points(pts, name="default", gear_inertia=arm3r.GEAR_TRAIN_INERTIA)


def andantex_catalog() -> Catalog:
    """Table 5.1 efficiencies alone (ρ ∈ [3.7, 66.85]) with the Table D.3 inertia curve."""
    pts = _table_5_1_points()
    pts["prime_mover_inertia"] = _table_d3_points()["prime_mover_inertia"]
    return _from_points(pts, name="andantex", gear_inertia=arm3r.GEAR_TRAIN_INERTIA)
