"""The live viewer's server: only this machine's names in Host and Origin, garbage costs one log line.

Real clients on loopback and ephemeral ports: http.client, the ``websockets`` client,
and a raw socket for what no well-behaved client sends (a DNS-rebinding handshake,
a malformed frame).
"""

from __future__ import annotations

import asyncio
import base64
import http.client
import logging
import os
import socket

import pytest

from aerialmanip.viz import server as viz_server

websockets = pytest.importorskip("websockets")
from websockets.asyncio.client import connect  # noqa: E402


@pytest.fixture(scope="module")
def meshcat_server():
    with viz_server.MeshcatServer(port=_free_port()) as server:
        yield server


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _get(port: int, host: str, origin: str | None = None) -> int:
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    headers = {"Host": host} if origin is None else {"Host": host, "Origin": origin}
    try:
        connection.request("GET", "/static/", headers=headers)
        return connection.getresponse().status
    finally:
        connection.close()


def _raw_handshake(port: int, host: str, origin: str | None) -> tuple[socket.socket, bytes]:
    """Open a websocket by hand; returns the socket and the response head."""
    key = base64.b64encode(os.urandom(16)).decode()
    lines = [f"GET / HTTP/1.1", f"Host: {host}", "Upgrade: websocket", "Connection: Upgrade",
             f"Sec-WebSocket-Key: {key}", "Sec-WebSocket-Version: 13"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = sock.recv(4096)
        if not chunk:
            break
        head += chunk
    return sock, head


def _server_records(caplog) -> list[logging.LogRecord]:
    return [r for r in caplog.records if r.name.startswith(("aerialmanip.viz", "tornado"))]


@pytest.mark.parametrize("host, origin, refused", [
    ("127.0.0.1:7000", None, False),
    ("localhost:7000", "http://localhost:7000", False),
    ("[::1]:7000", "http://[::1]:7000", False),
    ("LOCALHOST", None, False),
    ("evil.example:7000", "http://evil.example:7000", True),  # DNS rebinding: the page's own name in both
    ("127.0.0.1:7000", "http://evil.example", True),  # another site's page
    ("127.0.0.1:7000", "null", True),  # a sandboxed or file:// page
    ("127.0.0.1.evil.example", None, True),
    (None, None, True),
])
def test_request_refusal_accepts_only_local_names(host, origin, refused):
    headers = {key: value for key, value in (("Host", host), ("Origin", origin)) if value is not None}
    reason = viz_server.request_refusal(headers, frozenset(viz_server.LOCAL_NAMES))
    assert (reason is not None) == refused, reason
    if refused:
        assert "\n" not in reason


def test_a_given_host_is_accepted_besides_the_local_names():
    names = frozenset(viz_server.LOCAL_NAMES) | {"viewer.lab"}
    assert viz_server.request_refusal({"Host": "viewer.lab:7000", "Origin": "http://viewer.lab:7000"}, names) is None
    assert viz_server.request_refusal({"Host": "other.lab:7000"}, names) is not None


def test_http_requests_naming_another_host_are_refused(meshcat_server, caplog):
    port = meshcat_server.port
    assert _get(port, f"127.0.0.1:{port}") == 200
    assert _get(port, f"localhost:{port}") == 200
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert _get(port, f"attacker.example:{port}") == 403
        assert _get(port, f"127.0.0.1:{port}", origin="http://attacker.example") == 403
    refusals = [r for r in _server_records(caplog) if "refused" in r.getMessage()]
    assert len(refusals) == 2 and all(r.exc_info is None for r in refusals)
    assert "attacker.example" in refusals[0].getMessage()


def test_websocket_from_a_rebound_name_is_refused_before_the_upgrade(meshcat_server):
    port = meshcat_server.port
    sock, head = _raw_handshake(port, f"attacker.example:{port}", f"http://attacker.example:{port}")
    sock.close()
    assert head.startswith(b"HTTP/1.1 403"), head[:80]
    sock, head = _raw_handshake(port, f"127.0.0.1:{port}", f"http://127.0.0.1:{port}")
    sock.close()
    assert head.startswith(b"HTTP/1.1 101"), head[:80]


def test_websocket_origin_of_another_site_is_refused_and_the_local_one_gets_the_scene(meshcat_server):
    port = meshcat_server.port

    async def attempt(origin):
        async with connect(f"ws://127.0.0.1:{port}/", origin=origin, open_timeout=5) as ws:
            return ws.state.name

    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        asyncio.run(attempt("http://attacker.example"))
    assert refused.value.response.status_code == 403
    assert asyncio.run(attempt(f"http://localhost:{port}")) == "OPEN"


def test_a_garbage_websocket_message_costs_one_log_line_and_the_server_keeps_serving(meshcat_server, caplog):
    port = meshcat_server.port

    async def send_garbage():
        async with connect(f"ws://127.0.0.1:{port}/", open_timeout=5) as ws:
            await ws.send(b"\x92\xff not json \x00")
            await ws.send('{"data": 12}')
            await ws.send("[1, 2")
            await ws.ping()  # a round trip: the messages above have been handled

    caplog.clear()
    with caplog.at_level(logging.WARNING):
        asyncio.run(send_garbage())
    records = _server_records(caplog)
    assert len(records) == 3, [r.getMessage() for r in records]
    assert all(r.exc_info is None and "ignored a websocket message" in r.getMessage() for r in records)
    assert _get(port, f"127.0.0.1:{port}") == 200


def _masked(first: int, payload: bytes) -> bytes:
    """A client frame (masked, as clients must), payload under 126 bytes."""
    mask = b"\x01\x02\x03\x04"
    return bytes([first, 0x80 | len(payload)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


@pytest.mark.parametrize("frame", [
    _masked(0x81, b"\xff\xfe not utf-8"),  # a text frame that is not UTF-8
    bytes([0x89, 0x80 | 126]) + (200).to_bytes(2, "big") + b"\x00" * 204,  # a ping over 125 bytes
    bytes([0xF1, 0x80]) + b"\x00\x00\x00\x00",  # reserved bits set
    bytes([0x83, 0x80]) + b"\x00\x00\x00\x00",  # reserved opcode
    bytes([0x82, 0xFF]) + (2**62).to_bytes(8, "big") + b"\x00\x00\x00\x00",  # 4 EiB announced
])
def test_a_malformed_websocket_frame_closes_that_connection_without_a_traceback(meshcat_server, caplog, frame):
    port = meshcat_server.port
    caplog.clear()
    with caplog.at_level(logging.DEBUG):
        sock, head = _raw_handshake(port, f"127.0.0.1:{port}", None)
        assert head.startswith(b"HTTP/1.1 101")
        sock.sendall(frame)
        sock.settimeout(3)
        received = b""
        while True:  # the server closes the connection
            try:
                chunk = sock.recv(65536)
            except (ConnectionResetError, socket.timeout):
                break
            if not chunk:
                break
            received += chunk
        sock.close()
    assert _get(port, f"127.0.0.1:{port}") == 200
    tracebacks = [r for r in _server_records(caplog) if r.exc_info is not None or r.levelno >= logging.ERROR]
    assert tracebacks == []
