"""MAVLink's mission protocol and PX4's mission executor, pure: no sockets, no pymavlink.

Three plans are kept, one per MAV_MISSION_TYPE (mission, fence, rally), each a tuple of
:class:`Item` (MISSION_ITEM_INT's fields).  :class:`MissionProtocol` is the vehicle's
side of https://mavlink.io/en/services/mission.html: upload (MISSION_COUNT, then
MISSION_REQUEST_INT per item, re-requested after ITEM_TIMEOUT up to RETRIES times, then
MISSION_ACK), download (MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT ->
MISSION_ITEM_INT), MISSION_CLEAR_ALL.  An item or a plan we cannot fly ends the upload
with the MAV_MISSION_RESULT that says why, and the stored plan stays as it was (the
protocol's "restore the mission to its previous state").  The protocol returns replies
as tuples for the receiver to encode: ``("request", partner, mission_type, seq)``,
``("ack", partner, mission_type, result)``, ``("count", partner, mission_type, n)``,
``("item", partner, Item)``; ``partner`` is whatever the caller passed (a link and ids).

:class:`MissionRun` flies a mission item by item (PX4's navigator, as far as this vehicle
needs it), on the session's clock (the vehicle's time, as PX4 SITL's lockstep), and
:class:`Fence` is the geofence.  Positions are ENU (W), m; a ``place`` function turns an
item's lat/lon/alt into W (the caller knows the geodetic origin and home).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Callable

import numpy as np

from .. import frames

# MAV_MISSION_TYPE
MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
TYPES = (MISSION, FENCE, RALLY)
# MAV_MISSION_RESULT
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE, INVALID = 0, 1, 2, 3, 4, 5
INVALID_PARAM = {1: 6, 2: 7, 3: 8, 4: 9, 5: 10, 6: 11, 7: 12}
"""MAV_MISSION_INVALID_PARAM1 .. _PARAM7 (5: _PARAM5_X, 6: _PARAM6_Y) by parameter number."""
INVALID_SEQUENCE, DENIED, OPERATION_CANCELLED = 13, 14, 15
# MISSION_CURRENT.mission_state (MISSION_STATE) and .mission_mode
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5
IN_MISSION_MODE, SUSPENDED = 1, 2

# MAV_CMD of the items flown here
NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_JUMP, DO_CHANGE_SPEED, DO_SET_ACTUATOR, DO_GRIPPER = 177, 178, 187, 211
GRIPPER_RELEASE, GRIPPER_GRAB = 0, 1
"""GRIPPER_ACTIONS: DO_GRIPPER's param2."""
FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION = 5001, 5002, 5003, 5004
RALLY_POINT = 5100
# MAV_FRAME: the global frames carry lat/lon (1e-7 deg) and an altitude; MISSION: no place
GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)
"""GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, GLOBAL_TERRAIN_ALT(_INT)."""
AMSL_FRAMES = (0, 5)
FRAME_MISSION = 2

NAV_ITEMS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF)
DO_ITEMS = (DO_JUMP, DO_CHANGE_SPEED, DO_SET_ACTUATOR, DO_GRIPPER)
ITEMS_OF = {
    MISSION: NAV_ITEMS + (NAV_RETURN_TO_LAUNCH,) + DO_ITEMS,
    FENCE: (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION),
    RALLY: (RALLY_POINT,),
}
"""The items each plan may hold; anything else is MAV_MISSION_UNSUPPORTED at upload."""

MAX_ITEMS = 500
"""Items per plan (more: MAV_MISSION_NO_SPACE)."""
ITEM_TIMEOUT = 0.25
"""s without the requested item before it is requested again (the protocol's item timeout)."""
RETRIES = 5
"""Re-requests before the upload is given up (MISSION_ACK OPERATION_CANCELLED)."""


@dataclass(frozen=True)
class Item:
    """One mission item: MISSION_ITEM_INT's fields (x, y: lat, lon in 1e-7 deg in the global frames)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MISSION

    @classmethod
    def from_message(cls, msg) -> "Item":
        """From a MISSION_ITEM_INT (or anything with its field names)."""
        return cls(**{f.name: getattr(msg, f.name, 0) for f in fields(cls)})

    def param(self, number: int) -> float:
        return (self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z)[number - 1]

    @property
    def has_place(self) -> bool:
        """lat and lon given (both 0 means "where the vehicle is", MAVLink's convention)."""
        return self.frame in GLOBAL_FRAMES and not (self.x == 0 and self.y == 0)


def check_item(item: Item, mission_type: int) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that refuses this item."""
    if item.mission_type != mission_type:
        return ERROR
    if item.command not in ITEMS_OF.get(mission_type, ()):
        return UNSUPPORTED
    positional = item.command in NAV_ITEMS or mission_type != MISSION
    if positional and item.frame not in GLOBAL_FRAMES:
        return UNSUPPORTED_FRAME
    if item.command in DO_ITEMS and item.frame != FRAME_MISSION:
        return UNSUPPORTED_FRAME
    if item.command == NAV_RETURN_TO_LAUNCH and item.frame not in GLOBAL_FRAMES + (FRAME_MISSION,):
        return UNSUPPORTED_FRAME
    for number in (1, 2, 3, 4, 7):
        if math.isinf(item.param(number)):
            return INVALID_PARAM[number]
    if positional:
        if abs(item.x) > 900_000_000:
            return INVALID_PARAM[5]
        if abs(item.y) > 1_800_000_000:
            return INVALID_PARAM[6]
        if not math.isfinite(item.z):
            return INVALID_PARAM[7]
    return _check_params(item)


def _check_params(item: Item) -> int:
    """Each item's own parameters (NaN: "default" where MAVLink allows it)."""
    c, p = item.command, item.param
    if c in (NAV_WAYPOINT, NAV_LOITER_TIME) and not p(1) >= 0.0:
        return INVALID_PARAM[1]  # hold / loiter time, s
    if c == NAV_WAYPOINT and p(2) < 0.0:
        return INVALID_PARAM[2]  # acceptance radius, m
    if c in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION) and not (p(1) >= 3 and p(1) == int(p(1))):
        return INVALID_PARAM[1]  # vertex count
    if c in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION) and not p(1) > 0.0:
        return INVALID_PARAM[1]  # radius, m
    if c == DO_CHANGE_SPEED:
        if p(1) not in (0.0, 1.0, 2.0, 3.0):
            return INVALID_PARAM[1]
        if not (p(2) > 0.0 or p(2) in (-1.0, -2.0)):
            return INVALID_PARAM[2]
    if c == DO_SET_ACTUATOR:
        for number in range(1, 7):
            if math.isfinite(p(number)) and not -1.0 <= p(number) <= 1.0:
                return INVALID_PARAM[number]
        if p(7) != 0.0:
            return INVALID_PARAM[7]  # actuator set: only 0 exists
    if c == DO_GRIPPER and p(2) not in (GRIPPER_RELEASE, GRIPPER_GRAB):
        return INVALID_PARAM[2]  # GRIPPER_ACTIONS
    if c == DO_JUMP and not (p(1) >= 0 and p(1) == int(p(1)) and p(2) >= -1 and p(2) == int(p(2))):
        return INVALID_PARAM[1] if not (p(1) >= 0 and p(1) == int(p(1))) else INVALID_PARAM[2]
    return ACCEPTED


def check_plan(items: tuple[Item, ...]) -> int:
    """Checks across items: DO_JUMP targets, fence polygons whose vertices agree on their count."""
    seq = 0
    while seq < len(items):
        item = items[seq]
        if item.command == DO_JUMP and not (0 <= item.param1 < len(items) and int(item.param1) != seq):
            return INVALID_PARAM[1]
        if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            n = int(item.param1)
            group = items[seq:seq + n]
            if len(group) != n or any(v.command != item.command or v.param1 != item.param1 for v in group):
                return INVALID_PARAM[1]
            seq += n
            continue
        seq += 1
    return ACCEPTED


class Plans:
    """The stored plans by mission type; ``version[type]`` counts their replacements."""

    def __init__(self):
        self.items: dict[int, tuple[Item, ...]] = {t: () for t in TYPES}
        self.version: dict[int, int] = {t: 0 for t in TYPES}

    def replace(self, mission_type: int, items) -> None:
        self.items[mission_type] = tuple(replace(item, seq=i) for i, item in enumerate(items))
        self.version[mission_type] += 1


@dataclass
class _Upload:
    partner: object
    mission_type: int
    count: int
    items: list = field(default_factory=list)
    requested_at: float = 0.0
    retries: int = 0


class MissionProtocol:
    """The vehicle's side of the mission protocol over ``plans`` (module doc).  ``now``:
    wall time, s (the protocol's timeouts are the link's)."""

    def __init__(self, plans: Plans):
        self.plans = plans
        self.upload: _Upload | None = None
        self.cancelled = 0
        """Uploads given up after RETRIES re-requests."""

    def on_count(self, now: float, partner, mission_type: int, count: int) -> list[tuple]:
        """MISSION_COUNT: an upload starts (a running one from anyone is replaced, as PX4 does
        for the same partner); 0 clears the plan."""
        self.upload = None
        if mission_type not in TYPES:
            return [("ack", partner, mission_type, UNSUPPORTED)]
        if count > MAX_ITEMS:
            return [("ack", partner, mission_type, NO_SPACE)]
        if count == 0:
            self.plans.replace(mission_type, ())
            return [("ack", partner, mission_type, ACCEPTED)]
        self.upload = _Upload(partner, mission_type, count, requested_at=now)
        return [("request", partner, mission_type, 0)]

    def on_item(self, now: float, partner, item: Item) -> list[tuple]:
        """MISSION_ITEM_INT during an upload: stored if it is the one requested; an
        out-of-sequence item is dropped and the expected one requested again."""
        up = self.upload
        if up is None:
            return [("ack", partner, item.mission_type, DENIED)] if item.seq == 0 else []  # no upload: not ours to take
        expected = len(up.items)
        if item.seq != expected:
            return [("request", up.partner, up.mission_type, expected)] if item.seq > expected else []
        result = check_item(item, up.mission_type)  # (an item of another mission type: MAV_MISSION_ERROR)
        if result != ACCEPTED:
            self.upload = None  # the stored plan stays as it was
            return [("ack", partner, up.mission_type, result)]
        up.items.append(item)
        if len(up.items) < up.count:
            up.requested_at, up.retries = now, 0
            return [("request", up.partner, up.mission_type, len(up.items))]
        self.upload = None
        plan = tuple(up.items)
        result = check_plan(plan)
        if result == ACCEPTED:
            self.plans.replace(up.mission_type, plan)
        return [("ack", partner, up.mission_type, result)]

    def poll(self, now: float) -> list[tuple]:
        """The upload's timeout: re-request the item, or give up after RETRIES."""
        up = self.upload
        if up is None or now - up.requested_at < ITEM_TIMEOUT:
            return []
        if up.retries >= RETRIES:
            self.upload = None
            self.cancelled += 1
            return [("ack", up.partner, up.mission_type, OPERATION_CANCELLED)]
        up.retries += 1
        up.requested_at = now
        return [("request", up.partner, up.mission_type, len(up.items))]

    def on_request_list(self, partner, mission_type: int) -> list[tuple]:
        if mission_type not in TYPES:
            return [("ack", partner, mission_type, UNSUPPORTED)]
        return [("count", partner, mission_type, len(self.plans.items[mission_type]))]

    def on_request(self, partner, mission_type: int, seq: int, current_seq: int = -1) -> list[tuple]:
        """MISSION_REQUEST_INT during a download: the item, ``current`` set on the current one."""
        items = self.plans.items.get(mission_type)
        if items is None:
            return [("ack", partner, mission_type, UNSUPPORTED)]
        if not 0 <= seq < len(items):
            return [("ack", partner, mission_type, INVALID_SEQUENCE)]
        item = items[seq]
        return [("item", partner, replace(item, current=int(mission_type == MISSION and seq == current_seq)))]

    def on_clear_all(self, partner, mission_type: int) -> list[tuple]:
        if mission_type not in TYPES + (ALL,):
            return [("ack", partner, mission_type, UNSUPPORTED)]
        for each in TYPES if mission_type == ALL else (mission_type,):
            self.plans.replace(each, ())
        return [("ack", partner, mission_type, ACCEPTED)]


# -- the geofence -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Fence:
    """Inclusion and exclusion areas, horizontal, in W: polygons (k, 2) m, circles (centre (2,) m, radius m).
    Inside when inside any inclusion area (if there are any) and no exclusion area, as PX4's Geofence."""

    include_polygons: tuple = ()
    exclude_polygons: tuple = ()
    include_circles: tuple = ()
    exclude_circles: tuple = ()

    @classmethod
    def from_items(cls, items: tuple[Item, ...], place: Callable[[Item], np.ndarray]) -> "Fence":
        areas = {FENCE_POLYGON_INCLUSION: [], FENCE_POLYGON_EXCLUSION: [], FENCE_CIRCLE_INCLUSION: [], FENCE_CIRCLE_EXCLUSION: []}
        seq = 0
        while seq < len(items):
            item = items[seq]
            if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
                n = int(item.param1)
                areas[item.command].append(np.array([place(v)[:2] for v in items[seq:seq + n]]))
                seq += n
                continue
            areas[item.command].append((place(item)[:2], float(item.param1)))
            seq += 1
        return cls(tuple(areas[FENCE_POLYGON_INCLUSION]), tuple(areas[FENCE_POLYGON_EXCLUSION]),
                   tuple(areas[FENCE_CIRCLE_INCLUSION]), tuple(areas[FENCE_CIRCLE_EXCLUSION]))

    @property
    def empty(self) -> bool:
        return not (self.include_polygons or self.exclude_polygons or self.include_circles or self.exclude_circles)

    def inside(self, p_W: np.ndarray) -> bool:
        xy = np.asarray(p_W, float)[:2]
        def in_circle(circle):
            return float(np.linalg.norm(xy - circle[0])) <= circle[1]
        included = [in_polygon(xy, poly) for poly in self.include_polygons] + [in_circle(c) for c in self.include_circles]
        if included and not any(included):
            return False
        return not (any(in_polygon(xy, poly) for poly in self.exclude_polygons) or any(in_circle(c) for c in self.exclude_circles))


def in_polygon(xy: np.ndarray, polygon: np.ndarray) -> bool:
    """Point in polygon (k, 2) by ray casting (even-odd rule)."""
    x, y = xy
    inside = False
    for (x1, y1), (x2, y2) in zip(polygon, np.roll(polygon, -1, axis=0)):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


# -- flying a mission -------------------------------------------------------------------------------
def leg_speed(start: np.ndarray, goal: np.ndarray, cruise: float, params) -> float:
    """The speed along a straight leg start -> goal (ENU, m) that flies ``cruise`` m/s
    horizontally (at most MPC_XY_VEL_MAX) with the vertical rate within MPC_Z_VEL_MAX_UP/DN."""
    delta = goal - start
    distance, horizontal, dz = float(np.linalg.norm(delta)), float(np.linalg.norm(delta[:2])), float(delta[2])
    if distance < 1e-9:
        return 1.0
    cruise = min(cruise, params["MPC_XY_VEL_MAX"])
    speed = cruise * distance / horizontal if horizontal > 1e-9 else math.inf
    vertical_max = params["MPC_Z_VEL_MAX_UP"] if dz > 0 else params["MPC_Z_VEL_MAX_DN"]
    if abs(dz) > 1e-9:
        speed = min(speed, vertical_max * distance / abs(dz))
    return speed


@dataclass
class Ramp:
    """A position target moving at a bounded speed from ``start`` to ``goal`` (ENU, m), from time t0 (s)."""

    start: np.ndarray
    goal: np.ndarray
    speed: float
    t0: float

    def at(self, now: float) -> np.ndarray:
        delta = self.goal - self.start
        distance = float(np.linalg.norm(delta))
        if distance < 1e-9:
            return self.goal.copy()
        travelled = min(distance, self.speed * max(0.0, now - self.t0))
        return self.start + delta * (travelled / distance)

    def done(self, now: float) -> bool:
        return self.speed * (now - self.t0) >= float(np.linalg.norm(self.goal - self.start))


@dataclass
class Step:
    """What a mission step asks of the vehicle: fly to ``target_W`` (3,) m facing ``yaw``
    (ENU, rad); ``actuators``: a DO_SET_ACTUATOR's values (or None); ``grab``: a
    DO_GRIPPER's action (True grab, False release, None: none); ``reached``: item
    seqs completed in this step; ``takeoff``/``landing``: the vehicle leaves / descends
    to the ground; ``rtl``: return now (the mission ends)."""

    target_W: np.ndarray | None = None
    yaw: float | None = None
    actuators: list | None = None
    grab: bool | None = None
    reached: list = field(default_factory=list)
    takeoff: bool = False
    landing: bool = False
    rtl: bool = False


class MissionRun:
    """A mission being flown (PX4's navigator in AUTO.MISSION): the current item, its leg,
    the DO_JUMP counters, the cruise speed of DO_CHANGE_SPEED.

    items : the mission.  place(item, p_now_W) -> (3,) W: where an item is (lat/lon 0: the
    horizontal position now).  params : the vehicle's parameters (MPC_XY_CRUISE,
    MPC_TKO_SPEED, MPC_LAND_SPEED, MPC_Z_VEL_MAX_UP/DN, NAV_ACC_RAD, NAV_MC_ALT_RAD).
    ground_z : the ground (W), m.  Times are the session's, s.
    """

    def __init__(self, items: tuple[Item, ...], place: Callable, params, ground_z: float):
        self.items, self.place, self.params, self.ground_z = items, place, params, ground_z
        self.current = 0
        self.state = NOT_STARTED if items else NO_MISSION
        self.cruise: float | None = None
        self._jumps: dict[int, int] = {}
        self._leg: Ramp | None = None
        self._goal: np.ndarray | None = None
        self._arrived_t: float | None = None
        self._phase = ""
        self._yaw: float | None = None
        self._last_target: np.ndarray | None = None

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT: fly to item ``seq`` next (from where the vehicle is)."""
        if not 0 <= seq < len(self.items):
            return False
        self.current = seq
        self._restart_leg()
        if self.state == COMPLETE:
            self.state = NOT_STARTED
        return True

    def restart(self) -> None:
        self.current, self._jumps, self.cruise = 0, {}, None
        self.state = NOT_STARTED if self.items else NO_MISSION
        self._restart_leg()

    def resume(self) -> None:
        """Entering AUTO.MISSION (first time, after a pause): the current item from where it is."""
        if self.state == COMPLETE:
            self.restart()
        self.state = ACTIVE if self.items else NO_MISSION
        self._restart_leg()

    def pause(self) -> None:
        if self.state == ACTIVE:
            self.state = PAUSED

    def _restart_leg(self) -> None:
        self._leg, self._goal, self._arrived_t, self._phase = None, None, None, ""

    # -- the step ----------------------------------------------------------------------------------
    def step(self, t: float, p_W: np.ndarray, yaw: float, landed: bool) -> Step:
        """Advance at session time ``t`` with the vehicle at ``p_W`` heading ``yaw``."""
        out = Step()
        if self._yaw is None:
            self._yaw = yaw
        for _ in range(len(self.items) + 1):  # DO items finish at once: run on to the next nav item
            if self.state != ACTIVE:
                break
            item = self.items[self.current]
            if item.command in (DO_JUMP,):
                self._jump(item)
                continue
            if item.command in (DO_CHANGE_SPEED, DO_SET_ACTUATOR, DO_GRIPPER, NAV_RETURN_TO_LAUNCH):
                self._do(item, out)
                self._complete(out)
                if out.rtl:
                    self.state = COMPLETE
                    return out
                continue
            if not self._fly(item, t, p_W, landed, out):
                break
            self._complete(out)
        if self._last_target is not None:
            out.target_W = self._last_target.copy()
        out.yaw = self._yaw
        return out

    def _complete(self, out: Step) -> None:
        out.reached.append(self.current)
        self._restart_leg()
        if self.current + 1 < len(self.items):
            self.current += 1
        else:
            self.state = COMPLETE  # PX4: hold at the last target, still in AUTO.MISSION

    def _jump(self, item: Item) -> None:
        done = self._jumps.get(item.seq, 0)
        repeat = int(item.param2)
        if repeat < 0 or done < repeat:
            self._jumps[item.seq] = done + 1
            self.current = int(item.param1)
        elif self.current + 1 < len(self.items):
            self.current += 1
        else:
            self.state = COMPLETE
        self._restart_leg()

    def _do(self, item: Item, out: Step) -> None:
        if item.command == DO_CHANGE_SPEED and item.param1 in (0.0, 1.0):  # air or ground speed: the cruise speed
            if item.param2 > 0.0:
                self.cruise = float(item.param2)
            elif item.param2 == -2.0:
                self.cruise = None  # back to MPC_XY_CRUISE
        elif item.command == DO_SET_ACTUATOR:
            out.actuators = [item.param(i) for i in range(1, 7)]
        elif item.command == DO_GRIPPER:
            out.grab = item.param2 == GRIPPER_GRAB
        elif item.command == NAV_RETURN_TO_LAUNCH:
            out.rtl = True

    def _fly(self, item: Item, t: float, p_W: np.ndarray, landed: bool, out: Step) -> bool:
        """Fly a nav item; True when it is complete."""
        if self._leg is None:
            self._start_leg(item, t, p_W, out)
        target = self._leg.at(t)
        self._last_target = target
        goal = self._leg.goal
        horizontal = float(np.linalg.norm(p_W[:2] - goal[:2]))
        vertical = abs(float(p_W[2] - goal[2]))
        if item.command == NAV_TAKEOFF:
            out.takeoff = True
            return vertical <= self.params["NAV_MC_ALT_RAD"] and self._leg.done(t)
        if item.command == NAV_LAND:
            if self._phase == "approach" and self._leg.done(t) and horizontal <= self.params["NAV_ACC_RAD"]:
                self._phase = "descend"
                self._leg = Ramp(target.copy(), np.array([goal[0], goal[1], self.ground_z]), self.params["MPC_LAND_SPEED"], t)
            out.landing = self._phase == "descend"
            return out.landing and landed
        radius = item.param2 if item.command == NAV_WAYPOINT and item.param2 > 0.0 else self.params["NAV_ACC_RAD"]
        if self._arrived_t is None and horizontal <= radius and vertical <= self.params["NAV_MC_ALT_RAD"]:
            self._arrived_t = t
        return self._arrived_t is not None and t - self._arrived_t >= item.param1  # hold / loiter time, s

    def _start_leg(self, item: Item, t: float, p_W: np.ndarray, out: Step) -> None:
        start = p_W.copy() if self._last_target is None else self._last_target.copy()
        goal = np.asarray(self.place(item, p_W), float).copy()
        if item.command == NAV_TAKEOFF:
            goal[:2] = p_W[:2]
            goal[2] = max(goal[2], p_W[2])  # already higher: stay (PX4)
            self._leg = Ramp(start, goal, self.params["MPC_TKO_SPEED"], t)
            return
        if item.command == NAV_LAND:
            if not item.has_place:
                goal[:2] = p_W[:2]
            goal[2] = start[2]  # approach at this altitude, then descend
            self._phase = "approach"
        if item.command == NAV_WAYPOINT and math.isfinite(item.param4):
            self._yaw = frames.yaw_enu_from_ned(math.radians(item.param4))  # param4: NED heading, deg
        self._leg = Ramp(start, goal, self._leg_speed(start, goal), t)

    def _leg_speed(self, start: np.ndarray, goal: np.ndarray) -> float:
        """Cruise horizontally (MPC_XY_CRUISE or DO_CHANGE_SPEED's), the vertical rate within MPC_Z_VEL_MAX_UP/DN."""
        return leg_speed(start, goal, self.cruise if self.cruise is not None else self.params["MPC_XY_CRUISE"], self.params)
