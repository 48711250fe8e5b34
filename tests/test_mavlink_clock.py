"""The vehicle's timers run on the session's simulated time, as PX4 SITL's in lockstep.

The endpoint here flies a session stand-in whose clock runs at a quarter of real time (a
session on a loaded machine): its state is a vehicle hovering at 1.5 m, its time
``QUARTER`` x the wall time since it started.  A real pymavlink ground station flies it
over loopback.  Wall-clock limits are hang guards only.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from aerialmanip.live import px4  # noqa: E402
from aerialmanip.live.mavlink import MavlinkEndpoint  # noqa: E402

from .test_mavlink import GroundStation, free_udp_port, wait_until  # noqa: E402

QUARTER = 0.25
HANG = 30.0


class SlowSession:
    """A SessionPort whose clock runs at QUARTER of the wall clock; it records what it is sent."""

    def __init__(self):
        self.t0 = time.monotonic()
        self.submitted: list[dict] = []
        self.holds = 0

    def state(self) -> dict:
        t = QUARTER * (time.monotonic() - self.t0)
        return {"type": "state", "t": t, "p_WB": [0.0, 0.0, 1.5], "quat_WB": [0.0, 0.0, 0.0, 1.0], "v_W": [0.0] * 3,
                "w_B": [0.0] * 3, "q_arm": [0.0, 0.0], "operator": "mavlink", "mode": "flying"}

    def submit(self, fields: dict) -> None:
        self.submitted.append(fields)

    def hold(self) -> None:
        self.holds += 1

    def takeover(self) -> None:
        pass

    def gripper(self, grab: bool) -> None:
        pass


@pytest.fixture
def slow_vehicle():
    port = free_udp_port()
    session = SlowSession()
    endpoint = MavlinkEndpoint(session, [f"udpout:127.0.0.1:{port}"], np.array([-1.5, -2.3]), np.array([1.5, 2.3]), ground_z=0.2)
    endpoint.start()
    gcs = GroundStation(port)
    assert wait_until(lambda: endpoint.machine.view is not None, timeout=HANG)
    yield endpoint, session, gcs
    gcs.close()
    endpoint.stop()


def test_offboard_loss_is_com_of_loss_t_of_simulated_time(slow_vehicle):
    endpoint, session, gcs = slow_vehicle
    machine = endpoint.machine
    mask = 0b0000_1101_1111_1000  # velocity only (positions, accelerations, yaw, yaw rate ignored)
    for _ in range(5):  # a setpoint stream first, as PX4 wants before Offboard
        gcs.conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, mask, 0, 0, 0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0)
        time.sleep(0.05)
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0).result == px4.ACCEPTED
    last = machine._last_offboard
    # the stream stops: Hold after COM_OF_LOSS_T (1 s) of the session's time, that is 4 s of wall time here
    assert wait_until(lambda: machine.mode == px4.HOLD, timeout=HANG)
    failsafe = [e for e in machine.events if e.reason.startswith("failsafe: offboard")][-1]
    loss = machine.params["COM_OF_LOSS_T"]
    # never early; late by the tick (at a quarter of real time a late tick costs a quarter as much session time)
    assert loss <= failsafe.t - last <= loss + 0.15, failsafe.t - last
    assert session.holds == 1
