"""Named scenarios, built from the same data types a user's scenario file uses.

>>> from aerialmanip import scenarios
>>> scenarios.names()
['thesis-4.1', 'thesis-4.2', 'arm-sweep', 'figure8-grasp', 'ground-takeoff', 'pick-and-place', 'wall-push']
>>> scenario = scenarios.get("thesis-4.1", literal=True)
"""

from __future__ import annotations

from ..errors import ConfigError
from ..sim.scenario import Scenario
from . import beyond, thesis, world

_BUILDERS = {
    "thesis-4.1": thesis.section_4_1,
    "thesis-4.2": thesis.section_4_2,
    "arm-sweep": lambda literal=False: _no_literal("arm-sweep", literal) or beyond.arm_sweep(),
    "figure8-grasp": lambda literal=False: _no_literal("figure8-grasp", literal) or beyond.figure8_grasp(),
    "ground-takeoff": lambda literal=False: _no_literal("ground-takeoff", literal) or world.ground_takeoff(),
    "pick-and-place": lambda literal=False: _no_literal("pick-and-place", literal) or world.pick_and_place(),
    "wall-push": lambda literal=False: _no_literal("wall-push", literal) or world.wall_push(),
}


def _no_literal(name: str, literal: bool) -> None:
    if literal:
        raise ConfigError(f"scenario '{name}' has no literal form (only the thesis's scenarios do)")


def names() -> list[str]:
    """The built-in scenario names."""
    return list(_BUILDERS)


def get(name: str, literal: bool = False) -> Scenario:
    """A built-in scenario by name; ``literal`` gives the thesis's literal form where one exists."""
    try:
        builder = _BUILDERS[name]
    except KeyError:
        raise ConfigError(f"unknown scenario '{name}': choose one of {', '.join(names())} or give a scenario file") from None
    return builder(literal=literal)


def describe() -> list[tuple[str, str]]:
    """(name, one-line description) of each built-in scenario."""
    return [(name, get(name).description) for name in names()]
