"""Missions, geofence and rally points over MAVLink with real clients on loopback: a
pymavlink ground station replaying QGroundControl's plan upload and download (with a lost
MISSION_REQUEST_INT), MAVSDK 4.1 flying a 4-waypoint mission with the arm moved by a
DO_SET_ACTUATOR item, and MAVSDK's geofence upload then a breach.

One live session (its own process) for the module, its endpoint sending to two ports:
MAVSDK listens on the first, the pymavlink station on the second.  Flight is judged on the
session's clock; wall-clock limits are hang guards only.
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

from aerialmanip.live import mission, px4  # noqa: E402
from aerialmanip.live.commands import JOINT_LIMIT_MARGIN  # noqa: E402
from aerialmanip.live.mavlink import GeodeticOrigin, MavlinkFrontEnd  # noqa: E402
from aerialmanip.live.session import LiveSession  # noqa: E402

from .test_mavlink import GroundStation, free_udp_port, wait_until  # noqa: E402

HANG = 60.0  # s of wall clock: a hang guard only
ORIGIN = GeodeticOrigin()
REL, GLOBAL = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_FRAME_GLOBAL


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    """(front end, MAVSDK's port, ground station on the second link)."""
    ports = [free_udp_port(), free_udp_port()]
    session = LiveSession(record=tmp_path_factory.mktemp("mission") / "rec", quiet=True)
    front = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{port}" for port in ports])
    session.start()
    front.start()
    gcs = GroundStation(ports[1])
    assert wait_until(lambda: front.endpoint.machine.view is not None, timeout=HANG), "no vehicle state from the session"
    yield front, ports[0], gcs
    gcs.close()
    front.stop()
    session.stop()


def e7(east: float, north: float) -> tuple[int, int]:
    lat, lon, _ = ORIGIN.geodetic(np.array([east, north, 0.0]))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def fields_of(msg) -> tuple:
    """A MISSION_ITEM_INT's item fields (not its addressing)."""
    return tuple(getattr(msg, name) for name in ("seq", "frame", "command", "current", "autocontinue", "param1", "param2",
                                                 "param3", "param4", "x", "y", "z", "mission_type"))


def plan_items(mission_type: int) -> list[tuple]:
    """A QGroundControl plan: (frame, command, params 1-4, x, y, z) per item."""
    if mission_type == mission.MISSION:
        return [(3, 22, 0, 0, 0, math.nan, *e7(0, 0), 2.0),  # QGC: takeoff in GLOBAL_RELATIVE_ALT (x, y still 1e-7 deg)
                (3, 16, 0, 0, 0, math.nan, *e7(2, 1), 2.0),
                (2, 178, 1, 1.5, -1, 0, 0, 0, 0.0),  # DO_CHANGE_SPEED ground speed 1.5 m/s
                (3, 16, 1.0, 0.2, 0, 90.0, *e7(2, -1), 2.5),
                (2, 20, 0, 0, 0, 0, 0, 0, 0.0)]  # RTL
    if mission_type == mission.FENCE:
        return [(GLOBAL, 5003, 15.0, 0, 0, 0, *e7(0, 0), 0.0)]  # a 15 m inclusion circle
    return [(REL, 5100, 0, 0, 0, 0, *e7(-2, 0), 0.0)]


def upload_plan(gcs, mission_type: int, items: list[tuple], lose: int | None = None, timeout: float = 5.0) -> tuple[int, list]:
    """QGC's upload (PlanManager): MISSION_COUNT, then answer each MISSION_REQUEST_INT with its
    item.  ``lose``: ignore the first request for that seq (as if it were lost on the link).
    The MISSION_ACK's result and the requests seen (seq, wall time)."""
    gcs.drain()
    gcs.conn.mav.mission_count_send(1, 1, len(items), mission_type)
    requests, lost = [], False
    deadline = time.monotonic() + HANG
    while time.monotonic() < deadline:
        msg = gcs.conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=timeout)
        assert msg is not None, f"no MISSION_REQUEST_INT or MISSION_ACK within {timeout} s (requests so far {requests})"
        if msg.get_type() == "MISSION_ACK":
            assert msg.mission_type == mission_type
            return msg.type, requests
        assert msg.get_type() == "MISSION_REQUEST_INT" and msg.mission_type == mission_type
        assert (msg.target_system, msg.target_component) == (255, 190)
        requests.append((msg.seq, time.monotonic()))
        if msg.seq == lose and not lost:
            lost = True
            continue
        frame, command, p1, p2, p3, p4, x, y, z = items[msg.seq]
        gcs.conn.mav.mission_item_int_send(1, 1, msg.seq, frame, command, 0, 1, p1, p2, p3, p4, x, y, z, mission_type)
    raise AssertionError("the upload did not end (hang guard)")


def download_plan(gcs, mission_type: int, timeout: float = 5.0) -> list:
    """QGC's download: MISSION_REQUEST_LIST, MISSION_COUNT, a MISSION_REQUEST_INT per item, MISSION_ACK."""
    gcs.drain()
    gcs.conn.mav.mission_request_list_send(1, 1, mission_type)
    count = gcs.conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=timeout)
    assert count is not None and count.mission_type == mission_type, "no MISSION_COUNT for the download"
    items = []
    for seq in range(count.count):
        gcs.conn.mav.mission_request_int_send(1, 1, seq, mission_type)
        item = gcs.conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=timeout)
        assert item is not None and item.seq == seq, f"no MISSION_ITEM_INT {seq}"
        items.append(item)
    gcs.conn.mav.mission_ack_send(1, 1, mavlink2.MAV_MISSION_ACCEPTED, mission_type)
    return items


def test_qgc_plan_upload_with_a_lost_request_then_download_item_for_item(vehicle):
    front, _, gcs = vehicle
    for mission_type in (mission.MISSION, mission.FENCE, mission.RALLY):  # QGC's order: mission, fence, rally
        items = plan_items(mission_type)
        result, requests = upload_plan(gcs, mission_type, items, lose=1 if mission_type == mission.MISSION else None)
        assert result == mavlink2.MAV_MISSION_ACCEPTED, (mission_type, result)
        seqs = [seq for seq, _ in requests]
        if mission_type == mission.MISSION:
            assert seqs == [0, 1, 1, 2, 3, 4]  # seq 1 asked again after the item timeout
            again = requests[2][1] - requests[1][1]
            assert again >= 0.9 * mission.ITEM_TIMEOUT, again
        else:
            assert seqs == list(range(len(items)))
        downloaded = download_plan(gcs, mission_type)
        expected = [(seq, frame, command, int(mission_type == mission.MISSION and seq == 0), 1, p1, p2, p3, p4, x, y, z, mission_type)
                    for seq, (frame, command, p1, p2, p3, p4, x, y, z) in enumerate(items)]
        got = [fields_of(m) for m in downloaded]
        # float32 on the wire both ways: equal as the floats they were sent as (NaN stays NaN)
        assert [tuple("nan" if isinstance(v, float) and math.isnan(v) else np.float32(v) for v in row) for row in got] == \
            [tuple("nan" if isinstance(v, float) and math.isnan(v) else np.float32(v) for v in row) for row in expected]
    # MISSION_CURRENT says what the vehicle holds: item 0 of 5, not started
    current = gcs.conn.recv_match(type="MISSION_CURRENT", blocking=True, timeout=5.0)
    assert current is not None, "no MISSION_CURRENT within 5 s (1 Hz stream)"
    assert (current.seq, current.total, current.mission_state) == (0, 5, mavlink2.MISSION_STATE_NOT_STARTED)
    # A plan with an item we cannot fly (NAV_LOITER_TURNS: fixed-wing circles) is refused, the stored one kept
    turns = [plan_items(mission.MISSION)[1], (2, mavlink2.MAV_CMD_NAV_LOITER_TURNS, 1, 0, 0, 0, 0, 0, 0.0)]
    result, requests = upload_plan(gcs, mission.MISSION, turns)
    assert result == mavlink2.MAV_MISSION_UNSUPPORTED and [seq for seq, _ in requests] == [0, 1]
    assert len(download_plan(gcs, mission.MISSION)) == 5
    # cleared (all types) for the flights that follow; MISSION_CLEAR_ALL is acknowledged
    gcs.drain()
    gcs.conn.mav.mission_clear_all_send(1, 1, mavlink2.MAV_MISSION_TYPE_ALL)
    ack = gcs.conn.recv_match(type="MISSION_ACK", blocking=True, timeout=5.0)
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_ACCEPTED, "no MISSION_ACK for MISSION_CLEAR_ALL"
    assert all(not front.endpoint.machine.plans.items[t] for t in mission.TYPES)


MAVSDK_MISSION = """
import asyncio, json, sys, time
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.plugins.mission_raw import MissionItem

async def main(url, items):
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(url)
    system = await sdk.first_autopilot(timeout_s=10)
    mission = MissionRawAsync(system)
    await mission.upload_mission([MissionItem(**item) for item in items])
    await mission.start_mission()
    progress = []
    async for p in mission.subscribe_mission_progress():
        progress.append([p.current, p.total, time.time()])
        if p.current == p.total:
            break
    print(json.dumps({"progress": progress, "finished": await mission.is_mission_finished()}), flush=True)

asyncio.run(main(sys.argv[1], json.loads(sys.argv[2])))
"""


def test_mavsdk_flies_a_four_waypoint_mission_with_the_arm_to_the_end(vehicle):
    pytest.importorskip("mavsdk")
    front, port, _ = vehicle
    machine = front.endpoint.machine
    radius, side, height = 0.2, 1.5, 1.5  # m: acceptance radius, square side, relative altitude
    corners = [(side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]  # east, north from the start
    items = []
    for east, north in corners:
        x, y = e7(east, north)
        items.append(dict(frame=REL, command=16, autocontinue=1, param2=radius, param4=float("nan"), x=x, y=y, z=height))
        if len(items) == 2:
            items.append(dict(frame=2, command=187, autocontinue=1, param1=0.5, param2=-0.5, param3=float("nan"),
                              param4=float("nan")))  # the arm, between the 2nd and 3rd waypoints
    for seq, item in enumerate(items):
        item.update(seq=seq, current=int(seq == 0), mission_type=0)
    start = len(machine.reached_log)
    done = subprocess.run([sys.executable, "-c", MAVSDK_MISSION, f"udpin://127.0.0.1:{port}", json.dumps(items)],
                          capture_output=True, text=True, timeout=HANG)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["progress"][-1][:2] == [5, 5], out  # mission_progress read to the end
    assert out["finished"], out
    reached = machine.reached_log[start:]
    assert [seq for _, seq, _ in reached] == [0, 1, 2, 3, 4]
    ground = machine.ground_z
    waypoints = {0: 0, 1: 1, 3: 2, 4: 3}  # seq -> corner
    legs = []
    for seq, corner in waypoints.items():
        t, _, p_W = reached[seq]
        goal = np.array([*corners[corner], ground + height])
        assert np.linalg.norm(p_W[:2] - goal[:2]) <= radius + 1e-9, (seq, p_W)  # within its acceptance radius
        assert abs(p_W[2] - goal[2]) <= machine.params["NAV_MC_ALT_RAD"], (seq, p_W)
        legs.append(t)
    cruise = machine.params["MPC_XY_CRUISE"]
    started = [e for e in machine.events if e.reason == "mission"][-1].t  # AUTO.MISSION entered (session time)
    leg_times = np.diff([started] + legs)
    misses = [float(np.linalg.norm(reached[seq][2][:2] - np.array(corners[c]))) for seq, c in waypoints.items()]
    print("leg times, s (simulated):", np.round(leg_times, 2), "each 1.5 m at MPC_XY_CRUISE", cruise, "m/s;",
          "horizontal distance to each waypoint when reached, m:", np.round(misses, 3))
    for leg_time in leg_times:
        # the target moves at MPC_XY_CRUISE; reached within the radius, after the controller's tracking lag
        assert (side - 2 * radius) / cruise <= leg_time <= side / cruise + 1.0, leg_times
    # the arm went where DO_SET_ACTUATOR put it
    target = np.array([0.5, -0.5]) * (np.array([math.pi / 2, 3 * math.pi / 4]) - JOINT_LIMIT_MARGIN)
    np.testing.assert_allclose(machine.arm_target, target, atol=1e-9)
    t_set = reached[2][0]
    assert wait_until(lambda: front.link.state()["t"] > t_set + 2.5, timeout=HANG), "the session's clock stopped"
    np.testing.assert_allclose(front.link.state()["q_arm"], target, atol=0.03)
    assert machine.mode == px4.MISSION and machine.mission_status()[2] == mission.COMPLETE


MAVSDK_FENCE = """
import asyncio, json, sys
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, Point, Polygon

async def main(url, square, hole):
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(url)
    system = await sdk.first_autopilot(timeout_s=10)
    polygon = Polygon([Point(lat, lon) for lat, lon in square], FenceType.INCLUSION)
    circle = Circle(Point(*hole[:2]), hole[2], FenceType.EXCLUSION)
    await GeofenceAsync(system).upload_geofence(GeofenceData([polygon], [circle]))
    print(json.dumps({"uploaded": True}), flush=True)

asyncio.run(main(sys.argv[1], *map(json.loads, sys.argv[2:])))
"""


def test_mavsdk_geofence_upload_then_a_breach_holds_and_says_so(vehicle):
    pytest.importorskip("mavsdk")
    front, port, gcs = vehicle
    machine = front.endpoint.machine
    half = 2.5
    square = [[v * 1e-7 for v in e7(e, n)] for e, n in ((-half, -half), (half, -half), (half, half), (-half, half))]
    hole = [*(v * 1e-7 for v in e7(-2.0, -2.0)), 0.3]
    done = subprocess.run([sys.executable, "-c", MAVSDK_FENCE, f"udpin://127.0.0.1:{port}", json.dumps(square), json.dumps(hole)],
                          capture_output=True, text=True, timeout=HANG)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    fence = machine.plans.items[mission.FENCE]
    assert [item.command for item in fence] == [5001] * 4 + [5004] and fence[0].param1 == 4
    assert machine.params["GF_ACTION"] == px4.GF_HOLD  # PX4's default
    # fly east out of the square (a ground station's "go to"); the fence stops it
    goal = ORIGIN.geodetic(np.array([half + 2.0, 0.0, machine.ground_z + 1.5]))
    gcs.drain()
    ack = gcs.command(mavlink2.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, goal[0], goal[1], goal[2])
    assert ack is not None and ack.result == px4.ACCEPTED
    text = None
    deadline = time.monotonic() + HANG
    while text is None and time.monotonic() < deadline:
        msg = gcs.conn.recv_match(type="STATUSTEXT", blocking=True, timeout=1.0)
        if msg is not None and "geofence" in msg.text:
            text = msg
    assert text is not None, "no geofence STATUSTEXT (breach not detected)"
    assert text.severity == mavlink2.MAV_SEVERITY_CRITICAL and "hold" in text.text, text.text
    breach = [e for e in machine.events if e.reason.startswith("geofence breached")][-1]
    assert wait_until(lambda: front.link.state()["t"] > breach.t + 3.0, timeout=HANG), "the session's clock stopped"
    state = front.link.state()
    assert machine.mode == px4.HOLD
    assert half <= state["p_WB"][0] < half + 0.6, state["p_WB"]  # stopped just past the edge (from about 1 m/s)
    assert np.linalg.norm(state["v_W"]) < 0.15
    gcs.drain()
    gcs.conn.mav.mission_clear_all_send(1, 1, mavlink2.MAV_MISSION_TYPE_FENCE)
    assert gcs.conn.recv_match(type="MISSION_ACK", blocking=True, timeout=5.0) is not None, "no MISSION_ACK for the clear"
