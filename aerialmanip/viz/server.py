"""MeshCat's web and ZeroMQ server in a background thread, bound to 127.0.0.1.
"""

from __future__ import annotations

import errno
import socket
import threading

from ..errors import AerialManipError, ConfigError
from .scene import _meshcat

LOOPBACK = "127.0.0.1"
"""The only address the live viewer listens on."""

DEFAULT_PORT = 7000
"""First web port tried when none is given (MeshCat's default); the next free one is taken."""


def _bridge_class():
    """meshcat 0.3.2's server, bound to 127.0.0.1 for both its sockets.

    ``ZMQWebSocketBridge`` binds its ZeroMQ socket to its ``host`` (127.0.0.1 by
    default) but starts its web server with ``app.listen(port)``, which tornado binds
    to every interface (0.0.0.0).  Here ``listen`` always gets ``address="127.0.0.1"``,
    and ZeroMQ binds a free port on 127.0.0.1 (``tcp://127.0.0.1:*``).
    """
    import zmq

    _meshcat()
    import meshcat.servers.zmqserver as zmqserver
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class QuietWebSocketHandler(zmqserver.WebSocketHandler):
        """meshcat's handler without its prints to stderr on every browser connection."""

        def open(self):
            self.bridge.websocket_pool.add(self)
            self.bridge.send_scene(self)

        def on_close(self):
            self.bridge.websocket_pool.discard(self)

    class LoopbackBridge(ZMQWebSocketBridge):
        http_server = None
        pending_zmq = None

        def make_app(self):
            app = super().make_app()
            for rule in app.wildcard_router.rules:
                if rule.target is zmqserver.WebSocketHandler:
                    rule.target = QuietWebSocketHandler
            listen = app.listen

            def listen_on_loopback(port, address=None, **kwargs):
                self.http_server = listen(port, address=LOOPBACK, **kwargs)
                return self.http_server

            app.listen = listen_on_loopback
            return app

        def setup_zmq(self, url):
            zmq_socket, zmq_stream, _ = super().setup_zmq(url)
            self.pending_zmq = (zmq_socket, zmq_stream)
            return zmq_socket, zmq_stream, zmq_socket.getsockopt(zmq.LAST_ENDPOINT).decode()

        def close_sockets(self):
            if self.http_server is not None:
                self.http_server.stop()
            for websocket in list(self.websocket_pool):
                websocket.close()
            if self.pending_zmq is not None:
                zmq_socket, zmq_stream = self.pending_zmq
                zmq_stream.close(linger=0)
                zmq_socket.close(linger=0)

    return LoopbackBridge


def _port_is_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as tornado does
        try:
            probe.bind((LOOPBACK, port))
        except OSError:
            return False
    return True


def _check_port(port) -> int:
    try:
        number = int(port)
        whole = not isinstance(port, bool) and float(port) == number
    except (TypeError, ValueError):
        whole = False
    if not whole or not 1 <= number <= 65535:
        raise ConfigError(f"port must be a whole number from 1 to 65535, got {port!r}")
    return number


class MeshcatServer:
    """MeshCat's web and ZeroMQ server in a background thread of this process, on 127.0.0.1 only.

    port : the web port; None takes the first free one from :data:`DEFAULT_PORT` up.
    A busy port raises :class:`AerialManipError` naming it.  Use as a context manager,
    or call :meth:`close`.  Attributes: ``port``, ``web_url``
    (``http://127.0.0.1:PORT/static/``), ``zmq_url``.
    """

    def __init__(self, port: int | None = None):
        if port is None:
            port = next((p for p in range(DEFAULT_PORT, DEFAULT_PORT + 100) if _port_is_free(p)), None)
            if port is None:
                raise AerialManipError(f"no free port on {LOOPBACK} from {DEFAULT_PORT} to {DEFAULT_PORT + 99}: choose one with --port")
        self.port = _check_port(port)
        self._bridge = None
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"meshcat-server-{self.port}", daemon=True)
        self._thread.start()
        if not self._ready.wait(30):
            raise AerialManipError("MeshCat's server did not start within 30 s")
        if self._error is not None:
            error, self._error = self._error, None
            if isinstance(error, OSError) and error.errno == errno.EADDRINUSE:
                raise AerialManipError(f"port {self.port} on {LOOPBACK} is already in use: choose another with --port") from None
            if isinstance(error, OSError):
                raise AerialManipError(f"cannot listen on {LOOPBACK}:{self.port}: {error.strerror or error}") from None
            raise AerialManipError(f"MeshCat's server failed to start: {error.__class__.__name__}: {error}") from None
        self.web_url = f"http://{LOOPBACK}:{self.port}/static/"
        self.zmq_url = self._bridge.zmq_url

    def _run(self) -> None:
        import asyncio
        import logging

        logging.getLogger("tornado.access").setLevel(logging.ERROR)  # no line per 404 (favicon.ico)

        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        bridge = None
        try:
            Bridge = _bridge_class()
            bridge = Bridge.__new__(Bridge)
            try:
                Bridge.__init__(bridge, zmq_url=f"tcp://{LOOPBACK}:*", host=LOOPBACK, port=self.port)
            except BaseException:
                bridge.close_sockets()
                raise
        except BaseException as error:  # reported by __init__ in the caller's thread
            self._error = error
            self._ready.set()
            loop.close()
            return
        self._bridge = bridge
        self._ready.set()
        try:
            bridge.ioloop.start()
        finally:
            bridge.close_sockets()
            bridge.ioloop.close(all_fds=False)

    def close(self) -> None:
        """Stop serving and release the port (waits up to 5 s)."""
        bridge, self._bridge = self._bridge, None
        if bridge is None:
            return
        bridge.ioloop.add_callback(bridge.ioloop.stop)
        self._thread.join(5)

    def __enter__(self) -> "MeshcatServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
