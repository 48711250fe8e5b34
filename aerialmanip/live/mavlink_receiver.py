"""MAVLink's receiver for the live vehicle: one handler per message, one per command.

Every message goes through :meth:`Receiver.handle`: garbage and bad signatures are
counted (``BAD_DATA``), then the message is checked for its addressee (MAVLink's routing
rule, PX4's for commands) and for absurd fields, and handed to the flight-mode machine
(:mod:`aerialmanip.live.px4`) in its own terms (ENU, SI).  Every command gets its
COMMAND_ACK, and what it asked for follows the ACK.  The receiver holds no state of its
own: it reads and writes the endpoint's (machine, counters, stream periods).
"""

from __future__ import annotations

import dataclasses
import math
import struct
import time

import numpy as np
import pinocchio as pin

from .. import frames
from . import mission, px4
from .mavlink_link import COMPONENT_ID, SYSTEM_ID, Link
from .mavlink_streams import INT16_MAX, STREAMS, TICK_HZ, autopilot_version

LIMIT_POSITION_M = 1e4
LIMIT_SPEED_M_S = 100.0
LIMIT_ANGLE_RAD = 4.0 * math.pi
LIMIT_RATE_RAD_S = 100.0

MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED = 1, 7, 8, 9
# SET_POSITION_TARGET_LOCAL_NED type_mask bits: a set bit means "ignore this field"
IGNORE_X, IGNORE_Y, IGNORE_Z, IGNORE_VX, IGNORE_VY, IGNORE_VZ = 1, 2, 4, 8, 16, 32
IGNORE_AX, IGNORE_AY, IGNORE_AZ, FORCE_SET, IGNORE_YAW, IGNORE_YAW_RATE = 64, 128, 256, 512, 1024, 2048
IGNORE_POSITION = IGNORE_X | IGNORE_Y | IGNORE_Z
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ
IGNORE_ACCELERATION = IGNORE_AX | IGNORE_AY | IGNORE_AZ

INT32_MAX = 2**31 - 1
"""COMMAND_INT x and y both INT32_MAX: latitude and longitude unset (keep the current)."""

MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 0, 3, 5, 6
MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 10, 11
ALTITUDE_AMSL_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT)
ALTITUDE_ABOVE_HOME_FRAMES = (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                              MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
"""The terrain frames are "above the ground": the ground is flat at home's height here."""
POSITIONAL_COMMANDS = (22, 192, 17, 34, 179)
"""MAV_CMD_NAV_TAKEOFF, DO_REPOSITION, NAV_LOITER_UNLIM, DO_ORBIT, DO_SET_HOME: their x, y, z are a
place, read in the COMMAND_INT's frame."""
BROADCAST_COMMANDS = (519, 520)
"""REQUEST_PROTOCOL_VERSION, REQUEST_AUTOPILOT_CAPABILITIES: PX4 takes them for system 0 too, any component."""
MAV_COMP_ID_MISSIONPLANNER = 190
"""PX4's mission protocol also answers messages for this component."""

class Receiver:
    """The handlers of the endpoint ``endpoint`` (a :class:`~aerialmanip.live.mavlink.MavlinkEndpoint`):
    it uses its ``machine``, ``origin``, ``links``, ``view``, ``dropped`` and ``received``,
    ``telemetry(name)`` and ``set_period(name, s)``."""

    def __init__(self, endpoint):
        self.endpoint = endpoint
        self._mav = endpoint.links[0].conn.mav  # an encoder (any link's: encoding does not depend on it)
        self._replies: list = []

    def handle(self, link: Link, msg) -> None:
        """One message from ``link``: counted, checked, handled (or dropped and counted)."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.endpoint.dropped["bad_signature" if "signature" in reason.lower() else "bad_data"] += 1
            return
        self.endpoint.received[kind] += 1
        if msg.get_srcSystem() == SYSTEM_ID and msg.get_srcComponent() == COMPONENT_ID:
            return  # our own echo (a loopback udp link)
        handler = self._HANDLERS.get(kind)
        if handler is not None and (kind in ("COMMAND_LONG", "COMMAND_INT") or addressed_to_us(msg)):
            handler(self, link, msg)  # (commands: PX4's own rule, in _command)

    def _absurd(self, what: str) -> None:
        self.endpoint.dropped["absurd_" + what] += 1

    def _on_command_long(self, link: Link, msg) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(link, msg, msg.command, params)

    def _on_command_int(self, link: Link, msg) -> None:
        """COMMAND_INT: x, y in 1e-7 deg (both INT32_MAX: unset, NaN); for a command whose
        x, y, z are a place, z is turned into AMSL from the message's frame (COMMAND_LONG's)."""
        unset = msg.x == INT32_MAX and msg.y == INT32_MAX
        params = [msg.param1, msg.param2, msg.param3, msg.param4, math.nan if unset else msg.x * 1e-7,
                  math.nan if unset else msg.y * 1e-7, msg.z]
        result = None
        if msg.command in POSITIONAL_COMMANDS:
            if msg.frame not in ALTITUDE_AMSL_FRAMES + ALTITUDE_ABOVE_HOME_FRAMES:
                result = px4.UNSUPPORTED_MAV_FRAME
            elif msg.frame in ALTITUDE_ABOVE_HOME_FRAMES and math.isfinite(msg.z):
                home_amsl = self._home_amsl()
                if home_amsl is None:
                    result = px4.TEMPORARILY_REJECTED  # no state yet: no home
                else:
                    params[6] = msg.z + home_amsl
        self._command(link, msg, msg.command, params, result)

    def _home_amsl(self) -> float | None:
        home_W = self.endpoint.machine.home_W
        return None if home_W is None else self.endpoint.origin.geodetic(home_W)[2]

    def _command(self, link: Link, msg, command: int, params: list[float], result: int | None = None) -> None:
        """Run a command (or answer ``result`` without running it) and send its COMMAND_ACK."""
        now = self.endpoint.clock()
        self._replies = []
        if not command_for_us(command, msg):
            result = px4.FAILED  # PX4: a command for another system or component is answered, not run
        elif result is not None:
            pass
        elif any(math.isinf(p) for p in params):
            self._absurd("command")
            result = px4.DENIED
        else:
            handler = self._COMMANDS.get(command)
            result = px4.UNSUPPORTED if handler is None else handler(self, link, now, params)
        link.send(link.conn.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        for reply in self._replies:  # what a command asked for follows its ACK
            link.send(reply)
        self._replies = []

    def _on_set_mode(self, link: Link, msg) -> None:
        self.endpoint.machine.set_mode(self.endpoint.clock(), _px4_mode(msg.custom_mode))

    def _on_position_target(self, link: Link, msg) -> None:
        fields = self._setpoint_fields(msg)
        if fields is None:
            return
        self.endpoint.machine.offboard_setpoint(self.endpoint.clock(), fields)

    def _setpoint_fields(self, msg) -> dict | None:
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT -> setpoint fields (ENU); None (counted) if unusable."""
        usable = self._usable_target(msg)
        if usable is None or self.endpoint.view is None:
            return None
        use_position, use_velocity = usable
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            p_NED = self._global_target_ned(msg, use_position)
            if p_NED is None:
                return None
            return target_fields(msg, self.endpoint.view, use_position, use_velocity, p_NED=p_NED)
        return target_fields(msg, self.endpoint.view, use_position, use_velocity)

    def _global_target_ned(self, msg, use_position) -> np.ndarray | None:
        """SET_POSITION_TARGET_GLOBAL_INT's place as a local NED position (m); None (counted) if its
        frame is not a global one or the place is absurd."""
        if not any(use_position):
            return np.zeros(3)
        if msg.coordinate_frame not in ALTITUDE_AMSL_FRAMES + ALTITUDE_ABOVE_HOME_FRAMES:
            self._absurd("frame")
            return None
        if not (abs(msg.lat_int) <= 900_000_000 and abs(msg.lon_int) <= 1_800_000_000 and _bounded([msg.alt], LIMIT_POSITION_M)):
            self._absurd("setpoint")
            return None
        alt = msg.alt
        if msg.coordinate_frame in ALTITUDE_ABOVE_HOME_FRAMES:
            home_amsl = self._home_amsl()
            if home_amsl is None:
                return None
            alt += home_amsl
        p_W = self.endpoint.origin.enu(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt)
        if not _bounded(p_W, LIMIT_POSITION_M):
            self._absurd("setpoint")
            return None
        return frames.ned_from_enu(p_W)

    def _usable_target(self, msg) -> tuple[tuple, tuple] | None:
        """(position used, velocity used), each per axis (x, y, z), of a target whose mask, frame and
        values make sense, as PX4 takes them: x and y of a kind together, every axis with a position
        or a velocity (accelerations and forces cannot be flown here), or a yaw rate alone."""
        mask = msg.type_mask
        use_position = tuple(not mask & bit for bit in (IGNORE_X, IGNORE_Y, IGNORE_Z))
        use_velocity = tuple(not mask & bit for bit in (IGNORE_VX, IGNORE_VY, IGNORE_VZ))
        paired = use_position[0] == use_position[1] and use_velocity[0] == use_velocity[1]
        every_axis = all(p or v for p, v in zip(use_position, use_velocity))
        turn_only = not any(use_position) and not any(use_velocity) and not mask & IGNORE_YAW_RATE
        if not paired or mask & FORCE_SET or not (every_axis or turn_only):
            self._absurd("type_mask")  # PX4's position controller refuses these too
            return None
        local = msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        if local and msg.coordinate_frame not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED,
                                                  MAV_FRAME_BODY_OFFSET_NED):
            self._absurd("frame")
            return None
        if (local and any(use_position) and not _bounded([msg.x, msg.y, msg.z], LIMIT_POSITION_M)) or (
                any(use_velocity) and not _bounded([msg.vx, msg.vy, msg.vz], LIMIT_SPEED_M_S)):
            self._absurd("setpoint")
            return None
        if (not mask & IGNORE_YAW and not _bounded([msg.yaw], LIMIT_ANGLE_RAD)) or (
                not mask & IGNORE_YAW_RATE and not _bounded([msg.yaw_rate], LIMIT_RATE_RAD_S)):
            self._absurd("yaw")
            return None
        return use_position, use_velocity

    def _on_manual_control(self, link: Link, msg) -> None:
        axes = []
        for value in (msg.x, msg.y, msg.z, msg.r):
            if value == INT16_MAX:
                value = 0 if len(axes) != 2 else 500  # axis absent (MAVLink): centred
            if not -1000 <= value <= 1000:
                self._absurd("manual_control")
                return
            axes.append(value / 1000.0)
        forward, right, throttle, yaw_right = axes
        # PX4 maps z 0..1000 to throttle -1..1, centre 500: the climb-rate stick of Position mode
        up = 2.0 * throttle - 1.0
        dead = 0.05
        sticks = [0.0 if abs(a) < dead else a for a in (forward, right, up, yaw_right)]
        self.endpoint.machine.manual_control(self.endpoint.clock(), *sticks)

    def _on_param_request_list(self, link: Link, msg) -> None:
        names = self.endpoint.machine.params.names()
        for index, name in enumerate(names):
            link.send(self._param_value(name, index))

    def _on_param_request_read(self, link: Link, msg) -> None:
        names = self.endpoint.machine.params.names()
        name = _param_name(msg.param_id) if msg.param_index < 0 else (names[msg.param_index] if msg.param_index < len(names) else None)
        if name in names:
            link.send(self._param_value(name, names.index(name)))

    def _on_param_set(self, link: Link, msg) -> None:
        name = _param_name(msg.param_id)
        params = self.endpoint.machine.params
        if name not in params.specs:
            self._absurd("param")
            return
        value = _decode_param(msg.param_value, params.specs[name].is_int)
        if not params.set(name, value):
            self._absurd("param")  # the echo carries the unchanged value: the protocol's refusal
        names = params.names()
        for each in self.endpoint.links:
            each.send(self._param_value(name, names.index(name)))

    def _param_value(self, name: str, index: int):
        params = self.endpoint.machine.params
        spec = params.specs[name]
        kind = 6 if spec.is_int else 9  # MAV_PARAM_TYPE_INT32 / REAL32
        return self._mav.param_value_encode(name.encode(), _encode_param(params[name], spec.is_int), kind, len(params.names()), index)

    # -- the mission protocol (aerialmanip.live.mission holds it; here: the wire) --------------------
    def _partner(self, link: Link, msg) -> tuple:
        return (link, msg.get_srcSystem(), msg.get_srcComponent())

    def send_mission(self, replies: list[tuple]) -> None:
        """Encode and send the mission protocol's replies, each to the link and ids it names."""
        for kind, (link, system, component), *rest in replies:
            mav = link.conn.mav
            if kind == "item":
                i = rest[0]
                message = mav.mission_item_int_encode(system, component, i.seq, i.frame, i.command, i.current, i.autocontinue,
                                                      i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z, i.mission_type)
            else:
                mission_type, value = rest
                encoder = {"request": mav.mission_request_int_encode, "ack": mav.mission_ack_encode, "count": mav.mission_count_encode}[kind]
                message = encoder(system, component, value, mission_type)
            link.send(message)

    def _on_mission_count(self, link: Link, msg) -> None:
        self.send_mission(self.endpoint.missions.on_count(time.monotonic(), self._partner(link, msg), _mission_type(msg), msg.count))

    def _on_mission_item_int(self, link: Link, msg) -> None:
        self.send_mission(self.endpoint.missions.on_item(time.monotonic(), self._partner(link, msg), mission.Item.from_message(msg)))

    def _on_mission_item(self, link: Link, msg) -> None:
        """The deprecated MISSION_ITEM (float lat/lon in deg): taken as its MISSION_ITEM_INT."""
        item = mission.Item.from_message(msg)
        if msg.frame in mission.GLOBAL_FRAMES and math.isfinite(msg.x) and math.isfinite(msg.y) and abs(msg.x) <= 90 and abs(msg.y) <= 180:
            item = dataclasses.replace(item, x=int(round(msg.x * 1e7)), y=int(round(msg.y * 1e7)))
        elif not (math.isfinite(msg.x) and math.isfinite(msg.y) and abs(msg.x) < 2**31 and abs(msg.y) < 2**31):
            item = dataclasses.replace(item, x=2**31 - 1, y=2**31 - 1)  # refused by the item check as out of range
        else:
            item = dataclasses.replace(item, x=int(msg.x), y=int(msg.y))
        self.send_mission(self.endpoint.missions.on_item(time.monotonic(), self._partner(link, msg), item))

    def _on_mission_request_list(self, link: Link, msg) -> None:
        self.send_mission(self.endpoint.missions.on_request_list(self._partner(link, msg), _mission_type(msg)))

    def _on_mission_request_item(self, link: Link, msg) -> None:
        """MISSION_REQUEST_INT, and the deprecated MISSION_REQUEST answered alike (with MISSION_ITEM_INT, as the protocol says)."""
        current = self.endpoint.machine.mission_run().current
        self.send_mission(self.endpoint.missions.on_request(self._partner(link, msg), _mission_type(msg), msg.seq, current))

    def _on_mission_clear_all(self, link: Link, msg) -> None:
        self.send_mission(self.endpoint.missions.on_clear_all(self._partner(link, msg), _mission_type(msg)))

    def _on_mission_set_current(self, link: Link, msg) -> None:
        if not self.endpoint.machine.set_mission_current(self.endpoint.clock(), msg.seq):
            self.endpoint.broadcast_text(3, f"MISSION: no item {msg.seq} to set current")  # MAV_SEVERITY_ERROR, as the protocol says

    def _on_setup_signing(self, link: Link, msg) -> None:
        """SETUP_SIGNING from a ground station: the signing key of every link from now on (the
        vehicle has one key, as PX4), all zeros: signing off.  While signing is on, only a
        SETUP_SIGNING signed with the present key gets here (unsigned input is dropped)."""
        key = bytes(msg.secret_key)
        self.endpoint.set_signing_key(key if any(key) else None, msg.initial_timestamp)

    def _on_timesync(self, link: Link, msg) -> None:
        if msg.tc1 == 0:
            link.send(link.conn.mav.timesync_encode(time.monotonic_ns(), msg.ts1))

    _HANDLERS = {
        "COMMAND_LONG": _on_command_long,
        "COMMAND_INT": _on_command_int,
        "SET_MODE": _on_set_mode,
        "SET_POSITION_TARGET_LOCAL_NED": _on_position_target,
        "SET_POSITION_TARGET_GLOBAL_INT": _on_position_target,
        "MANUAL_CONTROL": _on_manual_control,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission_request_list,
        "MISSION_COUNT": _on_mission_count,
        "MISSION_ITEM_INT": _on_mission_item_int,
        "MISSION_ITEM": _on_mission_item,
        "MISSION_CLEAR_ALL": _on_mission_clear_all,
        "MISSION_REQUEST_INT": _on_mission_request_item,
        "MISSION_REQUEST": _on_mission_request_item,
        "MISSION_SET_CURRENT": _on_mission_set_current,
        "TIMESYNC": _on_timesync,
        "SETUP_SIGNING": _on_setup_signing,
    }

    # -- commands (MAV_CMD_*): each returns a MAV_RESULT --------------------------------------------
    def _cmd_arm(self, link, now, p) -> int:
        if math.isnan(p[0]) or p[0] not in (0.0, 1.0):
            return px4.DENIED
        return self.endpoint.machine.arm(now, p[0] == 1.0)

    def _cmd_takeoff(self, link, now, p) -> int:
        # param7: altitude AMSL (NaN: MIS_TAKEOFF_ALT above home)
        home_amsl = self._home_amsl()
        if home_amsl is None:
            return px4.TEMPORARILY_REJECTED
        return self.endpoint.machine.takeoff(now, p[6] - home_amsl if math.isfinite(p[6]) else math.nan)

    def _cmd_land(self, link, now, p) -> int:
        return self.endpoint.machine.land(now)

    def _cmd_rtl(self, link, now, p) -> int:
        return self.endpoint.machine.rtl(now)

    def _cmd_set_mode(self, link, now, p) -> int:
        if math.isnan(p[1]):
            return px4.DENIED
        sub = 0 if math.isnan(p[2]) else int(p[2])
        return self.endpoint.machine.set_mode(now, (int(p[1]), sub))

    def _cmd_set_actuator(self, link, now, p) -> int:
        if math.isfinite(p[6]) and p[6] != 0.0:
            return px4.UNSUPPORTED  # only actuator set 0 (actuators 1..6) exists
        return self.endpoint.machine.set_arm_target(now, p[:6])

    def _cmd_message_interval(self, link, now, p) -> int:
        name = _message_name(p[0])
        if name not in STREAMS or math.isnan(p[1]):
            return px4.UNSUPPORTED if name not in STREAMS else px4.DENIED
        interval_us = p[1]
        if interval_us == 0:
            period = STREAMS[name].default_period
        elif interval_us < 0:
            period = math.inf
        else:
            period = max(interval_us * 1e-6, 1.0 / TICK_HZ)
        self.endpoint.set_period(name, period)
        return px4.ACCEPTED

    def _cmd_get_message_interval(self, link, now, p) -> int:
        """MAV_CMD_GET_MESSAGE_INTERVAL: MESSAGE_INTERVAL follows, in us (-1: not streamed; 0: no such stream)."""
        if not math.isfinite(p[0]) or p[0] < 0:
            return px4.DENIED
        name = _message_name(p[0])
        period = self.endpoint.periods.get(name)
        interval = 0 if period is None else -1 if period == math.inf else int(round(period * 1e6))
        self._replies.append(link.conn.mav.message_interval_encode(int(p[0]), interval))
        return px4.ACCEPTED

    def _cmd_request_message(self, link, now, p) -> int:
        name = _message_name(p[0])
        if name == "AUTOPILOT_VERSION":
            self._replies.append(autopilot_version(link.conn.mav))
            return px4.ACCEPTED
        if name in STREAMS:
            message = self.endpoint.telemetry(name)
            if message is None:
                return px4.FAILED  # nothing to send: no state yet, or not this vehicle's (HIGHRES_IMU on the truth)
            for each in message if isinstance(message, list) else [message]:
                if each is not None:
                    self._replies.append(each)
            return px4.ACCEPTED
        return px4.UNSUPPORTED  # PROTOCOL_VERSION, COMPONENT_INFORMATION, AVAILABLE_MODES, ...

    def _cmd_autopilot_capabilities(self, link, now, p) -> int:
        self._replies.append(autopilot_version(link.conn.mav))
        return px4.ACCEPTED

    def _cmd_get_home(self, link, now, p) -> int:
        message = self.endpoint.telemetry("HOME_POSITION")
        if message is None:
            return px4.TEMPORARILY_REJECTED
        self._replies.append(message)
        return px4.ACCEPTED

    def _cmd_reposition(self, link, now, p) -> int:
        """MAV_CMD_DO_REPOSITION (QGC's "go to"): lat, lon (deg), alt AMSL; NaN keeps the current.
        param1 the ground speed, m/s (-1 or NaN: DO_CHANGE_SPEED's or MPC_XY_CRUISE); param4 the
        heading, NED yaw in rad as PX4 reads it (and MAVSDK sends it); NaN keeps it."""
        machine = self.endpoint.machine
        if machine.view is None or not machine.armed or machine.landed:
            return px4.DENIED
        goal = self._place(p)
        if goal is None or (math.isfinite(p[3]) and not _bounded([p[3]], LIMIT_ANGLE_RAD)):
            return px4.DENIED
        yaw = frames.yaw_enu_from_ned(p[3]) if math.isfinite(p[3]) else None
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0.0 else None
        return machine.go_to(now, goal, yaw, speed)

    def _cmd_gripper(self, link, now, p) -> int:
        """MAV_CMD_DO_GRIPPER: param1 the gripper (any: there is one), param2 GRIPPER_ACTIONS (0 release, 1 grab)."""
        if p[1] not in (mission.GRIPPER_RELEASE, mission.GRIPPER_GRAB):
            return px4.DENIED
        return self.endpoint.machine.gripper(now, p[1] == mission.GRIPPER_GRAB)

    def _place(self, p) -> np.ndarray | None:
        """The place of a command's params 5, 6, 7 (lat, lon deg, alt AMSL; NaN: the vehicle's), W (3,) m;
        None if out of bounds or there is no state yet."""
        view = self.endpoint.machine.view
        if view is None:
            return None
        lat, lon, alt = self.endpoint.origin.geodetic(view.p_W)
        goal = self.endpoint.origin.enu(p[4] if math.isfinite(p[4]) else lat, p[5] if math.isfinite(p[5]) else lon,
                                        p[6] if math.isfinite(p[6]) else alt)
        return goal if _bounded(goal, LIMIT_POSITION_M) else None

    def _cmd_change_speed(self, link, now, p) -> int:
        """MAV_CMD_DO_CHANGE_SPEED: param1 speed type, param2 speed m/s (-1 keep, -2 default); param3 throttle: not used."""
        return self.endpoint.machine.change_speed(now, p[0], p[1])

    def _cmd_set_home(self, link, now, p) -> int:
        """MAV_CMD_DO_SET_HOME: param1 1 where the vehicle is, else params 5-7; HOME_POSITION follows."""
        if p[0] == 1.0:
            home = None
        elif not (math.isfinite(p[4]) and math.isfinite(p[5]) and math.isfinite(p[6])):
            return px4.DENIED
        else:
            home = self._place(p)
            if home is None:
                return px4.DENIED
        result = self.endpoint.machine.set_home(now, home)
        if result == px4.ACCEPTED:
            message = self.endpoint.telemetry("HOME_POSITION")
            if message is not None:
                self.endpoint.broadcast(message)  # PX4 sends the new home at once
        return result

    def _cmd_condition_yaw(self, link, now, p) -> int:
        """MAV_CMD_CONDITION_YAW: param1 angle deg, param2 rate deg/s, param3 direction (-1, 0, 1), param4 1 relative."""
        return self.endpoint.machine.condition_yaw(now, p[0], p[1], 0.0 if math.isnan(p[2]) else p[2], p[3] == 1.0)

    def _cmd_orbit(self, link, now, p) -> int:
        """MAV_CMD_DO_ORBIT: param1 radius m (+ clockwise), param2 speed m/s (NaN default), param3 yaw behaviour
        (NaN: 0, face the centre), param4 orbits (not used: for ever, as PX4), params 5-7 the centre (NaN: here)."""
        centre = self._place(p)
        if centre is None or not math.isfinite(p[0]):
            return px4.DENIED
        behaviour = 0 if math.isnan(p[2]) else int(p[2]) if p[2] == int(p[2]) else -1
        return self.endpoint.machine.orbit(now, centre, p[0], p[1], behaviour)

    def _cmd_loiter_unlimited(self, link, now, p) -> int:
        """MAV_CMD_NAV_LOITER_UNLIM: fly to params 5-7 (NaN: here) and hold; param4 the heading, NED deg (NaN: keep);
        param3 (radius) is fixed-wing only."""
        goal = self._place(p)
        if goal is None or (math.isfinite(p[3]) and abs(p[3]) > 360.0):
            return px4.DENIED
        yaw = frames.yaw_enu_from_ned(math.radians(p[3])) if math.isfinite(p[3]) else None
        return self.endpoint.machine.go_to(now, goal, yaw, reason="loiter")

    def _cmd_pause_continue(self, link, now, p) -> int:
        """MAV_CMD_DO_PAUSE_CONTINUE: param1 0 pause (hold), 1 continue."""
        if p[0] not in (0.0, 1.0):
            return px4.DENIED
        return self.endpoint.machine.pause(now, p[0] == 0.0)

    def _cmd_mission_start(self, link, now, p) -> int:
        """MAV_CMD_MISSION_START: param1 the first item (NaN: the current one); param2 (last item) is not used, as in PX4."""
        first = int(p[0]) if math.isfinite(p[0]) and p[0] >= 0 else None
        return self.endpoint.machine.start_mission(now, first)

    def _cmd_set_mission_current(self, link, now, p) -> int:
        """MAV_CMD_DO_SET_MISSION_CURRENT: param1 the item (-1: keep), param2 1: reset the mission (jump counters)."""
        machine = self.endpoint.machine
        if p[1] == 1.0:
            machine.mission_run().restart()
        seq = int(p[0]) if math.isfinite(p[0]) else -1
        if seq == -1 or machine.set_mission_current(now, seq):
            return px4.ACCEPTED
        self.endpoint.broadcast_text(3, f"MISSION: no item {seq} to set current")
        return px4.DENIED

    _COMMANDS = {
        400: _cmd_arm,  # MAV_CMD_COMPONENT_ARM_DISARM
        22: _cmd_takeoff,  # MAV_CMD_NAV_TAKEOFF
        21: _cmd_land,  # MAV_CMD_NAV_LAND
        20: _cmd_rtl,  # MAV_CMD_NAV_RETURN_TO_LAUNCH
        176: _cmd_set_mode,  # MAV_CMD_DO_SET_MODE
        187: _cmd_set_actuator,  # MAV_CMD_DO_SET_ACTUATOR
        192: _cmd_reposition,  # MAV_CMD_DO_REPOSITION
        178: _cmd_change_speed,  # MAV_CMD_DO_CHANGE_SPEED
        179: _cmd_set_home,  # MAV_CMD_DO_SET_HOME
        115: _cmd_condition_yaw,  # MAV_CMD_CONDITION_YAW
        34: _cmd_orbit,  # MAV_CMD_DO_ORBIT
        17: _cmd_loiter_unlimited,  # MAV_CMD_NAV_LOITER_UNLIM
        193: _cmd_pause_continue,  # MAV_CMD_DO_PAUSE_CONTINUE
        211: _cmd_gripper,  # MAV_CMD_DO_GRIPPER
        224: _cmd_set_mission_current,  # MAV_CMD_DO_SET_MISSION_CURRENT
        300: _cmd_mission_start,  # MAV_CMD_MISSION_START
        410: _cmd_get_home,  # MAV_CMD_GET_HOME_POSITION
        510: _cmd_get_message_interval,  # MAV_CMD_GET_MESSAGE_INTERVAL
        511: _cmd_message_interval,  # MAV_CMD_SET_MESSAGE_INTERVAL
        512: _cmd_request_message,  # MAV_CMD_REQUEST_MESSAGE
        520: _cmd_autopilot_capabilities,  # MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    }



def target_fields(msg, view: px4.VehicleView, use_position, use_velocity, p_NED: np.ndarray | None = None) -> dict:
    """A checked position target as setpoint fields (ENU, SI).  use_position, use_velocity: per
    axis (x, y, z) or one bool for all three.  p_NED: the target's position already local
    (SET_POSITION_TARGET_GLOBAL_INT's; None: the message's x, y, z in its frame).

    MAVLink's frames: LOCAL_NED absolute; LOCAL_OFFSET_NED positions relative to the
    vehicle; BODY_NED positions as LOCAL_NED, velocities along the heading (x forward,
    y right); BODY_OFFSET_NED both along the heading, positions relative to the vehicle;
    the global frames: velocities NED.  Every axis a position: ``position_W``; none:
    ``velocity_W``; some (velocity x, y with position z, or the converse): ``mixed`` with
    both, NaN where the axis is the other kind's (the machine flies them).
    """
    use_position = np.broadcast_to(np.asarray(use_position, bool), 3)
    use_velocity = np.broadcast_to(np.asarray(use_velocity, bool), 3)
    frame = msg.coordinate_frame
    R_heading = pin.rpy.rpyToMatrix(0.0, 0.0, frames.yaw_ned_from_enu(view.yaw))
    fields: dict = {}
    if p_NED is None:
        p_NED = np.array([msg.x, msg.y, msg.z], float)
        if frame == MAV_FRAME_BODY_OFFSET_NED:
            p_NED = R_heading @ p_NED
        if frame in (MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_OFFSET_NED):
            p_NED = p_NED + frames.ned_from_enu(view.p_W)
    v_NED = np.array([msg.vx, msg.vy, msg.vz], float)
    if frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
        v_NED = R_heading @ v_NED
    if use_position.all():  # (with a position, PX4's velocity is a feed-forward: the target rules)
        fields["position_W"] = frames.enu_from_ned(p_NED)
    elif not use_position.any():
        fields["velocity_W"] = frames.enu_from_ned(v_NED) if use_velocity.any() else np.zeros(3)  # none: turn on the spot
    else:
        fields["mixed"] = True
        fields["position_W"] = np.where(use_position, frames.enu_from_ned(p_NED), np.nan)
        fields["velocity_W"] = np.where(use_position, np.nan, frames.enu_from_ned(v_NED))
    if not msg.type_mask & IGNORE_YAW:
        fields["yaw"] = frames.yaw_enu_from_ned(msg.yaw)
    elif not msg.type_mask & IGNORE_YAW_RATE:
        fields["yaw_rate"] = -float(msg.yaw_rate)  # NED yaw rate is about down
    return fields


def addressed_to_us(msg) -> bool:
    """MAVLink routing for a message that is not a command: for every system (target 0) or
    ours, and then every component (0) or ours; MANUAL_CONTROL names its system ``target``;
    PX4's mission protocol also takes the mission planner's component."""
    system = msg.target if msg.get_type() == "MANUAL_CONTROL" else getattr(msg, "target_system", 0)
    if system == 0:
        return True
    components = (0, COMPONENT_ID, MAV_COMP_ID_MISSIONPLANNER) if msg.get_type().startswith("MISSION_") else (0, COMPONENT_ID)
    return system == SYSTEM_ID and getattr(msg, "target_component", 0) in components


def command_for_us(command: int, msg) -> bool:
    """PX4's evaluate_target_ok: this system and component 0 or ours; a few requests also
    for system 0 and any component."""
    if command in BROADCAST_COMMANDS:
        return msg.target_system in (0, SYSTEM_ID)
    return msg.target_system == SYSTEM_ID and msg.target_component in (0, COMPONENT_ID)


def _mission_type(msg) -> int:
    return getattr(msg, "mission_type", mission.MISSION)  # a MAVLink 1 message: the flight plan


def _px4_mode(custom: int) -> tuple[int, int]:
    return ((custom >> 16) & 0xFF, (custom >> 24) & 0xFF)


def _message_name(message_id: float) -> str | None:
    if not math.isfinite(message_id):
        return None
    from pymavlink.dialects.v20 import common
    cls = common.mavlink_map.get(int(message_id))
    return None if cls is None else cls.msgname


def _param_name(param_id) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return param_id.split("\x00", 1)[0]


def _encode_param(value: float, is_int: bool) -> float:
    """PX4's byte-wise encoding: an INT32 travels as the float with the same four bytes."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0] if is_int else float(value)


def _decode_param(value: float, is_int: bool) -> float:
    if not is_int:
        return float(value)
    return float(struct.unpack("<i", struct.pack("<f", value))[0])


def _bounded(values, limit: float) -> bool:
    array = np.asarray(values, float)
    return bool(np.all(np.isfinite(array)) and np.all(np.abs(array) <= limit))


