"""``aerialmanip teleop``: a live session and its front ends, until Ctrl-C.

cli.py needs two lines: ``from .console.command import add_teleop_parser`` and
``add_teleop_parser(commands)``.  The session runs in its own process; the front ends
(the console server; others, such as a MAVLink endpoint, join through
:func:`_front_ends`) run here and talk to it only through its input queue and state
subscriptions.
"""

from __future__ import annotations

import argparse
import os
import signal
import stat
import sys
import time
import webbrowser
from pathlib import Path

from ..errors import ConfigError

MAX_KEY_FILE = 4096  # bytes: a MAVLink signing key file (64 hex digits, or a passphrase) is far smaller


def add_teleop_parser(commands) -> argparse.ArgumentParser:
    """The ``teleop`` subcommand on an ``add_subparsers()`` object."""
    from ..stack import registry

    teleop = commands.add_parser(
        "teleop",
        help="fly the vehicle and arm live from a browser console (keyboard, gamepad, VR) or a websocket program",
        description="Run a live session paced to the wall clock and serve its console on http://HOST:PORT/ "
        "(websocket protocol at ws://HOST:PORT/ws, docs/teleop.md). Starts hovering at 1.5 m unless SCENARIO "
        "starts elsewhere. Runs until Ctrl-C; the session is recorded (result.npz, summary.json, commands.json).",
    )
    teleop.add_argument("scenario", nargs="?", default=None,
                        help="a built-in scenario or a scenario file to start from (its robot, start, controller and rates; "
                        "the operator replaces its references); default: hover at 1.5 m")
    teleop.add_argument("--robot", metavar="SOURCE", help="a URDF file or an example-robot-data name")
    teleop.add_argument("--controller", choices=registry.names(registry.CONTROLLERS), help="default: se3 (or the scenario's)")
    teleop.add_argument("--compensation", choices=registry.names(registry.COMPENSATIONS), help="default: observer (or the scenario's)")
    teleop.add_argument("--gains", metavar="NAME", help=f"gain set: {registry.help_text(registry.GAIN_SETS)}")
    teleop.add_argument("--port", type=int, default=8765, metavar="N", help="console port (default 8765; 0: any free port)")
    teleop.add_argument("--host", default="127.0.0.1", metavar="ADDRESS",
                        help="address to serve on (default 127.0.0.1; another address exposes the console to that network)")
    teleop.add_argument("--https", action="store_true",
                        help="serve HTTPS with a self-signed certificate made on first use (cached; its fingerprint is printed): "
                        "WebXR needs a secure context, which http://<LAN address> is not")
    teleop.add_argument("--record", metavar="DIR", help="where to save the session (default results/teleop-TIMESTAMP)")
    teleop.add_argument("--plots", action="store_true", help="also write the figures of 'simulate' (fig_*.png) when the session ends")
    teleop.add_argument("--open", action="store_true", help="open the console in the default browser")
    teleop.add_argument("--normal-priority", action="store_true",
                        help="do not ask for real-time scheduling for the session's process (by default it asks for "
                        "SCHED_FIFO where the system allows it, so that other work does not delay its chunks)")
    teleop.add_argument("--headless", action="store_true", help="no console server (fly through --mavlink)")
    from ..cli_input import add_mavlink_arguments
    add_mavlink_arguments(teleop)
    teleop.set_defaults(run=run_teleop)
    return teleop


def _scenario(args):
    from ..runner import scenario_from_arguments
    from ..stack import registry

    if args.gains is not None:
        registry.check("gain set", registry.GAIN_SETS, args.gains)
    if args.scenario is None:
        return None
    return scenario_from_arguments(args.scenario, controller=args.controller, compensation=args.compensation,
                                   robot=args.robot, gains=args.gains)


def _front_ends(args, session, robot) -> list:
    """The front ends to run beside the session (each subscribes to it before it starts)."""
    from .server import ConsoleServer

    if args.headless and not args.mavlink:
        raise ConfigError("--headless needs a way in: add --mavlink URL (or --mavlink px4)")
    front_ends = [] if args.headless else [ConsoleServer(session, robot, host=args.host, port=args.port,
                                                                https=args.https)]
    if args.mavlink:
        from ..cli_input import mavlink_options
        from ..live.mavlink import MavlinkFrontEnd
        front_ends.append(MavlinkFrontEnd(session, robot=robot, **mavlink_options(args)))
    return front_ends


class _Signalled(KeyboardInterrupt):
    """SIGTERM or SIGHUP, stopping the session as Ctrl-C does; ``name`` says which."""

    def __init__(self, name: str):
        super().__init__(name)
        self.name = name


def _terminate_as_interrupt(number, frame):
    raise _Signalled(signal.Signals(number).name)


def _tell_progress(front_ends, event: dict) -> None:
    """Pass a step of the session's start to the front ends that show it (the console)."""
    for front_end in front_ends:
        if hasattr(front_end, "progress"):
            front_end.progress(event)


def _pacing_line(saved: dict) -> str:
    if "rtf" not in saved:  # the paced loop itself failed: the recording is all there is
        return ""
    return (f", real-time factor {saved['rtf']:.3f}, lateness p50 {saved['lateness_p50_ms']:.2f} ms, "
            f"p99 {saved['lateness_p99_ms']:.2f} ms, {saved['overruns']} overruns of {saved['chunks']} chunks")


def _check_files(args) -> Path:
    """The record folder and the signing key, checked before anything starts (a flight
    must not be lost at its end to a bad --record; /dev/zero is an endless key file)."""
    from ..inputs import check_out_dir
    from ..live.session import default_record_dir

    record = Path(args.record) if args.record else default_record_dir()
    check_out_dir(record, ("result.npz", "summary.json", "commands.json", "flight.mcap"), option="--record")
    if args.mavlink_key:
        _check_key_file(args.mavlink_key)
    return record


def _check_key_file(path: str) -> None:
    """--mavlink-key: a readable regular file of at most MAX_KEY_FILE bytes."""
    try:
        info = os.stat(path)
    except OSError as error:
        raise ConfigError(f"--mavlink-key {path}: {error.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(f"--mavlink-key {path}: not a regular file (a key is 64 hex digits or a passphrase)")
    if info.st_size > MAX_KEY_FILE:
        raise ConfigError(f"--mavlink-key {path}: {info.st_size} bytes; a key file has at most {MAX_KEY_FILE}")
    if not os.access(path, os.R_OK):
        raise ConfigError(f"--mavlink-key {path}: not readable")


def run_teleop(args) -> int:
    from ..live.session import LiveSession
    from ..robot import load

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be in 0..65535, got {args.port}")
    record = _check_files(args)
    scenario = _scenario(args)
    overrides = {} if scenario is not None else {"controller": args.controller, "compensation": args.compensation,
                                                  "gains": args.gains, "robot": args.robot}
    from ..cli_input import naming_the_input

    with naming_the_input(args.scenario):  # errors found once the robot is loaded name the scenario file
        session = LiveSession(scenario, record=record, mcap=getattr(args, "mcap", False),
                              realtime=not getattr(args, "normal_priority", False), **overrides)
    robot = load(session.scenario.robot)
    front_ends = _front_ends(args, session, robot)
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    signal.signal(signal.SIGHUP, _terminate_as_interrupt)  # the terminal closed
    started = []
    stopped_by = ""
    try:
        for front_end in front_ends:  # ready before the vehicle flies: the page shows the start's progress
            front_end.start()
            started.append(front_end)
        for front_end in front_ends:
            for line in front_end.description.splitlines():
                print(f"aerialmanip teleop: {line}", flush=True)
        print("aerialmanip teleop: the session is starting (the console shows its progress)", flush=True)
        if args.open and not args.headless:
            webbrowser.open(front_ends[0].url)
        session.start(progress=lambda event: _tell_progress(front_ends, event))
        print(f"aerialmanip teleop: flying, at {session.priority}; Ctrl-C to stop and save", flush=True)
        while session.alive:
            time.sleep(0.2)
    except KeyboardInterrupt as interrupt:
        stopped_by = getattr(interrupt, "name", "SIGINT")
    finally:
        saved = session.stop(reason=stopped_by)  # saves, then announces "stopped" to the front ends ...
        for front_end in started:  # ... which pass it on to their clients before they close
            front_end.stop()
    if saved is None:
        print("aerialmanip teleop: the session ended without saving", file=sys.stderr)
        return 1
    print(f"aerialmanip teleop: {saved['reason']}; {saved['t']:.1f} s flown" + _pacing_line(saved))
    print(f"wrote {saved['record']}/result.npz, summary.json, commands.json")
    if args.plots:
        from ..plots import save_all
        from ..sim.result import SimResult

        for path in save_all(SimResult.load(f"{saved['record']}/result.npz"), saved["record"], robot=robot):
            print(f"wrote {path}")
    return 0 if saved.get("status") == "completed" else 1
