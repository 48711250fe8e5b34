"""Tests written against named bugs (issue 11, §6): each fails on the mutant it names.

The mutants were tried by hand, one at a time, and each of these tests failed on its
own (see the docstrings); the suite before them let the bug through.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import aerialmanip
from aerialmanip import frames
from aerialmanip.observers import ForceObserver, TorqueObserver
from aerialmanip.sim import InitialState, Payload, References, Scenario
from aerialmanip.sim.simulator import Simulator
from aerialmanip.trajectories import Constant, Waypoints
from .conftest import ZeroInput

ROOT = Path(__file__).resolve().parent.parent


# -- rotor spins come from the URDF's text ---------------------------------------------------------


def _spins_in_text(urdf: Path) -> dict[str, int]:
    """linkName -> +1 (ccw) / -1 (cw), read from the file's text with a regular expression,
    independently of the package's XML reading."""
    spins = {}
    for block in re.findall(r"<plugin\b.*?</plugin>", urdf.read_text(), flags=re.S):
        link = re.search(r"<linkName>\s*(\S+?)\s*</linkName>", block)
        direction = re.search(r"<turningDirection>\s*(\w+)\s*</turningDirection>", block)
        if link and direction:
            spins[link.group(1)] = {"ccw": 1, "cw": -1}[direction.group(1).lower()]
    return spins


@pytest.mark.parametrize("source", [None])  # the example robots declare no RotorS blocks
def test_rotor_spins_are_the_urdfs_turning_directions(source):
    """Mutant: validation reads 'cw' as +1 (spin = 1 if direction == "cw").  Every other
    test compares the parsed spins with themselves; this one with the file's text."""
    robot = aerialmanip.load(source)
    expected = _spins_in_text(robot.urdf_path)
    assert expected, "the URDF declares no rotor blocks"
    assert {rotor.link if hasattr(rotor, "link") else rotor.name: rotor.spin for rotor in robot.rotors} == expected


def test_boosting_the_ccw_rotors_yaws_the_body_clockwise(robot):
    """A second, independent rotor yaw-sign test, through Pinocchio's dynamics.

    A ccw rotor (seen from above) is spun up by a +z motor torque; its reaction on the
    body is -z.  Give the ccw rotors a little more thrust and the cw ones as much less:
    the body's yaw acceleration (forward dynamics of the applied wrench) is negative.
    Mutant: the reaction torque's sign flipped in rotor_wrench_matrix.
    """
    from aerialmanip.actuation import rotor_wrench_matrix

    spins = np.array([rotor.spin for rotor in robot.rotors])
    thrusts = np.full(len(spins), robot.total_mass * frames.GRAVITY / len(spins)) + 0.5 * spins
    wrench_B = rotor_wrench_matrix(robot.rotors) @ thrusts
    q = robot.neutral()
    tau = np.concatenate([wrench_B, np.zeros(robot.nv - 6)])
    dw_B = robot.forward_dynamics(q, np.zeros(robot.nv), tau)[3:6]
    assert dw_B[2] < -1e-3  # rad/s^2
    # the x layout's arms cancel: only the drag torques act about z
    np.testing.assert_allclose(wrench_B[5], -sum(r.spin * r.moment_coefficient * 0.5 * r.spin for r in robot.rotors),
                               rtol=1e-9)


# -- the payload's frame -----------------------------------------------------------------------------


def _payload_hold(frame=None) -> Scenario:
    q_arm = (0.7, 0.5)
    return Scenario(
        name="payload-hold", duration=3.0, controller="se3", compensation="observer",
        references=References(position=Constant((0.0, 0.0, 1.0)), arm=Waypoints(q_arm, ())),
        initial=InitialState(p_WB=(0.0, 0.0, 1.0), q_arm=q_arm),
        events=(Payload(time=1.0, mass=0.2, frame=frame),),
    )


def test_payload_torque_step_is_m_g_x_ee():
    """The step in tau_arm_B at a pick-up, arm held still, against m g x_ee by hand.

    Static: the payload's weight m g hangs at the end effector, at p_ee_B from the base
    origin; its moment on the body is p_ee_B x R_BW (0, 0, -m g).  Mutant: the payload
    attached at its frame's parent joint (frame.placement ignored), 6 cm from the end
    effector: the step is then the moment at the joint.
    """
    result = Simulator(_payload_hold()).run()
    robot = aerialmanip.load()
    before = (result.t > 0.6) & (result.t < 0.95)
    after = (result.t > 2.5)
    step = result.tau_arm_B[after].mean(axis=0) - result.tau_arm_B[before].mean(axis=0)
    q = result.q[after][-1]
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    R_WB = data.oMi[1].rotation
    p_ee_B = R_WB.T @ (data.oMf[robot.model.getFrameId(robot.ee_frame_name)].translation - q[:3])
    expected = np.cross(p_ee_B, R_WB.T @ np.array([0.0, 0.0, -0.2 * frames.GRAVITY]))
    # the joint PD sags a little more under the load (its own weight moment moves): 5 %
    np.testing.assert_allclose(step, expected, rtol=0, atol=0.05 * np.linalg.norm(expected))
    np.testing.assert_allclose(result.f_arm_B[after].mean(axis=0) - result.f_arm_B[before].mean(axis=0),
                               R_WB.T @ np.array([0.0, 0.0, -0.2 * frames.GRAVITY]), rtol=0, atol=0.06)  # 3 %: the
    # body's own settling still accelerates the arm a little in the window (measured 1.8 %)


@pytest.mark.parametrize("frame", [None, "link_1", "arm_mount"])
def test_a_payload_adds_its_mass_at_its_frame(robot, frame):
    """attach_payload against the centre of mass by hand: the mass lands where its frame is
    (the end effector by default), not at the frame's parent joint nor at another frame.
    Mutants: frame.placement ignored (the ee is 10 cm from its joint), the frame ignored."""
    from aerialmanip.sim.run import attach_payload

    q = robot.configuration(p_WB=[0.3, -0.2, 1.5], R_WB=pin.exp3(np.array([0.2, 0.1, -0.3])), q_arm=[0.4, -0.6])
    model = pin.Model(robot.model)
    mass_before = pin.computeTotalMass(model)
    com_before = pin.centerOfMass(model, model.createData(), q).copy()
    attach_payload(model, robot, Payload(time=0.0, mass=0.2, frame=frame))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    p_frame_W = data.oMf[robot.model.getFrameId(frame or robot.ee_frame_name)].translation
    assert pin.computeTotalMass(model) == pytest.approx(mass_before + 0.2, rel=1e-12)
    expected = (mass_before * com_before + 0.2 * p_frame_W) / (mass_before + 0.2)
    np.testing.assert_allclose(pin.centerOfMass(model, model.createData(), q), expected, rtol=0, atol=1e-12)


# -- dynamics --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["robot", "borinot"])
def test_mass_matrix_columns_are_rnea_responses_to_unit_accelerations(name, request, rng, random_state):
    """M[:, j] = RNEA(q, 0, e_j) - g(q), both triangles computed, none copied.

    ``M == M.T`` held after the wrapper symmetrised CRBA's upper triangle whatever
    that triangle held (mutant: the strict lower triangle left as CRBA's zeros or
    filled from a wrong block)."""
    any_robot = request.getfixturevalue(name)
    q, _, _ = random_state(any_robot, rng)
    zero = np.zeros(any_robot.nv)
    M = any_robot.mass_matrix(q)
    columns = np.column_stack([any_robot.inverse_dynamics(q, zero, e) - any_robot.gravity(q) for e in np.eye(any_robot.nv)])
    np.testing.assert_allclose(M, columns, rtol=1e-10, atol=1e-12)


# -- observers ---------------------------------------------------------------------------------------


def test_observer_updates_take_lists_as_the_same_numbers():
    """``update`` with lists gives exactly what it gives with arrays (not just finite numbers)."""
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    a, b = ForceObserver(2.5), ForceObserver(2.5)
    for _ in range(3):
        np.testing.assert_array_equal(a.update(np.array([0.1, 0.0, 0.2]), 24.0, R, 1e-3)[1],
                                      b.update([0.1, 0.0, 0.2], 24.0, R.tolist(), 1e-3)[1])
    J = np.diag([0.02, 0.02, 0.04])
    c, d = TorqueObserver(J), TorqueObserver(J)
    for _ in range(3):
        np.testing.assert_array_equal(c.update(np.array([0.0, 0.1, 0.0]), np.array([0.01, 0.0, 0.0]), 1e-3)[1],
                                      d.update([0.0, 0.1, 0.0], [0.01, 0.0, 0.0], 1e-3)[1])
    assert np.linalg.norm(a.F_hat_W) > 0 and np.linalg.norm(c.T_hat_B) > 0  # they moved


# -- packaging -------------------------------------------------------------------------------------


def test_shipped_urdf_is_found_in_an_installed_copy_not_the_checkout(tmp_path):
    """The package laid out as setuptools installs it (urdf/ becomes aerialmanip/urdf/) in
    another folder: shipped_urdf() must point into that copy.  The old test accepted
    the checkout's path, which an editable install always gives."""
    site = tmp_path / "site"
    shutil.copytree(ROOT / "aerialmanip", site / "aerialmanip", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "urdf", site / "aerialmanip" / "urdf", ignore=shutil.ignore_patterns("__pycache__"))
    code = "import aerialmanip.model as m; print(m.shipped_urdf()); print(m.__file__)"
    located = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True,
                             env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"})
    urdf, module = located.stdout.split()
    assert Path(module).is_relative_to(site)
    assert Path(urdf).is_relative_to(site / "aerialmanip" / "urdf") and Path(urdf).is_file()


# -- gusts -------------------------------------------------------------------------------------------


def test_a_world_gust_on_a_pitched_body_pushes_along_the_world_axis():
    """A second, independent gust-rotation test: no spin, a body pitched 90 deg.

    force_W = +z world for 0.5 s gives 0.5 N s of momentum along world z.  Applied as if
    it were in the body frame (or rotated by R_WB^T instead of R_WB), it would push
    along world -x or +x: the momentum's direction tells the rotations apart.
    Mutant: the gust force rotated with R_WB.T instead of R_WB in the simulator.
    """
    from aerialmanip.sim import Gust, SimConfig

    robot = aerialmanip.load()
    robot.model.gravity = pin.Motion.Zero()
    force_W = np.array([0.0, 0.0, 1.0])
    scenario = Scenario(
        name="pitched-gust", duration=0.6, references=References(position=Constant((0.0, 0.0, 0.0))),
        initial=InitialState(rpy=(0.0, np.pi / 2, 0.0)), events=(Gust(start=0.0, end=0.5, force_W=tuple(force_W)),),
        sim=SimConfig(dt=1e-3, control_dt=0.1, log_dt=0.1, integrator="rk4"),
    )
    result = Simulator(scenario, robot=robot, stack=ZeroInput(robot)).run()
    start, end = (np.concatenate(robot.centroidal_momentum(q, v))[:3] for q, v in ((result.q[0], result.v[0]), (result.q[-1], result.v[-1])))
    np.testing.assert_allclose(end - start, 0.5 * force_W, rtol=0, atol=2e-3)  # N s
