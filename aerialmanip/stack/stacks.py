"""Control stacks: observers + controllers + actuation behind :mod:`.contract`.

A stack's ``step(t, state, reference) -> StackOutput`` gives the generalized force
(nv,) the plant receives until the next tick: the ACHIEVED rotor wrench on the base
(after allocation and rotor limits) and the arm's joint torques (after effort
limits), with the estimates and flags the logger records.

The observers advance over the interval that just ended, with the measurement at its
end and the thrust and torque that were achieved during it, so that an estimate is
never fed with a command the plant did not receive.

Compensation of the arm's reaction (:data:`.registry.COMPENSATIONS`):

``observer``  the observers' F_hat and T_hat go to the controllers (the thesis);
``none``      zeros go to the controllers (the observers still run and are logged);
``model``     an ORACLE: the arm's true reaction, from ``pin.rnea`` on the plant
              (payload included) at the current state and the acceleration of the
              last physics step.  For comparison only: no real vehicle knows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import frames
from ..actuation import ArmTorqueLimiter, RotorAllocator, layout_hexarotor, layout_plus, layout_x
from ..control import AngularVelocityController, JointPDController, SE3Controller, ThrustController
from ..errors import ConfigError
from ..observers import ForceObserver, TorqueObserver
from . import registry
from .contract import ReferenceSample, StackOutput, VehicleState
from .gains import check_gains, gain_set


@dataclass(frozen=True)
class StackConfig:
    """How to build a stack (the scenario's control fields).

    controller, compensation, gains: names from :mod:`.registry` (gains may also be a
    table overriding a set, :func:`.gains.check_gains`).  control_dt: the
    control period, s.  actuator_limits: rotor thrusts in [0, f_max] and joint efforts
    clipped.  position_axes: the axes the thesis's thrust controller regulates.
    rotor_layout: a rotor table for robots whose URDF declares none, or replacing
    the URDF's with ``replace_urdf = true`` (see :func:`plant_rotors`).
    """

    controller: str = "thesis"
    compensation: str = "observer"
    gains: str | dict = "default"
    control_dt: float = 1e-3
    actuator_limits: bool = True
    position_axes: tuple = (False, False, True)
    rotor_layout: dict | None = None

    def __post_init__(self):
        registry.check("controller", registry.CONTROLLERS, self.controller)
        registry.check("compensation", registry.COMPENSATIONS, self.compensation)
        object.__setattr__(self, "gains", check_gains(self.gains))
        if not (isinstance(self.control_dt, (int, float)) and math.isfinite(self.control_dt) and self.control_dt > 0):
            raise ConfigError(f"control_dt must be a positive number of seconds, got {self.control_dt!r}")


class IdealActuator:
    """For robots without declared rotors: the body wrench is applied as requested.

    Same interface as :class:`~aerialmanip.actuation.RotorAllocator`; no rotor thrusts.
    """

    n = 0

    def allocate(self, thrust, torque_B):
        return np.zeros(0), np.array((0.0, 0.0, float(thrust))), np.asarray(torque_B, dtype=float), False


def make_actuator(config: StackConfig, robot):
    """The rotor allocator of the robot (or of the config's rotor_layout), or an ideal actuator."""
    return _actuator_for(plant_rotors(config.rotor_layout, robot), config.actuator_limits)


def _actuator_for(rotors, actuator_limits: bool):
    if not rotors:
        return IdealActuator()
    return RotorAllocator(rotors, unlimited=not actuator_limits)


def plant_rotors(layout: dict | None, robot) -> tuple:
    """The rotors a vehicle flies with: the URDF's rotor blocks, unless the URDF declares
    none or ``layout`` says ``replace_urdf = true``; then the layout's (() for none)."""
    rotors = tuple(robot.rotors)
    if not layout:
        return rotors
    if layout.get("type", "x") == "urdf":
        if not rotors:
            raise ConfigError(f"rotor_layout type 'urdf': robot '{robot.name}' declares no rotor blocks")
        return rotors
    if rotors and not layout.get("replace_urdf", False):
        return rotors
    return rotors_from_layout(layout)


LAYOUTS = {"x": layout_x, "+": layout_plus, "hexarotor": layout_hexarotor}
"""rotor_layout types besides 'urdf' (the URDF's own rotor blocks)."""


def rotors_from_layout(layout: dict):
    """Rotors from a scenario's ``rotor_layout`` table: ``type`` (x, +, hexarotor) and the
    :func:`~aerialmanip.actuation.layout_x` arguments; ``max_thrust`` (N) may replace
    ``max_rotor_speed``; ``replace_urdf`` is read by :func:`plant_rotors`."""
    if not isinstance(layout, dict):
        raise ConfigError(f"rotor_layout must be a table, got {layout!r}")
    options = {key: value for key, value in layout.items() if key != "replace_urdf"}
    kind = options.pop("type", "x")
    if not isinstance(kind, str) or kind not in LAYOUTS:
        raise ConfigError(f"rotor_layout type {kind!r} is not supported: choose one of {', '.join(LAYOUTS)}, urdf")
    if "max_thrust" in options:
        try:
            coefficient = float(options.get("thrust_coefficient", 2.0e-5))
            max_thrust = float(options.pop("max_thrust"))
        except (TypeError, ValueError):
            raise ConfigError("rotor_layout: max_thrust and thrust_coefficient must be numbers") from None
        if not (math.isfinite(max_thrust) and max_thrust > 0 and math.isfinite(coefficient) and coefficient > 0):
            raise ConfigError(f"rotor_layout: max_thrust must be positive and finite (N), got {max_thrust!r}")
        options["max_rotor_speed"] = math.sqrt(max_thrust / coefficient)
    try:
        return LAYOUTS[kind](**options)
    except (TypeError, ConfigError) as error:
        raise ConfigError(f"rotor_layout: {error}") from None


class _ObserverStack:
    """What every stack shares: the two observers, the joint PD, actuation and the output.

    Subclasses implement ``_body_wrench(t, q, v, R_WB, v_W, reference, F_used, T_used)``
    returning the requested ``(thrust N, torque_B (3,) N m)`` and set ``_w_ref_B`` and
    ``_attitude_error_deg``.
    """

    def __init__(self, config: StackConfig, robot, oracle=None):
        if config.compensation == "model" and oracle is None:
            raise ConfigError("compensation 'model' needs the simulator's oracle of the true arm reaction")
        self.config = config
        self.gains = gain_set(config.gains, robot)
        self.compensation, self.oracle = config.compensation, oracle
        integrator = self.gains.observer_integrator
        self.force_observer = ForceObserver.for_robot(robot, self.gains.force_observer, integrator=integrator)
        self.torque_observer = TorqueObserver.for_robot(robot, self.gains.torque_observer, integrator=integrator)
        self.joint_controller = JointPDController(robot, self.gains.joint) if robot.n_arm else None
        self.actuator = make_actuator(config, robot)
        self.arm_limiter = ArmTorqueLimiter(robot) if (robot.n_arm and config.actuator_limits) else None
        self.n_arm = robot.n_arm
        self.n_rotors = self.actuator.n
        self._zero3 = np.zeros(3)
        self._control_dt = config.control_dt
        self._tau = np.zeros(robot.nv)  # the generalized force handed to the plant, reused

    def gains_dict(self) -> dict:
        return self.gains.to_dict()

    def reset(self, t: float, state: VehicleState, F_hat_W=None, T_hat_B=None) -> StackOutput:
        """Start at time t with the observers' velocity estimates at the measured state.

        F_hat_W (3,) m/s^2 and T_hat_B (3,) rad/s^2: the initial disturbance estimates
        (default zero; e.g. the arm's static reaction, ``robot.disturbance_terms(q, 0, 0)``).
        """
        q, v = state.q, state.v
        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        v_W, w_B = R_WB @ v[:3], v[3:6].copy()
        self.force_observer.reset(v_hat_W=v_W, F_hat_W=np.zeros(3) if F_hat_W is None else F_hat_W, v_W=v_W)
        self.torque_observer.reset(w_hat_B=w_B, T_hat_B=np.zeros(3) if T_hat_B is None else T_hat_B, w_B=w_B)
        self.last_t = t
        self._R_applied = R_WB
        self._thrust, self._torque_B = 0.0, np.zeros(3)
        self._tau[:] = 0.0
        self._tau_arm = np.zeros(self.n_arm)
        self._rotor_thrusts = np.zeros(self.n_rotors)
        self._w_ref_B = np.zeros(3)
        self._attitude_error_deg = 0.0
        self._rotor_saturated = self._arm_saturated = False
        self._ticks = [0, 0, 0, 0]  # control, rotor-saturated, joint-loop, arm-saturated ticks since reset
        self._F_hat_W, self._v_hat_W = self.force_observer.F_hat_W, self.force_observer.v_hat_W
        self._T_hat_B, self._w_hat_B = self.torque_observer.T_hat_B, self.torque_observer.w_hat_B
        return self.output()

    def output(self) -> StackOutput:
        return StackOutput(
            tau=self._tau, thrust=self._thrust, torque_B=self._torque_B, tau_arm=self._tau_arm,
            rotor_thrusts=self._rotor_thrusts, F_hat_W=self._F_hat_W, v_hat_W=self._v_hat_W,
            T_hat_B=self._T_hat_B, w_hat_B=self._w_hat_B, w_ref_B=self._w_ref_B,
            attitude_error_deg=self._attitude_error_deg, rotor_saturated=self._rotor_saturated,
            arm_saturated=self._arm_saturated, control_ticks=self._ticks[0], rotor_saturated_ticks=self._ticks[1],
            joint_ticks=self._ticks[2], arm_saturated_ticks=self._ticks[3],
        )

    def step(self, t: float, state: VehicleState, reference: ReferenceSample) -> StackOutput:
        self._control(t, state.q, state.v, reference)
        return self.output()

    def step_arm(self, t: float, state: VehicleState, reference: ReferenceSample) -> StackOutput:
        """Between control ticks: only the arm's joint controller runs again (rotor wrench held)."""
        self._arm_torques(state.q, state.v, reference)
        return self.output()

    def _control(self, t, q, v, reference) -> None:
        dt = t - self.last_t
        if abs(dt - self._control_dt) < 1e-9 * self._control_dt:
            dt = self._control_dt  # k * dt differences wobble in the last bits; keep the observers' cached step
        self.last_t = t
        R_WB = pin.Quaternion(q[3:7]).toRotationMatrix()  # (x, y, z, w) coefficients, as frames states
        v_W = R_WB @ v[:3]
        # The thrust of the last interval acted with the attitude at its start.
        self._v_hat_W, self._F_hat_W = self.force_observer.update(v_W, self._thrust, self._R_applied, dt)
        self._w_hat_B, self._T_hat_B = self.torque_observer.update(v[3:6], self._torque_B, dt)
        F_used, T_used = self._compensation(q, v)
        thrust_request, torque_request = self._body_wrench(t, q, v, R_WB, v_W, reference, F_used, T_used)
        self._rotor_thrusts, f_B, self._torque_B, self._rotor_saturated = self.actuator.allocate(thrust_request, torque_request)
        self._ticks[0] += 1
        self._ticks[1] += bool(self._rotor_saturated)
        self._thrust = float(f_B[2])
        self._R_applied = R_WB
        self._tau[:3] = f_B
        self._tau[3:6] = self._torque_B
        self._arm_torques(q, v, reference)

    def _compensation(self, q, v):
        if self.compensation == "observer":
            return self._F_hat_W, self._T_hat_B
        if self.compensation == "model":
            return self.oracle(q, v)
        return self._zero3, self._zero3

    def _arm_torques(self, q, v, reference) -> None:
        if self.joint_controller is not None:
            u = self.joint_controller.update(q, v[6:], reference.q_arm, reference.dq_arm)
            if self.arm_limiter is not None:
                u, self._arm_saturated = self.arm_limiter.apply(u)
            self._ticks[2] += 1
            self._ticks[3] += bool(self._arm_saturated)
            self._tau_arm = u
            self._tau[6:] = u


class ThesisStack(_ObserverStack):
    """The thesis's control: observers (3.7-3.10), thrust (3.5), angular velocity (3.6), arm PD (3.65).

    The thrust controller regulates ``config.position_axes`` (z for the thesis); the
    rate controller feeds back the torque observer's w_hat (eq 3.6).
    """

    def __init__(self, config: StackConfig, robot, oracle=None):
        super().__init__(config, robot, oracle)
        self.thrust_controller = ThrustController.for_robot(robot, self.gains.position, axes=config.position_axes)
        self.rate_controller = AngularVelocityController.for_robot(robot, self.gains.angular_velocity)

    def reset(self, t, state, F_hat_W=None, T_hat_B=None):
        output = super().reset(t, state, F_hat_W, T_hat_B)
        # The attitude the angular-velocity reference implies: the start, turned by w_ref.
        self._R_ref = frames.rotation_from_quat_xyzw(state.q[frames.QUAT_WB])
        return output

    def _body_wrench(self, t, q, v, R_WB, v_W, reference, F_used, T_used):
        p_ref = reference.p_W
        thrust, _ = self.thrust_controller.update(q[:3], v_W, R_WB, p_ref[0], p_ref[1], p_ref[2], F_used)
        torque = self.rate_controller.update(v[3:6], reference.w_B, reference.dw_B, T_used, w_hat_B=self._w_hat_B)
        self._w_ref_B = reference.w_B
        self._R_ref = self._R_ref @ pin.exp3(reference.w_B * self._control_dt)
        self._attitude_error_deg = math.degrees(np.linalg.norm(pin.log3(self._R_ref.T @ R_WB)))
        return thrust, torque


class SE3Stack(_ObserverStack):
    """Lee et al.'s geometric tracking on SE(3) with the thesis's observers and arm PD.

    The position, its derivatives up to snap and the heading come from the
    references; the angular-velocity reference is not used (SE(3) derives the
    attitude from the position).  Outputs ``w_ref_B = R^T R_d W_d``.
    """

    def __init__(self, config: StackConfig, robot, oracle=None):
        super().__init__(config, robot, oracle)
        self.controller = SE3Controller.for_robot(robot, self.gains.se3)

    def _body_wrench(self, t, q, v, R_WB, v_W, reference, F_used, T_used):
        thrust, moment = self.controller.update(q[:3], v_W, R_WB, v[3:6], reference.p_W, reference.yaw, F_used, T_used)
        self._w_ref_B = self.controller.w_ref_B
        self._attitude_error_deg = self.controller.attitude_error_deg
        return thrust, moment


STACKS = {"thesis": ThesisStack, "se3": SE3Stack}
assert tuple(STACKS) == registry.names(registry.CONTROLLERS), "every registered controller has a stack"


def make_stack(config: StackConfig, robot, oracle=None):
    """The control stack a config asks for; ``oracle(q, v) -> (F_a_W, T_B)`` serves 'model' compensation."""
    return STACKS[config.controller](config, robot, oracle)
