"""The command line's own input handling: usage errors, signals, a closed stdout.

Kept out of ``cli.py`` so that the parser there stays a list of commands.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading

from .inputs import one_line


class UsageError(Exception):
    """An argparse usage error, already formatted as the one line to print."""


def one_line_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Make ``parser`` and its subcommands' parsers raise :class:`UsageError` with one line,
    ``aerialmanip CMD: error: ... (see aerialmanip CMD --help)``, instead of printing the
    usage block and exiting."""

    def error(self, message):
        raise UsageError(f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)")

    for each in _parsers(parser):
        each.error = error.__get__(each)
    return parser


def command_names(parser: argparse.ArgumentParser) -> list[str]:
    """The names of ``parser``'s subcommands, in the order they were added."""
    return [name for action in parser._actions if isinstance(action, argparse._SubParsersAction) for name in action.choices]


def _parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from _parsers(child)


@contextlib.contextmanager
def naming_the_input(scenario: str | None, gains: str | None = None):
    """Errors found once the robot is loaded (a joint, a joint gain or a time constant per
    rotor that the robot does not have) name the file they came from: the ``--gains``
    file for a ``gains.`` field it gave, otherwise the scenario file (a built-in
    scenario's name is not a file, and errors about it name none).  The robot's URDF is
    named by the error itself (:attr:`~aerialmanip.model.RobotModel.label`)."""
    from .errors import AerialManipError
    from .runner import is_file_argument

    try:
        yield
    except AerialManipError as error:
        message = str(error)
        if gains is not None and is_file_argument(gains) and message.startswith("gains."):
            source = gains
        elif scenario is not None and is_file_argument(scenario):
            source = scenario
        else:
            raise
        if message.startswith(source):
            raise
        raise type(error)(f"{source}: {message}") from None


def _interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt():
    """SIGTERM (a service manager's or ``kill``'s stop) unwinds like Ctrl-C, so that a
    run saves what it computed instead of dying with nothing written."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def closed_stdout() -> None:
    """After a BrokenPipeError: point stdout at /dev/null so that Python's final flush
    does not print 'Exception ignored ... BrokenPipeError' (the documented recipe)."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def add_mavlink_arguments(parser) -> None:
    """``--mavlink URL`` (repeatable), ``--mavlink-key FILE``, ``--mavlink-origin LAT,LON,ALT``
    on the ``teleop`` parser (docs/mavlink.md)."""
    group = parser.add_argument_group("MAVLink (docs/mavlink.md)")
    group.add_argument("--mavlink", action="append", default=[], metavar="URL",
                       help="a MAVLink link, pymavlink connection string (udpout:127.0.0.1:14550, udpin:127.0.0.1:14540, "
                            "tcpin:127.0.0.1:5760); 'px4' = udpout 14540 + 14550 like PX4 SITL; repeatable")
    group.add_argument("--mavlink-key", metavar="FILE", default=None,
                       help="MAVLink 2 signing key (64 hex digits, or a passphrase): unsigned or wrongly signed input is dropped")
    group.add_argument("--mavlink-origin", metavar="LAT,LON,ALT", default=None,
                       help="geodetic origin of the world frame (default PX4 SITL's: 47.397742,8.545594,488)")


def mavlink_options(args) -> dict:
    """The MAVLink front end's ``urls``, ``key`` and ``origin`` from the parsed ``teleop``
    arguments; a bad one is a ConfigError of one line naming the option."""
    from .errors import ConfigError
    from .live.mavlink_link import GeodeticOrigin, expand_urls, load_signing_key

    origin = GeodeticOrigin()
    if args.mavlink_origin is not None:
        try:
            lat, lon, alt = (float(x) for x in args.mavlink_origin.split(","))
        except ValueError:
            raise ConfigError(f"--mavlink-origin {args.mavlink_origin!r}: expected LAT,LON,ALT (degrees, degrees, metres)") from None
        origin = GeodeticOrigin(lat, lon, alt)
    return {"urls": expand_urls(args.mavlink), "key": load_signing_key(args.mavlink_key) if args.mavlink_key else None,
            "origin": origin}
