"""The operator's command model: setpoints, their limits, and the references they make.

Every way in (keyboard, gamepad, VR, a websocket program, MAVLink) turns its input into
a :class:`Setpoint`; :class:`OperatorReferences` turns the stream of setpoints into the
references of the control stack (a :class:`~aerialmanip.stack.contract.ReferenceSource`).
Pure computation, no I/O.  Conventions: :mod:`aerialmanip.frames` (ENU world W).

How a setpoint is read (docs/teleop.md, "Command model"):

* rates (``velocity_W``, ``yaw_rate``, ``arm_rate``): a missing rate means zero; the
  latest setpoint replaces the one before;
* absolute targets (``position_W``, ``yaw``, ``arm_target``, ``ee_target_W``): flown to
  at the rate limits and kept until reached or replaced: a later setpoint giving the
  rate of the same quantity (or a new target) cancels the target;
* an end-effector target moves vehicle and arm together (damped least-squares
  differential IK, :mod:`aerialmanip.live.ik`); it overrides the rates;
* input older than its timeout (``CommandLimits.stale_timeout``, PX4's COM_RC_LOSS_T
  0.5 s, or the setpoint's own ``timeout``) is a failsafe: the vehicle holds where it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import ConfigError
from ..stack.contract import ReferenceSample
from ..params import show, vector3

SOURCES = ("keyboard", "gamepad", "xr", "ws", "mavlink", "script")
FRAMES = ("world", "heading")
MODES = ("flying", "hold", "failsafe")
JOINT_LIMIT_MARGIN = 0.02  # rad kept clear of each joint limit
TARGET_GAIN = 2.0  # 1/s: absolute targets are approached no faster than this exponential near arrival
ARRIVED_M = 1e-4  # m (or rad): a target closer than this is reached


def _is_number(value) -> bool:
    """A real number, not a bool or a string (JSON's true and "1" are not numbers)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _finite_tuple(owner: str, name: str, value, length: int | None = None) -> tuple[float, ...] | None:
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not all(_is_number(x) for x in np.ravel(np.asarray(value, dtype=object))):
        raise ConfigError(f"{owner}.{name} must be a list of numbers, got {show(value)}")
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name} must be a list of numbers, got {show(value)}") from None
    if array.ndim != 1 or (length is not None and array.size != length):
        expected = f"{length} numbers" if length is not None else "a list of numbers"
        raise ConfigError(f"{owner}.{name} must be {expected}, got {show(value)}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{owner}.{name} must be finite, got {show(value)}")
    return tuple(float(x) for x in array)


def _finite_number(owner: str, name: str, value) -> float | None:
    if value is None:
        return None
    if not _is_number(value):
        raise ConfigError(f"{owner}.{name} must be a number, got {show(value)}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name} must be a number, got {show(value)}") from None
    if not math.isfinite(number):
        raise ConfigError(f"{owner}.{name} must be finite, got {show(value)}")
    return number


@dataclass(frozen=True)
class Setpoint:
    """One operator input; every field optional (None: not given).

    velocity_W (3,) m/s, ENU world (or the heading frame when ``frame`` is "heading":
    x forward along the current heading, y left, z up).  yaw_rate rad/s.
    arm_rate (n_arm,) rad/s.  position_W (3,) m: an absolute position target.
    yaw rad: an absolute heading.  arm_target (n_arm,) rad: absolute joint targets.
    ee_target_W (3,) m: a target for the end effector.  source: who sent it (one of
    ``SOURCES``).  timeout s: how long this input stays fresh (None: the limits').

    Validated on construction (finite, 3 components where 3 are due); values beyond
    the limits are clipped by :class:`OperatorReferences`, not rejected.
    """

    velocity_W: tuple | None = None
    yaw_rate: float | None = None
    arm_rate: tuple | None = None
    position_W: tuple | None = None
    yaw: float | None = None
    arm_target: tuple | None = None
    ee_target_W: tuple | None = None
    source: str = "script"
    frame: str = "world"
    timeout: float | None = None

    def __post_init__(self):
        owner = "Setpoint"
        for name in ("velocity_W", "position_W", "ee_target_W"):
            object.__setattr__(self, name, _finite_tuple(owner, name, getattr(self, name), 3))
        for name in ("arm_rate", "arm_target"):
            object.__setattr__(self, name, _finite_tuple(owner, name, getattr(self, name)))
        for name in ("yaw_rate", "yaw"):
            object.__setattr__(self, name, _finite_number(owner, name, getattr(self, name)))
        if self.source not in SOURCES:
            raise ConfigError(f"{owner}.source must be one of {', '.join(SOURCES)}, got {show(self.source)}")
        if self.frame not in FRAMES:
            raise ConfigError(f"{owner}.frame must be one of {', '.join(FRAMES)}, got {show(self.frame)}")
        if self.timeout is not None:
            timeout = _finite_number(owner, "timeout", self.timeout)
            if timeout <= 0.0:
                raise ConfigError(f"{owner}.timeout must be positive, got {show(self.timeout)}")
            object.__setattr__(self, "timeout", timeout)

    def given(self) -> dict:
        """The fields that were given, JSON-plain (for the recording)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}


@dataclass(frozen=True)
class CommandLimits:
    """What an operator may ask for.

    max_speed_W (3,) m/s per world axis.  max_acceleration m/s^2 (norm of the
    reference's acceleration).  max_yaw_rate rad/s, max_yaw_acceleration rad/s^2.
    max_joint_rate rad/s.  max_ee_speed m/s (end-effector mode).  geofence_min_W,
    geofence_max_W (3,) m: the box the position reference stays in.  stale_timeout s:
    input older than this is a failsafe (PX4's COM_RC_LOSS_T).
    """

    max_speed_W: tuple = (2.0, 2.0, 1.0)
    max_acceleration: float = 2.0
    max_yaw_rate: float = 1.0
    max_yaw_acceleration: float = 4.0
    max_joint_rate: float = 1.0
    max_ee_speed: float = 0.5
    max_ee_distance: float = 2.0
    geofence_min_W: tuple = (-20.0, -20.0, 0.2)
    geofence_max_W: tuple = (20.0, 20.0, 10.0)
    stale_timeout: float = 0.5

    def __post_init__(self):
        owner = "CommandLimits"
        object.__setattr__(self, "max_speed_W", vector3(owner, "max_speed_W", self.max_speed_W))
        for name in ("max_acceleration", "max_yaw_rate", "max_yaw_acceleration", "max_joint_rate", "max_ee_speed",
                     "max_ee_distance", "stale_timeout"):
            value = _finite_number(owner, name, getattr(self, name))
            if value is None or value <= 0.0:
                raise ConfigError(f"{owner}.{name} must be positive and finite, got {show(getattr(self, name))}")
            object.__setattr__(self, name, value)
        low = vector3(owner, "geofence_min_W", self.geofence_min_W, positive=False)
        high = vector3(owner, "geofence_max_W", self.geofence_max_W, positive=False)
        if not all(a < b for a, b in zip(low, high)):
            raise ConfigError(f"{owner}: geofence_min_W {show(low)} must be below geofence_max_W {show(high)} on every axis")
        object.__setattr__(self, "geofence_min_W", low)
        object.__setattr__(self, "geofence_max_W", high)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _approach_speed(distance: float, max_speed: float, max_acceleration: float) -> float:
    """The speed to close ``distance`` without overshoot: the braking curve, then linear near arrival."""
    return min(max_speed, math.sqrt(2.0 * max_acceleration * distance), TARGET_GAIN * distance)


class OperatorReferences:
    """The references a live operator makes: a ReferenceSource for the simulator.

    n_arm : number of arm joints; q_arm_lower, q_arm_upper (n_arm,) rad: joint limits.
    p_W (3,) m, yaw rad, q_arm (n_arm,) rad: where the references start (the vehicle).
    limits : :class:`CommandLimits`.  ik : an :class:`~aerialmanip.live.ik.EndEffectorIK`
    (None: end-effector targets are refused).

    ``command(t, setpoint)`` takes an input at time t (s); ``sample(t)`` advances the
    references to t and returns them; ``hold(t)`` freezes them (``failsafe=True``: the
    same, reported as a failsafe).  ``measure``, when set, is a callable returning the
    vehicle's (p_WB (3,), q_arm (n_arm,)): a hold freezes there rather than at the
    reference.  ``mode`` is "flying", "hold" or "failsafe" (since ``mode_since``, s);
    ``source`` the last input's, received at ``last_input_t`` (s).
    """

    def __init__(self, n_arm: int, q_arm_lower, q_arm_upper, p_W=(0.0, 0.0, 1.5), yaw: float = 0.0, q_arm=None,
                 limits: CommandLimits = CommandLimits(), ik=None):
        self.n_arm = int(n_arm)
        self.limits = limits
        self.ik = ik
        self.measure = None
        self._lower = np.asarray(q_arm_lower, dtype=float) + JOINT_LIMIT_MARGIN
        self._upper = np.asarray(q_arm_upper, dtype=float) - JOINT_LIMIT_MARGIN
        self._max_speed = np.array(limits.max_speed_W)
        self._fence_low, self._fence_high = np.array(limits.geofence_min_W), np.array(limits.geofence_max_W)
        self._t = 0.0
        self._p = np.clip(np.array(p_W, dtype=float), self._fence_low, self._fence_high)
        self._v, self._a = np.zeros(3), np.zeros(3)
        self._yaw, self._yaw_rate, self._yaw_acc = float(yaw), 0.0, 0.0
        q_arm = np.zeros(self.n_arm) if q_arm is None else np.asarray(q_arm, dtype=float)
        self._q_arm = np.clip(q_arm, np.minimum(self._lower, q_arm), np.maximum(self._upper, q_arm))
        self._dq_arm = np.zeros(self.n_arm)
        self.mode = "hold"
        self.mode_since = 0.0  # s: when the mode last changed
        self.source = ""
        self.last_input_t = -math.inf
        self._timeout = limits.stale_timeout
        self._clear_command()

    @classmethod
    def for_robot(cls, robot, q, limits: CommandLimits = CommandLimits(), ik=True) -> "OperatorReferences":
        """References starting at configuration q (nq,) of ``robot``, its joint limits, and
        (``ik``) an end-effector IK when the robot has an end effector."""
        from .. import frames

        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        solver = None
        if ik and robot.ee_frame_name is not None:
            from .ik import EndEffectorIK

            solver = EndEffectorIK(robot)
        return cls(robot.n_arm, robot.q_arm_lower, robot.q_arm_upper, p_W=q[:3], yaw=math.atan2(R_WB[1, 0], R_WB[0, 0]),
                   q_arm=q[7:], limits=limits, ik=solver)

    # -- inputs -----------------------------------------------------------------------------
    def _clear_command(self) -> None:
        self._velocity_cmd = np.zeros(3)
        self._yaw_rate_cmd = 0.0
        self._arm_rate_cmd = np.zeros(self.n_arm)
        self._position_target = None
        self._yaw_target = None
        self._arm_target = None
        self._ee_target = None

    def command(self, t: float, setpoint: Setpoint) -> None:
        """Take an operator input at time t (s); it resumes control after a hold or failsafe.

        Raises ConfigError (one line) for arm vectors of the wrong length or an
        end-effector target without an end effector.
        """
        for name in ("arm_rate", "arm_target"):
            value = getattr(setpoint, name)
            if value is not None and len(value) != self.n_arm:
                raise ConfigError(f"Setpoint.{name} has {len(value)} entries, the arm has {self.n_arm} joints")
        if setpoint.ee_target_W is not None and self.ik is None:
            raise ConfigError("Setpoint.ee_target_W: this robot has no end effector")
        self._advance(t)
        self._take(setpoint)
        if self.mode != "flying":
            self.mode_since = float(t)
        self.mode, self.source = "flying", setpoint.source
        self.last_input_t = float(t)
        self._timeout = setpoint.timeout if setpoint.timeout is not None else self.limits.stale_timeout

    def _take(self, setpoint: Setpoint) -> None:
        velocity = np.zeros(3) if setpoint.velocity_W is None else np.array(setpoint.velocity_W)
        if setpoint.frame == "heading":
            c, s = math.cos(self._yaw), math.sin(self._yaw)
            velocity = np.array([c * velocity[0] - s * velocity[1], s * velocity[0] + c * velocity[1], velocity[2]])
        self._velocity_cmd = velocity
        self._yaw_rate_cmd = setpoint.yaw_rate or 0.0
        self._arm_rate_cmd = np.zeros(self.n_arm) if setpoint.arm_rate is None else np.array(setpoint.arm_rate)
        # A target lasts until reached or until the rate of the same quantity is given.
        if setpoint.position_W is not None:
            self._position_target = np.clip(np.array(setpoint.position_W), self._fence_low, self._fence_high)
        elif setpoint.velocity_W is not None:
            self._position_target = None
        if setpoint.yaw is not None:
            self._yaw_target = setpoint.yaw
        elif setpoint.yaw_rate is not None:
            self._yaw_target = None
        if setpoint.arm_target is not None:
            self._arm_target = np.clip(np.array(setpoint.arm_target), self._lower, self._upper)
        elif setpoint.arm_rate is not None:
            self._arm_target = None
        if setpoint.ee_target_W is not None:
            self._ee_target = self._reachable_ee_target(np.array(setpoint.ee_target_W))
        elif setpoint.velocity_W is not None or setpoint.arm_rate is not None or setpoint.position_W is not None:
            self._ee_target = None

    def _reachable_ee_target(self, target_W: np.ndarray) -> np.ndarray:
        """An end-effector target (3,) m clipped into the geofence, then to at most
        ``max_ee_distance`` from the tip at the current references."""
        target_W = np.clip(target_W, self._fence_low, self._fence_high)
        tip_W, _ = self.ik.tip_and_jacobian(self._p, self._yaw, self._q_arm)
        offset = target_W - tip_W
        distance = float(np.linalg.norm(offset))
        if distance > self.limits.max_ee_distance:
            target_W = tip_W + offset * (self.limits.max_ee_distance / distance)
        return target_W

    def hold(self, t: float, failsafe: bool = False) -> None:
        """Stop: commands to zero, targets dropped; the position reference brakes at the
        acceleration limit from where the vehicle is, the arm holds where it is."""
        self._advance(t)
        self._clear_command()
        if self.measure is not None:
            p_WB, q_arm = self.measure()
            self._p = np.clip(np.array(p_WB, dtype=float), self._fence_low, self._fence_high)
            self._q_arm = np.clip(np.array(q_arm, dtype=float), self._lower, self._upper)
        self._dq_arm[:] = 0.0
        mode = "failsafe" if failsafe else "hold"
        if mode != self.mode:
            self.mode_since = float(t)
        self.mode = mode

    def stale(self, t: float) -> bool:
        """True when flying on input older than its timeout at time t (s)."""
        return self.mode == "flying" and t - self.last_input_t > self._timeout

    # -- references -----------------------------------------------------------------------------
    def sample(self, t: float) -> ReferenceSample:
        """The references at time t (s), advanced from the last call (t never goes back)."""
        if self.stale(t):
            self.hold(t, failsafe=True)
        self._advance(t)
        p_W = np.zeros((5, 3))
        p_W[0], p_W[1], p_W[2] = self._p, self._v, self._a
        yaw = np.array([self._yaw, self._yaw_rate, self._yaw_acc, 0.0, 0.0])
        zero_arm = np.zeros(self.n_arm)
        return ReferenceSample(p_W=p_W, yaw=yaw, w_B=np.zeros(3), dw_B=np.zeros(3),
                               q_arm=self._q_arm.copy(), dq_arm=self._dq_arm.copy(), ddq_arm=zero_arm)

    @property
    def p_W(self) -> np.ndarray:
        """Position reference, m (3,)."""
        return self._p.copy()

    @property
    def v_W(self) -> np.ndarray:
        """Velocity reference, m/s (3,)."""
        return self._v.copy()

    @property
    def yaw(self) -> float:
        return self._yaw

    @property
    def q_arm(self) -> np.ndarray:
        return self._q_arm.copy()

    @property
    def ee_target_W(self) -> np.ndarray | None:
        return None if self._ee_target is None else self._ee_target.copy()

    def _advance(self, t: float) -> None:
        dt = float(t) - self._t
        if dt <= 0.0:
            return
        self._t = float(t)
        if self._at_rest():
            return  # nothing asked, nothing moving: the references stay (the common case while hovering)
        velocity, yaw_rate, arm_rate = self._rates()
        self._advance_position(dt, velocity)
        self._advance_yaw(dt, yaw_rate)
        self._advance_arm(dt, arm_rate)

    def _at_rest(self) -> bool:
        targets = (self._ee_target, self._position_target, self._yaw_target, self._arm_target)
        return (all(target is None for target in targets) and self._yaw_rate_cmd == 0.0 and self._yaw_rate == 0.0
                and self._yaw_acc == 0.0 and not self._velocity_cmd.any() and not self._v.any() and not self._a.any()
                and not self._arm_rate_cmd.any() and not self._dq_arm.any())

    def _rates(self):
        """The commanded (velocity_W, yaw_rate, arm_rate) now: the operator's, or those a target asks for."""
        velocity, yaw_rate, arm_rate = self._velocity_cmd, self._yaw_rate_cmd, self._arm_rate_cmd
        if self._ee_target is not None:
            velocity, yaw_rate, arm_rate = self.ik.rates(self._p, self._yaw, self._q_arm, self._ee_target,
                                                         self.limits.max_ee_speed, self._lower, self._upper)
        if self._position_target is not None:
            velocity = self._toward(self._position_target - self._p, float(np.min(self._max_speed)), self.limits.max_acceleration)
        if self._yaw_target is not None:
            error = _wrap(self._yaw_target - self._yaw)
            yaw_rate = math.copysign(_approach_speed(abs(error), self.limits.max_yaw_rate, self.limits.max_yaw_acceleration), error)
        if self._arm_target is not None:
            arm_rate = TARGET_GAIN * 2.0 * (self._arm_target - self._q_arm)
        return velocity, yaw_rate, arm_rate

    @staticmethod
    def _toward(error: np.ndarray, max_speed: float, max_acceleration: float) -> np.ndarray:
        distance = float(np.linalg.norm(error))
        if distance < ARRIVED_M:
            return np.zeros(3)
        return error * (_approach_speed(distance, max_speed, max_acceleration) / distance)

    def _advance_position(self, dt: float, velocity_cmd) -> None:
        """Speed-clip, fence-brake and acceleration-limit the velocity command, then integrate
        (per axis in Python floats: numpy's per-call cost dominates on 3-vectors)."""
        a_max = self.limits.max_acceleration
        p, v = self._p.tolist(), self._v.tolist()
        low, high, v_max = self.limits.geofence_min_W, self.limits.geofence_max_W, self.limits.max_speed_W
        acceleration = [0.0, 0.0, 0.0]
        for i in range(3):
            command = min(max(float(velocity_cmd[i]), -v_max[i]), v_max[i])
            # Near the fence, no faster than the speed from which the reference can still stop.
            command = min(command, math.sqrt(2.0 * a_max * max(high[i] - p[i], 0.0)))
            command = max(command, -math.sqrt(2.0 * a_max * max(p[i] - low[i], 0.0)))
            acceleration[i] = (command - v[i]) / dt
        norm = math.sqrt(acceleration[0] ** 2 + acceleration[1] ** 2 + acceleration[2] ** 2)
        if norm > a_max:
            acceleration = [a * (a_max / norm) for a in acceleration]
        for i in range(3):
            v[i] += acceleration[i] * dt
            p[i] = min(max(p[i] + v[i] * dt, low[i]), high[i])
            if (p[i] <= low[i] and v[i] < 0.0) or (p[i] >= high[i] and v[i] > 0.0):
                v[i] = 0.0
        self._p, self._v, self._a = np.array(p), np.array(v), np.array(acceleration)

    def _advance_yaw(self, dt: float, yaw_rate_cmd: float) -> None:
        limits = self.limits
        yaw_rate_cmd = min(max(yaw_rate_cmd, -limits.max_yaw_rate), limits.max_yaw_rate)
        acceleration = min(max((yaw_rate_cmd - self._yaw_rate) / dt, -limits.max_yaw_acceleration), limits.max_yaw_acceleration)
        self._yaw_rate += acceleration * dt
        self._yaw = _wrap(self._yaw + self._yaw_rate * dt)
        self._yaw_acc = acceleration

    def _advance_arm(self, dt: float, arm_rate_cmd: np.ndarray) -> None:
        rate = np.clip(arm_rate_cmd, -self.limits.max_joint_rate, self.limits.max_joint_rate)
        q_next = np.clip(self._q_arm + rate * dt, np.minimum(self._lower, self._q_arm), np.maximum(self._upper, self._q_arm))
        self._dq_arm = (q_next - self._q_arm) / dt
        self._q_arm = q_next


CONTROL_KINDS = ("takeover", "release", "hold", "failsafe", "stop", "grip", "ungrip")


@dataclass(frozen=True)
class Control:
    """A message about control rather than motion, from a front end to the session.

    kind: "takeover" (this client becomes the operator), "release" (this client left:
    if it was the operator, failsafe), "hold" (stop and hold, any client may ask),
    "failsafe" (the operator's link ended, e.g. its XR session), "stop" (end the
    session and save), "grip" / "ungrip" (close / open the gripper: the operator only;
    in a world scenario it holds the graspable object in reach, docs/world.md).
    reason: free text for the recording.
    """

    kind: str
    reason: str = ""

    def __post_init__(self):
        if self.kind not in CONTROL_KINDS:
            raise ConfigError(f"Control.kind must be one of {', '.join(CONTROL_KINDS)}, got {show(self.kind)}")
