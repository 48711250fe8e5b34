"""The mission protocol and the mission executor on their own (no I/O): MAVLink's mission
service (upload with re-requests, download, clear, MAV_MISSION_RESULT on refusal), PX4's
AUTO.MISSION on the flight-mode machine, the geofence and rally points.

The vehicle here follows each position target exactly (a kinematic stand-in), so what is
checked is the logic: item order, acceptance, hold times, jumps, speeds, fence actions.
"""

import math

import numpy as np
import pytest

from aerialmanip.live import mission, px4
from aerialmanip.live.mavlink_link import GeodeticOrigin
from aerialmanip.live.mission import Item, MissionProtocol, Plans

from .test_mavlink_px4 import LOWER, UPPER, view

ORIGIN = GeodeticOrigin()
REL = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
PARTNER = ("link", 255, 190)


def latlon(east: float, north: float) -> tuple[int, int]:
    lat, lon, _ = ORIGIN.geodetic(np.array([east, north, 0.0]))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def waypoint(seq, east, north, alt, hold=0.0, radius=0.0, yaw=math.nan, mission_type=mission.MISSION, command=mission.NAV_WAYPOINT):
    x, y = latlon(east, north)
    return Item(seq, REL, command, 0, 1, hold, radius, 0.0, yaw, x, y, alt, mission_type)


def do(seq, command, *params):
    p = list(params) + [0.0] * (7 - len(params))
    return Item(seq, mission.FRAME_MISSION, command, 0, 1, p[0], p[1], p[2], p[3], int(p[4]), int(p[5]), p[6])


def upload(protocol, items, mission_type=mission.MISSION, now=0.0):
    """A clean upload; the replies in order."""
    replies = protocol.on_count(now, PARTNER, mission_type, len(items))
    for item in items:
        replies += protocol.on_item(now, PARTNER, item)
    return replies


# -- the protocol ---------------------------------------------------------------------------------
def test_upload_requests_each_item_in_turn_then_acks_and_replaces_the_plan():
    plans = Plans()
    items = [waypoint(i, i, 0.0, 2.0) for i in range(3)]
    replies = upload(MissionProtocol(plans), items)
    assert replies == [("request", PARTNER, 0, 0), ("request", PARTNER, 0, 1), ("request", PARTNER, 0, 2), ("ack", PARTNER, 0, 0)]
    assert plans.items[mission.MISSION] == tuple(items) and plans.version[mission.MISSION] == 1


def test_a_lost_item_is_re_requested_after_the_item_timeout_then_the_upload_is_given_up():
    protocol = MissionProtocol(Plans())
    protocol.on_count(0.0, PARTNER, 0, 2)
    assert protocol.poll(mission.ITEM_TIMEOUT * 0.9) == []
    assert protocol.poll(mission.ITEM_TIMEOUT * 1.01) == [("request", PARTNER, 0, 0)]  # re-requested
    protocol.on_item(0.3, PARTNER, waypoint(0, 0.0, 0.0, 2.0))
    t = 0.3
    for _ in range(mission.RETRIES):
        t += mission.ITEM_TIMEOUT * 1.01
        assert protocol.poll(t) == [("request", PARTNER, 0, 1)]
    t += mission.ITEM_TIMEOUT * 1.01
    assert protocol.poll(t) == [("ack", PARTNER, 0, mission.OPERATION_CANCELLED)]
    assert protocol.upload is None and protocol.plans.items[0] == ()


def test_an_out_of_sequence_item_is_dropped_and_the_expected_one_requested_again():
    protocol = MissionProtocol(Plans())
    protocol.on_count(0.0, PARTNER, 0, 3)
    protocol.on_item(0.0, PARTNER, waypoint(0, 0.0, 0.0, 2.0))
    assert protocol.on_item(0.0, PARTNER, waypoint(2, 0.0, 0.0, 2.0)) == [("request", PARTNER, 0, 1)]
    assert protocol.on_item(0.0, PARTNER, waypoint(0, 0.0, 0.0, 2.0)) == []  # a duplicate: ignored
    assert len(protocol.upload.items) == 1


@pytest.mark.parametrize("bad, result", [
    (Item(1, mission.FRAME_MISSION, mission.DO_GRIPPER, param1=1.0, param2=2.0), mission.INVALID_PARAM[2]),  # no such action
    (Item(1, REL, 18), mission.UNSUPPORTED),  # NAV_LOITER_TURNS
    (Item(1, REL, 17), mission.UNSUPPORTED),  # NAV_LOITER_UNLIM
    (Item(1, 1, mission.NAV_WAYPOINT), mission.UNSUPPORTED_FRAME),  # MAV_FRAME_LOCAL_NED
    (Item(1, REL, mission.DO_CHANGE_SPEED, param1=1.0, param2=2.0), mission.UNSUPPORTED_FRAME),  # a DO item in a global frame
    (Item(1, REL, mission.NAV_WAYPOINT, param1=-1.0), mission.INVALID_PARAM[1]),  # negative hold time
    (Item(1, REL, mission.NAV_WAYPOINT, param2=-1.0), mission.INVALID_PARAM[2]),
    (Item(1, REL, mission.NAV_WAYPOINT, x=950_000_000), mission.INVALID_PARAM[5]),
    (Item(1, REL, mission.NAV_WAYPOINT, z=math.nan), mission.INVALID_PARAM[7]),
    (Item(1, mission.FRAME_MISSION, mission.DO_SET_ACTUATOR, param1=1.5), mission.INVALID_PARAM[1]),
    (Item(1, mission.FRAME_MISSION, mission.DO_SET_ACTUATOR, param1=0.5, z=1.0), mission.INVALID_PARAM[7]),
    (Item(1, REL, mission.NAV_WAYPOINT, mission_type=mission.FENCE), mission.ERROR),  # not this upload's type
])
def test_a_bad_item_ends_the_upload_with_its_result_and_keeps_the_old_plan(bad, result):
    plans = Plans()
    protocol = MissionProtocol(plans)
    old = [waypoint(0, 1.0, 1.0, 2.0)]
    upload(protocol, old)
    protocol.on_count(1.0, PARTNER, 0, 3)
    protocol.on_item(1.0, PARTNER, waypoint(0, 0.0, 0.0, 2.0))
    assert protocol.on_item(1.0, PARTNER, bad) == [("ack", PARTNER, 0, result)]
    assert plans.items[0] == tuple(old) and protocol.upload is None
    assert protocol.poll(10.0) == []  # idle: nothing re-requested


def test_plan_checks_jump_targets_fence_vertex_counts_and_space():
    protocol = MissionProtocol(Plans())
    assert upload(protocol, [waypoint(0, 0, 0, 2), do(1, mission.DO_JUMP, 7, 1)])[-1][-1] == mission.INVALID_PARAM[1]
    fence = [waypoint(i, i, 0, 0, command=mission.FENCE_POLYGON_INCLUSION, hold=4.0, mission_type=mission.FENCE) for i in range(3)]
    assert upload(protocol, fence, mission.FENCE)[-1][-1] == mission.INVALID_PARAM[1]  # says 4 vertices, has 3
    assert protocol.on_count(0.0, PARTNER, 0, mission.MAX_ITEMS + 1) == [("ack", PARTNER, 0, mission.NO_SPACE)]
    assert protocol.plans.version == {0: 0, 1: 0, 2: 0}


def test_download_count_items_with_current_flag_clear_all_and_empty_upload():
    plans = Plans()
    protocol = MissionProtocol(plans)
    items = [waypoint(i, i, 0.0, 2.0) for i in range(2)]
    upload(protocol, items)
    rally = [Item(0, REL, mission.RALLY_POINT, x=1, y=1, z=0.0, mission_type=mission.RALLY)]
    assert upload(protocol, rally, mission.RALLY)[-1] == ("ack", PARTNER, mission.RALLY, 0)
    assert protocol.on_request_list(PARTNER, 0) == [("count", PARTNER, 0, 2)]
    assert protocol.on_request(PARTNER, 0, 1, current_seq=1) == [("item", PARTNER, items[1].__class__(**{**items[1].__dict__, "current": 1}))]
    assert protocol.on_request(PARTNER, 0, 0, current_seq=1)[0][2] == items[0]
    assert protocol.on_request(PARTNER, 0, 2) == [("ack", PARTNER, 0, mission.INVALID_SEQUENCE)]
    assert protocol.on_clear_all(PARTNER, mission.MISSION) == [("ack", PARTNER, 0, 0)]
    assert plans.items[0] == () and plans.items[mission.RALLY] == tuple(rally)  # types are independent
    upload(protocol, items)
    assert protocol.on_clear_all(PARTNER, mission.ALL)[0][-1] == 0 and plans.items == {0: (), 1: (), 2: ()}
    upload(protocol, items)
    assert upload(protocol, []) == [("ack", PARTNER, 0, 0)] and plans.items[0] == ()  # count 0: the same as clearing


# -- the geofence ---------------------------------------------------------------------------------
def test_fence_inclusion_polygon_exclusion_circle():
    square = [(-3, -3), (3, -3), (3, 3), (-3, 3)]
    items = [waypoint(i, e, n, 0, hold=4.0, command=mission.FENCE_POLYGON_INCLUSION, mission_type=mission.FENCE)
             for i, (e, n) in enumerate(square)]
    items.append(waypoint(4, 1.0, 1.0, 0, hold=0.5, command=mission.FENCE_CIRCLE_EXCLUSION, mission_type=mission.FENCE))
    assert mission.check_plan(tuple(items)) == mission.ACCEPTED
    fence = mission.Fence.from_items(tuple(items), lambda item: ORIGIN.enu(item.x * 1e-7, item.y * 1e-7, ORIGIN.alt_m))
    assert fence.inside([0.0, 0.0, 5.0]) and fence.inside([2.9, -2.9, 1.0])
    assert not fence.inside([3.1, 0.0, 1.0]) and not fence.inside([1.2, 1.2, 1.0])  # outside the square; in the hole


# -- flying it on the machine ------------------------------------------------------------------------
class Kinematic:
    """The machine with a vehicle that is where its last position target was (ENU, session time t)."""

    def __init__(self, **params):
        self.m = px4.Px4Machine(px4.Parameters(params), LOWER, UPPER, ground_z=0.2, origin=ORIGIN)
        self.p, self.yaw, self.t = np.array([0.0, 0.0, 1.5]), 0.0, 0.0
        self.m.update(0.0, view(t=0.0))
        self.m.take_commands()
        self.arm = None

    def step(self, dt=0.02):
        self.t += dt
        self.m.update(self.t, view(p_W=self.p, yaw=self.yaw, t=self.t))
        for kind, fields in self.m.take_commands():
            if kind == "setpoint" and "position_W" in fields:
                self.p = np.array(fields["position_W"], float)
                self.yaw = fields.get("yaw", self.yaw)
                self.arm = fields.get("arm_target", self.arm)

    def run_until(self, predicate, limit=60.0):
        end = self.t + limit
        while self.t < end:
            if predicate():
                return self.t
            self.step()
        raise AssertionError(f"not within {limit} s of session time: {self.m.events[-3:]}")

    def reached(self):
        return [seq for kind, seq in self.m.mission_reports if kind == "reached"]


def test_mission_flies_waypoints_at_cruise_holds_sets_the_arm_and_completes():
    k = Kinematic()
    k.m.plans.replace(mission.MISSION, [
        waypoint(0, 2.0, 0.0, 1.3),  # 2 m east (relative altitude 1.3 m: z 1.5)
        do(1, mission.DO_SET_ACTUATOR, 0.5, -0.5, math.nan, math.nan, 0, 0, 0.0),
        waypoint(2, 2.0, 3.0, 1.3, hold=1.0, yaw=0.0),  # 3 m north, face north, hold 1 s
        do(3, mission.DO_CHANGE_SPEED, 1, 2.0, -1),
        waypoint(4, 2.0, -1.0, 1.3),  # 4 m south at 2 m/s
    ])
    assert k.m.start_mission(0.0) == px4.ACCEPTED and k.m.mode == px4.MISSION
    t0 = k.t
    t_first = k.run_until(lambda: 0 in k.reached())
    assert t_first - t0 == pytest.approx(2.0 - 0.3, abs=0.12)  # 2 m at MPC_XY_CRUISE 1 m/s, done within NAV_ACC_RAD
    # (tolerances: the kinematic vehicle moves when a target is re-sent, every RESEND_PERIOD 0.1 s)
    t_second = k.run_until(lambda: 2 in k.reached())
    assert 1 in k.reached()
    np.testing.assert_allclose(k.arm, [0.75, -1.0])  # actuators 0.5, -0.5 over the joint ranges
    # the next leg starts where the target was when item 0 was reached (PX4 cuts the corner too)
    leg = math.hypot(2.0 - min(2.0, t_first - t0), 3.0)
    assert t_second - t_first == pytest.approx(leg - 0.3 + 1.0, abs=0.2)  # at 1 m/s, within 0.3 m, then the 1 s hold
    assert k.yaw == pytest.approx(math.pi / 2)  # NED 0 deg is ENU north
    t_third = k.run_until(lambda: 4 in k.reached())
    assert t_third - t_second == pytest.approx((4.0 - 0.3) / 2.0, abs=0.12)
    seq, total, state, mode = k.m.mission_status()
    assert (seq, total, state, mode) == (4, 5, mission.COMPLETE, mission.IN_MISSION_MODE)
    assert k.m.mode == px4.MISSION  # PX4: done, it holds at the last waypoint in AUTO.MISSION


def test_hold_pauses_resume_continues_set_current_and_jump():
    k = Kinematic()
    k.m.plans.replace(mission.MISSION, [waypoint(0, 3.0, 0.0, 1.3), waypoint(1, 0.0, 0.0, 1.3), do(2, mission.DO_JUMP, 0, 1)])
    k.m.start_mission(0.0)
    k.run_until(lambda: k.p[0] > 1.0)
    assert k.m.set_mode(k.t, px4.HOLD) == px4.ACCEPTED
    paused_at = k.m.view.p_W.copy()  # where the machine last saw it
    for _ in range(50):
        k.step()
    np.testing.assert_allclose(k.p, paused_at, atol=1e-9)
    assert k.m.mission_status()[2] == mission.PAUSED and k.m.mission_status()[3] == mission.SUSPENDED
    assert k.m.set_mode(k.t, px4.MISSION) == px4.ACCEPTED  # resume: the same item, from here
    k.run_until(lambda: 0 in k.reached())
    k.run_until(lambda: k.reached().count(0) == 2)  # DO_JUMP back to 0 once
    k.run_until(lambda: k.m.mission_status()[2] == mission.COMPLETE)
    assert k.reached().count(1) == 2 and 2 not in k.reached()
    assert k.m.set_mission_current(k.t, 1) and k.m.mission_status()[0] == 1
    assert not k.m.set_mission_current(k.t, 3)


def test_takeoff_loiter_land_items_then_disarm_and_no_mission_from_the_ground_without_takeoff():
    k = Kinematic(COM_DISARM_LAND=0.5)
    k.m.plans.replace(mission.MISSION, [waypoint(0, 0.0, 0.0, 2.0, command=mission.NAV_TAKEOFF),
                                        waypoint(1, 1.0, 0.0, 2.0, command=mission.NAV_LOITER_TIME, hold=0.5),
                                        Item(2, REL, mission.NAV_LAND)])  # lat, lon 0: land where it is
    assert k.m.start_mission(0.0) == px4.ACCEPTED
    k.run_until(lambda: 0 in k.reached())
    assert k.p[2] == pytest.approx(2.2, abs=0.31)
    k.run_until(lambda: 2 in k.reached())
    assert k.m.landed and k.p[2] == pytest.approx(0.2, abs=1e-6) and k.p[0] == pytest.approx(1.0, abs=0.05)
    k.run_until(lambda: not k.m.armed, limit=2.0)
    k.m.arm(k.t, True)
    k.m.plans.replace(mission.MISSION, [waypoint(0, 1.0, 0.0, 2.0)])
    assert k.m.start_mission(k.t) == px4.DENIED  # from the ground: a takeoff first


def test_rtl_item_returns_to_the_closest_rally_point():
    k = Kinematic()
    k.m.plans.replace(mission.RALLY, [waypoint(0, 4.0, 0.0, 0.0, command=mission.RALLY_POINT, mission_type=mission.RALLY)])
    k.m.plans.replace(mission.MISSION, [waypoint(0, 3.0, 0.0, 1.3), Item(1, mission.FRAME_MISSION, mission.NAV_RETURN_TO_LAUNCH)])
    k.m.start_mission(0.0)
    k.run_until(lambda: k.m.mode == px4.RTL)
    k.run_until(lambda: k.m.landed)
    np.testing.assert_allclose(k.p[:2], [4.0, 0.0], atol=0.05)  # the rally point is closer than home


@pytest.mark.parametrize("action, mode", [(px4.GF_HOLD, px4.HOLD), (px4.GF_RETURN, px4.RTL), (px4.GF_LAND, px4.LAND),
                                          (px4.GF_TERMINATE, px4.LAND), (px4.GF_WARNING, px4.MISSION), (px4.GF_NONE, px4.MISSION)])
def test_geofence_breach_acts_by_gf_action_once(action, mode):
    k = Kinematic(GF_ACTION=action)
    k.m.plans.replace(mission.FENCE, [waypoint(0, 0.0, 0.0, 0.0, hold=2.0, command=mission.FENCE_CIRCLE_INCLUSION,
                                               mission_type=mission.FENCE)])
    k.m.plans.replace(mission.MISSION, [waypoint(0, 4.0, 0.0, 1.3)])
    k.m.start_mission(0.0)
    k.run_until(lambda: k.m.mode != px4.MISSION or k.p[0] > 2.5, limit=10.0)
    assert k.m.mode == mode
    breaches = [e for e in k.m.events if e.reason.startswith("geofence breached")]
    assert len(breaches) == (0 if action == px4.GF_NONE else 1)
    if action == px4.GF_HOLD:
        assert k.p[0] == pytest.approx(2.0, abs=0.05)  # held where it crossed
