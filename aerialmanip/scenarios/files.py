"""Scenario files: the same data as :class:`~aerialmanip.sim.Scenario`, in TOML, YAML or JSON.

A file names its scenario and gives the fields of ``Scenario``; tables give the nested
data.  Example (TOML)::

    name = "hover-gust"
    duration = 8.0
    controller = "se3"            # thesis | se3
    compensation = "observer"     # none | observer | model
    robot = "borinot"             # optional: a URDF path or an example-robot-data name

    [initial]
    p_WB = [0.0, 0.0, 1.5]

    [references.position]
    type = "constant"
    values = [0.0, 0.0, 1.5]

    [references.arm]
    type = "waypoints"
    initial = [0.0, 0.0]
    transitions = [[1.0, 3.0, [0.8, -0.5]]]   # [start s, end s, target rad]

    [[events]]
    type = "gust"
    start = 2.0
    end = 4.0
    force_W = [2.0, 0.0, 0.0]

    [sim]
    dt = 5e-4

A malformed file is refused with one line naming the file, the line and the field.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from pathlib import Path

from ..errors import AerialManipError, ConfigError
from ..inputs import check_tree, read_text_file, yaml_safe_load
from ..sim.scenario import ForceTask, Grip, Gust, InitialState, Payload, References, Release, Scenario, SimConfig, check_event_times
from ..timelines import JointTimelines
from ..timelines import profile_from_dict

TOP_LEVEL_FIELDS = {f.name for f in dataclasses.fields(Scenario)}
TABLES = {
    "sim": {f.name for f in dataclasses.fields(SimConfig)},
    "initial": {f.name for f in dataclasses.fields(InitialState)},
    "references": {"position", "arm", "angular_velocity", "yaw"},
    "force_task": {f.name for f in dataclasses.fields(ForceTask)},
}
EVENT_TYPES = {"payload": Payload, "gust": Gust, "grip": Grip, "release": Release}


def load_scenario_file(path: str | Path) -> Scenario:
    """Read and check a scenario file (.toml, .yaml/.yml or .json).

    Relative paths in it (``robot``, tabulated profiles' ``file``) are relative to the
    file's folder.
    """
    path = Path(path)
    text = read_text_file(path)
    try:
        data = _parse(path, text)
    except ConfigError as error:
        raise ConfigError(error if str(error).startswith(str(path)) else f"{path}: {error}") from None
    return scenario_from_dict(data, path, text, events_within=True)


def scenario_from_dict(data, path: str | Path = "<scenario>", text: str = "", events_within: bool = False) -> Scenario:
    """A checked scenario from a file's table of fields (``path`` and ``text`` name it in errors).

    events_within : refuse events after the table's own duration (a file's mistake);
    off for tables made by shortening a scenario (a sweep's ``duration``), whose later
    events simply do not happen, as with ``simulate --duration``.
    """
    path = Path(path)
    locate = _Locator(path, text)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the file must hold a table of scenario fields")
    check_tree(data, str(path))
    data = _relative_to_file(data, path.parent)
    try:
        _check_types(data, locate)
        return _scenario(data, locate, events_within)
    except ConfigError as error:
        message = str(error)
        if message.startswith(str(path)):
            raise
        raise ConfigError(f"{path}: {message}") from None


def _relative_to_file(data: dict, folder: Path) -> dict:
    """``robot`` as a path relative to the scenario file's folder, when it is a relative path."""
    robot = data.get("robot")
    if isinstance(robot, str) and (robot.endswith(".urdf") or "/" in robot or os.sep in robot):
        candidate = Path(robot).expanduser()
        if not candidate.is_absolute():
            data = dict(data, robot=os.fspath(folder / candidate))
    return data


def read_table_file(path: str | Path) -> dict:
    """A TOML, YAML or JSON file holding one table (``--gains FILE`` and sweep specs use
    this), refused in one line when it nests too deep, holds too much or a non-finite
    number (:func:`~aerialmanip.inputs.check_tree`)."""
    path = Path(path)
    data = _parse(path, read_text_file(path))
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the file must hold a table")
    check_tree(data, str(path))
    return data


# What each field holds, checked before the dataclasses see it: numpy would take the
# first element of a list for a number, and bool("no") is True.
_NUMBER, _TEXT, _FLAG, _TABLE, _LIST = "a number", "a string", "true or false", "a table", "a list"
_TEXT_OR_TABLE = "a name or a table"
FIELD_KINDS = {
    "name": _TEXT, "description": _TEXT, "robot": _TEXT, "controller": _TEXT, "compensation": _TEXT, "gains": _TEXT_OR_TABLE,
    "observer_initial": _TEXT_OR_TABLE, "plant": _TABLE, "sensing": _TEXT_OR_TABLE,
    "duration": _NUMBER, "transient": _NUMBER, "actuator_limits": _FLAG, "literal": _FLAG,
    "references": _TABLE, "initial": _TABLE, "world": _TABLE, "force_task": _TABLE, "sim": _TABLE, "rotor_layout": _TABLE, "events": _LIST, "position_axes": _LIST,
    "sim.dt": _NUMBER, "sim.control_dt": _NUMBER, "sim.log_dt": _NUMBER, "sim.joint_control_dt": _NUMBER,
    "sim.integrator": _TEXT, "rotor_layout.replace_urdf": _FLAG,
    "initial.p_WB": _LIST, "initial.rpy": _LIST, "initial.q_arm": _LIST, "initial.v_W": _LIST, "initial.w_B": _LIST,
}
EVENT_KINDS = {"time": _NUMBER, "mass": _NUMBER, "radius": _NUMBER, "frame": _TEXT, "start": _NUMBER, "end": _NUMBER,
               "force_W": _LIST, "torque_B": _LIST}


def _is_kind(value, kind: str) -> bool:
    if kind == _NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == _TEXT:
        return isinstance(value, str)
    if kind == _FLAG:
        return isinstance(value, bool)
    if kind == _TABLE:
        return isinstance(value, dict)
    if kind == _TEXT_OR_TABLE:
        return isinstance(value, (str, dict))
    return isinstance(value, list)


def _describe(value) -> str:
    kinds = {bool: "true/false", int: "a number", float: "a number", str: "a string", list: "a list", dict: "a table"}
    return f"{kinds.get(type(value), type(value).__name__)} ({value!r})"


def _check_types(data: dict, locate: "_Locator") -> None:
    """Each known field of the file holds the kind of value it must (one line naming it)."""
    for field, kind in FIELD_KINDS.items():
        table, _, key = field.rpartition(".")
        holder = data.get(table) if table else data
        if not isinstance(holder, dict) or key not in holder or holder[key] is None and field == "initial.q_arm":
            continue
        value = holder[key]
        if field == "robot" and value is None:
            continue
        if not _is_kind(value, kind):
            raise locate.fail(field, f"expected {kind}, got {_describe(value)}")
    layout = data.get("rotor_layout")
    if isinstance(layout, dict) and layout.get("type", "x") != "urdf":  # 'urdf' needs the robot
        from ..stack.stacks import rotors_from_layout

        try:  # built now, so that a layout the run cannot use is refused before it
            _check_rotor_bounds(rotors_from_layout(layout))
        except (ConfigError, TypeError, ValueError) as error:
            raise locate.fail("rotor_layout", str(error).removeprefix("rotor_layout: ")) from None
    axes = data.get("position_axes")
    if axes is not None and (len(axes) != 3 or not all(isinstance(x, bool) for x in axes)):
        raise locate.fail("position_axes", f"expected 3 of true/false (x, y, z), got {axes!r}")
    for index, event in enumerate(data.get("events", [])):
        if not isinstance(event, dict):
            continue
        for key, kind in EVENT_KINDS.items():
            if key in event and event[key] is not None and not _is_kind(event[key], kind):  # None: the default
                raise locate.fail("events", f"events[{index}].{key}: expected {kind}, got {_describe(event[key])}")


def _check_rotor_bounds(rotors) -> None:
    """A layout's rotors within the bounds a URDF's rotor blocks are held to (params.py)."""
    from ..params import MAX_MOMENT_COEFFICIENT, MAX_ROTOR_THRUST, at_most

    for rotor in rotors:
        at_most("rotor_layout max_thrust", rotor.max_thrust, MAX_ROTOR_THRUST, "N")
        at_most("rotor_layout moment_coefficient", rotor.moment_coefficient, MAX_MOMENT_COEFFICIENT, "m")


def _parse(path: Path, text: str):
    """The data of a file's text (by its suffix); a parser's RecursionError (JSON and YAML
    recurse per level) is one line like any other nesting too deep."""
    try:
        return _parse_text(path, text)
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply for a scenario, gains or sweep file") from None


def _parse_text(path: Path, text: str):
    suffix = path.suffix.lower()
    if suffix == ".toml":
        try:
            import tomllib
        except ModuleNotFoundError:  # Python 3.10
            import tomli as tomllib
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise ConfigError(f"{path}: malformed TOML: {error}") from None
    if suffix in (".yaml", ".yml"):
        import yaml

        try:
            return yaml_safe_load(text)
        except yaml.YAMLError as error:
            mark = getattr(error, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(error, "problem", None) or "invalid YAML"
            raise ConfigError(f"{path}: malformed YAML{where}: {problem}") from None
    if suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as error:
            raise ConfigError(f"{path}: malformed JSON at line {error.lineno}, column {error.colno}: {error.msg}") from None
    raise ConfigError(f"{path}: unknown scenario file type '{suffix}' (use .toml, .yaml or .json)")


class _Locator:
    """Finds the line of a field in the file's text, for error messages."""

    def __init__(self, path: Path, text: str):
        self.path, self.lines = path, text.splitlines()
        self.folder = path.parent

    def line_of(self, field: str) -> int | None:
        key = field.split(".")[-1].split("[")[0]
        pattern = re.compile(rf'^\s*(-\s*)?"?{re.escape(key)}"?\s*[=:]|^\s*\[+[\w.]*\b{re.escape(key)}\]+')
        for number, line in enumerate(self.lines, start=1):
            if pattern.search(line):
                return number
        return None

    def fail(self, field: str, problem: str) -> ConfigError:
        line = self.line_of(field)
        where = f"{self.path}:{line}" if line else str(self.path)
        return ConfigError(f"{where}: field '{field}': {problem}")


def _scenario(data: dict, locate: _Locator, events_within: bool = True) -> Scenario:
    unknown = sorted(set(data) - TOP_LEVEL_FIELDS)
    if unknown:
        raise locate.fail(unknown[0], f"unknown field; expected one of {', '.join(sorted(TOP_LEVEL_FIELDS))}")
    for required in ("name", "duration", "references"):
        if required not in data:
            raise ConfigError(f"{locate.path}: missing field '{required}'")
    fields = dict(data)
    fields["references"] = _references(data["references"], locate)
    if "sim" in data:
        fields["sim"] = _table(SimConfig, "sim", data["sim"], locate)
    if "sensing" in data:
        fields["sensing"] = _sensing(data["sensing"], locate)
    if "initial" in data:
        fields["initial"] = _table(InitialState, "initial", data["initial"], locate)
    if "world" in data:
        fields["world"] = _world(data["world"], locate)
    if "force_task" in data:
        fields["force_task"] = _table(ForceTask, "force_task", data["force_task"], locate)
    fields["events"] = tuple(_event(i, event, locate) for i, event in enumerate(data.get("events", [])))
    if "position_axes" in fields:
        fields["position_axes"] = tuple(bool(x) for x in fields["position_axes"])
    try:
        scenario = Scenario(**fields)
        check_event_times(scenario, until=scenario.duration if events_within else None)
        return scenario
    except ConfigError as error:
        field = _field_named_in(str(error), data)
        raise locate.fail(field, str(error)) if field else error from None
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{locate.path}: {error}") from None


def _world(values, locate: _Locator):
    from ..world import World

    try:
        return World.from_table(values)
    except ConfigError as error:
        field = str(error).split(" ")[0].split(":")[0]
        raise locate.fail(field if field.startswith("world") else "world", str(error)) from None


def _sensing(values, locate: _Locator):
    from ..sensing import sensing_from_dict

    try:
        return sensing_from_dict(values)
    except ConfigError as error:
        field = str(error).split(":", 1)[0] if str(error).startswith("sensing") else "sensing"
        raise locate.fail(field.split(" ")[0], str(error)) from None


def _field_named_in(message: str, data: dict) -> str | None:
    # The longest name that the message mentions ('observer_initial', not 'initial').
    named = [field for field in data if field in message]
    return max(named, key=len) if named else None


def _table(cls, name: str, values, locate: _Locator):
    if not isinstance(values, dict):
        raise locate.fail(name, "expected a table")
    unknown = sorted(set(values) - TABLES[name])
    if unknown:
        raise locate.fail(f"{name}.{unknown[0]}", f"unknown field; expected one of {', '.join(sorted(TABLES[name]))}")
    try:
        return cls(**values)
    except (ConfigError, TypeError, ValueError) as error:
        field = next((f"{name}.{key}" for key in values if key in str(error)), name)
        raise locate.fail(field, str(error)) from None


def _references(values, locate: _Locator) -> References:
    if not isinstance(values, dict):
        raise locate.fail("references", "expected a table with position (and arm, angular_velocity, yaw)")
    unknown = sorted(set(values) - TABLES["references"])
    if unknown:
        raise locate.fail(f"references.{unknown[0]}", "unknown reference; expected position, arm, angular_velocity or yaw")
    if "position" not in values:
        raise locate.fail("references", "needs a 'position' profile")
    profiles = {}
    for key, table in values.items():
        try:
            if key == "arm" and isinstance(table, dict) and "type" not in table:
                profiles[key] = _joint_timelines(table, locate.folder)
            else:
                profiles[key] = profile_from_dict(table, where=f"references.{key}", base_dir=locate.folder)
        except ConfigError as error:
            raise locate.fail(f"references.{key}", str(error).split(": ", 1)[-1]) from None
    try:
        return References(**profiles)
    except ConfigError as error:
        raise locate.fail("references", str(error)) from None


def _joint_timelines(table: dict, folder: Path) -> JointTimelines:
    """``[references.arm.<joint name or index>]`` tables: one 1-component profile per joint."""
    if not table:
        raise ConfigError("references.arm: give a profile (with a 'type') or one table per joint name or index")
    joints = []
    for key, profile in table.items():
        try:
            joints.append((key, profile_from_dict(profile, where="joint", base_dir=folder)))
        except ConfigError as error:
            raise ConfigError(f"references.arm: joint '{key}': {str(error).removeprefix('joint: ')}") from None
    return JointTimelines(tuple(joints))


def _event(index: int, values, locate: _Locator):
    field = f"events[{index}]"
    if not isinstance(values, dict) or values.get("type") not in EVENT_TYPES:
        raise locate.fail("events", f"{field}: needs type = 'payload', 'gust', 'grip' or 'release'")
    options = {key: value for key, value in values.items() if key != "type"}
    cls = EVENT_TYPES[values["type"]]
    try:
        return cls(**options)
    except (TypeError, ValueError) as error:
        raise locate.fail("events", f"{field}: {error}") from None
    except (ConfigError, AerialManipError) as error:
        raise locate.fail("events", f"{field}: {error}") from None


def scenario_file_dict(scenario: Scenario) -> dict:
    """The table of fields of ``scenario`` as a scenario file holds it (absent profiles left out)."""
    data = json.loads(json.dumps(scenario.to_dict()))  # JSON-plain: lists, not tuples
    data["references"] = {key: value for key, value in data["references"].items() if value is not None}
    return {key: value for key, value in data.items() if value is not None}


def write_scenario_file(scenario: Scenario, path: str | Path) -> Path:
    """Write ``scenario`` as a JSON scenario file that :func:`load_scenario_file` reads back
    to the same numbers (floats are written with all their digits)."""
    path = Path(path)
    if path.suffix.lower() != ".json":
        raise ConfigError(f"{path}: scenario files are written as .json")
    path.write_text(json.dumps(scenario_file_dict(scenario), indent=2) + "\n")
    return path
