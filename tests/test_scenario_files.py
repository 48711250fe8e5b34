"""Issue 11: scenario files say what users need (per-joint timelines, joint names,
relative paths, rotor layouts).  Each run is one or two simulated seconds."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from aerialmanip.actuation import RotorAllocator
from aerialmanip.cli import main
from aerialmanip.errors import ConfigError
from aerialmanip.model import shipped_urdf
from aerialmanip.runner import load_scenario
from aerialmanip.sim.references import ScenarioReferences
from aerialmanip.sim.simulator import Simulator
from aerialmanip.stack.stacks import plant_rotors, rotors_from_layout

JOINTS = """
name = "joints"
duration = 1.5
controller = "se3"
robot = "{robot}"

[initial]
p_WB = [0.0, 0.0, 1.0]

[references.position]
type = "constant"
values = [0.0, 0.0, 1.0]

[references.arm.arm_joint_2]
type = "waypoints"
initial = [0.0]
transitions = [[0.2, 1.0, [0.5]]]
blend = "{blend}"

[references.arm.0]
type = "tabulated"
file = "tables/shoulder.csv"
"""


@pytest.fixture
def vehicle_folder(tmp_path):
    """A folder holding a copy of the vehicle's URDF, a table and a scenario naming both relatively."""
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "shoulder.csv").write_text("t, q\n0.0, 0.0\n0.5, 0.1\n1.0, 0.3\n1.4, 0.3\n")
    shutil.copy(shipped_urdf(), tmp_path / "vehicle.urdf")
    return tmp_path


def _write(folder, blend="cosine", robot="vehicle.urdf"):
    path = folder / "joints.toml"
    path.write_text(JOINTS.format(robot=robot, blend=blend))
    return path


def test_each_joint_follows_its_own_timeline_named_by_urdf_name_or_index(vehicle_folder, robot):
    scenario = load_scenario(_write(vehicle_folder))
    references = ScenarioReferences(scenario.references, robot.n_arm, joint_names=robot.arm_joint_names)
    # joint 0 from the table, joint 1 ('arm_joint_2') from the cosine move
    # the table passes through its samples; the cosine at tau = 0.375 is 0.5 (1 - cos(0.375 pi)) / 2
    assert references.sample(0.5).q_arm == pytest.approx([0.1, 0.25 * (1 - np.cos(0.375 * np.pi))], abs=1e-12)
    assert references.sample(1.4).q_arm == pytest.approx([0.3, 0.5])


def test_robot_and_table_paths_are_relative_to_the_scenario_file(vehicle_folder, monkeypatch, tmp_path_factory):
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))
    scenario = load_scenario(_write(vehicle_folder))
    assert scenario.robot == str(vehicle_folder / "vehicle.urdf")
    assert scenario.references.arm.to_dict()["0"]["source"] == str(vehicle_folder / "tables" / "shoulder.csv")


def test_a_per_joint_scenario_file_flies_end_to_end(vehicle_folder, monkeypatch, capsys):
    monkeypatch.chdir(vehicle_folder.parent)
    out = vehicle_folder / "out"
    path = _write(vehicle_folder, blend="minimum_jerk")
    assert main(["simulate", str(path.relative_to(vehicle_folder.parent)), "--out", str(out), "--no-plots", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    # Measured: 0.06 / 0.04 deg; a joint that ignored its timeline would be off by up to 0.3-0.5 rad.
    assert max(summary["joint_max_error_deg"]) < 1.0


def test_an_unknown_joint_name_is_refused_before_the_run(vehicle_folder, capsys):
    path = vehicle_folder / "joints.toml"
    path.write_text(JOINTS.format(robot="vehicle.urdf", blend="cosine").replace("arm_joint_2]", "wrist]"))
    assert main(["simulate", str(path), "--out", str(vehicle_folder / "out"), "--no-plots", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "references.arm.wrist: unknown joint 'wrist'" in err[0] and "arm_joint_1, arm_joint_2" in err[0]
    assert str(path) in err[0] and f"from {vehicle_folder / 'vehicle.urdf'}" in err[0]  # the file and the robot's URDF
    assert not (vehicle_folder / "out").exists()


def test_a_joint_index_out_of_range_is_refused(robot):
    from aerialmanip.timelines import JointTimelines
    from aerialmanip.trajectories import Constant

    with pytest.raises(ConfigError, match="joint index 2 is out of range"):
        JointTimelines(((2, Constant((0.1,))),)).bind(robot.arm_joint_names)


@pytest.mark.parametrize("kind, count", [("x", 4), ("+", 4), ("hexarotor", 6)])
def test_rotor_layouts_hover_with_equal_shares_and_produce_yaw(kind, count):
    rotors = rotors_from_layout({"type": kind, "arm_length": 0.25, "max_thrust": 15.0})
    allocator = RotorAllocator(rotors)
    hover, _, _, saturated = allocator.allocate(30.0, np.zeros(3))
    assert len(rotors) == count and not saturated
    np.testing.assert_allclose(hover, 30.0 / count, rtol=1e-12)
    # A positive (ccw) yaw torque loads the cw rotors (spin -1), whose drag turns the body ccw.
    thrusts, _, torque, _ = allocator.allocate(30.0, np.array([0.0, 0.0, 0.1]))
    spins = np.array([r.spin for r in rotors])
    assert np.all(thrusts[spins < 0] > thrusts[spins > 0])
    assert torque[2] == pytest.approx(0.1)


def test_the_plus_layout_puts_rotors_on_the_body_axes():
    positions = np.array([r.p_B for r in rotors_from_layout({"type": "+", "arm_length": 0.3})])
    np.testing.assert_allclose(positions[:, :2], [[0, -0.3], [0, 0.3], [0.3, 0], [-0.3, 0]], atol=1e-15)


def test_a_layout_replaces_the_urdf_rotors_only_when_asked(robot):
    layout = {"type": "hexarotor", "arm_length": 0.25}
    assert plant_rotors(layout, robot) == tuple(robot.rotors)
    assert len(plant_rotors(dict(layout, replace_urdf=True), robot)) == 6
    assert plant_rotors({"type": "urdf"}, robot) == tuple(robot.rotors)


def test_a_hexarotor_layout_flies_the_vehicle(robot):
    scenario = load_scenario("arm-sweep").replace(
        duration=1.0, rotor_layout={"type": "hexarotor", "arm_length": 0.25, "max_thrust": 10.0, "replace_urdf": True})
    simulator = Simulator(scenario, robot=robot)
    result = simulator.run()
    assert simulator.stack.n_rotors == 6 and result.rotor_thrusts.shape[1] == 6
    # Unsaturated, six rotors achieve the same wrench as four: the flight is the quad's
    # (measured 2.05e-5 m largest error in both); a wrong allocation tips the vehicle.
    quad = Simulator(scenario.replace(rotor_layout=None), robot=robot).run()
    np.testing.assert_allclose(result.q, quad.q, atol=1e-9)
    assert np.max(np.linalg.norm(result.q[:, :3] - result.p_ref_W, axis=1)) < 1e-4


@pytest.mark.parametrize("layout, message", [
    ({"type": "octo", "arm_length": 0.25}, "rotor_layout type 'octo' is not supported"),
    ({"type": "x", "arm_length": -1.0}, "arm_length must be positive"),
    ({"type": "x", "arm_length": 0.25, "max_thrust": "lots"}, "must be numbers"),
    ({"type": "x", "arm_length": 0.25, "blades": 3}, "unexpected keyword argument 'blades'"),
])
def test_a_bad_rotor_layout_is_refused(layout, message):
    with pytest.raises(ConfigError, match=message):
        rotors_from_layout(layout)


def test_urdf_layout_needs_rotor_blocks(borinot):
    with pytest.raises(ConfigError, match="declares no rotor blocks"):
        plant_rotors({"type": "urdf"}, borinot)


BASE = 'name = "b"\nduration = 1.0\n[initial]\np_WB = [0.0, 0.0, 1.0]\n[references.position]\ntype = "constant"\nvalues = [0.0, 0.0, 1.0]\n'


@pytest.mark.parametrize("extra, message", [
    ('[references.arm.arm_joint_1]\ntype = "constant"\nvalues = [0.1, 0.2]', "joint 'arm_joint_1': its profile has 2 components"),
    ('[references.arm]\narm_joint_1 = 3', "joint 'arm_joint_1': expected a table with a 'type'"),
    ('[references.arm.arm_joint_1]\ntype = "waypoints"\ninitial = [0.0]\ntransitions = [[0, 1, [1.0]]]\nblend = 7',
     "joint 'arm_joint_1': unknown blend 7"),
    ('[references.arm.0]\ntype = "tabulated"\ntimes = [0, 1, 1]\nvalues = [0, 1, 2]', "joint '0': .*times must increase strictly"),
    ('[references.arm.0]\ntype = "tabulated"\nfile = "missing.csv"', "joint '0': .*missing.csv: no such table file"),
    ('[references.arm]', "give a profile"),
    ('[observer_initial]\nF_hat_W = [1, 2]', "field 'observer_initial': observer_initial.F_hat_W must be 3 finite numbers"),
    ('[plant]\ndrag_B = "lots"', "field 'plant': plant.drag_B must be a number"),
    ('[gains.se3]\nk_x = -1', "field 'gains': gains.se3.k_x"),
    ('[rotor_layout]\ntype = "octo"', "field 'rotor_layout': rotor_layout type 'octo'"),
    ('[rotor_layout]\ntype = "x"\narm_length = "long"', "field 'rotor_layout': layout_x: arm_length must be positive"),
])
def test_a_bad_new_field_is_refused_with_file_and_field(tmp_path, capsys, extra, message):
    path = tmp_path / "bad.toml"
    path.write_text(BASE + extra + "\n")
    assert main(["simulate", str(path), "--out", str(tmp_path / "out"), "--no-plots", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0], err
    assert re.search(message, err[0]), err[0]
    assert not (tmp_path / "out").exists()


def test_the_example_scenario_file_runs_from_anywhere(tmp_path, monkeypatch, capsys):
    example = Path(__file__).resolve().parent.parent / "examples" / "scenarios" / "arm-routine.toml"
    monkeypatch.chdir(tmp_path)  # its robot and its table are found relative to the file
    out = tmp_path / "out"
    assert main(["simulate", str(example), "--duration", "3", "--out", str(out), "--no-plots", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    meta = json.loads(json.dumps(load_scenario(example).to_dict()))
    assert meta["plant"]["motor_time_constant"] == [0.0125] and meta["gains"]["force_observer"]["K_F"] == [36.0] * 3
    # Measured over the first 3 s: 0.09 cm RMSE, joints within 0.2 deg of their timelines.
    assert summary["position_rmse_m"] < 0.005 and max(summary["joint_max_error_deg"]) < 1.0
