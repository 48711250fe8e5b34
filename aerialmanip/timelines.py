"""Profiles beyond the analytic ones: tabulated samples, and one timeline per arm joint.

:class:`Tabulated`
    Samples ``(t_i, y_i)`` from a CSV file or an inline table, interpolated by a
    septic (degree 7) interpolating B-spline with zero velocity, acceleration and
    jerk at the first and last sample, held constant outside.  Why septic: the SE(3)
    controller takes the reference up to snap; a degree-7 spline is C6 between the
    end samples, so position to snap are continuous there, and its three clamped
    end conditions per end join the holds with continuous velocity, acceleration
    and jerk (snap jumps there, exactly as with the septic blend of waypoints).  A
    quintic spline would be C4 inside but could clamp only velocity and
    acceleration, so jerk would jump at the ends; a quintic Hermite needs the
    derivatives at every sample, which a table does not give.  An interpolating
    spline passes through every sample; between sparse samples around a sharp
    change it overshoots: sample finely, or use waypoints.
:class:`JointTimelines`
    One profile per arm joint, keyed by the joint's URDF name or its index;
    :meth:`JointTimelines.bind` resolves the keys against a robot's arm joints.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError
from .trajectories import ORDERS, Constant, Lissajous, Profile, Sinusoids, Transition, Waypoints, _held

SPLINE_DEGREE = 7
MAX_TABLE_ROWS = 1_000_000
MAX_TABLE_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class Tabulated(Profile):
    """Samples ``values[i]`` (dim,) at ``times[i]`` (s, strictly increasing, at least 2),
    interpolated as the module doc says.  ``source``: the file they came from, if any."""

    times: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]
    source: str | None = None
    dim: int = field(init=False)

    def __post_init__(self):
        times, values = _checked_table(self.times, self.values, self.source or "tabulated profile")
        object.__setattr__(self, "times", tuple(times.tolist()))
        object.__setattr__(self, "values", tuple(tuple(row) for row in values.tolist()))
        object.__setattr__(self, "dim", values.shape[1])
        from scipy.interpolate import make_interp_spline  # lazy: only tabulated profiles need scipy

        clamped = [(order, np.zeros(values.shape[1])) for order in (1, 2, 3)]
        spline = make_interp_spline(times, values, k=SPLINE_DEGREE, bc_type=(clamped, clamped), axis=0)
        object.__setattr__(self, "_pieces", tuple(spline.derivative(k) if k else spline for k in range(ORDERS)))
        object.__setattr__(self, "_before", _held(values[0]))
        object.__setattr__(self, "_after", _held(values[-1]))

    def derivatives(self, t: float) -> np.ndarray:
        if t <= self.times[0]:
            return self._before
        if t >= self.times[-1]:
            return self._after
        return np.array([piece(t) for piece in self._pieces])

    def to_dict(self) -> dict:
        out = {"type": "tabulated", "times": list(self.times), "values": [list(row) for row in self.values]}
        if self.source is not None:
            out["source"] = self.source
        return out


def _checked_table(times, values, where: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: times and values must be numbers (values: one row per time)") from None
    if values.ndim == 1:
        values = values[:, None]
    if times.ndim != 1 or values.ndim != 2 or len(times) != len(values):
        raise ConfigError(f"{where}: needs one row of values per time, got {times.shape} times and {values.shape} values")
    if len(times) < 2 or values.shape[1] < 1:
        raise ConfigError(f"{where}: needs at least 2 samples with at least one value, got {len(times)}")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
        raise ConfigError(f"{where}: times and values must be finite")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        index = int(np.argmax(steps <= 0.0)) + 1
        raise ConfigError(f"{where}: times must increase strictly; sample {index} at {times[index]:g} s does not")
    return times, values


def read_table(path: Path, where: str) -> tuple[np.ndarray, np.ndarray]:
    """``(times (n,), values (n, dim))`` from a CSV file: time in s in the first column, one
    column per component; ``#`` comments and one header line are skipped.

    Errors name the file, line and column, and never quote the file: ``file`` may name
    any file the user can read, which need not be a table (nor theirs to show)."""
    from .inputs import read_text_file

    try:
        text = read_text_file(path, "table file", MAX_TABLE_BYTES)
    except ConfigError as error:
        raise ConfigError(f"{where}: {error}") from None
    rows, header_seen = [], False
    for number, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0]
        if not content.strip():
            continue
        cells = content.split(",")
        try:
            rows.append([float(cell) for cell in cells])
        except ValueError:
            if rows or header_seen:
                column = _first_bad_column(content, cells)
                raise ConfigError(f"{where}: {path}:{number}:{column}: not a row of numbers "
                                  "(a row is 'time, value[, value...]')") from None
            header_seen = True  # one header line before the numbers
            continue
        if len(rows) > MAX_TABLE_ROWS:
            raise ConfigError(f"{where}: table file {path} has more than {MAX_TABLE_ROWS} rows")
    widths = {len(row) for row in rows}
    if len(widths) > 1:
        raise ConfigError(f"{where}: {path}: rows have different numbers of columns ({sorted(widths)})")
    if not rows or widths.pop() < 2:
        raise ConfigError(f"{where}: {path}: needs rows of 'time, value[, value...]'")
    table = np.array(rows)
    return table[:, 0], table[:, 1:]


def _first_bad_column(line: str, cells: list[str]) -> int:
    """The 1-based character column where the first cell that is not a number starts."""
    column = 1
    for cell in cells:
        try:
            float(cell)
        except ValueError:
            return column + len(cell) - len(cell.lstrip())
        column += len(cell) + 1
    return column


def tabulated_from_dict(data: dict, where: str, base_dir=None) -> Tabulated:
    """A tabulated profile from ``{type, file}`` (a CSV path, relative to ``base_dir``) or
    ``{type, times, values}``."""
    unknown = sorted(set(data) - {"type", "file", "times", "values", "source"})
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}' of a tabulated profile (file, or times and values)")
    if "file" in data:
        if not isinstance(data["file"], str) or not data["file"]:
            raise ConfigError(f"{where}: file must be a path, got {data['file']!r}")
        path = Path(data["file"]).expanduser()
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        times, values = read_table(path, where)
        return Tabulated(times, values, source=os.fspath(path))
    if "times" not in data or "values" not in data:
        raise ConfigError(f"{where}: a tabulated profile needs a 'file' or both 'times' and 'values'")
    try:
        return Tabulated(data["times"], data["values"], source=data.get("source"))
    except ConfigError as error:
        raise ConfigError(f"{where}: {error}") from None


@dataclass(frozen=True)
class JointTimelines:
    """One profile (1 component each) per arm joint, keyed by URDF joint name or index.

    Joints not named hold zero.  Not a profile until :meth:`bind` resolves the keys.
    """

    joints: tuple[tuple[str | int, Profile], ...]

    def __post_init__(self):
        for key, profile in self.joints:
            if profile.dim != 1:
                raise ConfigError(f"references.arm: joint '{key}': its profile has {profile.dim} components, expected 1")

    def bind(self, joint_names, robot: str = "the robot") -> "BoundJointTimelines":
        """The per-joint profiles as one profile over the robot's arm joints ``joint_names``.

        robot : how errors name the robot (e.g. :attr:`RobotModel.label
        <aerialmanip.model.RobotModel.label>`, which names its URDF)."""
        names = list(joint_names)
        slots: dict[int, Profile] = {}
        for key, profile in self.joints:
            index = _joint_index(key, names, robot)
            if index in slots:
                raise ConfigError(f"references.arm: joint '{key}' has two timelines (joint {index} = '{names[index]}')")
            slots[index] = profile
        return BoundJointTimelines(tuple(slots.get(i) for i in range(len(names))))

    def to_dict(self) -> dict:
        return {str(key): profile.to_dict() for key, profile in self.joints}


def _joint_index(key, names: list[str], robot: str) -> int:
    if isinstance(key, str) and key in names:
        return names.index(key)
    text = str(key)
    listed = ", ".join(names) or "none"
    if text.lstrip("-").isdigit():
        index = int(text)
        if 0 <= index < len(names):
            return index
        raise ConfigError(f"references.arm.{text}: joint index {index} is out of range "
                          f"({robot} has {len(names)} arm joints: {listed})")
    raise ConfigError(f"references.arm.{text}: unknown joint '{key}' ({robot} has joints {listed}; or give an index)")


@dataclass(frozen=True)
class BoundJointTimelines(Profile):
    """Per-joint profiles over all arm joints (None: that joint holds zero)."""

    profiles: tuple[Profile | None, ...]
    dim: int = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "dim", len(self.profiles))

    def derivatives(self, t: float) -> np.ndarray:
        out = np.zeros((ORDERS, self.dim))
        for index, profile in enumerate(self.profiles):
            if profile is not None:
                out[:, index] = profile.derivatives(t)[:, 0]
        return out

    def to_dict(self) -> dict:
        return {str(i): p.to_dict() for i, p in enumerate(self.profiles) if p is not None}


def peak_derivatives(profile: Profile, start: float, end: float, samples: int = 20001) -> np.ndarray:
    """Largest |d^k y / dt^k| over [start, end] for k = 0..4, per component: (5, dim)."""
    times = np.linspace(start, end, samples)
    return np.max(np.abs(np.array([profile.derivatives(t) for t in times])), axis=0)


PROFILE_TYPES = ("waypoints", "sinusoids", "constant", "figure_eight", "tabulated")
PROFILE_FIELDS = {
    "waypoints": ("initial", "transitions", "blend"),
    "sinusoids": ("amplitude", "frequency", "phase", "offset"),
    "constant": ("values",),
    "figure_eight": ("center", "half_length", "half_width", "period", "start", "ramp", "stop"),
}
"""The fields of each profile type besides ``type`` (tabulated checks its own): any other
is refused, not dropped (a per-joint table beside a ``type`` was silently ignored)."""


def profile_from_dict(data: dict, where: str = "profile", base_dir=None) -> Profile:
    """Build a profile from its ``to_dict`` form (scenario files use this).

    base_dir : where a tabulated profile's relative ``file`` is (the scenario file's folder).
    """
    if not isinstance(data, dict) or "type" not in data:
        raise ConfigError(f"{where}: expected a table with a 'type' ({', '.join(PROFILE_TYPES)})")
    kind = data["type"]
    unknown = sorted(map(str, set(data) - {"type", *PROFILE_FIELDS.get(kind, ())}))
    if kind in PROFILE_FIELDS and unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}' of a {kind} profile "
                          f"(it takes {', '.join(PROFILE_FIELDS[kind])}; per-joint tables go without a 'type')")
    if kind == "tabulated":
        return tabulated_from_dict(data, where, base_dir)
    try:
        if kind == "waypoints":
            transitions = tuple(Transition(float(a), float(b), tuple(float(x) for x in target)) for a, b, target in data.get("transitions", []))
            return Waypoints(tuple(data["initial"]), transitions, blend=data.get("blend", "septic"))
        if kind == "sinusoids":
            dim = len(data["amplitude"])
            return Sinusoids(
                tuple(data["amplitude"]),
                tuple(data.get("frequency", [0.0] * dim)),
                tuple(data.get("phase", [0.0] * dim)),
                tuple(data.get("offset", [0.0] * dim)),
            )
        if kind == "constant":
            return Constant(tuple(data["values"]))
        if kind == "figure_eight":
            stop = data.get("stop")
            return Lissajous(
                tuple(data["center"]), float(data["half_length"]), float(data["half_width"]), float(data["period"]),
                float(data.get("start", 0.0)), float(data.get("ramp", 2.0)), math.inf if stop is None else float(stop),
            )
    except KeyError as missing:
        raise ConfigError(f"{where}: {kind} profile needs the field {missing}") from None
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{where}: invalid {kind} profile: {error}") from None
    raise ConfigError(f"{where}: unknown profile type '{kind}' ({', '.join(PROFILE_TYPES)})")
