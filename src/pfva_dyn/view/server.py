"""Serving a recorded meshcat scene to browsers, in this process.

:class:`SceneServer` is meshcat's web bridge without the ZeroMQ side: a tornado app with
meshcat's own static-file and websocket handlers that sends a :class:`SceneRecorder`'s
scene to every browser that connects (animations last, so they bind to the final
objects) and forwards later commands live. There is no server subprocess, so stopping the
server (Ctrl-C in ``pfva view``, :meth:`SceneServer.close`) leaves nothing behind.
"""

from __future__ import annotations

import asyncio
import errno
import threading
from typing import Any

from .scene import SceneRecorder

__all__ = ["SceneServer", "PortInUseError", "DEFAULT_PORT"]

DEFAULT_PORT = 7000
"""First port tried when none is given (meshcat's default)."""


class PortInUseError(OSError):
    """The requested port is taken; the message names host and port."""


def _handlers(server: SceneServer) -> tuple[Any, Any, Any, Any]:
    import tornado.web

    from .html import meshcat_server

    ms = meshcat_server()
    VIEWER_HTML, VIEWER_ROOT = ms.VIEWER_HTML, ms.VIEWER_ROOT
    StaticFileHandlerNoCache, WebSocketHandler = ms.StaticFileHandlerNoCache, ms.WebSocketHandler

    class _Page(tornado.web.RequestHandler):
        """The viewer page with the scene's legend."""

        def get(self) -> None:
            self.set_header("Cache-Control", "no-store")
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.write(server.page)

    class _Socket(WebSocketHandler):
        """meshcat's websocket handler, without its prints on every connection."""

        def open(self) -> None:
            self.bridge.websocket_pool.add(self)
            self.bridge.send_scene(self)

        def on_close(self) -> None:
            self.bridge.websocket_pool.discard(self)

        def on_message(self, message: Any) -> None:  # image captures: not supported
            pass

    return (_Page, StaticFileHandlerNoCache,
            {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}, _Socket)


class SceneServer:
    """Serve ``recorder``'s scene at ``http://host:port/static/``.

    Parameters
    ----------
    recorder : SceneRecorder
        The scene; commands recorded after the server starts are forwarded to the browsers.
    host : str
        Interface to listen on (default localhost only).
    port : int, optional
        Web port; a taken port raises :class:`PortInUseError`. Default: the first free port
        from :data:`DEFAULT_PORT` on.
    thread : bool
        Run the event loop in a daemon thread (for scripts and notebooks); otherwise call
        :meth:`serve_forever`.
    """

    def __init__(self, recorder: SceneRecorder, *, host: str = "127.0.0.1",
                 port: int | None = None, thread: bool = False) -> None:
        self.recorder = recorder
        self.host = host
        self.websocket_pool: set[Any] = set()
        from .html import live_page

        self.page = live_page()
        """The HTML served at ``/static/`` (set it to show a legend)."""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._http: Any = None
        self._thread: threading.Thread | None = None
        if port is not None and not (isinstance(port, int) and 0 < port < 65536):
            raise ValueError(f"port = {port!r}; expected an integer in 1..65535")
        if thread:
            ready = threading.Event()
            err: list[BaseException] = []

            def run() -> None:
                loop = asyncio.new_event_loop()
                asyncio.set_event_loop(loop)
                try:
                    self._start(loop, port)
                except BaseException as e:  # reported to the caller below
                    err.append(e)
                    ready.set()
                    loop.close()
                    return
                ready.set()
                loop.run_forever()
                self._shutdown()
                loop.close()

            self._thread = threading.Thread(target=run, name="pfva-meshcat", daemon=True)
            self._thread.start()
            ready.wait()
            if err:
                raise err[0]
        else:
            loop = asyncio.new_event_loop()
            asyncio.set_event_loop(loop)
            self._start(loop, port)
        recorder.listeners.append(self._forward)
        recorder.web_url = self.url

    # ------------------------------------------------------------------ setup
    def _start(self, loop: asyncio.AbstractEventLoop, port: int | None) -> None:
        import tornado.web

        page, static, static_kw, socket = _handlers(self)
        app = tornado.web.Application([(r"/static/(?:index\.html)?", page),
                                       (r"/static/(.*)", static, static_kw),
                                       (r"/", socket, {"bridge": self})],
                                      log_function=lambda handler: None)
        self._loop = loop

        async def listen(p: int) -> Any:
            return app.listen(p, address=self.host)

        ports = [port] if port is not None else range(DEFAULT_PORT, DEFAULT_PORT + 100)
        last: OSError | None = None
        for p in ports:
            try:
                self._http = loop.run_until_complete(listen(p))
                self.port = p
                return
            except OSError as e:
                if e.errno not in (errno.EADDRINUSE, errno.EACCES):
                    raise
                last = e
        if port is not None:
            raise PortInUseError(errno.EADDRINUSE, f"port {port} on {self.host} is already in "
                                 "use (another meshcat or server?); choose another with --port "
                                 "P (port= in Python), or leave it out to take the first free "
                                 f"one from {DEFAULT_PORT}") from last
        raise PortInUseError(errno.EADDRINUSE, f"no free port on {self.host} in "
                             f"{DEFAULT_PORT}..{DEFAULT_PORT + 99}; give one with --port P")

    @property
    def url(self) -> str:
        """The page to open in a browser."""
        return f"http://{self.host}:{self.port}/static/"

    # ------------------------------------------------------------------ the bridge API
    def send_scene(self, websocket: Any) -> None:
        """Send the whole recorded scene to one browser (called when it connects)."""
        for blob in self.recorder.commands():
            websocket.write_message(blob, binary=True)

    def send_image(self, data: Any) -> None:  # pragma: no cover - not supported
        pass

    def _forward(self, blob: bytes) -> None:
        loop = self._loop
        if loop is None or loop.is_closed() or not self.websocket_pool:
            return

        def send() -> None:
            for ws in list(self.websocket_pool):
                ws.write_message(blob, binary=True)

        loop.call_soon_threadsafe(send)

    # ------------------------------------------------------------------ running
    def serve_forever(self) -> None:
        """Run until interrupted (KeyboardInterrupt propagates) or :meth:`close`."""
        assert self._loop is not None
        try:
            self._loop.run_forever()
        finally:
            self._shutdown()

    def _shutdown(self) -> None:
        if self._http is not None:
            self._http.stop()
            self._http = None
        for ws in list(self.websocket_pool):
            ws.close()
        self.websocket_pool.clear()

    def close(self) -> None:
        """Stop serving and free the port."""
        if self._forward in self.recorder.listeners:
            self.recorder.listeners.remove(self._forward)
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        if self._thread is not None:
            loop.call_soon_threadsafe(loop.stop)
            self._thread.join(timeout=5)
        else:
            if loop.is_running():
                loop.stop()
            else:
                self._shutdown()
                loop.close()

    def __enter__(self) -> SceneServer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
