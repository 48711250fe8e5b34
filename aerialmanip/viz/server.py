"""MeshCat's web and ZeroMQ server in a background thread, bound to 127.0.0.1.
"""

from __future__ import annotations

import errno
import json
import logging
import socket
import threading
from urllib.parse import urlsplit

from ..errors import AerialManipError, ConfigError
from .scene import _meshcat

LOOPBACK = "127.0.0.1"
"""The only address the live viewer listens on."""

DEFAULT_PORT = 7000
"""First web port tried when none is given (MeshCat's default); the next free one is taken."""

LOCAL_NAMES = ("localhost", "127.0.0.1", "::1")
"""Host names the viewer answers to when no other host was given (a DNS-rebinding page has another name)."""

MAX_MESSAGE_BYTES = 8 * 2**20
"""Largest websocket message accepted from a browser (MeshCat only sends back screenshots), bytes."""

log = logging.getLogger("aerialmanip.viz.server")


def _host_name(value: str) -> str:
    """The name part of a Host header or an Origin's netloc, lower case, without port or brackets."""
    value = value.strip().lower()
    if value.startswith("["):  # [::1]:7000
        return value[1:].split("]", 1)[0]
    if value.count(":") == 1:
        return value.split(":", 1)[0]
    return value


def request_refusal(headers, allowed_names) -> str | None:
    """Why a request with these HTTP headers is refused, or None when it is accepted.

    The Host header must name this machine (:data:`LOCAL_NAMES`, or the host the
    server was given): a page of another site whose name was re-pointed at
    127.0.0.1 (DNS rebinding) sends its own name.  An Origin header, which browsers
    send with every websocket, must be ``http://`` one of those names too.  Clients
    that send no Origin (not browsers) are accepted.
    """
    host = headers.get("Host")
    if host is None or _host_name(host) not in allowed_names:
        return f"Host header {_shorten(host)!r} is not one of {sorted(allowed_names)}"
    origin = headers.get("Origin")
    if origin is not None:
        parts = urlsplit(origin.strip())
        if parts.scheme not in ("http", "https") or _host_name(parts.netloc) not in allowed_names:
            return f"Origin {_shorten(origin)!r} is not http:// one of {sorted(allowed_names)}"
    return None


def _shorten(text, limit: int = 80):
    if text is None:
        return None
    text = str(text)
    return text if len(text) <= limit else text[:limit] + "..."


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

    class LocalRequestsOnly:
        """Refuse (403, one log line) requests whose Host or Origin is not this machine's.

        In ``prepare``, which tornado runs before serving a file or upgrading to a
        websocket: tornado 6.6 skips ``check_origin`` when Origin matches Host, which
        is exactly what a DNS-rebinding page sends.
        """

        def prepare(self):
            refusal = request_refusal(self.request.headers, self.application.settings["allowed_names"])
            if refusal is not None:
                log.warning("refused %s %s from %s: %s", self.request.method, _shorten(self.request.path),
                            self.request.remote_ip, refusal)
                self.set_status(403)
                self.finish("forbidden: " + refusal)

    class LocalStaticFileHandler(LocalRequestsOnly, zmqserver.StaticFileHandlerNoCache):
        pass

    class QuietWebSocketHandler(LocalRequestsOnly, zmqserver.WebSocketHandler):
        """meshcat's handler without its prints to stderr on every browser connection,
        and with one log line (not a traceback) for a message it cannot use."""

        def check_origin(self, origin):  # prepare() has checked it
            return True

        def on_message(self, message):
            # meshcat's page answers a capture_image command with {"data": "data:image/png;base64,..."}
            try:
                data = json.loads(message)
                image = data["data"]
                if not (isinstance(image, str) and "," in image):
                    raise ValueError("no image data URL")
                self.bridge.send_image(image)
            except Exception as error:  # anything a browser (or anyone on this machine) sends
                log.warning("ignored a websocket message from %s (%d bytes): %s: %s", self.request.remote_ip,
                            len(message), error.__class__.__name__, _shorten(error))

        def open(self):
            self.bridge.websocket_pool.add(self)
            self.bridge.send_scene(self)

        def on_close(self):
            self.bridge.websocket_pool.discard(self)

    class LoopbackBridge(ZMQWebSocketBridge):
        http_server = None
        pending_zmq = None
        bind_address = LOOPBACK
        allowed_names = frozenset(LOCAL_NAMES)

        def make_app(self):
            app = super().make_app()
            for rule in app.wildcard_router.rules:
                if rule.target is zmqserver.WebSocketHandler:
                    rule.target = QuietWebSocketHandler
                elif rule.target is zmqserver.StaticFileHandlerNoCache:
                    rule.target = LocalStaticFileHandler
            app.settings["allowed_names"] = self.allowed_names
            app.settings["websocket_max_message_size"] = MAX_MESSAGE_BYTES
            listen = app.listen

            def listen_on_loopback(port, address=None, **kwargs):
                self.http_server = listen(port, address=self.bind_address, **kwargs)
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


def _port_is_free(port: int, address: str = LOOPBACK) -> bool:
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as tornado does
        try:
            probe.bind((address, port))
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
    host : the address to serve on and the one other name requests may carry in their
        Host and Origin headers (None: 127.0.0.1, answering only to :data:`LOCAL_NAMES`).
    A busy port raises :class:`AerialManipError` naming it.  Use as a context manager,
    or call :meth:`close`.  Attributes: ``port``, ``web_url``
    (``http://127.0.0.1:PORT/static/``), ``zmq_url``.  Requests naming another host
    are refused with 403 and one log line (see :func:`request_refusal`).
    """

    def __init__(self, port: int | None = None, host: str | None = None):
        self.host = LOOPBACK if host is None else str(host)
        self.allowed_names = frozenset(LOCAL_NAMES) | ({_host_name(self.host)} if host is not None else set())
        if port is None:
            port = next((p for p in range(DEFAULT_PORT, DEFAULT_PORT + 100) if _port_is_free(p, self.host)), None)
            if port is None:
                raise AerialManipError(f"no free port on {self.host} from {DEFAULT_PORT} to {DEFAULT_PORT + 99}: choose one with --port")
        self.port = _check_port(port)
        self._bridge = None
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._lock = threading.Lock()
        self._abandoned = False
        self._thread = threading.Thread(target=self._run, name=f"meshcat-server-{self.port}", daemon=True)
        self._thread.start()
        try:
            started = self._ready.wait(30)
        except BaseException:  # Ctrl-C while it starts: it must not serve on, holding the port, after us
            self._abandon()
            raise
        if not started:
            self._abandon()
            raise AerialManipError("MeshCat's server did not start within 30 s")
        if self._error is not None:
            error, self._error = self._error, None
            if isinstance(error, OSError) and error.errno == errno.EADDRINUSE:
                raise AerialManipError(f"port {self.port} on {self.host} is already in use: choose another with --port") from None
            if isinstance(error, OSError):
                raise AerialManipError(f"cannot listen on {self.host}:{self.port}: {error.strerror or error}") from None
            raise AerialManipError(f"MeshCat's server failed to start: {error.__class__.__name__}: {error}") from None
        shown = f"[{self.host}]" if ":" in self.host else self.host
        self.web_url = f"http://{shown}:{self.port}/static/"
        self.zmq_url = self._bridge.zmq_url

    def _run(self) -> None:
        import asyncio

        logging.getLogger("tornado.access").setLevel(logging.ERROR)  # no line per 404 (favicon.ico)

        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        bridge = None
        try:
            Bridge = _bridge_class()
            bridge = Bridge.__new__(Bridge)
            bridge.bind_address, bridge.allowed_names = self.host, self.allowed_names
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
        with self._lock:  # against _abandon: either it sees the bridge and stops it, or this thread sees it
            abandoned = self._abandoned
            if not abandoned:
                self._bridge = bridge
        self._ready.set()
        try:
            if not abandoned:
                bridge.ioloop.start()
        finally:
            bridge.close_sockets()
            bridge.ioloop.close(all_fds=False)

    def _abandon(self) -> None:
        """Stop the server whether or not it has started (its starter is leaving)."""
        with self._lock:
            self._abandoned = True
        self.close()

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
