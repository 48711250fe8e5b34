"""The vehicle as PX4 SITL presents it, with real clients on loopback against a live
session: the battery (MAVSDK's telemetry.battery() drains), speeds (MAVSDK's
set_current_speed and MPC_XY_VEL_MAX), guided commands, offboard targets, the telemetry
added for QGroundControl and MAVSDK users, SETUP_SIGNING (pymavlink).

One live session (its own process) is shared by the tests of this file; its endpoint sends
to a pymavlink ground station and to a MAVSDK program.  Waits are judged on the session's
simulated time; wall-clock limits are only hang guards.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from aerialmanip.live import px4  # noqa: E402
from aerialmanip.live.mavlink import PX4_SITL_ORIGIN, MavlinkFrontEnd  # noqa: E402
from aerialmanip.live.session import LiveSession  # noqa: E402

from .test_mavlink import GroundStation, free_udp_port, wait_sim, wait_until  # noqa: E402

HANG = 120.0  # s of wall clock: a hang guard only
INT32_MAX = 2**31 - 1


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    """(front end, ground station, MAVSDK's port) of one hovering session."""
    gcs_port, sdk_port = free_udp_port(), free_udp_port()
    session = LiveSession(record=tmp_path_factory.mktemp("vehicle") / "rec", quiet=True)
    front = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{gcs_port}", f"udpout:127.0.0.1:{sdk_port}"])
    session.start()
    front.start()
    gcs = GroundStation(gcs_port, wait=HANG)
    assert wait_until(lambda: front.link.state() is not None and front.endpoint.machine.view is not None, timeout=HANG)
    yield front, gcs, sdk_port
    gcs.close()
    front.stop()
    session.stop()


def holding(front, gcs) -> None:
    """In the air, in MAVLink's own Hold where it is."""
    machine = front.endpoint.machine
    if machine.landed:
        gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)
        wait_sim(front.link, lambda: machine.mode == px4.HOLD, 5.0, "takeoff done")
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_AUTO, px4.SUB_LOITER).result == px4.ACCEPTED
    wait_sim(front.link, lambda: np.linalg.norm(front.link.state()["v_W"]) < 0.05, 3.0, "at rest in Hold")


def set_param(gcs, name: str, value: float, integer: bool = False) -> None:
    """PARAM_SET and its PARAM_VALUE echo; an INT32 travels byte-wise (PX4's encoding)."""
    import struct
    wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if integer else value
    kind = mavlink2.MAV_PARAM_TYPE_INT32 if integer else mavlink2.MAV_PARAM_TYPE_REAL32
    gcs.drain()
    gcs.conn.mav.param_set_send(1, 1, name.encode(), wire, kind)
    echo = gcs.conn.recv_match(type="PARAM_VALUE", condition=f"PARAM_VALUE.param_id=='{name}'", blocking=True, timeout=5.0)
    got = None if echo is None else struct.unpack("<i", struct.pack("<f", echo.param_value))[0] if integer else echo.param_value
    assert got == pytest.approx(value), f"no PARAM_VALUE echo of {name}={value} (got {got})"


def relative(gcs, command: int, params=(0.0, 0.0, 0.0, math.nan), x: int = INT32_MAX, y: int = INT32_MAX, z: float = math.nan):
    """COMMAND_INT in GLOBAL_RELATIVE_ALT_INT: its COMMAND_ACK."""
    gcs.drain()
    gcs.conn.mav.command_int_send(1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 0, *params, x, y, z)
    ack = gcs.conn.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={command}", blocking=True, timeout=5.0)
    assert ack is not None, f"no COMMAND_ACK for {command}"
    return ack


def e7(p_W) -> tuple[int, int]:
    import pymap3d
    lat, lon, _ = pymap3d.enu2geodetic(p_W[0], p_W[1], 0.0, *PX4_SITL_ORIGIN)
    return int(round(lat * 1e7)), int(round(lon * 1e7))


MAVSDK_BATTERY_AND_SPEED = """
import asyncio, json, sys, time
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

async def main(url, lat, lon, alt):
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(url)
    system = await sdk.first_autopilot(timeout_s=10)
    telemetry, action, param = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
    await param.set_param_float("SIM_BAT_MIN_PCT", 0.0)
    await param.set_param_float("BAT1_CAPACITY", 200.0)  # mAh: a small pack, to see it drain
    battery = []
    async for b in telemetry.subscribe_battery():  # (from SYS_STATUS too: those carry no current)
        if b.current_battery_a == b.current_battery_a:  # from BATTERY_STATUS (1 Hz)
            battery.append([b.remaining_percent, b.voltage_v, b.current_battery_a, b.capacity_consumed_ah])
        if len(battery) == 4:
            break
    await param.set_param_float("BAT1_CAPACITY", 5000.0)
    await param.set_param_float("MPC_XY_VEL_MAX", 0.4)  # the horizontal speed limit
    await action.set_current_speed(2.0)  # DO_CHANGE_SPEED: asks for more than the limit
    await action.goto_location(lat, lon, alt, float("nan"))
    speeds, deadline = [], time.monotonic() + 60
    while time.monotonic() < deadline:
        v = await telemetry.velocity_ned()
        speeds.append((v.north_m_s ** 2 + v.east_m_s ** 2) ** 0.5)
        if len(speeds) > 20 and speeds[-1] < 0.02:
            break
        await asyncio.sleep(0.05)
    print(json.dumps({"battery": battery, "speeds": speeds, "max_speed": await param.get_param_float("MPC_XY_VEL_MAX")}),
          flush=True)

asyncio.run(main(sys.argv[1], *map(float, sys.argv[2:])))
"""


def test_mavsdk_battery_drains_and_the_speed_limit_holds(vehicle):
    pytest.importorskip("mavsdk")
    import pymap3d
    front, gcs, sdk_port = vehicle
    machine = front.endpoint.machine
    holding(front, gcs)
    p = np.array(front.link.state()["p_WB"])
    goal_W = p + np.array([1.2, 0.0, 0.0])
    lat, lon, alt = pymap3d.enu2geodetic(*goal_W, *PX4_SITL_ORIGIN)
    done = subprocess.run([sys.executable, "-c", MAVSDK_BATTERY_AND_SPEED, f"udpin://127.0.0.1:{sdk_port}", str(lat), str(lon),
                           str(alt)], capture_output=True, text=True, timeout=HANG)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    print("MAVSDK battery [remaining %, V, A, Ah consumed]:", out["battery"], "max horizontal speed", max(out["speeds"]))
    remaining = [b[0] for b in out["battery"]]
    assert all(a > b for a, b in zip(remaining, remaining[1:])), remaining  # drains
    assert all(a >= b for a, b in zip([b[1] for b in out["battery"]], [b[1] for b in out["battery"]][1:]))  # the voltage follows
    cells = machine.params["BAT1_N_CELLS"]
    for percent, volts, amps, consumed in out["battery"]:
        assert cells * machine.params["BAT1_V_EMPTY"] - 1.0 < volts <= cells * machine.params["BAT1_V_CHARGED"], volts
        assert 10.0 < amps < 60.0, amps  # the rotors' power at hover over the pack's voltage
        # the charge counted (BATTERY_STATUS carries whole mAh and whole percents)
        assert percent == pytest.approx(100.0 * (1.0 - consumed * 1000.0 / 200.0), abs=100.0 / 200.0 + 0.5)
    # the goto flew within MPC_XY_VEL_MAX though DO_CHANGE_SPEED asked for 2 m/s, and arrived
    assert out["max_speed"] == pytest.approx(0.4)
    assert max(out["speeds"]) <= 0.4 + 0.08, max(out["speeds"])
    np.testing.assert_allclose(front.link.state()["p_WB"], goal_W, atol=0.1)
    assert any(e.reason == "speed 2 m/s" for e in machine.events)
    set_param(gcs, "MPC_XY_VEL_MAX", 12.0)


def test_battery_low_and_critical_land_with_com_low_bat_act_2(vehicle):
    front, gcs, _ = vehicle
    machine = front.endpoint.machine
    holding(front, gcs)
    set_param(gcs, "COM_LOW_BAT_ACT", 2, integer=True)  # land at the critical level
    set_param(gcs, "SIM_BAT_MIN_PCT", 0.0)
    consumed = machine.battery.consumed_mah
    start = len(machine.events)
    set_param(gcs, "BAT1_CAPACITY", consumed / 0.84)  # 16 % left: crosses 15 % (low), then 7 % (critical)
    try:
        wait_sim(front.link, lambda: machine.mode == px4.LAND, 4.0, "Land at the critical battery level")
        reasons = [e.reason for e in machine.events[start:] if e.reason.startswith("battery")]
        assert reasons[0].startswith("battery low") and reasons[1].startswith("battery critical"), reasons
        assert reasons[1].endswith("land")
        status = gcs.latest("STATUSTEXT")  # (the failsafe's texts were sent: the last one is of the battery or the land)
        assert status is not None
        status = gcs.latest("BATTERY_STATUS")
        assert status.charge_state in (mavlink2.MAV_BATTERY_CHARGE_STATE_CRITICAL, mavlink2.MAV_BATTERY_CHARGE_STATE_EMERGENCY)
        sys_status = gcs.latest("SYS_STATUS")
        assert sys_status.battery_remaining <= 7 and not sys_status.onboard_control_sensors_health & 0x2000000
    finally:
        set_param(gcs, "BAT1_CAPACITY", 5000.0)
        set_param(gcs, "COM_LOW_BAT_ACT", 0, integer=True)
    holding(front, gcs)


def test_guided_commands_change_speed_set_home_yaw_loiter_pause_continue_orbit(vehicle):
    front, gcs, _ = vehicle
    machine, link = front.endpoint.machine, front.link
    holding(front, gcs)
    # DO_SET_HOME here: HOME_POSITION follows, relative altitude is now 0
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_HOME, 1).result == px4.ACCEPTED
    home = gcs.conn.recv_match(type="HOME_POSITION", blocking=True, timeout=5.0)
    assert home is not None and home.z == pytest.approx(-link.state()["p_WB"][2], abs=0.05)  # NED z of the vehicle
    assert gcs.latest("GLOBAL_POSITION_INT").relative_alt == pytest.approx(0, abs=60)
    # CONDITION_YAW 90 deg clockwise at 45 deg/s: 2 s of simulated time
    yaw0 = machine.view.yaw
    assert gcs.command(mavlink2.MAV_CMD_CONDITION_YAW, 90.0, 45.0, 1.0, 1.0).result == px4.ACCEPTED
    state = wait_sim(link, lambda: abs(math.remainder(machine.view.yaw - (yaw0 - math.pi / 2), 2 * math.pi)) < 0.03, 2.0 + 1.5,
                     "the turn of 90 deg")
    # NAV_LOITER_UNLIM 1 m east at 1.5 m/s (DO_CHANGE_SPEED), paused half-way, continued
    assert gcs.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 1, 1.5, -1).result == px4.ACCEPTED
    p0 = np.array(state["p_WB"])
    goal = p0 + np.array([1.5, 0.0, 0.0])
    assert relative(gcs, mavlink2.MAV_CMD_NAV_LOITER_UNLIM, x=e7(goal)[0], y=e7(goal)[1], z=0.0).result == px4.ACCEPTED
    wait_sim(link, lambda: link.state()["p_WB"][0] > p0[0] + 0.5, 2.0, "half-way")
    assert gcs.command(mavlink2.MAV_CMD_DO_PAUSE_CONTINUE, 0).result == px4.ACCEPTED
    paused = wait_sim(link, lambda: np.linalg.norm(link.state()["v_W"]) < 0.1, 3.0, "stopped by the pause")
    assert paused["p_WB"][0] < goal[0] - 0.2
    assert gcs.command(mavlink2.MAV_CMD_DO_PAUSE_CONTINUE, 1).result == px4.ACCEPTED
    wait_sim(link, lambda: np.linalg.norm(np.subtract(link.state()["p_WB"], goal)) < 0.1, 3.0, "the loiter point")
    assert gcs.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 1, -2, -1).result == px4.ACCEPTED  # back to MPC_XY_CRUISE
    # DO_ORBIT: radius 1 m (clockwise) around a centre 1 m north, 0.5 m/s, facing the centre
    centre = np.array(link.state()["p_WB"]) + np.array([0.0, 1.0, 0.0])
    lat, lon = e7(centre)
    ack = relative(gcs, mavlink2.MAV_CMD_DO_ORBIT, params=(1.0, 0.5, 0.0, 0.0), x=lat, y=lon, z=math.nan)
    assert ack.result == px4.ACCEPTED and machine.mode == px4.ORBIT
    heartbeat = gcs.latest("HEARTBEAT")
    assert heartbeat.custom_mode == px4.custom_mode(px4.ORBIT)
    t0 = link.state()["t"]
    distances = []
    while link.state()["t"] < t0 + 3.0:
        distances.append(float(np.linalg.norm(np.subtract(link.state()["p_WB"][:2], centre[:2]))))
        time.sleep(0.05)
    assert np.median(distances[len(distances) // 2:]) == pytest.approx(1.0, abs=0.1), distances
    holding(front, gcs)


def test_offboard_global_int_and_velocity_xy_with_position_z(vehicle):
    front, gcs, _ = vehicle
    machine, link = front.endpoint.machine, front.link
    holding(front, gcs)
    p0 = np.array(link.state()["p_WB"])
    stop = {"now": False}
    import threading

    def stream(send, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not stop["now"]:
            send()
            time.sleep(0.05)

    # SET_POSITION_TARGET_GLOBAL_INT: 1 m north of here, 0.3 m higher (relative frame)
    goal = p0 + np.array([0.0, 1.0, 0.3])
    lat, lon = e7(goal)
    home_z = machine.home_W[2]
    global_mask = 0b0000_1101_1111_1000  # position only (velocity, acceleration, yaw, yaw rate ignored)

    def send_global():
        gcs.conn.mav.set_position_target_global_int_send(0, 1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, global_mask,
                                                         lat, lon, float(goal[2] - home_z), 0, 0, 0, 0, 0, 0, 0, 0)

    for _ in range(5):
        send_global()
        time.sleep(0.05)
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0).result == px4.ACCEPTED
    sender = threading.Thread(target=stream, args=(send_global, HANG), daemon=True)
    sender.start()
    try:
        wait_sim(link, lambda: np.linalg.norm(np.subtract(link.state()["p_WB"], goal)) < 0.1, 4.0, "the global target")
    finally:
        stop["now"] = True
        sender.join()
    # velocity x, y (0.5 m/s east) with position z (0.4 m lower): PX4 flies the mix
    stop["now"] = False
    z_goal = goal[2] - 0.4
    mixed_mask = 1 | 2 | 32 | 448 | 1024 | 2048  # ignore x, y, vz, accelerations, yaw, yaw rate

    def send_mixed():
        gcs.conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, mixed_mask, 0, 0, -z_goal, 0.0, 0.5, 0.0, 0, 0, 0, 0, 0)

    sender = threading.Thread(target=stream, args=(send_mixed, HANG), daemon=True)
    sender.start()
    try:
        x0 = link.state()["p_WB"][0]
        t0 = link.state()["t"]
        state = wait_sim(link, lambda: link.state()["t"] > t0 + 3.0, 4.0, "3 s of the mixed target")
        assert state["p_WB"][2] == pytest.approx(z_goal, abs=0.1)
        assert state["v_W"][0] == pytest.approx(0.5, abs=0.1) and (state["p_WB"][0] - x0) > 1.0
    finally:
        stop["now"] = True
        sender.join()
    # a per-axis mix PX4 refuses (x without y) is dropped and counted
    before = front.endpoint.dropped["absurd_type_mask"]
    gcs.conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2 | 32 | 448 | 1024 | 2048, 1, 0, -1, 0, 0.5, 0, 0, 0, 0, 0, 0)
    assert wait_until(lambda: front.endpoint.dropped["absurd_type_mask"] > before, timeout=5.0)
    holding(front, gcs)


NEW_STREAMS = {"ALTITUDE": 1.0, "SYSTEM_TIME": 1.0, "POSITION_TARGET_LOCAL_NED": 1.5, "SERVO_OUTPUT_RAW": 1.0,
               "ODOMETRY": 0.0, "ACTUATOR_OUTPUT_STATUS": 0.0}


def test_new_telemetry_get_and_set_message_interval_and_request_message(vehicle):
    front, gcs, _ = vehicle
    machine, link = front.endpoint.machine, front.link
    ids = {name: getattr(mavlink2, f"MAVLINK_MSG_ID_{name}") for name in NEW_STREAMS}
    for name, hz in NEW_STREAMS.items():  # GET_MESSAGE_INTERVAL says the defaults (PX4's GCS link; -1: not streamed)
        assert gcs.command(mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL, ids[name]).result == px4.ACCEPTED
        interval = gcs.conn.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=5.0)
        assert interval is not None and interval.message_id == ids[name]
        assert interval.interval_us == (-1 if hz == 0 else round(1e6 / hz)), (name, interval.interval_us)
    for name in ("ODOMETRY", "ACTUATOR_OUTPUT_STATUS"):  # REQUEST_MESSAGE: one now
        assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, ids[name]).result == px4.ACCEPTED
        assert gcs.conn.recv_match(type=name, blocking=True, timeout=5.0) is not None, name
    assert gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, ids["ODOMETRY"], 100_000).result == px4.ACCEPTED  # 10 Hz
    assert gcs.command(mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL, ids["ODOMETRY"]).result == px4.ACCEPTED
    assert gcs.conn.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=5.0).interval_us == 100_000
    state = link.state()
    odometry = gcs.latest("ODOMETRY")
    assert (odometry.frame_id, odometry.child_frame_id) == (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD)
    np.testing.assert_allclose([odometry.x, odometry.y, odometry.z], [state["p_WB"][1], state["p_WB"][0], -state["p_WB"][2]],
                               atol=0.05)
    assert gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, ids["ODOMETRY"], 0).result == px4.ACCEPTED  # back: off
    altitude = gcs.latest("ALTITUDE")
    assert altitude.altitude_amsl == pytest.approx(PX4_SITL_ORIGIN[2] + state["p_WB"][2], abs=0.05)
    assert altitude.altitude_terrain == pytest.approx(machine.height(), abs=0.05)
    system_time = gcs.latest("SYSTEM_TIME")
    assert abs(system_time.time_unix_usec * 1e-6 - time.time()) < 5.0 and system_time.time_boot_ms > 0
    target = gcs.latest("POSITION_TARGET_LOCAL_NED")
    ref = link.state()["p_ref_W"]
    np.testing.assert_allclose([target.x, target.y, target.z], [ref[1], ref[0], -ref[2]], atol=0.05)
    servo = gcs.latest("SERVO_OUTPUT_RAW")
    rotors = [servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw]
    assert all(1100 < pwm < 1900 for pwm in rotors), rotors  # hovering: between idle and full
    q = link.state()["q_arm"]
    lower, upper = machine.q_arm_lower, machine.q_arm_upper
    for pwm, q_i, lo, hi in zip((servo.servo5_raw, servo.servo6_raw), q, lower, upper):
        assert pwm == pytest.approx(1500 + 500 * (2 * (q_i - lo) / (hi - lo) - 1), abs=15)


def test_setup_signing_from_the_ground_station_then_off_again(vehicle):
    front, gcs, _ = vehicle
    key = bytes(range(100, 132))
    gcs.conn.mav.setup_signing_send(1, 1, list(key), 0)
    assert wait_until(lambda: front.endpoint.key == key, timeout=5.0)
    try:
        # unsigned: dropped, no answer
        assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, timeout=0.5, attempts=2,
                           required=False) is None
        gcs.conn.setup_signing(key, sign_outgoing=True)
        assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == px4.ACCEPTED
        assert gcs.latest("HEARTBEAT").get_signed()
    finally:
        gcs.conn.mav.setup_signing_send(1, 1, [0] * 32, 0)  # signed with the key: all zeros turns signing off
        assert wait_until(lambda: front.endpoint.key is None, timeout=5.0)
        gcs.conn.disable_signing()
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == px4.ACCEPTED


def test_on_sensors_highres_imu_and_estimator_status_come_from_the_imu_and_the_filter(tmp_path):
    """A session flying on sensors (motion capture and the ICM-42688-P IMU, the ESKF): HIGHRES_IMU is
    the IMU's last sample, ESTIMATOR_STATUS the filter's accuracy; in empty space (the module's
    session, on the truth) neither is sent."""
    from aerialmanip.live.session import hover_scenario
    from aerialmanip.sensing import preset

    port = free_udp_port()
    session = LiveSession(hover_scenario().replace(sensing=preset("mocap", seed=3)), record=tmp_path / "rec", quiet=True)
    front = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{port}"])
    session.start()
    front.start()
    gcs = GroundStation(port, wait=HANG)
    try:
        assert wait_until(lambda: front.endpoint.machine.view is not None and front.link.state().get("sensing"), timeout=HANG)
        assert gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU, 50_000).result == px4.ACCEPTED
        samples, session_samples = [], []
        gcs.drain()
        while len(samples) < 20:  # 1 s at 20 Hz (a hang guard: 5 s each)
            imu = gcs.conn.recv_match(type="HIGHRES_IMU", blocking=True, timeout=5.0)
            assert imu is not None, "no HIGHRES_IMU at 20 Hz"
            samples.append([imu.xacc, imu.yacc, imu.zacc, imu.xgyro, imu.ygyro, imu.zgyro])
            sensing = front.link.state()["sensing"]  # the session's own last sample, FLU -> FRD (y, z negated)
            session_samples.append([sensing["accel_B"][0], -sensing["accel_B"][1], -sensing["accel_B"][2],
                                    sensing["gyro_B"][0], -sensing["gyro_B"][1], -sensing["gyro_B"][2]])
        assert imu.fields_updated == 0b111111 and abs(imu.time_usec * 1e-6 - sensing["t"]) < 1.0
        # the IMU's samples, in FRD: hovering, the specific force about g up the body (FRD z: -g, within the
        # IMU's bias and the arm's reaction), as the session's samples of the same second say
        mean, session_mean = np.mean(samples, axis=0), np.mean(session_samples, axis=0)
        np.testing.assert_allclose(mean, session_mean, atol=0.1)
        assert mean[2] == pytest.approx(-9.81, abs=0.6) and np.all(np.abs(mean[3:]) < 0.05), mean
        assert np.std(np.array(samples)[:, 2]) > 0.0  # samples, not one value re-sent
        status = gcs.latest("ESTIMATOR_STATUS", timeout=10.0)  # 0.5 Hz
        sensing = front.link.state()["sensing"]
        assert status.flags & 63 == 63
        assert status.pos_horiz_accuracy == pytest.approx(math.hypot(*sensing["p_std_W"][:2]), rel=0.5)
        assert 0.0 < status.pos_vert_accuracy < 0.05  # m: motion capture
    finally:
        gcs.close()
        front.stop()
        session.stop()


def test_on_the_truth_no_imu_or_estimator_is_reported(vehicle):
    front, gcs, _ = vehicle
    assert "sensing" not in front.link.state()
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU).result == px4.FAILED
    assert gcs.conn.recv_match(type=["HIGHRES_IMU", "ESTIMATOR_STATUS"], blocking=True, timeout=2.5) is None
