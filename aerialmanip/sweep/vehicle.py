"""Vehicles of a sweep: each a concrete scenario file table, plus its robot's URDF if changed.

A :class:`Vehicle` is plain data (numbers, strings, dicts): it is what travels to a
Dask worker, what ``--export`` writes, and what every engine builds its run from, by
the same :func:`~aerialmanip.scenarios.files.scenario_from_dict` that reads a
scenario file, so a vehicle and its exported file are the same scenario.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ConfigError
from ..scenarios.files import scenario_file_dict, scenario_from_dict
from ..sim.scenario import Scenario
from .spec import SweepSpec

SCENARIO_SUFFIXES = (".toml", ".yaml", ".yml", ".json")
INERTIA_FIELDS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_STEP = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


@dataclass(frozen=True)
class Vehicle:
    """Vehicle ``index`` of a sweep: its parameter ``values`` (by path), its scenario as a
    scenario file's table, and the text of its robot's URDF when the sweep changes the
    robot (None: the scenario's robot as it is)."""

    index: int
    values: dict
    scenario: dict
    urdf: str | None = None
    checked: Scenario | None = field(default=None, compare=False, repr=False)
    """The Scenario ``scenario`` reads as, kept from the check :func:`make_vehicles` made
    (building a vehicle does not read its table a second time); None: read when built."""

    def build(self, urdf_dir: str | os.PathLike | None = None, robots: dict | None = None) -> tuple[Scenario, object]:
        """(Scenario, robot): a changed URDF is written (by content hash) into ``urdf_dir``
        (default: a temporary folder) and loaded.  ``robots``: a cache of loaded robots by
        source, shared by the vehicles of one run (the simulator copies the model it changes)."""
        from ..robot import load

        if self.checked is not None and self.urdf is None:
            scenario = self.checked
        else:
            data = copy.deepcopy(self.scenario)
            if self.urdf is not None:
                data["robot"] = str(write_urdf(self.urdf, urdf_dir))
            scenario = scenario_from_dict(data, f"<vehicle {self.index}>")
        robots = {} if robots is None else robots
        if scenario.robot not in robots:
            robots[scenario.robot] = load(scenario.robot)
        return scenario, robots[scenario.robot]


def write_urdf(text: str, folder: str | os.PathLike | None = None) -> Path:
    """Write a URDF named by its content's hash (the same robot, the same file)."""
    folder = Path(folder) if folder is not None else Path(tempfile.gettempdir()) / "aerialmanip-sweep-urdf"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"robot-{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf"
    if not path.exists():
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        partial.write_text(text)
        partial.replace(path)  # atomic: workers sharing the folder never read half a file
    return path


def base_scenario(spec: SweepSpec) -> Scenario:
    """The spec's scenario with its ``base`` changes and duration override applied."""
    from .. import scenarios
    from ..scenarios.files import load_scenario_file

    source = spec.scenario
    scenario = load_scenario_file(source) if source.endswith(SCENARIO_SUFFIXES) else scenarios.get(source)
    data = _merge(scenario_file_dict(scenario), spec.base)
    if spec.duration is not None:
        data["duration"] = spec.duration
    return scenario_from_dict(data, f"sweep '{spec.name}' base")


def make_vehicles(spec: SweepSpec, count: int | None = None, indices=None) -> list[Vehicle]:
    """Vehicles ``indices`` (default all ``count``, default the spec's count) of the sweep;
    each one's scenario is checked, a bad value is one ConfigError naming the path."""
    base = base_scenario(spec)
    data = scenario_file_dict(base)
    robot_text = None
    count = spec.count() if count is None else count
    vehicles = []
    for k in (range(count) if indices is None else indices):
        values = spec.values(k)
        scenario = copy.deepcopy(data)
        robot_changes = {}
        for path, value in values.items():
            if path.startswith("robot."):
                robot_changes[path] = value
            elif path.startswith("gains."):
                _set_gain(scenario, base, path, value)
            else:
                _set_path(scenario, path, value, spec.name)
        urdf = None
        if robot_changes:
            if robot_text is None:
                robot_text = _urdf_text(base.robot)
            urdf = _changed_urdf(robot_text, robot_changes, spec.name)
        vehicle = Vehicle(index=k, values=values, scenario=scenario, urdf=urdf)
        if not robot_changes:
            vehicle = dataclasses.replace(vehicle, checked=_check(vehicle, spec.name))
        vehicles.append(vehicle)
    return vehicles


def _check(vehicle: Vehicle, sweep: str) -> Scenario:
    """The vehicle's Scenario, read from its table (a bad value: one ConfigError naming it)."""
    try:
        return scenario_from_dict(copy.deepcopy(vehicle.scenario), f"sweep '{sweep}' vehicle {vehicle.index}")
    except ConfigError as error:
        raise ConfigError(f"{error} (parameters {vehicle.values})") from None


def _merge(data: dict, changes: dict) -> dict:
    merged = copy.deepcopy(data)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def _steps(path: str) -> list:
    steps, position = [], 0
    for match in _STEP.finditer(path):
        steps.append(int(match.group(2)) if match.group(2) is not None else match.group(1))
        position = match.end()
    if not steps or position != len(path) or "".join(
        (f"[{s}]" if isinstance(s, int) else ("." if i else "") + s) for i, s in enumerate(steps)) != path:
        raise ConfigError(f"parameter path '{path}': write fields with '.' and list items with [i], e.g. 'events[0].mass'")
    return steps


def _set_path(data: dict, path: str, value: float, sweep: str) -> None:
    """Set the scalar at ``path`` of a scenario table; it must already hold a number."""
    steps = _steps(path)
    try:
        node = data
        for step in steps[:-1]:
            node = node[step]
        current = node[steps[-1]]
    except (KeyError, IndexError, TypeError):
        raise ConfigError(f"sweep '{sweep}': parameter path '{path}' is not in the scenario (set it in the spec's base first)") from None
    if isinstance(current, bool) or not isinstance(current, (int, float)):
        raise ConfigError(f"sweep '{sweep}': parameter path '{path}' holds {current!r}, not a number")
    node[steps[-1]] = value


def _set_gain(data: dict, base: Scenario, path: str, value: float) -> None:
    """``gains.<group>.<field>[i]``: one number of the scenario's gain set, as an override in
    the scenario's gains table (``{"set": name, group: {field: value}}``)."""
    steps = _steps(path)
    if len(steps) not in (3, 4) or not isinstance(steps[1], str) or not isinstance(steps[2], str):
        raise ConfigError(f"parameter path '{path}': gains are 'gains.<group>.<field>' or 'gains.<group>.<field>[i]'")
    group, name = steps[1], steps[2]
    overrides = data.get("gains")
    if not isinstance(overrides, dict):
        overrides = data["gains"] = {"set": overrides or "default"}
    current = overrides.get(group, {}).get(name)
    if current is None:
        gains = _gain_table(json.dumps(base.gains), base.robot)
        if group not in gains or not isinstance(gains[group], dict) or name not in gains[group]:
            raise ConfigError(f"parameter path '{path}': the gain set has no gain '{group}.{name}'")
        current = copy.deepcopy(gains[group][name])
    if len(steps) == 4:
        if not isinstance(current, list) or steps[3] >= len(current):
            raise ConfigError(f"parameter path '{path}': '{group}.{name}' has no item {steps[3]}")
        current[steps[3]] = value
    else:
        current = [value] * len(current) if isinstance(current, list) else value
    overrides.setdefault(group, {})[name] = current


@functools.lru_cache(maxsize=8)
def _gain_table(gains_json: str, robot: str | None) -> dict:
    """The scenario's gains (a set's name or a table) as a full table (loaded once per sweep)."""
    from ..robot import load
    from ..stack.gains import gain_set

    return gain_set(json.loads(gains_json), load(robot)).to_dict()


def _urdf_text(source) -> str:
    from ..model import resolve_source

    return resolve_source(source)[0].read_text()


def _changed_urdf(text: str, changes: dict, sweep: str) -> str:
    """The URDF with ``robot.<link>.mass`` / ``robot.<link>.inertia.<ixx..izz>`` values replaced."""
    root = ET.fromstring(text)
    for path, value in changes.items():
        steps = path.split(".")
        link = root.find(f"link[@name='{steps[1]}']") if len(steps) > 2 else None
        inertial = link.find("inertial") if link is not None else None
        if inertial is None:
            raise ConfigError(f"sweep '{sweep}': parameter path '{path}': the robot has no link '{steps[1]}' with an inertial")
        if steps[2:] == ["mass"]:
            inertial.find("mass").set("value", repr(value))
        elif len(steps) == 4 and steps[2] == "inertia" and steps[3] in INERTIA_FIELDS:
            inertial.find("inertia").set(steps[3], repr(value))
        else:
            raise ConfigError(f"sweep '{sweep}': parameter path '{path}': use robot.<link>.mass or robot.<link>.inertia.<{'|'.join(INERTIA_FIELDS)}>")
    return ET.tostring(root, encoding="unicode")
