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
