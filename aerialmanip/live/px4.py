"""A PX4-like flight-mode state machine: MAVLink-level inputs in, live-session setpoints out.

PX4's commander and navigator, pure: no I/O and no pymavlink here
(:mod:`aerialmanip.live.mavlink` and its parts do the wire).  The machine reads the
vehicle as the live session broadcasts it (:class:`VehicleView`, ENU
world / FLU body, :mod:`aerialmanip.frames`) and emits commands for the session:
``("setpoint", fields)`` with :class:`~aerialmanip.live.commands.Setpoint` field names
(``position_W``, ``velocity_W``, ``yaw``, ``yaw_rate``, ``arm_target``; ENU, SI), or
``("hold", {})``: the session's failsafe hold (position and arm frozen where they are);
``("takeover", {})``: an explicit MAVLink command (arm, a mode, takeoff...) makes MAVLink
the session's operator, as pressing a button in QGroundControl would.  Only one client
commands at a time: while another one (the console) has control, the machine sends no
setpoints and reports Hold.  Every setpoint carries a ``timeout``: COM_OF_LOSS_T in
Offboard, COM_RC_LOSS_T in Position, AUTO_TIMEOUT in the modes that re-send their
target themselves.

Modes, with PX4's custom-mode numbers (main << 16 | sub << 24):
POSITION (MANUAL_CONTROL sticks -> velocity), OFFBOARD (SET_POSITION_TARGET_LOCAL_NED,
refused until setpoints arrive), and the AUTO modes TAKEOFF, LOITER (Hold), LAND, RTL,
MISSION (the stored plan, flown by :class:`~aerialmanip.live.mission.MissionRun` on the
session's clock).  The geofence of the fence plan acts by GF_ACTION; RTL goes to the
closest of home and the rally points.

Deviations from PX4, on purpose (docs/mavlink.md):
- losing the operator (COM_OF_LOSS_T in Offboard, COM_RC_LOSS_T in Position) holds
  position and arm (Hold), the live console's failsafe, instead of PX4's Return; the
  machine sends nothing then, until an explicit command (DO_SET_MODE Hold, a
  DO_SET_ACTUATOR) makes the Hold its own again;
- without a world the simulator has no ground contact: "the ground" is the plane
  z = ``ground_z`` (ENU); landing tracks a target on it and a disarmed vehicle is held there
  by the controller, it does not rest on anything.  In a world scenario (``world``) the
  vehicle stands on its feet: ``ground_z`` is the base's standing height, landing is
  the contact's fact (``VehicleView.landed``), and the ground targets sit LAND_PRESS below;
  a disarmed vehicle's rotors still hold it there (nothing here cuts them);
- disarming in the air is denied, forced or not (nothing here cuts the rotors);
- the session starts hovering: if the vehicle is above the ground at start it is
  reported armed, in the air, in Hold;
- a mission started on the ground must begin with its NAV_TAKEOFF (PX4 would insert one);
  GF_ACTION terminate lands (nothing here cuts the rotors).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import frames
from . import mission
from .battery import CHARGE_CRITICAL, CHARGE_LOW, CHARGE_NAMES, CHARGE_OK, Battery
from .mavlink_link import GeodeticOrigin
from .mission import Ramp

# PX4 main modes and AUTO sub-modes (px4_custom_mode.h)
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 5, 6, 7
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6

POSITION = (MAIN_POSCTL, 0)
OFFBOARD = (MAIN_OFFBOARD, 0)
TAKEOFF = (MAIN_AUTO, SUB_TAKEOFF)
HOLD = (MAIN_AUTO, SUB_LOITER)
LAND = (MAIN_AUTO, SUB_LAND)
RTL = (MAIN_AUTO, SUB_RTL)
MISSION = (MAIN_AUTO, SUB_MISSION)
SUB_POSCTL_ORBIT = 1
ORBIT = (MAIN_POSCTL, SUB_POSCTL_ORBIT)
"""PX4's Orbit (MAV_CMD_DO_ORBIT), a sub mode of Position in its custom mode."""
MODE_NAMES = {POSITION: "POSITION", OFFBOARD: "OFFBOARD", TAKEOFF: "TAKEOFF", HOLD: "HOLD", LAND: "LAND", RTL: "RTL",
              MISSION: "MISSION", ORBIT: "ORBIT"}

# DO_ORBIT's param3 (ORBIT_YAW_BEHAVIOUR)
ORBIT_FACE_CENTER, ORBIT_HOLD_HEADING, ORBIT_UNCONTROLLED, ORBIT_FACE_TANGENT, ORBIT_RC = 0, 1, 2, 3, 4
ORBIT_RADIUS_MIN = 1.0
"""m: PX4's smallest orbit radius."""
ORBIT_SPEED_DEFAULT = 1.0
"""m/s: the tangential speed of a DO_ORBIT without one (PX4's)."""

# COMMAND_ACK results (MAV_RESULT)
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
UNSUPPORTED_MAV_FRAME = 9
"""MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME (common.xml, newer than pymavlink 2.4.50's dialect)."""

# GF_ACTION (PX4's geofence_params)
GF_NONE, GF_WARNING, GF_HOLD, GF_RETURN, GF_TERMINATE, GF_LAND = 0, 1, 2, 3, 4, 5
GF_ACTION_NAMES = {GF_NONE: "none", GF_WARNING: "warning", GF_HOLD: "hold", GF_RETURN: "return", GF_TERMINATE: "terminate: land",
                   GF_LAND: "land"}

# EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE)
ON_GROUND, IN_AIR, TAKING_OFF, LANDING = 1, 2, 3, 4


def custom_mode(mode: tuple[int, int]) -> int:
    """PX4's HEARTBEAT custom_mode of a (main, sub) mode."""
    main, sub = mode
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class Param:
    """A parameter of the parameter protocol: PX4's name, default, bounds, and type."""

    name: str
    default: float
    minimum: float
    maximum: float
    is_int: bool = False
    doc: str = ""


PARAMS = (
    Param("COM_OF_LOSS_T", 1.0, 0.1, 60.0, doc="offboard setpoint timeout, s (then Hold)"),
    Param("COM_RC_LOSS_T", 0.5, 0.1, 35.0, doc="manual-control timeout in Position mode, s (then Hold)"),
    Param("COM_DISARM_LAND", 2.0, -1.0, 20.0, doc="auto-disarm this long after landing, s (< 0: never)"),
    Param("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, doc="auto-disarm if armed on the ground without taking off, s"),
    Param("MIS_TAKEOFF_ALT", 2.5, 0.5, 20.0, doc="takeoff altitude above home, m (a NaN takeoff altitude)"),
    Param("MPC_TKO_SPEED", 1.0, 0.2, 3.0, doc="takeoff climb speed, m/s"),
    Param("MPC_LAND_SPEED", 0.7, 0.2, 2.0, doc="landing descent speed, m/s"),
    Param("MPC_XY_CRUISE", 1.0, 0.2, 5.0, doc="mission and RTL horizontal speed, m/s"),
    Param("RTL_RETURN_ALT", 3.0, 0.5, 20.0, doc="RTL climbs to at least this altitude above home, m"),
    Param("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, doc="the horizontal speed limit of every mode, m/s (MAVSDK's set_maximum_speed)"),
    Param("MPC_XY_P", 0.95, 0.0, 2.0, doc="offboard, a position axis mixed with velocity ones: horizontal position gain, 1/s"),
    Param("MPC_Z_P", 1.0, 0.1, 1.5, doc="offboard, a position axis mixed with velocity ones: vertical position gain, 1/s"),
    Param("MC_ORBIT_RAD_MAX", 1000.0, 1.0, 10000.0, doc="DO_ORBIT: the largest radius, m"),
    Param("MPC_VEL_MANUAL", 2.0, 0.1, 10.0, doc="Position mode: horizontal speed at full stick, m/s"),
    Param("MPC_Z_VEL_MAX_UP", 1.0, 0.1, 5.0, doc="Position mode: climb speed at full stick, m/s"),
    Param("MPC_Z_VEL_MAX_DN", 1.0, 0.1, 5.0, doc="Position mode: descent speed at full stick, m/s"),
    Param("MPC_MAN_Y_MAX", 60.0, 5.0, 400.0, doc="Position mode: yaw rate at full stick, deg/s"),
    Param("NAV_ACC_RAD", 0.3, 0.05, 10.0, doc="mission: horizontal acceptance radius of an item without its own, m"),
    Param("NAV_MC_ALT_RAD", 0.3, 0.05, 10.0, doc="mission: vertical acceptance radius, m"),
    Param("GF_ACTION", 2, 0, 5, is_int=True, doc="geofence breach: 0 none, 1 warning, 2 hold, 3 return, 4 terminate (lands), 5 land"),
    Param("BAT1_N_CELLS", 3, 1, 50, is_int=True, doc="battery: cells in series"),
    Param("BAT1_V_CHARGED", 4.05, 3.0, 5.0, doc="battery: full cell voltage, V"),
    Param("BAT1_V_EMPTY", 3.6, 2.5, 4.0, doc="battery: empty cell voltage, V"),
    Param("BAT1_CAPACITY", 5000.0, -1.0, 100000.0, doc="battery: capacity, mAh (-1: unknown, the pack does not drain)"),
    Param("BAT1_R_INTERNAL", 0.005, -1.0, 0.2, doc="battery: internal resistance per cell, ohm (the voltage sag)"),
    Param("BAT_LOW_THR", 0.15, 0.12, 0.5, doc="battery: low below this fraction (a warning)"),
    Param("BAT_CRIT_THR", 0.07, 0.05, 0.25, doc="battery: critical below this fraction (COM_LOW_BAT_ACT)"),
    Param("BAT_EMERGEN_THR", 0.05, 0.03, 0.1, doc="battery: emergency below this fraction (land, unless COM_LOW_BAT_ACT 0)"),
    Param("COM_LOW_BAT_ACT", 0, 0, 3, is_int=True, doc="battery failsafe: 0 warning, 2 land, 3 return at critical, land at emergency"),
    Param("SIM_BAT_MIN_PCT", 50.0, 0.0, 100.0, doc="simulated battery: the remaining charge never goes below this, %"),
    Param("MAV_SYS_ID", 1, 1, 1, is_int=True, doc="MAVLink system id: this vehicle is always 1 (read only)"),
    Param("MAV_TYPE", 2, 2, 2, is_int=True, doc="vehicle type: quadrotor (read only)"),
    Param("SYS_AUTOSTART", 10015, 10015, 10015, is_int=True, doc="airframe id, PX4 SITL's quadrotor (read only)"),
)


class Parameters:
    """Values of :data:`PARAMS` by name; ``set`` validates (finite, within bounds)."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self.specs = {p.name: p for p in PARAMS}
        self.values = {p.name: float(p.default) for p in PARAMS}
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                from ..errors import ConfigError
                raise ConfigError(f"MAVLink parameter {name}={value!r}: unknown or out of bounds")

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def names(self) -> list[str]:
        return list(self.values)

    def set(self, name: str, value: float) -> bool:
        """Set a parameter; False (value unchanged) if unknown, not finite or out of bounds."""
        spec = self.specs.get(name)
        if spec is None or not math.isfinite(value) or not spec.minimum <= value <= spec.maximum:
            return False
        self.values[name] = float(round(value)) if spec.is_int else float(value)
        return True


@dataclass
class VehicleView:
    """The vehicle as the session broadcasts it (ENU world, FLU body, SI units).

    t: session time, s.  p_W (3,) m, R_WB (3, 3), v_W (3,) m/s, w_B (3,) rad/s,
    q_arm (n_arm,) rad, F_hat_W (3,) m/s^2, T_hat_B (3,) rad/s^2 (the arm-reaction
    estimates), mode: the session's reference mode ("flying" | "hold" | "failsafe"),
    p_ref_W (3,) m: the session's position reference (None if not broadcast).
    landed: standing on the ground or a static object, a fact of the world's contact
    (None: the session has no world).  held: the object the gripper holds (None: none).
    rotor_thrusts (n_rotors,) N and yaw_ref rad (ENU: the session's heading reference) (None if not broadcast).
    sensing: flying on sensors, the last IMU sample and the estimator's uncertainty (the
    session's ``sensing`` key), else None.
    """

    t: float
    p_W: np.ndarray
    R_WB: np.ndarray
    v_W: np.ndarray
    w_B: np.ndarray
    q_arm: np.ndarray
    F_hat_W: np.ndarray
    T_hat_B: np.ndarray
    mode: str = "flying"
    rotor_saturated: bool = False
    operator: str | None = None
    p_ref_W: np.ndarray | None = None
    landed: bool | None = None
    held: str | None = None
    rotor_thrusts: np.ndarray | None = None
    yaw_ref: float | None = None
    sensing: dict | None = None

    @classmethod
    def from_state(cls, state: dict) -> "VehicleView":
        """From the session's state-broadcast dict (commands-spec)."""
        return cls(
            t=float(state["t"]), p_W=np.asarray(state["p_WB"], float), R_WB=frames.rotation_from_quat_xyzw(state["quat_WB"]),
            v_W=np.asarray(state["v_W"], float), w_B=np.asarray(state["w_B"], float), q_arm=np.asarray(state["q_arm"], float),
            F_hat_W=np.asarray(state.get("F_hat_W", np.zeros(3)), float), T_hat_B=np.asarray(state.get("T_hat_B", np.zeros(3)), float),
            mode=str(state.get("mode", "flying")), rotor_saturated=bool(state.get("rotor_saturated", False)),
            operator=state.get("operator"),
            p_ref_W=None if state.get("p_ref_W") is None else np.asarray(state["p_ref_W"], float),
            landed=bool(state.get("landed")) if state.get("world") else None, held=state.get("held"),
            rotor_thrusts=None if state.get("rotor_thrusts") is None else np.asarray(state["rotor_thrusts"], float),
            yaw_ref=None if state.get("yaw_ref") is None else float(state["yaw_ref"]),
            sensing=state.get("sensing"),
        )

    @property
    def yaw(self) -> float:
        """ENU heading of the body x axis, rad."""
        return math.atan2(self.R_WB[1, 0], self.R_WB[0, 0])

    @property
    def tilt_deg(self) -> float:
        """Angle between body z and world z, degrees."""
        return math.degrees(math.acos(max(-1.0, min(1.0, self.R_WB[2, 2]))))


@dataclass
class Event:
    """A transition the machine made: the machine's clock then (the session's time, s), mode
    name, why, and the wall clock then (monotonic s, for diagnosis only)."""

    t: float
    mode: str
    reason: str
    wall: float = field(default_factory=time.monotonic)


LAND_DETECT_HEIGHT = 0.15
"""Within this height of the ground (m) and slower than LAND_DETECT_SPEED: landed."""
LAND_DETECT_SPEED = 0.2
LAND_DETECT_TIME = 0.5
"""...for this long, s."""
LAND_PRESS = 0.1
"""m: in a world, the ground targets (landing, holding landed) sit this far below the base's
standing height, so that the feet, not the thrust, carry the vehicle (as the world scenarios land)."""
TARGET_REACHED = 0.1
"""A takeoff/RTL leg is done within this distance of its goal, m."""
RESEND_PERIOD = 0.1
"""Autonomous modes re-send their target this often, s, so that it never goes stale."""
PREARM_MAX_TILT_DEG = 30.0
AUTO_TIMEOUT = 1.0
"""s: how long an autonomous mode's (re-sent) target stays fresh in the session."""
TAKEOVER_GRACE = 0.3
"""s of session time for a takeover to show in the state broadcast."""
CLIENT_ID = "mavlink"
"""The session's client id of every MAVLink link."""


@dataclass
class Px4Machine:
    """PX4's commander and navigator, as far as this vehicle needs them (module doc).

    Inputs: ``arm``, ``set_mode``, ``takeoff``, ``land``, ``rtl``, ``offboard_setpoint``,
    ``manual_control``, ``set_arm_target``; ``update(now, view)`` at the telemetry rate
    runs failsafes and the autonomous modes.  Each returns commands for the session
    (module doc) in ``self.outbox``; the caller drains it with :meth:`take_commands`.
    ``now`` is the vehicle's clock, s: the session's simulated time, as PX4 SITL's in
    lockstep (the endpoint passes its latest state's time); every timer (COM_OF_LOSS_T,
    COM_RC_LOSS_T, COM_DISARM_LAND, the ramps of the AUTO modes) runs on it.
    """

    params: Parameters
    q_arm_lower: np.ndarray
    q_arm_upper: np.ndarray
    ground_z: float = 0.0
    world: bool = False
    rotor_max_thrust: np.ndarray | None = None
    """(n_rotors,) N: each rotor's full thrust (SERVO_OUTPUT_RAW's scale; None: unknown)."""
    armed: bool = False
    mode: tuple[int, int] = HOLD
    landed: bool = True
    view: VehicleView | None = None
    home_W: np.ndarray | None = None
    origin: GeodeticOrigin = field(default_factory=GeodeticOrigin)
    plans: mission.Plans = field(default_factory=mission.Plans)
    events: list[Event] = field(default_factory=list)
    outbox: list[tuple[str, dict]] = field(default_factory=list)

    def __post_init__(self):
        self._last_offboard = -math.inf
        self._offboard_fields: dict | None = None
        self._last_manual = -math.inf
        self._ramps: list[Ramp] = []
        self._rtl_phase = ""
        self._hold_W: np.ndarray | None = None
        self._hold_yaw = 0.0
        self._last_resend = -math.inf
        self._low_since: float | None = None
        self._landed_at: float | None = None
        self._armed_at = -math.inf
        self._arm_target: np.ndarray | None = None
        self._started = False
        self._took_over_t = -math.inf
        self._mission_landing = False
        self._run: mission.MissionRun | None = None
        self._run_version = -1
        self._fence: tuple[int, mission.Fence] | None = None
        self._breached = False
        self.battery = Battery(self.params)
        """The simulated pack (:mod:`aerialmanip.live.battery`), drawn by the rotors' thrust."""
        self._battery_acted = CHARGE_OK
        self._cruise: float | None = None
        """DO_CHANGE_SPEED's horizontal speed, m/s (None: MPC_XY_CRUISE)."""
        self._yaw_turn: tuple[float, float, float, float] | None = None
        """CONDITION_YAW in progress: (start yaw, signed turn, rate, t0) (ENU, rad, rad/s, s)."""
        self._orbit: tuple[np.ndarray, float, float, int, float, float] | None = None
        """DO_ORBIT: (centre_W, radius m (> 0 clockwise), speed m/s, yaw behaviour, start angle rad, t0 s)."""
        self._paused: tuple | None = None
        """DO_PAUSE_CONTINUE: what a pause stopped (the mode, a go-to goal)."""
        self.mission_reports: list[tuple[str, int]] = []
        """("reached", seq) and ("current", seq) for MISSION_ITEM_REACHED / MISSION_CURRENT, drained by the endpoint."""
        self.reached_log: list[tuple[float, int, np.ndarray]] = []
        """(session time s, seq, p_W (3,) m) of each mission item completed: what was flown, for diagnosis."""

    # -- state ------------------------------------------------------------------------------
    def take_commands(self) -> list[tuple[str, dict]]:
        out, self.outbox = self.outbox, []
        return out

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def landed_state(self) -> int:
        if self.landed:
            return ON_GROUND
        if self.mode == TAKEOFF:
            return TAKING_OFF
        if self._descending():
            return LANDING
        return IN_AIR

    def prearm_ok(self) -> bool:
        """PX4's pre-arm checks, ours: a fresh vehicle state, level (< 30 deg), rotors not saturated."""
        v = self.view
        return v is not None and v.tilt_deg < PREARM_MAX_TILT_DEG and not v.rotor_saturated

    def height(self) -> float:
        """Height above the ground (m), 0 before the first state."""
        return 0.0 if self.view is None else float(self.view.p_W[2] - self.ground_z)

    def _event(self, now: float, reason: str) -> None:
        self.events.append(Event(now, self.mode_name, reason))

    # -- commands (each returns a MAV_RESULT) ---------------------------------------------------
    def _take_control(self) -> None:
        self.outbox.append(("takeover", {}))
        self._took_over_t = self.view.t if self.view is not None else -math.inf

    def has_control(self) -> bool:
        """No other client (the console) is the session's operator (a takeover we sent
        counts until a state newer than it has had time to show it)."""
        v = self.view
        return v is None or v.operator in (None, CLIENT_ID) or v.t - self._took_over_t < TAKEOVER_GRACE

    def arm(self, now: float, arm: bool) -> int:
        if arm:
            if self.armed:
                return ACCEPTED
            if not self.prearm_ok():
                return DENIED
            self.armed, self._armed_at = True, now
            self._event(now, "armed")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        if not self.landed:
            return DENIED  # in the air: nothing here cuts the rotors (module doc)
        self._disarm(now, "disarmed")
        return ACCEPTED

    def set_mode(self, now: float, mode: tuple[int, int]) -> int:
        """A mode change (an explicit command: an accepted one takes control)."""
        if mode == self.mode and self.has_control() and not self._holding_for_another():
            return ACCEPTED
        if mode == OFFBOARD:
            if now - self._last_offboard > self.params["COM_OF_LOSS_T"]:
                return DENIED  # PX4: offboard needs a setpoint stream first
            self._take_control()
            self._enter(now, OFFBOARD, "set mode")
            self._forward_offboard(now)
            return ACCEPTED
        if mode == POSITION:
            if now - self._last_manual > self.params["COM_RC_LOSS_T"]:
                return DENIED  # PX4: no manual control input
            self._take_control()
            self._enter(now, POSITION, "set mode")
            return ACCEPTED
        if mode == HOLD:
            self._take_control()
            if self._holding_for_another():
                self._hold_actively(now)  # a failsafe's or a takeover's hold: MAVLink's own again
            else:
                self._enter_hold(now, "set mode")
            return ACCEPTED
        if mode == TAKEOFF:
            return self.takeoff(now, math.nan)
        if mode == LAND:
            return self.land(now)
        if mode == RTL:
            return self.rtl(now)
        if mode == MISSION:
            return self.start_mission(now)
        return UNSUPPORTED

    def takeoff(self, now: float, altitude_above_home: float) -> int:
        """Climb to ``altitude_above_home`` m (NaN: MIS_TAKEOFF_ALT), then Hold.  In the air
        and already higher, it stays at its altitude (PX4: "Already higher than takeoff altitude")."""
        if not self.armed or self.view is None:
            return DENIED
        if not math.isfinite(altitude_above_home):
            altitude_above_home = self.params["MIS_TAKEOFF_ALT"]
        if not 0.0 < altitude_above_home <= 100.0:
            return DENIED
        self._take_control()
        home_z = self.home_W[2] if self.home_W is not None else self.ground_z
        p = self.view.p_W
        goal = np.array([p[0], p[1], home_z + altitude_above_home])
        higher = not self.landed and p[2] > goal[2]
        if higher:
            goal[2] = p[2]
        self._enter(now, TAKEOFF, "takeoff" + (": already higher than takeoff altitude" if higher else ""))
        self._hold_yaw = self.view.yaw
        self._ramps = [Ramp(p.copy(), goal, self.params["MPC_TKO_SPEED"], now)]
        self.landed = False
        self._fly_ramp(now)
        return ACCEPTED

    def land(self, now: float) -> int:
        if self.view is None:
            return DENIED
        if self.landed:
            return ACCEPTED
        self._take_control()
        p = self.view.p_W
        self._enter(now, LAND, "land")
        self._hold_yaw = self.view.yaw
        self._ramps = [Ramp(p.copy(), np.array([p[0], p[1], self.ground_target_z]), self.params["MPC_LAND_SPEED"], now)]
        self._fly_ramp(now)
        return ACCEPTED

    def rtl(self, now: float) -> int:
        """Climb to RTL_RETURN_ALT (if lower), fly over the closest safe point (home or a
        rally point, PX4's RTL_TYPE 0) at MPC_XY_CRUISE, land there."""
        if self.view is None or self.home_W is None or not self.armed:
            return DENIED
        if self.landed:
            return DENIED
        self._take_control()
        p = self.view.p_W.copy()
        safe = self.safe_point(p)
        up = np.array([p[0], p[1], max(p[2], self.home_W[2] + self.params["RTL_RETURN_ALT"])])
        over_home = np.array([safe[0], safe[1], up[2]])
        down = np.array([safe[0], safe[1], self.ground_target_z])
        self._enter(now, RTL, "return")
        self._hold_yaw = self.view.yaw
        self._ramps = [
            Ramp(p, up, self.params["MPC_TKO_SPEED"], now),
            Ramp(up, over_home, self.xy_speed(), math.inf),
            Ramp(over_home, down, self.params["MPC_LAND_SPEED"], math.inf),
        ]
        self._rtl_phase = "climb"
        self._fly_ramp(now)
        return ACCEPTED

    def safe_point(self, p_W: np.ndarray) -> np.ndarray:
        """The closest (horizontally) of home and the rally points, W (3,) m."""
        points = [self.home_W] + [self._place(item, p_W) for item in self.plans.items[mission.RALLY]]
        return min(points, key=lambda q: float(np.linalg.norm(q[:2] - p_W[:2]))).copy()

    def go_to(self, now: float, goal_W: np.ndarray, yaw: float | None = None, speed: float | None = None,
              reason: str = "go to") -> int:
        """Fly to goal_W (3,) m in a straight line and hold there, turned to ``yaw`` (ENU, rad;
        None: as it is) (QGC's "go to location", MAVSDK's goto_location, NAV_LOITER_UNLIM):
        horizontally at ``speed`` m/s (None: DO_CHANGE_SPEED's or MPC_XY_CRUISE), within
        MPC_XY_VEL_MAX, vertically within MPC_Z_VEL_MAX_UP/DN."""
        if not self.armed or self.landed or self.view is None:
            return DENIED
        self._take_control()
        self._enter(now, HOLD, reason)
        self._hold_W = np.array([goal_W[0], goal_W[1], max(goal_W[2], self.ground_z + LAND_DETECT_HEIGHT)])
        self._hold_yaw = self.view.yaw if yaw is None else float(yaw)
        start = self.view.p_W.copy()
        self._ramps = [Ramp(start, self._hold_W.copy(), mission.leg_speed(start, self._hold_W, self.xy_speed(speed), self.params), now)]
        self._fly_ramp(now)
        return ACCEPTED

    # -- guided commands (PX4's navigator in Hold / Loiter, and Orbit) ------------------------------
    def xy_speed(self, wanted: float | None = None) -> float:
        """The horizontal speed of guided legs and RTL, m/s: ``wanted`` (> 0), else
        DO_CHANGE_SPEED's, else MPC_XY_CRUISE; never above MPC_XY_VEL_MAX."""
        speed = wanted if wanted is not None and wanted > 0.0 else (self._cruise or self.params["MPC_XY_CRUISE"])
        return min(speed, self.params["MPC_XY_VEL_MAX"])

    def change_speed(self, now: float, kind: float, speed: float) -> int:
        """MAV_CMD_DO_CHANGE_SPEED: kind 0 / 1 (air / ground speed) sets the horizontal speed of
        go-to legs, RTL and the mission (-1: keep, -2: back to MPC_XY_CRUISE); 2 / 3 (climb /
        descent) are accepted and not used (the vertical rates are MPC_Z_VEL_MAX_UP/DN)."""
        if kind not in (0.0, 1.0, 2.0, 3.0) or not (speed > 0.0 or speed in (-1.0, -2.0)):
            return DENIED
        if kind in (0.0, 1.0) and speed != -1.0:
            self._cruise = float(speed) if speed > 0.0 else None
            self.mission_run().cruise = self._cruise
            if self.mode == HOLD and self._ramps and self.view is not None:  # a go-to under way: on at the new speed
                start = self._ramps[0].at(now)
                self._ramps = [Ramp(start, self._hold_W.copy(), mission.leg_speed(start, self._hold_W, self.xy_speed(), self.params), now)]
        self._event(now, f"speed {speed:g} m/s" if speed > 0 else "speed default")
        return ACCEPTED

    def set_home(self, now: float, home_W: np.ndarray | None) -> int:
        """MAV_CMD_DO_SET_HOME: home at home_W (3,) m (None: where the vehicle is)."""
        if self.view is None:
            return TEMPORARILY_REJECTED
        self.home_W = (self.view.p_W if home_W is None else np.asarray(home_W, float)).copy()
        self._event(now, "home set")
        return ACCEPTED

    def condition_yaw(self, now: float, angle_deg: float, rate_deg_s: float, direction: float, relative: bool) -> int:
        """MAV_CMD_CONDITION_YAW in Hold (and a go-to): turn to ``angle_deg`` (NED heading; with
        ``relative`` by that much) at ``rate_deg_s`` (<= 0 or NaN: the session's yaw-rate limit),
        ``direction`` -1 counter-clockwise, 1 clockwise, 0 the shorter way."""
        if self.view is None or not self.armed or self.landed or self.mode != HOLD or self._hold_W is None:
            return DENIED
        if not math.isfinite(angle_deg) or direction not in (-1.0, 0.0, 1.0):
            return DENIED
        yaw_ned = frames.yaw_ned_from_enu(self._hold_yaw)
        if relative:
            turn_ned = math.radians(abs(angle_deg)) * (-1.0 if direction < 0 or (direction == 0 and angle_deg < 0) else 1.0)
        else:
            turn_ned = (math.radians(angle_deg) - yaw_ned + math.pi) % (2 * math.pi) - math.pi  # the shorter way
            if direction > 0 and turn_ned < 0:
                turn_ned += 2 * math.pi
            elif direction < 0 and turn_ned > 0:
                turn_ned -= 2 * math.pi
        rate = math.radians(rate_deg_s) if math.isfinite(rate_deg_s) and rate_deg_s > 0 else math.inf
        self._take_control()
        self._yaw_turn = (self._hold_yaw, -turn_ned, rate, now)  # NED clockwise = ENU negative
        self._event(now, f"yaw {math.degrees(turn_ned):+.0f} deg")
        self._turn(now)
        if not self._ramps:
            self._send_setpoint(now, {"position_W": self._hold_W.copy(), "yaw": self._hold_yaw})
        return ACCEPTED

    def _turn(self, now: float) -> None:
        """CONDITION_YAW's heading now (the Hold or go-to re-sends it)."""
        start, turn, rate, t0 = self._yaw_turn
        done = min(abs(turn), rate * (now - t0))
        self._hold_yaw = start + math.copysign(done, turn)
        if done >= abs(turn):
            self._yaw_turn = None

    def orbit(self, now: float, centre_W: np.ndarray, radius: float, speed: float, yaw_behaviour: int) -> int:
        """MAV_CMD_DO_ORBIT: circle centre_W (3,) m (its altitude flown) at ``radius`` m
        (positive clockwise seen from above, as MAVLink) and ``speed`` m/s (NaN: 1 m/s),
        within MPC_XY_VEL_MAX; facing per ORBIT_YAW_BEHAVIOUR (0 the centre, 1 the first
        heading, 2 uncontrolled: as it is, 3 the direction of flight, 4 as 2)."""
        if self.view is None or not self.armed or self.landed:
            return DENIED
        if not (ORBIT_RADIUS_MIN <= abs(radius) <= self.params["MC_ORBIT_RAD_MAX"]) or yaw_behaviour not in range(5):
            return DENIED
        speed = ORBIT_SPEED_DEFAULT if not math.isfinite(speed) or speed <= 0 else speed
        speed = min(speed, self.params["MPC_XY_VEL_MAX"])
        self._take_control()
        self._enter(now, ORBIT, "orbit")
        offset = self.view.p_W[:2] - centre_W[:2]
        angle = math.atan2(offset[1], offset[0]) if float(np.linalg.norm(offset)) > 1e-6 else 0.0
        self._hold_yaw = self.view.yaw
        self._orbit = (np.asarray(centre_W, float).copy(), float(radius), float(speed), int(yaw_behaviour), angle, now)
        self._fly_orbit(now)
        return ACCEPTED

    def orbit_point(self, now: float) -> tuple[np.ndarray, float]:
        """The orbit's target now, W (3,) m, and the yaw it asks for (ENU, rad)."""
        centre, radius, speed, behaviour, angle0, t0 = self._orbit
        r = abs(radius)
        # clockwise seen from above (MAVLink's positive radius) is a decreasing ENU angle
        angle = angle0 - math.copysign(speed / r * (now - t0), radius)
        p = np.array([centre[0] + r * math.cos(angle), centre[1] + r * math.sin(angle), centre[2]])
        if behaviour == ORBIT_FACE_CENTER:
            yaw = angle + math.pi
        elif behaviour == ORBIT_FACE_TANGENT:
            yaw = angle - math.copysign(math.pi / 2, radius)
        else:
            yaw = self._hold_yaw
        return p, yaw

    def _fly_orbit(self, now: float) -> None:
        if now - self._last_resend < RESEND_PERIOD:
            return
        p, yaw = self.orbit_point(now)
        self._send_setpoint(now, {"position_W": p, "yaw": yaw})

    def pause(self, now: float, pause: bool) -> int:
        """MAV_CMD_DO_PAUSE_CONTINUE: 0 pause (hold where it is: a mission, a go-to, an orbit,
        RTL); 1 continue what was paused (DENIED if nothing was)."""
        if self.view is None or not self.armed or self.landed:
            return DENIED
        if pause:
            if self.mode == HOLD and self._ramps:
                self._paused = (HOLD, self._hold_W.copy(), self._hold_yaw)
            elif self.mode in (MISSION, RTL, ORBIT):
                self._paused = (self.mode, self._orbit)
            elif self.mode == HOLD:
                self._paused = None  # holding already: nothing to continue
            else:
                return DENIED  # Position and Offboard: the operator's own input, nothing to pause
            self._take_control()
            self._enter_hold(now, "pause")
            return ACCEPTED
        paused, self._paused = self._paused, None
        if paused is None or self.mode != HOLD:
            return DENIED
        if paused[0] == MISSION:
            return self.start_mission(now)
        if paused[0] == RTL:
            return self.rtl(now)
        if paused[0] == ORBIT:
            centre, radius, speed, behaviour, _, _ = paused[1]
            return self.orbit(now, centre, radius, speed, behaviour)
        return self.go_to(now, paused[1], paused[2], reason="continue")

    def set_arm_target(self, now: float, actuator: list[float]) -> int:
        """MAV_CMD_DO_SET_ACTUATOR: actuator i in -1..1 maps joint i linearly over its
        range (-1 -> lower limit, 1 -> upper); NaN leaves that joint's target as it is."""
        n = len(self.q_arm_lower)
        values = [float(a) for a in actuator[:n]]
        if any(math.isfinite(a) and not -1.0 <= a <= 1.0 for a in values):
            return DENIED
        if all(not math.isfinite(a) for a in values):
            return ACCEPTED
        target = self._set_arm_actuators(values)
        self._take_control()
        if self._holding_for_another():
            self._hold_actively(now)  # nothing would re-send the target: hold, and re-send both
        else:
            self.outbox.append(("setpoint", {"arm_target": target.copy(), "timeout": AUTO_TIMEOUT}))
        return ACCEPTED

    def _set_arm_actuators(self, values: list[float]) -> np.ndarray:
        """The arm's new target from actuator values in -1..1 (NaN: that joint's as it is)."""
        base = self._arm_target if self._arm_target is not None else (
            self.view.q_arm.copy() if self.view is not None else 0.5 * (self.q_arm_lower + self.q_arm_upper))
        target = base.copy()
        for i, a in enumerate(values[:len(target)]):
            if math.isfinite(a):
                target[i] = self.q_arm_lower[i] + 0.5 * (a + 1.0) * (self.q_arm_upper[i] - self.q_arm_lower[i])
        self._arm_target = target
        return target

    def gripper(self, now: float, grab: bool) -> int:
        """MAV_CMD_DO_GRIPPER: close (grab) or open the gripper; in a world it holds the
        graspable object within reach of the tool tip (nothing to grip without a world: DENIED)."""
        if self.view is None:
            return TEMPORARILY_REJECTED
        if self.view.landed is None:
            return DENIED
        self._take_control()
        self.outbox.append(("grip" if grab else "ungrip", {}))
        self._event(now, "gripper " + ("grab" if grab else "release"))
        return ACCEPTED

    @property
    def ground_target_z(self) -> float:
        """Where the ground targets are, m (W): the ground; in a world LAND_PRESS below standing."""
        return self.ground_z - LAND_PRESS if self.world else self.ground_z

    @property
    def arm_target(self) -> np.ndarray | None:
        return None if self._arm_target is None else self._arm_target.copy()

    # -- missions (PX4's navigator in AUTO.MISSION) ------------------------------------------------
    def mission_run(self) -> mission.MissionRun:
        """The run of the stored mission (a new one when the mission was replaced)."""
        version = self.plans.version[mission.MISSION]
        if self._run is None or self._run_version != version:
            was_flying = self._run is not None and self.mode == MISSION
            self._run = mission.MissionRun(self.plans.items[mission.MISSION], self._place, self.params, self.ground_target_z)
            self._run_version = version
            if was_flying:
                self._run.resume()  # a new mission in AUTO.MISSION: flown from its start
            self.mission_reports.append(("current", self._run.current))
        return self._run

    def start_mission(self, now: float, first: int | None = None) -> int:
        """AUTO.MISSION (DO_SET_MODE, MAV_CMD_MISSION_START): fly the mission from its
        current item (``first``: from that one); a finished mission starts again."""
        run = self.mission_run()
        if not run.items or not self.armed or self.view is None:
            return DENIED
        if first is not None and not run.set_current(first):
            return DENIED
        if self.landed and run.items[run.current].command != mission.NAV_TAKEOFF:
            return DENIED  # from the ground a mission starts with its takeoff (module doc)
        self._take_control()
        self._enter(now, MISSION, "mission")
        self._hold_yaw = self.view.yaw
        run.resume()
        self.mission_reports.append(("current", run.current))
        self._fly_mission(now)
        return ACCEPTED

    def set_mission_current(self, now: float, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: continue at item ``seq``."""
        run = self.mission_run()
        if not run.set_current(seq):
            return False
        if self.mode == MISSION:
            run.resume()
        self.mission_reports.append(("current", run.current))
        return True

    def mission_status(self) -> tuple[int, int, int, int]:
        """MISSION_CURRENT's (seq, total, mission_state, mission_mode)."""
        run = self.mission_run()
        return run.current, len(run.items), run.state, mission.IN_MISSION_MODE if self.mode == MISSION else mission.SUSPENDED

    def _fly_mission(self, now: float) -> None:
        run, view = self.mission_run(), self.view
        if not run.items:
            self._enter_hold(now, "mission cleared")
            return
        before = run.current
        step = run.step(view.t, view.p_W, view.yaw, self.landed)
        if run.current != before or step.reached:  # PX4's order: MISSION_CURRENT, then MISSION_ITEM_REACHED
            self.mission_reports.append(("current", run.current))
        for seq in step.reached:
            self.mission_reports.append(("reached", seq))
            self.reached_log.append((view.t, seq, view.p_W.copy()))
        if step.actuators is not None:
            self._set_arm_actuators(step.actuators)
        if step.grab is not None and self.world:
            self.outbox.append(("grip" if step.grab else "ungrip", {}))
            self._event(now, "mission gripper " + ("grab" if step.grab else "release"))
        if step.takeoff and self.landed:
            self.landed = False
            self._event(now, "mission takeoff")
        self._mission_landing = step.landing
        if step.rtl:
            self.rtl(now)
            return
        if step.target_W is not None and (now - self._last_resend >= RESEND_PERIOD or step.reached or step.actuators is not None):
            self._hold_yaw = step.yaw
            self._send_setpoint(now, {"position_W": step.target_W, "yaw": step.yaw})

    def _place(self, item: mission.Item, p_now_W: np.ndarray | None = None) -> np.ndarray:
        """Where a plan item is, W (3,) m: lat/lon (1e-7 deg; both 0: above p_now_W), altitude
        in the item's frame (AMSL, or above home: the terrain frames too, the ground is flat)."""
        home_z = self.home_W[2] if self.home_W is not None else self.ground_z
        if item.frame in mission.AMSL_FRAMES:
            altitude = item.z
        else:
            altitude = self.origin.geodetic(np.array([0.0, 0.0, home_z]))[2] + item.z
        if item.has_place or p_now_W is None:
            return self.origin.enu(item.x * 1e-7, item.y * 1e-7, altitude)
        up = self.origin.enu(self.origin.lat_deg, self.origin.lon_deg, altitude)[2]
        return np.array([p_now_W[0], p_now_W[1], up])

    def fence(self) -> mission.Fence:
        version = self.plans.version[mission.FENCE]
        if self._fence is None or self._fence[0] != version:
            self._fence = (version, mission.Fence.from_items(self.plans.items[mission.FENCE], self._place))
        return self._fence[1]

    def _check_fence(self, now: float, view: VehicleView) -> None:
        """A breach (flying, outside the fence) acts once, by GF_ACTION, until back inside."""
        fence = self.fence()
        if not self.armed or self.landed or fence.empty or fence.inside(view.p_W):
            self._breached = False
            return
        if self._breached:
            return
        self._breached = True
        action = int(self.params["GF_ACTION"])
        if action == GF_NONE:
            return
        self._event(now, f"geofence breached: {GF_ACTION_NAMES[action]}")
        if action == GF_HOLD:
            self._enter_hold(now, "geofence breach")
        elif action == GF_RETURN:
            self.rtl(now)
        elif action in (GF_TERMINATE, GF_LAND):
            self.land(now)  # no flight termination here: a simulated manipulator lands instead

    def _check_battery(self, now: float, view: VehicleView) -> None:
        """The pack drawn since the last state; each worse charge state acts once (PX4's
        battery failsafe): low warns; critical acts by COM_LOW_BAT_ACT (0 warning, 2 land,
        3 return); emergency lands (unless 0)."""
        self.battery.update(view.t, self.armed, view.rotor_thrusts)
        state = self.battery.charge_state
        if state <= self._battery_acted or not self.armed:
            self._battery_acted = min(self._battery_acted, state) if self.armed else CHARGE_OK
            return
        self._battery_acted = state
        action = int(self.params["COM_LOW_BAT_ACT"])
        percent = round(100 * self.battery.remaining)
        if state == CHARGE_LOW or action not in (2, 3) or self.landed:
            self._event(now, f"battery {CHARGE_NAMES[state]}: {percent}% remaining")
        elif state == CHARGE_CRITICAL and action == 3:
            self._event(now, f"battery critical: {percent}%, return")
            self.rtl(now)
        else:
            self._event(now, f"battery {CHARGE_NAMES[state]}: {percent}%, land")
            if self.mode != LAND:
                self.land(now)

    # -- operator streams -------------------------------------------------------------------------
    def offboard_setpoint(self, now: float, fields: dict) -> None:
        """A SET_POSITION_TARGET_LOCAL_NED already converted to setpoint fields (ENU)."""
        self._last_offboard = now
        self._offboard_fields = fields
        if self.mode == OFFBOARD:
            self._forward_offboard(now)

    def manual_control(self, now: float, forward: float, right: float, up: float, yaw_right: float) -> None:
        """MANUAL_CONTROL sticks, each in -1..1 (``up``: 0 at centre).  In Position mode:
        velocity in the heading frame, PX4's MPC_* speeds at full stick."""
        self._last_manual = now
        if self.mode != POSITION or not self.armed or self.view is None:
            return
        yaw = self.view.yaw
        c, s = math.cos(yaw), math.sin(yaw)
        full_stick = min(self.params["MPC_VEL_MANUAL"], self.params["MPC_XY_VEL_MAX"])
        v_fwd = forward * full_stick
        v_left = -right * full_stick
        v_up = up * (self.params["MPC_Z_VEL_MAX_UP"] if up > 0 else self.params["MPC_Z_VEL_MAX_DN"])
        if self.landed:
            if v_up <= 0.0:
                return  # sticks on the ground do nothing until the throttle goes up
            self.landed = False
            self._event(now, "take off in Position mode")
        velocity_W = np.array([c * v_fwd - s * v_left, s * v_fwd + c * v_left, v_up])
        yaw_rate = -math.radians(self.params["MPC_MAN_Y_MAX"]) * yaw_right  # NED yaw right = ENU negative
        self._send_setpoint(now, {"velocity_W": velocity_W, "yaw_rate": yaw_rate, "timeout": self.params["COM_RC_LOSS_T"]})

    # -- the periodic step --------------------------------------------------------------------------
    def update(self, now: float, view: VehicleView | None) -> None:
        """Failsafes, autonomous modes, landing detection, auto-disarm (call at >= 10 Hz)."""
        if view is None:
            return
        self.view = view
        if not self._started:
            self._start(now, view)
        if not self.has_control() and (self.mode != HOLD or self._hold_W is not None):
            self._enter(now, HOLD, f"{view.operator} took control")
        elif self.mode == OFFBOARD and now - self._last_offboard > self.params["COM_OF_LOSS_T"]:
            self._failsafe(now, "offboard setpoints lost (COM_OF_LOSS_T)")
        elif self.mode == POSITION and now - self._last_manual > self.params["COM_RC_LOSS_T"]:
            self._failsafe(now, "manual control lost (COM_RC_LOSS_T)")
        if self.mode == HOLD and self._yaw_turn is not None:
            self._turn(now)
        if self.mode == MISSION and self.has_control():
            self._fly_mission(now)
        elif self.mode in (TAKEOFF, LAND, RTL) or (self.mode == HOLD and self._ramps):
            self._fly_ramp(now)
        elif self.mode == ORBIT:
            self._fly_orbit(now)
        elif self.mode == OFFBOARD and self._offboard_fields and self._offboard_fields.get("mixed"):
            self._forward_offboard(now)  # the position axes' loop runs at the tick, not at the client's rate
        elif self.mode == HOLD and self._hold_W is not None and now - self._last_resend >= RESEND_PERIOD:
            self._send_setpoint(now, {"position_W": self._hold_W.copy(), "yaw": self._hold_yaw})
        self._check_fence(now, view)
        self._check_battery(now, view)
        self._detect_landing(now, view)
        self._auto_disarm(now)

    def _start(self, now: float, view: VehicleView) -> None:
        """First state: home on the ground below; a vehicle in the air is armed, holding."""
        self._started = True
        self.world = self.world or view.landed is not None
        self.home_W = np.array([view.p_W[0], view.p_W[1], self.ground_z])
        self.landed = view.p_W[2] - self.ground_z < LAND_DETECT_HEIGHT or bool(view.landed)
        self.armed = not self.landed
        self._event(now, "start " + ("landed" if self.landed else "in the air, armed"))
        if self.landed and self.world:
            self._enter_hold(now, "standing on the ground")  # the feet carry it (ground_target_z)

    # -- helpers ------------------------------------------------------------------------------------
    def _enter(self, now: float, mode: tuple[int, int], reason: str) -> None:
        if self.mode == MISSION and mode != MISSION and self._run is not None:
            self._run.pause()  # Hold (or anything else) pauses; AUTO.MISSION resumes at the current item
        self._mission_landing = False
        self.mode = mode
        self._ramps = []
        self._rtl_phase = ""
        self._hold_W = None
        self._yaw_turn = None
        if mode != ORBIT:
            self._orbit = None
        self._event(now, reason)

    def _enter_hold(self, now: float, reason: str, at_W: np.ndarray | None = None) -> None:
        """Hold at at_W (3,) m, default where the vehicle is (on the ground if landed)."""
        self._enter(now, HOLD, reason)
        if self.view is not None:
            self._hold_W = self.view.p_W.copy() if at_W is None else np.array(at_W, float)
            if self.landed:
                self._hold_W[2] = self.ground_target_z
            self._hold_yaw = self.view.yaw
            self._send_setpoint(now, {"position_W": self._hold_W.copy(), "yaw": self._hold_yaw})

    def _holding_for_another(self) -> bool:
        """In Hold with no target of its own: the session's failsafe hold, or another
        operator's; the machine re-sends nothing."""
        return self.mode == HOLD and self._hold_W is None

    def _hold_actively(self, now: float) -> None:
        """From :meth:`_holding_for_another`: hold where the session holds, and re-send that
        (with the arm's target) from now on."""
        if self.view is None:
            return
        self._hold_W = (self.view.p_W if self.view.p_ref_W is None else self.view.p_ref_W).copy()
        if self.landed:
            self._hold_W[2] = self.ground_target_z
        self._hold_yaw = self.view.yaw
        self._send_setpoint(now, {"position_W": self._hold_W.copy(), "yaw": self._hold_yaw})

    def _failsafe(self, now: float, reason: str) -> None:
        """Operator lost: the session's hold (position and arm frozen), reported as Hold."""
        self._enter(now, HOLD, "failsafe: " + reason)
        self._arm_target = None
        self.outbox.append(("hold", {}))  # the session freezes its references; nothing re-sent

    def _forward_offboard(self, now: float) -> None:
        if self._offboard_fields is None or not self.armed:
            return
        fields = dict(self._offboard_fields, timeout=self.params["COM_OF_LOSS_T"])
        if fields.pop("mixed", False):
            fields["velocity_W"] = self._mixed_velocity(fields.pop("position_W"), fields["velocity_W"])
        if "position_W" in fields:
            fields["position_W"] = fields["position_W"].copy()
            fields["position_W"][2] = max(fields["position_W"][2], self.ground_z)
            if self.landed and fields["position_W"][2] > self.ground_z + LAND_DETECT_HEIGHT:
                self.landed = False
        if "velocity_W" in fields:  # PX4 limits an offboard velocity to MPC_XY_VEL_MAX horizontally
            v = np.array(fields["velocity_W"], float)
            horizontal = float(np.linalg.norm(v[:2]))
            if horizontal > self.params["MPC_XY_VEL_MAX"]:
                v[:2] *= self.params["MPC_XY_VEL_MAX"] / horizontal
            fields["velocity_W"] = v
        if self.landed and "velocity_W" in fields:
            if fields["velocity_W"][2] <= 0.0:
                return
            self.landed = False
        self._send_setpoint(now, fields)

    def _mixed_velocity(self, position_W: np.ndarray, velocity_W: np.ndarray) -> np.ndarray:
        """A target with a position on some axes and a velocity on the others (NaN: the other
        kind) as one velocity, m/s (W): PX4's position loop on the position axes (MPC_XY_P,
        MPC_Z_P), within MPC_XY_VEL_MAX and MPC_Z_VEL_MAX_UP/DN."""
        p = self.view.p_W
        target_z = max(position_W[2], self.ground_z) if math.isfinite(position_W[2]) else math.nan
        v = np.array(velocity_W, float)
        if math.isfinite(position_W[0]):
            v[:2] = self.params["MPC_XY_P"] * (position_W[:2] - p[:2])
        if math.isfinite(target_z):
            v[2] = np.clip(self.params["MPC_Z_P"] * (target_z - p[2]), -self.params["MPC_Z_VEL_MAX_DN"], self.params["MPC_Z_VEL_MAX_UP"])
        return v

    def _fly_ramp(self, now: float) -> None:
        if not self._ramps:
            return
        ramp = self._ramps[0]
        if ramp.t0 == math.inf:
            ramp.t0 = now
        target = ramp.at(now)
        if now - self._last_resend >= RESEND_PERIOD or ramp.done(now):
            self._send_setpoint(now, {"position_W": target, "yaw": self._hold_yaw})
        reached = self.view is not None and float(np.linalg.norm(self.view.p_W - ramp.goal)) < TARGET_REACHED
        if not ramp.done(now) or not reached:
            return
        if self.mode == TAKEOFF:
            self._enter_hold(now, "takeoff done", at_W=ramp.goal)
        elif self.mode == HOLD:
            self._ramps = []  # a go-to arrived: hold there (_hold_W is its goal)
        elif self.mode == RTL and len(self._ramps) > 1:
            self._ramps.pop(0)
            self._rtl_phase = "cruise" if len(self._ramps) == 2 else "land"

    def _detect_landing(self, now: float, view: VehicleView) -> None:
        descending_mode = self._descending()
        slow = float(np.linalg.norm(view.v_W)) < LAND_DETECT_SPEED
        # in a world, landing is a fact of contact (the feet carry the vehicle); else the ground's height
        low = slow and (bool(view.landed) if view.landed is not None else view.p_W[2] - self.ground_z < LAND_DETECT_HEIGHT)
        if self.landed or not descending_mode or not low:
            self._low_since = None
            return
        if self._low_since is None:
            self._low_since = now
        elif now - self._low_since >= LAND_DETECT_TIME:
            self.landed, self._landed_at = True, now
            self._event(now, "landed")

    def _descending(self) -> bool:
        return self.mode == LAND or (self.mode == RTL and self._rtl_phase == "land") or (self.mode == MISSION and self._mission_landing)

    def _auto_disarm(self, now: float) -> None:
        if not self.armed or not self.landed:
            return
        after_landing = self.params["COM_DISARM_LAND"]
        preflight = self.params["COM_DISARM_PRFLT"]
        if self._landed_at is not None and after_landing >= 0 and now - self._landed_at >= after_landing:
            self._disarm(now, "auto-disarm after landing (COM_DISARM_LAND)")
        elif self._landed_at is None and preflight >= 0 and now - self._armed_at >= preflight:
            self._disarm(now, "auto-disarm, no takeoff (COM_DISARM_PRFLT)")

    def _disarm(self, now: float, reason: str) -> None:
        self.armed = False
        self._landed_at = None
        self._enter_hold(now, reason)

    def _send_setpoint(self, now: float, fields: dict) -> None:
        self._last_resend = now
        if not self.has_control():
            return  # the session would refuse it: another client is the operator
        fields = dict(fields)
        fields.setdefault("timeout", AUTO_TIMEOUT)
        if self._arm_target is not None and "arm_target" not in fields:
            fields["arm_target"] = self._arm_target.copy()
        self.outbox.append(("setpoint", fields))
