"""Rotor allocation, arm torque limits and the quadrotor-X layout helper."""

from __future__ import annotations

import numpy as np
import pytest

import aerialmanip
from aerialmanip.actuation import (
    ArmTorqueLimiter,
    RotorAllocator,
    layout_x,
    limit_arm_torque,
    rotor_wrench_matrix,
)
from aerialmanip.errors import ConfigError
from aerialmanip.frames import GRAVITY


@pytest.fixture(scope="module")
def robot():
    return aerialmanip.load()


@pytest.fixture(scope="module")
def allocator(robot):
    return RotorAllocator(robot.rotors)


def test_unsaturated_requests_are_achieved_exactly(allocator):
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(500):
        thrust = rng.uniform(10.0, 40.0)
        torque = rng.normal(scale=[0.3, 0.3, 0.05])
        u, f_B, tau_B, saturated = allocator.allocate(thrust, torque)
        if saturated:
            continue
        checked += 1
        np.testing.assert_allclose(f_B, [0.0, 0.0, thrust], rtol=0, atol=1e-12)
        np.testing.assert_allclose(tau_B, torque, rtol=0, atol=1e-12)
        assert np.all(u >= 0.0) and np.all(u <= allocator.max_thrust)
    assert checked > 400


def test_rotor_thrusts_always_stay_within_limits_and_saturation_is_reported(allocator):
    rng = np.random.default_rng(1)
    for strategy in ("prioritized", "clip"):
        alloc = RotorAllocator(allocator.rotors, strategy=strategy)
        n_saturated = 0
        for _ in range(500):
            thrust = rng.uniform(-10.0, 80.0)
            torque = rng.normal(scale=[2.0, 2.0, 0.5])
            u, f_B, tau_B, saturated = alloc.allocate(thrust, torque)
            unconstrained = alloc.pinv @ np.concatenate([[thrust], torque])
            outside = bool(np.any(unconstrained < 0.0) or np.any(unconstrained > alloc.max_thrust))
            assert saturated == outside
            assert np.all(u >= 0.0) and np.all(u <= alloc.max_thrust)
            f_check, tau_check = alloc.wrench(u)  # the achieved wrench is that of the bounded thrusts
            np.testing.assert_allclose(f_B, f_check, atol=1e-12)
            np.testing.assert_allclose(tau_B, tau_check, atol=1e-12)
            n_saturated += saturated
        assert n_saturated > 100


def test_ccw_rotor_reaction_torque_is_minus_z(robot):
    W = rotor_wrench_matrix(robot.rotors)
    for i, rotor in enumerate(robot.rotors):
        yaw = W[5, i]
        assert yaw == pytest.approx(-rotor.spin * rotor.moment_coefficient)
        if rotor.spin == +1:
            assert yaw < 0.0  # a ccw rotor (seen from above) drags the body cw
    allocator = RotorAllocator(robot.rotors, unlimited=True)
    only_ccw = np.array([5.0 if r.spin == 1 else 0.0 for r in robot.rotors])
    assert allocator.wrench(only_ccw)[1][2] < 0.0
    # and a positive yaw request speeds up the cw rotors
    u, _, _, _ = allocator.allocate(M_HOVER := 2.7 * GRAVITY, np.array([0.0, 0.0, 0.1]))
    spins = np.array([r.spin for r in robot.rotors])
    assert np.all(u[spins == -1] > M_HOVER / 4) and np.all(u[spins == 1] < M_HOVER / 4)


def test_roll_and_pitch_signs_in_flu(allocator, robot):
    u, _, _, _ = allocator.allocate(26.5, np.array([0.2, 0.0, 0.0]))  # roll about +x (x forward)
    y = np.array([r.p_B[1] for r in robot.rotors])
    assert np.all(u[y > 0] > u[y < 0])  # torque about +x lifts the left (+y) side: tau_x = sum y_i f_i
    u, _, _, _ = allocator.allocate(26.5, np.array([0.0, 0.2, 0.0]))  # pitch about +y (y left)
    x = np.array([r.p_B[0] for r in robot.rotors])
    assert np.all(u[x < 0] > u[x > 0])  # nose down: tau_y = -sum x_i f_i


def test_prioritized_saturation_keeps_roll_pitch_and_thrust_and_gives_up_yaw(robot):
    prioritized = RotorAllocator(robot.rotors)
    clipped = RotorAllocator(robot.rotors, strategy="clip")
    thrust, torque = 2.7 * GRAVITY, np.array([0.8, -0.5, 0.6])  # yaw far beyond what rotors give
    _, f_B, tau_B, saturated = prioritized.allocate(thrust, torque)
    assert saturated
    assert f_B[2] == pytest.approx(thrust, abs=1e-9)
    np.testing.assert_allclose(tau_B[:2], torque[:2], atol=1e-9)
    assert 0.0 <= tau_B[2] < torque[2]
    _, f_clip, tau_clip, _ = clipped.allocate(thrust, torque)
    roll_pitch_error_clip = np.abs(tau_clip[:2] - torque[:2]).max() + abs(f_clip[2] - thrust)
    assert roll_pitch_error_clip > 0.05  # plain clipping distorts roll/pitch or thrust too


def test_prioritized_saturation_trades_thrust_for_roll_pitch_near_full_throttle(robot):
    allocator = RotorAllocator(robot.rotors)
    _, f_B, tau_B, saturated = allocator.allocate(53.0, np.array([1.0, 0.0, 0.0]))
    assert saturated
    assert tau_B[0] == pytest.approx(1.0, abs=1e-9)  # roll kept
    assert f_B[2] < 53.0  # thrust reduced to make room
    # roll/pitch beyond the rotors' range is scaled down, direction kept
    _, _, tau_B, _ = allocator.allocate(27.0, np.array([6.0, 3.0, 0.0]))
    assert tau_B[0] / tau_B[1] == pytest.approx(2.0, rel=1e-9)
    assert tau_B[0] < 6.0


def test_thrust_limits_and_unlimited_mode(robot):
    allocator = RotorAllocator(robot.rotors)
    assert allocator.max_total_thrust == pytest.approx(4 * 2.0e-5 * 822.0**2)
    u, f_B, _, saturated = allocator.allocate(100.0, np.zeros(3))
    assert saturated and f_B[2] == pytest.approx(allocator.max_total_thrust)
    u, f_B, _, saturated = allocator.allocate(-5.0, np.zeros(3))
    assert saturated and np.all(u == 0.0) and f_B[2] == 0.0
    ideal = RotorAllocator(robot.rotors, unlimited=True)
    u, f_B, tau_B, saturated = ideal.allocate(-5.0, np.array([3.0, 0.0, 1.0]))
    assert not saturated and np.any(u < 0.0)
    np.testing.assert_allclose(np.concatenate([f_B, tau_B]), [0, 0, -5.0, 3.0, 0.0, 1.0], atol=1e-12)


def test_layout_x_reproduces_the_shipped_rotors(robot):
    rotors = layout_x(0.25, height=0.03, thrust_coefficient=2.0e-5, moment_coefficient=0.016, max_rotor_speed=822.0)
    np.testing.assert_allclose(rotor_wrench_matrix(rotors), rotor_wrench_matrix(robot.rotors), atol=1e-12)
    assert [r.spin for r in rotors] == [r.spin for r in robot.rotors]
    assert all(r.frame_id == -1 for r in rotors)
    # a robot without rotors in its URDF (borinot) gets an allocator from the helper
    assert aerialmanip.load("borinot").rotors == ()
    allocator = RotorAllocator(layout_x(0.22))
    _, f_B, tau_B, saturated = allocator.allocate(2.9 * GRAVITY, np.array([0.1, 0.1, 0.01]))
    assert not saturated and f_B[2] == pytest.approx(2.9 * GRAVITY)


def test_arm_torques_are_clipped_at_the_effort_limits(robot):
    limiter = ArmTorqueLimiter(robot)
    np.testing.assert_array_equal(limiter.limit, [1.5, 1.0])
    u, saturated = limiter.apply(np.array([0.3, -0.2]))
    assert not saturated and np.array_equal(u, [0.3, -0.2])
    u, saturated = limiter.apply(np.array([70.0, -3.0]))
    assert saturated and np.array_equal(u, [1.5, -1.0])
    assert limiter.steps == 2 and limiter.saturated_steps == 1
    np.testing.assert_array_equal(limiter.peak_request, [70.0, 3.0])
    u, saturated = limit_arm_torque([0.5, 2.0], robot.arm_effort_limit)
    assert saturated and np.array_equal(u, [0.5, 1.0])
    with pytest.raises(ConfigError, match="3 joint torques"):
        limiter.apply(np.zeros(3))


@pytest.mark.parametrize(
    "make, text",
    [
        (lambda: RotorAllocator(()), "at least 4"),
        (lambda: RotorAllocator(aerialmanip.load().rotors, strategy="pray"), "strategy"),
        (lambda: RotorAllocator(layout_x(0.25)[:3] + layout_x(0.25)[:1]), "independent"),
        (lambda: layout_x(-0.25), "arm_length"),
        (lambda: layout_x(0.25, height=float("nan")), "height"),
        (lambda: ArmTorqueLimiter(limit=[1.0, -1.0]), "effort limits"),
    ],
)
def test_invalid_actuation_setups_raise_config_errors(make, text):
    with pytest.raises(ConfigError, match=text):
        make()
