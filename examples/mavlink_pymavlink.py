"""A scripted ground station (pymavlink) for aerialmanip's live vehicle.

Start the vehicle first, for example::

    aerialmanip teleop --headless --mavlink px4

then run ``python examples/mavlink_pymavlink.py`` (default ``udpin:127.0.0.1:14550``, the
ground-station port of PX4 SITL), or give another pymavlink connection string.  It
replays QGroundControl's connect sequence (AUTOPILOT_VERSION, PROTOCOL_VERSION, the
parameter list, a set/get round trip, the mission count), flies 2 s forward with a
joystick (MANUAL_CONTROL) in Position mode, moves the arm with MAV_CMD_DO_SET_ACTUATOR,
and prints what it measured as one JSON line.
"""

import json
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported
from pymavlink import mavutil  # noqa: E402

POSCTL = 3 << 16  # PX4 custom mode: main mode 3 (Position)
MAV_CMD_DO_SET_ACTUATOR = 187


def drain(gcs) -> None:
    """Read and drop what queued up while we were not reading."""
    while gcs.recv_match(blocking=False) is not None:
        pass


def command(gcs, cmd: int, *params: float, timeout_s: float = 2.0, attempts: int = 3) -> int:
    """COMMAND_LONG, re-sent on silence as MAVLink's command protocol says; the COMMAND_ACK result."""
    p = list(params) + [0.0] * (7 - len(params))
    for confirmation in range(attempts):
        drain(gcs)  # a socket left unread overflows (50 Hz streams) and would drop the ACK
        gcs.mav.command_long_send(gcs.target_system, gcs.target_component, cmd, confirmation, *p)
        ack = gcs.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={cmd}", blocking=True, timeout=timeout_s)
        if ack is not None:
            return ack.result
    raise TimeoutError(f"no COMMAND_ACK for command {cmd}")


def connect_like_qgc(gcs) -> dict:
    """The first steps of QGroundControl's InitialConnectStateMachine."""
    out = {}
    # AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE, message id 148)
    gcs.mav.command_long_send(gcs.target_system, gcs.target_component, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                              148, 0, 0, 0, 0, 0, 0)
    ack = version = None
    deadline = time.monotonic() + 3
    while (ack is None or version is None) and time.monotonic() < deadline:
        reply = gcs.recv_match(type=["COMMAND_ACK", "AUTOPILOT_VERSION"], blocking=True, timeout=1)
        if reply is not None and reply.get_type() == "AUTOPILOT_VERSION":
            version = reply
        elif reply is not None and reply.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE:
            ack = reply
    out["request_autopilot_version"] = ack.result
    out["capabilities"] = version.capabilities
    # PROTOCOL_VERSION: not in pymavlink's dialect -> UNSUPPORTED, QGC then assumes MAVLink 1 behaviour
    out["request_protocol_version"] = command(gcs, mavutil.mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)
    # the whole parameter list
    gcs.mav.param_request_list_send(gcs.target_system, gcs.target_component)
    params, count = {}, None
    deadline = time.monotonic() + 5
    while (count is None or len(params) < count) and time.monotonic() < deadline:
        value = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if value is not None:
            params[value.param_id] = value.param_value
            count = value.param_count
    out["param_count"], out["params_received"] = count, len(params)
    out["COM_OF_LOSS_T"] = params.get("COM_OF_LOSS_T")
    # set / get round trip
    gcs.mav.param_set_send(gcs.target_system, gcs.target_component, b"COM_RC_LOSS_T", 0.8, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = gcs.recv_match(type="PARAM_VALUE", condition='PARAM_VALUE.param_id=="COM_RC_LOSS_T"', blocking=True, timeout=3)
    gcs.mav.param_request_read_send(gcs.target_system, gcs.target_component, b"COM_RC_LOSS_T", -1)
    read = gcs.recv_match(type="PARAM_VALUE", condition='PARAM_VALUE.param_id=="COM_RC_LOSS_T"', blocking=True, timeout=3)
    out["COM_RC_LOSS_T_set"], out["COM_RC_LOSS_T_read"] = echo.param_value, read.param_value
    # mission, fence, rally: all empty
    counts = []
    for mission_type in (0, 1, 2):
        gcs.mav.mission_request_list_send(gcs.target_system, gcs.target_component, mission_type)
        counts.append(gcs.recv_match(type="MISSION_COUNT", blocking=True, timeout=3).count)
    out["mission_counts"] = counts
    return out


def latest(gcs, kind: str, condition=None):
    """The newest message of a kind: what queued up while we slept is read and dropped."""
    newest = None
    while True:
        message = gcs.recv_match(blocking=False)
        if message is None:
            break
        if message.get_type() == kind and (condition is None or condition(message)):
            newest = message
    return newest or gcs.recv_match(type=kind, blocking=True, timeout=2, condition=None)


def local_position(gcs):
    return latest(gcs, "LOCAL_POSITION_NED")


def fly_position_mode(gcs, seconds: float = 2.0) -> dict:
    """Stick forward (half) in Position mode for ``seconds`` of vehicle time; MANUAL_CONTROL at 25 Hz."""
    def sticks(forward):  # x forward, y right, z throttle 0..1000 (500: hold altitude), r yaw
        gcs.mav.manual_control_send(gcs.target_system, forward, 0, 500, 0, 0)

    out = {"arm": command(gcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)}
    for _ in range(5):  # PX4 wants manual control before it enters Position mode
        sticks(0)
        time.sleep(0.04)
    out["set_mode"] = command(gcs, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 3, 0)
    start = release = local_position(gcs)
    # for `seconds` of the vehicle's (simulated) time, read from the telemetry as we go
    wall_limit = time.monotonic() + 10 * seconds
    while release.time_boot_ms - start.time_boot_ms < seconds * 1000 and time.monotonic() < wall_limit:
        sticks(500)
        time.sleep(0.04)
        release = latest(gcs, "LOCAL_POSITION_NED")
    for _ in range(25):
        sticks(0)
        time.sleep(0.04)
    # Hold before letting go of the sticks (else COM_RC_LOSS_T's failsafe holds, arm frozen)
    out["hold"] = command(gcs, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 3)
    end = local_position(gcs)
    heading = latest(gcs, "ATTITUDE").yaw

    def forward(a, b):
        return (b.x - a.x) * math.cos(heading) + (b.y - a.y) * math.sin(heading)

    # time_boot_ms is simulated time: speeds hold however fast the simulation runs
    stick_s = (release.time_boot_ms - start.time_boot_ms) * 1e-3
    speed = release.vx * math.cos(heading) + release.vy * math.sin(heading)
    out.update(forward_m=forward(start, end), stick_s=stick_s, speed_at_release_m_s=speed, climb_m=-(end.z - start.z))
    return out


def move_arm(gcs, actuator1: float, actuator2: float, timeout_s: float = 10.0) -> dict:
    """Arm joint targets via MAV_CMD_DO_SET_ACTUATOR; the vehicle reports the angles
    (DEBUG_VECT ARM_Q) and the targets (ARM_QREF): wait until they agree within 0.02 rad."""
    result = command(gcs, MAV_CMD_DO_SET_ACTUATOR, actuator1, actuator2, math.nan, math.nan, math.nan, math.nan, 0)
    vectors = {}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        vector = gcs.recv_match(type="DEBUG_VECT", blocking=True, timeout=1)
        if vector is None:
            continue
        vectors[vector.name] = [vector.x, vector.y]
        if "ARM_Q" in vectors and "ARM_QREF" in vectors and vector.name == "ARM_Q":
            if max(abs(a - b) for a, b in zip(vectors["ARM_Q"], vectors["ARM_QREF"])) < 0.02:
                break
    return {"set_actuator": result, "q_arm": vectors.get("ARM_Q"), "q_arm_target": vectors.get("ARM_QREF")}


def main(url: str) -> dict:
    gcs = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    gcs.wait_heartbeat(timeout=10)
    out = connect_like_qgc(gcs)
    out.update(fly_position_mode(gcs))
    out.update(move_arm(gcs, 0.5, -0.5))
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1] if len(sys.argv) > 1 else "udpin:127.0.0.1:14550")), flush=True)
