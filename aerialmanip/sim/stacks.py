"""Control stacks: observers + controllers + actuation, as one ``update`` per control tick.

A stack's ``update(t, q, v, reference) -> tau`` returns the generalized force (nv,)
the plant receives until the next tick: the ACHIEVED rotor wrench on the base (after
allocation and rotor limits) and the arm's joint torques (after effort limits).  Its
attributes hold what the logger records (commands, estimates, saturation flags).

The observers advance over the interval that just ended, with the measurement at its
end and the thrust and torque that were achieved during it, so that an estimate is
never fed with a command the plant did not receive.

Compensation of the arm's reaction (``scenario.compensation``):

``observer``  the observers' F_hat and T_hat go to the controllers (the thesis);
``none``      zeros go to the controllers (the observers still run and are logged);
``model``     an ORACLE: the arm's true reaction, from ``pin.rnea`` on the plant
              (payload included) at the current state and the acceleration of the
              last physics step.  For comparison only: no real vehicle knows it.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .. import frames
from ..actuation import ArmTorqueLimiter, RotorAllocator, layout_x
from ..control import AngularVelocityController, JointPDController, SE3Controller, ThrustController
from ..errors import ConfigError
from ..observers import ForceObserver, TorqueObserver
from .gains import gain_set


class IdealActuator:
    """For robots without declared rotors: the body wrench is applied as requested.

    Same interface as :class:`~aerialmanip.actuation.RotorAllocator`; no rotor thrusts.
    """

    n = 0

    def allocate(self, thrust, torque_B):
        return np.zeros(0), np.array((0.0, 0.0, float(thrust))), np.asarray(torque_B, dtype=float), False


def make_actuator(scenario, robot):
    """The rotor allocator of the robot (or of the scenario's rotor_layout), or an ideal actuator."""
    rotors = robot.rotors
    if not rotors and scenario.rotor_layout:
        rotors = rotors_from_layout(scenario.rotor_layout)
    if not rotors:
        return IdealActuator()
    return RotorAllocator(rotors, unlimited=not scenario.actuator_limits)


def rotors_from_layout(layout: dict):
    """Rotors from a scenario's ``rotor_layout`` table (``type = "x"`` and :func:`layout_x` arguments).

    ``max_thrust`` (N) may replace ``max_rotor_speed``.
    """
    options = dict(layout)
    kind = options.pop("type", "x")
    if kind != "x":
        raise ConfigError(f"rotor_layout type '{kind}' is not supported (only 'x')")
    if "max_thrust" in options:
        coefficient = float(options.get("thrust_coefficient", 2.0e-5))
        options["max_rotor_speed"] = math.sqrt(float(options.pop("max_thrust")) / coefficient)
    try:
        return layout_x(**options)
    except TypeError as error:
        raise ConfigError(f"rotor_layout: {error}") from None


class _ObserverStack:
    """What every stack shares: the two observers, the joint PD, actuation and the log fields.

    Subclasses implement ``_body_wrench(t, q, v, R_WB, v_W, reference, F_used, T_used)``
    returning the requested ``(thrust N, torque_B (3,) N m)`` and set ``w_ref_B``.
    """

    def __init__(self, scenario, robot, oracle=None):
        if scenario.compensation == "model" and oracle is None:
            raise ConfigError("compensation 'model' needs the simulator's oracle of the true arm reaction")
        self.gains = gain_set(scenario.gains, robot)
        self.compensation, self.oracle = scenario.compensation, oracle
        integrator = self.gains.observer_integrator
        self.force_observer = ForceObserver.for_robot(robot, self.gains.force_observer, integrator=integrator)
        self.torque_observer = TorqueObserver.for_robot(robot, self.gains.torque_observer, integrator=integrator)
        self.joint_controller = JointPDController(robot, self.gains.joint) if robot.n_arm else None
        self.actuator = make_actuator(scenario, robot)
        self.arm_limiter = ArmTorqueLimiter(robot) if (robot.n_arm and scenario.actuator_limits) else None
        self.n_arm = robot.n_arm
        self.rotor_thrusts = np.zeros(self.actuator.n)
        self._zero3 = np.zeros(3)
        self._control_dt = scenario.sim.control_dt
        self._tau = np.zeros(robot.nv)  # the generalized force handed to the plant, reused

    def gains_dict(self) -> dict:
        return self.gains.to_dict()

    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Start at time t with the observers' velocity estimates at the measured state, disturbances at zero."""
        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        v_W, w_B = R_WB @ v[:3], v[3:6].copy()
        self.force_observer.reset(v_hat_W=v_W, F_hat_W=np.zeros(3), v_W=v_W)
        self.torque_observer.reset(w_hat_B=w_B, T_hat_B=np.zeros(3), w_B=w_B)
        self.last_t = t
        self._R_applied = R_WB
        self.thrust, self.torque_B = 0.0, np.zeros(3)
        self.tau_arm = np.zeros(self.n_arm)
        self.w_ref_B = np.zeros(3)
        self.attitude_error_deg = 0.0
        self.rotor_saturated = self.arm_saturated = False
        self.F_hat_W, self.v_hat_W = self.force_observer.F_hat_W, self.force_observer.v_hat_W
        self.T_hat_B, self.w_hat_B = self.torque_observer.T_hat_B, self.torque_observer.w_hat_B

    def update(self, t: float, q: np.ndarray, v: np.ndarray, reference) -> np.ndarray:
        dt = t - self.last_t
        if abs(dt - self._control_dt) < 1e-9 * self._control_dt:
            dt = self._control_dt  # k * dt differences wobble in the last bits; keep the observers' cached step
        self.last_t = t
        R_WB = pin.Quaternion(q[3:7]).toRotationMatrix()  # (x, y, z, w) coefficients, as frames states
        v_W = R_WB @ v[:3]
        # The thrust of the last interval acted with the attitude at its start.
        self.v_hat_W, self.F_hat_W = self.force_observer.update(v_W, self.thrust, self._R_applied, dt)
        self.w_hat_B, self.T_hat_B = self.torque_observer.update(v[3:6], self.torque_B, dt)
        F_used, T_used = self._compensation(q, v)
        thrust_request, torque_request = self._body_wrench(t, q, v, R_WB, v_W, reference, F_used, T_used)
        self.rotor_thrusts, f_B, self.torque_B, self.rotor_saturated = self.actuator.allocate(thrust_request, torque_request)
        self.thrust = float(f_B[2])
        self._R_applied = R_WB
        self._tau[:3] = f_B
        self._tau[3:6] = self.torque_B
        return self._arm_torques(q, v, reference)

    def update_joints(self, q: np.ndarray, v: np.ndarray, reference) -> np.ndarray:
        """Between control ticks: only the arm's joint controller runs again (rotor wrench held)."""
        return self._arm_torques(q, v, reference)

    def _compensation(self, q, v):
        if self.compensation == "observer":
            return self.F_hat_W, self.T_hat_B
        if self.compensation == "model":
            return self.oracle(q, v)
        return self._zero3, self._zero3

    def _arm_torques(self, q, v, reference) -> np.ndarray:
        if self.joint_controller is not None:
            u = self.joint_controller.update(q, v[6:], reference.q_arm, reference.dq_arm)
            if self.arm_limiter is not None:
                u, self.arm_saturated = self.arm_limiter.apply(u)
            self.tau_arm = u
            self._tau[6:] = u
        return self._tau


class ThesisStack(_ObserverStack):
    """The thesis's control: observers (3.7-3.10), thrust (3.5), angular velocity (3.6), arm PD (3.65).

    The thrust controller regulates ``scenario.position_axes`` (z for the thesis); the
    rate controller feeds back the torque observer's w_hat (eq 3.6).
    """

    def __init__(self, scenario, robot, oracle=None):
        super().__init__(scenario, robot, oracle)
        self.thrust_controller = ThrustController.for_robot(robot, self.gains.position, axes=scenario.position_axes)
        self.rate_controller = AngularVelocityController.for_robot(robot, self.gains.angular_velocity)

    def reset(self, t, q, v):
        super().reset(t, q, v)
        # The attitude the angular-velocity reference implies: the start, turned by w_ref.
        self._R_ref = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])

    def _body_wrench(self, t, q, v, R_WB, v_W, reference, F_used, T_used):
        p_ref = reference.p_W
        thrust, _ = self.thrust_controller.update(q[:3], v_W, R_WB, p_ref[0], p_ref[1], p_ref[2], F_used)
        torque = self.rate_controller.update(v[3:6], reference.w_B, reference.dw_B, T_used, w_hat_B=self.w_hat_B)
        self.w_ref_B = reference.w_B
        self._R_ref = self._R_ref @ pin.exp3(reference.w_B * self._control_dt)
        self.attitude_error_deg = math.degrees(np.linalg.norm(pin.log3(self._R_ref.T @ R_WB)))
        return thrust, torque


class SE3Stack(_ObserverStack):
    """Lee et al.'s geometric tracking on SE(3) with the thesis's observers and arm PD.

    The position, its derivatives up to snap and the heading come from the
    references; the scenario's angular-velocity reference is not used (SE(3) derives
    the attitude from the position).  Logs ``w_ref_B = R^T R_d W_d``.
    """

    def __init__(self, scenario, robot, oracle=None):
        super().__init__(scenario, robot, oracle)
        self.controller = SE3Controller.for_robot(robot, self.gains.se3)

    def _body_wrench(self, t, q, v, R_WB, v_W, reference, F_used, T_used):
        thrust, moment = self.controller.update(q[:3], v_W, R_WB, v[3:6], reference.p_W, reference.yaw, F_used, T_used)
        self.w_ref_B = self.controller.w_ref_B
        self.attitude_error_deg = self.controller.attitude_error_deg
        return thrust, moment


STACKS = {"thesis": ThesisStack, "se3": SE3Stack}


def make_stack(scenario, robot, oracle=None):
    """The control stack a scenario asks for; ``oracle(q, v) -> (F_a_W, T_B)`` serves 'model' compensation."""
    try:
        cls = STACKS[scenario.controller]
    except KeyError:
        raise ConfigError(f"controller '{scenario.controller}' is not available: choose {', '.join(STACKS)}") from None
    return cls(scenario, robot, oracle)
