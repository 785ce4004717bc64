"""The report's figures to pixels: a drawn figure's PNG, and two halves of the figures drawn
side by side (:mod:`~.figures` draws them; this is how they become images, fast).

Drawing is most of a report's time (matplotlib's Python, one core) and encoding the PNGs a
sixth of it; :func:`side_by_side` draws half the figures in a forked copy of the process on
the second core when it is idle, and :func:`png_of` writes an opaque figure's pixels as RGB
at a lower zlib level. Neither changes a pixel.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any

import numpy as np

#: zlib level of the PNGs (Pillow's default is 6): an opaque figure's RGB at 3 is still smaller
#: than the RGBA matplotlib writes at 6, in about half the time.
PNG_LEVEL = 3


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_of(fig: Any, dpi: float) -> bytes:
    """The PNG of ``fig`` at ``dpi`` [dots per inch]: the pixels ``savefig(format="png")``
    writes, without the alpha channel where every pixel is opaque (a report's figures: their
    background is white), at zlib level :data:`PNG_LEVEL` (RGB at level 3 encodes in about
    half the time of matplotlib's RGBA at 6, and is 5–15 % smaller)."""
    import matplotlib
    from PIL import Image, PngImagePlugin

    buf = io.BytesIO()
    fig.savefig(buf, format="raw", dpi=dpi)   # savefig's own drawing: the same pixels
    w, h = (int(v * dpi) for v in fig.get_size_inches())  # (the Agg canvas' size)
    raw = buf.getvalue()
    if len(raw) != 4 * w * h:   # (never seen: the PNG as savefig writes it)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        return buf.getvalue()
    img = Image.frombuffer("RGBA", (w, h), raw, "raw", "RGBA", 0, 1)
    if bool(np.all(np.frombuffer(raw, np.uint8)[3::4] == 255)):
        img = img.convert("RGB")
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")
    out = io.BytesIO()
    img.save(out, format="png", pnginfo=info, dpi=(dpi, dpi), compress_level=PNG_LEVEL)
    return out.getvalue()


#: The second half of :func:`side_by_side`, for its forked process (set only while it runs).
_SECOND: Callable[[], list[Any]] | None = None


def _draw_second() -> list[Any]:
    assert _SECOND is not None
    return _SECOND()


def can_fork() -> bool:
    """Can figures be drawn in a forked process beside this one: a platform that forks, two
    cores for this process, and no other Python thread (a fork copies only the thread that
    forks: another one's locks could be held in the copy)?"""
    import os
    import sys
    import threading

    if not hasattr(os, "fork") or not sys.platform.startswith("linux"):
        return False
    return _cores() >= 2 and threading.active_count() == 1


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def idle_core() -> bool:
    """Is a core free for a second process: the last minute's load average (this process
    counts one) half a core below the cores? On a busy machine the forked half only
    competes with this one (and its pages, shared until written, cost faults in both: on
    the 2-core VM at a load of 2.5, the same wall time for 10 % more CPU)."""
    import os

    try:
        return os.getloadavg()[0] < _cores() - 0.5
    except OSError:
        return False


def side_by_side(first: Callable[[], list[Any]], second: Callable[[], list[Any]]) -> list[Any]:
    """``first() + second()``, ``second`` called in a forked process while this one calls
    ``first`` (the Panda report's figures in about 60 % of the wall time on two idle cores).
    The child is a copy of this process and draws what this one would, so the PNGs are the
    same bytes; where it cannot fork (:func:`can_fork`), no core is idle (:func:`idle_core`)
    or the child fails, ``second`` is called here."""
    global _SECOND
    if not (can_fork() and idle_core()):
        return first() + second()
    import gc
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pyplot()   # (imported before the fork: the child has it)
    _SECOND = second
    # the objects made so far are left out of both processes' collections while they share
    # their pages (the collector's marks would copy every page of them, and a page first
    # touched costs about 10 µs on the 2-core VM)
    gc.freeze()
    try:
        ex = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"))
        try:
            fut = ex.submit(_draw_second)   # (the fork: in submit)
        except Exception:   # (no fork after all, e.g. no processes left: all drawn here)
            ex.shutdown(wait=False)
            return first() + second()
        with ex:
            a = first()
            try:
                b = fut.result()
            except Exception:   # (a child killed, or an error there: drawn here instead)
                b = second()
    finally:
        _SECOND = None
        gc.unfreeze()
    return a + b
