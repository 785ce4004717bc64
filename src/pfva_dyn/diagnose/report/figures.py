"""The figures of a diagnosis report (matplotlib, high-DPI PNG).

Every figure uses the same colours: the baseline model in grey, the final model in blue, the
held-out part of the run shaded orange. Every axis is labelled with its unit (N·m, or N for a
prismatic joint's channel; rad or m). Small multiples show one panel per channel with the
baseline and the final residual together. A diagnostic that cannot be computed on a channel
(the spatial spectrum of a shaft that turned less than one revolution, or of a linear joint)
is left out of the figure and said in a sentence (:attr:`Figure.notes`); a figure with no
computable panel is not drawn at all. Each drawn figure records how many of its panels hold
data (:attr:`Figure.data_panels`), so an empty axes grid is detectable in the report.

Drawing is most of the report's time, so the small multiples are laid out with fixed
margins in inches (constrained layout measures every label first, which costs more than the
drawing), titles are placed without the automatic search above the ticks, and linear axes
carry at most five ticks.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ._raster import png_of, pyplot, side_by_side
from .words import ChannelUnits, channel_units, compact, num, rung_label, unit_groups

__all__ = ["Figure", "figures", "BASELINE", "FINAL", "HELD_OUT", "DPI", "CSS_PX_PER_IN"]

#: Colours shared by every figure.
BASELINE = "#8a8a8a"
FINAL = "#1f5fbf"
HELD_OUT = "#f0a030"
REFERENCE = "#c0392b"
#: PNG resolution [dots per inch] and the CSS size it is shown at [px per inch].
DPI = 144
CSS_PX_PER_IN = 96

_REF = "ref"  # gid of reference artists (bounds, split lines): not data


@dataclass
class Figure:
    """One figure of the report.

    Attributes
    ----------
    id : str
        Stable identifier (HTML ``id`` and ``alt``): ``ladder``, ``channels``,
        ``residual_time``, ``residual_velocity``, ``residual_angle``, ``spatial_spectrum``,
        ``residual_acceleration``, ``autocorrelation``, ``cross_correlation``.
    title, caption : str
        Heading and how to read it.
    png : str or None
        Base64 PNG (``DPI`` dots per inch); None when the diagnostic could not be computed on
        any channel (then :attr:`notes` says why).
    width_px, height_px : int
        CSS size to show it at.
    panels, data_panels : int
        Axes drawn and axes holding data (lines, points, bars or an image beyond the
        reference lines); equal for every figure the report draws.
    channels : list of str
        Channels shown.
    notes : list of str
        Sentences for what could not be drawn.
    axis_labels : list of [xlabel, ylabel]
        Per panel, with units in brackets.
    """

    id: str
    title: str
    caption: str
    png: str | None
    width_px: int
    height_px: int
    panels: int
    data_panels: int
    channels: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    axis_labels: list[list[str]] = field(default_factory=list)

    def record(self) -> dict[str, Any]:
        """The figure without its image (for the JSON figure list)."""
        d = asdict(self)
        d.pop("png")
        return d


def _has_data(ax: Any) -> bool:
    for ln in ax.lines:
        if (
            ln.get_gid() != _REF
            and np.size(ln.get_xdata()) > 0
            and np.any(np.isfinite(np.asarray(ln.get_ydata(), float)))
        ):
            return True
    for c in ax.collections:
        if c.get_gid() != _REF and len(c.get_offsets()) > 0:
            return True
    for p in ax.patches:
        if p.get_gid() != _REF and getattr(p, "get_height", lambda: 0)() != 0:
            return True
    return bool(ax.images)


def _scale_y(ax: Any) -> None:
    """Very small or large linear values: the power of ten goes into the unit,
    ``amplitude [10⁻⁵ N·m]``, and the ticks stay plain numbers."""
    import re

    from matplotlib.ticker import FuncFormatter

    lab = ax.get_ylabel()
    if ax.get_yscale() != "linear" or "[" not in lab:
        return
    top = max(abs(v) for v in ax.get_ylim())
    if top == 0 or 1e-2 <= top < 1e4:
        return
    e = int(math.floor(math.log10(top)))
    f = 10.0**e
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: num(v / f, 3, trim=True)))
    ax.set_ylabel(
        re.sub(r"\[(.+)\]", lambda m: f"[10{str(e).translate(_SUP)} {m.group(1)}]", lab, count=1)
    )


_SUP = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _finish(
    fig: Any,
    fid: str,
    title: str,
    caption: str,
    channels: Sequence[str] = (),
    notes: Sequence[str] = (),
    close: bool = True,
) -> Figure:
    """The drawn figure ``fig`` as a :class:`Figure`; closed unless ``close`` is False (a
    figure of :class:`_Panels`, drawn again for the next figure)."""
    import matplotlib.pyplot as plt

    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    for a in axes:
        _scale_y(a)
    panels = len(axes)
    data = sum(_has_data(a) for a in axes)
    labels = [[a.get_xlabel(), a.get_ylabel()] for a in axes]
    w, h = fig.get_size_inches()
    png = png_of(fig, DPI)
    if close:
        plt.close(fig)
    return Figure(
        fid,
        title,
        caption,
        base64.b64encode(png).decode("ascii"),
        int(round(w * CSS_PX_PER_IN)),
        int(round(h * CSS_PX_PER_IN)),
        panels,
        data,
        list(channels),
        list(notes),
        labels,
    )


def _new(w: float, h: float, layout: str | None = "constrained") -> Any:
    return pyplot().figure(figsize=(w, h), layout=layout)


def _grid(fig: Any, n: int, cols: int = 4) -> list[Any]:
    c = min(n, cols)
    r = int(math.ceil(n / c))
    ax = fig.subplots(r, c, squeeze=False).ravel()
    for a in ax[n:]:
        a.remove()
    return list(ax[:n])


# margins of the small multiples [in]: tick labels and axis label at the left and bottom,
# the legend at the top, the title of each panel above it
_LEFT, _RIGHT, _BOTTOM, _TOP, _WSPACE, _HSPACE = 0.62, 0.12, 0.5, 0.62, 0.62, 0.95


def _small(n: int, row_h: float = 2.35, cols: int = 4) -> tuple[Any, list[Any]]:
    """A figure of ``n`` panels, ``cols`` per row, with fixed margins (the legend, if any, at
    the top: :func:`_legend`)."""
    c = min(n, cols)
    r = int(math.ceil(n / c))
    w, h = max(5.0, 2.9 * c), 0.55 + row_h * r
    fig = _new(w, h, layout=None)
    fig.subplots_adjust(
        left=_LEFT / w,
        right=1 - _RIGHT / w,
        bottom=_BOTTOM / h,
        top=1 - _TOP / h,
        wspace=_WSPACE * c / (w - _LEFT - _RIGHT - _WSPACE * (c - 1)),
        hspace=_HSPACE * r / (h - _TOP - _BOTTOM - _HSPACE * (r - 1)),
    )
    return fig, _grid(fig, n, cols)


class _Panels:
    """One figure of ``n`` small multiples (:func:`_small`) drawn again for each figure of
    the same panels: its axes (and their ticks, most of a figure's drawing time) are made
    once, and :meth:`next` empties them for the next figure (every artist, the legend, the
    data limits; the titles, labels, locators and formatters are set again by
    :func:`_style`)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.fig: Any = None
        self.axes: list[Any] = []

    def next(self) -> tuple[Any, list[Any]]:
        """The figure and its axes, empty."""
        if self.fig is None:
            self.fig, self.axes = _small(self.n)
            return self.fig, self.axes
        for leg in list(self.fig.legends):
            leg.remove()
        for ax in self.axes:
            for a in [*ax.lines, *ax.patches, *ax.collections, *ax.texts, *ax.images]:
                a.remove()
            for axis, scale in ((ax.xaxis, ax.set_xscale), (ax.yaxis, ax.set_yscale)):
                if axis.get_scale() != "linear":
                    scale("linear")
            ax.relim()   # (no artists left: the next figure's data alone sets the limits)
            ax.set_autoscale_on(True)
        return self.fig, self.axes

    def close(self) -> None:
        if self.fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
            self.fig = None


def _legend(fig: Any, handles: Sequence[Any]) -> None:
    loc = "outside upper center" if fig.get_layout_engine() is not None else "upper center"
    fig.legend(handles=list(handles), loc=loc, ncols=len(handles), fontsize=8, frameon=False)


def _handles(*items: tuple[str, str, str]) -> list[Any]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out = []
    for kind, color, label in items:
        if kind == "patch":
            out.append(
                Patch(
                    facecolor=color,
                    alpha=0.35 if color in (HELD_OUT, REFERENCE) else 1.0,
                    label=label,
                )
            )
        else:
            out.append(
                Line2D(
                    [],
                    [],
                    color=color,
                    marker="o" if kind == "dot" else None,
                    ls="none" if kind == "dot" else "-",
                    ms=4,
                    label=label,
                )
            )
    return out


def _bars(ax: Any, x: np.ndarray, height: np.ndarray, width: float, color: str) -> None:
    """``ax.bar(x, height, width, color=color)`` drawn as one collection of rectangles (a
    patch per bar costs more than drawing it, with hundreds of bars): the same rectangles,
    bars of a non-finite height left out (as ``bar`` draws none)."""
    from matplotlib.collections import PolyCollection

    x, h = np.asarray(x, float), np.asarray(height, float)
    ok = np.isfinite(x) & np.isfinite(h)
    x, h = x[ok], h[ok]
    lo, hi, z = x - 0.5 * width, x + 0.5 * width, np.zeros_like(h)
    verts = np.stack([np.c_[lo, z], np.c_[lo, h], np.c_[hi, h], np.c_[hi, z]], axis=1)
    bars = PolyCollection(verts, facecolors=color, edgecolors="none", linewidths=0)
    bars.sticky_edges.y.append(0.0)   # (as bar's: no margin below the zero line)
    ax.add_collection(bars)


def _log_y(ax: Any) -> None:
    """Log y axis with plain numbers (0.2, 0.5, 1, 2) instead of powers of ten."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: num(v, 2, trim=True)))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _style(ax: Any, title: str, xlabel: str, ylabel: str) -> None:
    from matplotlib.ticker import AutoLocator, MaxNLocator

    ax.set_title(title, fontsize=9, y=1.0)  # (y given: no search for the ticks above)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, lw=0.3, alpha=0.5)
    for axis in (ax.xaxis, ax.yaxis):
        if type(axis.get_major_locator()) is AutoLocator:
            axis.set_major_locator(MaxNLocator(5))
    if ax.get_yscale() == "linear":  # plain numbers, no "1e-5" offset above the axis
        from matplotlib.ticker import FuncFormatter

        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: num(v, 3, trim=True)))


# --------------------------------------------------------------------------------------------
# the story figures
# --------------------------------------------------------------------------------------------


def _ladder(ident: Any, summary: Mapping[str, Any]) -> Figure:
    rungs = ident.rungs_
    added = summary["added"]
    labels = ["baseline model"] + [rung_label(a["kind"], a["where"]) for a in added]
    ho = np.array([g["rms_total_heldout"] for g in rungs], float)
    tr = np.array([g["rms_total"] for g in rungs], float)
    unit = summary["baseline"]["unit"]
    tag = "" if unit == "mixed" else f" {unit}"
    unit = "all channels, mixed units" if unit == "mixed" else unit
    x = np.arange(len(rungs))
    fig = _new(max(5.6, min(7.2, 2.4 + 0.42 * len(rungs))), 3.6)
    ax = fig.subplots()
    ax.plot(x, tr, ls="--", marker=".", color="0.3", lw=1.0, label="train part (fitted)")
    ax.plot(x, ho, marker="o", color=FINAL, lw=1.8, ms=5, label="held-out part")
    ax.plot([0], ho[:1], "o", color=BASELINE, ms=10, zorder=4, label="baseline")
    ax.plot([x[-1]], ho[-1:], "o", color=FINAL, ms=10, zorder=4, label="final")
    nf = summary.get("noise_floor")
    if nf:
        ax.axhline(nf["rms_total"], color="k", ls=":", lw=1.0, gid=_REF, label="noise floor")
    ax.annotate(
        f"{num(ho[0])}{tag}",
        (0, ho[0]),
        xytext=(10, 5),
        textcoords="offset points",
        fontsize=8,
        color="0.25",
        va="bottom",
    )
    if len(rungs) > 1:
        ax.annotate(
            f"{num(ho[-1])}{tag}",
            (x[-1], ho[-1]),
            xytext=(-10, 7),
            textcoords="offset points",
            fontsize=8,
            color=FINAL,
            ha="right",
            va="bottom",
        )
    lo = np.nanmin(np.concatenate([ho, tr]))
    if lo > 0 and np.nanmax(ho) / lo > 5:
        _log_y(ax)
    ax.margins(x=0.08, y=0.15)
    ax.set_xticks(x, labels, rotation=35, ha="right", fontsize=7.5)
    ax.set_ylabel(f"RMS error [{unit}]", fontsize=8.5)
    ax.set_xlabel("ladder rung (effect added)", fontsize=8.5)
    ax.tick_params(axis="y", labelsize=7.5)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title("The error falls as effects are added", fontsize=10)
    ax.legend(fontsize=7.5, loc="upper right", frameon=False)
    cap = (
        "Held-out RMS error over all channels after each rung (blue; baseline model grey), "
        "and on the part the model is fitted to (dashed)."
    )
    if summary.get("stop_reason"):
        cap += f" The ladder stopped: {summary['stop_reason']}."
    return _finish(fig, "ladder", "Ladder: the error per rung", cap, list(ident.run_.channels))


def _channels(ident: Any, summary: Mapping[str, Any], units: Sequence[ChannelUnits]) -> Figure:
    b, f = summary["baseline"]["rms"], summary["final"]["rms"]
    groups = unit_groups(units)
    nf = (summary.get("noise_floor") or {}).get("channels")
    m = len(units)
    fig = _new(min(11.5, max(4.6, 1.4 + 0.5 * m + 1.2 * (len(groups) - 1))), 3.6)
    axs = fig.subplots(
        1, len(groups), squeeze=False, width_ratios=[len(v) for v in groups.values()]
    ).ravel()
    for ax, (unit, ks) in zip(axs, groups.items()):
        x = np.arange(len(ks))
        vb = [b[units[k].channel] for k in ks]
        vf = [f[units[k].channel] for k in ks]
        ax.bar(x - 0.2, vb, 0.4, color=BASELINE, label="baseline")
        ax.bar(x + 0.2, vf, 0.4, color=FINAL, label="final")
        if nf:
            ax.hlines(
                [nf[units[k].channel] for k in ks],
                x - 0.45,
                x + 0.45,
                colors="k",
                linestyles=":",
                gid=_REF,
                label="noise floor",
            )
        vals = np.array(vb + vf, float)
        if vals.min() > 0 and vals.max() / vals.min() > 10:
            _log_y(ax)
        ax.set_xticks(x, [units[k].where for k in ks], rotation=35, ha="right", fontsize=7.5)
        _style(
            ax,
            "Held-out RMS per channel" if len(groups) == 1 else f"channels in {unit}",
            "channel",
            f"held-out RMS [{unit}]",
        )
    axs[0].legend(fontsize=7.5, frameon=False)
    return _finish(
        fig,
        "channels",
        "Before and after, per channel",
        "Held-out RMS residual of each channel with the baseline model (grey) and "
        "the final model (blue).",
        [u.channel for u in units],
    )


# --------------------------------------------------------------------------------------------
# where it fails, per channel
# --------------------------------------------------------------------------------------------


def _state(run: Any, u: ChannelUnits, k: int, which: str) -> np.ndarray:
    """The channel's own angle / velocity / acceleration on the fitting grid, in the
    channel's units (input side for PFVA inputs, joint side for a geared joint)."""
    idx = run.fit_index
    src = {"q": run.cphi, "dq": run.cdphi, "ddq": run.cddphi}[which]
    x = src[idx, k] / u.angle_scale
    if which == "q" and u.joint_side:
        x = x + float(run.cmap.angle_offset[k])
    return x


def _residual_figures(
    ident: Any,
    units: Sequence[ChannelUnits],
    d0: Mapping[str, Any],
    d1: Mapping[str, Any],
    part: int | None = None,
) -> list[Figure]:
    """The figures of the residual per channel, in report order; ``part`` 1: against time and
    velocity, 2: the others (the halves :func:`figures` draws side by side), None: all."""
    from ..selection.residuals import autocorrelation

    run = ident.run_
    idx = run.fit_index
    tt = run.t[idx]
    r0 = ident.baseline_["residual"]
    r1 = ident.residual()
    m = len(units)
    sub = max(1, idx.size // 2000)  # at most ~2000 points per series
    chs = [u.channel for u in units]
    out = []
    # residual against time, the held-out parts shaded (every run's, with several), the
    # lines broken where one run ends and the next begins
    held = np.asarray(run.held, bool)
    edges = np.flatnonzero(np.diff(held.astype(int)) != 0) + 1
    spans = [
        (tt[a], tt[b - 1]) for a, b in zip(np.r_[0, edges], np.r_[edges, held.size]) if held[a]
    ]
    starts = np.array([s0 for s0, *_ in run.segments] or [0])
    seg = np.searchsorted(starts, idx[::sub], side="right")
    cut = np.flatnonzero(np.diff(seg) != 0) + 1  # first point of each later run
    ts = np.insert(tt[::sub], cut, np.nan)
    panels = _Panels(m)   # the figures of one panel per channel: one figure drawn again
    if part != 2:
        fig, axs = panels.next()
        for k, (ax, u) in enumerate(zip(axs, units)):
            for a, b in spans:
                ax.axvspan(a, b, color=HELD_OUT, alpha=0.15, lw=0, gid=_REF)
                ax.axvline(a, color=HELD_OUT, lw=1.0, gid=_REF)
            ax.plot(ts, np.insert(r0[::sub, k], cut, np.nan), color=BASELINE, lw=0.6)
            ax.plot(ts, np.insert(r1[::sub, k], cut, np.nan), color=FINAL, lw=0.6)
            _style(ax, u.where, "t [s]", f"residual [{u.torque}]")
        _legend(
            fig,
            _handles(
                ("line", BASELINE, "baseline"),
                ("line", FINAL, "final"),
                ("patch", HELD_OUT, "held-out part"),
            ),
        )
        out.append(
            _finish(
                fig,
                "residual_time",
                "Residual against time",
                "Measured minus predicted torque per channel, baseline (grey) and final "
                "(blue; where nothing changed, the blue covers the grey); the held-out "
                "part (orange) is not used for fitting.",
                chs,
                close=False,
            )
        )

        # against velocity, with the low-velocity zone of the baseline
        fig, axs = panels.next()
        for k, (ax, u) in enumerate(zip(axs, units)):
            v = _state(run, u, k, "dq")
            ax.plot(v[::sub], r0[::sub, k], ".", ms=1.4, color=BASELINE)
            ax.plot(v[::sub], r1[::sub, k], ".", ms=1.4, color=FINAL)
            vz = d0["channels"][u.channel]["velocity_zone"]
            if vz.get("low_velocity"):
                for s in (-1, 1):
                    ax.axvline(
                        s * vz["low_velocity"] / u.angle_scale,
                        color=REFERENCE,
                        lw=0.7,
                        ls="--",
                        gid=_REF,
                    )
            sym = "dθ" if u.joint_side else "dφ"
            _style(ax, u.where, f"{sym} [{u.velocity}]", f"residual [{u.torque}]")
        _legend(
            fig,
            _handles(
                ("dot", BASELINE, "baseline"),
                ("dot", FINAL, "final"),
                ("line", REFERENCE, "low-velocity zone of the baseline"),
            ),
        )
        out.append(
            _finish(
                fig,
                "residual_velocity",
                "Residual against velocity",
                "A jump at zero velocity is friction (Coulomb, Stribeck); a slope is "
                "viscous friction. Dashed: where the baseline residual concentrates.",
                chs,
                close=False,
            )
        )

    if part == 1:
        panels.close()
        return out

    # against angle (mod 2π where the shaft turned at least once)
    fig, axs = panels.next()
    for k, (ax, u) in enumerate(zip(axs, units)):
        q = _state(run, u, k, "q")
        revs = d0["channels"][u.channel]["spatial_spectrum"]["revolutions"]
        sym = "θ" if u.joint_side else "φ"
        if not u.prismatic and revs >= 1.0:
            q = np.mod(q, 2 * np.pi)
            lab = f"{sym} mod 2π [{u.angle}]"
        else:
            lab = f"{sym} [{u.angle}]"
        ax.plot(q[::sub], r0[::sub, k], ".", ms=1.4, color=BASELINE)
        ax.plot(q[::sub], r1[::sub, k], ".", ms=1.4, color=FINAL)
        _style(ax, u.where, lab, f"residual [{u.torque}]")
    _legend(fig, _handles(("dot", BASELINE, "baseline"), ("dot", FINAL, "final")))
    out.append(
        _finish(
            fig,
            "residual_angle",
            "Residual against angle",
            "Position-dependent effects (ripple, cogging, gravity or payload "
            "errors) show as structure along the angle.",
            chs,
            close=False,
        )
    )

    # spatial spectrum: only where it can be computed
    ok = [
        k
        for k, u in enumerate(units)
        if not u.prismatic and d0["channels"][u.channel]["spatial_spectrum"]["harmonics"]
    ]
    notes = []
    short = [k for k in range(m) if k not in ok and not units[k].prismatic]
    if short:
        revs = [d0["channels"][units[k].channel]["spatial_spectrum"]["revolutions"]
                for k in short]
        rng = (
            f"{num(min(revs), 2)} rev"
            if len(revs) == 1 or num(min(revs), 2) == num(max(revs), 2)
            else f"{num(min(revs), 2)}–{num(max(revs), 2)} rev"
        )
        notes.append(
            f"Spatial spectrum not computed for {compact([units[k].where for k in short])}"
            f": {'the shaft' if len(short) == 1 else 'these shafts'} turned less than "
            f"one revolution ({rng}), so a ripple per revolution cannot be told from a "
            "slow trend."
        )
    pris = [units[k].where for k in range(m) if units[k].prismatic]
    if pris:
        notes.append(f"No spatial spectrum for the linear joint(s) {compact(pris)}.")
    if ok:
        fig, axs = _small(len(ok))
        for ax, k in zip(axs, ok):
            u = units[k]
            s0 = d0["channels"][u.channel]["spatial_spectrum"]
            s1 = d1["channels"][u.channel]["spatial_spectrum"]
            h = np.asarray(s0["harmonics"], float)
            ax.bar(h - 0.2, s0["amplitude"], 0.4, color=BASELINE)
            if s1["harmonics"]:
                ax.bar(np.asarray(s1["harmonics"], float) + 0.2, s1["amplitude"], 0.4,
                       color=FINAL)
            ax.set_xticks(h)
            _style(
                ax,
                f"{u.where} ({num(s0['revolutions'], 2)} rev)",
                "harmonic [cycles/rev]",
                f"amplitude [{u.torque}]",
            )
        _legend(fig, _handles(("patch", BASELINE, "baseline"), ("patch", FINAL, "final")))
        out.append(
            _finish(
                fig,
                "spatial_spectrum",
                "Spatial spectrum of the residual",
                "Amplitude of the residual at h cycles per revolution of the "
                "channel's shaft (least-squares fit of h = 1…8).",
                [units[k].channel for k in ok],
                notes,
            )
        )
    else:
        out.append(
            Figure(
                "spatial_spectrum",
                "Spatial spectrum of the residual",
                "",
                None,
                0,
                0,
                0,
                0,
                [],
                notes,
            )
        )

    # against acceleration
    fig, axs = panels.next()
    for k, (ax, u) in enumerate(zip(axs, units)):
        a = _state(run, u, k, "ddq")
        ax.plot(a[::sub], r0[::sub, k], ".", ms=1.4, color=BASELINE)
        ax.plot(a[::sub], r1[::sub, k], ".", ms=1.4, color=FINAL)
        sym = "ddθ" if u.joint_side else "ddφ"
        _style(ax, u.where, f"{sym} [{u.accel}]", f"residual [{u.torque}]")
    _legend(fig, _handles(("dot", BASELINE, "baseline"), ("dot", FINAL, "final")))
    out.append(
        _finish(
            fig,
            "residual_acceleration",
            "Residual against acceleration",
            "A slope is missing inertia (the links' or the motors')",
            chs,
            close=False,
        )
    )

    # autocorrelation, lags in seconds
    ws = run.white_step
    wdt = float((run.meta.get("fit_grid") or {}).get("whiteness_dt", ws * run.dt))
    fig, axs = panels.next()
    lags = np.arange(1, 26)
    for k, (ax, u) in enumerate(zip(axs, units)):
        a0 = autocorrelation(r0[::ws, k], 25)[1:]
        a1 = autocorrelation(r1[::ws, k], 25)[1:]
        bnd = 1.96 / math.sqrt(max(r0[::ws, k].size, 1))
        _bars(ax, (lags - 0.2) * wdt, a0, 0.4 * wdt, BASELINE)
        _bars(ax, (lags + 0.2) * wdt, a1, 0.4 * wdt, FINAL)
        ax.axhspan(-bnd, bnd, color=REFERENCE, alpha=0.12, lw=0, gid=_REF)
        top = 1.15 * max(float(np.max(np.abs(a0))), float(np.max(np.abs(a1))), 2 * bnd)
        ax.set_ylim(-min(top, 1.05), min(top, 1.05))
        _style(ax, u.where, "lag [s]", "autocorrelation [–]")
    _legend(
        fig,
        _handles(
            ("patch", BASELINE, "baseline"),
            ("patch", FINAL, "final"),
            ("patch", REFERENCE, "95 % bounds of white noise"),
        ),
    )
    out.append(
        _finish(
            fig,
            "autocorrelation",
            "Residual autocorrelation",
            f"Lags 1–25 on the whiteness grid (every {num(wdt, 3)} s, the Nyquist "
            "rate of the filter band). A white residual stays within the shaded "
            "bounds; what lies outside is structure a model could still explain.",
            chs,
            close=False,
        )
    )

    panels.close()

    # cross-correlation with every state signal, baseline and final
    names = list(run.cmap.inputs)
    labs = [(nm, lab) for nm in names for lab in ("q", "dq", "ddq", "sign_dq")]
    where_of = (
        {n: units[i].where for i, n in enumerate(names)}
        if len(units) == len(names)
        else {n: n for n in names}
    )
    sig = {"q": "angle", "dq": "velocity", "ddq": "accel.", "sign_dq": "sign(vel.)"}
    fig = _new(min(11.5, 2.6 + 0.22 * len(labs)), 1.6 + 2 * (0.45 + 0.22 * m))
    axs = fig.subplots(2, 1, sharex=True)
    im = None
    for ax, d, title in ((axs[0], d0, "baseline"), (axs[1], d1, "final")):
        M = np.array(
            [
                [
                    d["channels"][u.channel]["correlations"][f"{nm}.{lab}"]["peak"]
                    for nm, lab in labs
                ]
                for u in units
            ]
        )
        im = ax.imshow(M, cmap="coolwarm", vmin=-1, vmax=1, aspect="auto")
        ax.set_yticks(range(m), [u.where for u in units], fontsize=7)
        ax.set_title(f"{title} residual", fontsize=9)
        ax.set_ylabel("residual channel", fontsize=8)
    axs[1].set_xticks(
        range(len(labs)),
        [f"{where_of[nm]} {sig[lab]}" for nm, lab in labs],
        rotation=90,
        fontsize=6.5,
    )
    axs[1].set_xlabel("state signal", fontsize=8)
    cb = fig.colorbar(im, ax=list(axs), shrink=0.9)
    cb.set_label("peak cross-correlation [–]", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    out.append(
        _finish(
            fig,
            "cross_correlation",
            "Cross-correlation with the state signals",
            "Peak normalised cross-correlation (over ±25 lags) of each channel's "
            "residual with every input's angle, velocity, acceleration and velocity "
            "sign. A strong cell names the signal a missing effect depends on.",
            chs,
        )
    )
    return out


def figures(
    ident: Any,
    summary: Mapping[str, Any] | None = None,
    *,
    final_diag: Mapping[str, Any] | None = None,
) -> list[Figure]:
    """The report's figures, story first.

    Parameters
    ----------
    ident : Identifier
        Fitted (and usually laddered).
    summary : dict, optional
        :func:`~pfva_dyn.diagnose.report.summarise` output (computed if not given).
    final_diag : dict, optional
        Diagnostics of the final residual (computed if not given).

    Returns
    -------
    list of Figure
        In report order; a diagnostic that could not be computed on any channel has
        ``png=None`` and says why in ``notes``.
    """
    from .build import final_diagnostics
    from .summary import summarise

    fd = final_diag if final_diag is not None else final_diagnostics(ident)
    s = summary if summary is not None else summarise(ident, fd)
    units = channel_units(ident.robot, ident.run_.cmap)
    d0 = ident.diagnostics_

    def first() -> list[Figure]:
        return [_ladder(ident, s), _channels(ident, s, units),
                *_residual_figures(ident, units, d0, fd, part=1)]

    return side_by_side(first, lambda: _residual_figures(ident, units, d0, fd, part=2))
