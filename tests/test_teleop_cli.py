"""``aerialmanip teleop`` on the command line: bad input in one line, a whole session
started, flown by a websocket program, stopped with Ctrl-C (SIGINT) and played back."""

from __future__ import annotations

import asyncio
import json
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from aerialmanip.cli import main


@pytest.mark.parametrize("argv, problem", [
    (["teleop", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
    (["teleop", "--port", "70000"], "--port must be in 0..65535"),
    (["teleop", "--gains", "loud"], "unknown gain set 'loud'"),
])
def test_bad_input_is_one_line_and_exit_code_2(argv, problem, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("aerialmanip teleop: error: ") and problem in err and "\n" not in err


def test_a_busy_port_is_one_line(capsys, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["teleop", "--port", str(port), "--record", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("aerialmanip teleop: error: cannot serve on 127.0.0.1:") and "\n" not in err


def test_a_session_flies_stops_on_ctrl_c_saves_and_plays_back(tmp_path):
    record = tmp_path / "session"
    process = subprocess.Popen([sys.executable, "-m", "aerialmanip.cli", "teleop", "--port", "0", "--record", str(record)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = None
        deadline = time.monotonic() + 60
        while port is None and time.monotonic() < deadline:
            line = process.stdout.readline()
            found = re.search(r"ws://127\.0\.0\.1:(\d+)/ws", line)
            port = int(found.group(1)) if found else None
        assert port is not None, "teleop printed no console URL"
        moved = asyncio.run(asyncio.wait_for(_fly_up(port), 60))
        assert moved["p_WB"][2] > 1.6
        ended = asyncio.run(asyncio.wait_for(_interrupt_while_watching(port, process), 60))
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    assert "wrote" in out and (record / "result.npz").is_file() and (record / "summary.json").is_file()
    # the client heard that the session ended, where it was saved and why, before the socket closed
    stopped, close_code = ended
    assert stopped == {"type": "stopped", "record": str(record), "reason": "SIGINT"} and close_code == 1001
    # summary.json's real-time factor is the session's, paced to the wall clock (the end line's)
    summary = json.loads((record / "summary.json").read_text())
    paced = float(re.search(r"real-time factor ([0-9.]+)", out).group(1))
    assert summary["real_time_factor"] == pytest.approx(paced, abs=5e-4) and summary["real_time_factor"] <= 1.01
    assert summary["compute_real_time_factor"] > 0 and summary["wall_time_s"] > 0
    commands = json.loads((record / "commands.json").read_text())
    assert any(c.get("velocity_W") == [0.0, 0.0, 0.5] for c in commands)
    html = tmp_path / "flight.html"
    assert main(["play", str(record / "result.npz"), "--html", str(html)]) == 0
    assert html.stat().st_size > 10_000


async def _interrupt_while_watching(port: int, process) -> tuple:
    """Ctrl-C the teleop process while a client watches; (its last message, the close code)."""
    return await _watch_until_closed(port, on_hello=lambda: process.send_signal(signal.SIGINT))


async def _fly_up(port: int) -> dict:
    from websockets.asyncio.client import connect

    async with connect(f"ws://127.0.0.1:{port}/ws") as websocket:
        state = None
        while True:
            message = json.loads(await websocket.recv())
            if message["type"] != "state":
                continue
            state = message
            if state["p_WB"][2] > 1.6:
                return state
            await websocket.send(json.dumps({"type": "command", "velocity_W": [0.0, 0.0, 0.5]}))


def _teleop(argv, timeout=120):
    """``aerialmanip teleop ARGV`` in a process of its own (memory bounded: the old code read
    /dev/zero whole); (exit code, stderr).  Killed after ``timeout`` s (a hang guard)."""
    import resource

    def bounded():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    process = subprocess.Popen([sys.executable, "-m", "aerialmanip.cli", "teleop", "--port", "0", *argv],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=bounded)
    try:
        _, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
        return None, err
    return process.returncode, err


def test_a_record_path_that_is_a_file_is_refused_before_the_session_starts(tmp_path):
    taken = tmp_path / "flight"
    taken.write_text("not a folder")
    code, err = _teleop(["--record", str(taken)])
    assert code == 2, err
    assert err.strip() == f"aerialmanip teleop: error: --record {taken}: exists and is not a directory"
    assert taken.read_text() == "not a folder"
    code, err = _teleop(["--record", str(taken / "inside")])
    assert code == 2 and err.strip().endswith(f"{taken} is not a directory"), err


def test_an_endless_mavlink_key_is_refused_in_one_line_before_the_session_starts(tmp_path):
    code, err = _teleop(["--headless", "--mavlink", "udpin:127.0.0.1:0", "--mavlink-key", "/dev/zero",
                         "--record", str(tmp_path / "rec")])
    assert code == 2, err
    assert err.strip().startswith("aerialmanip teleop: error: --mavlink-key /dev/zero: ") and "\n" not in err.strip()
    assert not (tmp_path / "rec").exists()  # nothing ran


class _StallingCore:
    """A stand-in for SessionCore whose every ``every``-th chunk takes ``stall`` s of wall time."""

    def __init__(self, duration, every, stall):
        self.t, self.duration, self.every, self.stall, self.chunks = 0.0, duration, every, stall, 0

    @property
    def running(self):
        return self.t < self.duration

    def advance(self, chunk):
        self.chunks += 1
        if self.chunks % self.every == 0:
            time.sleep(self.stall)
        self.t += chunk

    def snapshot(self, pacing):
        return {"type": "state", **pacing}


def test_falling_behind_is_reported_rarely_and_with_the_factor_it_ran_at():
    import queue
    import threading

    from aerialmanip.live.session import REPORT_EVERY, run_paced

    lines = []
    core = _StallingCore(duration=4.0, every=50, stall=0.15)  # 0.15 s lost every 0.2 s of session time
    started = time.perf_counter()
    totals = run_paced(core, queue.Queue(), [], threading.Event(), report=lines.append)
    wall = time.perf_counter() - started
    assert totals["slowdowns"] >= 10 and totals["rtf"] < 0.8
    assert 1 <= len(lines) <= 1 + wall / REPORT_EVERY  # not once a second
    factor = float(re.search(r"real-time factor ([0-9.]+)", lines[0]).group(1))
    assert factor < 0.9  # what it ran at, never "1.00, slowing down"
    assert "s behind" in lines[0]


def test_serving_beyond_loopback_prints_a_warning_the_token_url_and_the_fingerprint(tmp_path, warm_xdg_cache):
    import hashlib
    import os
    import ssl

    env = {**os.environ, "XDG_CACHE_HOME": str(warm_xdg_cache)}
    process = subprocess.Popen([sys.executable, "-m", "aerialmanip.cli", "teleop", "--host", "0.0.0.0", "--https", "--port", "0",
                                "--record", str(tmp_path / "rec")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=env)
    try:
        lines = []
        deadline = time.monotonic() + 120
        while not any("flying" in line for line in lines) and time.monotonic() < deadline:
            lines.append(process.stdout.readline())
        printed = "".join(lines)
        url = re.search(r"console: (https://\S+)", printed).group(1)
        port, token = re.search(r":(\d+)/\?token=([A-Za-z0-9_-]+)", url).groups()
        fingerprint = re.search(r"SHA-256 fingerprint ([0-9A-F:]{95})", printed).group(1)
        assert "WARNING: serving beyond loopback on 0.0.0.0" in printed
        cert_file = tmp_path / "cache" / "aerialmanip" / "console-tls" / "cert.pem"
        assert cert_file.is_file()
        context = ssl.create_default_context(cafile=str(cert_file))
        with socket.create_connection(("127.0.0.1", int(port)), timeout=10) as raw:
            with context.wrap_socket(raw, server_hostname="127.0.0.1") as tls:
                served = tls.getpeercert(binary_form=True)
        assert fingerprint == ":".join(f"{b:02X}" for b in hashlib.sha256(served).digest())
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    assert printed.count(token) == 2  # printed once: the page's URL and the programs' URL on the same line


SPIN_UP = """
name = "spin-up"
duration = 30.0

[initial]
p_WB = [0.0, 0.0, 1.5]

[references.position]
type = "constant"
values = [0.0, 0.0, 1.5]

[[events]]                # a torque no rotor can hold: the run diverges at 3 s of session time
type = "gust"
start = 3.0
end = 4.0
torque_B = [1e6, 0.0, 0.0]
"""


def test_a_session_that_diverges_tells_its_clients_before_it_closes(tmp_path):
    scenario, record = tmp_path / "spin-up.toml", tmp_path / "rec"
    scenario.write_text(SPIN_UP)
    process = subprocess.Popen([sys.executable, "-m", "aerialmanip.cli", "teleop", str(scenario), "--port", "0",
                                "--record", str(record)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = None
        deadline = time.monotonic() + 60
        while port is None and time.monotonic() < deadline:
            found = re.search(r"ws://127\.0\.0\.1:(\d+)/ws", process.stdout.readline())
            port = int(found.group(1)) if found else None
        assert port is not None, "teleop printed no console URL"
        stopped, close_code = asyncio.run(asyncio.wait_for(_watch_until_closed(port), 120))
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 1, err  # diverged: what was flown is saved, exit code 1
    assert stopped["type"] == "stopped" and stopped["record"] == str(record) and close_code == 1001
    assert stopped["reason"].startswith("diverged at t = 3.0")
    assert (record / "result.npz").is_file()


async def _watch_until_closed(port: int, on_hello=None) -> tuple:
    """Watch the session until the server closes the socket; (the last message, the close code)."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    async with connect(f"ws://127.0.0.1:{port}/ws") as websocket:
        await websocket.recv()  # hello
        if on_hello is not None:
            on_hello()
        last = None
        try:
            async for text in websocket:
                last = json.loads(text)
        except ConnectionClosed:
            pass
        return last, websocket.close_code
