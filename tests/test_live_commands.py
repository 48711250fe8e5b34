"""The operator's command model: setpoints, limits, geofence, arm rates, targets, hold and failsafe."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerialmanip.errors import ConfigError
from aerialmanip.live.commands import CommandLimits, Control, OperatorReferences, Setpoint
from aerialmanip.live.ik import EndEffectorIK

DT = 1e-3  # s, the control period the references are sampled at


def references(robot, limits=CommandLimits(), p_W=(0.0, 0.0, 1.5), q_arm=(0.0, 0.0), ik=False):
    q = robot.configuration(p_WB=p_W, q_arm=q_arm)
    return OperatorReferences.for_robot(robot, q, limits, ik=ik)


def fly(refs, setpoint, start, duration, resend=0.1):
    """Sample every DT from ``start`` for ``duration`` s, resending ``setpoint`` every ``resend`` s; the last sample."""
    steps = int(round(duration / DT))
    every = max(1, int(round(resend / DT)))
    sample = None
    for k in range(steps):
        t = start + k * DT
        if setpoint is not None and k % every == 0:
            refs.command(t, setpoint)
        sample = refs.sample(t + DT)
    return sample


@pytest.mark.parametrize("field, value", [
    ("velocity_W", (1.0, math.nan, 0.0)), ("velocity_W", (1.0, 0.0)), ("velocity_W", "fast"), ("yaw_rate", math.inf),
    ("yaw_rate", "1"), ("yaw", True), ("arm_rate", [[1.0]]), ("ee_target_W", (0.0, 0.0, math.inf)),
])
def test_setpoint_refuses_bad_values_in_one_line(field, value):
    with pytest.raises(ConfigError, match=f"Setpoint.{field}") as error:
        Setpoint(**{field: value})
    assert "\n" not in str(error.value)


def test_setpoint_refuses_unknown_source_frame_and_timeout():
    with pytest.raises(ConfigError, match="source"):
        Setpoint(source="telepathy")
    with pytest.raises(ConfigError, match="frame"):
        Setpoint(frame="body")
    with pytest.raises(ConfigError, match="timeout"):
        Setpoint(timeout=0.0)
    with pytest.raises(ConfigError, match="kind"):
        Control("explode")


def test_limits_are_validated():
    with pytest.raises(ConfigError, match="max_acceleration"):
        CommandLimits(max_acceleration=-1.0)
    with pytest.raises(ConfigError, match="geofence"):
        CommandLimits(geofence_min_W=(0, 0, 5), geofence_max_W=(1, 1, 1))


def test_velocity_is_integrated_with_speed_and_acceleration_limits(robot):
    limits = CommandLimits(max_speed_W=(1.0, 1.0, 0.5), max_acceleration=2.0)
    refs = references(robot, limits)
    sample = fly(refs, Setpoint(velocity_W=(5.0, 0.0, 0.0), source="ws"), 0.0, 0.25)
    assert sample.p_W[1, 0] == pytest.approx(0.5, abs=1e-9)  # accelerating at 2 m/s^2 for 0.25 s
    assert sample.p_W[2, 0] == pytest.approx(2.0, abs=1e-9)
    sample = fly(refs, Setpoint(velocity_W=(5.0, 0.0, 5.0), source="ws"), 0.25, 1.75)
    assert sample.p_W[1] == pytest.approx([1.0, 0.0, 0.5], abs=1e-9)  # clipped per axis
    assert sample.p_W[2] == pytest.approx(np.zeros(3), abs=1e-9)
    # distance: 1 m/s for about 1.5 s after the ramp
    assert 1.4 < sample.p_W[0, 0] < 1.9
    assert refs.mode == "flying" and refs.source == "ws"


def test_heading_frame_turns_with_the_yaw_reference(robot):
    refs = references(robot)
    fly(refs, Setpoint(yaw=math.pi / 2), 0.0, 6.0)
    assert refs.yaw == pytest.approx(math.pi / 2, abs=1e-3)
    sample = fly(refs, Setpoint(velocity_W=(0.5, 0.0, 0.0), frame="heading"), 6.0, 1.0)
    assert sample.p_W[1] == pytest.approx([0.0, 0.5, 0.0], abs=2e-3)  # forward is +y at 90 deg


def test_yaw_rate_is_limited(robot):
    refs = references(robot, CommandLimits(max_yaw_rate=0.5))
    sample = fly(refs, Setpoint(yaw_rate=3.0), 0.0, 1.0)
    assert sample.yaw[1] == pytest.approx(0.5, abs=1e-9)


def test_geofence_stops_the_reference_inside_the_box(robot):
    limits = CommandLimits(geofence_min_W=(-1.0, -1.0, 0.5), geofence_max_W=(1.0, 1.0, 2.0), max_acceleration=2.0)
    refs = references(robot, limits)
    sample = fly(refs, Setpoint(velocity_W=(2.0, 0.0, -2.0)), 0.0, 4.0)
    assert sample.p_W[0, 0] <= 1.0 and sample.p_W[0, 2] >= 0.5
    assert sample.p_W[0, 0] == pytest.approx(1.0, abs=0.02)
    assert sample.p_W[0, 2] == pytest.approx(0.5, abs=0.02)
    assert np.all(np.abs(sample.p_W[1]) < 0.1)
    # the braking near the fence respects the acceleration limit
    assert np.linalg.norm(sample.p_W[2]) <= 2.0 + 1e-9


def test_arm_rates_stay_within_joint_limits(robot):
    refs = references(robot)
    sample = fly(refs, Setpoint(arm_rate=(5.0, -5.0)), 0.0, 0.5)
    assert sample.q_arm == pytest.approx([0.5, -0.5], abs=1e-9)  # 1 rad/s limit
    sample = fly(refs, Setpoint(arm_rate=(1.0, -1.0)), 0.5, 5.0)
    assert sample.q_arm[0] <= robot.q_arm_upper[0] and sample.q_arm[1] >= robot.q_arm_lower[1]
    assert sample.q_arm[0] == pytest.approx(robot.q_arm_upper[0] - 0.02, abs=1e-9)
    assert sample.dq_arm == pytest.approx([0.0, 0.0], abs=1e-9)
    with pytest.raises(ConfigError, match="arm_rate has 3 entries"):
        refs.command(6.0, Setpoint(arm_rate=(1.0, 1.0, 1.0)))


def test_absolute_targets_are_reached_at_the_rate_limits(robot):
    refs = references(robot)
    target = Setpoint(position_W=(1.0, -1.0, 2.0), yaw=1.0, arm_target=(0.5, 0.8), source="mavlink", timeout=1.0)
    refs.command(0.0, target)
    speeds = []
    for k in range(6000):
        if k % 500 == 0:
            refs.command(k * DT, target)
        sample = refs.sample((k + 1) * DT)
        speeds.append(np.abs(sample.p_W[1]))
    assert sample.p_W[0] == pytest.approx([1.0, -1.0, 2.0], abs=1e-3)
    assert sample.yaw[0] == pytest.approx(1.0, abs=1e-3)
    assert sample.q_arm == pytest.approx([0.5, 0.8], abs=1e-3)
    assert np.all(np.max(speeds, axis=0) <= np.array(CommandLimits().max_speed_W) + 1e-9)
    # a velocity command cancels the position target
    refs.command(6.0, Setpoint(velocity_W=(0.0, 0.0, 0.0)))
    assert fly(refs, None, 6.0, 0.2).p_W[0] == pytest.approx([1.0, -1.0, 2.0], abs=1e-3)


def test_stale_input_is_a_failsafe_that_holds_where_the_vehicle_is(robot):
    refs = references(robot)
    refs.measure = lambda: (np.array([0.3, 0.0, 1.4]), np.array([0.1, 0.2]))
    fly(refs, Setpoint(velocity_W=(1.0, 0.0, 0.0), arm_rate=(0.5, 0.0)), 0.0, 1.0)
    last_input = refs.last_input_t
    t = 1.0
    while refs.mode == "flying":
        refs.sample(t)
        t += DT
    assert refs.mode == "failsafe"
    assert last_input + 0.5 < t - DT <= last_input + 0.5 + DT + 1e-9
    sample = fly(refs, None, t, 1.0)
    assert sample.p_W[1] == pytest.approx(np.zeros(3), abs=1e-9)  # braked at 2 m/s^2 from 1 m/s: 0.5 s
    assert sample.q_arm == pytest.approx([0.1, 0.2])
    assert sample.dq_arm == pytest.approx([0.0, 0.0])
    # braking distance from the measured position: v^2 / (2 a) = 0.25 m
    assert sample.p_W[0, 0] == pytest.approx(0.3 + 0.25, abs=0.01)
    refs.command(t + 1.0, Setpoint(velocity_W=(0.2, 0.0, 0.0)))
    assert refs.mode == "flying"


def test_hold_is_not_a_failsafe(robot):
    refs = references(robot)
    refs.command(0.0, Setpoint(velocity_W=(0.5, 0.0, 0.0)))
    refs.hold(0.1)
    assert refs.mode == "hold"
    assert fly(refs, None, 0.1, 1.0).p_W[1] == pytest.approx(np.zeros(3), abs=1e-9)


def test_ik_jacobian_matches_finite_differences(robot):
    ik = EndEffectorIK(robot)
    x = np.array([0.2, -0.1, 1.5, 0.4, 0.3, -0.6])
    tip, J = ik.tip_and_jacobian(x[:3], x[3], x[4:])
    eps = 1e-6
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = eps
        moved, _ = ik.tip_and_jacobian((x + dx)[:3], (x + dx)[3], (x + dx)[4:])
        assert (moved - tip) / eps == pytest.approx(J[:, i], abs=1e-5)


def test_end_effector_target_moves_vehicle_and_arm_within_limits(robot):
    refs = references(robot, ik=True)
    tip, _ = refs.ik.tip_and_jacobian(refs.p_W, refs.yaw, refs.q_arm)
    target = tip + np.array([0.3, 0.1, 0.2])
    sample = fly(refs, Setpoint(ee_target_W=tuple(target), source="xr"), 0.0, 4.0)
    reached, _ = refs.ik.tip_and_jacobian(sample.p_W[0], sample.yaw[0], sample.q_arm)
    assert reached == pytest.approx(target, abs=5e-3)
    assert np.linalg.norm(sample.p_W[0] - np.array([0.0, 0.0, 1.5])) > 0.02  # the vehicle shares the motion ...
    assert np.max(np.abs(sample.q_arm)) > 0.05  # ... with the arm
    assert np.all(sample.q_arm >= robot.q_arm_lower) and np.all(sample.q_arm <= robot.q_arm_upper)


def test_end_effector_target_beyond_a_joint_limit_locks_that_joint(robot):
    upper = robot.q_arm_upper[0] - 0.02
    refs = references(robot, q_arm=(upper, 0.0), ik=True)
    tip, _ = refs.ik.tip_and_jacobian(refs.p_W, refs.yaw, refs.q_arm)
    # the first joint at its upper limit; a target that would turn it further
    sample = fly(refs, Setpoint(ee_target_W=tuple(tip + np.array([0.0, 0.0, 0.3]))), 0.0, 3.0)
    assert np.all(sample.q_arm <= robot.q_arm_upper - 0.02 + 1e-9)
    reached, _ = refs.ik.tip_and_jacobian(sample.p_W[0], sample.yaw[0], sample.q_arm)
    assert reached == pytest.approx(tip + np.array([0.0, 0.0, 0.3]), abs=0.01)


@pytest.mark.parametrize("target", [(1e308, 0.0, 1.0), (1e200, 0.0, 1.0), (-1.7e308, 1.7e308, 1e308), (0.0, 0.0, -1e308)])
def test_ik_rates_are_finite_and_aimed_for_any_finite_target(robot, target):
    ik = EndEffectorIK(robot)
    p_WB, yaw, q_arm = np.array([0.0, 0.0, 1.5]), 0.0, np.zeros(2)
    velocity, yaw_rate, arm_rate = ik.rates(p_WB, yaw, q_arm, target, 0.5, robot.q_arm_lower + 0.02, robot.q_arm_upper - 0.02)
    xdot = np.concatenate([velocity, [yaw_rate], arm_rate])
    assert np.all(np.isfinite(xdot))
    tip, J = ik.tip_and_jacobian(p_WB, yaw, q_arm)
    v_ee = J @ xdot
    direction = np.asarray(target) / 2.0 - tip / 2.0  # halved: no overflow
    direction /= np.linalg.norm(direction / np.max(np.abs(direction))) * np.max(np.abs(direction))
    assert 0.45 < np.linalg.norm(v_ee) <= 0.5 + 1e-9  # the tip speed limit, less the damping's share
    assert v_ee @ direction / np.linalg.norm(v_ee) > 0.99


def test_end_effector_target_is_clipped_into_the_geofence_and_to_the_maximum_distance(robot):
    limits = CommandLimits()
    refs = references(robot, limits, ik=True)
    tip, _ = refs.ik.tip_and_jacobian(refs.p_W, refs.yaw, refs.q_arm)
    refs.command(0.0, Setpoint(ee_target_W=(1e308, 0.0, 1.0), source="ws"))
    target = refs.ee_target_W
    assert np.linalg.norm(target - tip) == pytest.approx(limits.max_ee_distance, abs=1e-9)
    assert target[0] > tip[0] + 0.9 * limits.max_ee_distance  # toward where it was asked
    refs.command(0.0, Setpoint(ee_target_W=(tip[0], tip[1], -5.0), source="ws"))
    assert refs.ee_target_W[2] == pytest.approx(limits.geofence_min_W[2], abs=1e-12)  # the floor of the fence
    sample = fly(refs, Setpoint(ee_target_W=(1e200, 0.0, 1.0), source="ws"), 0.0, 1.0)
    assert np.all(np.isfinite(sample.p_W)) and sample.p_W[1, 0] > 0.2  # flying toward +x, not ignored
    with pytest.raises(ConfigError, match="max_ee_distance"):
        CommandLimits(max_ee_distance=0.0)


def test_the_vehicle_supplies_most_of_the_tip_motion(robot):
    """docs/teleop.md's figure: with weights 1 (vehicle, m), 1 (yaw, rad), 0.3 (joints, rad) the
    vehicle makes 83-100 % of the tip's velocity at every arm pose and direction."""
    ik = EndEffectorIK(robot)
    shares = []
    for q1 in np.linspace(robot.q_arm_lower[0] + 0.1, robot.q_arm_upper[0] - 0.1, 5):
        for q2 in np.linspace(robot.q_arm_lower[1] + 0.1, robot.q_arm_upper[1] - 0.1, 5):
            _, J = ik.tip_and_jacobian(np.array([0.0, 0.0, 1.5]), 0.0, np.array([q1, q2]))
            for v_ee in np.vstack([np.eye(3), -np.eye(3)]) * 0.5:
                xdot = ik._solve(J, v_ee, np.ones(J.shape[1], dtype=bool))
                shares.append((J[:, :4] @ xdot[:4]) @ v_ee / (v_ee @ v_ee))
    assert 0.8 < min(shares) and max(shares) < 1.0
    assert np.median(shares) > 0.95


def test_a_single_end_effector_target_is_flown_only_while_the_input_is_fresh(robot):
    """docs/teleop.md: like every input, a target not repeated fails safe after stale_timeout."""
    refs = references(robot, ik=True)
    tip, _ = refs.ik.tip_and_jacobian(refs.p_W, refs.yaw, refs.q_arm)
    target = tip + np.array([0.1, 0.0, 0.0])
    refs.command(0.0, Setpoint(ee_target_W=tuple(target)))
    t = 0.0
    while refs.mode == "flying":
        t += DT
        refs.sample(t)
    assert refs.mode == "failsafe" and t == pytest.approx(0.5 + DT, abs=1.5 * DT)
    short, _ = refs.ik.tip_and_jacobian(refs.p_W, refs.yaw, refs.q_arm)
    assert 0.02 < np.linalg.norm(target - short) < 0.03  # 26 mm short of 100 mm
    refs = references(robot, ik=True)
    sample = fly(refs, Setpoint(ee_target_W=tuple(target)), 0.0, 3.0, resend=0.1)  # repeated at 10 Hz: reached
    reached, _ = refs.ik.tip_and_jacobian(sample.p_W[0], sample.yaw[0], sample.q_arm)
    assert np.linalg.norm(target - reached) < 1e-3
