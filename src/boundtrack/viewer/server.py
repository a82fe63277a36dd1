"""The live viewer: a scene served at http://127.0.0.1:PORT/ from a thread of this process.

The socket is bound to 127.0.0.1 only; requests naming another host and WebSocket connections from
another origin are refused; SIGINT and SIGTERM stop it and release the port.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import sys
import threading
import time
import webbrowser
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from ..errors import InputError, ViewerError
from ..sim.run import Run
from .page import VIEWER_JS, render_page
from .scene import Scene, as_scene, export_html

#: The only address the live viewer listens on.
HOST = "127.0.0.1"
#: First port tried when none is given (meshcat's own default); busy ports move on by one.
DEFAULT_PORT = 7000
PORT_ATTEMPTS = 100


def _bind(port: int | None) -> list[socket.socket]:
    from tornado.netutil import bind_sockets

    if port is not None and not (isinstance(port, int) and 0 <= port <= 65535):
        raise InputError(f"port must be an integer in 0..65535 (0: any free port), got {port!r}")
    candidates = [port] if port is not None else range(DEFAULT_PORT, DEFAULT_PORT + PORT_ATTEMPTS)
    last: OSError | None = None
    for p in candidates:
        try:
            return bind_sockets(p, address=HOST, family=socket.AF_INET)
        except OSError as exc:
            last = exc
    if port is not None:
        raise InputError(
            f"cannot listen on {HOST}:{port} ({last}); choose another port (--port N, or --port 0 "
            "for any free one)"
        )
    raise InputError(
        f"no free port on {HOST} in {DEFAULT_PORT}..{DEFAULT_PORT + PORT_ATTEMPTS - 1} ({last}); "
        "pass a port (--port N, or --port 0 for any free one)"
    )


def _handlers() -> tuple[type, type, type]:
    import tornado.web
    import tornado.websocket

    class Guard:
        """Refuse requests addressed to another host name (DNS rebinding)."""

        server: ReplayServer

        def initialize(self, server: ReplayServer) -> None:
            self.server = server

        def prepare(self) -> None:
            if self.request.host.lower() not in self.server.allowed_hosts:  # type: ignore[attr-defined]
                raise tornado.web.HTTPError(403, reason="use http://127.0.0.1:PORT/")

        def set_default_headers(self) -> None:
            self.set_header("Cache-Control", "no-store")  # type: ignore[attr-defined]
            self.set_header("X-Content-Type-Options", "nosniff")  # type: ignore[attr-defined]

    class Page(Guard, tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.write(self.server.page)

    class Script(Guard, tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Content-Type", "application/javascript; charset=utf-8")
            self.write(self.server.viewer_js)

    class SceneSocket(Guard, tornado.websocket.WebSocketHandler):
        def check_origin(self, origin: str) -> bool:
            return origin.lower() in self.server.allowed_origins

        def open(self, *args: str, **kwargs: str) -> None:
            self.server._clients.add(self)
            for message in self.server.scene.messages():
                if not self.send(message):
                    break  # the page left during the first scene push

        def send(self, message: bytes) -> bool:
            """Queue ``message``; False when the page has gone (a closed tab is no error)."""
            try:
                written = self.write_message(message, binary=True)
            except tornado.websocket.WebSocketClosedError:
                self.server._clients.discard(self)
                return False
            written.add_done_callback(_page_gone_is_quiet)
            return True

        def on_message(self, message: str | bytes) -> None:
            pass  # the page only answers image captures, which a replay never asks for

        def on_close(self) -> None:
            self.server._clients.discard(self)

    return Page, Script, SceneSocket


def _page_gone_is_quiet(written: Any) -> None:
    """Done-callback of a queued message: a page that closed mid-write is not an error (the
    exception is retrieved, so asyncio logs nothing); any other failure is raised, and logged."""
    import tornado.iostream
    import tornado.websocket

    if written.cancelled():
        return
    exc = written.exception()
    gone = (tornado.websocket.WebSocketClosedError, tornado.iostream.StreamClosedError)
    if exc is not None and not isinstance(exc, gone):
        raise exc


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """While inside, SIGINT and SIGTERM raise KeyboardInterrupt (main thread only).

    SIGINT is set even when the process started with it ignored (a shell's background job), so
    Ctrl-C or ``kill -INT`` always stops the viewer; the previous handlers come back on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_term(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = {
        signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
        signal.SIGTERM: signal.signal(signal.SIGTERM, on_term),
    }
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


class ReplayServer:
    """Serves a :class:`Scene` at ``http://127.0.0.1:PORT/`` from a thread until :meth:`close`.

    The socket is bound to 127.0.0.1 only. ``port=None`` tries 7000, 7001, ...; ``port=0`` takes
    any free port. Use as a context manager, or call :meth:`serve` to block until Ctrl-C.
    """

    def __init__(self, scene: Scene, port: int | None = None) -> None:
        self.scene = scene
        sockets = _bind(port)
        self.host = HOST
        self.port = int(sockets[0].getsockname()[1])
        self.url = f"http://{HOST}:{self.port}/"
        self.allowed_hosts = {f"{HOST}:{self.port}", f"localhost:{self.port}"}
        self.allowed_origins = {f"http://{h}" for h in self.allowed_hosts}
        self.page = render_page([], scene.title, scene.legend, live=True, meta=scene.info())
        self.viewer_js = VIEWER_JS.read_bytes()
        self._clients: set[Any] = set()
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(
            target=self._run, args=(sockets,), name=f"boundtrack-viewer-{self.port}", daemon=True
        )
        self._thread.start()
        if not self._ready.wait(10.0) or self._error is not None:
            self.close()
            for s in sockets:
                s.close()
            raise ViewerError(f"the viewer could not start on {self.url}: {self._error}")
        scene.recorder.web_url = self.url
        scene.recorder.add_listener(self._forward)

    # server thread ------------------------------------------------------------------------
    def _run(self, sockets: list[socket.socket]) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._serve(sockets))
        except BaseException as exc:  # reported to the constructor, or ends the thread
            self._error = exc
            self._ready.set()
        finally:
            for s in sockets:
                s.close()
            self._loop.close()

    async def _serve(self, sockets: list[socket.socket]) -> None:
        import tornado.httpserver
        import tornado.web

        page, script, ws = _handlers()
        app = tornado.web.Application(
            [
                (r"/", page, {"server": self}),
                (r"/main\.min\.js", script, {"server": self}),
                (r"/ws", ws, {"server": self}),
            ],
            log_function=lambda handler: None,
            websocket_max_message_size=1 << 20,
        )
        http = tornado.httpserver.HTTPServer(app)
        self._stop = asyncio.Event()
        http.add_sockets(sockets)
        self._ready.set()
        try:
            await self._stop.wait()
        finally:
            http.stop()  # closes the listening sockets
            for client in list(self._clients):
                client.close()
            try:
                await asyncio.wait_for(http.close_all_connections(), 2.0)
            except TimeoutError:
                pass

    def _broadcast(self, message: bytes) -> None:
        for client in list(self._clients):
            client.send(message)

    def _forward(self, message: bytes) -> None:
        try:
            self._loop.call_soon_threadsafe(self._broadcast, message)
        except RuntimeError:  # the loop is closed: the server has stopped
            pass

    # caller's side ------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._thread.is_alive() and not self._closed

    @property
    def clients(self) -> int:
        """Pages connected right now."""
        return len(self._clients)

    def close(self, timeout: float = 10.0) -> None:
        """Stop serving and release the port (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.scene.recorder.remove_listener(self._forward)
        stop = self._stop
        if stop is not None and self._thread.is_alive():
            try:
                self._loop.call_soon_threadsafe(stop.set)
            except RuntimeError:
                pass
        self._thread.join(timeout)

    def serve(self, duration: float | None = None) -> None:
        """Block until Ctrl-C (or ``duration`` [s] has passed), then close.

        SIGTERM stops it like Ctrl-C when called from the main thread. KeyboardInterrupt is
        passed on to the caller after the server has closed.
        """
        deadline = None if duration is None else time.monotonic() + max(float(duration), 0.0)
        try:
            with _stop_on_signals():
                while self._thread.is_alive():
                    wait = 0.25 if deadline is None else min(0.25, deadline - time.monotonic())
                    if wait <= 0:
                        break
                    self._thread.join(wait)
        finally:
            self.close()

    def __enter__(self) -> ReplayServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def replay(
    run: Run | Scene | str | os.PathLike[str],
    *,
    port: int | None = None,
    block: bool = True,
    serve_for: float | None = None,
    open_browser: bool = False,
    stream: IO[str] | None = None,
    **options: Any,
) -> ReplayServer:
    """Serve the replay of ``run`` at ``http://127.0.0.1:PORT/`` and print the URL.

    With ``block`` (the default) it serves until Ctrl-C (or for ``serve_for`` [s]) and returns
    the closed server; otherwise it returns the running :class:`ReplayServer` (close it, or use
    it as a context manager). ``options`` are those of :func:`build_scene`. The server listens on
    127.0.0.1 only and never waits for a browser to connect.
    """
    scene = as_scene(run, options)
    server = ReplayServer(scene, port=port)
    out = sys.stdout if stream is None else stream
    name = scene.robot.name
    if not block:
        print(f"boundtrack viewer: {name} replay at {server.url} (until closed)", file=out,
              flush=True)
        if open_browser:
            _open(server.url)
        return server
    stop = "press Ctrl-C to stop" if serve_for is None else f"for {serve_for:g} s"
    try:
        with _stop_on_signals():  # before the URL is out: a signal then always stops it cleanly
            print(f"boundtrack viewer: {name} replay at {server.url} ({stop})", file=out,
                  flush=True)
            if open_browser:
                _open(server.url)
            server.serve(serve_for)
    except KeyboardInterrupt:
        print("boundtrack viewer: stopped", file=out, flush=True)
    finally:
        server.close()
    return server


def _open(url: str) -> None:
    webbrowser.open(url, new=2)


def show_run(
    run: Run | str | os.PathLike[str],
    *,
    html: str | os.PathLike[str] | None = None,
    stream: IO[str] | None = None,
    **options: Any,
) -> Path | None:
    """Show a run when a command is done: write ``html`` if given, else serve it until Ctrl-C.

    ``options`` are those of :func:`replay` (port, serve_for, open_browser) and
    :func:`build_scene`. Returns the HTML path when one was written.
    """
    out = sys.stdout if stream is None else stream
    if html is not None:
        scene_opts = {k: v for k, v in options.items() if k not in _SERVE_OPTIONS}
        path = export_html(run, html, **scene_opts)
        print(f"boundtrack viewer: wrote {path} (open it in a browser; it works offline)",
              file=out, flush=True)
        return path
    replay(run, stream=out, **options)
    return None


_SERVE_OPTIONS = {"port", "block", "serve_for", "open_browser"}
