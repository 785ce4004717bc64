"""Overlays that make PFVA behaviour visible, and the legend that explains them.

Per joint (a *gauge* beside the joint, facing the camera, drawn in flat unlit colours):

* two **torque bars**, VA and FA (the motor of a geared joint in the VA colour): signed
  (up = positive), each scaled by its input's largest |torque| over the run;
* two thinner **speed bars**, the input speeds φ̇ (signed, scaled the same way);
* a **mode ball** at the joint (just in front of it, towards the camera), coloured by the
  Table 4.1 power-flow mode (a)–(f) (light grey where a port is idle).

Per frame with a wrench: a **force arrow** (and a **moment arrow** when there is a
moment) at the frame origin, length ∝ magnitude. The **tool path** is a line.
"""

from __future__ import annotations

import html as _html
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["COLORS", "MODE_COLORS", "MODE_TEXT", "OverlayStyle", "legend_html", "hex_rgb"]

COLORS = {
    "va_torque": 0x1F4FD8,    # blue
    "fa_torque": 0xE0201B,    # red
    "va_speed": 0x22C7E8,     # cyan
    "fa_speed": 0xFF9EB0,     # pink-red (a tint of the FA red)
    "force": 0xD81BD8,        # magenta
    "moment": 0x6A1BD8,       # violet
    "tool_path": 0x0A8A3A,    # green
}
"""Overlay colours (0xRRGGBB)."""

MODE_COLORS = {
    "a": 0x2CA02C, "b": 0x8C5A2B, "c": 0xF2D016, "d": 0xF06EC8, "e": 0x00A6A6,
    "f": 0x5B5B5B, "": 0xC8C8C8,
}
"""Power-flow mode colours, Table 4.1 letters ('' idle)."""

MODE_TEXT = {
    "a": "VA drives FA and machine",
    "b": "FA drives VA and machine",
    "c": "machine drives VA and FA",
    "d": "VA and FA drive machine",
    "e": "VA and machine drive FA",
    "f": "FA and machine drive VA",
    "": "a port idle",
}
"""What each mode means (which ports deliver power into the differential)."""


def hex_rgb(c: int) -> tuple[int, int, int]:
    """(r, g, b) 0–255 of a 0xRRGGBB colour."""
    return (c >> 16) & 255, (c >> 8) & 255, c & 255


def _css(c: int) -> str:
    return f"#{c:06x}"


@dataclass(frozen=True)
class OverlayStyle:
    """Sizes of the overlays as fractions of the scene size L (largest extent of the
    motion) [-]."""

    bar_length: float = 0.16
    bar_width: float = 0.022
    speed_width: float = 0.011
    bar_gap: float = 0.008
    gauge_offset: float = 0.05
    mode_radius: float = 0.03
    arrow_length: float = 0.2
    arrow_radius: float = 0.008


def legend_html(robot: Any, refs: dict[str, np.ndarray], *, title: str = "",
                has_modes: bool = True, has_wrench: bool = False, has_tool: bool = False,
                fa_present: bool = True, time_label: str = "") -> str:
    """An HTML legend (fixed, top left) that names every overlay colour and the scales.

    ``refs`` holds the bar scales per input, ``{"torque": (m,), "speed": (m,)}``.
    """
    e = _html.escape
    rows = []

    def sw(c: int, text: str, shape: str = "bar") -> str:
        style = ("width:10px;height:10px;border-radius:50%;" if shape == "ball" else
                 "width:14px;height:6px;" if shape == "bar" else "width:14px;height:2px;")
        return (f'<div class="pl-row"><span class="pl-sw" style="{style}background:'
                f'{_css(c)}"></span>{e(text)}</div>')

    rows.append(sw(COLORS["va_torque"], "VA torque (motor of a geared joint)"))
    if fa_present:
        rows.append(sw(COLORS["fa_torque"], "FA torque"))
    rows.append(sw(COLORS["va_speed"], "VA speed"))
    if fa_present:
        rows.append(sw(COLORS["fa_speed"], "FA speed"))
    if has_wrench:
        rows.append(sw(COLORS["force"], "force on the robot", "line"))
        rows.append(sw(COLORS["moment"], "moment on the robot", "line"))
    if has_tool:
        rows.append(sw(COLORS["tool_path"], "tool path", "line"))
    if has_modes:
        rows.append('<div class="pl-sub">power-flow mode (Table 4.1), ball at the joint</div>')
        for k, c in MODE_COLORS.items():
            rows.append(sw(c, f"({k}) {MODE_TEXT[k]}" if k else MODE_TEXT[k], "ball"))
    tr = robot.transmission
    head = "<tr><th>joint</th><th>|&tau;|max VA/FA</th><th>|&phi;&#775;|max VA/FA</th></tr>"
    body = []
    for i, j in enumerate(robot.joint_names):
        cols = [i] + ([tr.n + list(tr.pfva_joint).index(i)] if i in tr.pfva_joint else [])
        tq = "/".join(f"{refs['torque'][c]:.3g}" for c in cols)
        sp = "/".join(f"{refs['speed'][c]:.3g}" for c in cols)
        body.append(f"<tr><td>{e(j)}</td><td>{tq}</td><td>{sp}</td></tr>")
    table = (f'<div class="pl-sub">bars: signed (up +), each scaled by its input\'s '
             f'largest value [N&middot;m, rad/s]</div><table>{head}{"".join(body)}</table>')
    t = f'<div class="pl-title">{e(title)}</div>' if title else ""
    tl = f'<div class="pl-sub">{e(time_label)}</div>' if time_label else ""
    return f'<div id="pfva-legend">{t}{tl}{"".join(rows)}{table}</div>'


LEGEND_CSS = """
#pfva-legend { position: fixed; left: 6px; top: 6px; z-index: 10; max-width: 240px;
  font: 10px/1.25 sans-serif; color: #222; background: rgba(255,255,255,0.85);
  border: 1px solid #bbb; border-radius: 4px; padding: 4px 6px; pointer-events: none; }
#pfva-legend .pl-title { font-weight: bold; font-size: 11px; margin-bottom: 2px; }
#pfva-legend .pl-sub { margin-top: 3px; color: #555; }
#pfva-legend .pl-row { display: flex; align-items: center; gap: 5px; }
#pfva-legend .pl-sw { display: inline-block; flex: none; border: 1px solid #888; }
#pfva-legend table { border-collapse: collapse; margin-top: 1px; }
#pfva-legend td, #pfva-legend th { padding: 0 3px; text-align: right; font-weight: normal; }
"""
