"""MAVLink's telemetry streams of the live vehicle: one encoder per message, its default rate beside it.

An encoder takes pymavlink's ``mav`` (the encoder of a link) and a :class:`Sample` (the
flight-mode machine and, when fresh, the vehicle's state in the wire's frames and units:
NED world, FRD body, :mod:`aerialmanip.frames`) and returns a message, a list of messages
or None (nothing to say yet).  The endpoint sends each stream at its rate
(SET_MESSAGE_INTERVAL changes it) and on REQUEST_MESSAGE.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np
import pinocchio as pin

from .. import frames
from . import px4
from .battery import CHARGE_CRITICAL
from .mavlink_link import SYSTEM_ID

TICK_HZ = 50.0
"""The endpoint's telemetry/state-machine tick; no stream goes faster."""

INT16_MAX = 32767

SENSORS = (1 | 2 | 4 | 8 | 32 | 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000 | 0x200000)
"""SYS_STATUS sensor bits: gyro, accel, mag, baro, GPS, rate/attitude/yaw/z/xy control,
motor outputs, AHRS (the simulation's truth stands in for all of them)."""
PREARM_CHECK = 0x10000000
SENSOR_BATTERY = 0x2000000
"""MAV_SYS_STATUS_SENSOR_BATTERY: healthy until the pack is critical."""


class GeodeticCache:
    """The vehicle's (lat, lon, alt) from an origin, computed once per state (pymap3d costs ~0.1 ms)."""

    def __init__(self, origin):
        self.origin = origin
        self._t, self._geo = None, (0.0, 0.0, 0.0)

    def __call__(self, view: px4.VehicleView) -> tuple[float, float, float]:
        if self._t != view.t:
            self._t, self._geo = view.t, self.origin.geodetic(view.p_W)
        return self._geo


class Sample:
    """What the encoders read: the machine, the link's health (``dropped``: counts of
    dropped input), and ``view``, the vehicle's state when fresh (else None), with its
    wire-frame quantities computed on first use."""

    def __init__(self, machine: px4.Px4Machine, view: px4.VehicleView | None, now: float, geodetic: GeodeticCache,
                 dropped: dict):
        self.machine, self.view, self.now, self.dropped = machine, view, now, dropped
        self._geodetic = geodetic

    @property
    def origin(self):
        return self._geodetic.origin

    @property
    def geodetic(self) -> tuple[float, float, float]:
        return self._geodetic(self.view)

    @cached_property
    def boot_ms(self) -> int:
        return int(self.view.t * 1000) & 0xFFFFFFFF  # the simulation's clock, as PX4 SITL's lockstep

    @cached_property
    def R_NED_FRD(self) -> np.ndarray:
        return frames.R_NED_FRD_from_R_WB(self.view.R_WB)

    @cached_property
    def w_FRD(self) -> np.ndarray:
        return frames.frd_from_flu(self.view.w_B)

    @cached_property
    def p_NED(self) -> np.ndarray:
        return frames.ned_from_enu(self.view.p_W)

    @cached_property
    def v_NED(self) -> np.ndarray:
        return frames.ned_from_enu(self.view.v_W)

    @cached_property
    def heading_deg(self) -> float:
        return math.degrees(frames.yaw_ned_from_enu(self.view.yaw)) % 360.0

    @property
    def horizontal_speed(self) -> float:
        return float(np.hypot(self.v_NED[0], self.v_NED[1]))


def _e7(degrees: float) -> int:
    return int(round(degrees * 1e7))


def base_mode(machine: px4.Px4Machine) -> int:
    """HEARTBEAT.base_mode as PX4's get_mavlink_navigation_mode sets it."""
    mode = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if machine.armed:
        mode |= 128  # SAFETY_ARMED
    if machine.mode[0] == px4.MAIN_POSCTL:  # Position and Orbit
        mode |= 64 | 16 | 8  # MANUAL_INPUT | STABILIZE | GUIDED
    else:  # Offboard and the AUTO modes
        mode |= 4 | 8 | 16  # AUTO | GUIDED | STABILIZE
    return mode


def heartbeat(mav, s: Sample):
    m = s.machine
    return mav.heartbeat_encode(2, 12, base_mode(m), px4.custom_mode(m.mode), 4 if m.armed else 3, 3)


def sys_status(mav, s: Sample):
    present = SENSORS | PREARM_CHECK | SENSOR_BATTERY
    prearm_ok = s.view is not None and s.machine.prearm_ok()
    battery = s.machine.battery
    battery_ok = battery.charge_state < CHARGE_CRITICAL
    health = SENSORS | (PREARM_CHECK if prearm_ok else 0) | (SENSOR_BATTERY if battery_ok else 0)
    errors = min(sum(s.dropped.values()), 65535)
    return mav.sys_status_encode(present, present, health, 0, int(battery.voltage * 1000), _centi(battery.current),
                                 round(100 * battery.remaining), 0, errors, 0, 0, 0, 0)


def _centi(amperes: float) -> int:
    return int(min(round(amperes * 100), 32767))


def battery_status(mav, s: Sample):
    """BATTERY_STATUS of the simulated pack: each cell's voltage (mV; the model's cells are
    alike), current cA, consumed mAh, remaining %, time left s, MAV_BATTERY_CHARGE_STATE."""
    battery = s.machine.battery
    cell_mv = min(int(battery.voltage / battery.cells * 1000), 65534)
    cells = [cell_mv] * min(battery.cells, 10) + [65535] * max(0, 10 - battery.cells)
    left = battery.seconds_left()
    return mav.battery_status_encode(0, 1, 1, INT16_MAX, cells, _centi(battery.current), int(battery.consumed_mah), -1,
                                     round(100 * battery.remaining), 0 if math.isinf(left) else int(min(left, 2**31 - 1)),
                                     battery.charge_state)


def attitude(mav, s: Sample):
    roll, pitch, yaw = pin.rpy.matrixToRpy(s.R_NED_FRD)
    return mav.attitude_encode(s.boot_ms, roll, pitch, yaw, *s.w_FRD)


def attitude_quaternion(mav, s: Sample):
    x, y, z, w = frames.quat_xyzw_from_rotation(s.R_NED_FRD)
    return mav.attitude_quaternion_encode(s.boot_ms, w, x, y, z, *s.w_FRD, [0.0] * 4)


def local_position(mav, s: Sample):
    return mav.local_position_ned_encode(s.boot_ms, *s.p_NED, *s.v_NED)


def global_position(mav, s: Sample):
    lat, lon, alt = s.geodetic
    home_z = s.machine.home_W[2] if s.machine.home_W is not None else s.machine.ground_z
    relative_mm = int((s.view.p_W[2] - home_z) * 1000)  # above home, as PX4's relative_alt
    v_cm = np.clip(np.round(s.v_NED * 100), -32767, 32767).astype(int)
    return mav.global_position_int_encode(s.boot_ms, _e7(lat), _e7(lon), int(alt * 1000), relative_mm, *v_cm,
                                          int(s.heading_deg * 100) % 36000)


def gps_raw(mav, s: Sample):
    lat, lon, alt = s.geodetic
    ground_cm = int(min(s.horizontal_speed * 100, 65534))
    course = int(math.degrees(math.atan2(s.v_NED[1], s.v_NED[0])) % 360.0 * 100) % 36000
    # a 3D fix at the true position: 12 satellites, eph 0.5 m, epv 0.8 m
    return mav.gps_raw_int_encode(int(time.time() * 1e6), 3, _e7(lat), _e7(lon), int(alt * 1000), 50, 80, ground_cm, course, 12)


def vfr_hud(mav, s: Sample):
    speed = s.horizontal_speed
    return mav.vfr_hud_encode(speed, speed, int(s.heading_deg) % 360, 0, s.geodetic[2], -float(s.v_NED[2]))


def extended_sys_state(mav, s: Sample):
    return mav.extended_sys_state_encode(3, s.machine.landed_state)  # MAV_VTOL_STATE_MC


def home_position(mav, s: Sample):
    home_W = s.machine.home_W
    if home_W is None:
        return None
    lat, lon, alt = s.origin.geodetic(home_W)
    return mav.home_position_encode(_e7(lat), _e7(lon), int(alt * 1000), *frames.ned_from_enu(home_W),
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time.time() * 1e6))


def arm_vectors(view: px4.VehicleView, machine: px4.Px4Machine):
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


def debug_vectors(mav, s: Sample):
    return [mav.debug_vect_encode(label.encode(), int(s.now * 1e6), *vector) for label, vector in arm_vectors(s.view, s.machine)]


def mission_current(mav, s: Sample):
    """MISSION_CURRENT: the current item, the mission's length, its state and whether it is being flown."""
    return mav.mission_current_encode(*s.machine.mission_status())


def autopilot_version(mav):
    """AUTOPILOT_VERSION (on request only): capabilities, and aerialmanip's version."""
    from .. import __version__
    # MAVLINK2 | SET_POSITION_TARGET_LOCAL_NED | COMMAND_INT | PARAM_ENCODE_BYTEWISE | MISSION_INT
    capabilities = 8192 | 128 | 8 | 16 | 4
    major, minor, patch = (int(x) if x.isdigit() else 0 for x in (__version__.split(".") + ["0", "0"])[:3])
    version = (major << 24) | (minor << 16) | (patch << 8) | 0xFF  # FIRMWARE_VERSION_TYPE_OFFICIAL
    return mav.autopilot_version_encode(capabilities, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, SYSTEM_ID, [0] * 18)


def altitude(mav, s: Sample):
    """ALTITUDE: AMSL (also the monotonic one), local (up from W's origin), above home, above the
    (flat) ground; no range sensor: bottom clearance NaN."""
    amsl = s.geodetic[2]
    home = s.machine.home_W
    relative = float(s.view.p_W[2] - (home[2] if home is not None else s.machine.ground_z))
    return mav.altitude_encode(s.boot_ms * 1000, amsl, amsl, float(s.view.p_W[2]), relative, s.machine.height(), math.nan)


def system_time(mav, s: Sample):
    """SYSTEM_TIME: the UNIX time now and the vehicle's boot time (the session's clock)."""
    return mav.system_time_encode(int(time.time() * 1e6), s.boot_ms)


def odometry(mav, s: Sample):
    """ODOMETRY as PX4 sends it: pose in LOCAL_NED, velocity and rates in BODY_FRD; covariances unknown (NaN)."""
    x, y, z, w = frames.quat_xyzw_from_rotation(s.R_NED_FRD)
    v_FRD = s.R_NED_FRD.T @ s.v_NED
    unknown = [math.nan] + [0.0] * 20
    return mav.odometry_encode(s.boot_ms * 1000, 1, 12, *s.p_NED, [w, x, y, z], *v_FRD, *s.w_FRD, unknown, unknown, 0, 0)


TARGET_POSITION_YAW = 8 | 16 | 32 | 64 | 128 | 256 | 2048
"""POSITION_TARGET_LOCAL_NED type_mask: position and yaw used, velocity, acceleration, yaw rate ignored."""


def position_target_local(mav, s: Sample):
    """POSITION_TARGET_LOCAL_NED: the session's position reference and heading, NED."""
    if s.view.p_ref_W is None:
        return None
    p = frames.ned_from_enu(s.view.p_ref_W)
    yaw = frames.yaw_ned_from_enu(s.view.yaw_ref if s.view.yaw_ref is not None else s.view.yaw)
    return mav.position_target_local_ned_encode(s.boot_ms, 1, TARGET_POSITION_YAW, *p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0)


def arm_actuators(view: px4.VehicleView, machine: px4.Px4Machine) -> np.ndarray:
    """The arm's joints as actuator values in -1..1 (DO_SET_ACTUATOR's scale: -1 the lower end, 1 the upper)."""
    span = machine.q_arm_upper - machine.q_arm_lower
    return np.clip(2.0 * (view.q_arm - machine.q_arm_lower) / span - 1.0, -1.0, 1.0)


def rotor_outputs(view: px4.VehicleView, machine: px4.Px4Machine) -> np.ndarray:
    """Each rotor's thrust over its full thrust, 0..1 (empty if unknown)."""
    if view.rotor_thrusts is None or machine.rotor_max_thrust is None:
        return np.zeros(0)
    return np.clip(view.rotor_thrusts / machine.rotor_max_thrust, 0.0, 1.0)


def servo_output_raw(mav, s: Sample):
    """SERVO_OUTPUT_RAW: the rotors first (PWM 1000..2000 us over their thrust range), then the
    arm's joints (1500 +- 500 us over actuator -1..1); unused outputs 0."""
    pwm = [int(round(1000 + 1000 * u)) for u in rotor_outputs(s.view, s.machine)]
    pwm += [int(round(1500 + 500 * a)) for a in arm_actuators(s.view, s.machine)]
    pwm = (pwm + [0] * 16)[:16]
    return mav.servo_output_raw_encode(s.boot_ms * 1000, 0, *pwm)


def actuator_output_status(mav, s: Sample):
    """ACTUATOR_OUTPUT_STATUS: the rotors (0..1 of full thrust), then the arm's joints (-1..1)."""
    values = list(rotor_outputs(s.view, s.machine)) + list(arm_actuators(s.view, s.machine))
    values = values[:32]
    return mav.actuator_output_status_encode(s.boot_ms * 1000, (1 << len(values)) - 1, values + [0.0] * (32 - len(values)))


IMU_FIELDS = 0b111111
"""HIGHRES_IMU fields_updated: x, y, z acceleration and gyro (no magnetometer or barometer here)."""
ESTIMATOR_FLAGS = 1 | 2 | 4 | 8 | 16 | 32
"""ESTIMATOR_STATUS flags: attitude, horizontal and vertical velocity, relative and absolute
horizontal position, absolute vertical position: what the filter estimates."""


def highres_imu(mav, s: Sample):
    """HIGHRES_IMU, flying on sensors: the last IMU sample (FRD): specific force m/s^2, rates rad/s."""
    sensing = s.view.sensing
    if sensing is None:
        return None
    accel, gyro = frames.frd_from_flu(np.asarray(sensing["accel_B"])), frames.frd_from_flu(np.asarray(sensing["gyro_B"]))
    nan = math.nan
    return mav.highres_imu_encode(int(sensing["t"] * 1e6), *accel, *gyro, nan, nan, nan, nan, nan, nan, nan, IMU_FIELDS)


def estimator_status(mav, s: Sample):
    """ESTIMATOR_STATUS, flying on sensors: the filter's 1-sigma horizontal and vertical position
    accuracy; its innovation test ratios are not computed here (NaN)."""
    sensing = s.view.sensing
    if sensing is None:
        return None
    p_std = np.asarray(sensing["p_std_W"])
    nan = math.nan
    return mav.estimator_status_encode(int(sensing["t"] * 1e6), ESTIMATOR_FLAGS, nan, nan, nan, nan, nan, nan,
                                       float(np.hypot(p_std[0], p_std[1])), float(p_std[2]))


@dataclass(frozen=True)
class Stream:
    """A telemetry stream: its default rate, Hz, and its encoder; ``needs_state``: it says
    nothing without a fresh vehicle state."""

    default_hz: float
    encode: Callable
    needs_state: bool = True

    @property
    def default_period(self) -> float:
        """s between two messages by default (inf: not streamed unless asked)."""
        return 1.0 / self.default_hz if self.default_hz > 0 else math.inf


STREAMS = {
    "HEARTBEAT": Stream(1.0, heartbeat, needs_state=False),
    "SYS_STATUS": Stream(2.0, sys_status, needs_state=False),
    "ATTITUDE": Stream(50.0, attitude),
    "ATTITUDE_QUATERNION": Stream(50.0, attitude_quaternion),
    "LOCAL_POSITION_NED": Stream(50.0, local_position),
    "GLOBAL_POSITION_INT": Stream(50.0, global_position),
    "GPS_RAW_INT": Stream(5.0, gps_raw),
    "EXTENDED_SYS_STATE": Stream(5.0, extended_sys_state),
    "VFR_HUD": Stream(10.0, vfr_hud),
    "BATTERY_STATUS": Stream(1.0, battery_status, needs_state=False),
    "HOME_POSITION": Stream(0.5, home_position),
    "DEBUG_VECT": Stream(10.0, debug_vectors),  # the arm: four vectors per period (arm_vectors)
    "MISSION_CURRENT": Stream(1.0, mission_current, needs_state=False),  # and at once when it changes
    # as PX4's GCS link (its "normal" mode) rates them; 0: not streamed there, on request (and SET_MESSAGE_INTERVAL)
    "ALTITUDE": Stream(1.0, altitude),
    "SYSTEM_TIME": Stream(1.0, system_time),
    "POSITION_TARGET_LOCAL_NED": Stream(1.5, position_target_local),
    "SERVO_OUTPUT_RAW": Stream(1.0, servo_output_raw),
    "ODOMETRY": Stream(0.0, odometry),
    "ESTIMATOR_STATUS": Stream(0.5, estimator_status),  # flying on sensors only
    "HIGHRES_IMU": Stream(0.0, highres_imu),  # flying on sensors only
    "ACTUATOR_OUTPUT_STATUS": Stream(0.0, actuator_output_status),
}
"""The telemetry streams by message name."""

DEFAULT_RATES_HZ = {name: stream.default_hz for name, stream in STREAMS.items()}


def encode(name: str, mav, sample: Sample):
    """The message (or list of messages) of stream ``name``, None if there is nothing to say yet."""
    stream = STREAMS[name]
    if stream.needs_state and sample.view is None:
        return None
    return stream.encode(mav, sample)
