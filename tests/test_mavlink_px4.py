"""The PX4-like flight-mode machine on its own: inputs in, session commands out (no I/O).

The vehicle it reads is a state broadcast built here (a VehicleView); what is checked is
the machine's logic: PX4's rules on modes, arming, failsafes, NaN defaults, the arm mapping.
"""

import math

import numpy as np
import pytest

from aerialmanip.live import px4

LOWER, UPPER = np.array([-1.5, -2.0]), np.array([1.5, 2.0])


def view(p_W=(0.0, 0.0, 1.5), v_W=(0.0, 0.0, 0.0), yaw=0.0, t=0.0, operator=None):
    c, s = math.cos(yaw), math.sin(yaw)
    R_WB = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return px4.VehicleView(t=t, p_W=np.array(p_W, float), R_WB=R_WB, v_W=np.array(v_W, float), w_B=np.zeros(3),
                           q_arm=np.zeros(2), F_hat_W=np.zeros(3), T_hat_B=np.zeros(3), operator=operator)


@pytest.fixture
def machine():
    m = px4.Px4Machine(px4.Parameters(), LOWER, UPPER, ground_z=0.2)
    m.update(0.0, view())
    m.take_commands()
    return m


def setpoints(m):
    return [fields for kind, fields in m.take_commands() if kind == "setpoint"]


def test_starts_in_the_air_armed_in_hold_with_home_on_the_ground_below(machine):
    assert machine.armed and not machine.landed and machine.mode == px4.HOLD
    np.testing.assert_allclose(machine.home_W, [0.0, 0.0, 0.2])
    assert machine.landed_state == px4.IN_AIR
    assert px4.custom_mode(px4.HOLD) == (4 << 16) | (3 << 24)


def test_offboard_is_refused_until_setpoints_arrive_and_falls_back_to_hold(machine):
    assert machine.set_mode(1.0, px4.OFFBOARD) == px4.DENIED
    machine.offboard_setpoint(1.0, {"velocity_W": np.array([0.0, 1.0, 0.0])})
    assert machine.set_mode(1.1, px4.OFFBOARD) == px4.ACCEPTED
    sent = setpoints(machine)
    assert sent[-1]["timeout"] == pytest.approx(1.0)  # COM_OF_LOSS_T
    np.testing.assert_allclose(sent[-1]["velocity_W"], [0.0, 1.0, 0.0])
    machine.update(1.9, view())
    assert machine.mode == px4.OFFBOARD
    machine.update(2.05, view())  # 1.05 s after the last setpoint
    assert machine.mode == px4.HOLD
    assert ("hold", {}) in machine.take_commands() or machine.events[-1].reason.startswith("failsafe")


def test_position_mode_needs_sticks_and_maps_them_in_the_heading_frame(machine):
    assert machine.set_mode(0.0, px4.POSITION) == px4.DENIED
    machine.manual_control(0.1, 0.0, 0.0, 0.0, 0.0)
    assert machine.set_mode(0.1, px4.POSITION) == px4.ACCEPTED
    machine.update(0.1, view(yaw=math.pi / 2))  # facing north
    machine.take_commands()
    machine.manual_control(0.2, 1.0, 0.5, 0.0, 1.0)  # full forward, half right, full yaw right
    sent = setpoints(machine)[-1]
    speed = machine.params["MPC_VEL_MANUAL"]
    np.testing.assert_allclose(sent["velocity_W"], [0.5 * speed, speed, 0.0], atol=1e-12)  # north = +y, right = east
    assert sent["yaw_rate"] == pytest.approx(-math.radians(machine.params["MPC_MAN_Y_MAX"]))
    machine.update(0.69, view())
    assert machine.mode == px4.POSITION
    machine.update(0.71, view())  # COM_RC_LOSS_T 0.5 s after the last sticks
    assert machine.mode == px4.HOLD and "COM_RC_LOSS_T" in machine.events[-1].reason


def test_takeoff_with_nan_altitude_uses_mis_takeoff_alt_then_holds_there(machine):
    assert machine.takeoff(0.0, math.nan) == px4.ACCEPTED
    assert machine.mode == px4.TAKEOFF and machine.landed_state == px4.TAKING_OFF
    goal_z = 0.2 + machine.params["MIS_TAKEOFF_ALT"]
    targets = [s["position_W"][2] for s in setpoints(machine)]
    assert targets[-1] == pytest.approx(1.5)  # a ramp from where it is, at MPC_TKO_SPEED
    machine.update(0.5, view())
    assert setpoints(machine)[-1]["position_W"][2] == pytest.approx(1.5 + 0.5 * machine.params["MPC_TKO_SPEED"])
    machine.update(3.0, view(p_W=(0.0, 0.0, goal_z - 0.05)))
    assert machine.mode == px4.HOLD
    assert setpoints(machine)[-1]["position_W"][2] == pytest.approx(goal_z)


def test_land_detects_the_ground_then_disarms_after_com_disarm_land(machine):
    assert machine.arm(0.0, False) == px4.DENIED  # not in the air
    assert machine.land(0.0) == px4.ACCEPTED
    machine.update(1.0, view(p_W=(0.0, 0.0, 0.25)))
    assert not machine.landed and machine.landed_state == px4.LANDING
    machine.update(1.6, view(p_W=(0.0, 0.0, 0.25)))
    assert machine.landed and machine.armed
    machine.update(1.6 + machine.params["COM_DISARM_LAND"] + 0.01, view(p_W=(0.0, 0.0, 0.25)))
    assert not machine.armed
    assert machine.arm(4.0, True) == px4.ACCEPTED  # pre-arm checks pass: level, fresh state


def test_rtl_climbs_flies_home_and_lands(machine):
    machine.update(0.0, view(p_W=(4.0, 3.0, 1.5)))
    machine.take_commands()
    assert machine.rtl(0.0) == px4.ACCEPTED
    climb = machine.home_W[2] + machine.params["RTL_RETURN_ALT"]
    p_W, path, t = np.array([4.0, 3.0, 1.5]), [], 0.0
    while t < 30.0 and not machine.landed:  # a vehicle that tracks every target exactly
        t += 0.02
        machine.update(t, view(p_W=p_W))
        for fields in setpoints(machine):
            p_W = np.array(fields["position_W"])
            path.append(p_W)
    path = np.array(path)
    assert machine.landed and machine.mode == px4.RTL
    assert path[:, 2].max() == pytest.approx(climb)
    np.testing.assert_allclose(path[-1], machine.home_W, atol=1e-9)
    at_altitude = path[np.isclose(path[:, 2], climb)]
    assert at_altitude[0][:2] == pytest.approx([4.0, 3.0]) and at_altitude[-1][:2] == pytest.approx([0.0, 0.0])


def test_set_actuator_maps_minus_one_one_over_the_joint_ranges(machine):
    assert machine.set_arm_target(0.0, [1.0, -0.5, math.nan]) == px4.ACCEPTED
    np.testing.assert_allclose(machine.arm_target, [1.5, -1.0])
    assert machine.set_arm_target(0.0, [math.nan, 0.0]) == px4.ACCEPTED  # NaN: unchanged
    np.testing.assert_allclose(machine.arm_target, [1.5, 0.0])
    assert machine.set_arm_target(0.0, [1.5, 0.0]) == px4.DENIED
    commands = machine.take_commands()
    assert ("takeover", {}) in commands


def test_another_operator_means_hold_and_silence(machine):
    machine.takeoff(0.0, 2.0)
    machine.take_commands()
    machine.update(1.0, view(t=1.0, operator="ws:1"))
    assert machine.mode == px4.HOLD and "ws:1 took control" in machine.events[-1].reason
    machine.update(2.0, view(t=2.0, operator="ws:1"))
    assert setpoints(machine) == []


def test_parameters_validate():
    params = px4.Parameters()
    assert params.set("COM_OF_LOSS_T", 2.0) and params["COM_OF_LOSS_T"] == 2.0
    assert not params.set("COM_OF_LOSS_T", math.nan) and not params.set("COM_OF_LOSS_T", 1e6)
    assert not params.set("NOT_A_PARAM", 1.0)
    assert params["COM_OF_LOSS_T"] == 2.0


def test_position_targets_in_each_mavlink_frame():
    """SET_POSITION_TARGET_LOCAL_NED's frames, converted to ENU setpoint fields."""
    from pymavlink.dialects.v20 import common as mavlink2

    from aerialmanip.live import mavlink_receiver as receiver

    facing_north = view(p_W=(1.0, 2.0, 3.0), yaw=math.pi / 2)  # body x = north, body y (right) = east

    def target(frame, mask, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, yaw=0.0, yaw_rate=0.0):
        msg = mavlink2.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, yaw_rate)
        return receiver.target_fields(msg, facing_north, not mask & 7, not mask & 56)

    position_only = 8 | 16 | 32 | 448 | 2048  # ignore velocity, acceleration, yaw rate
    velocity_only = 7 | 448 | 2048
    local = target(1, position_only, x=5.0, y=6.0, z=-7.0, yaw=0.0)  # NED (north 5, east 6, up 7), facing north
    np.testing.assert_allclose(local["position_W"], [6.0, 5.0, 7.0])
    assert local["yaw"] == pytest.approx(math.pi / 2)
    offset = target(7, position_only, x=1.0, z=-1.0)  # 1 m north and 1 m up of the vehicle
    np.testing.assert_allclose(offset["position_W"], [1.0, 3.0, 4.0])
    body_velocity = target(8, velocity_only, vx=1.0, vy=0.5)  # forward (north) 1, right (east) 0.5
    np.testing.assert_allclose(body_velocity["velocity_W"], [0.5, 1.0, 0.0], atol=1e-12)
    body_offset = target(9, position_only, x=1.0, y=1.0)  # 1 m ahead (north), 1 m right (east)
    np.testing.assert_allclose(body_offset["position_W"], [2.0, 3.0, 3.0], atol=1e-12)
    turn = target(1, 7 | 56 | 448 | 1024, yaw_rate=0.3)  # yaw rate only: clockwise seen from above
    np.testing.assert_allclose(turn["velocity_W"], 0.0)
    assert turn["yaw_rate"] == pytest.approx(-0.3)


def test_a_refused_mode_change_does_not_take_control(machine):
    machine.update(1.0, view(t=1.0, operator="ws:1"))
    machine.take_commands()
    assert machine.set_mode(1.0, px4.OFFBOARD) == px4.DENIED
    assert machine.take_commands() == []
    assert machine.set_mode(1.0, px4.HOLD) == px4.ACCEPTED
    assert machine.take_commands()[0] == ("takeover", {})


def test_after_a_failsafe_set_actuator_holds_and_keeps_re_sending_the_arm_target(machine):
    machine.offboard_setpoint(0.0, {"velocity_W": np.zeros(3)})
    assert machine.set_mode(0.0, px4.OFFBOARD) == px4.ACCEPTED
    machine.update(1.5, view(t=1.5))  # COM_OF_LOSS_T passed: the session's failsafe hold
    assert ("hold", {}) in machine.take_commands()
    assert machine.set_arm_target(1.6, [1.0, -1.0]) == px4.ACCEPTED
    machine.take_commands()
    for t in np.arange(1.7, 5.0, 0.02):  # long after AUTO_TIMEOUT, the target is still being sent
        machine.update(t, view(p_W=(0.1, 0.0, 1.5), t=t))
    sent = setpoints(machine)
    assert len(sent) >= 3.0 / px4.RESEND_PERIOD * 0.9
    np.testing.assert_allclose(sent[-1]["arm_target"], [UPPER[0], LOWER[1]])
    np.testing.assert_allclose(sent[-1]["position_W"], [0.0, 0.0, 1.5])  # where it was when the failsafe hit
    assert sent[-1]["timeout"] == pytest.approx(px4.AUTO_TIMEOUT)
    assert machine.mode == px4.HOLD


def test_set_mode_hold_in_a_failsafe_hold_holds_where_the_session_holds(machine):
    machine.offboard_setpoint(0.0, {"velocity_W": np.zeros(3)})
    machine.set_mode(0.0, px4.OFFBOARD)
    machine.update(1.5, view(t=1.5))
    machine.take_commands()
    held = view(p_W=(0.3, 0.0, 1.5), t=1.6)
    held.p_ref_W = np.array([0.25, 0.0, 1.5])  # the session's frozen reference
    machine.update(1.6, held)
    assert setpoints(machine) == []  # a failsafe hold: nothing re-sent
    assert machine.set_mode(1.7, px4.HOLD) == px4.ACCEPTED
    machine.update(1.9, held)
    sent = setpoints(machine)
    assert sent and all(np.allclose(s["position_W"], [0.25, 0.0, 1.5]) for s in sent)


def test_takeoff_in_the_air_to_a_lower_altitude_stays_there(machine):
    assert machine.takeoff(0.0, 0.5) == px4.ACCEPTED  # 0.5 m above home, the vehicle is at 1.3 m above it
    assert "already higher" in machine.events[-2].reason and machine.events[-1].reason == "takeoff done"
    machine.update(0.5, view())
    targets = [s["position_W"][2] for s in setpoints(machine)]
    assert targets and min(targets) == pytest.approx(1.5)
    assert machine.mode == px4.HOLD


def test_go_to_turns_to_the_yaw_given(machine):
    assert machine.go_to(0.0, np.array([1.0, 2.0, 1.5]), yaw=-2.0) == px4.ACCEPTED
    assert setpoints(machine)[-1]["yaw"] == pytest.approx(-2.0)
    machine.update(0.2, view())
    assert setpoints(machine)[-1]["yaw"] == pytest.approx(-2.0)
