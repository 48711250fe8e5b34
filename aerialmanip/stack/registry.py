"""The one list of controllers, compensations and gain sets.

The command line's choices, scenario-file validation, sweeps and the docs read these
tables; adding a controller means adding one :class:`Choice` here (and its stack).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError


@dataclass(frozen=True)
class Choice:
    """A named option: what it is called, one line saying what it does."""

    name: str
    summary: str


CONTROLLERS = (
    Choice("thesis", "the thesis's thrust (eq 3.5) and angular-velocity (eq 3.6) controllers"),
    Choice("se3", "geometric tracking on SE(3) (Lee, Leok & McClamroch 2010) with flatness feed-forward"),
)
COMPENSATIONS = (
    Choice("observer", "the observers' estimates of the arm's force and torque (the thesis)"),
    Choice("none", "no compensation (the observers still run and are logged)"),
    Choice("model", "an oracle: the arm's true reaction from RNEA on the plant, for comparison"),
)
GAIN_SETS = (
    Choice("default", "aerialmanip's gains (docs/observers.md, docs/se3.md)"),
    Choice("table-4.1", "the thesis's Table 4.1, observers integrated explicitly as the thesis did"),
)


def names(choices) -> tuple[str, ...]:
    """The names of a table's choices, in order."""
    return tuple(choice.name for choice in choices)


def check(kind: str, choices, value: str) -> str:
    """``value`` if it names one of ``choices``; else a one-line ConfigError naming them."""
    if value not in names(choices):
        raise ConfigError(f"unknown {kind} '{value}': choose one of {', '.join(names(choices))}")
    return value


def help_text(choices) -> str:
    """'name: summary; ...' for --help."""
    return "; ".join(f"{choice.name}: {choice.summary}" for choice in choices)
