"""PX4's guided commands in the flight-mode machine on its own (no I/O): go-to legs at
MPC_XY_CRUISE within MPC_XY_VEL_MAX, DO_CHANGE_SPEED, CONDITION_YAW, DO_ORBIT,
DO_PAUSE_CONTINUE, DO_SET_HOME.  The vehicle is a state built here, put where the
machine's last target was (a perfect tracker), so that what is checked is the targets."""

import math

import numpy as np
import pytest

from aerialmanip.live import px4

from .test_mavlink_px4 import LOWER, UPPER, setpoints, view

DT = 0.02


def machine(**params):
    m = px4.Px4Machine(px4.Parameters(params), LOWER, UPPER, ground_z=0.2)
    m.update(0.0, view())
    m.take_commands()
    return m


def track(m, t0: float, seconds: float):
    """Step the machine from t0 for ``seconds``, the vehicle at each last target; the targets (t, p_W, yaw)."""
    p, yaw = m.view.p_W.copy(), m.view.yaw
    out = []
    for k in range(1, int(round(seconds / DT)) + 1):
        t = t0 + k * DT
        m.update(t, view(p_W=p, yaw=yaw, t=t))
        for fields in setpoints(m):
            if "position_W" in fields:
                p = np.array(fields["position_W"], float)
            if "yaw" in fields:
                yaw = fields["yaw"]
        out.append((t, p.copy(), yaw))
    return out


def test_go_to_flies_at_mpc_xy_cruise_within_mpc_xy_vel_max_and_do_change_speed():
    m = machine()
    assert m.go_to(0.0, np.array([4.0, 0.0, 1.5])) == px4.ACCEPTED
    path = track(m, 0.0, 1.0)
    # 1 m/s for 1 s (the target is re-sent every RESEND_PERIOD: within one period's travel)
    assert path[-1][1][0] == pytest.approx(m.params["MPC_XY_CRUISE"] * 1.0, abs=1.0 * px4.RESEND_PERIOD + 1e-9)
    assert m.change_speed(1.0, 1.0, 2.0) == px4.ACCEPTED  # ground speed 2 m/s: the leg goes on faster
    x1 = m.view.p_W[0]
    path = track(m, 1.0, 0.5)
    assert path[-1][1][0] - x1 == pytest.approx(1.0, abs=2.0 * px4.RESEND_PERIOD + 1e-9)
    assert m.params.set("MPC_XY_VEL_MAX", 0.5)
    assert m.go_to(1.5, np.array([0.0, 0.0, 1.5]), speed=3.0) == px4.ACCEPTED  # DO_REPOSITION's 3 m/s, capped
    x2 = m.view.p_W[0]
    path = track(m, 1.5, 1.0)
    assert x2 - path[-1][1][0] == pytest.approx(0.5, abs=0.5 * px4.RESEND_PERIOD + 1e-9)
    assert m.change_speed(2.0, 7.0, 1.0) == px4.DENIED and m.change_speed(2.0, 1.0, 0.0) == px4.DENIED
    assert m.change_speed(2.0, 1.0, -2.0) == px4.ACCEPTED and m.xy_speed() == 0.5  # back to the default, still capped


@pytest.mark.parametrize("angle, rate, direction, relative, turn_ned_deg", [
    (90.0, 45.0, 0.0, False, 90.0),     # absolute, the shorter way (from north)
    (270.0, 45.0, 0.0, False, -90.0),   # the shorter way is counter-clockwise
    (270.0, 90.0, 1.0, False, 270.0),   # clockwise all the same
    (30.0, 30.0, -1.0, True, -30.0),    # relative, counter-clockwise
])
def test_condition_yaw_turns_at_its_rate_the_way_it_is_told(angle, rate, direction, relative, turn_ned_deg):
    m = machine()
    yaw0 = math.pi / 2  # ENU: north
    m.update(0.0, view(yaw=yaw0))
    m.go_to(0.0, m.view.p_W, yaw=yaw0)
    track(m, 0.0, 0.1)
    assert m.condition_yaw(0.1, angle, rate, direction, relative) == px4.ACCEPTED
    seconds = abs(turn_ned_deg) / rate
    path = track(m, 0.1, seconds / 2)
    # half-way in time: half the turn (NED clockwise = ENU negative), within a re-send period's turn
    assert math.degrees(path[-1][2] - yaw0) == pytest.approx(-turn_ned_deg / 2, abs=rate * (px4.RESEND_PERIOD + DT))
    path = track(m, 0.1 + seconds / 2, seconds / 2 + 0.2)
    assert math.degrees(path[-1][2] - yaw0) == pytest.approx(-turn_ned_deg, abs=1e-6)


def test_condition_yaw_is_for_hold_only():
    m = machine()
    m.offboard_setpoint(0.0, {"velocity_W": np.zeros(3)})
    assert m.set_mode(0.0, px4.OFFBOARD) == px4.ACCEPTED
    assert m.condition_yaw(0.1, 90.0, 30.0, 0.0, False) == px4.DENIED


def test_orbit_circles_clockwise_at_its_speed_facing_the_centre():
    m = machine()
    centre = np.array([2.0, 0.0, 1.5])  # the vehicle is 2 m west of it
    assert m.orbit(0.0, centre, 2.0, 0.5, px4.ORBIT_FACE_CENTER) == px4.ACCEPTED
    assert m.mode == px4.ORBIT and px4.custom_mode(m.mode) == (3 << 16) | (1 << 24)
    path = track(m, 0.0, 2.0 * math.pi)  # a quarter turn (pi m) at 0.5 m/s: 2 pi s
    for t, p, yaw in path:
        assert float(np.linalg.norm(p[:2] - centre[:2])) == pytest.approx(2.0, abs=1e-9)
        to_centre = math.atan2(centre[1] - p[1], centre[0] - p[0])
        assert math.remainder(yaw - to_centre, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    # clockwise from the west side: north after a quarter (within one re-send period's travel)
    np.testing.assert_allclose(path[-1][1][:2], [2.0, 2.0], atol=0.5 * px4.RESEND_PERIOD)
    assert m.orbit(7.0, centre, 0.5, 1.0, 0) == px4.DENIED  # below PX4's 1 m radius


def test_pause_holds_and_continue_resumes_the_go_to():
    m = machine()
    m.go_to(0.0, np.array([4.0, 0.0, 1.5]))
    track(m, 0.0, 1.0)
    assert m.pause(1.0, True) == px4.ACCEPTED and m.mode == px4.HOLD
    held = track(m, 1.0, 1.0)
    assert held[-1][1][0] == pytest.approx(held[0][1][0], abs=1e-9)  # stays
    assert m.pause(2.0, False) == px4.ACCEPTED
    path = track(m, 2.0, 5.0)
    np.testing.assert_allclose(path[-1][1], [4.0, 0.0, 1.5], atol=1e-9)
    assert m.pause(7.0, False) == px4.DENIED  # nothing paused


def test_set_home_here_and_there():
    m = machine()
    assert m.set_home(0.0, None) == px4.ACCEPTED
    np.testing.assert_allclose(m.home_W, [0.0, 0.0, 1.5])
    assert m.set_home(0.0, np.array([1.0, 2.0, 0.2])) == px4.ACCEPTED
    np.testing.assert_allclose(m.home_W, [1.0, 2.0, 0.2])


def test_offboard_velocity_xy_with_position_z_is_flown_as_px4_mixes_them():
    """SET_POSITION_TARGET_LOCAL_NED with vx, vy and z (PX4 accepts the mix): the horizontal
    velocity as given, the vertical one from PX4's position loop (MPC_Z_P) on z."""
    from pymavlink.dialects.v20 import common as mavlink2

    from aerialmanip.live import mavlink_receiver as receiver

    mask = 1 | 2 | 32 | 448 | 1024 | 2048  # ignore x, y, vz, accelerations, yaw, yaw rate
    msg = mavlink2.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, mask, 0.0, 0.0, -2.5, 0.5, -0.2, 0.0, 0, 0, 0, 0, 0)
    m = machine()
    fields = receiver.target_fields(msg, m.view, (False, False, True), (True, True, False))
    assert fields["mixed"]
    m.offboard_setpoint(0.0, fields)
    assert m.set_mode(0.0, px4.OFFBOARD) == px4.ACCEPTED
    sent = setpoints(m)[-1]
    # NED (0.5 north, -0.2 east) = ENU (-0.2, 0.5); up to 2.5 m from 1.5 m: MPC_Z_P x 1 m, within MPC_Z_VEL_MAX_UP
    expected_up = min(m.params["MPC_Z_P"] * 1.0, m.params["MPC_Z_VEL_MAX_UP"])
    np.testing.assert_allclose(sent["velocity_W"], [-0.2, 0.5, expected_up], atol=1e-12)
    assert "position_W" not in sent
    m.update(0.1, view(p_W=(0.0, 0.0, 2.3), t=0.1))  # the loop runs at the tick on the vehicle's height
    np.testing.assert_allclose(setpoints(m)[-1]["velocity_W"][2], m.params["MPC_Z_P"] * 0.2, atol=1e-12)


def test_condition_yaw_turns_during_a_go_to_and_a_pause_in_hold_has_nothing_to_continue():
    m = machine()
    m.go_to(0.0, np.array([3.0, 0.0, 1.5]), yaw=0.0)
    track(m, 0.0, 0.2)
    assert m.condition_yaw(0.2, 90.0, 90.0, 1.0, True) == px4.ACCEPTED  # 90 deg clockwise in 1 s, while flying
    path = track(m, 0.2, 1.2)
    assert path[-1][1][0] > 1.0 and path[-1][2] == pytest.approx(-math.pi / 2, abs=1e-9)  # flew on, and turned
    track(m, 1.4, 3.0)
    assert m.pause(4.4, True) == px4.ACCEPTED and m.pause(4.5, False) == px4.DENIED
