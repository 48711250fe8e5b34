"""MAVLink in a world scenario (docs/world.md): the vehicle stands on the ground, takes off,
lands on its feet and reports its landed state from contact; DO_GRIPPER holds an object.

Live sessions of the world scenarios (their own processes; the contact plant runs slower
than real time on a loaded machine), a real pymavlink ground station on loopback.  Waits
are judged on the session's simulated time; wall-clock limits are only hang guards.
"""

from __future__ import annotations

import math

import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from aerialmanip.live import px4  # noqa: E402
from aerialmanip.live.mavlink import MavlinkFrontEnd  # noqa: E402
from aerialmanip.live.session import LiveSession  # noqa: E402
from aerialmanip.scenarios import world  # noqa: E402
from aerialmanip.sim.scenario import InitialState  # noqa: E402

from .test_mavlink import GroundStation, free_udp_port, wait_sim, wait_until  # noqa: E402

HANG = 120.0  # s of wall clock for a session to start: a hang guard only


def fly(scenario, tmp_path, params=None):
    port = free_udp_port()
    session = LiveSession(scenario, record=tmp_path / "rec", quiet=True)
    front = MavlinkFrontEnd(session, urls=[f"udpout:127.0.0.1:{port}"], params=params)
    session.start()
    front.start()
    gcs = GroundStation(port, wait=HANG)
    assert wait_until(lambda: front.link.state() is not None and front.endpoint.machine.view is not None, timeout=HANG)
    return session, front, gcs


def relative_command(gcs, command: int, z: float, params=(0.0, 0.0, 0.0, math.nan)):
    """COMMAND_INT in GLOBAL_RELATIVE_ALT_INT, lat/lon unset (INT32_MAX): its COMMAND_ACK."""
    gcs.drain()
    gcs.conn.mav.command_int_send(1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 0, *params,
                                  2**31 - 1, 2**31 - 1, z)
    ack = gcs.conn.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={command}", blocking=True, timeout=5.0)
    assert ack is not None, f"no COMMAND_ACK for {command}"
    return ack


def test_ground_takeoff_stands_takes_off_lands_on_its_feet_and_reports_contact(tmp_path):
    session, front, gcs = fly(world.ground_takeoff(), tmp_path, params={"COM_DISARM_LAND": 0.5})
    machine, link = front.endpoint.machine, front.link
    try:
        # standing, disarmed, on the ground: the contact says so
        wait_sim(link, lambda: link.state()["landed"], 1.0, "the feet carrying the vehicle at the start")
        assert machine.landed and not machine.armed
        assert gcs.latest("EXTENDED_SYS_STATE").landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
        assert gcs.latest("GLOBAL_POSITION_INT").relative_alt == pytest.approx(0, abs=30)  # mm: on the ground
        assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == px4.ACCEPTED
        assert relative_command(gcs, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.6).result == px4.ACCEPTED
        wait_sim(link, lambda: not link.state()["landed"], 1.0, "lift-off (the contact let go)")
        wait_sim(link, lambda: machine.mode == px4.HOLD, 0.6 / machine.params["MPC_TKO_SPEED"] + 2.0, "takeoff done")
        assert gcs.latest("EXTENDED_SYS_STATE").landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR
        assert machine.height() == pytest.approx(0.6, abs=0.1)
        assert gcs.command(mavlink2.MAV_CMD_NAV_LAND).result == px4.ACCEPTED
        wait_sim(link, lambda: machine.landed, 0.6 / machine.params["MPC_LAND_SPEED"] + 2.0, "landed (contact)")
        assert link.state()["landed"], "landed without the feet carrying the vehicle"
        landed = [e for e in machine.events if e.reason == "landed"][-1]
        wait_sim(link, lambda: not machine.armed, 1.5, "auto-disarm after COM_DISARM_LAND")
        disarmed = machine.events[-1]
        # on the session's time: never early, late by the tick (more on a loaded machine)
        assert "COM_DISARM_LAND" in disarmed.reason and 0.5 <= disarmed.t - landed.t < 0.5 + 0.3
        assert gcs.latest("EXTENDED_SYS_STATE").landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
        assert link.state()["landed"]
    finally:
        gcs.close()
        front.stop()
        session.stop()


def test_do_gripper_holds_the_box_while_climbing_then_releases_it(tmp_path):
    # pick-and-place, started hovering with the tool tip just above the box on the table
    base = world.pick_and_place()
    tip = world.ARM_DOWN_REACH
    grasp_at = (world.BOX_AT[0] - tip[0], world.BOX_AT[1] - tip[1], world.TABLE_TOP + world.BOX_EDGE + 0.016 - tip[2])
    scenario = base.replace(initial=InitialState(p_WB=grasp_at, q_arm=(0.0, 0.0)))
    session, front, gcs = fly(scenario, tmp_path)
    machine, link = front.endpoint.machine, front.link
    try:
        assert machine.armed and not machine.landed  # hovering
        ack = gcs.command(mavlink2.MAV_CMD_DO_GRIPPER, 1, mavlink2.GRIPPER_ACTION_GRAB)
        assert ack.result == px4.ACCEPTED
        wait_sim(link, lambda: link.state()["held"] == "box", 0.5, "the gripper holding the box")
        # climb 0.3 m (a reposition, altitude only): the box comes along
        z0 = link.state()["p_WB"][2]
        assert relative_command(gcs, mavlink2.MAV_CMD_DO_REPOSITION, machine.height() + 0.3,
                                params=(-1.0, 0.0, 0.0, math.nan)).result == px4.ACCEPTED
        wait_sim(link, lambda: link.state()["p_WB"][2] > z0 + 0.25, 3.0, "the climb with the box")
        assert link.state()["held"] == "box"
        assert gcs.command(mavlink2.MAV_CMD_DO_GRIPPER, 1, mavlink2.GRIPPER_ACTION_RELEASE).result == px4.ACCEPTED
        wait_sim(link, lambda: link.state()["held"] is None, 0.5, "the box let go")
        assert gcs.command(mavlink2.MAV_CMD_DO_GRIPPER, 1, 7).result == px4.DENIED  # no such GRIPPER_ACTIONS
    finally:
        gcs.close()
        front.stop()
        session.stop()
