"""The MeshCat viewer without a browser: HTML export, refusals, the loopback-only server."""

from __future__ import annotations

import base64
import io
import json
import math
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

import aerialmanip
from aerialmanip import viz
from aerialmanip.sim.result import REQUIRED_KEYS, SimResult
from aerialmanip.viz_html import external_references

EXTRA_KEYS = ("f_arm_B", "tau_arm_B", "payload_mass", "rotor_saturated", "arm_saturated")

HANG_GUARD_S = 60.0
"""Wall-clock limit of a wait for a process or a server, s: only a hang guard.  Measured
on the 2-core machine, already at load 4 to 7: a fresh play_main refuses a busy port in
1.2 s, has its signal handlers within 1.8 s and stops on a signal within 2.2 s; the guard
is more than 25 times that, so a loaded machine passes and a hang still fails."""


# -- fixtures -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flight(robot) -> SimResult:
    """A 3 s synthetic flight of the shipped vehicle: it climbs along an arc, banks,
    turns its nose and swings its arm; true wrench from inverse dynamics, estimates lagging."""
    return viz.demo_result(robot, duration=3.0, dt=0.01, scenario="test-flight")


@pytest.fixture(scope="module")
def flight_file(flight, tmp_path_factory) -> Path:
    return flight.save(tmp_path_factory.mktemp("flight") / "result.npz")


@pytest.fixture(scope="module")
def flight_html(flight, robot, tmp_path_factory) -> Path:
    return viz.write_flight_html(flight, robot, tmp_path_factory.mktemp("html") / "flight.html")


def _commands(page: str) -> list[dict]:
    """The MeshCat commands a page replays, decoded."""
    import umsgpack

    block = re.search(r"var commands = \[\n(.*?)\n  \];", page, re.S)
    assert block, "no command list in the page"
    return [umsgpack.unpackb(base64.b64decode(json.loads(item))) for item in block.group(1).split(",\n")]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _one_error_line(captured, *needles: str) -> str:
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("aerialmanip play: error: "), lines[0]
    assert "Traceback" not in captured.err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# -- the module and the test data ---------------------------------------------------------------


def test_import_does_not_load_meshcat():
    code = (
        "import sys, aerialmanip.viz, aerialmanip.viz_html\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('meshcat', 'zmq', 'tornado', 'trimesh')"
        " or m.startswith('pinocchio.visualize')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]"


def test_synthetic_flight_has_every_channel_and_moves(flight, robot):
    n = len(flight)
    for key in REQUIRED_KEYS + EXTRA_KEYS:
        assert key in flight.channels, key
        assert len(flight.channels[key]) == n, key
    assert flight.q.shape == (n, robot.nq) and flight.v.shape == (n, robot.nv)
    np.testing.assert_allclose(np.linalg.norm(flight.q[:, 3:7], axis=1), 1.0, atol=1e-12)
    assert 2.0 <= flight.t[-1] - flight.t[0] <= 4.0
    assert np.linalg.norm(flight.q[-1, :3] - flight.q[0, :3]) > 0.3  # it moves
    angle = 2 * np.arccos(min(1.0, abs(float(np.dot(flight.q[0, 3:7], flight.q[n // 2, 3:7])))))
    assert angle > 0.3  # and rotates
    assert np.ptp(flight.q[:, 7:], axis=0).min() > 0.3  # the arm swings
    meta = flight.meta
    assert meta["status"] == "completed" and meta["message"] == "" and meta["scenario"] == "test-flight"
    assert meta["robot"]["nq"] == robot.nq and meta["robot"]["nv"] == robot.nv
    assert meta["robot"]["base_mass"] == robot.base_mass
    assert meta["robot"]["arm_joints"] == list(robot.arm_joint_names)


def test_saved_flight_round_trips(flight_file, flight):
    loaded = SimResult.load(flight_file)
    np.testing.assert_array_equal(loaded.q, flight.q)
    assert loaded.meta == flight.meta


# -- frames and wrenches -------------------------------------------------------------------------


def test_frames_are_decimated_to_30_fps():
    t = np.arange(0.0, 3.0 + 1e-9, 0.001)  # logged at 1 kHz
    indices, times = viz.frame_samples(t)
    assert len(indices) == 91 and indices[-1] == len(t) - 1
    np.testing.assert_allclose(np.diff(times), 1 / 30, atol=1.5e-3)
    fast, fast_times = viz.frame_samples(t, speed=2.0)
    assert len(fast) == 46 and fast_times[-1] == pytest.approx(1.5)
    coarse = np.arange(0.0, 3.0 + 1e-9, 0.1)  # logged at 10 Hz: every sample is a frame
    indices, times = viz.frame_samples(coarse)
    assert list(indices) == list(range(len(coarse)))
    with pytest.raises(aerialmanip.AerialManipError, match="speed"):
        viz.frame_samples(t, speed=0.0)


def test_wrenches_are_in_newtons_in_the_world_frame(flight, robot):
    wrenches = viz.result_wrenches(flight, robot)
    m_B, J_B = robot.base_mass, robot.base_inertia_B
    k = len(flight) // 2
    R = robot.R_WB(flight.q[k])
    np.testing.assert_allclose(wrenches.force_true[k], R @ flight.f_arm_B[k])
    np.testing.assert_allclose(wrenches.torque_true[k], R @ flight.tau_arm_B[k])
    np.testing.assert_allclose(wrenches.force_estimate[k], m_B * flight.F_hat_W[k])
    np.testing.assert_allclose(wrenches.torque_estimate[k], R @ J_B @ flight.T_hat_B[k])
    # the true channels agree with the disturbances the observers estimate
    np.testing.assert_allclose(wrenches.force_true, m_B * flight.F_true_W, atol=1e-9)
    without = SimResult({key: value for key, value in flight.channels.items() if key not in ("f_arm_B", "tau_arm_B")},
                        flight.meta)
    np.testing.assert_allclose(viz.result_wrenches(without, robot).torque_true, wrenches.torque_true, atol=1e-9)


# -- the HTML export --------------------------------------------------------------------------


def test_html_is_self_contained(flight_html):
    page = flight_html.read_text(encoding="utf-8")
    assert 0.5e6 < len(page) < 20e6
    assert "MeshCat.Viewer" in page and "three" in page.lower()  # the viewer is inlined
    assert external_references(page) == []
    assert not re.search(r"<(script|link|img|iframe)[^>]*\s(src|href)\s*=", page, re.I)
    assert not re.search(r"""\b(fetch|import)\s*\(\s*["']https?:""", page)


def test_external_references_are_found():
    page = ('<script src="https://cdn.example.org/three.js"></script><link href="//fonts.example.com/a.css">'
            '<style>b { background: url(http://example.com/a.png) }</style><img src="local.png">'
            '<svg xmlns="http://www.w3.org/2000/svg"></svg><img src="data:image/png;base64,AA==">')
    assert external_references(page) == [
        "https://cdn.example.org/three.js", "//fonts.example.com/a.css", "local.png", "http://example.com/a.png"]


def test_html_holds_a_looping_animation_of_the_flight(flight_html, flight, robot):
    page = flight_html.read_text(encoding="utf-8")
    commands = _commands(page)
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1 and commands[-1] is animations[0]
    options = animations[0]["options"]
    assert options["play"] is True and options["repetitions"] == math.inf  # autoplays, loops
    clips = {a["path"]: a["clip"] for a in animations[0]["animations"]}
    indices, times = viz.frame_samples(flight.t)
    visuals = [path for path in clips if path.startswith("/meshcat/robot/visuals/")]
    assert len(visuals) == len(robot.visual_model.geometryObjects)
    for path in ("/meshcat/body_axes", "/meshcat/wrench/force_true", "/meshcat/wrench/force_estimate",
                 "/meshcat/wrench/torque_true/shaft", "/meshcat/wrench/torque_estimate/head"):
        assert path in clips, path
    # the body axes follow p_WB and the attitude, one keyframe per frame at 30 fps
    body = clips["/meshcat/body_axes"]
    assert body["fps"] == 30
    tracks = {track["name"]: track["keys"] for track in body["tracks"]}
    assert len(tracks[".position"]) == len(indices) == 91
    np.testing.assert_allclose([key["time"] / 30 for key in tracks[".position"]], times, atol=1e-9)
    np.testing.assert_allclose([key["value"] for key in tracks[".position"]], flight.q[indices, :3], atol=1e-9)
    quats = np.array([key["value"] for key in tracks[".quaternion"]])
    dots = np.abs(np.sum(quats * flight.q[indices, 3:7], axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    # the force arrow's length is the force times the scale
    shaft = {t["name"]: t["keys"] for t in clips["/meshcat/wrench/force_true/shaft"]["tracks"]}
    head = {t["name"]: t["keys"] for t in clips["/meshcat/wrench/force_true/head"]["tracks"]}
    k = len(indices) // 2
    length = head[".position"][k]["value"][2] + 0.05 * head[".scale"][k]["value"][0]
    expected = np.linalg.norm(viz.result_wrenches(flight, robot).force_true[indices[k]]) * viz.FORCE_SCALE
    assert length == pytest.approx(expected, rel=1e-6)
    assert shaft[".scale"][k]["value"][2] == pytest.approx(head[".position"][k]["value"][2])
    # the paths and the legend are there
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {"/meshcat/paths/trail", "/meshcat/paths/reference", "/meshcat/body_axes/x/shaft"} <= objects
    assert "force 0.15 m/N, torque 2 m/(N m)" in page and "t = " in page


def test_html_plays_at_the_chosen_speed(flight, robot):
    page = viz.flight_html(flight, robot, speed=2.0, loop=False)
    animation = [c for c in _commands(page) if c["type"] == "set_animation"][0]
    assert animation["options"]["repetitions"] == 1
    clip = {a["path"]: a["clip"] for a in animation["animations"]}["/meshcat/body_axes"]
    keys = clip["tracks"][0]["keys"]
    assert keys[-1]["time"] / clip["fps"] == pytest.approx((flight.t[-1] - flight.t[0]) / 2.0)


def test_html_of_one_sample_is_a_still_picture(flight, robot):
    one = SimResult({key: value[:1] for key, value in flight.channels.items()}, flight.meta)
    commands = _commands(viz.flight_html(one, robot))
    assert not [c for c in commands if c["type"] == "set_animation"]
    body = [c for c in commands if c["type"] == "set_transform" and c["path"] == "/meshcat/body_axes"]
    np.testing.assert_allclose(np.array(body[0]["matrix"]).reshape(4, 4).T[:3, 3], flight.q[0, :3])


def test_html_of_a_diverged_run_shows_it_until_it_blew_up(flight, robot):
    channels = {key: np.array(value, dtype=float if value.dtype.kind == "f" else value.dtype)
                for key, value in flight.channels.items()}
    channels["q"][200:] = np.nan
    meta = dict(flight.meta, status="diverged", message="position beyond 1 km at t = 2.00 s")
    page = viz.flight_html(SimResult(channels, meta), robot)
    animation = [c for c in _commands(page) if c["type"] == "set_animation"][0]
    clip = {a["path"]: a["clip"] for a in animation["animations"]}["/meshcat/body_axes"]
    keys = clip["tracks"][0]["keys"]
    assert keys[-1]["time"] / clip["fps"] == pytest.approx(flight.t[199] - flight.t[0])
    assert np.all(np.isfinite([key["value"] for key in keys]))
    assert "diverged: position beyond 1 km" in page


def test_html_of_borinot_carries_its_dae_meshes(borinot, tmp_path):
    result = viz.demo_result(borinot, duration=2.0, dt=0.02)
    path = viz.write_flight_html(result, borinot, tmp_path / "borinot.html")
    page = path.read_text(encoding="utf-8")
    commands = _commands(page)
    meshes = [c for c in commands if c["type"] == "set_object" and c["object"]["object"].get("format") == "dae"]
    assert len(meshes) == len(borinot.visual_model.geometryObjects) == 3
    assert external_references(page) == []  # the COLLADA namespace is a name, not a download


def test_play_main_writes_html(flight_file, tmp_path, capsys):
    out = tmp_path / "sub" / "flight.html"
    assert viz.play_main(flight_file, html=out) == 0
    assert out.is_file() and external_references(out.read_text(encoding="utf-8")) == []
    assert str(out) in capsys.readouterr().out


def test_a_signal_while_the_result_loads_stops_the_html_export(flight_file, tmp_path, capsys, monkeypatch):
    """The handler only records a signal while play_main loads (StopRequest); the HTML
    export acts on it before writing: Ctrl-C is not lost to a deferred handler."""
    import os

    from aerialmanip.viz import playback

    load = playback.robot_for_result

    def load_and_be_interrupted(result):
        robot = load(result)
        os.kill(os.getpid(), signal.SIGTERM)  # arrives while play_main is still loading
        return robot

    monkeypatch.setattr(playback, "robot_for_result", load_and_be_interrupted)
    out = tmp_path / "flight.html"
    assert viz.play_main(flight_file, html=out) == 0
    assert not out.exists()
    assert "aerialmanip play: stopped" in capsys.readouterr().err


# -- refusals --------------------------------------------------------------------------------


def test_result_with_a_wrong_nq_is_refused(flight, tmp_path, capsys):
    meta = json.loads(json.dumps(flight.meta))
    meta["robot"]["nq"] = 7
    path = SimResult(flight.channels, meta).save(tmp_path / "wrong.npz")
    assert viz.play_main(path) == 2
    line = _one_error_line(capsys.readouterr(), "nq=7", "nq=9")
    assert len(line) < 200


def test_result_with_other_columns_is_refused(flight, robot, tmp_path, capsys):
    channels = dict(flight.channels)
    channels["q"] = flight.q[:, :7]
    path = SimResult(channels, flight.meta).save(tmp_path / "narrow.npz")
    assert viz.play_main(path) == 2
    _one_error_line(capsys.readouterr(), "q with 7 columns", "nq=9")
    with pytest.raises(aerialmanip.AerialManipError, match="nq"):
        viz.write_flight_html(SimResult(channels, flight.meta), robot, tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


def test_result_of_another_robot_is_refused(flight, borinot, tmp_path):
    # borinot has nq = 9, nv = 8 too: its arm joints tell it apart
    with pytest.raises(aerialmanip.AerialManipError, match="arm joints") as caught:
        viz.write_flight_html(flight, borinot, tmp_path / "x.html")
    assert "\n" not in str(caught.value)


def test_missing_and_corrupt_results_are_refused(tmp_path, capsys):
    assert viz.play_main(tmp_path / "nothing.npz") == 2
    _one_error_line(capsys.readouterr(), "no such result file")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 this is not a zip archive")
    assert viz.play_main(corrupt) == 2
    _one_error_line(capsys.readouterr(), "not a readable result file")


def test_bad_speed_and_port_are_refused(flight_file, capsys):
    assert viz.play_main(flight_file, speed=0.0) == 2
    _one_error_line(capsys.readouterr(), "speed")
    assert viz.play_main(flight_file, port=70000) == 2
    _one_error_line(capsys.readouterr(), "port", "70000")


def test_robot_is_found_from_the_result(flight, borinot):
    meta = json.loads(json.dumps(flight.meta))
    meta["robot"]["urdf"] = "/somewhere/else/aerial_manipulator.urdf"  # moved to another machine
    assert viz.robot_for_result(SimResult(flight.channels, meta)).name == "aerial_manipulator"
    result = viz.demo_result(borinot, duration=0.5, dt=0.05)
    result.meta["robot"]["urdf"] = "/elsewhere/borinot_flying_arm_2.urdf"
    assert viz.robot_for_result(result).urdf_path == borinot.urdf_path
    meta["robot"] = {"name": "unknown", "urdf": "/nowhere/robot.urdf", "nq": 9, "nv": 8}
    with pytest.raises(aerialmanip.AerialManipError, match="not available"):
        viz.robot_for_result(SimResult(flight.channels, meta))


def test_busy_port_is_refused(flight_file):
    """Refused, not served: in a child, so that a viewer that started anyway (and would
    serve until Ctrl-C) fails at the hang guard instead of hanging the suite."""
    import types

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = f"import sys; from aerialmanip.viz import play_main; sys.exit(play_main({str(flight_file)!r}, port={port}))"
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert done.returncode == 2, done.stderr
    _one_error_line(types.SimpleNamespace(err=done.stderr), f"port {port}", "in use")


# -- the live server ------------------------------------------------------------------------------


def _listening(port: int) -> list[str]:
    """Local addresses of the IPv4 sockets listening on ``port`` (from /proc/net/tcp)."""
    addresses = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, port_hex = local.split(":")
        if state == "0A" and int(port_hex, 16) == port:  # 0A: LISTEN
            addresses.append(socket.inet_ntoa(bytes.fromhex(address)[::-1]))
    return addresses


def _other_ipv4_addresses() -> list[str]:
    """This machine's IPv4 addresses that are not loopback."""
    found = set()
    try:
        out = subprocess.run(["ip", "-4", "-o", "addr"], capture_output=True, text=True, timeout=5).stdout
        found.update(re.findall(r"inet (\d+\.\d+\.\d+\.\d+)", out))
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        found.update(info[4][0] for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET))
    except OSError:
        pass
    return sorted(address for address in found if not address.startswith("127."))


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux's /proc/net/tcp")
def test_live_server_listens_on_loopback_only():
    port = _free_port()
    with viz.MeshcatServer(port) as server:
        assert server.web_url == f"http://127.0.0.1:{port}/static/"
        with urllib.request.urlopen(server.web_url, timeout=5) as response:
            assert response.status == 200
            assert b"MeshCat" in response.read()
        assert _listening(port) == ["127.0.0.1"]
        zmq_port = int(server.zmq_url.rsplit(":", 1)[1])
        assert server.zmq_url.startswith("tcp://127.0.0.1:") and _listening(zmq_port) == ["127.0.0.1"]
        others = _other_ipv4_addresses()
        for address in others:
            with pytest.raises(ConnectionRefusedError):
                socket.create_connection((address, port), timeout=3).close()
        with pytest.raises(aerialmanip.AerialManipError, match=f"port {port} on 127.0.0.1 is already in use"):
            viz.MeshcatServer(port)
    assert _listening(port) == []  # closed: the port is free again
    if not others:
        pytest.skip("no non-loopback IPv4 address to try; checked the bound address only")


def test_live_viewer_sends_the_scene_to_a_browser(robot, flight):
    """A WebSocket client (what the browser page opens) receives the robot, axes, arrows
    and paths, then the poses of a played flight."""
    import tornado.ioloop
    import tornado.websocket
    import umsgpack

    expected = {"/meshcat/body_axes/z/shaft", "/meshcat/wrench/force_true/shaft", "/meshcat/wrench/torque_estimate/head2",
                "/meshcat/paths/trail", "/meshcat/paths/reference", "/meshcat/ground/grid"}

    def complete(messages: list[dict]) -> bool:
        paths = {m["path"] for m in messages if m["type"] == "set_object"}
        transforms = {m["path"] for m in messages if m["type"] == "set_transform"}
        return (expected <= paths and any(p.startswith("/meshcat/robot/visuals/") for p in paths)
                and {"/meshcat/body_axes", "/meshcat"} <= transforms)

    async def receive(url: str) -> list[dict]:
        """The scene as the server sends it to a new client, read until it holds what is
        checked below (a pause between messages is no end: on a loaded machine it is
        common); HANG_GUARD_S bounds the whole."""
        import asyncio

        connection = await tornado.websocket.websocket_connect(url)
        messages = []
        deadline = time.monotonic() + HANG_GUARD_S
        while not complete(messages) and time.monotonic() < deadline:
            try:
                message = await asyncio.wait_for(connection.read_message(), timeout=deadline - time.monotonic())
            except asyncio.TimeoutError:
                break
            if message is None:
                break
            messages.append(umsgpack.unpackb(message))
        connection.close()
        return messages

    port = _free_port()
    with viz.LiveViewer(robot, port=port) as viewer:
        viewer.play(flight, speed=20.0, loop=False)
        messages = tornado.ioloop.IOLoop(make_current=False).run_sync(lambda: receive(f"ws://127.0.0.1:{port}/"))
    paths = {m["path"] for m in messages if m["type"] == "set_object"}
    assert any(p.startswith("/meshcat/robot/visuals/") for p in paths)
    assert expected <= paths, f"missing after {HANG_GUARD_S:g} s: {sorted(expected - paths)}"
    transforms = {m["path"]: m["matrix"] for m in messages if m["type"] == "set_transform"}
    body = np.array(transforms["/meshcat/body_axes"]).reshape(4, 4).T  # column-major
    np.testing.assert_allclose(body[:3, 3], flight.q[-1, :3], atol=1e-9)  # the last frame shown
    shift = np.array(transforms["/meshcat"]).reshape(4, 4).T
    assert np.linalg.norm(shift[:3, 3]) > 0.5  # the flight's centre is moved to the camera's target


def _ignore_sigint():  # what a child of a background job (`cmd &` in a script) inherits
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("stop, inherited", [
    (signal.SIGINT, "default"),
    (signal.SIGINT, "ignored"),  # hung forever before play_main set its own handler
    (signal.SIGTERM, "default"),
])
def test_play_main_serves_until_ctrl_c(flight_file, stop, inherited):
    port = _free_port()
    process = _spawn_play(flight_file, port, inherited)
    try:
        line = process.stdout.readline()
        assert f"http://127.0.0.1:{port}/static/" in line, line + process.stderr.read() if process.poll() else line
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/static/", timeout=5) as response:
            assert response.status == 200
        time.sleep(0.5)  # playing
        assert process.poll() is None
    except BaseException:  # a failed check above is the error to see: no stop to judge
        process.kill()
        process.communicate()
        raise
    _stops_cleanly(process, stop, port)


def _spawn_play(flight_file, port: int, inherited: str) -> subprocess.Popen:
    """``play_main`` of flight_file on port, in a child that inherits SIGINT as 'default' or 'ignored'."""
    code = f"import sys; from aerialmanip.viz import play_main; sys.exit(play_main({str(flight_file)!r}, port={port}))"
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_ignore_sigint if inherited == "ignored" else None)


def _catches_sigterm(pid: int) -> bool:
    """Whether the process has a SIGTERM handler (play_main installs its SIGINT and
    SIGTERM handlers together, first thing): read from /proc/PID/status's SigCgt mask."""
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    return False


def _play_process(flight_file, port: int, inherited: str) -> subprocess.Popen:
    """:func:`_spawn_play`, returned once its signal handlers are in place."""
    process = _spawn_play(flight_file, port, inherited)
    deadline = time.monotonic() + HANG_GUARD_S
    while not _catches_sigterm(process.pid):
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.002)
    return process


def _stops_cleanly(process: subprocess.Popen, stop, port: int) -> None:
    try:
        process.send_signal(stop)
        out, err = process.communicate(timeout=HANG_GUARD_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 0, err
    assert "Traceback" not in err and "aerialmanip play: stopped" in err, err
    with socket.socket() as again:  # nothing serves on after it
        again.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        again.bind(("127.0.0.1", port))
        again.listen()


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the signal mask from /proc")
@pytest.mark.parametrize("stop, inherited", [(signal.SIGINT, "ignored"), (signal.SIGTERM, "default")])
@pytest.mark.parametrize("delay", [0.0, 0.15, 0.3, 0.5, 0.8])
def test_play_main_stops_on_a_signal_at_any_moment_of_its_start(flight_file, stop, inherited, delay):
    """Issue 11's Ctrl-C hang: a signal while the viewer started (from play_main's first
    line, through loading, MeshCat's and trimesh's imports, the server's start, up to
    and past the URL: about 0.7 s here) was lost whenever its KeyboardInterrupt landed
    in one of trimesh's ``except BaseException`` import guards, and the server then
    played on forever.  Measured before the fix, the signal 0.5-2.5 s after the process
    started: 17 of 70 runs hung; this test failed 6 of its 10 cases (0.15-0.5 s).  After: none."""
    port = _free_port()
    process = _play_process(flight_file, port, inherited)
    time.sleep(delay)
    _stops_cleanly(process, stop, port)


def test_play_main_stops_on_ctrl_c_with_a_browser_connected(flight_file):
    port = _free_port()
    process = _play_process(flight_file, port, "default")
    assert f"http://127.0.0.1:{port}/static/" in process.stdout.readline()
    with socket.create_connection(("127.0.0.1", port), timeout=5) as browser:  # a websocket, as MeshCat's page opens
        browser.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                         "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                         f"Origin: http://127.0.0.1:{port}\r\n\r\n").encode())
        assert browser.recv(12).startswith(b"HTTP/1.1 101")
        time.sleep(0.5)  # frames flow to the connection
        _stops_cleanly(process, signal.SIGINT, port)


STORM = """
import os, signal, sys, threading, time
from aerialmanip.viz.playback import StopRequest
stop = StopRequest()
if sys.argv[1] == "raising":
    stop.deferred = False  # the handler as it was: raise at once
signal.signal(signal.SIGTERM, stop)
done = threading.Event()
def storm():
    while not done.is_set():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.0005)
threading.Thread(target=storm, daemon=True).start()
import trimesh, trimesh.boolean, pinocchio.visualize, meshcat  # what the viewer imports as it starts
done.set()
try:
    stop.check()
except KeyboardInterrupt:
    print("imported; the stop waits for the next check")
"""


@pytest.mark.parametrize("handler, survives", [("deferred", True), ("raising", False)])
def test_signals_during_the_viewers_imports_wait_for_the_next_check(handler, survives):
    """SIGTERM every 0.5 ms while trimesh (with manifold3d, a nanobind extension),
    pinocchio.visualize and meshcat import, as they do while the viewer starts.  The
    stop request, deferred until the viewer serves, records the signals and the imports
    complete; the handler that raised at once (before this fix) breaks them: the
    interrupt escapes an import, or lands in nanobind's type registration, which aborts
    the process (seen in CI: 'Critical nanobind error', SIGABRT)."""
    for _ in range(3 if survives else 1):
        done = subprocess.run([sys.executable, "-c", STORM, handler], capture_output=True, text=True, timeout=120)
        assert (done.returncode == 0 and "imported; the stop waits" in done.stdout) is survives, (done.returncode,
                                                                                                 done.stderr[-500:])


def test_from_serve_on_a_signal_raises_at_once():
    from aerialmanip.viz.playback import StopRequest

    stop = StopRequest()
    stop(signal.SIGTERM, None)  # starting: recorded only
    with pytest.raises(KeyboardInterrupt):
        stop.serve()  # the one received while starting
    serving = StopRequest()
    serving.serve()
    with pytest.raises(KeyboardInterrupt):
        serving(signal.SIGINT, None)


def test_a_swallowed_interrupt_still_stops_the_replay(flight, robot):
    """The stop request outlives a KeyboardInterrupt that code under the handler swallowed."""
    from aerialmanip.viz.playback import StopRequest

    stop = StopRequest()
    try:
        stop(signal.SIGINT, None)
    except BaseException:  # as trimesh's import guards do
        pass
    with pytest.raises(KeyboardInterrupt):
        viz.play(flight, robot, port=_free_port(), stop=stop, out=io.StringIO())


def test_the_page_of_a_world_flight_draws_the_world_and_animates_its_objects(robot):
    """play --html of a flight in a world (docs/world.md): the ground, the static objects and
    the free ones are set; a free object's keyframes are its logged poses; the contact arrow."""
    from aerialmanip import scenarios
    from aerialmanip.sim.simulator import Simulator

    sim = Simulator(scenarios.get("pick-and-place").replace(duration=0.3), robot=robot)
    sim.run()
    result = sim.result()
    commands = _commands(viz.flight_html(result, robot))
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {"/meshcat/world/ground", "/meshcat/world/static/table", "/meshcat/world/static/shelf",
            "/meshcat/world/objects/box", "/meshcat/world/contact/shaft"} <= objects
    clips = {a["path"]: a["clip"] for a in [c for c in commands if c["type"] == "set_animation"][0]["animations"]}
    tracks = {track["name"]: track["keys"] for track in clips["/meshcat/world/objects/box"]["tracks"]}
    indices, _ = viz.frame_samples(result.t)
    np.testing.assert_allclose([key["value"] for key in tracks[".position"]], result.channels["objects_q"][indices, 0, :3],
                               atol=1e-9)
