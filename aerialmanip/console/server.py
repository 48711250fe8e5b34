"""The console server: HTTP page, the state/command websocket and the 3D scene feed.

One ``websockets`` server on one port (127.0.0.1 unless the user asks otherwise):

* ``GET /``: the console page; ``/static/...``: its script and style; ``/viewer/main.min.js``:
  MeshCat's bundled viewer, served from the installed ``meshcat`` package (no CDN);
* ``ws://HOST:PORT/ws``: the versioned JSON protocol (docs/teleop.md): state to every
  client, commands from the operator;
* ``ws://HOST:PORT/scene``: meshcat commands for the page's viewer (binary batches,
  :mod:`aerialmanip.console.scene`).

Every request's Host header must name this machine's loopback (``localhost``,
``127.0.0.1``, ``[::1]``) or the ``--host`` given; websocket Origins must be this
server's own page, scheme, host and port (or absent: programs).  Anything else is
refused with 403: no DNS rebinding, no page of another local server.  Bound beyond
loopback, every request also needs the session's token (``?token=``, or the cookie the
page gets with it; refusals are logged), and ``https=True`` serves TLS with the cached
self-signed certificate of :mod:`aerialmanip.console.tls` (WebXR needs a secure context).  Messages that are not valid JSON objects of a known type with known
fields, finite numbers and the right lengths get ``{"type": "error"}`` and change
nothing; so do messages over MAX_MESSAGE bytes or beyond the rate limit.

The server runs an asyncio loop in a thread of the front-end process; the session runs
in its own process (:class:`aerialmanip.live.session.LiveSession`) and is reached only
through its input queue and a state subscription.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hmac
import http
import http.cookies
import ipaddress
import itertools
import json
import math
import queue
import secrets
import socket
import sys
import threading
import time
import urllib.parse
from pathlib import Path

from ..errors import AerialManipError, ConfigError
from ..live.commands import Control, Setpoint

PROTOCOL = 1
MAX_MESSAGE = 4096  # bytes: a longer message is refused with an error reply
MAX_FRAME = 1 << 16  # bytes: websockets closes the connection (1009) beyond this
RATE = 100.0  # messages/s a client may send on average ...
BURST = 200.0  # ... and at once
SCENE_RATE = 30.0  # Hz of scene updates sent to viewers
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
DEFAULT_PORTS = {"http": 80, "https": 443}
TOKEN_COOKIE = "aerialmanip_token"
STATIC = Path(__file__).parent / "static"
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8"}

VECTOR_FIELDS = {"velocity_W": 3, "p_W": 3, "position_W": 3}
MESSAGES = {
    # type: allowed fields (besides "type" and "protocol")
    "command": {"velocity_W", "yaw_rate", "arm_rate", "frame", "source"},
    "ee_target": {"p_W", "source"},
    "target": {"position_W", "yaw", "arm_target", "source"},
    "hold": set(),
    "takeover": set(),
    "release": set(),
    "failsafe": {"reason"},
    "gripper_close": set(),
    "gripper_open": set(),
    "ping": {"id"},
}
CLIENT_SOURCES = ("ws", "keyboard", "gamepad", "xr")


class MessageError(Exception):
    """A client message that cannot be used; its text goes back in {"type": "error"}."""


def _refuse_constant(name: str):
    raise MessageError(f"{name} is not a number this protocol accepts")


def parse_message(text) -> dict:
    """A client's message as a dict, checked against MESSAGES (raises MessageError)."""
    if isinstance(text, bytes):
        raise MessageError("binary messages are not part of the protocol: send JSON text")
    if len(text.encode("utf-8", "replace")) > MAX_MESSAGE:
        raise MessageError(f"message of {len(text)} characters exceeds {MAX_MESSAGE} bytes")
    try:
        message = json.loads(text, parse_constant=_refuse_constant)
    except MessageError:
        raise
    except (ValueError, RecursionError) as error:
        raise MessageError(f"not JSON: {error}") from None
    if not isinstance(message, dict):
        raise MessageError("a message is a JSON object with a \"type\"")
    kind = message.get("type")
    if not isinstance(kind, str) or kind not in MESSAGES:
        raise MessageError(f"unknown message type {kind!r}: use one of {', '.join(MESSAGES)}")
    if "protocol" in message and message["protocol"] != PROTOCOL:
        raise MessageError(f"protocol {message['protocol']!r} is not supported: this server speaks protocol {PROTOCOL}")
    unknown = set(message) - MESSAGES[kind] - {"type", "protocol"}
    if unknown:
        raise MessageError(f"unknown field(s) for {kind}: {', '.join(sorted(unknown))}")
    for name, value in message.items():
        if value is None and name != "id":  # null is not "missing": a program that sends it has a bug to hear of
            raise MessageError(f"{kind}.{name} is null: give a value of the documented type or leave the field out")
    source = message.get("source", "ws")
    if source not in CLIENT_SOURCES:
        raise MessageError(f"source must be one of {', '.join(CLIENT_SOURCES)}, got {source!r}")
    return message


def setpoint_of(message: dict) -> Setpoint:
    """The Setpoint a command, ee_target or target message asks for (raises MessageError)."""
    kind, source = message["type"], message.get("source", "ws")
    try:
        if kind == "command":
            # A missing field means zero.
            return Setpoint(velocity_W=message.get("velocity_W", (0.0, 0.0, 0.0)), yaw_rate=message.get("yaw_rate", 0.0),
                            arm_rate=message.get("arm_rate"), frame=message.get("frame", "world"), source=source)
        if kind == "ee_target":
            if "p_W" not in message:
                raise MessageError("ee_target needs p_W: [x, y, z] in m")
            return Setpoint(ee_target_W=message["p_W"], source=source)
        return Setpoint(position_W=message.get("position_W"), yaw=message.get("yaw"), arm_target=message.get("arm_target"),
                        source=source)
    except ConfigError as error:
        raise MessageError(str(error)) from None


class TokenBucket:
    """At most ``rate`` messages/s on average and ``burst`` at once."""

    def __init__(self, rate: float = RATE, burst: float = BURST, clock=time.monotonic):
        self.rate, self.burst, self.clock = rate, burst, clock
        self.tokens, self.stamp = burst, clock()

    def take(self) -> bool:
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.rate)
        self.stamp = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


def host_of(header: str | None) -> str | None:
    """The host name of a Host header or of an Origin's authority (brackets and port removed)."""
    if not header:
        return None
    text = header.strip().lower()
    if "://" in text:
        text = text.split("://", 1)[1]
    text = text.split("/", 1)[0]
    if text.startswith("["):
        return text[1:].split("]", 1)[0]
    return text.rsplit(":", 1)[0] if text.count(":") == 1 else text


class HostPolicy:
    """Which Host (and Origin) names a server bound to ``bind`` answers to.

    Always the loopback names.  A ``--host`` other than loopback adds that name; a
    wildcard (0.0.0.0, ::) adds this machine's names and any IP literal (the console
    reached across a network by address).  Never an arbitrary domain name: that is what
    DNS rebinding would send.
    """

    def __init__(self, bind: str):
        self.names = set(LOOPBACK_NAMES) | {host_of(bind)}
        self.wildcard = bind in ("0.0.0.0", "::", "")
        if self.wildcard:
            self.names |= {socket.gethostname().lower(), socket.getfqdn().lower()}

    def certificate_names(self) -> list[str]:
        """The names a certificate for this server covers: these, and for a wildcard this machine's addresses."""
        names = self.names | (set(lan_addresses()) if self.wildcard else set())
        return sorted(names - {"", "0.0.0.0", "::"})  # a wildcard is no address to reach

    def __call__(self, name: str | None) -> bool:
        if name is None:
            return False
        if name in self.names:
            return True
        return self.wildcard and _is_ip_literal(name)


def is_loopback(host: str) -> bool:
    """True for an address or name only this machine reaches (127.0.0.0/8, ::1, localhost)."""
    if host_of(host) == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def lan_addresses() -> list[str]:
    """This machine's addresses on its networks (what a headset on the LAN would open).

    A UDP socket "connected" to a documentation address (RFC 5737/3849) sends nothing; its
    local address is the one the routing table picks.
    """
    found = []
    for family, probe in ((socket.AF_INET, "192.0.2.1"), (socket.AF_INET6, "2001:db8::1")):
        try:
            with socket.socket(family, socket.SOCK_DGRAM) as probe_socket:
                probe_socket.connect((probe, 9))
                address = probe_socket.getsockname()[0]
        except OSError:
            continue
        if not is_loopback(address) and address not in found:
            found.append(address)
    return found


class RefusalLog:
    """Reports requests refused for want of the token: one line, at most every ``every`` s
    (the lines between are counted), so a scan cannot flood the terminal."""

    def __init__(self, log, every: float = 1.0, clock=time.monotonic):
        self.log, self.every, self.clock = log, every, clock
        self.last, self.held = -math.inf, 0

    def refused(self, remote, path: str) -> None:
        now = self.clock()
        if now - self.last < self.every:
            self.held += 1
            return
        where = f"{remote[0]}:{remote[1]}" if isinstance(remote, tuple) and len(remote) >= 2 else str(remote)
        more = f" ({self.held} more refused since)" if self.held else ""
        self.log(f"refused {path} from {where}: no valid token{more}")
        self.last, self.held = now, 0


def _stderr(line: str) -> None:
    print(f"aerialmanip teleop: {line}", file=sys.stderr, flush=True)


def _is_ip_literal(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


class ConsoleServer:
    """The console's HTTP + websocket server, a front end of a :class:`LiveSession`.

    session : the LiveSession (not yet started: the server subscribes to its state).
    robot : the loaded robot (for the scene).  host : the address to bind (127.0.0.1).
    port : the port (0: any free one).  scene : False to skip the 3D feed (programs only).
    https : serve HTTPS and WSS with the cached self-signed certificate (:mod:`.tls`,
    kept in ``tls_dir``).  log : where refusals are reported, one line each (default stderr).

    Bound beyond loopback, every request needs the session's token (``?token=`` in the
    URL, or the cookie the page gets with it): ``self.token``, in ``self.url``.
    """

    def __init__(self, session, robot=None, host: str = "127.0.0.1", port: int = 8765, scene: bool = True,
                 https: bool = False, tls_dir=None, log=None):
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise ConfigError(f"--port must be in 0..65535, got {port!r}")
        self.session = session
        self.robot = robot
        self.host = host
        self.requested_port = port
        self.port: int | None = None
        self.allowed = HostPolicy(host)
        self.beyond_loopback = not is_loopback(host)
        self.token = secrets.token_urlsafe(24) if self.beyond_loopback else None  # printed once, in the URL
        self.tls = bool(https)  # then the page's origin is https://...
        self.certificate = None
        if self.tls:
            from .tls import certificate_for

            self.certificate = certificate_for(self.allowed.certificate_names(), tls_dir)
        self._log = log if log is not None else _stderr
        self._refusals = RefusalLog(self._log)
        self.states = session.subscribe()
        limits = getattr(getattr(session, "options", None), "limits", None)
        self.limits = dataclasses.asdict(limits) if limits is not None else None  # told to every client in "hello"
        self.with_scene = scene
        self.latest: dict | None = None
        self.operator: str | None = None
        self._clients: dict = {}
        self._viewers: set = set()
        self._ids = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._reader: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._stopping = threading.Event()
        self._next_scene = 0.0
        self.scene = None
        self.ended: dict | None = None
        self.starting: dict | None = None  # the session's start, step by step, until its first state

    # -- life ------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The page's URL (with the token when one is needed); a wildcard bind shows this machine's address."""
        host = self.host
        if self.allowed.wildcard:
            host = (lan_addresses() or [socket.gethostname()])[0]
        host = host if ":" not in host else f"[{host}]"
        query = f"?token={self.token}" if self.token else ""
        return f"{'https' if self.tls else 'http'}://{host}:{self.port}/{query}"

    @property
    def description(self) -> str:
        scheme, rest = self.url.split("://", 1)
        address, _, query = rest.partition("/")
        lines = [f"console: {self.url}  (programs: {'wss' if self.tls else 'ws'}://{address}/ws{query})"]
        if self.certificate is not None:
            lines.append(f"TLS certificate (self-signed, {self.certificate.cert_file}): SHA-256 fingerprint "
                         f"{self.certificate.fingerprint}; check it in the browser's certificate details before accepting")
        if self.beyond_loopback:
            lines.append(f"WARNING: serving beyond loopback on {self.host}: whoever has the URL above (its token) "
                         "can fly the vehicle; prefer 127.0.0.1 with ssh -L or adb reverse (docs/teleop.md)")
            if not self.tls:
                lines.append("WARNING: http:// on a network address is not a secure context: browsers offer no WebXR "
                             "there; add --https for a headset on the LAN")
        return "\n".join(lines)

    def start(self, timeout: float = 30.0) -> "ConsoleServer":
        """Bind and serve in a background thread; raises AerialManipError (one line) if it cannot bind."""
        if self.with_scene and self.scene is None:
            from .scene import ConsoleScene

            self.scene = ConsoleScene(self.robot, world=getattr(getattr(self.session, "scenario", None), "world", None))
        self._thread = threading.Thread(target=self._run, name="aerialmanip-console", daemon=True)
        self._thread.start()
        self._ready.wait(timeout)
        if self._error is not None:
            raise AerialManipError(f"cannot serve on {self.host}:{self.requested_port}: {self._error}")
        self._reader = threading.Thread(target=self._read_states, name="aerialmanip-console-states", daemon=True)
        self._reader.start()
        return self

    def stop(self, end_timeout: float = 5.0) -> None:
        """Stop serving.  After the session saved, its ``stopped`` message goes to every
        client first (waited for at most ``end_timeout`` s), then the sockets close (1001)."""
        if getattr(self.session, "saved", None) is not None and self._reader is not None:
            self._reader.join(end_timeout)  # the reader ends once it has queued "stopped" for the loop
        self._stopping.set()
        if self._loop is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._shutdown.set)
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as error:  # reported by start()
            self._error = error
            self._ready.set()

    async def _serve(self) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._shutdown = asyncio.Event()
        context = self.certificate.server_context() if self.certificate is not None else None
        async with serve(self._connection, self.host, self.requested_port, process_request=self._http, ssl=context,
                         max_size=MAX_FRAME, ping_interval=10, ping_timeout=10, compression=None) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._shutdown.wait()

    # -- HTTP ------------------------------------------------------------------------------
    def _http(self, connection, request):
        """Refuse foreign Host and Origin headers; serve the page's files; let /ws and /scene through."""
        host = host_of(request.headers.get("Host"))
        if not self.allowed(host):
            return connection.respond(http.HTTPStatus.FORBIDDEN, f"Host {request.headers.get('Host')!r} is not served here\n")
        path, _, query = request.path.partition("?")
        if self.token is not None and not self._has_token(request, query):
            self._refusals.refused(connection.remote_address, path)
            return connection.respond(http.HTTPStatus.FORBIDDEN,
                                      "this console needs its token: open the URL that aerialmanip teleop printed\n")
        if path in ("/ws", "/scene"):
            origin = request.headers.get("Origin")
            if origin is not None and not self._own_origin(origin):
                return connection.respond(http.HTTPStatus.FORBIDDEN, f"Origin {origin!r} is not this console's page\n")
            return None
        response = self._file(connection, path)
        if self.token is not None and response.status_code == 200:  # the page's later requests carry the cookie
            secure = "; Secure" if self.tls else ""
            response.headers["Set-Cookie"] = f"{TOKEN_COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict{secure}"
        return response

    def _has_token(self, request, query: str) -> bool:
        given = urllib.parse.parse_qs(query).get("token", [])
        cookies = http.cookies.SimpleCookie()
        try:
            cookies.load(request.headers.get("Cookie", ""))
        except http.cookies.CookieError:
            pass
        if TOKEN_COOKIE in cookies:
            given.append(cookies[TOKEN_COOKIE].value)
        return any(hmac.compare_digest(value.encode(), self.token.encode()) for value in given)

    def _own_origin(self, origin: str) -> bool:
        """True for the Origin of this server's own page: its scheme, an allowed host name, its port.

        A page of another web server on this machine (``http://localhost:9999``) or the
        same host under another scheme is another origin, and may not fly the vehicle.
        """
        try:
            parts = urllib.parse.urlsplit(origin.strip().lower())
            port = parts.port
        except ValueError:
            return False
        scheme = "https" if self.tls else "http"
        if parts.scheme != scheme or parts.path not in ("", "/") or parts.query or parts.username or parts.password:
            return False
        return self.allowed(parts.hostname) and (port if port is not None else DEFAULT_PORTS[scheme]) == self.port

    def _file(self, connection, path: str):
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        if path == "/":
            file = STATIC / "index.html"
        elif path == "/viewer/main.min.js":
            file = viewer_script()
        elif path.startswith("/static/") and "/" not in path[len("/static/"):] and not path.endswith("/static/"):
            file = STATIC / path[len("/static/"):]
        else:
            file = None
        if file is None or not file.is_file():
            return connection.respond(http.HTTPStatus.NOT_FOUND, "not found\n")
        body = file.read_bytes()
        headers = Headers([("Content-Type", CONTENT_TYPES.get(file.suffix, "application/octet-stream")),
                           ("Content-Length", str(len(body))), ("Cache-Control", "no-cache"),
                           ("X-Content-Type-Options", "nosniff"), ("Connection", "close")])
        return Response(200, "OK", headers, body)

    # -- websockets --------------------------------------------------------------------------
    async def _connection(self, websocket) -> None:
        path = websocket.request.path.split("?", 1)[0]
        if path == "/scene":
            await self._viewer(websocket)
        elif path == "/ws":
            await self._client(websocket)
        else:
            await websocket.close(1008, "unknown path")

    async def _viewer(self, websocket) -> None:
        if self.scene is None:
            await websocket.close(1008, "this console serves no scene")
            return
        await websocket.send(self.scene.feed.whole_scene())
        self._viewers.add(websocket)
        try:
            await websocket.wait_closed()
        finally:
            self._viewers.discard(websocket)

    async def _client(self, websocket) -> None:
        from websockets.exceptions import ConnectionClosed

        client_id = f"ws:{next(self._ids)}"
        bucket = TokenBucket()
        self._clients[websocket] = client_id
        warned_rate = 0.0
        try:
            await websocket.send(json.dumps({"type": "hello", "protocol": PROTOCOL, "client": client_id,
                                             "operator": self.operator, "messages": sorted(MESSAGES),
                                             "limits": self.limits}))
            if self.starting is not None and self.latest is None:
                await websocket.send(json.dumps(self.starting))
            async for text in websocket:
                if not bucket.take():
                    if time.monotonic() - warned_rate > 1.0:
                        warned_rate = time.monotonic()
                        await _error(websocket, f"rate limit: at most {RATE:g} messages/s (burst {BURST:g}); message dropped")
                    continue
                try:
                    reply = self._handle(client_id, parse_message(text))
                except (MessageError, AerialManipError) as error:
                    reply = {"type": "error", "message": str(error)}
                if reply is not None:
                    await websocket.send(json.dumps(reply))
        except ConnectionClosed:  # the client went away: the session goes on
            pass
        finally:
            self._clients.pop(websocket, None)
            self.session.send(client_id, Control("release", reason="websocket closed"))

    def _handle(self, client_id: str, message: dict) -> dict | None:
        kind = message["type"]
        if kind == "ping":
            return {"type": "pong", "id": message.get("id"), "t": self.latest["t"] if self.latest else 0.0}
        if kind in ("hold", "takeover", "release", "failsafe", "gripper_close", "gripper_open"):
            if kind in ("release", "failsafe") and self.operator != client_id:
                holder = f"{self.operator} has control" if self.operator else "nobody has control"
                raise MessageError(f"{kind} is the operator's: {holder}, not {client_id}; nothing changed")
            if kind == "takeover":
                self.operator = client_id  # until the session's next state says otherwise
            self._send(client_id, Control(kind, reason=str(message.get("reason", ""))[:200]))
            return None
        setpoint = setpoint_of(message)
        n_arm = len(self.latest["q_arm"]) if self.latest else None
        for name in ("arm_rate", "arm_target"):
            value = getattr(setpoint, name)
            if value is not None and n_arm is not None and len(value) != n_arm:
                raise MessageError(f"{name} has {len(value)} entries, the arm has {n_arm} joints")
        if self.operator not in (None, client_id):
            raise MessageError(f"{self.operator} has control: watch, or send {{\"type\": \"takeover\"}}")
        self.operator = client_id
        self._send(client_id, setpoint)
        return None

    def _send(self, client_id: str, message) -> None:
        if not self.session.send(client_id, message):
            raise MessageError("the session's input queue is full; message dropped")

    # -- state -----------------------------------------------------------------------------
    def progress(self, event: dict) -> None:
        """A step of the session's start (:meth:`LiveSession.start`'s ``progress``), told to
        every client as ``{"type": "starting", "step", "steps", "stage", "elapsed"}``."""
        self.starting = {"type": "starting", **{key: event[key] for key in ("step", "steps", "stage", "elapsed")}}
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(self._on_state, self.starting)
            except RuntimeError:  # the loop closed meanwhile
                pass

    def _read_states(self) -> None:
        """Forward the session's snapshots to the loop (a blocking queue read, off the loop)."""
        while not self._stopping.is_set():
            try:
                state = self.states.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError, ValueError):
                return
            loop = self._loop
            if loop is None or loop.is_closed():
                return
            try:
                loop.call_soon_threadsafe(self._on_state, state)
            except RuntimeError:
                return
            if state.get("type") == "stopped":
                self.ended = state
                return

    def _on_state(self, state: dict) -> None:
        from websockets.asyncio.server import broadcast

        if state.get("type") == "state":
            self.latest = state
            self.operator = state["operator"]
        broadcast(_writable(self._clients), json.dumps(state))
        if self.scene is not None and self._viewers and state.get("type") == "state":
            now = time.monotonic()
            if now >= self._next_scene:
                self._next_scene = now + 1.0 / SCENE_RATE
                broadcast(_writable(self._viewers), self.scene.update(state))


def _writable(connections) -> list:
    """The connections a broadcast may write to: not those whose socket is already lost.

    A page that closes can reset its TCP connection before websockets learns of it; asyncio
    then prints "socket.send() raised exception." for every further write.
    """
    return [connection for connection in connections
            if connection.transport is not None and not connection.transport.is_closing()]


async def _error(websocket, message: str) -> None:
    await websocket.send(json.dumps({"type": "error", "message": message}))


def viewer_script() -> Path:
    """MeshCat's bundled viewer (three.js r132), from the installed meshcat package."""
    import meshcat

    return Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"

