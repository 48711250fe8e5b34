"""Input checks made before a run starts: files, parsed data, run sizes, output folders, results.

Each check raises :class:`~aerialmanip.errors.ConfigError` (or ``AerialManipError``)
with one line naming the file, the field and the value; :func:`one_line` makes sure a
message stays one readable line whatever the input held (newlines, escape sequences,
names thousands of characters long).  The command line prints that line and exits 2.
"""

from __future__ import annotations

import errno
import math
import os
import re
import resource
import stat
from pathlib import Path

from .errors import AerialManipError, ConfigError

MAX_FILE_BYTES = 16 * 2**20
"""Largest scenario (or table) file read, bytes: real ones are a few kB."""

MAX_DEPTH = 32
"""Deepest nesting of tables and lists in a scenario file (real ones nest 4 deep)."""

MAX_NODES = 1_000_000
"""Most values (numbers, strings, lists, tables) in a scenario file."""

MAX_YAML_ALIASES = 50
"""Most YAML aliases (``*name``) in a file: a few are handy, thousands are an expansion bomb."""

MAX_PHYSICS_STEPS = 10**9
"""Most physics steps in one run: at the fastest measured rate this is hours; more would not finish."""

MAX_MESSAGE_WORD = 120
"""A word (a name, a path) longer than this is shortened in messages, characters."""

MAX_MESSAGE = 400
"""A message longer than this (one listing every offending element of a huge file) is
shortened to its start and end, characters: the line stays readable whatever it quotes."""

_CONTROL = re.compile(r"[\x00-\x1f\x7f\x9b]")


# -- messages --------------------------------------------------------------------------------------


def one_line(message: str) -> str:
    """``message`` with control characters escaped (no raw newline or terminal escape
    reaches the user's screen), very long words shortened to their ends, and the whole
    at most about :data:`MAX_MESSAGE` characters."""
    text = _CONTROL.sub(lambda match: match.group(0).encode("unicode_escape").decode("ascii"), str(message))
    text = re.sub(r"\S{%d,}" % (MAX_MESSAGE_WORD + 1), lambda match: shorten(match.group(0)), text)
    return shorten(text, MAX_MESSAGE)


def shorten(text: str, limit: int = MAX_MESSAGE_WORD) -> str:
    """``text`` if it is at most ``limit`` characters, else its start and end around '...'."""
    text = str(text)
    if len(text) <= limit:
        return text
    head = (limit - 3) * 2 // 3
    return f"{text[:head]}...{text[-(limit - 3 - head):]} ({len(text)} characters)"


# -- files ------------------------------------------------------------------------------------------


def read_text_file(path: Path, what: str = "scenario file", limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes (see :func:`read_file_bytes`)."""
    data = read_file_bytes(path, what, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ConfigError(f"{path}: not UTF-8 text (byte {error.start} is {data[error.start]:#04x})") from None


def read_file_bytes(path: Path, what: str = "scenario file", limit: int = MAX_FILE_BYTES, error=ConfigError) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, checked before anything is read.

    Pipes and character devices (/dev/zero) would block or never end, directories and
    symbolic-link loops cannot be read: each is refused with its own reason.
    """
    try:
        info = os.stat(path)
    except OSError as failure:
        if failure.errno == errno.ELOOP:
            raise error(f"{path}: a loop of symbolic links, not a {what}") from None
        if failure.errno in (errno.ENOENT, errno.ENOTDIR):
            raise error(f"{path}: no such {what if error is ConfigError else 'file'}") from None
        raise error(f"{path}: cannot read the {what}: {failure.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(f"{path}: is a directory, not a {what}")
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{path}: not a regular file (a pipe, device or socket), not a {what}")
    if info.st_size > limit:
        raise error(f"{path}: {info.st_size / 2**20:.1f} MB is too large for a {what} (the limit is {limit / 2**20:.0f} MB)")
    try:
        with open(path, "rb") as stream:
            data = stream.read(limit + 1)
    except OSError as failure:
        raise error(f"{path}: cannot read the {what}: {failure.strerror}") from None
    if len(data) > limit:  # it grew while we looked
        raise error(f"{path}: more than {limit / 2**20:.0f} MB, too large for a {what} (the limit)")
    return data


def yaml_safe_load(text: str):
    """``yaml.safe_load`` that refuses more than :data:`MAX_YAML_ALIASES` aliases.

    An alias shares a node, so a "billion laughs" file is small once parsed but
    explodes when walked or converted; real scenario files need none or a few.
    """
    import yaml

    class BoundedLoader(yaml.SafeLoader):
        aliases = 0

        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                BoundedLoader.aliases += 1
                if BoundedLoader.aliases > MAX_YAML_ALIASES:
                    mark = self.peek_event().start_mark
                    raise ConfigError(f"more than {MAX_YAML_ALIASES} YAML aliases (line {mark.line + 1}): "
                                      "an alias expansion bomb is not a scenario")
            return super().compose_node(parent, index)

    loader = BoundedLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def check_tree(data, where: str) -> None:
    """Refuse parsed data nested deeper than :data:`MAX_DEPTH`, with more than
    :data:`MAX_NODES` values, or holding a non-finite number (named by its field path)."""
    stack = [(data, "", 0)]
    count = 0
    while stack:
        node, field, depth = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise ConfigError(f"{where}: more than {MAX_NODES:,} values: not a scenario file")
        if depth > MAX_DEPTH:
            raise ConfigError(f"{where}: field '{field}' is nested more than {MAX_DEPTH} deep")
        if isinstance(node, dict):
            stack.extend((value, f"{field}.{key}" if field else str(key), depth + 1) for key, value in node.items())
        elif isinstance(node, (list, tuple)):
            stack.extend((value, f"{field}[{i}]", depth + 1) for i, value in enumerate(node))
        elif isinstance(node, float) and not math.isfinite(node):
            raise ConfigError(f"{where}: field '{field}' is {node}, not a finite number")


# -- a run's size ----------------------------------------------------------------------------------


MAX_SWEEP_VEHICLES = 100_000
"""Most vehicles in one sweep (and grid points in its spec): building each vehicle's
checked scenario alone takes milliseconds and kilobytes (docs/sweeps.md), so this is
minutes before the first step; the built-in sweeps fly 256."""


def log_bytes_per_sample(robot) -> int:
    """Bytes one logged sample takes (every channel, float64), rounded up: the state,
    the references, the wrenches, the observers and the actuators."""
    n_arm = robot.nq - 7
    return 8 * (1 + robot.nq + robot.nv + 4 * n_arm + 2 * max(len(robot.rotors), 4) + 48)


def memory_limit_bytes() -> tuple[int, str]:
    """Half of what this process may allocate: the smaller of RLIMIT_AS and the memory available."""
    limits = []
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft not in (resource.RLIM_INFINITY, -1):
        limits.append((soft, "the address-space limit"))
    try:
        with open("/proc/meminfo") as stream:
            for line in stream:
                if line.startswith("MemAvailable:"):
                    limits.append((int(line.split()[1]) * 1024, "the memory available"))
    except OSError:
        pass
    if not limits:
        limits.append((8 * 2**30, "8 GB"))
    size, what = min(limits)
    return size // 2, f"half of {what}"


def check_run_size(scenario, robot) -> None:
    """Refuse, before the run, one whose steps, samples or log cannot fit or finish."""
    sim, duration = scenario.sim, scenario.duration
    if sim.dt >= duration:
        raise ConfigError(f"dt = {sim.dt:g} s is not smaller than the duration {duration:g} s: not one physics step")
    if sim.control_dt > duration:
        raise ConfigError(f"control_dt = {sim.control_dt:g} s is longer than the duration {duration:g} s")
    if sim.log_dt > duration:
        raise ConfigError(f"log_dt = {sim.log_dt:g} s is longer than the duration {duration:g} s: the run would log no sample after t = 0")
    steps = duration / sim.dt
    if steps > MAX_PHYSICS_STEPS:
        raise ConfigError(f"{steps:.3g} physics steps (duration {duration:g} s / dt {sim.dt:g} s) would not finish: "
                          f"the limit is {MAX_PHYSICS_STEPS:.0e}")
    samples = math.floor(duration / sim.log_dt) + 2
    needed = 2 * samples * log_bytes_per_sample(robot)  # the log, and its copy when it grows or is saved
    limit, what = memory_limit_bytes()
    if needed > limit:
        raise ConfigError(f"the run's log would need {needed / 1e9:.3g} GB ({samples:.3g} samples every {sim.log_dt:g} s): "
                          f"the limit is {limit / 1e9:.3g} GB ({what}); shorten the run or log less often (log_dt)")


# -- output -----------------------------------------------------------------------------------------


def safe_name(name: str) -> str:
    """``name`` as one folder name: no separators, no '..', nothing but [A-Za-z0-9._-]."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._") or "scenario"
    return cleaned[:80]


def check_out_dir(out: Path, files: tuple[str, ...] = (), option: str = "--out") -> None:
    """Refuse, before the run, an output folder that is a file or cannot be created or
    written, or holding, where the run will write, something that is not a writable
    file (``files``: names or glob patterns, e.g. ``result.npz``, ``fig_*.png``; ``option``:
    the command-line option that named the folder, for the message)."""
    out = Path(out)
    _check_out_folder(out, option)
    for pattern in files:
        for path in out.glob(pattern) if out.is_dir() else ():
            if not path.is_file():
                raise ConfigError(f"{option} {out}: {path.name} exists and is not a file (the run writes it)")
            if not os.access(path, os.W_OK):
                raise ConfigError(f"{option} {out}: {path.name} is not writable (the run writes it)")


def _check_out_folder(out: Path, option: str) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{option} {out}: exists and is not a directory")
    existing = out
    while not existing.exists():
        parent = existing.parent
        if parent == existing:
            break
        existing = parent
    if existing.exists() and not existing.is_dir():
        raise ConfigError(f"{option} {out}: {existing} is not a directory")
    if existing.exists() and not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {out}: {existing} is not writable")


# -- results ----------------------------------------------------------------------------------------

MAX_RESULT_SPAN = 1e7
"""Longest time span of a result that play accepts, s (about 4 months of flight)."""


def check_result(result, where) -> None:
    """Refuse a result whose ``meta`` is not a table or whose time and state are not a flight."""
    import numpy as np

    if not isinstance(result.meta, dict):
        raise AerialManipError(f"{where}: 'meta' is a {type(result.meta).__name__}, not a table")
    robot = result.meta.get("robot")
    if robot is not None and not isinstance(robot, dict):
        raise AerialManipError(f"{where}: meta 'robot' is a {type(robot).__name__}, not a table")
    try:
        t = np.asarray(result.t, dtype=float)
        q = np.asarray(result.q, dtype=float)
        v = np.asarray(result.v, dtype=float)
    except (TypeError, ValueError):
        raise AerialManipError(f"{where}: t, q and v must be numbers") from None
    if t.ndim != 1 or len(t) == 0:
        raise AerialManipError(f"{where}: t must be a list of sample times, got shape {t.shape}")
    if q.ndim != 2 or v.ndim != 2 or len(q) != len(t) or len(v) != len(t):
        raise AerialManipError(f"{where}: q {q.shape} and v {v.shape} must have one row per sample time ({len(t)})")
    if not np.all(np.isfinite(t)):
        raise AerialManipError(f"{where}: t holds a non-finite time at sample {int(np.argmin(np.isfinite(t)))}")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise AerialManipError(f"{where}: t is not increasing (sample {int(np.argmin(np.diff(t) > 0)) + 1})")
    if t[-1] - t[0] > MAX_RESULT_SPAN:
        raise AerialManipError(f"{where}: a time span of {t[-1] - t[0]:.3g} s is not a flight (the limit is {MAX_RESULT_SPAN:.0e} s)")
    n_arm = q.shape[1] - 7 if q.shape[1] - 7 == v.shape[1] - 6 else None  # else the robot's fit names q and v
    _check_channels(result.channels, len(t), n_arm, where)
    if robot is not None:
        _check_robot_meta(robot, where)


THREE_VECTOR_CHANNELS = ("p_ref_W", "w_ref_B", "torque_B", "F_hat_W", "F_true_W", "T_hat_B", "T_true_B",
                         "v_hat_W", "w_hat_B", "f_arm_B", "tau_arm_B")
"""Channels of a result that hold one 3-vector per sample (sim/result.py's table)."""
ARM_CHANNELS = ("q_arm_ref", "tau_arm")
"""Channels with one column per arm joint."""
SENSOR_CLOCK_PREFIXES = ("imu_", "fix_", "heading_", "enc_", "est_")
"""Channels sampled on a sensor's own clock, not on ``t`` (sim/result.py's second table)."""


def _check_channels(channels: dict, samples: int, n_arm: int | None, where) -> None:
    """Every channel numeric; those sampled on ``t`` with one row per sample time, the
    3-vectors with 3 columns and the arm's with one per joint (``n_arm``, when known)."""
    for key, value in channels.items():
        shape, kind = getattr(value, "shape", ()), getattr(getattr(value, "dtype", None), "kind", "O")
        if kind not in "biuf":
            raise AerialManipError(f"{where}: channel '{key}' holds {getattr(value, 'dtype', type(value))}, not numbers")
        if key.startswith(SENSOR_CLOCK_PREFIXES) or key in ("t", "q", "v"):
            continue
        if len(shape) == 0 or shape[0] != samples:
            raise AerialManipError(f"{where}: channel '{key}' has shape {shape}: needs one row per sample time ({samples})")
        if key in THREE_VECTOR_CHANNELS and shape[1:] != (3,):
            raise AerialManipError(f"{where}: channel '{key}' has shape {shape}: needs 3 columns (x, y, z)")
        if key in ARM_CHANNELS and n_arm is not None and shape[1:] != (n_arm,):
            raise AerialManipError(f"{where}: channel '{key}' has shape {shape}: needs one column per arm joint ({n_arm})")


ROBOT_META_KINDS = {"name": str, "urdf": str, "nq": int, "nv": int, "arm_joints": list}
"""What a result's ``meta['robot']`` holds, where it holds it (play reads these)."""


def _check_robot_meta(robot: dict, where) -> None:
    for key, kind in ROBOT_META_KINDS.items():
        value = robot.get(key)
        if value is not None and (not isinstance(value, kind) or isinstance(value, bool)):
            raise AerialManipError(f"{where}: meta robot '{key}' is {shorten(repr(value), 60)}, not {kind.__name__}")
    joints = robot.get("arm_joints") or []
    if not all(isinstance(name, str) for name in joints):
        raise AerialManipError(f"{where}: meta robot 'arm_joints' must be a list of joint names")
    from .params import MAX_MASS

    mass = robot.get("base_mass")
    if mass is not None and (isinstance(mass, bool) or not isinstance(mass, (int, float)) or not math.isfinite(mass)
                             or not 0 < mass <= MAX_MASS):
        raise AerialManipError(f"{where}: meta robot 'base_mass' is {shorten(repr(mass), 60)}, "
                               f"not a mass in (0, {MAX_MASS:g}] kg")
