"""The MAVLink endpoint with real clients (MAVSDK 4.1, pymavlink), on loopback, against the
live session in its own process.  Each test is bounded in time (timeouts everywhere).

Two sessions: one flown by the MAVSDK example (which then vanishes: offboard failsafe),
and one shared by the pymavlink tests, with a plain and a signed endpoint on it.
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
pytest.importorskip("pymavlink")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from aerialmanip.live import px4  # noqa: E402
from aerialmanip.live.commands import JOINT_LIMIT_MARGIN  # noqa: E402
from aerialmanip.live.mavlink import PX4_SITL_ORIGIN, MavlinkFrontEnd  # noqa: E402
from aerialmanip.live.session import LiveSession  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
KEY = bytes(range(32))
HANG = 60.0
"""s of wall clock: a hang guard only (10x and more the idle time of any wait here); waits are judged on the session's clock."""


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def run_example(name: str, url: str, timeout: float = 60.0) -> dict:
    done = subprocess.run([sys.executable, str(EXAMPLES / name), url], capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def wait_until(predicate, timeout: float, period: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def wait_sim(link, predicate, seconds: float, what: str) -> dict:
    """Wait until ``predicate()`` holds, judged on the session's clock: fail if ``seconds`` of
    simulated time pass first (and, as a hang guard only, after HANG + 10 ``seconds`` of wall
    time), naming ``what`` did not happen.  The session's state then."""
    t0 = link.state()["t"]
    deadline = time.monotonic() + HANG + 10.0 * seconds
    while time.monotonic() < deadline:
        late = link.state()["t"] > t0 + seconds  # read before the predicate: it had all that time
        if predicate():
            return link.state()
        assert not late, f"{what}: not within {seconds} s of simulated time"
        time.sleep(0.02)
    raise AssertionError(f"{what}: not within {HANG + 10.0 * seconds:.0f} s of wall time (hang guard; the session's clock at "
                         f"{link.state()['t'] - t0:.2f} s of the {seconds} s)")


def let_sim_pass(link, seconds: float) -> dict:
    """Let ``seconds`` of simulated time pass (hang guard HANG + 10 ``seconds`` wall); the state then."""
    t0 = link.state()["t"]
    return wait_sim(link, lambda: link.state()["t"] >= t0 + seconds, seconds + 1.0, f"{seconds} s of simulated time passing")


class SessionClock:
    """Pairs of (unix time, session time), sampled in a thread, to map a client's wall clock onto the session's."""

    def __init__(self, link):
        self.samples: list[tuple[float, float]] = []
        self._running = True
        self._thread = threading.Thread(target=self._sample, args=(link,), daemon=True)
        self._thread.start()

    def _sample(self, link):
        while self._running:
            state = link.state()
            if state is not None:
                self.samples.append((time.time(), state["t"]))
            time.sleep(0.02)

    def stop(self):
        self._running = False
        self._thread.join(1.0)

    def at(self, wall: float) -> float:
        """The session's time at unix time ``wall``."""
        walls, sims = np.array(self.samples).T
        return float(np.interp(wall, walls, sims))



@pytest.fixture
def mavsdk_vehicle(tmp_path):
    """A live session with an endpoint sending to a free port (MAVSDK listens there)."""
    port = free_udp_port()
    session = LiveSession(record=tmp_path / "rec", quiet=True)
    front = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{port}"])
    session.start()
    front.start()
    yield front, port
    front.stop()
    session.stop()


def test_mavsdk_takeoff_offboard_north_then_hold_when_the_client_leaves(mavsdk_vehicle):
    pytest.importorskip("mavsdk")
    front, port = mavsdk_vehicle
    machine = front.endpoint.machine
    clock = SessionClock(front.link)
    try:
        flown = run_example("mavlink_mavsdk.py", f"udpin://127.0.0.1:{port}")
        # The example has exited: its 20 Hz setpoints stopped.  Hold after COM_OF_LOSS_T.
        wait_sim(front.link, lambda: machine.mode == px4.HOLD, machine.params["COM_OF_LOSS_T"] + 1.0, "Hold after the setpoints stopped")
        time.sleep(0.1)  # a sample of the session's clock after the failsafe
    finally:
        clock.stop()
    assert flown["relative_altitude_m"] == pytest.approx(2.5, abs=0.2)
    # 1 m/s north (our +y) for 2 s: >= 1.5 m.  The simulation may run slower than the wall
    # clock on a loaded machine: the same speed over the simulated time that passed.
    simulated = clock.at(flown["north_to_unix"]) - clock.at(flown["north_from_unix"])
    assert flown["north_m"] >= 1.5 * simulated / 2.0 and simulated > 0.5
    assert abs(flown["east_m"]) < 0.2
    assert flown["flight_mode"] == "OFFBOARD"
    # Hold no sooner than COM_OF_LOSS_T after the last setpoint (the machine's timer), within 0.2 s
    # more of the session's time (the machine's 50 Hz tick and the state's age)
    failsafe = [e for e in machine.events if e.reason.startswith("failsafe: offboard")]
    assert len(failsafe) == 1
    # (the machine's clock is the session's time, as PX4 SITL's lockstep)
    simulated = failsafe[0].t - machine._last_offboard
    assert machine.params["COM_OF_LOSS_T"] <= simulated <= machine.params["COM_OF_LOSS_T"] + 0.2, simulated
    # ...and the session holds: its reference frozen, the vehicle at rest 2 s (simulated) later.
    wait_sim(front.link, lambda: front.link.state()["mode"] == "failsafe", 1.0, "the session's failsafe hold")
    state = let_sim_pass(front.link, 2.0)
    assert np.linalg.norm(state["v_W"]) < 0.15
    assert np.linalg.norm(np.subtract(state["p_WB"], state["p_ref_W"])) < 0.15
    # The state every MAVSDK program that exits leaves behind: a ground station still moves the
    # arm all the way (the vehicle holds again and re-sends the target), and it stays there.
    gcs = GroundStation(port)
    try:
        assert gcs.command(mavlink2.MAV_CMD_DO_SET_ACTUATOR, 0.9, -0.9, *[math.nan] * 4, 0).result == px4.ACCEPTED
    finally:
        gcs.close()
    # symmetric joint ranges; 1.4 and 2.1 rad away at 1 rad/s: longer than a setpoint stays fresh (1 s)
    target = np.array([0.9, -0.9]) * (np.array([math.pi / 2, 3 * math.pi / 4]) - JOINT_LIMIT_MARGIN)
    wait_sim(front.link, lambda: np.max(np.abs(np.subtract(front.link.state()["q_arm"], target))) < 0.01, 2.1 + 2.0,
             "the arm at its DO_SET_ACTUATOR target")
    let_sim_pass(front.link, 2.0)
    assert np.max(np.abs(np.subtract(front.link.state()["q_arm"], target))) < 0.01


MAVSDK_GOTO = """
import asyncio, json, sys, time
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

async def main(url, lat, lon, alt, yaw_deg):
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(url)
    system = await sdk.first_autopilot(timeout_s=10)
    telemetry, action = TelemetryAsync(system), ActionAsync(system)
    deadline = time.monotonic() + 20
    while not (await telemetry.health()).is_global_position_ok and time.monotonic() < deadline:
        await asyncio.sleep(0.1)
    await action.goto_location(lat, lon, alt, yaw_deg)
    while time.monotonic() < deadline:  # until it is there and turned (a hang guard only)
        heading = (await telemetry.heading()).heading_deg
        if abs((heading - yaw_deg + 180) % 360 - 180) < 0.5 and abs((await telemetry.position()).absolute_altitude_m - alt) < 0.05:
            break
        await asyncio.sleep(0.05)
    await asyncio.sleep(1.0)
    position = await telemetry.position()
    print(json.dumps({"lat": position.latitude_deg, "lon": position.longitude_deg, "alt": position.absolute_altitude_m,
                      "heading_deg": (await telemetry.heading()).heading_deg}), flush=True)

asyncio.run(main(sys.argv[1], *map(float, sys.argv[2:])))
"""


def test_mavsdk_goto_location_flies_there_and_turns_to_its_yaw(mavsdk_vehicle):
    pytest.importorskip("mavsdk")
    import pymap3d
    front, port = mavsdk_vehicle
    goal_W = np.array([-1.0, 1.5, 2.0])  # 1.5 m north, 1 m west, 2 m up (ENU)
    lat, lon, alt = pymap3d.enu2geodetic(*goal_W, *PX4_SITL_ORIGIN)
    yaw_deg = 225.0  # south-west; the vehicle starts facing east (090)
    done = subprocess.run([sys.executable, "-c", MAVSDK_GOTO, f"udpin://127.0.0.1:{port}", str(lat), str(lon), str(alt), str(yaw_deg)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert abs((out["heading_deg"] - yaw_deg + 180) % 360 - 180) < 1.0, out  # GLOBAL_POSITION_INT.hdg, cdeg
    arrived_W = pymap3d.geodetic2enu(out["lat"], out["lon"], out["alt"], *PX4_SITL_ORIGIN)
    np.testing.assert_allclose(arrived_W, goal_W, atol=0.1)
    assert front.endpoint.machine.mode == px4.HOLD


# -- the pymavlink ground station ----------------------------------------------------------------
class GroundStation:
    """A pymavlink client on a free port the vehicle sends to (udpout on its side)."""

    def __init__(self, port: int, key: bytes | None = None, system: int = 255, wait: float = 10.0):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=system, source_component=190)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)
        # The vehicle sends first (udpout); its address is known once anything arrives
        # (with a wrong key nothing it sends parses, but it arrives).
        deadline = time.monotonic() + wait
        while not self.conn.clients and time.monotonic() < deadline:
            self.conn.recv_match(blocking=True, timeout=0.1)
        assert self.conn.clients

    def command(self, cmd: int, *params: float, timeout: float = 2.0, attempts: int = 3, system: int = 1, component: int = 1,
                required: bool = True):
        """COMMAND_LONG to (system, component), re-sent on silence as the command protocol
        says (confirmation 0, 1, ...); its COMMAND_ACK.  No ACK at all fails (naming the
        command) unless not ``required`` (then None).  (An ACK takes milliseconds: 2 s per attempt is a hang guard.)"""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(attempts):
            self.drain()  # an unread socket overflows and would drop the ACK
            self.conn.mav.command_long_send(system, component, cmd, confirmation, *p)
            ack = self.conn.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={cmd}", blocking=True, timeout=timeout)
            if ack is not None:
                return ack
        assert not required, f"no COMMAND_ACK for command {cmd} after {attempts} attempts of {timeout} s"
        return None

    def drain(self) -> None:
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def latest(self, kind: str, timeout: float = 10.0):
        """The next ``kind`` message after draining what is queued (``timeout``: a hang guard, 10x a 1 Hz stream's period)."""
        self.drain()
        message = self.conn.recv_match(type=kind, blocking=True, timeout=timeout)
        assert message is not None, f"no {kind} within {timeout} s"
        return message

    def close(self) -> None:
        self.conn.close()


@pytest.fixture(scope="module")
def gcs_vehicle(tmp_path_factory):
    """One session shared by the ground-station tests, its endpoint sending to ports[0]."""
    ports = [free_udp_port()]
    session = LiveSession(record=tmp_path_factory.mktemp("mavlink") / "rec", quiet=True)
    plain = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{ports[0]}"])
    session.start()
    plain.start()
    yield plain, None, ports
    plain.stop()
    session.stop()


def test_pymavlink_example_qgc_sequence_position_mode_and_arm(gcs_vehicle):
    plain, _, ports = gcs_vehicle
    out = run_example("mavlink_pymavlink.py", f"udpin:127.0.0.1:{ports[0]}")
    assert out["request_autopilot_version"] == px4.ACCEPTED
    assert out["capabilities"] & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert out["request_protocol_version"] == px4.UNSUPPORTED
    assert out["param_count"] == len(px4.PARAMS) == out["params_received"]
    assert out["COM_OF_LOSS_T"] == pytest.approx(1.0)
    assert out["COM_RC_LOSS_T_set"] == pytest.approx(0.8) and out["COM_RC_LOSS_T_read"] == pytest.approx(0.8)
    assert plain.endpoint.machine.params["COM_RC_LOSS_T"] == pytest.approx(0.8)
    assert out["mission_counts"] == [0, 0, 0]
    assert out["arm"] == px4.ACCEPTED and out["set_mode"] == px4.ACCEPTED and out["hold"] == px4.ACCEPTED
    # half stick forward at MPC_VEL_MANUAL 2 m/s: 1 m/s, reached in 0.5 s at 2 m/s^2 (simulated time)
    assert out["stick_s"] >= 2.0
    assert out["speed_at_release_m_s"] == pytest.approx(1.0, abs=0.2)  # the tracking transient included
    assert out["forward_m"] > 1.5  # 1 m/s for 2 s less the 0.25 m of acceleration; it stops, not jumps back
    assert abs(out["climb_m"]) < 0.15
    # actuators 0.5, -0.5 over the joint ranges the session commands: (-pi/2, pi/2) and (-3pi/4, 3pi/4),
    # JOINT_LIMIT_MARGIN inside at each end
    assert out["set_actuator"] == px4.ACCEPTED
    np.testing.assert_allclose(out["q_arm_target"], [0.5 * (math.pi / 2 - JOINT_LIMIT_MARGIN), -0.5 * (3 * math.pi / 4 - JOINT_LIMIT_MARGIN)],
                               atol=1e-6)
    np.testing.assert_allclose(out["q_arm"], out["q_arm_target"], atol=0.03)


COUNT_MESSAGES = """
import json, os, sys, time
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
gcs = mavutil.mavlink_connection(sys.argv[1], source_system=255, source_component=190)
gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
while gcs.recv_match(blocking=False) is not None:
    pass
counts, end = {}, time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    message = gcs.recv_match(blocking=True, timeout=0.1)
    if message is not None:
        counts[message.get_type()] = counts.get(message.get_type(), 0) + 1
print(json.dumps(counts))
"""


def test_telemetry_rates_within_ten_percent(gcs_vehicle):
    _, _, ports = gcs_vehicle
    window = 3.0
    # a ground station is another process: count there, not beside the endpoint's threads
    done = subprocess.run([sys.executable, "-c", COUNT_MESSAGES, f"udpin:127.0.0.1:{ports[0]}", str(window)],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stderr[-2000:]
    counts = json.loads(done.stdout)
    for name in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
        assert counts.get(name, 0) / window == pytest.approx(50.0, rel=0.1), (name, counts)
    for name, hz in (("GPS_RAW_INT", 5.0), ("EXTENDED_SYS_STATE", 5.0), ("VFR_HUD", 10.0)):
        assert counts.get(name, 0) / window == pytest.approx(hz, rel=0.1, abs=1.0 / window), (name, counts)
    assert counts.get("HEARTBEAT", 0) >= 2 and counts.get("SYS_STATUS", 0) >= 5


def test_global_position_is_the_tangent_plane_of_the_origin(gcs_vehicle):
    import pymap3d
    plain, _, ports = gcs_vehicle
    gcs = GroundStation(ports[0])
    try:
        local = gcs.latest("LOCAL_POSITION_NED")
        glob = gcs.conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
        assert glob is not None, "no GLOBAL_POSITION_INT within 10 s"
    finally:
        gcs.close()
    east, north, up = pymap3d.geodetic2enu(glob.lat * 1e-7, glob.lon * 1e-7, glob.alt * 1e-3, *PX4_SITL_ORIGIN)
    np.testing.assert_allclose([north, east, -up], [local.x, local.y, local.z], atol=0.05)  # NED
    assert glob.relative_alt * 1e-3 == pytest.approx(-local.z - plain.endpoint.machine.ground_z, abs=0.05)


def test_reposition_goes_to_a_geodetic_point(gcs_vehicle):
    import pymap3d
    plain, _, ports = gcs_vehicle
    machine = plain.endpoint.machine
    goal_W = np.array([1.0, -2.0, 2.0])
    lat, lon, alt = pymap3d.enu2geodetic(*goal_W, *PX4_SITL_ORIGIN)
    gcs = GroundStation(ports[0])
    try:
        gcs.drain()
        gcs.conn.mav.command_int_send(1, 1, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
                                      int(round(lat * 1e7)), int(round(lon * 1e7)), alt)
        ack = gcs.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=10)
        assert ack is not None, "no COMMAND_ACK for DO_REPOSITION within 10 s"
        assert ack.command == mavlink2.MAV_CMD_DO_REPOSITION and ack.result == px4.ACCEPTED
        assert machine.mode == px4.HOLD and machine.events[-1].reason == "go to"
        # flown there by the session (1e-7 deg of latitude is 1.1 cm)
        distance = float(np.linalg.norm(machine.view.p_W - goal_W))
        wait_sim(plain.link, lambda: np.linalg.norm(machine.view.p_W - goal_W) < 0.1, distance / 1.0 + 5.0, "the vehicle at the goal")
    finally:
        gcs.close()


def test_signing_refuses_unsigned_and_wrongly_signed_commands(tmp_path):
    ports = [None, free_udp_port()]
    session = LiveSession(record=tmp_path / "rec", quiet=True)
    signed = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{ports[1]}"], key=KEY)
    session.start()
    signed.start()
    try:
        _signed_link_checks(signed, ports)
    finally:
        signed.stop()
        session.stop()


def _signed_link_checks(signed, ports):
    for key in (None, bytes(32)):  # unsigned, then signed with the wrong key
        gcs = GroundStation(ports[1], key=key)  # its telemetry (signed) still arrives
        try:
            ack = gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148, timeout=1.0, attempts=2, required=False)
            assert ack is None
        finally:
            gcs.close()
    assert signed.endpoint.dropped["bad_signature"] >= 2
    gcs = GroundStation(ports[1], key=KEY)  # MAVLink 1 carries no signature: refused on a signed link
    try:
        gcs.conn.mav.command_long_send(1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0, force_mavlink1=True)
        assert gcs.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0) is None
    finally:
        gcs.close()
    assert signed.endpoint.dropped["bad_signature"] >= 3
    gcs = GroundStation(ports[1], key=KEY)
    try:
        ack = gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148)
        assert ack is not None and ack.result == px4.ACCEPTED
    finally:
        gcs.close()


def _random_message(rng: np.random.Generator, classes):
    """A valid-CRC message of a random type with random (often absurd) field values."""
    cls = classes[rng.integers(len(classes))]
    values = []
    for name, kind in zip(cls.fieldnames, cls.fieldtypes):
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)] if name in cls.ordered_fieldnames else 0
        if kind == "char":
            values.append(bytes(rng.integers(32, 127, size=max(length, 1)).astype(np.uint8)))
            continue
        if kind in ("float", "double"):
            pool = [math.nan, math.inf, -math.inf, 0.0, 1.0, -1.0, 1e9]
            draw = lambda: float(rng.choice(pool)) if rng.random() < 0.3 else float(rng.normal(0.0, 100.0))  # noqa: E731
        else:
            bits = int("".join(c for c in kind if c.isdigit()))
            low, high = (0, 2**bits - 1) if kind.startswith("uint") else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
            draw = lambda: int(rng.integers(low, high, endpoint=True))  # noqa: E731
        values.append([draw() for _ in range(length)] if length else draw())
    return cls(*values)


def machine_log(endpoint) -> list:
    return [(round(e.t, 2), e.mode, e.reason) for e in endpoint.machine.events[-5:]]


def test_fuzz_random_bytes_and_random_messages_then_a_takeoff_still_flies(gcs_vehicle):
    plain, _, ports = gcs_vehicle
    endpoint = plain.endpoint
    rng = np.random.default_rng(10)
    handled = [mavlink2.mavlink_map[i] for i in (76, 75, 84, 69, 21, 20, 23, 43, 44, 45, 51, 40, 111, 11)]
    everything = list(mavlink2.mavlink_map.values())
    gcs = GroundStation(ports[0])
    sent = {"bytes": 0, "bad_crc": 0, "messages": 0}
    try:
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            roll = rng.random()
            if roll < 0.3:
                gcs.conn.write(bytes(rng.integers(0, 256, size=rng.integers(1, 300)).astype(np.uint8)))
                sent["bytes"] += 1
            else:
                try:
                    message = _random_message(rng, handled if roll < 0.8 else everything)
                    packed = bytearray(message.pack(gcs.conn.mav))
                except Exception:  # a random value the packer cannot represent: not sent
                    continue
                if rng.random() < 0.2:
                    packed[-1] ^= 0xFF  # break the CRC
                    sent["bad_crc"] += 1
                else:
                    sent["messages"] += 1
                gcs.conn.write(bytes(packed))
            time.sleep(0.002)
        assert sent["messages"] > 200 and sent["bytes"] > 50
        assert endpoint.dropped["bad_data"] >= sent["bad_crc"] // 2  # garbage often parses as nothing at all
        assert endpoint.dropped["handler_error"] == 0 and endpoint.dropped["tick_error"] == 0, list(endpoint.errors)
        assert all(thread.is_alive() for thread in endpoint._threads)
        # Let the vehicle work through what queued up, then: still flies (hold, arm, take off to 3 m).
        def total():
            return sum(endpoint.received.values()) + sum(endpoint.dropped.values())
        def settled():
            before = total()
            time.sleep(0.2)
            return total() == before
        assert wait_until(settled, timeout=10.0)
        gcs.drain()
        ack = gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_AUTO, px4.SUB_LOITER)
        assert ack is not None, (dict(endpoint.dropped), dict(endpoint.received), list(endpoint.errors), machine_log(endpoint))
        assert ack.result == px4.ACCEPTED
        assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == px4.ACCEPTED
        amsl = PX4_SITL_ORIGIN[2] + endpoint.machine.ground_z + 3.0
        assert gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, amsl).result == px4.ACCEPTED
        wait_sim(plain.link, lambda: endpoint.machine.mode == px4.HOLD and endpoint.machine.events[-1].reason == "takeoff done",
                 3.0 / endpoint.machine.params["MPC_TKO_SPEED"] + 5.0, "takeoff done (Hold at 3 m)")
        relative = gcs.latest("GLOBAL_POSITION_INT").relative_alt * 1e-3
        assert relative == pytest.approx(3.0, abs=0.2)
    finally:
        gcs.close()


def test_land_then_auto_disarm_after_com_disarm_land(gcs_vehicle):
    plain, _, ports = gcs_vehicle
    machine = plain.endpoint.machine
    gcs = GroundStation(ports[0])
    try:
        gcs.conn.mav.param_set_send(1, 1, b"COM_DISARM_LAND", 0.5, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        value = gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
        assert value is not None and value.param_value == pytest.approx(0.5), "no PARAM_VALUE echo of COM_DISARM_LAND"
        if machine.landed:  # the fuzz may have landed it: take off first
            gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, PX4_SITL_ORIGIN[2] + machine.ground_z + 1.0)
            wait_sim(plain.link, lambda: machine.mode == px4.HOLD, 1.0 / machine.params["MPC_TKO_SPEED"] + 5.0, "takeoff done")
        assert gcs.command(mavlink2.MAV_CMD_NAV_LAND).result == px4.ACCEPTED
        height = machine.height()
        wait_sim(plain.link, lambda: machine.landed, height / machine.params["MPC_LAND_SPEED"] + 5.0, "landed")
        landed = [e for e in machine.events if e.reason == "landed"][-1]
        wait_sim(plain.link, lambda: not machine.armed, 0.5 + 1.0, "auto-disarm after COM_DISARM_LAND")
        disarmed = machine.events[-1]
        assert "COM_DISARM_LAND" in disarmed.reason
        # the timer runs on the session's time (lockstep): never early; late by the 50 Hz tick and the state's
        # age, on a loaded machine by a late tick too (0.15 s of simulated time seen)
        assert 0.5 <= disarmed.t - landed.t < 0.5 + 0.3
        assert gcs.latest("EXTENDED_SYS_STATE").landed_state == px4.ON_GROUND
        heartbeat = gcs.latest("HEARTBEAT")
        assert not heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert gcs.latest("GLOBAL_POSITION_INT").relative_alt * 1e-3 == pytest.approx(0.0, abs=0.1)
    finally:
        gcs.close()


# -- both ways in: the browser console's websocket and MAVLink on one session -------------------
def test_console_and_mavlink_see_one_vehicle_and_one_commands_at_a_time(tmp_path):
    pytest.importorskip("websockets")
    import aerialmanip
    from websockets.sync.client import connect as ws_connect
    from aerialmanip.console.server import ConsoleServer

    port = free_udp_port()
    session = LiveSession(record=tmp_path / "rec", quiet=True)
    console = ConsoleServer(session, aerialmanip.load(), port=0, scene=False)
    front = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{port}"])
    console.start()
    front.start()
    session.start()
    machine = front.endpoint.machine
    gcs = GroundStation(port)
    try:
        with ws_connect(f"ws://127.0.0.1:{console.port}/ws", open_timeout=10) as ws:
            _console_then_mavlink_then_console(ws, gcs, machine, front.link)
    finally:
        gcs.close()
        front.stop()
        console.stop()
        session.stop()


def _console_then_mavlink_then_console(ws, gcs, machine, link):
    def ws_next(kind, predicate=lambda m: True, limit=2000):
        for _ in range(limit):
            message = json.loads(ws.recv(timeout=5))
            if message["type"] == kind and predicate(message):
                return message
        raise AssertionError(f"no {kind}")

    client = ws_next("hello")["client"]
    # The console flies east for a while: it is the operator.
    for _ in range(30):
        ws.send(json.dumps({"type": "command", "velocity_W": [1.0, 0.0, 0.0]}))
        time.sleep(0.05)
    assert ws_next("state", lambda m: m["operator"] == client, limit=500)
    let_sim_pass(link, 1.0)  # stale input: the session holds, the vehicle comes to rest
    # Same vehicle on both: MAVLink's local NED position is the console's ENU one.
    local = gcs.latest("LOCAL_POSITION_NED")  # its time_boot_ms is the session's clock
    state = ws_next("state", lambda m: m["t"] >= local.time_boot_ms * 1e-3 - 0.01, limit=5000)
    assert state["p_WB"][0] > 0.1  # it did fly east
    np.testing.assert_allclose([local.y, local.x, -local.z], state["p_WB"], atol=0.05)
    # A MAVLink command (takeoff) takes control; the console's input is then refused.
    assert gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7).result == px4.ACCEPTED
    assert ws_next("state", lambda m: m["operator"] == "mavlink", limit=200)
    ws.send(json.dumps({"type": "command", "velocity_W": [0.5, 0.0, 0.0]}))
    assert "mavlink has control" in ws_next("error")["message"]
    # The console takes it back: MAVLink reports Hold and stops sending setpoints.
    gcs.drain()
    ws.send(json.dumps({"type": "takeover"}))
    text = gcs.conn.recv_match(type="STATUSTEXT", blocking=True, timeout=10.0)  # what QGC shows (reading all along)
    assert text is not None, "no STATUSTEXT within 10 s of the console's takeover"
    assert text.text == f"HOLD: {client} took control" and text.severity == mavlink2.MAV_SEVERITY_WARNING
    assert machine.mode == px4.HOLD and "took control" in machine.events[-1].reason
    heartbeat = gcs.latest("HEARTBEAT")
    assert heartbeat.custom_mode == px4.custom_mode(px4.HOLD)
    time.sleep(0.5)
    assert ws_next("state", lambda m: m["t"] > machine.view.t, limit=5000)["operator"] == client


# -- the command line -------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, problem", [
    (["teleop", "--headless"], "--headless needs a way in"),
    (["teleop", "--headless", "--mavlink", "serial:/dev/ttyS0"], "--mavlink 'serial:/dev/ttyS0': expected px4 or udpin"),
    (["teleop", "--headless", "--mavlink", "udpin:127.0.0.1:99999"], "bad host or port"),
    (["teleop", "--headless", "--mavlink", "px4", "--mavlink-key", "/no/such/key"], "--mavlink-key /no/such/key"),
    (["teleop", "--headless", "--mavlink", "px4", "--mavlink-origin", "95,0,0"], "geodetic origin"),
])
def test_bad_mavlink_input_is_one_line_and_exit_code_2(argv, problem, capsys, tmp_path):
    from aerialmanip.cli import main
    assert main(argv + ["--record", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("aerialmanip teleop: error: ") and problem in err and "\n" not in err


def test_headless_teleop_flies_from_a_ground_station_and_saves_on_ctrl_c(tmp_path):
    import signal
    port, record = free_udp_port(), tmp_path / "rec"
    key_file = tmp_path / "key"
    key_file.write_text(KEY.hex())
    process = subprocess.Popen([sys.executable, "-m", "aerialmanip.cli", "teleop", "--headless", "--mavlink",
                                f"udpout:127.0.0.1:{port}", "--mavlink-key", str(key_file), "--record", str(record)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        gcs = GroundStation(port, key=KEY, wait=60.0)  # the command starts a whole session first
        try:
            assert gcs.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
            # position telemetry starts once the session flies (the endpoint is up before it)
            assert gcs.conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=30) is not None
            first = gcs.latest("LOCAL_POSITION_NED")
            ack = gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)
            assert ack is not None and ack.result == px4.ACCEPTED
            # climbing (NED z up) within 3 s of the vehicle's clock (time_boot_ms); the wall clock only guards a hang
            deadline = time.monotonic() + HANG
            while time.monotonic() < deadline:
                now = gcs.latest("LOCAL_POSITION_NED")
                if now.z < first.z - 0.1:
                    break
                assert now.time_boot_ms - first.time_boot_ms < 3000, "no climb within 3 s of time_boot_ms after NAV_TAKEOFF"
            else:
                raise AssertionError("no climb (hang guard)")
        finally:
            gcs.close()
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    assert "MAVLink: udpout:127.0.0.1:" in out and "signed" in out
    assert (record / "result.npz").exists()
    commands = json.loads((record / "commands.json").read_text())
    entries = commands if isinstance(commands, list) else commands.get("commands", [])
    assert any(c.get("client") == "mavlink" for c in entries)
