"""Guided flight over MAVLink as PX4 defines it, with a real pymavlink ground station on
loopback: component addressing, COMMAND_INT frames, MANUAL_CONTROL's target, DO_REPOSITION's
yaw, NAV_TAKEOFF in the air, the arm after a failsafe, HEARTBEAT's base_mode, MAVLink 1.

One live session (its own process) is shared by the tests of this file; each test brings
the vehicle to what it needs first (in the air, holding, MAVLink in control).  Waits are
judged on the session's simulated time; wall-clock limits are only hang guards.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

import aerialmanip  # noqa: E402
from aerialmanip.live import px4  # noqa: E402
from aerialmanip.live.commands import JOINT_LIMIT_MARGIN  # noqa: E402
from aerialmanip.live.mavlink import PX4_SITL_ORIGIN, MavlinkFrontEnd  # noqa: E402
from aerialmanip.live.session import LiveSession  # noqa: E402

from .test_mavlink import GroundStation, free_udp_port, wait_until  # noqa: E402

INT32_MAX = 2**31 - 1
MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME = 9  # common.xml; newer than pymavlink 2.4.50's dialect
HANG = 30.0  # s of wall clock: a hang guard only, never the measure


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    """(front end, ground station) of one session; the station listens where the vehicle sends."""
    port = free_udp_port()
    session = LiveSession(record=tmp_path_factory.mktemp("guided") / "rec", quiet=True)
    front = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{port}"])
    session.start()
    front.start()
    gcs = GroundStation(port)
    assert wait_until(lambda: front.link.state() is not None and front.endpoint.machine.view is not None, timeout=120.0)
    yield front, gcs
    gcs.close()
    front.stop()
    session.stop()


def state(front) -> dict:
    return front.link.state()


def wait_sim(front, seconds: float) -> dict:
    """Let ``seconds`` of simulated time pass; the state then."""
    t0 = state(front)["t"]
    assert wait_until(lambda: state(front)["t"] >= t0 + seconds, timeout=HANG + 10 * seconds)
    return state(front)


def relative_altitude(front) -> float:
    return state(front)["p_WB"][2] - front.endpoint.machine.ground_z


def holding_in_the_air(front, gcs, height: float = 1.5) -> None:
    """Armed, in the air at ``height`` m or more above home, in Hold, MAVLink in control."""
    machine = front.endpoint.machine
    if machine.landed or not machine.armed:
        assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == px4.ACCEPTED
    if machine.landed or relative_altitude(front) < height - 0.1:
        amsl = PX4_SITL_ORIGIN[2] + machine.ground_z + height
        assert gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, amsl).result == px4.ACCEPTED
        assert wait_until(lambda: machine.mode == px4.HOLD and machine.events[-1].reason == "takeoff done", timeout=HANG)
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_AUTO, px4.SUB_LOITER).result == px4.ACCEPTED
    assert wait_until(lambda: state(front)["operator"] == px4.CLIENT_ID and state(front)["mode"] == "flying", timeout=HANG)


def command_int(gcs, command: int, frame: int, params=(0.0, 0.0, 0.0, 0.0), x: int = 0, y: int = 0, z: float = 0.0,
                component: int = 1):
    """One COMMAND_INT; its COMMAND_ACK (or None)."""
    gcs.drain()
    gcs.conn.mav.command_int_send(1, component, frame, command, 0, 0, *params, x, y, z)
    return gcs.conn.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={command}", blocking=True, timeout=2.0)


def here(gcs):
    """The vehicle's GLOBAL_POSITION_INT now."""
    return gcs.latest("GLOBAL_POSITION_INT")


def base_mode(gcs) -> int:
    return gcs.latest("HEARTBEAT", timeout=3.0).base_mode


class Stream:
    """Send a message at ``hz`` in a thread (as MAVSDK and QGC do), until stopped."""

    def __init__(self, send, hz: float):
        self._send, self._period, self._running = send, 1.0 / hz, True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while self._running:
            self._send()
            time.sleep(self._period)

    def stop(self):
        self._running = False
        self._thread.join(2.0)


# -- component addressing (PX4's mavlink_receiver: evaluate_target_ok) ---------------------------
def test_commands_for_another_component_are_not_executed_and_answered_failed(vehicle):
    front, gcs = vehicle
    machine = front.endpoint.machine
    holding_in_the_air(front, gcs)
    events = len(machine.events)
    # A camera's REQUEST_MESSAGE (AUTOPILOT_VERSION) is not answered on its behalf.
    ack = gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148, component=mavlink2.MAV_COMP_ID_CAMERA, attempts=1)
    assert ack is not None and ack.result == px4.FAILED
    assert gcs.conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=1.0) is None
    # NAV_LAND to component 100 does not land the vehicle.
    ack = gcs.command(mavlink2.MAV_CMD_NAV_LAND, component=100, attempts=1)
    assert ack is not None and ack.result == px4.FAILED
    wait_sim(front, 0.5)
    assert machine.mode == px4.HOLD and len(machine.events) == events
    assert gcs.latest("HEARTBEAT", timeout=3.0).custom_mode == px4.custom_mode(px4.HOLD)
    # PX4: commands need this system exactly; component 0 (all) or 1.  Only the capability
    # and protocol-version requests may be broadcast to system 0.
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148, component=0).result == px4.ACCEPTED
    assert gcs.command(mavlink2.MAV_CMD_NAV_LAND, system=0, component=0, attempts=1).result == px4.FAILED
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, system=0, component=77).result == px4.ACCEPTED
    assert machine.mode == px4.HOLD
    # Other messages: system 0 or 1, component 0 or 1, else ignored.
    before = machine.params["COM_OF_LOSS_T"]
    gcs.conn.mav.param_set_send(1, 100, b"COM_OF_LOSS_T", before + 1.0, mavlink2.MAV_PARAM_TYPE_REAL32)
    assert gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0) is None
    assert machine.params["COM_OF_LOSS_T"] == before
    for _ in range(10):  # a setpoint stream for another component does not make Offboard possible
        gcs.conn.mav.set_position_target_local_ned_send(0, 1, 100, mavlink2.MAV_FRAME_LOCAL_NED, 0b110111000111,
                                                        0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        time.sleep(0.05)
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0).result == px4.DENIED


def test_arming_a_gimbal_does_not_arm_the_vehicle(vehicle):
    front, gcs = vehicle
    machine = front.endpoint.machine
    holding_in_the_air(front, gcs)
    gcs.conn.mav.param_set_send(1, 1, b"COM_DISARM_LAND", 0.3, mavlink2.MAV_PARAM_TYPE_REAL32)
    assert gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3).param_value == pytest.approx(0.3)
    assert gcs.command(mavlink2.MAV_CMD_NAV_LAND).result == px4.ACCEPTED
    assert wait_until(lambda: machine.landed and not machine.armed, timeout=HANG)
    ack = gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1, component=mavlink2.MAV_COMP_ID_GIMBAL, attempts=1)
    assert ack is not None and ack.result == px4.FAILED
    assert not machine.armed
    assert not base_mode(gcs) & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    holding_in_the_air(front, gcs)  # armed and flown by the autopilot's own component


# -- MANUAL_CONTROL's target and Position mode's base_mode ------------------------------------------
def test_manual_control_for_another_system_does_not_move_this_one(vehicle):
    front, gcs = vehicle
    holding_in_the_air(front, gcs)
    # a loaded test machine may pause the stick thread: a generous COM_RC_LOSS_T (wall clock)
    gcs.conn.mav.param_set_send(1, 1, b"COM_RC_LOSS_T", 3.0, mavlink2.MAV_PARAM_TYPE_REAL32)
    assert gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3).param_value == pytest.approx(3.0)

    def centred():  # target 0: every vehicle (PX4 takes 0 and its own id)
        gcs.conn.mav.manual_control_send(0, 0, 0, 500, 0, 0)

    for _ in range(5):
        centred()
        time.sleep(0.04)
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_POSCTL, 0).result == px4.ACCEPTED
    position_base_mode = base_mode(gcs)
    forward_for_system_2 = Stream(lambda: gcs.conn.mav.manual_control_send(2, 1000, 0, 500, 0, 0), hz=25.0)
    sticks = Stream(centred, hz=25.0)
    try:
        start = state(front)
        speeds = []
        t_end = start["t"] + 1.5
        assert wait_until(lambda: speeds.append(np.linalg.norm(state(front)["v_W"][:2])) or state(front)["t"] >= t_end,
                          timeout=HANG, period=0.02)
        end = state(front)
    finally:
        forward_for_system_2.stop()
        sticks.stop()
    assert max(speeds) < 0.05, max(speeds)  # full stick forward (2 m/s) for system 2, not for us
    assert np.linalg.norm(np.subtract(end["p_WB"][:2], start["p_WB"][:2])) < 0.05
    assert front.endpoint.machine.mode == px4.POSITION  # target 0 kept Position mode alive
    assert position_base_mode == 217  # PX4: MANUAL_INPUT | STABILIZE | GUIDED | CUSTOM_MODE, armed
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_AUTO, px4.SUB_LOITER).result == px4.ACCEPTED


# -- COMMAND_INT frames, DO_REPOSITION's yaw, NAV_TAKEOFF in the air --------------------------------
def test_reposition_honours_the_global_frames_of_command_int(vehicle):
    front, gcs = vehicle
    holding_in_the_air(front, gcs)
    machine = front.endpoint.machine
    cases = [  # (frame, relative altitude asked, z sent)
        (mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 3.5, 3.5),
        (mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT, 2.5, 2.5),  # terrain: the flat ground, i.e. relative
        (mavlink2.MAV_FRAME_GLOBAL_INT, 2.0, PX4_SITL_ORIGIN[2] + machine.ground_z + 2.0),  # AMSL
    ]
    for frame, relative, z in cases:
        now = here(gcs)
        ack = command_int(gcs, mavlink2.MAV_CMD_DO_REPOSITION, frame, (-1.0, 0.0, 0.0, math.nan), now.lat, now.lon, z)
        assert ack is not None and ack.result == px4.ACCEPTED, (frame, ack)
        assert wait_until(lambda: abs(relative_altitude(front) - relative) < 0.05, timeout=HANG), (frame, relative_altitude(front))
        arrived = here(gcs)
        assert arrived.relative_alt * 1e-3 == pytest.approx(relative, abs=0.05)
        assert (arrived.lat, arrived.lon) == pytest.approx((now.lat, now.lon), abs=10)  # 1e-7 deg: ~1 cm
    # INT32_MAX latitude and longitude: "unset", the altitude alone changes.
    start = state(front)["p_WB"]
    ack = command_int(gcs, mavlink2.MAV_CMD_DO_REPOSITION, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, (-1.0, 0.0, 0.0, math.nan),
                      INT32_MAX, INT32_MAX, 3.0)
    assert ack is not None and ack.result == px4.ACCEPTED
    assert wait_until(lambda: abs(relative_altitude(front) - 3.0) < 0.05, timeout=HANG)
    np.testing.assert_allclose(state(front)["p_WB"][:2], start[:2], atol=0.05)
    # A local frame is not one DO_REPOSITION takes: refused, nothing moves.
    ack = command_int(gcs, mavlink2.MAV_CMD_DO_REPOSITION, mavlink2.MAV_FRAME_LOCAL_NED, (-1.0, 0.0, 0.0, math.nan), 0, 0, -2.0)
    assert ack is not None and ack.result == MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
    wait_sim(front, 1.0)
    assert relative_altitude(front) == pytest.approx(3.0, abs=0.05)


def test_takeoff_in_the_air_never_descends_and_command_int_is_relative_to_home(vehicle):
    front, gcs = vehicle
    machine = front.endpoint.machine
    holding_in_the_air(front, gcs)
    # A takeoff to a lower altitude in the air: PX4 stays ("Already higher than takeoff altitude").
    high = relative_altitude(front)
    amsl = PX4_SITL_ORIGIN[2] + machine.ground_z + 0.5
    assert gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, amsl).result == px4.ACCEPTED
    lowest = high
    t_end = state(front)["t"] + 2.0
    while state(front)["t"] < t_end:
        lowest = min(lowest, relative_altitude(front))
        time.sleep(0.02)
    assert lowest > high - 0.05, (high, lowest)
    assert machine.mode == px4.HOLD
    # NAV_TAKEOFF in COMMAND_INT, relative to home, 1 m above where it holds: climbs there.
    ack = command_int(gcs, mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, math.nan),
                      INT32_MAX, INT32_MAX, high + 1.0)
    assert ack is not None and ack.result == px4.ACCEPTED
    assert wait_until(lambda: machine.mode == px4.HOLD and machine.events[-1].reason == "takeoff done", timeout=HANG)
    assert relative_altitude(front) == pytest.approx(high + 1.0, abs=0.1)


def test_reposition_turns_to_the_yaw_it_is_given(vehicle):
    front, gcs = vehicle
    holding_in_the_air(front, gcs)
    for heading in (0.0, -0.75 * math.pi):  # north, then south-west (NED yaw, rad, as PX4 reads it)
        now = here(gcs)
        ack = command_int(gcs, mavlink2.MAV_CMD_DO_REPOSITION, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                          (-1.0, 0.0, 0.0, heading), now.lat, now.lon, now.relative_alt * 1e-3)
        assert ack is not None and ack.result == px4.ACCEPTED

        def yaw_error():
            return abs(math.remainder(gcs.latest("ATTITUDE").yaw - heading, 2 * math.pi))

        assert wait_until(lambda: yaw_error() < 0.02, timeout=HANG), yaw_error()
        wait_sim(front, 1.0)  # and it stays there
        assert yaw_error() < 0.02


# -- the arm after a failsafe, and OFFBOARD's base_mode -----------------------------------------------
def test_the_arm_moves_and_stays_after_an_offboard_failsafe(vehicle):
    front, gcs = vehicle
    machine = front.endpoint.machine
    holding_in_the_air(front, gcs)
    robot = aerialmanip.load()
    q_low, q_high = robot.q_arm_lower + JOINT_LIMIT_MARGIN, robot.q_arm_upper - JOINT_LIMIT_MARGIN

    offboard_base_modes = []

    def offboard_then_lost():
        hold_still = 0b110111000111  # velocity (zero) only
        stream = Stream(lambda: gcs.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, hold_still, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), hz=20.0)
        try:
            time.sleep(0.3)
            assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0).result == px4.ACCEPTED
            offboard_base_modes.append(base_mode(gcs))
        finally:
            stream.stop()  # the client vanishes: COM_OF_LOSS_T later, the failsafe hold
        assert wait_until(lambda: machine.mode == px4.HOLD and state(front)["mode"] == "failsafe", timeout=HANG)

    offboard_then_lost()
    # DO_SET_ACTUATOR -1 / +1 after the failsafe: the arm goes all the way and stays.
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_ACTUATOR, 1.0, -1.0, math.nan, math.nan, math.nan, math.nan, 0).result == px4.ACCEPTED
    target = np.array([q_high[0], q_low[1]])

    def arm_error():
        return float(np.max(np.abs(np.subtract(state(front)["q_arm"], target))))

    assert wait_until(lambda: arm_error() < 0.01, timeout=HANG), arm_error()
    wait_sim(front, 3.0)
    assert arm_error() < 0.01
    # ±1 are the extremes the session commands: the reported target is the session's reference.
    np.testing.assert_allclose(state(front)["q_arm_ref"], target, atol=1e-9)
    gcs.drain()
    vectors = {}
    while "ARM_QREF" not in vectors:
        vector = gcs.conn.recv_match(type="DEBUG_VECT", blocking=True, timeout=2.0)
        vectors[vector.name] = [vector.x, vector.y]
    np.testing.assert_allclose(vectors["ARM_QREF"], target, atol=1e-6)  # float32 on the wire

    # Another failsafe, then DO_SET_MODE HOLD: MAVLink holds again (the session flies its setpoints).
    offboard_then_lost()
    p_failsafe = np.array(state(front)["p_WB"])
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_AUTO, px4.SUB_LOITER).result == px4.ACCEPTED
    assert wait_until(lambda: state(front)["mode"] == "flying", timeout=HANG)
    later = wait_sim(front, 2.0)
    assert later["mode"] == "flying" and later["operator"] == px4.CLIENT_ID
    assert np.linalg.norm(np.subtract(later["p_WB"], p_failsafe)) < 0.1
    assert arm_error() < 0.01  # the arm's target survived the second failsafe's hold
    assert offboard_base_modes == [157, 157]  # PX4: AUTO | GUIDED | STABILIZE | CUSTOM_MODE, armed


# -- MAVLink 1 ---------------------------------------------------------------------------------------
def test_mavlink1_input_is_taken_on_an_unsigned_link(vehicle):
    """PX4 parses MAVLink 1 and 2 alike; the vehicle answers in MAVLink 2 (signed links refuse
    MAVLink 1, which cannot carry a signature: tests/test_mavlink.py's signing test)."""
    front, gcs = vehicle
    gcs.drain()
    gcs.conn.mav.command_long_send(1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0, force_mavlink1=True)
    ack = gcs.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=2.0)
    assert ack is not None and ack.result == px4.ACCEPTED
    assert ack.get_msgbuf()[0] == 0xFD  # the answer is MAVLink 2
