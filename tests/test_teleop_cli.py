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
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    assert "wrote" in out and (record / "result.npz").is_file() and (record / "summary.json").is_file()
    commands = json.loads((record / "commands.json").read_text())
    assert any(c.get("velocity_W") == [0.0, 0.0, 0.5] for c in commands)
    html = tmp_path / "flight.html"
    assert main(["play", str(record / "result.npz"), "--html", str(html)]) == 0
    assert html.stat().st_size > 10_000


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
