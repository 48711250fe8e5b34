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


def _parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from _parsers(child)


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
