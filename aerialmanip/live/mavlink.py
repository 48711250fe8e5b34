"""The MAVLink endpoint: aerialmanip's live vehicle, seen from the wire as a PX4 SITL drone.

QGroundControl, MAVSDK and pymavlink programs fly the live session through it with no
code of ours.  It is a front end of the live session (``docs/mavlink.md``,
``commands-spec``): it reads the session's state broadcast for telemetry and turns
MAVLink input, through the PX4-like state machine of :mod:`aerialmanip.live.px4`, into
setpoints for the session.  It talks to the session only through a :class:`SessionPort`.

Wire: MAVLink 2 (pymavlink), system 1 component 1 (autopilot), NED world / FRD body
(:mod:`aerialmanip.frames` converts), global positions from a geodetic origin through
pymap3d's ENU tangent plane.  Every link (pymavlink connection string) gets the
telemetry; replies go to the link that asked.  Garbage, bad CRCs, bad signatures and
valid messages with absurd fields are dropped and counted in :attr:`MavlinkEndpoint.dropped`;
no input stops the endpoint.
"""

from __future__ import annotations

import hashlib
import math
import os
import struct
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

from .. import frames
from ..errors import ConfigError
from . import px4

PX4_URLS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")
"""``--mavlink px4``: PX4 SITL's offboard-API link (14540) and ground-station link (14550)."""

SYSTEM_ID, COMPONENT_ID = 1, 1

DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 2.0,
    "ATTITUDE": 50.0,
    "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 50.0,
    "GLOBAL_POSITION_INT": 50.0,
    "GPS_RAW_INT": 5.0,
    "EXTENDED_SYS_STATE": 5.0,
    "VFR_HUD": 10.0,
    "BATTERY_STATUS": 1.0,
    "HOME_POSITION": 0.5,
    "DEBUG_VECT": 10.0,
}
"""Telemetry streams and their default rates, Hz (SET_MESSAGE_INTERVAL changes them).
DEBUG_VECT is the arm: four vectors per period (module :func:`_arm_vectors`)."""

TICK_HZ = 50.0
"""The endpoint's telemetry/state-machine tick; no stream goes faster."""
CATCH_UP_S = 0.1
"""A tick late by less than this is made up at once (streams keep their average rate);
later than this, the schedule restarts from now."""

PX4_SITL_ORIGIN = (47.397742, 8.545594, 488.0)
"""PX4 SITL's default home (lat deg, lon deg, alt m): the default geodetic origin of W."""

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

INT16_MAX = 32767
INT32_MAX = 2**31 - 1
"""COMMAND_INT x and y both INT32_MAX: latitude and longitude unset (keep the current)."""

MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 0, 3, 5, 6
MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 10, 11
ALTITUDE_AMSL_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT)
ALTITUDE_ABOVE_HOME_FRAMES = (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                              MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
"""The terrain frames are "above the ground": the ground is flat at home's height here."""
POSITIONAL_COMMANDS = (22, 192)
"""MAV_CMD_NAV_TAKEOFF, MAV_CMD_DO_REPOSITION: their x, y, z are a place, read in the COMMAND_INT's frame."""
BROADCAST_COMMANDS = (519, 520)
"""REQUEST_PROTOCOL_VERSION, REQUEST_AUTOPILOT_CAPABILITIES: PX4 takes them for system 0 too, any component."""
MAV_COMP_ID_MISSIONPLANNER = 190
"""PX4's mission protocol also answers messages for this component."""


class SessionPort(Protocol):
    """What the endpoint needs of the live session (its two channels).

    ``submit(fields)``: a setpoint, as a dict of :class:`~aerialmanip.live.commands.Setpoint`
    fields (ENU, SI); the port adds ``source="mavlink"``.  ``hold()``: the failsafe hold.
    ``state()``: the latest state broadcast (dict, commands-spec) or None before the first.
    ``takeover()``: make this client the session's operator.
    """

    def submit(self, fields: dict) -> None: ...

    def hold(self) -> None: ...

    def state(self) -> dict | None: ...

    def takeover(self) -> None: ...


def _require_libraries() -> None:
    """pymavlink and pymap3d, or one clear line on how to get them."""
    import importlib.util
    missing = [name for name in ("pymavlink", "pymap3d") if importlib.util.find_spec(name) is None]
    if missing:
        raise ConfigError(f"--mavlink needs {' and '.join(missing)}: pip install 'aerialmanip[mavlink]'")


def _mavutil():
    """pymavlink's mavutil in MAVLink 2 (imported here: the package never needs it)."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil
    return mavutil


def expand_urls(urls: list[str]) -> list[str]:
    """``px4`` -> PX4 SITL's pair; every other entry must be a pymavlink network string."""
    out: list[str] = []
    for url in urls:
        if url == "px4":
            out.extend(PX4_URLS)
            continue
        scheme, _, rest = url.partition(":")
        if scheme not in ("udpin", "udpout", "udp", "tcp", "tcpin") or ":" not in rest:
            raise ConfigError(f"--mavlink {url!r}: expected px4 or udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT")
        host, _, port = rest.rpartition(":")
        if not port.isdigit() or int(port) > 65535 or not host:
            raise ConfigError(f"--mavlink {url!r}: bad host or port")
        out.append(url)
    return out


def load_signing_key(path: str | os.PathLike) -> bytes:
    """A MAVLink 2 signing key (32 bytes) from a file: 64 hex digits, or else a passphrase
    (its SHA-256, as MAVProxy's ``signing setup`` makes it)."""
    try:
        text = open(path, "rb").read().strip()
    except OSError as exc:
        raise ConfigError(f"--mavlink-key {path}: {exc.strerror}") from None
    if not text:
        raise ConfigError(f"--mavlink-key {path}: the file is empty")
    try:
        key = bytes.fromhex(text.decode("ascii"))
        if len(key) == 32:
            return key
    except (UnicodeDecodeError, ValueError):
        pass
    return hashlib.sha256(text).digest()


@dataclass(frozen=True)
class GeodeticOrigin:
    """The geodetic point (WGS84 lat, lon in deg; alt in m, reported as AMSL) at W's origin;
    W is the local ENU tangent plane there (pymap3d)."""

    lat_deg: float = PX4_SITL_ORIGIN[0]
    lon_deg: float = PX4_SITL_ORIGIN[1]
    alt_m: float = PX4_SITL_ORIGIN[2]

    def __post_init__(self):
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0 and math.isfinite(self.alt_m)):
            raise ConfigError(f"geodetic origin ({self.lat_deg}, {self.lon_deg}, {self.alt_m}): out of range")

    def geodetic(self, p_W: np.ndarray) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m) of an ENU point p_W (3,) m."""
        import pymap3d
        lat, lon, alt = pymap3d.enu2geodetic(float(p_W[0]), float(p_W[1]), float(p_W[2]), self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon), float(alt)

    def enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """ENU point (3,) m of a geodetic one."""
        import pymap3d
        return np.array(pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m), dtype=float)


class _Link:
    """One pymavlink connection, with the lock its sends share."""

    def __init__(self, url: str, key: bytes | None):
        mavutil = _mavutil()
        self.url = url
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=SYSTEM_ID, source_component=COMPONENT_ID,
                                                   dialect="common", autoreconnect=True)
        except OSError as exc:  # a busy port, an unknown host
            raise ConfigError(f"--mavlink {url}: {exc.strerror or exc}") from None
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
        self.lock = threading.Lock()

    def send(self, message) -> None:
        with self.lock:
            try:
                self.conn.mav.send(message)
            except OSError:
                pass  # nobody listening yet (udpout/tcp): telemetry is best effort

    def local_port(self) -> int | None:
        sock = getattr(self.conn, "port", None)
        return sock.getsockname()[1] if hasattr(sock, "getsockname") else None

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass


class MavlinkEndpoint:
    """The vehicle side of MAVLink for one live session (module doc).

    port : the session (:class:`SessionPort`).  urls : pymavlink connection strings (or ``px4``).
    q_arm_lower, q_arm_upper (n_arm,) rad: the joint ranges actuators 1..n_arm map onto (the
    session commands the joints only this far: pass its range, :class:`MavlinkFrontEnd` does).
    origin : geodetic origin of W.  key : MAVLink 2 signing key (32 bytes) or None.
    params : overrides of :data:`aerialmanip.live.px4.PARAMS` by name.  ground_z : the ground, m (W).
    """

    def __init__(self, port: SessionPort, urls: list[str], q_arm_lower, q_arm_upper, origin: GeodeticOrigin = GeodeticOrigin(),
                 key: bytes | None = None, params: dict | None = None, ground_z: float = 0.0):
        self.port = port
        self.origin = origin
        self.key = key
        self.machine = px4.Px4Machine(px4.Parameters(params), np.asarray(q_arm_lower, float), np.asarray(q_arm_upper, float),
                                      ground_z=ground_z)
        self.links = [_Link(url, key) for url in expand_urls(urls)]
        self.periods = {name: 1.0 / hz for name, hz in DEFAULT_RATES_HZ.items()}
        self.dropped: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.errors: deque[str] = deque(maxlen=20)
        """The last errors behind ``dropped["handler_error"]`` / ``["tick_error"]``, for diagnosis."""
        self._lock = threading.RLock()
        self._running = False
        self._threads: list[threading.Thread] = []
        self._due: dict[str, float] = {}
        self._state: dict | None = None
        self._view: px4.VehicleView | None = None
        self._state_fresh_at = -math.inf
        self._last_state_t = None
        self._replies: list = []
        self._geo_t, self._geo = None, (0.0, 0.0, 0.0)
        self._announced = 0

    # -- life -----------------------------------------------------------------------------------
    def start(self) -> "MavlinkEndpoint":
        self._running = True
        for link in self.links:
            self._threads.append(threading.Thread(target=self._receive_loop, args=(link,), daemon=True, name=f"mavlink-rx {link.url}"))
        self._threads.append(threading.Thread(target=self._tick_loop, daemon=True, name="mavlink-tick"))
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        for thread in self._threads:
            thread.join(timeout=2.0)
        for link in self.links:
            link.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def local_ports(self) -> list[int | None]:
        """The local port of each link (for ``udpin:127.0.0.1:0``: the one the OS chose)."""
        return [link.local_port() for link in self.links]

    # -- loops ----------------------------------------------------------------------------------
    def _receive_loop(self, link: _Link) -> None:
        while self._running:
            try:
                message = link.conn.recv_match(blocking=True, timeout=0.05)
            except Exception:  # a broken socket read must not end the vehicle  # noqa: BLE001
                self.dropped["read_error"] += 1
                time.sleep(0.01)
                continue
            if message is None:
                continue
            try:
                with self._lock:
                    self._handle(link, message)
                    self._flush_commands()
            except Exception as exc:  # a message we could not handle is dropped, never fatal  # noqa: BLE001
                self.dropped["handler_error"] += 1
                self.errors.append(f"{message.get_type()}: {exc!r}")

    def _tick_loop(self) -> None:
        period = 1.0 / TICK_HZ
        deadline = time.monotonic()
        while self._running:
            now = time.monotonic()
            try:
                with self._lock:
                    self._refresh_state(now)
                    self.machine.update(now, self._view if self._state_is_fresh(now) else None)
                    self._flush_commands()
                    self._announce_events()
                    self._send_due_telemetry(now)
            except Exception as exc:  # noqa: BLE001 - keep flying; counted
                self.dropped["tick_error"] += 1
                self.errors.append(f"tick: {exc!r}")
            deadline += period
            delay = deadline - time.monotonic()
            if delay < -CATCH_UP_S:
                deadline = time.monotonic()  # far behind: start afresh rather than burst
            elif delay > 0:
                time.sleep(delay)
            # a little behind (a loaded machine): the next ticks run at once, the rates hold

    def _announce_events(self) -> None:
        """Each mode change as a STATUSTEXT (QGC shows them; failsafes as warnings)."""
        events = self.machine.events
        for event in events[self._announced:]:
            severity = 4 if event.reason.startswith("failsafe") or "took control" in event.reason else 6  # WARNING / INFO
            text = f"{event.mode}: {event.reason}"[:50]
            message = self.links[0].conn.mav.statustext_encode(severity, text.encode("ascii", "replace"))
            for link in self.links:
                link.send(message)
        self._announced = len(events)

    def _refresh_state(self, now: float) -> None:
        state = self.port.state()
        if state is None:
            return
        if state.get("t") != self._last_state_t:
            self._last_state_t = state.get("t")
            self._state_fresh_at = now
        self._state = state
        self._view = px4.VehicleView.from_state(state)

    def _state_is_fresh(self, now: float) -> bool:
        return self._view is not None and now - self._state_fresh_at < 0.5

    def _flush_commands(self) -> None:
        for kind, fields in self.machine.take_commands():
            if kind == "hold":
                self.port.hold()
            elif kind == "takeover":
                self.port.takeover()
            else:
                self.port.submit(fields)

    # -- input ----------------------------------------------------------------------------------
    def _handle(self, link: _Link, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.dropped["bad_signature" if "signature" in reason.lower() else "bad_data"] += 1
            return
        self.received[kind] += 1
        if msg.get_srcSystem() == SYSTEM_ID and msg.get_srcComponent() == COMPONENT_ID:
            return  # our own echo (a loopback udp link)
        handler = self._HANDLERS.get(kind)
        if handler is not None and (kind in ("COMMAND_LONG", "COMMAND_INT") or _addressed_to_us(msg)):
            handler(self, link, msg)  # (commands: PX4's own rule, in _command)

    def _absurd(self, what: str) -> None:
        self.dropped["absurd_" + what] += 1

    def _on_command_long(self, link: _Link, msg) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(link, msg, msg.command, params)

    def _on_command_int(self, link: _Link, msg) -> None:
        """COMMAND_INT: x, y in 1e-7 deg (both INT32_MAX: unset, NaN); for a command whose
        x, y, z are a place, z is turned into AMSL from the message's frame (COMMAND_LONG's)."""
        unset = msg.x == INT32_MAX and msg.y == INT32_MAX
        params = [msg.param1, msg.param2, msg.param3, msg.param4, math.nan if unset else msg.x * 1e-7,
                  math.nan if unset else msg.y * 1e-7, msg.z]
        result = None
        if msg.command in POSITIONAL_COMMANDS:
            home_amsl = self._home_amsl()
            if msg.frame not in ALTITUDE_AMSL_FRAMES + ALTITUDE_ABOVE_HOME_FRAMES:
                result = px4.UNSUPPORTED_MAV_FRAME
            elif msg.frame in ALTITUDE_ABOVE_HOME_FRAMES and math.isfinite(msg.z):
                if home_amsl is None:
                    result = px4.TEMPORARILY_REJECTED  # no state yet: no home
                else:
                    params[6] = msg.z + home_amsl
        self._command(link, msg, msg.command, params, result)

    def _home_amsl(self) -> float | None:
        home_W = self.machine.home_W
        return None if home_W is None else self.origin.geodetic(home_W)[2]

    def _command(self, link: _Link, msg, command: int, params: list[float], result: int | None = None) -> None:
        """Run a command (or answer ``result`` without running it) and send its COMMAND_ACK."""
        now = time.monotonic()
        self._replies = []
        if not _command_for_us(command, msg):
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

    def _on_set_mode(self, link: _Link, msg) -> None:
        self.machine.set_mode(time.monotonic(), _px4_mode(msg.custom_mode))

    def _on_position_target(self, link: _Link, msg) -> None:
        fields = self._setpoint_fields(msg)
        if fields is None:
            return
        self.machine.offboard_setpoint(time.monotonic(), fields)

    def _setpoint_fields(self, msg) -> dict | None:
        """SET_POSITION_TARGET_LOCAL_NED -> setpoint fields (ENU); None (counted) if unusable."""
        usable = self._usable_target(msg)
        if usable is None or self._view is None:
            return None
        use_position, use_velocity = usable
        return _target_fields(msg, self._view, use_position, use_velocity)

    def _usable_target(self, msg) -> tuple[bool, bool] | None:
        """(position used, velocity used) of a target whose mask, frame and values make sense."""
        mask = msg.type_mask
        use_position, use_velocity = not mask & IGNORE_POSITION, not mask & IGNORE_VELOCITY
        partial = (mask & IGNORE_POSITION) not in (0, IGNORE_POSITION) or (mask & IGNORE_VELOCITY) not in (0, IGNORE_VELOCITY)
        if partial or mask & FORCE_SET or not (use_position or use_velocity or not mask & IGNORE_YAW_RATE):
            self._absurd("type_mask")  # PX4 also rejects per-axis mixes it cannot fly
            return None
        if msg.coordinate_frame not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
            self._absurd("frame")
            return None
        if (use_position and not _bounded([msg.x, msg.y, msg.z], LIMIT_POSITION_M)) or (
                use_velocity and not _bounded([msg.vx, msg.vy, msg.vz], LIMIT_SPEED_M_S)):
            self._absurd("setpoint")
            return None
        if (not mask & IGNORE_YAW and not _bounded([msg.yaw], LIMIT_ANGLE_RAD)) or (
                not mask & IGNORE_YAW_RATE and not _bounded([msg.yaw_rate], LIMIT_RATE_RAD_S)):
            self._absurd("yaw")
            return None
        return use_position, use_velocity

    def _on_manual_control(self, link: _Link, msg) -> None:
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
        self.machine.manual_control(time.monotonic(), *sticks)

    def _on_param_request_list(self, link: _Link, msg) -> None:
        names = self.machine.params.names()
        for index, name in enumerate(names):
            link.send(self._param_value(name, index))

    def _on_param_request_read(self, link: _Link, msg) -> None:
        names = self.machine.params.names()
        name = _param_name(msg.param_id) if msg.param_index < 0 else (names[msg.param_index] if msg.param_index < len(names) else None)
        if name in names:
            link.send(self._param_value(name, names.index(name)))

    def _on_param_set(self, link: _Link, msg) -> None:
        name = _param_name(msg.param_id)
        params = self.machine.params
        if name not in params.specs:
            self._absurd("param")
            return
        value = _decode_param(msg.param_value, params.specs[name].is_int)
        if not params.set(name, value):
            self._absurd("param")  # the echo carries the unchanged value: the protocol's refusal
        names = params.names()
        for each in self.links:
            each.send(self._param_value(name, names.index(name)))

    def _param_value(self, name: str, index: int):
        params = self.machine.params
        spec = params.specs[name]
        mav = self.links[0].conn.mav
        kind = 6 if spec.is_int else 9  # MAV_PARAM_TYPE_INT32 / REAL32
        return mav.param_value_encode(name.encode(), _encode_param(params[name], spec.is_int), kind, len(params.names()), index)

    def _on_mission_request_list(self, link: _Link, msg) -> None:
        mission_type = getattr(msg, "mission_type", 0)
        link.send(link.conn.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0, mission_type))

    def _on_mission_count(self, link: _Link, msg) -> None:
        # No missions here: an empty upload is fine, anything else is refused.
        result = 0 if msg.count == 0 else 3  # MAV_MISSION_ACCEPTED / MAV_MISSION_UNSUPPORTED
        self._mission_ack(link, msg, result)

    def _on_mission_clear_all(self, link: _Link, msg) -> None:
        self._mission_ack(link, msg, 0)

    def _on_mission_request_item(self, link: _Link, msg) -> None:
        self._mission_ack(link, msg, 13)  # MAV_MISSION_INVALID_SEQUENCE: the mission is empty

    def _mission_ack(self, link: _Link, msg, result: int) -> None:
        mission_type = getattr(msg, "mission_type", 0)
        link.send(link.conn.mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(), result, mission_type))

    def _on_timesync(self, link: _Link, msg) -> None:
        if msg.tc1 == 0:
            link.send(link.conn.mav.timesync_encode(time.monotonic_ns(), msg.ts1))

    _HANDLERS = {
        "COMMAND_LONG": _on_command_long,
        "COMMAND_INT": _on_command_int,
        "SET_MODE": _on_set_mode,
        "SET_POSITION_TARGET_LOCAL_NED": _on_position_target,
        "MANUAL_CONTROL": _on_manual_control,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission_request_list,
        "MISSION_COUNT": _on_mission_count,
        "MISSION_CLEAR_ALL": _on_mission_clear_all,
        "MISSION_REQUEST_INT": _on_mission_request_item,
        "MISSION_REQUEST": _on_mission_request_item,
        "TIMESYNC": _on_timesync,
    }

    # -- commands (MAV_CMD_*): each returns a MAV_RESULT --------------------------------------------
    def _cmd_arm(self, link, now, p) -> int:
        if math.isnan(p[0]) or p[0] not in (0.0, 1.0):
            return px4.DENIED
        return self.machine.arm(now, p[0] == 1.0)

    def _cmd_takeoff(self, link, now, p) -> int:
        # param7: altitude AMSL (NaN: MIS_TAKEOFF_ALT above home)
        home_amsl = self._home_amsl()
        if home_amsl is None:
            return px4.TEMPORARILY_REJECTED
        return self.machine.takeoff(now, p[6] - home_amsl if math.isfinite(p[6]) else math.nan)

    def _cmd_land(self, link, now, p) -> int:
        return self.machine.land(now)

    def _cmd_rtl(self, link, now, p) -> int:
        return self.machine.rtl(now)

    def _cmd_set_mode(self, link, now, p) -> int:
        if math.isnan(p[1]):
            return px4.DENIED
        sub = 0 if math.isnan(p[2]) else int(p[2])
        return self.machine.set_mode(now, (int(p[1]), sub))

    def _cmd_set_actuator(self, link, now, p) -> int:
        if math.isfinite(p[6]) and p[6] != 0.0:
            return px4.UNSUPPORTED  # only actuator set 0 (actuators 1..6) exists
        return self.machine.set_arm_target(now, p[:6])

    def _cmd_message_interval(self, link, now, p) -> int:
        name = _message_name(p[0])
        if name not in self.periods or math.isnan(p[1]):
            return px4.UNSUPPORTED if name not in self.periods else px4.DENIED
        interval_us = p[1]
        if interval_us == 0:
            self.periods[name] = 1.0 / DEFAULT_RATES_HZ[name]
        elif interval_us < 0:
            self.periods[name] = math.inf
        else:
            self.periods[name] = max(interval_us * 1e-6, 1.0 / TICK_HZ)
        self._due.pop(name, None)
        return px4.ACCEPTED

    def _cmd_request_message(self, link, now, p) -> int:
        name = _message_name(p[0])
        if name == "AUTOPILOT_VERSION":
            self._replies.append(self._autopilot_version())
            return px4.ACCEPTED
        if name in self.periods:
            message = self._telemetry(name, now)
            for each in message if isinstance(message, list) else [message]:
                if each is not None:
                    self._replies.append(each)
            return px4.ACCEPTED
        return px4.UNSUPPORTED  # PROTOCOL_VERSION, COMPONENT_INFORMATION, AVAILABLE_MODES, ...

    def _cmd_autopilot_capabilities(self, link, now, p) -> int:
        self._replies.append(self._autopilot_version())
        return px4.ACCEPTED

    def _cmd_get_home(self, link, now, p) -> int:
        message = self._telemetry("HOME_POSITION", now)
        if message is None:
            return px4.TEMPORARILY_REJECTED
        self._replies.append(message)
        return px4.ACCEPTED

    def _cmd_reposition(self, link, now, p) -> int:
        """MAV_CMD_DO_REPOSITION (QGC's "go to"): lat, lon (deg), alt AMSL; NaN keeps the current.
        param4: the heading, NED yaw in rad as PX4 reads it (and MAVSDK sends it); NaN keeps it."""
        view = self.machine.view
        if view is None or not self.machine.armed or self.machine.landed:
            return px4.DENIED
        lat, lon, alt = self.origin.geodetic(view.p_W)
        goal = self.origin.enu(p[4] if math.isfinite(p[4]) else lat, p[5] if math.isfinite(p[5]) else lon,
                               p[6] if math.isfinite(p[6]) else alt)
        if not _bounded(goal, LIMIT_POSITION_M) or (math.isfinite(p[3]) and not _bounded([p[3]], LIMIT_ANGLE_RAD)):
            return px4.DENIED
        yaw = frames.yaw_enu_from_ned(p[3]) if math.isfinite(p[3]) else None
        return self.machine.go_to(now, goal, yaw)

    _COMMANDS = {
        400: _cmd_arm,  # MAV_CMD_COMPONENT_ARM_DISARM
        22: _cmd_takeoff,  # MAV_CMD_NAV_TAKEOFF
        21: _cmd_land,  # MAV_CMD_NAV_LAND
        20: _cmd_rtl,  # MAV_CMD_NAV_RETURN_TO_LAUNCH
        176: _cmd_set_mode,  # MAV_CMD_DO_SET_MODE
        187: _cmd_set_actuator,  # MAV_CMD_DO_SET_ACTUATOR
        192: _cmd_reposition,  # MAV_CMD_DO_REPOSITION
        410: _cmd_get_home,  # MAV_CMD_GET_HOME_POSITION
        511: _cmd_message_interval,  # MAV_CMD_SET_MESSAGE_INTERVAL
        512: _cmd_request_message,  # MAV_CMD_REQUEST_MESSAGE
        520: _cmd_autopilot_capabilities,  # MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    }

    # -- telemetry ------------------------------------------------------------------------------
    def _send_due_telemetry(self, now: float) -> None:
        for name, period in self.periods.items():
            if period == math.inf:
                continue
            due = self._due.get(name, now)
            if now + 1e-4 < due:
                continue
            self._due[name] = due + period if now - due < max(period, CATCH_UP_S) else now + period
            message = self._telemetry(name, now)
            for each in message if isinstance(message, list) else [message]:
                if each is not None:
                    for link in self.links:
                        link.send(each)

    def _telemetry(self, name: str, now: float):
        """The message (or list of messages) of a stream, None if there is nothing to say yet."""
        mav = self.links[0].conn.mav
        if name == "HEARTBEAT":
            m = self.machine
            return mav.heartbeat_encode(2, 12, _base_mode(m), px4.custom_mode(m.mode), 4 if m.armed else 3, 3)
        if name == "SYS_STATUS":
            return _sys_status(mav, self.machine.prearm_ok() and self._state_is_fresh(now), dict(self.dropped))
        if name == "BATTERY_STATUS":
            # No battery is modelled: every field says "unknown" (MAVLink's invalid values).
            return mav.battery_status_encode(0, 1, 0, INT16_MAX, [65535] * 10, -1, -1, -1, -1)
        if not self._state_is_fresh(now):
            return None
        return _STATE_TELEMETRY[name](mav, _Sample(self._view, self.machine, self, now))

    def _geodetic(self, view: px4.VehicleView) -> tuple[float, float, float]:
        """The vehicle's (lat, lon, alt), computed once per state (pymap3d costs ~0.1 ms)."""
        if self._geo_t != view.t:
            self._geo_t, self._geo = view.t, self.origin.geodetic(view.p_W)
        return self._geo

    def _autopilot_version(self):
        from .. import __version__
        mav = self.links[0].conn.mav
        # MAVLINK2 | SET_POSITION_TARGET_LOCAL_NED | COMMAND_INT | PARAM_ENCODE_BYTEWISE | MISSION_INT
        capabilities = 8192 | 128 | 8 | 16 | 4
        major, minor, patch = (int(x) if x.isdigit() else 0 for x in (__version__.split(".") + ["0", "0"])[:3])
        version = (major << 24) | (minor << 16) | (patch << 8) | 0xFF  # FIRMWARE_VERSION_TYPE_OFFICIAL
        return mav.autopilot_version_encode(capabilities, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, SYSTEM_ID, [0] * 18)


class _Sample:
    """One state, in the wire's frames and units, for the telemetry encoders below."""

    def __init__(self, view: px4.VehicleView, machine: px4.Px4Machine, endpoint: "MavlinkEndpoint", now: float):
        self.view, self.machine, self.now = view, machine, now
        self.boot_ms = int(view.t * 1000) & 0xFFFFFFFF  # the simulation's clock, as PX4 SITL's lockstep
        self.R_NED_FRD = frames.R_NED_FRD_from_R_WB(view.R_WB)
        self.w_FRD = frames.frd_from_flu(view.w_B)
        self.p_NED, self.v_NED = frames.ned_from_enu(view.p_W), frames.ned_from_enu(view.v_W)
        self.heading_deg = math.degrees(frames.yaw_ned_from_enu(view.yaw)) % 360.0
        self._endpoint = endpoint

    @property
    def geodetic(self) -> tuple[float, float, float]:
        return self._endpoint._geodetic(self.view)

    @property
    def horizontal_speed(self) -> float:
        return float(np.hypot(self.v_NED[0], self.v_NED[1]))


def _e7(degrees: float) -> int:
    return int(round(degrees * 1e7))


def _attitude(mav, s: _Sample):
    roll, pitch, yaw = pin.rpy.matrixToRpy(s.R_NED_FRD)
    return mav.attitude_encode(s.boot_ms, roll, pitch, yaw, *s.w_FRD)


def _attitude_quaternion(mav, s: _Sample):
    x, y, z, w = frames.quat_xyzw_from_rotation(s.R_NED_FRD)
    return mav.attitude_quaternion_encode(s.boot_ms, w, x, y, z, *s.w_FRD, [0.0] * 4)


def _local_position(mav, s: _Sample):
    return mav.local_position_ned_encode(s.boot_ms, *s.p_NED, *s.v_NED)


def _global_position(mav, s: _Sample):
    lat, lon, alt = s.geodetic
    relative_mm = int((s.view.p_W[2] - s.machine.ground_z) * 1000)
    v_cm = np.clip(np.round(s.v_NED * 100), -32767, 32767).astype(int)
    return mav.global_position_int_encode(s.boot_ms, _e7(lat), _e7(lon), int(alt * 1000), relative_mm, *v_cm,
                                          int(s.heading_deg * 100) % 36000)


def _gps_raw(mav, s: _Sample):
    lat, lon, alt = s.geodetic
    ground_cm = int(min(s.horizontal_speed * 100, 65534))
    course = int(math.degrees(math.atan2(s.v_NED[1], s.v_NED[0])) % 360.0 * 100) % 36000
    # a 3D fix at the true position: 12 satellites, eph 0.5 m, epv 0.8 m
    return mav.gps_raw_int_encode(int(time.time() * 1e6), 3, _e7(lat), _e7(lon), int(alt * 1000), 50, 80, ground_cm, course, 12)


def _vfr_hud(mav, s: _Sample):
    speed = s.horizontal_speed
    return mav.vfr_hud_encode(speed, speed, int(s.heading_deg) % 360, 0, s.geodetic[2], -float(s.v_NED[2]))


def _extended_sys_state(mav, s: _Sample):
    return mav.extended_sys_state_encode(3, s.machine.landed_state)  # MAV_VTOL_STATE_MC


def _home_position(mav, s: _Sample):
    home_W = s.machine.home_W
    if home_W is None:
        return None
    lat, lon, alt = s._endpoint.origin.geodetic(home_W)
    return mav.home_position_encode(_e7(lat), _e7(lon), int(alt * 1000), *frames.ned_from_enu(home_W),
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time.time() * 1e6))


def _debug_vectors(mav, s: _Sample):
    return [mav.debug_vect_encode(label.encode(), int(s.now * 1e6), *vector) for label, vector in _arm_vectors(s.view, s.machine)]


_STATE_TELEMETRY = {
    "ATTITUDE": _attitude,
    "ATTITUDE_QUATERNION": _attitude_quaternion,
    "LOCAL_POSITION_NED": _local_position,
    "GLOBAL_POSITION_INT": _global_position,
    "GPS_RAW_INT": _gps_raw,
    "VFR_HUD": _vfr_hud,
    "EXTENDED_SYS_STATE": _extended_sys_state,
    "HOME_POSITION": _home_position,
    "DEBUG_VECT": _debug_vectors,
}
"""Encoders of the streams that need the vehicle's state."""


def _target_fields(msg, view: px4.VehicleView, use_position: bool, use_velocity: bool) -> dict:
    """A checked SET_POSITION_TARGET_LOCAL_NED as setpoint fields (ENU, SI).

    MAVLink's frames: LOCAL_NED absolute; LOCAL_OFFSET_NED positions relative to the
    vehicle; BODY_NED positions as LOCAL_NED, velocities along the heading (x forward,
    y right); BODY_OFFSET_NED both along the heading, positions relative to the vehicle.
    """
    frame = msg.coordinate_frame
    R_heading = pin.rpy.rpyToMatrix(0.0, 0.0, frames.yaw_ned_from_enu(view.yaw))
    fields: dict = {}
    if use_position:
        p_NED = np.array([msg.x, msg.y, msg.z], float)
        if frame == MAV_FRAME_BODY_OFFSET_NED:
            p_NED = R_heading @ p_NED
        if frame in (MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_OFFSET_NED):
            p_NED = p_NED + frames.ned_from_enu(view.p_W)
        fields["position_W"] = frames.enu_from_ned(p_NED)
    elif use_velocity:  # (with a position, PX4's velocity is a feed-forward: the target rules)
        v_NED = np.array([msg.vx, msg.vy, msg.vz], float)
        if frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
            v_NED = R_heading @ v_NED
        fields["velocity_W"] = frames.enu_from_ned(v_NED)
    else:
        fields["velocity_W"] = np.zeros(3)  # yaw rate only: turn on the spot
    if not msg.type_mask & IGNORE_YAW:
        fields["yaw"] = frames.yaw_enu_from_ned(msg.yaw)
    elif not msg.type_mask & IGNORE_YAW_RATE:
        fields["yaw_rate"] = -float(msg.yaw_rate)  # NED yaw rate is about down
    return fields


def _arm_vectors(view: px4.VehicleView, machine: px4.Px4Machine):
    """DEBUG_VECT telemetry of the arm (name, (x, y, z)); unused components are NaN.
    ARM_Q: joint angles, rad.  ARM_QREF: the joint targets of MAV_CMD_DO_SET_ACTUATOR, rad.
    ARM_F_NED: the estimated arm reaction on the base as an acceleration, m/s^2, NED.
    ARM_T_FRD: the estimated arm reaction torque as an angular acceleration, rad/s^2, FRD."""
    def three(values):
        values = list(np.asarray(values, float)[:3]) + [math.nan] * 3
        return values[:3]
    target = machine.arm_target
    return [
        ("ARM_Q", three(view.q_arm)),
        ("ARM_QREF", three(target if target is not None else [math.nan] * 3)),
        ("ARM_F_NED", three(frames.ned_from_enu(view.F_hat_W))),
        ("ARM_T_FRD", three(frames.frd_from_flu(view.T_hat_B))),
    ]


SENSORS = (1 | 2 | 4 | 8 | 32 | 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000 | 0x200000)
"""SYS_STATUS sensor bits: gyro, accel, mag, baro, GPS, rate/attitude/yaw/z/xy control,
motor outputs, AHRS (the simulation's truth stands in for all of them)."""
PREARM_CHECK = 0x10000000


def _sys_status(mav, prearm_ok: bool, dropped: dict):
    present = SENSORS | PREARM_CHECK
    health = SENSORS | (PREARM_CHECK if prearm_ok else 0)
    errors = min(sum(dropped.values()), 65535)
    return mav.sys_status_encode(present, present, health, 0, 65535, -1, -1, 0, errors, 0, 0, 0, 0)


def _base_mode(machine: px4.Px4Machine) -> int:
    """HEARTBEAT.base_mode as PX4's get_mavlink_navigation_mode sets it."""
    mode = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if machine.armed:
        mode |= 128  # SAFETY_ARMED
    if machine.mode == px4.POSITION:
        mode |= 64 | 16 | 8  # MANUAL_INPUT | STABILIZE | GUIDED
    else:  # Offboard and the AUTO modes
        mode |= 4 | 8 | 16  # AUTO | GUIDED | STABILIZE
    return mode


def _addressed_to_us(msg) -> bool:
    """MAVLink routing for a message that is not a command: for every system (target 0) or
    ours, and then every component (0) or ours; MANUAL_CONTROL names its system ``target``;
    PX4's mission protocol also takes the mission planner's component."""
    system = msg.target if msg.get_type() == "MANUAL_CONTROL" else getattr(msg, "target_system", 0)
    if system == 0:
        return True
    components = (0, COMPONENT_ID, MAV_COMP_ID_MISSIONPLANNER) if msg.get_type().startswith("MISSION_") else (0, COMPONENT_ID)
    return system == SYSTEM_ID and getattr(msg, "target_component", 0) in components


def _command_for_us(command: int, msg) -> bool:
    """PX4's evaluate_target_ok: this system and component 0 or ours; a few requests also
    for system 0 and any component."""
    if command in BROADCAST_COMMANDS:
        return msg.target_system in (0, SYSTEM_ID)
    return msg.target_system == SYSTEM_ID and msg.target_component in (0, COMPONENT_ID)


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


# -- the live session as a SessionPort, and the endpoint as one of its front ends ------------
class SessionLink:
    """A :class:`SessionPort` over a :class:`~aerialmanip.live.session.LiveSession`: its
    state broadcast (subscribed here, so build this before ``session.start()``) and its
    input queue, as client ``mavlink``."""

    def __init__(self, session):
        self.session = session
        self._states = session.subscribe()
        self._latest: dict | None = None
        self.refused = 0
        self.ended = ""
        self._running = True
        self._thread = threading.Thread(target=self._drain, daemon=True, name="mavlink-states")
        self._thread.start()

    def _drain(self) -> None:
        import queue
        while self._running:
            try:
                message = self._states.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError):
                return
            if message.get("type") == "state":
                self._latest = message
            elif message.get("type") == "stopped":
                self.ended = str(message.get("reason", "stopped"))

    def state(self) -> dict | None:
        return None if self.ended else self._latest

    def submit(self, fields: dict) -> None:
        from .commands import Setpoint
        plain = {k: (tuple(float(x) for x in v) if isinstance(v, np.ndarray) else v) for k, v in fields.items()}
        try:
            setpoint = Setpoint(source=px4.CLIENT_ID, **plain)
        except ConfigError:
            self.refused += 1
            return
        self.session.send(px4.CLIENT_ID, setpoint)

    def hold(self) -> None:
        from .commands import Control
        self.session.send(px4.CLIENT_ID, Control("failsafe", reason="MAVLink operator lost"))

    def takeover(self) -> None:
        from .commands import Control
        self.session.send(px4.CLIENT_ID, Control("takeover", reason="MAVLink command"))

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)


def add_mavlink_arguments(parser) -> None:
    """``--mavlink URL`` (repeatable), ``--mavlink-key FILE``, ``--mavlink-origin LAT,LON,ALT``
    on the ``teleop`` parser."""
    group = parser.add_argument_group("MAVLink (docs/mavlink.md)")
    group.add_argument("--mavlink", action="append", default=[], metavar="URL",
                       help="a MAVLink link, pymavlink connection string (udpout:127.0.0.1:14550, udpin:127.0.0.1:14540, "
                            "tcpin:127.0.0.1:5760); 'px4' = udpout 14540 + 14550 like PX4 SITL; repeatable")
    group.add_argument("--mavlink-key", metavar="FILE", default=None,
                       help="MAVLink 2 signing key (64 hex digits, or a passphrase): unsigned or wrongly signed input is dropped")
    group.add_argument("--mavlink-origin", metavar="LAT,LON,ALT", default=None,
                       help="geodetic origin of the world frame (default PX4 SITL's: 47.397742,8.545594,488)")


def parse_origin(text: str | None) -> GeodeticOrigin:
    if text is None:
        return GeodeticOrigin()
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--mavlink-origin {text!r}: expected LAT,LON,ALT (degrees, degrees, metres)") from None
    return GeodeticOrigin(lat, lon, alt)


class MavlinkFrontEnd:
    """The endpoint as a front end of the ``teleop`` command: built with (session, args)
    before ``session.start()``, then ``start()``, ``description``, ``stop()``.

    args needs ``mavlink`` (list of URLs), ``mavlink_key`` and ``mavlink_origin`` (or
    pass ``urls=``, ``key=``, ``origin=`` directly).  The ground the vehicle lands on is
    the session geofence's floor (the simulator has no ground contact).
    """

    def __init__(self, session, args=None, *, robot=None, urls: list[str] | None = None, key: bytes | None = None,
                 origin: GeodeticOrigin | None = None, params: dict | None = None):
        from ..robot import load
        from .commands import JOINT_LIMIT_MARGIN
        _require_libraries()
        if args is not None:
            urls = args.mavlink
            key = load_signing_key(args.mavlink_key) if getattr(args, "mavlink_key", None) else None
            origin = parse_origin(getattr(args, "mavlink_origin", None))
        urls = expand_urls(urls or ["px4"])
        robot = robot if robot is not None else load(session.scenario.robot)
        ground_z = float(session.options.limits.geofence_min_W[2])
        self.link = SessionLink(session)
        # actuator -1 / +1: the extremes the session commands, JOINT_LIMIT_MARGIN inside the limits
        self.endpoint = MavlinkEndpoint(self.link, urls, robot.q_arm_lower + JOINT_LIMIT_MARGIN, robot.q_arm_upper - JOINT_LIMIT_MARGIN,
                                        origin=origin or GeodeticOrigin(), key=key, params=params, ground_z=ground_z)

    @property
    def description(self) -> str:
        signed = ", signed" if self.endpoint.key is not None else ""
        return "MAVLink: " + ", ".join(link.url for link in self.endpoint.links) + signed + " (docs/mavlink.md)"

    def start(self) -> "MavlinkFrontEnd":
        self.endpoint.start()
        return self

    def stop(self) -> None:
        self.endpoint.stop()
        self.link.close()
