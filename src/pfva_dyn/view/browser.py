"""Screenshots of exported scenes with headless Chromium (WebGL through SwiftShader).

Debian's ``chromium`` package renders meshcat's WebGL without a display or GPU. The
screenshot runs with a throw-away profile, no network services and a virtual time budget
in which the page loads, decodes the scene and draws.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["find_chromium", "screenshot", "CHROMIUM_NAMES"]

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable (``$PFVA_CHROMIUM`` first), or None."""
    env = os.environ.get("PFVA_CHROMIUM")
    if env:
        return env if Path(env).is_file() else shutil.which(env)
    for name in CHROMIUM_NAMES:
        p = shutil.which(name)
        if p:
            return p
    return None


def screenshot(html: str | Path, png: str | Path, *, width: int = 800, height: int = 600,
               budget_ms: int = 8000, timeout: float = 180.0) -> Path:
    """Load ``html`` from a ``file://`` URL in headless Chromium and save a PNG.

    Parameters
    ----------
    html : an HTML file (e.g. from :func:`pfva_dyn.view.export_html`)
    png : output PNG
    width, height : window size [px]
    budget_ms : virtual time the page gets before the capture [ms]
    timeout : wall-clock limit [s]

    Raises
    ------
    FileNotFoundError
        No Chromium (install Debian's ``chromium``, or set ``PFVA_CHROMIUM``), or no HTML.
    RuntimeError
        Chromium failed or wrote no PNG (its last output lines are in the message).
    """
    html = Path(html).resolve()
    if not html.is_file():
        raise FileNotFoundError(f"HTML file {str(html)!r} not found")
    exe = find_chromium()
    if exe is None:
        raise FileNotFoundError("no Chromium found (looked for $PFVA_CHROMIUM, "
                                f"{', '.join(CHROMIUM_NAMES)}); install it, e.g. "
                                "apt-get install chromium")
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="pfva-chromium-") as profile:
        cmd = [exe, "--headless", "--no-sandbox", "--use-angle=swiftshader",
               "--enable-unsafe-swiftshader", "--disable-gpu-sandbox", "--no-first-run",
               "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--hide-scrollbars", f"--user-data-dir={profile}",
               f"--window-size={int(width)},{int(height)}",
               f"--virtual-time-budget={int(budget_ms)}", f"--screenshot={png}",
               html.as_uri()]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired as e:
            raise RuntimeError(f"chromium did not finish within {timeout} s on {html}") from e
    if not png.is_file():
        tail = "\n".join((res.stderr or "").strip().splitlines()[-5:])
        raise RuntimeError(f"chromium (exit {res.returncode}) wrote no screenshot of {html}:"
                           f"\n{tail}")
    return png
