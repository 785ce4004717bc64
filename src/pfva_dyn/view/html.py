"""Standalone HTML pages of meshcat scenes: offline, from a file, shareable.

The page is meshcat's static HTML (the viewer's bundled ``main.min.js`` inlined, then the
scene's commands): everything is inside the file, there is no URL to fetch. Commands are
decoded in order before the page's own script runs, so the page can open at a given time
of the animation and show a legend over the scene.
"""

from __future__ import annotations

import base64
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .._atomic import atomic_write

__all__ = ["static_page", "live_page", "external_urls", "write_atomic"]

# the page head and the viewer pane, shared by the static and the live page
_HEAD = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
{style}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{overlay}
"""

_TEMPLATE = _HEAD + """<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var pfvaCommands = [
{commands}
];
for (var i = 0; i < pfvaCommands.length; i++) {{
  var raw = atob(pfvaCommands[i]);
  var bytes = new Uint8Array(raw.length);
  for (var k = 0; k < raw.length; k++) {{ bytes[k] = raw.charCodeAt(k); }}
  viewer.handle_command_bytearray(bytes);
}}
{after}
</script>
</body>
</html>
"""


def meshcat_server() -> Any:
    """meshcat's server module (its viewer files and web handlers), imported without its
    pyzmq-17 deprecation warning (it still installs a legacy ioloop on import)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.servers.zmqserver as server
    del meshcat
    return server


def import_meshcat() -> Any:
    """``import meshcat`` (which imports its server module) without that warning."""
    meshcat_server()
    import meshcat

    return meshcat


def _viewer_js() -> str:
    return Path(meshcat_server().VIEWER_ROOT, "main.min.js").read_text(encoding="utf-8").replace(
        "</script>", "<\\/script>")


def static_page(commands: Sequence[bytes], *, title: str = "pfva-dyn", overlay: str = "",
                style: str = "", start: float | None = None, play: bool = True) -> str:
    """A standalone HTML page of a recorded meshcat scene.

    Parameters
    ----------
    commands : msgpack blobs, meshcat's replay order (:meth:`SceneRecorder.commands`)
    title : page title
    overlay : HTML placed over the scene (a legend)
    style : extra CSS
    start : animation time [s of animation] shown when the page opens (pauses there)
    play : start playing when the page opens (ignored when ``start`` is given)
    """
    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    after = []
    if start is not None:
        after.append("if (viewer.animator.actions.length) {"
                     f" viewer.animator.pause(); viewer.animator.seek({float(start)!r}); }}")
    elif not play:
        after.append("if (viewer.animator.actions.length) { viewer.animator.pause(); }")
    return _TEMPLATE.format(title=_escape(title), style=style, overlay=overlay,
                            viewer_js=_viewer_js(), commands=cmds, after="\n".join(after))


_LIVE = _HEAD + """<script src="main.min.js"></script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
viewer.connect();
</script>
</body>
</html>
"""


def live_page(*, title: str = "pfva-dyn", overlay: str = "", style: str = "") -> str:
    """The page a :class:`~pfva_dyn.view.server.SceneServer` serves: meshcat's viewer
    (``main.min.js`` from the same server) connected to the server's websocket, with an
    overlay (the legend)."""
    return _LIVE.format(title=_escape(title), overlay=overlay, style=style)


def _escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


# XML namespace identifiers (createElementNS) are names, never fetched; the viewer's
# websocket default (`ws://${location.host}`, unused in a static page) is the page's own host.
_NAMESPACES = ("http://www.w3.org/", "ws://${location.host}", "wss://${location.host}")
_URL = re.compile(r"""(?:https?|wss?|ftp)://[^\s"'`<>)\\]+|(?<![:\w])//[a-z0-9.-]+\.[a-z]{2,}/""",
                  re.IGNORECASE)


def external_urls(html: str) -> list[str]:
    """URLs in a page that point outside it: every ``scheme://`` (http, https, ws, wss,
    ftp) and protocol-relative ``//host/`` reference, except XML namespace names and the
    viewer's same-host websocket default."""
    out = []
    for m in _URL.finditer(html):
        u = m.group(0)
        if not u.startswith(_NAMESPACES):
            out.append(u)
    return out


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a unique temporary file in the same folder."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory; give a file name like scene.html")
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, text)
