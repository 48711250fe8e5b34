"""The command line: info, check, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from aerialmanip.cli import main
from aerialmanip.model import shipped_urdf


def test_info_json_has_the_documented_keys(capsys):
    assert main(["info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["nq"] == 9 and info["nv"] == 8
    assert info["base_mass"] == pytest.approx(2.5, abs=1e-12)
    assert info["total_mass"] == pytest.approx(2.7, abs=1e-12)
    assert [j["name"] for j in info["arm_joints"]] == ["arm_joint_1", "arm_joint_2"]
    assert info["end_effector_frame"] == "ee"
    assert len(info["rotors"]) == 4


def test_info_text_for_an_example_robot(capsys):
    assert main(["info", "borinot"]) == 0
    out = capsys.readouterr().out
    assert "nq = 9, nv = 8" in out and "flying_arm_2__ee" in out


def test_check_says_ok(capsys):
    assert main(["check", str(shipped_urdf())]) == 0
    assert capsys.readouterr().out.startswith("OK ")


def test_check_refuses_a_defective_urdf_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.urdf"
    bad.write_text(shipped_urdf().read_text().replace('<parent link="link_1"/>', '<parent link="ghost"/>'))
    assert main(["check", str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert "bad.urdf" in lines[0] and "joint 'arm_joint_2'" in lines[0] and "'ghost' does not exist" in lines[0]


def test_console_script_exits_2_without_traceback(tmp_path):
    script = shutil.which("aerialmanip") or shutil.which("aerialmanip", path=str(__import__("pathlib").Path(sys.executable).parent))
    command = [script] if script else [sys.executable, "-m", "aerialmanip.cli"]
    missing = tmp_path / "missing.urdf"
    result = subprocess.run(command + ["check", str(missing)], capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip() == f"aerialmanip check: error: {missing}: no such file"


def test_native_stderr_is_captured_not_leaked(capfd):
    """urdfdom and assimp print on file descriptor 2; we turn that into our one-line error."""
    import os

    from aerialmanip.model import captured_c_stderr

    with captured_c_stderr() as lines:
        os.write(2, b"Error:   Failed to find root link\n  at line 274\n")
    assert lines == ["Error:   Failed to find root link", "  at line 274"]
    assert capfd.readouterr().err == ""


def test_bad_joint_attribute_is_named(tmp_path, capsys):
    bad = tmp_path / "damping.urdf"
    bad.write_text(shipped_urdf().read_text().replace('<axis xyz="0 -1 0"/>', '<axis xyz="0 -1 0"/><dynamics damping="abc"/>', 1))
    assert main(["check", str(bad)]) == 2
    assert "joint 'arm_joint_1': <dynamics> damping: 'abc' is not a number" in capsys.readouterr().err


def test_scenarios_lists_the_thesis_runs(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "thesis-4.1" in out and "thesis-4.2" in out


def test_simulate_writes_result_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "thesis-4.2", "--duration", "0.5", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "position RMSE, controlled axes" in printed and "wrote" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["duration_s"] == pytest.approx(0.5)
    from aerialmanip.sim import SimResult

    assert len(SimResult.load(out / "result.npz")) == 101
    assert {p.name for p in out.glob("fig_*.png")} >= {"fig_4_1_position_velocity.png", "fig_4_4_torque_disturbance.png"}


def test_simulate_saves_a_diverging_run_and_exits_1(tmp_path, capsys):
    out = tmp_path / "diverged"
    code = main(["simulate", "thesis-4.1", "--literal", "--dt", "1e-3", "--duration", "1", "--out", str(out), "--no-plots", "--quiet"])
    assert code == 1
    err = capsys.readouterr().err
    assert "diverged at t = " in err and "what was computed is saved" in err
    assert json.loads((out / "summary.json").read_text())["status"] == "diverged"


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["simulate", "thesis-9"], "unknown scenario 'thesis-9'"),
        (["simulate", "thesis-4.1", "--dt", "-1"], "--dt must be a positive number of seconds"),
        (["simulate", "thesis-4.1", "--dt", "nan"], "--dt must be a positive number of seconds"),
        (["simulate", "thesis-4.1", "--duration", "0"], "duration must be positive"),
        (["simulate", "thesis-4.1", "--gains", "fast"], "unknown gain set 'fast'"),
        (["play", "missing.npz"], "missing.npz: no such result file"),
    ],
)
def test_bad_simulate_input_is_one_line_with_exit_2(arguments, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(arguments) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_the_stack_registry_drives_the_command_line_choices():
    """--controller, --compensation and --gains offer exactly the registry's names."""
    from aerialmanip.cli import _parser
    from aerialmanip.stack import registry

    simulate = next(action for action in _parser()._subparsers._group_actions[0].choices.values()
                    if action.prog.endswith("simulate"))
    options = {action.dest: action for action in simulate._actions}
    assert tuple(options["controller"].choices) == registry.names(registry.CONTROLLERS)
    assert tuple(options["compensation"].choices) == registry.names(registry.COMPENSATIONS)
    for choice in registry.GAIN_SETS:
        assert choice.name in options["gains"].help


def test_an_unwritable_kernel_cache_falls_back_with_one_notice(tmp_path):
    """numba's cache goes to the user's cache folder; where that is not writable, one notice line."""
    import os
    import subprocess
    import sys

    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")
    env = dict(os.environ, AERIALMANIP_CACHE_DIR=str(blocked / "numba"), TMPDIR=str(tmp_path))
    code = "import aerialmanip.jit as j; print(j.CACHE_DIR)"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    notices = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(notices) == 1 and "not writable" in notices[0], done.stderr
    assert done.stdout.strip().startswith(str(tmp_path))
