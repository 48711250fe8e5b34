"""The console server with a real ``websockets`` client: state stream, commands, failsafe,
bad input, one operator, Host and Origin checks, loopback only.

One live session (its own process) and one server on an ephemeral port serve the whole
module.  Times are the session's simulated time (the ``t`` of its states): the
machine's load changes how fast they come, not what they say.
"""

from __future__ import annotations

import asyncio
import contextlib
import http.client
import json
import re
from pathlib import Path

import numpy as np
import pytest

CONTROL_DT = 1e-3  # s, the live scenario's control period


@contextlib.contextmanager
def served(record, scenario=None):
    """A live session (its own process) of ``scenario`` (None: the hover) behind a console
    server on an ephemeral loopback port; yields the server."""
    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.session import LiveSession

    session = LiveSession(scenario, record=record, quiet=True)
    server = ConsoleServer(session, aerialmanip.load(), port=0)
    server.start()
    session.start()
    try:
        yield server
    finally:
        server.stop()
        session.stop()


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    with served(tmp_path_factory.mktemp("teleop") / "rec") as server:
        yield server


def run(coroutine, timeout=60.0):
    return asyncio.run(asyncio.wait_for(coroutine, timeout))


async def connect(console, **kwargs):
    from websockets.asyncio.client import connect as ws_connect

    websocket = await ws_connect(f"ws://127.0.0.1:{console.port}/ws", **kwargs)
    hello = json.loads(await websocket.recv())
    assert hello["type"] == "hello" and hello["protocol"] == 1
    assert hello["limits"]["stale_timeout"] == 0.5 and len(hello["limits"]["max_speed_W"]) == 3
    return websocket, hello["client"]


async def next_of(websocket, kind, predicate=lambda m: True, limit=2000):
    for _ in range(limit):
        message = json.loads(await websocket.recv())
        if message["type"] == kind and predicate(message):
            return message
    raise AssertionError(f"no {kind} message within {limit}")


async def command_for(websocket, duration, **fields):
    """Send a command every 50 ms of session time for ``duration`` s; the last state seen."""
    state = await next_of(websocket, "state")
    end, next_send = state["t"] + duration, state["t"]
    while state["t"] < end:
        if state["t"] >= next_send:
            await websocket.send(json.dumps({"type": "command", **fields}))
            next_send += 0.05
        state = await next_of(websocket, "state")
    return state


def test_state_streams_at_50_hz_or_more_with_every_field(console):
    async def scenario():
        websocket, _ = await connect(console)
        async with websocket:
            states = [await next_of(websocket, "state") for _ in range(40)]
        return states

    states = run(scenario())
    fields = {"t", "p_WB", "quat_WB", "v_W", "q_arm", "p_ee_W", "F_hat_W", "F_true_W", "T_hat_B", "T_true_B",
              "rotor_thrusts", "mode", "rtf"}
    assert fields <= set(states[0])
    assert np.max(np.diff([s["t"] for s in states])) <= 1 / 50 + 1e-9
    assert np.linalg.norm(states[-1]["quat_WB"]) == pytest.approx(1.0)


def test_velocity_command_moves_the_vehicle_and_failsafe_brakes_it(console):
    async def scenario():
        websocket, me = await connect(console)
        async with websocket:
            await websocket.send(json.dumps({"type": "takeover"}))
            start = await next_of(websocket, "state", lambda s: s["operator"] == me)
            moving = await command_for(websocket, 1.5, velocity_W=[0.8, 0.0, 0.0], source="ws")
            failsafe = await next_of(websocket, "state", lambda s: s["mode"] == "failsafe")
            after = [await next_of(websocket, "state") for _ in range(int(2.0 * 60))]
        return start, moving, failsafe, after

    start, moving, failsafe, after = run(scenario())
    assert moving["mode"] == "flying" and moving["source"] == "ws"
    assert moving["p_WB"][0] - start["p_WB"][0] > 0.4  # 0.8 m/s for 1.5 s, after the 0.4 s ramp
    assert moving["v_W"][0] == pytest.approx(0.8, abs=0.15)
    # failsafe 0.5 s (PX4's COM_RC_LOSS_T) after the last input, at the next control tick
    assert 0.5 < failsafe["mode_since"] - failsafe["input_t"] <= 0.5 + CONTROL_DT + 1e-9
    slow = [s for s in after if s["t"] <= failsafe["mode_since"] + 2.0]
    assert slow and np.linalg.norm(slow[-1]["v_W"]) < 0.05
    assert abs(after[-1]["p_WB"][2] - 1.5) < 0.05


@pytest.mark.parametrize("text, problem", [
    ("garbage", "not JSON"),
    ("[1, 2]", "JSON object"),
    ('{"type": "launch"}', "unknown message type"),
    ('{"type": "command", "velocity_W": [NaN, 0, 0]}', "NaN"),
    ('{"type": "command", "velocity_W": [1e400, 0, 0]}', "finite"),
    ('{"type": "command", "velocity_W": ["1", 0, 0]}', "numbers"),
    ('{"type": "command", "velocity_W": [1, 0]}', "3 numbers"),
    ('{"type": "command", "yaw_rate": true}', "number"),
    ('{"type": "command", "arm_rate": [1, 2, 3]}', "3 entries"),
    ('{"type": "command", "warp": 9}', "unknown field"),
    ('{"type": "command", "source": "mavlink"}', "source"),
    ('{"type": "command", "protocol": 2}', "protocol"),
    ('{"type": "ee_target"}', "p_W"),
    ('{"type": "command", "velocity_W": null}', "velocity_W"),
    ('{"type": "command", "yaw_rate": null}', "yaw_rate"),
    ('{"type": "target", "position_W": null}', "position_W"),
    ('{"type": "ee_target", "p_W": null}', "p_W"),
    ('{"type": "command", "pad": "' + "x" * 5000 + '"}', "exceeds"),
])
def test_bad_messages_are_answered_and_the_session_goes_on(console, text, problem):
    async def scenario():
        websocket, _ = await connect(console)
        async with websocket:
            await websocket.send(text)
            error = await next_of(websocket, "error")
            state = await next_of(websocket, "state")
        return error, state

    error, state = run(scenario())
    assert problem in error["message"]
    assert state["status"] == "running"


def test_binary_messages_are_refused(console):
    async def scenario():
        websocket, _ = await connect(console)
        async with websocket:
            await websocket.send(b"\x00\x01")
            return await next_of(websocket, "error")

    assert "binary" in run(scenario())["message"]


def test_rate_limit_refuses_a_flood(console):
    async def scenario():
        websocket, _ = await connect(console)
        async with websocket:
            for k in range(400):
                await websocket.send(json.dumps({"type": "ping", "id": k}))
            return await next_of(websocket, "error", limit=5000)

    assert "rate limit" in run(scenario())["message"]


def test_one_operator_at_a_time_until_takeover(console):
    async def scenario():
        first, first_id = await connect(console)
        second, second_id = await connect(console)
        async with first, second:
            await first.send(json.dumps({"type": "takeover"}))
            await next_of(first, "state", lambda s: s["operator"] == first_id)
            await next_of(second, "state", lambda s: s["operator"] == first_id)
            await second.send(json.dumps({"type": "command", "velocity_W": [0, 0.3, 0]}))
            refused = await next_of(second, "error")
            await second.send(json.dumps({"type": "takeover"}))
            taken = await next_of(first, "state", lambda s: s["operator"] == second_id)
            # the operator leaving is a failsafe
        async with (await connect(console))[0] as watcher:
            left = await next_of(watcher, "state", lambda s: s["operator"] is None)
        return refused, taken, left, first_id

    refused, taken, left, first_id = run(scenario())
    assert f"{first_id} has control" in refused["message"]
    assert left["mode"] == "failsafe"


def test_foreign_host_and_origin_are_refused(console):
    connection = http.client.HTTPConnection("127.0.0.1", console.port, timeout=10)
    connection.request("GET", "/", headers={"Host": "evil.example:80"})
    response = connection.getresponse()
    assert response.status == 403
    connection.close()
    for host in ("localhost", "127.0.0.1"):
        connection = http.client.HTTPConnection("127.0.0.1", console.port, timeout=10)
        connection.request("GET", "/", headers={"Host": f"{host}:{console.port}"})
        response = connection.getresponse()
        assert response.status == 200 and b"aerialmanip teleop" in response.read()
        connection.close()

    from websockets.exceptions import InvalidStatus

    async def scenario():
        with pytest.raises(InvalidStatus) as refused:
            await connect(console, origin="http://evil.example")
        return refused.value.response.status_code

    assert run(scenario()) == 403


@pytest.mark.parametrize("scheme, host, port, allowed", [
    ("http", "127.0.0.1", None, True),
    ("http", "localhost", None, True),
    ("http", "localhost", 9999, False),  # another local web server's page
    ("https", "localhost", None, False),  # this port, another scheme: another origin
    ("http", "127.0.0.1", 80, False),
    ("http", "localhost", "", False),  # no port: port 80
])
def test_only_this_servers_own_origin_may_open_a_websocket(console, scheme, host, port, allowed):
    from websockets.exceptions import InvalidStatus

    origin = f"{scheme}://{host}" + (f":{console.port if port is None else port}" if port != "" else "")

    async def scenario():
        try:
            websocket, _ = await connect(console, origin=origin)
        except InvalidStatus as refused:
            return refused.response.status_code
        await websocket.close()
        return 101

    assert run(scenario()) == (101 if allowed else 403), origin


def test_a_watchers_failsafe_and_release_are_answered(console):
    async def scenario():
        operator, operator_id = await connect(console)
        watcher, _ = await connect(console)
        async with operator, watcher:
            await operator.send(json.dumps({"type": "takeover"}))
            await next_of(watcher, "state", lambda s: s["operator"] == operator_id)
            replies = []
            for kind in ("failsafe", "release"):
                await watcher.send(json.dumps({"type": kind}))
                replies.append(await next_of(watcher, "error"))
            state = await next_of(watcher, "state")
            await operator.send(json.dumps({"type": "hold"}))
        return replies, state, operator_id

    replies, state, operator_id = run(scenario())
    for reply in replies:
        assert f"{operator_id} has control" in reply["message"]
    assert state["operator"] == operator_id  # nothing changed


def test_an_end_effector_target_far_away_is_clipped_and_the_session_goes_on(console):
    async def scenario():
        websocket, me = await connect(console)
        async with websocket:
            await websocket.send(json.dumps({"type": "takeover"}))
            start = await next_of(websocket, "state", lambda s: s["operator"] == me)
            await websocket.send(json.dumps({"type": "ee_target", "p_W": [1e308, 0, 1]}))
            aimed = await next_of(websocket, "state", lambda s: s["ee_target_W"] is not None)
            later = await next_of(websocket, "state", lambda s: s["t"] > aimed["t"] + 1.0)
            await websocket.send(json.dumps({"type": "hold"}))
            held = await next_of(websocket, "state", lambda s: s["mode"] == "hold")
        return start, aimed, later, held

    start, aimed, later, held = run(scenario())
    offset = np.array(aimed["ee_target_W"]) - np.array(start["p_ee_W"])
    assert np.linalg.norm(offset) <= 2.0 + 0.01 and offset[0] > 1.5  # max_ee_distance, toward +x
    assert later["status"] == "running" and held["status"] == "running"
    assert later["p_ee_W"][0] > start["p_ee_W"][0] + 0.05  # the tip went toward it until the input went stale


def test_the_viewer_script_is_served_from_the_meshcat_package_and_nothing_else(console):
    import meshcat

    connection = http.client.HTTPConnection("127.0.0.1", console.port, timeout=10)
    connection.request("GET", "/viewer/main.min.js")
    body = connection.getresponse().read()
    bundled = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    assert body == bundled.read_bytes()
    for path in ("/static/../server.py", "/etc/passwd", "/static/"):
        connection.request("GET", path)
        assert connection.getresponse().status == 404
    connection.close()


def _listening(path: str, port: int) -> list[str]:
    rows = Path(path).read_text().splitlines()[1:] if Path(path).exists() else []
    found = []
    for row in rows:
        fields = row.split()
        local, state = fields[1], fields[3]
        address, port_hex = local.split(":")
        if state == "0A" and int(port_hex, 16) == port:
            found.append(address)
    return found


def test_only_loopback_is_listening(console):
    assert _listening("/proc/net/tcp", console.port) == ["0100007F"]  # 127.0.0.1
    assert _listening("/proc/net/tcp6", console.port) == []


def test_scene_feed_sends_the_whole_scene_then_updates(console):
    from websockets.asyncio.client import connect as ws_connect

    async def scenario():
        async with ws_connect(f"ws://127.0.0.1:{console.port}/scene") as scene:
            return await scene.recv(), await scene.recv()

    import struct

    import umsgpack

    whole, update = run(scenario())
    assert isinstance(whole, bytes) and len(whole) > len(update) > 0

    length = struct.unpack_from("<I", update)[0]
    command = umsgpack.unpackb(update[4:4 + length])
    assert command["type"] in ("set_transform", "set_property", "set_object")


def test_host_policy_answers_loopback_and_what_host_gave_never_other_names():
    from aerialmanip.console.server import HostPolicy, host_of

    loopback = HostPolicy("127.0.0.1")
    assert all(loopback(host_of(h)) for h in ("localhost:8765", "127.0.0.1:8765", "[::1]:8765", "LOCALHOST"))
    assert not any(loopback(host_of(h)) for h in ("evil.example", "192.168.1.5:8765", "localhost.evil.example", None))
    assert not loopback(host_of("http://127.0.0.1.evil.example:8765"))
    wildcard = HostPolicy("0.0.0.0")
    assert wildcard(host_of("192.168.1.5:8765")) and wildcard(host_of("[fe80::1]:8765"))
    assert not wildcard(host_of("evil.example:8765"))
    named = HostPolicy("10.0.0.7")
    assert named(host_of("10.0.0.7:8765")) and not named(host_of("10.0.0.8:8765"))


def test_the_page_loads_nothing_from_the_network(console):
    import re

    connection = http.client.HTTPConnection("127.0.0.1", console.port, timeout=10)
    for path in ("/", "/static/console.js", "/static/console.css"):
        connection.request("GET", path)
        response = connection.getresponse()
        text = response.read().decode()
        assert response.status == 200
        assert re.findall(r"(?:https?:)?//[a-z0-9.-]+\.[a-z]{2,}", text) == [], path  # no absolute URL: no CDN
    connection.close()


# -- beyond loopback: a token, HTTPS -------------------------------------------------------------

@pytest.fixture(scope="module")
def lan_console(tmp_path_factory):
    """A console bound beyond loopback (0.0.0.0) with --https; refusals logged into ``.refusals``."""
    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.session import LiveSession

    session = LiveSession(record=tmp_path_factory.mktemp("teleop") / "lan", quiet=True)
    refusals = []
    server = ConsoleServer(session, aerialmanip.load(), host="0.0.0.0", port=0, https=True,
                           tls_dir=tmp_path_factory.mktemp("tls"), log=refusals.append)
    server.refusals = refusals
    server.start()
    session.start()
    yield server
    server.stop()
    session.stop()


def _https(server):
    import ssl

    context = ssl.create_default_context(cafile=str(server.certificate.cert_file))  # trusts this certificate only
    return http.client.HTTPSConnection("127.0.0.1", server.port, timeout=10, context=context)


def test_beyond_loopback_every_request_needs_the_token_and_refusals_are_logged(lan_console):
    token = lan_console.token
    assert token and len(token) >= 32 and f"?token={token}" in lan_console.url
    for path in ("/", "/static/console.js", "/viewer/main.min.js", f"/?token={token[:-1]}"):
        connection = _https(lan_console)
        connection.request("GET", path)
        response = connection.getresponse()
        assert response.status == 403 and b"token" in response.read(), path
        connection.close()
    assert lan_console.refusals and "no valid token" in lan_console.refusals[0] and "127.0.0.1" in lan_console.refusals[0]
    connection = _https(lan_console)
    connection.request("GET", f"/?token={token}")
    response = connection.getresponse()
    assert response.status == 200 and b"aerialmanip teleop" in response.read()
    cookie = response.getheader("Set-Cookie")
    assert cookie.startswith(f"aerialmanip_token={token};") and "HttpOnly" in cookie and "Secure" in cookie
    connection.request("GET", "/static/console.js", headers={"Cookie": cookie.split(";")[0]})  # the page's next request
    assert connection.getresponse().status == 200
    connection.close()


def test_beyond_loopback_a_websocket_without_the_token_is_refused(lan_console):
    import ssl

    from websockets.asyncio.client import connect as ws_connect
    from websockets.exceptions import InvalidStatus

    context = ssl.create_default_context(cafile=str(lan_console.certificate.cert_file))
    base = f"wss://127.0.0.1:{lan_console.port}/ws"

    async def scenario():
        with pytest.raises(InvalidStatus) as refused:
            await ws_connect(base, ssl=context)
        async with ws_connect(f"{base}?token={lan_console.token}", ssl=context,
                              origin=f"https://127.0.0.1:{lan_console.port}") as websocket:
            hello = json.loads(await websocket.recv())
        with pytest.raises(InvalidStatus) as wrong_scheme:  # the http:// page of the same address is another origin
            await ws_connect(f"{base}?token={lan_console.token}", ssl=context, origin=f"http://127.0.0.1:{lan_console.port}")
        return refused.value.response.status_code, hello, wrong_scheme.value.response.status_code

    refused, hello, wrong_scheme = run(scenario())
    assert refused == 403 and hello["type"] == "hello" and wrong_scheme == 403


def test_the_printed_fingerprint_is_the_served_certificates_and_it_is_cached(lan_console, tmp_path):
    import hashlib
    import ssl

    from aerialmanip.console.tls import certificate_for

    context = ssl.create_default_context(cafile=str(lan_console.certificate.cert_file))
    with socket_to(lan_console.port) as raw, context.wrap_socket(raw, server_hostname="127.0.0.1") as tls:
        served = tls.getpeercert(binary_form=True)
    printed = re.search(r"SHA-256 fingerprint ([0-9A-F:]{95})", lan_console.description).group(1)
    assert printed == ":".join(f"{b:02X}" for b in hashlib.sha256(served).digest())
    assert "WARNING: serving beyond loopback" in lan_console.description
    assert oct(lan_console.certificate.key_file.stat().st_mode & 0o777) == "0o600"
    # made once, then reused; made again when a name is missing
    first = certificate_for(["localhost", "127.0.0.1"], tmp_path)
    assert certificate_for(["127.0.0.1"], tmp_path).fingerprint == first.fingerprint
    assert certificate_for(["127.0.0.1", "10.1.2.3"], tmp_path).fingerprint != first.fingerprint


def socket_to(port):
    import socket

    return socket.create_connection(("127.0.0.1", port), timeout=10)


def test_on_loopback_no_token_is_needed_and_none_is_printed(console):
    assert console.token is None and "token" not in console.url and "WARNING" not in console.description


def test_in_a_world_the_console_draws_it_and_its_operator_grips_the_box_in_reach(tmp_path):
    """A world session behind the console (docs/world.md): the 3D feed sets the world's nodes;
    the page's gripper messages (key g, a gamepad button, the XR trigger send them) reach the
    session, and the states say what is held."""
    from aerialmanip import scenarios
    from aerialmanip.scenarios.world import _over
    from aerialmanip.sim.scenario import InitialState

    at_the_box = scenarios.get("pick-and-place").replace(events=(), initial=InitialState(p_WB=_over((1.0, 0.0), 0.476)))
    with served(tmp_path / "rec", at_the_box) as server:
        scene = server.scene.feed.whole_scene()  # what a page that connects receives first
        assert b"/meshcat/world/static/table" in scene and b"/meshcat/world/objects/box" in scene
        assert b"/meshcat/world/contact" in scene

        async def grip():
            websocket, client = await connect(server)
            async with websocket:
                await websocket.send(json.dumps({"type": "takeover"}))
                await next_of(websocket, "state", lambda m: m["operator"] == client)
                await websocket.send(json.dumps({"type": "gripper_close"}))
                held = await next_of(websocket, "state", lambda m: m["held"] is not None)
                await websocket.send(json.dumps({"type": "gripper_open"}))
                released = await next_of(websocket, "state", lambda m: m["held"] is None and m["t"] > held["t"])
                return held, released

        held, released = run(grip())
    assert held["held"] == "box" and held["world"] and [obj["name"] for obj in held["objects"]] == ["box"]
    assert released["held"] is None
