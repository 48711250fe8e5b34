"""Every input checked before the run: one line on stderr, exit code 2, no traceback (issue 11, §3).

Each case runs the command line in this process (``aerialmanip.cli.main``, fast) and
asserts the exit code, exactly one stderr line ``aerialmanip CMD: error: ...`` naming
the problem, no traceback, a bounded time (a hang or a run that starts instead of being
refused shows up here) and a bounded growth of this process's peak memory.  Signals,
pipes and resource limits need a real process: those cases use a subprocess with a
timeout and an RLIMIT_AS.
"""

from __future__ import annotations

import copy
import json
import math
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from aerialmanip.cli import main

SECONDS = 60.0  # a hang guard: the slowest refusal takes 2.5 s at load 8 (warm cache); what judges a refusal
# is the exit code, the one line and, where a run could start, that nothing was written; not the wall clock
MEGABYTES = 400.0  # growth of the peak resident set allowed per case

BASE = {
    "name": "bad-input",
    "duration": 0.2,
    "references": {
        "position": {"type": "constant", "values": [0.0, 0.0, 1.0]},
        "arm": {"type": "waypoints", "initial": [0.0, 0.0], "transitions": [[0.05, 0.1, [0.1, 0.1]]]},
    },
    "initial": {"p_WB": [0.0, 0.0, 1.0]},
    "events": [],
    "sim": {"dt": 1e-3, "control_dt": 1e-3, "log_dt": 1e-2},
}


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _one_line(code: int, err: str, command: str, expected_code: int = 2) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == expected_code, err
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"aerialmanip {command}: error: "), lines[0]
    assert len(lines[0]) < 600, lines[0]
    return lines[0]


def _run(argv, capsys, command: str, *needles: str, expected_code: int = 2) -> str:
    capsys.readouterr()
    before, start = _peak_mb(), time.monotonic()
    code = main([str(a) for a in argv])
    elapsed, grown = time.monotonic() - start, _peak_mb() - before
    captured = capsys.readouterr()
    line = _one_line(code, captured.err, command, expected_code)
    for needle in needles:
        assert needle in line, line
    assert elapsed < SECONDS, f"{elapsed:.1f} s"
    assert grown < MEGABYTES, f"{grown:.0f} MB"
    return line


def _set(data: dict, path: str, value):
    keys = path.split(".")
    node = data
    for key in keys[:-1]:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


_DELETE = object()
NAN, INF = float("nan"), float("inf")


def _scenario_file(tmp_path: Path, changes: dict, suffix: str = ".json") -> Path:
    data = copy.deepcopy(BASE)
    for path, value in changes.items():
        _set(data, path, value)
    path = tmp_path / f"scenario{suffix}"
    path.write_text(json.dumps(data))  # json writes NaN / Infinity, which Python's reader accepts
    return path


def _gust(**fields):
    return {"type": "gust", "start": 0.05, "end": 0.1, "force_W": [1.0, 0.0, 0.0], **fields}


def _payload(**fields):
    return {"type": "payload", "time": 0.1, "mass": 0.1, **fields}


# -- scenario files: types, shapes, sizes, values ------------------------------------------------

FIELD_CASES = [
    # wrong types: a string where a number belongs, a list where a number belongs, ...
    ("duration-string", {"duration": "long"}, "duration"),
    ("duration-list", {"duration": [1.0, 2.0]}, "duration"),
    ("duration-table", {"duration": {"s": 1}}, "duration"),
    ("duration-bool", {"duration": True}, "duration"),
    ("name-number", {"name": 5}, "name"),
    ("name-list", {"name": ["a"]}, "name"),
    ("description-number", {"description": 5}, "description"),
    ("references-string", {"references": "up"}, "references"),
    ("position-string", {"references.position": "up"}, "references.position"),
    ("position-values-string", {"references.position.values": "abc"}, "references.position"),
    ("position-values-2", {"references.position.values": [0.0, 1.0]}, "position"),
    ("position-values-nested", {"references.position.values": [[0.0, 0.0, 1.0]]}, "references.position"),
    ("position-values-table", {"references.position.values": {"x": 1}}, "references.position"),
    ("position-type-unknown", {"references.position.type": "spiral"}, "spiral"),
    ("position-type-missing", {"references.position.type": _DELETE}, "type"),
    ("arm-initial-3-for-2-joints", {"references.arm.initial": [0.0, 0.0, 0.0]}, "arm"),
    ("arm-initial-number", {"references.arm.initial": 1.0}, "references.arm"),
    ("arm-transitions-string", {"references.arm.transitions": "soon"}, "references.arm"),
    ("arm-transition-short", {"references.arm.transitions": [[0.1]]}, "references.arm"),
    ("arm-transition-target-3", {"references.arm.transitions": [[0.05, 0.1, [1.0, 2.0, 3.0]]]}, "arm"),
    ("arm-transition-reversed", {"references.arm.transitions": [[0.1, 0.05, [0.1, 0.1]]]}, "references.arm"),
    ("yaw-2", {"references.yaw": {"type": "constant", "values": [0.0, 0.0]}}, "yaw"),
    ("angular-velocity-2", {"references.angular_velocity": {"type": "sinusoids", "amplitude": [1.0, 2.0]}}, "angular"),
    ("sinusoid-amplitude-number", {"references.angular_velocity": {"type": "sinusoids", "amplitude": 1.0}}, "angular_velocity"),
    ("initial-string", {"initial": "hover"}, "initial"),
    ("initial-p-number", {"initial.p_WB": 1.0}, "p_WB"),
    ("initial-p-2", {"initial.p_WB": [1.0, 2.0]}, "p_WB"),
    ("initial-p-strings", {"initial.p_WB": ["a", "b", "c"]}, "p_WB"),
    ("initial-q-arm-3", {"initial.q_arm": [0.0, 0.0, 0.0]}, "q_arm"),
    ("initial-rpy-table", {"initial.rpy": {"roll": 1}}, "rpy"),
    ("initial-w-string", {"initial.w_B": "fast"}, "w_B"),
    ("initial-unknown", {"initial.speed": 1.0}, "initial.speed"),
    ("events-string", {"events": "gusty"}, "events"),
    ("events-number", {"events": [1]}, "events"),
    ("event-type-unknown", {"events": [{"type": "storm"}]}, "events"),
    ("gust-start-string", {"events": [_gust(start="now")]}, "events[0]"),
    ("gust-force-2", {"events": [_gust(force_W=[1.0, 2.0])]}, "force_W"),
    ("gust-unknown-field", {"events": [_gust(strength=3)]}, "events[0]"),
    ("payload-mass-string", {"events": [_payload(mass="heavy")]}, "mass"),
    ("payload-frame-number", {"events": [_payload(frame=5)]}, "frame"),
    ("payload-frame-missing", {"events": [_payload(frame="no_such_frame")]}, "no_such_frame"),
    ("sim-string", {"sim": "fast"}, "sim"),
    ("sim-dt-string", {"sim.dt": "small"}, "dt"),
    ("sim-dt-list", {"sim.dt": [1e-3]}, "dt"),
    ("sim-integrator-number", {"sim.integrator": 4}, "integrator"),
    ("sim-log-dt-zero", {"sim.log_dt": 0}, "log_dt"),
    ("sim-control-not-multiple", {"sim.control_dt": 1.5e-3}, "control_dt"),
    ("controller-number", {"controller": 5}, "controller"),
    ("controller-unknown", {"controller": "pid"}, "pid"),
    ("compensation-list", {"compensation": []}, "compensation"),
    ("gains-number", {"gains": 3}, "gains"),
    ("gains-unknown", {"gains": "fast"}, "fast"),
    ("actuator-limits-string", {"actuator_limits": "yes"}, "actuator_limits"),
    ("literal-string", {"literal": "no"}, "literal"),
    ("transient-string", {"transient": "short"}, "transient"),
    ("position-axes-string", {"position_axes": "xyz"}, "position_axes"),
    ("position-axes-2", {"position_axes": [True, False]}, "position_axes"),
    ("rotor-layout-string", {"rotor_layout": "x"}, "rotor_layout"),
    ("rotor-layout-unknown", {"rotor_layout": {"type": "star"}}, "rotor_layout"),
    ("robot-number", {"robot": 5}, "robot"),
    ("robot-missing-file", {"robot": "no/such/robot.urdf"}, "robot.urdf"),
    ("unknown-field", {"speed": 3.0}, "speed"),
    # non-finite numbers anywhere
    ("duration-nan", {"duration": NAN}, "duration"),
    ("duration-inf", {"duration": INF}, "duration"),
    ("position-nan", {"references.position.values": [NAN, 0.0, 1.0]}, "position"),
    ("arm-transition-nan", {"references.arm.transitions": [[NAN, 0.1, [0.1, 0.1]]]}, "references.arm"),
    ("arm-target-inf", {"references.arm.transitions": [[0.05, 0.1, [INF, 0.1]]]}, "references.arm"),
    ("initial-p-inf", {"initial.p_WB": [0.0, INF, 1.0]}, "p_WB"),
    ("gust-force-nan", {"events": [_gust(force_W=[NAN, 0.0, 0.0])]}, "force_W"),
    ("payload-time-inf", {"events": [_payload(time=INF)]}, "time"),
    ("sim-dt-nan", {"sim.dt": NAN}, "dt"),
    ("transient-nan", {"transient": NAN}, "transient"),
    ("rotor-layout-nan", {"rotor_layout": {"type": "x", "arm_length": NAN, "max_thrust": 15.0, "moment_coefficient": 0.016}},
     "rotor_layout"),
    # events before 0 or after the end; steps not smaller than the run; no sample
    ("gust-before-0", {"events": [_gust(start=-1.0, end=0.1)]}, "events[0]"),
    ("gust-after-end", {"events": [_gust(start=0.1, end=100.0)]}, "events[0]"),
    ("payload-before-0", {"events": [_payload(time=-0.5)]}, "events[0]"),
    ("payload-after-end", {"events": [_payload(time=100.0)]}, "events[0]"),
    ("dt-equals-duration", {"sim": {"dt": 0.2, "control_dt": 0.2, "log_dt": 0.2}}, "dt"),
    ("dt-above-duration", {"sim": {"dt": 0.5, "control_dt": 0.5, "log_dt": 0.5}}, "dt"),
    ("log-dt-above-duration", {"sim.log_dt": 0.5}, "log_dt"),
]


@pytest.mark.parametrize("changes, needle", [case[1:] for case in FIELD_CASES], ids=[case[0] for case in FIELD_CASES])
def test_a_bad_scenario_field_is_one_line_naming_it(changes, needle, tmp_path, capsys):
    path = _scenario_file(tmp_path, changes)
    line = _run(["simulate", path, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate", needle)
    assert str(path) in line or "scenario" in line
    assert not (tmp_path / "out").exists()  # refused before the run: nothing written


TEXT_CASES = [
    ("toml-nan", ".toml", 'name = "t"\nduration = nan\n[references.position]\ntype = "constant"\nvalues = [0, 0, 1]\n', "duration"),
    ("toml-inf-in-list", ".toml", 'name = "t"\nduration = 1.0\n[references.position]\ntype = "constant"\nvalues = [0, inf, 1]\n',
     "position"),
    ("yaml-nan", ".yaml", "name: t\nduration: 1.0\nreferences:\n  position: {type: constant, values: [0, .nan, 1]}\n", "position"),
    ("yaml-top-level-list", ".yaml", "- 1\n- 2\n", "table"),
    ("yaml-malformed", ".yaml", "name: [unclosed\n", "malformed YAML"),
    ("toml-malformed", ".toml", "name = \n", "malformed TOML"),
    ("json-malformed", ".json", "{\"name\": }", "malformed JSON"),
    ("empty-file", ".toml", "", "missing field"),
    ("unknown-suffix", ".ini", "name = t\n", "unknown scenario file type"),
    ("yaml-alias-bomb", ".yaml",
     "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
         f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)},"
         f" *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]\n" for i in range(9)), "alias"),
    ("json-deep", ".json", "[" * 200_000 + "]" * 200_000, "nested"),
    ("yaml-deep", ".yaml", "[" * 20_000 + "]" * 20_000, "nested"),
    ("toml-deep", ".toml", "x = " + "[" * 20_000 + "]" * 20_000 + "\n", "nested"),
    ("json-deep-tables", ".json", '{"name": ' + '{"a": ' * 5000 + "1" + "}" * 5000 + "}", "nested"),
]


@pytest.mark.parametrize("suffix, text, needle", [case[1:] for case in TEXT_CASES], ids=[case[0] for case in TEXT_CASES])
def test_a_bad_scenario_file_is_one_line(suffix, text, needle, tmp_path, capsys):
    path = tmp_path / f"scenario{suffix}"
    path.write_text(text)
    _run(["simulate", path, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate", needle)
    assert not (tmp_path / "out").exists()


def test_a_file_that_is_not_text_is_one_line(tmp_path, capsys):
    path = tmp_path / "scenario.toml"
    path.write_bytes(b"\xff\xfe\x00binary\x80")
    _run(["simulate", path, "--no-plots"], capsys, "simulate", str(path))


def test_a_huge_file_is_refused_before_it_is_read(tmp_path, capsys):
    path = tmp_path / "scenario.json"
    with open(path, "wb") as stream:
        stream.truncate(200 * 2**20)  # 200 MB (sparse): reading it would be the mistake
    _run(["simulate", path, "--no-plots"], capsys, "simulate", "MB", "limit")


@pytest.mark.parametrize("kind", ["fifo", "directory", "symlink-loop", "dev-zero", "missing"])
def test_special_files_are_refused_without_reading(kind, tmp_path, capsys):
    path = tmp_path / "scenario.toml"
    if kind == "fifo":
        os.mkfifo(path)  # reading it would block forever
        needle = "not a regular file"
    elif kind == "directory":
        path.mkdir()
        needle = "directory"
    elif kind == "symlink-loop":
        os.symlink(tmp_path / "other.toml", path)
        os.symlink(path, tmp_path / "other.toml")
        needle = "symbolic links"
    elif kind == "dev-zero":
        path = Path("/dev/zero")
        needle = "not a regular file"
    else:
        needle = "no such scenario file"
    _run(["simulate", path, "--no-plots"], capsys, "simulate", needle)


# -- resources --------------------------------------------------------------------------------


def test_a_log_that_cannot_fit_in_memory_is_refused_up_front(tmp_path, capsys):
    # 9e8 samples (every step logged for 9e5 s): hundreds of GB, fewer steps than the step limit
    path = _scenario_file(tmp_path, {"duration": 9e5, "sim": {"dt": 1e-3, "control_dt": 1e-3, "log_dt": 1e-3}})
    _run(["simulate", path, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate", "GB", "limit", "samples")


@pytest.mark.parametrize("argv, needles", [
    (["--duration", "1e9"], ("physics steps", "limit")),
    (["--duration", "1e5", "--dt", "1e-7"], ("physics steps", "limit")),  # 1e12 steps: would not finish
    (["--duration", "1e-9"], ("dt",)),  # not one physics step
])
def test_runs_that_cannot_fit_or_finish_are_refused_up_front(argv, needles, tmp_path, capsys):
    _run(["simulate", "thesis-4.1", "--out", tmp_path / "out", "--no-plots", "--quiet", *argv], capsys, "simulate", *needles)
    assert not (tmp_path / "out").exists()


# -- robot-dependent fields: the scenario (or gains) file and the robot's URDF, named ------------

_POSITION = {"type": "constant", "values": [0.0, 0.0, 1.0]}
ROBOT_CASES = [
    ("unknown-joint-name", {"references": {"position": _POSITION, "arm": {"elbow": {"type": "constant", "values": [0.1]}}}},
     ("references.arm.elbow", "unknown joint 'elbow'", "arm_joint_1, arm_joint_2")),
    ("joint-index-out-of-range", {"references": {"position": _POSITION, "arm": {"5": {"type": "constant", "values": [0.1]}}}},
     ("references.arm.5", "joint index 5 is out of range", "2 arm joints")),
    ("time-constants-per-rotor-3-for-4", {"plant": {"motor_time_constant": [0.02, 0.02, 0.02]}},
     ("plant.motor_time_constant has 3 entries", "has 4 rotors")),
    ("joint-gains-3-for-2", {"gains": {"joint": {"Kp": [1.0, 2.0, 3.0]}}}, ("gains.joint.Kp has 3 entries", "2 arm joints")),
    ("initial-q-arm-3-for-2", {"initial.q_arm": [0.0, 0.0, 0.0]}, ("q_arm has 3 entries", "2 arm joints")),
]


@pytest.fixture
def own_urdf(tmp_path):
    """The shipped vehicle under another file name, so that the message must name this one."""
    from aerialmanip.model import shipped_urdf

    path = tmp_path / "my_vehicle.urdf"
    path.write_text(shipped_urdf().read_text())
    return path


@pytest.mark.parametrize("changes, needles", [case[1:] for case in ROBOT_CASES], ids=[case[0] for case in ROBOT_CASES])
def test_a_robot_sized_field_names_the_file_and_the_urdf(changes, needles, own_urdf, tmp_path, capsys):
    path = _scenario_file(tmp_path, {"robot": str(own_urdf), **changes})
    line = _run(["simulate", path, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate", *needles)
    assert line.startswith(f"aerialmanip simulate: error: {path}: "), line
    assert f"robot 'aerial_manipulator' from {own_urdf}" in line, line
    assert not (tmp_path / "out").exists()


def test_joint_gains_from_a_gains_file_name_that_file_and_the_urdf(own_urdf, tmp_path, capsys):
    gains = tmp_path / "my_gains.toml"
    gains.write_text("[joint]\nKd = [0.1, 0.2, 0.3]\n")
    path = _scenario_file(tmp_path, {"robot": str(own_urdf)})
    line = _run(["simulate", path, "--gains", gains, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate",
                "gains.joint.Kd has 3 entries", f"robot 'aerial_manipulator' from {own_urdf}")
    assert line.startswith(f"aerialmanip simulate: error: {gains}: "), line  # the gains file, not the scenario


def test_a_built_in_scenario_on_another_robot_names_its_urdf(own_urdf, tmp_path, capsys):
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"gains": {"joint": {"Kp": [1.0, 2.0, 3.0]}}}))
    line = _run(["simulate", "arm-sweep", "--robot", own_urdf, "--gains", gains, "--out", tmp_path / "out", "--no-plots",
                 "--quiet"], capsys, "simulate", str(gains), str(own_urdf))
    assert "arm-sweep:" not in line  # a built-in's name is not a file


# -- output ------------------------------------------------------------------------------------


def test_out_that_is_a_file_is_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "taken"
    out.write_text("mine")
    _run(["simulate", "thesis-4.1", "--out", out, "--no-plots", "--quiet"], capsys, "simulate", str(out), "not a directory")
    assert out.read_text() == "mine"


def test_out_that_cannot_be_created_is_refused_before_the_run(tmp_path, capsys):
    _run(["simulate", "thesis-4.1", "--out", "/dev/null/out", "--no-plots", "--quiet"], capsys, "simulate", "/dev/null/out")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_out_that_is_not_writable_is_refused_before_the_run(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    _run(["simulate", "thesis-4.1", "--out", locked / "out", "--no-plots", "--quiet"], capsys, "simulate", "writable")


def test_the_scenario_name_never_leaves_the_results_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = _scenario_file(tmp_path, {"name": "../../escaped/../x", "duration": 0.05})
    assert main(["simulate", str(path), "--no-plots", "--quiet"]) == 0
    written = [p for p in tmp_path.rglob("result.npz")]
    assert len(written) == 1 and (tmp_path / "results") in written[0].parents, written


# -- the command line -----------------------------------------------------------------------------


@pytest.mark.parametrize("argv, command, needle", [
    (["simulate"], "simulate", "the following arguments are required"),
    (["simulate", "thesis-4.1", "--dt", "abc"], "simulate", "--dt"),
    (["simulate", "thesis-4.1", "--controller", "pid"], "simulate", "pid"),
    (["simulate", "thesis-4.1", "--bogus"], "", "--bogus"),  # argparse reports extras at the top level
    (["play"], "play", "result"),
    (["play", "x.npz", "--speed", "fast"], "play", "--speed"),
    (["frobnicate"], "", "frobnicate"),
    (["--bogus"], "", "--bogus"),
])
def test_usage_errors_are_one_line_with_a_hint(argv, command, needle, capsys):
    prefix = f"aerialmanip {command}".strip()
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"{prefix}: error: ") and needle in lines[0] and "--help" in lines[0], lines[0]


def test_no_command_is_one_line_naming_the_commands_with_exit_2(capsys):
    code = main([])
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2 and captured.out == "" and len(lines) == 1, captured.err
    assert lines[0].startswith("aerialmanip: error: a command is needed"), lines[0]
    assert "simulate" in lines[0] and "sweep" in lines[0] and "--help" in lines[0], lines[0]


@pytest.mark.parametrize("argv, command, needle", [
    (["simulate", "bad\nname\r\x1b[31mred", "--no-plots"], "simulate", "bad\\nname"),
    (["simulate", "a" * 5000, "--no-plots"], "simulate", "..."),
    (["simulate", "dir/" + "b" * 5000 + ".toml", "--no-plots"], "simulate", "..."),
    (["info", "no-such-robot\n"], "info", "no-such-robot"),
    (["check", "x" * 3000 + ".urdf"], "check", "..."),
    (["check", "/dev/zero"], "check", "/dev/zero"),
    (["check", "/tmp"], "check", "/tmp"),
])
def test_messages_carry_no_raw_newline_and_long_names_are_shortened(argv, command, needle, capsys):
    line = _run(argv, capsys, command, needle)
    assert "\x1b" not in line and "\r" not in line


# -- results for play -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_result(tmp_path_factory):
    from aerialmanip import viz

    path = tmp_path_factory.mktemp("play") / "result.npz"
    viz.demo_result(duration=0.5, dt=0.05, scenario="bad-play").save(path)
    return path


def _crafted(good_result: Path, tmp_path: Path, change) -> Path:
    with np.load(good_result, allow_pickle=False) as archive:
        channels = {key: archive[key] for key in archive.files}
    change(channels)
    path = tmp_path / "crafted.npz"
    np.savez(path, **channels)
    return path


def _meta(value):
    def change(channels):
        channels["meta"] = np.array(value)
    return change


def _channel(name, function):
    def change(channels):
        channels[name] = function(channels[name])
    return change


PLAY_CASES = [
    ("meta-list", _meta(json.dumps([1, 2])), "meta"),
    ("meta-string", _meta(json.dumps("robot")), "meta"),
    ("meta-not-json", _meta("{not json"), "meta"),
    ("meta-robot-list", _meta(json.dumps({"robot": [1], "scenario": "x"})), "robot"),
    ("q-wrong-width", _channel("q", lambda q: q[:, :3]), "q"),
    ("q-wrong-length", _channel("q", lambda q: q[:-2]), "q"),
    ("t-2d", _channel("t", lambda t: np.stack([t, t], axis=1)), "t"),
    ("t-nan", _channel("t", lambda t: np.where(np.arange(len(t)) == 3, np.nan, t)), "t"),
    ("t-decreasing", _channel("t", lambda t: t[::-1].copy()), "t"),
    ("t-absurd-span", _channel("t", lambda t: t * 1e12), "span"),
    ("t-strings", _channel("t", lambda t: np.array(["a"] * len(t))), "t"),
    ("missing-channel", lambda channels: channels.pop("v"), "v"),
]


@pytest.mark.parametrize("change, needle", [case[1:] for case in PLAY_CASES], ids=[case[0] for case in PLAY_CASES])
def test_play_refuses_crafted_results_in_one_line(change, needle, good_result, tmp_path, capsys):
    path = _crafted(good_result, tmp_path, change)
    _run(["play", path, "--html", tmp_path / "page.html"], capsys, "play", needle)
    assert not (tmp_path / "page.html").exists()


@pytest.mark.parametrize("damage", ["truncated", "not-a-zip", "empty"])
def test_play_refuses_damaged_result_files(damage, good_result, tmp_path, capsys):
    path = tmp_path / "damaged.npz"
    data = good_result.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "not-a-zip": b"PK\x03\x04garbage" * 10, "empty": b""}[damage])
    _run(["play", path, "--html", tmp_path / "page.html"], capsys, "play", str(path))


# -- signals and pipes (a real process) ------------------------------------------------------


def _limited():
    """In the child: at most 3 GB of address space, so a runaway allocation fails fast."""
    resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))


def _cli(*argv, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "aerialmanip.cli", *map(str, argv)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_limited, **kwargs)


def test_sigterm_saves_what_was_computed_like_ctrl_c(tmp_path):
    out = tmp_path / "out"
    process = _cli("simulate", "thesis-4.1", "--duration", "600", "--out", out, "--no-plots")
    try:
        deadline = time.monotonic() + 60
        line = ""
        while "%" not in line and time.monotonic() < deadline:  # the run is under way
            line = process.stderr.readline()
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 1, err
    assert "Traceback" not in err
    assert (out / "result.npz").is_file() and (out / "summary.json").is_file()
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"


def test_ctrl_c_while_the_figures_are_drawn_exits_1_with_the_data_kept(tmp_path, capsys, monkeypatch):
    import aerialmanip.plots

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(aerialmanip.plots, "save_all", interrupted)
    out = tmp_path / "out"
    code = main(["simulate", str(_scenario_file(tmp_path, {"duration": 0.05})), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err and "figures" in err, err
    assert (out / "result.npz").is_file() and (out / "summary.json").is_file()


@pytest.mark.parametrize("argv", [("scenarios",), ("info", "--json")])
def test_a_closed_stdout_ends_quietly(argv):
    process = _cli(*argv)
    process.stdout.close()  # `| head -0`: the reader is gone before the first line
    _, err = process.communicate(timeout=60)
    assert process.returncode == 0, err
    assert err == ""


# -- robots (URDF files) ------------------------------------------------------------------------

_LINK = ('<robot name="r"><link name="base_link"><inertial><mass value="{mass}"/>'
         '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" {iyz}izz="0.01"/></inertial></link></robot>')


@pytest.mark.parametrize("text, needle", [
    (_LINK.format(mass="1e30", iyz='iyz="0" '), "absurd"),
    (_LINK.format(mass="inf", iyz='iyz="0" '), "not finite"),
    (_LINK.format(mass="1", iyz=""), "has no 'iyz'"),
    ('<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/passwd">]>' + _LINK.format(mass="1", iyz='iyz="0" '), "DOCTYPE"),
    ("<robot name='r'><link name='a'/><link name='a'/></robot>", "defined twice"),
], ids=["absurd-mass", "infinite-mass", "inertia-missing-attribute", "doctype-entity", "duplicate-link"])
def test_a_bad_urdf_is_one_line(text, needle, tmp_path, capsys):
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    _run(["check", path], capsys, "check", str(path), needle)
    scenario = _scenario_file(tmp_path, {"robot": str(path)})
    _run(["simulate", scenario, "--no-plots", "--out", tmp_path / "out"], capsys, "simulate", needle)


def _shipped_with(up=None, down=None, drag=None) -> str:
    """The shipped URDF with rotor time constants (a value for every rotor, or a list) and a drag block."""
    from aerialmanip.model import shipped_urdf

    text = shipped_urdf().read_text()
    for i in range(4):
        lag = ""
        for tag, values in (("timeConstantUp", up), ("timeConstantDown", down)):
            value = values[i] if isinstance(values, list) else values
            lag += "" if value is None else f"<{tag}>{value}</{tag}>"
        text = text.replace(f"<motorNumber>{i}</motorNumber>", f"{lag}<motorNumber>{i}</motorNumber>")
    return text.replace("</robot>", (drag or "") + "</robot>")


def _drag_block(values="0.3 0.3 0.5", link="base_link", name="body_drag") -> str:
    return (f'<gazebo><plugin name="{name}" filename="aerialmanip_body_drag"><linkName>{link}</linkName>'
            f'<linearDragCoefficients>{values}</linearDragCoefficients></plugin></gazebo>')


@pytest.mark.parametrize("text, needles", [
    (_shipped_with(up=-0.02), ("rotor plugin 'rotor_0_model'", "timeConstantUp -0.02 is not positive")),
    (_shipped_with(up=0), ("rotor plugin 'rotor_0_model'", "timeConstantUp 0 is not positive")),
    (_shipped_with(up="nan"), ("rotor plugin 'rotor_0_model'", "timeConstantUp", "'nan' is not finite")),
    (_shipped_with(up="fast"), ("rotor plugin 'rotor_0_model'", "timeConstantUp", "'fast' is not a number")),
    (_shipped_with(up=0.02, down=[0.04, 0.04, "inf", 0.04]), ("rotor plugin 'rotor_2_model'", "timeConstantDown", "'inf'")),
    (_shipped_with(up=[0.02, None, 0.02, 0.02]), ("rotor 'rotor_0' declares <timeConstantUp>", "rotor 'rotor_1' does not",
                                                   "3 of 4")),
    (_shipped_with(up=0.02, down=[0.04, 0.04, 0.04, None]), ("<timeConstantDown>", "rotor 'rotor_3' does not")),
    (_shipped_with(down=0.04), ("rotor 'rotor_0' declares <timeConstantDown> without <timeConstantUp>",)),
    (_shipped_with(drag=_drag_block("0.3 -0.3 0.5")), ("body drag plugin 'body_drag'", "linearDragCoefficients -0.3 is negative")),
    (_shipped_with(drag=_drag_block("0.3 0.3")), ("body drag plugin 'body_drag'", "'0.3 0.3' needs three numbers")),
    (_shipped_with(drag=_drag_block("0.3 inf 0.5")), ("body drag plugin 'body_drag'", "'inf' is not finite")),
    (_shipped_with(drag=_drag_block(link="rotor_0")), ("linkName 'rotor_0' is not the base link 'base_link'",)),
    (_shipped_with(drag=_drag_block() + _drag_block(name="second")), ("2 plugins declare <linearDragCoefficients>",)),
], ids=["up-negative", "up-zero", "up-nan", "up-text", "down-inf", "up-on-3-of-4", "down-on-3-of-4", "down-without-up",
        "drag-negative", "drag-two-numbers", "drag-inf", "drag-on-a-rotor", "drag-twice"])
def test_bad_plant_effects_in_the_urdf_are_one_line(text, needles, tmp_path, capsys):
    path = tmp_path / "lagged.urdf"
    path.write_text(text)
    _run(["check", path], capsys, "check", f"{path}: ", *needles)
    scenario = _scenario_file(tmp_path, {"robot": str(path)})
    _run(["simulate", scenario, "--no-plots", "--out", tmp_path / "out"], capsys, "simulate", str(path), *needles)
    assert not (tmp_path / "out").exists()



# == issue 21 §1: the classes that still failed ==================================================


def _refused_in_a_process(argv, command: str, *needles: str, env=None, code: str | None = None, seconds: float = 120.0) -> str:
    """Run the command line in a child (3 GB address space); a hang fails after ``seconds``
    (a hang guard: a refusal takes about a second), naming the command."""
    args = ["-c", code] if code is not None else ["-m", "aerialmanip.cli"]
    process = subprocess.Popen([sys.executable, *args, *map(str, argv)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, preexec_fn=_limited, env=env)
    try:
        _, err = process.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        pytest.fail(f"aerialmanip {' '.join(map(str, argv))} did not end within {seconds:g} s")
    line = _one_line(process.returncode, err, command)
    for needle in needles:
        assert needle in line, line
    return line


# -- paths: a symbolic-link loop as the URDF ---------------------------------------------------


@pytest.fixture
def looped_urdf(tmp_path):
    path, other = tmp_path / "loop.urdf", tmp_path / "other.urdf"
    os.symlink(other, path)
    os.symlink(path, other)
    return path


def test_a_symlink_loop_as_the_urdf_is_one_line_in_every_command(looped_urdf, tmp_path, capsys):
    for argv, command in ((["check", looped_urdf], "check"), (["info", looped_urdf], "info"),
                          (["simulate", "thesis-4.1", "--robot", looped_urdf, "--no-plots", "--out", tmp_path / "out"], "simulate")):
        _run(argv, capsys, command, str(looped_urdf), "loop of symbolic links")
    scenario = _scenario_file(tmp_path, {"robot": str(looped_urdf)})
    _run(["simulate", scenario, "--no-plots", "--out", tmp_path / "out"], capsys, "simulate", "loop of symbolic links")
    assert not (tmp_path / "out").exists()


# -- messages: bounded whatever they list ------------------------------------------------------


def test_a_message_listing_thousands_of_elements_stays_one_short_line(tmp_path, capsys):
    path = tmp_path / "forest.urdf"  # 20,000 links and no joint: 20,000 root links
    path.write_text("<robot name='r'>" + "".join(f"<link name='link_{i}'/>" for i in range(20_000)) + "</robot>")
    line = _run(["check", path], capsys, "check", "exactly one root link", "found 20000")
    assert len(line) < 600 and "link_19999" not in line


def test_one_line_bounds_the_whole_message_not_only_its_words():
    from aerialmanip.inputs import MAX_MESSAGE, one_line

    words = " ".join(f"'name_{i}'," for i in range(200_000))  # 2.6 MB of short words
    text = one_line(f"problem: {words} end")
    assert len(text) <= MAX_MESSAGE + 40 and text.startswith("problem: 'name_0'") and text.endswith("characters)")


# -- output: every path a run writes, checked before the run ---------------------------------


@pytest.mark.parametrize("taken, extra", [
    ("result.npz", []), ("summary.json", []), ("fig_actuators.png", []), ("flight.html", ["--html"]),
])
def test_an_output_file_that_is_a_folder_is_refused_before_the_run(taken, extra, tmp_path, capsys):
    out = tmp_path / "out"
    (out / taken).mkdir(parents=True)
    plots = [] if taken.startswith("fig_") else ["--no-plots"]
    _run(["simulate", "thesis-4.1", "--duration", "0.2", "--out", out, "--quiet", *plots, *extra], capsys, "simulate",
         f"{taken} exists and is not a file")
    assert sorted(p.name for p in out.iterdir()) == [taken]  # nothing written: refused before the run


def _sweep_spec(tmp_path: Path, **fields) -> Path:
    spec = {"name": "s", "scenario": "arm-sweep", "vehicles": 2, "duration": 0.05,
            "parameters": [{"path": "initial.p_WB[0]", "values": [0.0, 0.1]}], **fields}
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


@pytest.mark.parametrize("taken, extra", [("sweep.csv", []), ("sweep.json", []), ("vehicle_0.json", ["--export", "0"])])
def test_a_sweep_output_file_that_is_a_folder_is_refused_before_the_run(taken, extra, tmp_path, capsys):
    out = tmp_path / "out"
    (out / taken).mkdir(parents=True)
    _run(["sweep", _sweep_spec(tmp_path), "--out", out, "--no-plots", "--quiet", *extra], capsys, "sweep",
         f"{taken} exists and is not a file")
    assert sorted(p.name for p in out.iterdir()) == [taken]


def test_a_sweep_name_never_chooses_where_files_go(tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    spec = _sweep_spec(tmp_path, name="x/../../../escaped")
    assert main(["sweep", str(spec), "--export", "0"]) == 0, capsys.readouterr().err
    written = [p for p in tmp_path.rglob("vehicle_0.json")]
    assert len(written) == 1 and (work / "results") in written[0].parents, written


# -- play: the frame count, crafted results ------------------------------------------------------


@pytest.mark.parametrize("speed", ["1e-9", "1e-300", "5e-324"])
def test_play_refuses_a_speed_whose_frames_cannot_be_held(speed, good_result, tmp_path, capsys):
    _run(["play", good_result, "--speed", speed, "--html", tmp_path / "page.html"], capsys, "play", "frames", "limit")
    assert not (tmp_path / "page.html").exists()


def _robot_meta(**changes):
    def change(channels):
        meta = json.loads(str(channels["meta"]))
        meta["robot"].update(changes)
        channels["meta"] = np.array(json.dumps(meta))
    return change


CRAFTED_CASES = [
    ("force-2-columns", _channel("F_hat_W", lambda x: x[:, :2]), "'F_hat_W'", "3 columns"),
    ("arm-force-2-columns", _channel("f_arm_B", lambda x: x[:, :2]), "'f_arm_B'", "3 columns"),
    ("torque-4-columns", _channel("T_hat_B", lambda x: np.hstack([x, x[:, :1]])), "'T_hat_B'", "3 columns"),
    ("reference-short", _channel("p_ref_W", lambda x: x[:-3]), "'p_ref_W'", "one row per sample time"),
    ("estimate-short", _channel("T_hat_B", lambda x: x[:-3]), "'T_hat_B'", "one row per sample time"),
    ("arm-reaction-short", _channel("tau_arm_B", lambda x: x[:-1]), "'tau_arm_B'", "one row per sample time"),
    ("arm-columns", _channel("q_arm_ref", lambda x: x[:, :1]), "'q_arm_ref'", "arm joint"),
    ("channel-strings", _channel("F_hat_W", lambda x: np.full(x.shape, "a")), "'F_hat_W'", "not numbers"),
    ("mass-string", _robot_meta(base_mass="heavy"), "base_mass", "'heavy'"),
    ("mass-huge", _robot_meta(base_mass=1e300), "base_mass", "1e+300"),
    ("nq-string", _robot_meta(nq="9"), "nq", "int"),
    ("joints-numbers", _robot_meta(arm_joints=[1, 2]), "arm_joints"),
    ("urdf-number", _robot_meta(urdf=5), "urdf"),
]


@pytest.mark.parametrize("change, needles", [(case[1], case[2:]) for case in CRAFTED_CASES], ids=[case[0] for case in CRAFTED_CASES])
def test_play_refuses_crafted_channels_and_meta_in_one_line(change, needles, good_result, tmp_path, capsys):
    path = _crafted(good_result, tmp_path, change)
    _run(["play", path, "--html", tmp_path / "page.html"], capsys, "play", str(path), *needles)
    assert not (tmp_path / "page.html").exists()


# -- sweeps: sizes, schedulers, nesting, loose types ---------------------------------------------


@pytest.mark.parametrize("argv, spec, needles", [
    (["--vehicles", "1000000000"], {}, ("1,000,000,000 vehicles", "limit")),
    ([], {"vehicles": 10**9}, ("1,000,000,000 vehicles", "limit")),
    ([], {"vehicles": None, "parameters": [{"path": "initial.p_WB[0]", "grid": {"start": 0, "stop": 1, "num": 10**9}}]},
     ("grid num 1,000,000,000",)),
    ([], {"vehicles": None, "parameters": [{"path": "initial.p_WB[0]", "grid": {"start": 0, "stop": 1, "num": 1000}},
                                           {"path": "initial.p_WB[1]", "grid": {"start": 0, "stop": 1, "num": 1000}}]},
     ("1,000,000 points", "limit")),
], ids=["vehicles-option", "vehicles-in-spec", "grid-num", "grid-product"])
def test_sweep_sizes_are_bounded(argv, spec, needles, tmp_path):
    path = _sweep_spec(tmp_path, **spec)
    _refused_in_a_process(["sweep", path, "--out", tmp_path / "out", "--no-plots", "--quiet", *argv], "sweep", *needles)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address, needle", [
    ("local:100000", "at most local:"),
    ("foo://127.0.0.1:8786", "unknown scheme 'foo'"),
    ("inproc://127.0.0.1:8786", "unknown scheme 'inproc'"),
    ("tcp://127.0.0.1", "HOST:PORT"),
    ("tcp://127.0.0.1:port", "HOST:PORT"),
])
def test_a_bad_scheduler_address_is_refused_before_any_vehicle(address, needle, tmp_path, capsys):
    _run(["sweep", _sweep_spec(tmp_path), "--scheduler", address, "--out", tmp_path / "out", "--quiet"], capsys, "sweep",
         f"--scheduler {address}", needle)
    assert not (tmp_path / "out").exists()


def test_local_workers_are_bounded_by_the_cores():
    from aerialmanip.errors import ConfigError
    from aerialmanip.sweep.distributed import parse_scheduler, usable_cores

    assert parse_scheduler(f"local:{usable_cores()}") == ("local", usable_cores())
    with pytest.raises(ConfigError, match="at most local:"):
        parse_scheduler(f"local:{2 * usable_cores() + 1}")


@pytest.fixture
def silent_server():
    """A TCP server on 127.0.0.1 that accepts every connection and never says a word."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    held, stop = [], threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join(timeout=5)
    for connection in held:
        connection.close()
    server.close()


def test_a_scheduler_that_accepts_and_stays_silent_is_refused_after_its_timeout(silent_server, tmp_path):
    pytest.importorskip("distributed")
    argv = ["sweep", str(_sweep_spec(tmp_path)), "--scheduler", silent_server, "--out", str(tmp_path / "out"), "--quiet"]
    code = ("import sys, aerialmanip.sweep.distributed as d; d.SCHEDULER_TIMEOUT_S = 2.0; "
            f"from aerialmanip.cli import main; sys.exit(main({argv!r}))")
    # about 4 s here (the 2 s timeout, the imports): the hang guard is 120 s; before, it hung
    _refused_in_a_process([], "sweep", f"--scheduler {silent_server}", "no answer", "within 2 s", code=code)


@pytest.mark.parametrize("text", [
    '{"name": "s", "scenario": "arm-sweep", "parameters": ' + "[" * 100_000 + "]" * 100_000 + "}",
    '{"name": "s", "scenario": "arm-sweep", "parameters": [], "base": ' + '{"a": ' * 5000 + "1" + "}" * 5000 + "}",
    '{"name": "s", "scenario": "arm-sweep", "parameters": [], "base": ' + '{"a": ' * 100 + "1" + "}" * 100 + "}",
], ids=["lists-100000", "tables-5000", "tables-100"])
def test_a_deeply_nested_sweep_spec_is_one_line(text, tmp_path, capsys):
    path = tmp_path / "spec.json"
    path.write_text(text)
    _run(["sweep", path, "--out", tmp_path / "out", "--quiet"], capsys, "sweep", str(path), "nested")


@pytest.mark.parametrize("fields, needle", [
    ({"vehicles": True}, "vehicles must be a positive whole number"),
    ({"seed": False}, "seed must be a whole number"),
    ({"parameters": [{"path": "initial.p_WB[0]", "grid": {"start": 0, "stop": 1, "num": True}}]}, "grid needs"),
], ids=["vehicles-true", "seed-false", "grid-num-true"])
def test_a_boolean_is_not_a_sweep_number(fields, needle, tmp_path, capsys):
    _run(["sweep", _sweep_spec(tmp_path, **fields), "--export", "0", "--out", tmp_path / "out"], capsys, "sweep", needle)
    assert not (tmp_path / "out").exists()


# -- scenario fields: nothing dropped, nothing loosely typed, nothing absurd ---------------------

_LAYOUT = {"type": "x", "arm_length": 0.25, "max_thrust": 15.0, "moment_coefficient": 0.016}

SCENARIO_CASES = [
    ("arm-type-and-joint-tables", {"references.arm": {"type": "constant", "values": [0.1, 0.2],
                                                      "arm_joint_1": {"type": "constant", "values": [0.5]}}},
     ("references.arm", "unknown field 'arm_joint_1'")),
    ("position-typo", {"references.position": {"type": "constant", "values": [0.0, 0.0, 1.0], "valuse": [1, 1, 1]}},
     ("references.position", "unknown field 'valuse'")),
    ("replace-urdf-yes", {"rotor_layout": {**_LAYOUT, "replace_urdf": "yes"}}, ("replace_urdf", "true or false", "'yes'")),
    ("replace-urdf-no", {"rotor_layout": {**_LAYOUT, "replace_urdf": "no"}}, ("replace_urdf", "true or false", "'no'")),
    ("replace-urdf-1", {"rotor_layout": {**_LAYOUT, "replace_urdf": 1}}, ("replace_urdf", "true or false")),
    ("plant-drag-1e300", {"plant": {"drag_B": 1e300}}, ("plant.drag_B", "absurd", "limit")),
    ("plant-lag-1e300", {"plant": {"motor_time_constant": 1e300}}, ("plant.motor_time_constant", "absurd")),
    ("plant-lag-down-1e6", {"plant": {"motor_time_constant": 0.02, "motor_time_constant_down": 1e6}},
     ("plant.motor_time_constant_down", "absurd")),
    ("payload-mass-1e300", {"events": [_payload(mass=1e300)]}, ("payload.mass", "absurd")),
    ("payload-radius-1e300", {"events": [_payload(radius=1e300)]}, ("payload.radius", "absurd", "limit is 100 m")),
    ("gust-force-1e300", {"events": [_gust(force_W=[0.0, 1e300, 0.0])]}, ("gust.force_W's norm", "absurd", "N")),
    ("gust-torque-1e300", {"events": [_gust(torque_B=[1e300, 0.0, 0.0])]}, ("gust.torque_B's norm", "absurd", "N m")),
    ("layout-arm-1e300", {"rotor_layout": {**_LAYOUT, "arm_length": 1e300, "replace_urdf": True}},
     ("arm_length", "absurd", "limit is 100 m")),
    ("layout-thrust-1e300", {"rotor_layout": {**_LAYOUT, "max_thrust": 1e300, "replace_urdf": True}}, ("max_thrust", "absurd")),
    ("layout-moment-1e300", {"rotor_layout": {**_LAYOUT, "moment_coefficient": 1e300, "replace_urdf": True}},
     ("moment_coefficient", "absurd")),
]


@pytest.mark.parametrize("changes, needles", [(case[1], case[2]) for case in SCENARIO_CASES], ids=[case[0] for case in SCENARIO_CASES])
def test_a_dropped_loose_or_absurd_scenario_field_is_one_line(changes, needles, tmp_path, capsys):
    path = _scenario_file(tmp_path, changes)
    _run(["simulate", path, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate", str(path), *needles)
    assert not (tmp_path / "out").exists()


def _rotor_tag(tag: str, value: str) -> str:
    """The shipped URDF with ``tag`` set to ``value`` in every rotor block."""
    import re

    from aerialmanip.model import shipped_urdf

    return re.sub(rf"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", shipped_urdf().read_text())


@pytest.mark.parametrize("text, needles", [
    (_shipped_with(drag=_drag_block("1e300 0.3 0.5")), ("linearDragCoefficients 1e+300 N s/m is absurd",)),
    (_shipped_with(up=1e300), ("timeConstantUp 1e+300 s is absurd",)),
    (_shipped_with(up=0.02, down=3600), ("timeConstantDown 3600 s is absurd",)),
    (_rotor_tag("motorConstant", "1e300"), ("maximum thrust", "absurd")),
    (_rotor_tag("maxRotVelocity", "1e300"), ("maxRotVelocity 1e+300 rad/s is absurd",)),
    (_rotor_tag("momentConstant", "1e300"), ("momentConstant 1e+300 m is absurd",)),
], ids=["drag", "lag-up", "lag-down", "motor-constant", "rotor-speed", "moment-constant"])
def test_absurd_plant_values_in_the_urdf_are_refused_by_check(text, needles, tmp_path, capsys):
    path = tmp_path / "absurd.urdf"
    path.write_text(text)
    _run(["check", path], capsys, "check", f"{path}: ", *needles)


def test_the_shipped_vehicle_is_well_inside_every_physical_bound(capsys):
    from aerialmanip.model import shipped_urdf

    assert main(["check", str(shipped_urdf())]) == 0, capsys.readouterr().err


# -- a tabulated profile's file: named, never quoted ---------------------------------------------


@pytest.mark.parametrize("content, position", [
    ("t, q\n0, 0\n1, secret-token-1234\n", ":3:4:"),
    ("root:x:0:0:secret-token-1234:/root:/bin/bash\nuser:x:1000:1000:secret-token-1234:/home/user:/bin/sh\n", ":2:1:"),
], ids=["bad-cell", "not-a-table"])
def test_a_tabulated_file_that_is_not_a_table_is_named_not_quoted(content, position, tmp_path, capsys):
    table = tmp_path / "private.txt"
    table.write_text(content)
    path = _scenario_file(tmp_path, {"references.arm": {"0": {"type": "tabulated", "file": str(table)}}})
    line = _run(["simulate", path, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate",
                f"{table}{position}", "not a row of numbers")
    assert "secret" not in line and "root" not in line.replace(str(tmp_path), "")


@pytest.mark.parametrize("kind, needle", [("fifo", "not a regular file"), ("directory", "directory")])
def test_a_tabulated_file_that_is_special_is_refused_without_reading(kind, needle, tmp_path, capsys):
    table = tmp_path / "table.csv"
    os.mkfifo(table) if kind == "fifo" else table.mkdir()
    path = _scenario_file(tmp_path, {"references.arm": {"0": {"type": "tabulated", "file": str(table)}}})
    _run(["simulate", path, "--out", tmp_path / "out", "--no-plots", "--quiet"], capsys, "simulate", str(table), needle)


# -- the cache notice --------------------------------------------------------------------------


def test_an_unwritable_cache_adds_no_second_line_to_a_one_line_error(tmp_path):
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")
    env = dict(os.environ, AERIALMANIP_CACHE_DIR=str(blocked / "cache"))
    scenario = _scenario_file(tmp_path, {"duration": "long"})
    _refused_in_a_process(["simulate", scenario, "--no-plots", "--out", tmp_path / "out"], "simulate", "duration", env=env)
    _refused_in_a_process(["check", tmp_path / "missing.urdf"], "check", "no such file", env=env)


def test_a_grid_point_is_computed_not_listed_and_matches_the_product_order():
    """Vehicle k's grid point is found by index (a 100,000-point grid is never listed per
    vehicle), in the order itertools.product gives: the last grid parameter fastest."""
    import itertools

    from aerialmanip.sweep.spec import Parameter, SweepSpec

    grids = [(0.0, 1.0, 2.0), (10.0, 20.0), (5.0, 6.0, 7.0, 8.0)]
    spec = SweepSpec(name="g", scenario="arm-sweep", parameters=(
        Parameter("a", values=grids[0]), Parameter("r", distribution="uniform", low=0.0, high=1.0),
        Parameter("b", values=grids[1]), Parameter("c", values=grids[2])))
    assert spec.count() == spec.grid_size == 24
    assert [spec.grid_point(k) for k in range(24)] == list(itertools.product(*grids))
    assert spec.values(25)["b"] == list(itertools.product(*grids))[1][1]  # k modulo the grid's size


def test_an_output_the_run_will_not_write_may_be_anything(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "flight.html").mkdir(parents=True)  # no --html: not written, not refused
    (out / "fig_actuators.png").mkdir()  # --no-plots: likewise
    assert main(["simulate", "thesis-4.1", "--duration", "0.05", "--out", str(out), "--no-plots", "--quiet"]) == 0
    assert (out / "result.npz").is_file() and (out / "flight.html").is_dir()
