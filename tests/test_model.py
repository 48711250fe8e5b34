"""The shipped URDF and the loader: what issue 2 asks of the vehicle's description."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import aerialmanip
from aerialmanip import frames
from aerialmanip.model import shipped_urdf


def test_shipped_vehicle_sizes_and_masses(robot):
    assert (robot.nq, robot.nv, robot.n_arm) == (9, 8, 2)
    assert robot.arm_joint_names == ("arm_joint_1", "arm_joint_2")
    assert robot.ee_frame_name == "ee"
    np.testing.assert_allclose(robot.base_mass, 2.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(robot.arm_mass, 0.2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(robot.total_mass, 2.7, rtol=0, atol=1e-12)
    np.testing.assert_allclose(robot.base_inertia_B, np.diag([0.028, 0.053, 0.029]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(robot.base_com_B, np.zeros(3), rtol=0, atol=1e-15)


def test_arm_hangs_down_at_zero_and_swings_forward(robot):
    tip_home = robot.ee_placement(robot.neutral()).translation
    np.testing.assert_allclose(tip_home, [-0.03, 0.0, -0.05 - 0.125 - 0.10], rtol=0, atol=1e-12)
    tip_forward = robot.ee_placement(robot.configuration(q_arm=[0.3, 0.0])).translation
    assert tip_forward[0] > tip_home[0] + 0.05  # a positive angle swings toward +x_B
    np.testing.assert_allclose(tip_forward[1], 0.0, rtol=0, atol=1e-12)  # stays in the x-z plane
    elbow = robot.ee_placement(robot.configuration(q_arm=[0.0, np.pi / 2])).translation
    np.testing.assert_allclose(elbow, [-0.03 + 0.10, 0.0, -0.05 - 0.125], rtol=0, atol=1e-12)


def test_link_centres_of_mass_at_mid_length(robot):
    for joint, length in (("arm_joint_1", 0.125), ("arm_joint_2", 0.10)):
        inertia = robot.model.inertias[robot.model.getJointId(joint)]
        np.testing.assert_allclose(inertia.mass, 0.1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(inertia.lever, [0, 0, -length / 2], rtol=0, atol=1e-12)


def test_joint_limits_are_declared(robot):
    assert np.all(robot.q_arm_lower < 0) and np.all(robot.q_arm_upper > 0)
    assert np.all(robot.arm_effort_limit > 0) and np.all(robot.arm_velocity_limit > 0)


def test_rotor_layout_is_an_x_with_thrust_to_weight_about_two(robot):
    assert len(robot.rotors) == 4
    positions = np.array([r.p_B for r in robot.rotors])
    np.testing.assert_allclose(np.linalg.norm(positions[:, :2], axis=1), 0.25, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(positions[:, 0]), np.abs(positions[:, 1]), rtol=0, atol=1e-12)
    assert sum(r.spin for r in robot.rotors) == 0  # two ccw, two cw: yaw balances
    for rotor in robot.rotors:
        np.testing.assert_allclose(rotor.axis_B, frames.E3, rtol=0, atol=1e-12)
        diagonal_partner = [r for r in robot.rotors if np.allclose(r.p_B[:2], -rotor.p_B[:2])]
        assert diagonal_partner[0].spin == rotor.spin  # X layout: diagonal rotors spin alike
    thrust_to_weight = sum(r.max_thrust for r in robot.rotors) / (robot.total_mass * frames.GRAVITY)
    assert 1.8 < thrust_to_weight < 2.3


def test_configuration_helpers_round_trip(robot, rng):
    R_WB = pin.exp3(rng.normal(size=3))
    q = robot.configuration(p_WB=[1, 2, 3], R_WB=R_WB, q_arm=[0.1, -0.2])
    np.testing.assert_allclose(robot.p_WB(q), [1, 2, 3], rtol=0, atol=0)
    np.testing.assert_allclose(robot.R_WB(q), R_WB, rtol=0, atol=1e-14)
    np.testing.assert_allclose(robot.q_arm(q), [0.1, -0.2], rtol=0, atol=0)
    # Pinocchio reads the quaternion (x, y, z, w) the same way.
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    np.testing.assert_allclose(data.oMi[1].rotation, R_WB, rtol=0, atol=1e-14)
    v = robot.velocity(v_B=[1, 0, 0], w_B=[0, 0, 2], dq_arm=[3, 4])
    np.testing.assert_allclose(v, [1, 0, 0, 0, 0, 2, 3, 4], rtol=0, atol=0)


@pytest.mark.parametrize("name, nq, mass", [("borinot", 9, 2.911), ("iris", 7, 1.535), ("hector", 7, 1.477)])
def test_example_robot_data_robots_load(name, nq, mass):
    robot = aerialmanip.load(name)
    assert robot.nq == nq
    np.testing.assert_allclose(robot.total_mass, mass, rtol=0, atol=5e-4)
    assert (robot.ee_frame_name is None) == (robot.n_arm == 0)


def test_borinot_visual_meshes_resolve(borinot):
    assert borinot.visual_model.ngeoms == 3


def test_unknown_robot_name_is_refused():
    with pytest.raises(aerialmanip.ModelError, match="unknown robot 'nosuchbot'.*borinot"):
        aerialmanip.load("nosuchbot")


def test_shipped_urdf_found_from_an_installed_package(tmp_path):
    """The URDF is package data, found through importlib.resources, not a checkout path."""
    assert shipped_urdf().is_file()
    code = "import aerialmanip.model as m; print(m.shipped_urdf())"
    located = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert located.stdout.strip().endswith("aerial_manipulator.urdf")


def test_quaternion_helpers_use_xyzw_order():
    R = pin.exp3(np.array([0.0, 0.0, np.pi / 2]))
    quat = frames.quat_xyzw_from_rotation(R)
    np.testing.assert_allclose(quat, [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], rtol=0, atol=1e-15)
    np.testing.assert_allclose(frames.rotation_from_quat_xyzw(quat), R, rtol=0, atol=1e-15)


def test_fast_cross_matches_numpy(rng):
    for _ in range(5):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(frames.cross(a, b), np.cross(a, b), rtol=0, atol=1e-15)
