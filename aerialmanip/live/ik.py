"""End-effector mode: damped least-squares differential IK over vehicle and arm.

The operator gives a target for the tool tip in W; each control tick the rates of the
whole system's references, x = (p_WB (3) m, yaw (1) rad, q_arm (n) rad), are chosen so
that the tip moves toward the target:

    xdot = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 v_ee,     v_ee = k e, |v_ee| <= v_max,

with e the tip's position error, J (3, 4 + n) the tip's linear Jacobian with respect
to x at the reference configuration (level attitude: the hover the references
describe), built from Pinocchio's frame Jacobian, and W the weights that share the
motion between vehicle and arm.  A joint at a limit that the solution would push
further is locked (its column removed) and the solve repeated, so the references stay
within the joint limits.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .. import frames

EE_GAIN = 3.0  # 1/s: tip error to tip velocity
DAMPING = 0.05  # lambda, m: keeps the solve finite near singular arm poses
VEHICLE_WEIGHT = 1.0  # cost of moving the vehicle 1 m, relative to ...
YAW_WEIGHT = 1.0  # ... turning 1 rad, and ...
JOINT_WEIGHT = 0.3  # ... turning a joint 1 rad (a lighter arm moves first)


class EndEffectorIK:
    """Differential IK of ``robot``'s end effector over (p_WB, yaw, q_arm)."""

    def __init__(self, robot):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.frame_id = robot.ee_frame_id
        self.n_arm = robot.n_arm
        self.weights = np.concatenate([np.full(3, VEHICLE_WEIGHT), [YAW_WEIGHT], np.full(self.n_arm, JOINT_WEIGHT)])

    def configuration(self, p_WB, yaw: float, q_arm) -> np.ndarray:
        """The level configuration (nq,) at position p_WB (m), heading yaw (rad), joints q_arm (rad)."""
        R_WB = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
        q = np.zeros(self.model.nq)
        q[:3] = p_WB
        q[frames.QUAT_WB] = frames.quat_xyzw_from_rotation(R_WB)
        q[7:] = q_arm
        return q

    def tip_and_jacobian(self, p_WB, yaw: float, q_arm):
        """(p_ee_W (3,) m, J (3, 4 + n_arm)): the tip and its Jacobian with respect to (p_WB, yaw, q_arm)."""
        q = self.configuration(p_WB, yaw, q_arm)
        J6 = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        p_ee_W = self.data.oMf[self.frame_id].translation.copy()
        r_W = p_ee_W - np.asarray(p_WB, dtype=float)
        J = np.empty((3, 4 + self.n_arm))
        J[:, :3] = np.eye(3)  # the base translates the tip one to one (world axes)
        J[:, 3] = np.cross([0.0, 0.0, 1.0], r_W)  # turning about world z
        J[:, 4:] = J6[:3, 6:]
        return p_ee_W, J

    def rates(self, p_WB, yaw: float, q_arm, target_W, max_speed: float, lower, upper):
        """(velocity_W (3,) m/s, yaw_rate rad/s, arm_rate (n,) rad/s) that move the tip toward target_W (m)."""
        p_ee_W, J = self.tip_and_jacobian(p_WB, yaw, q_arm)
        v_ee = tip_velocity(target_W, p_ee_W, max_speed)
        free = np.ones(J.shape[1], dtype=bool)
        xdot = self._solve(J, v_ee, free)
        for _ in range(self.n_arm):
            blocked = self._blocked(xdot, np.asarray(q_arm, dtype=float), lower, upper) & free
            if not np.any(blocked):
                break
            free &= ~blocked
            xdot = self._solve(J, v_ee, free)
        return xdot[:3], float(xdot[3]), xdot[4:]

    def _solve(self, J: np.ndarray, v_ee: np.ndarray, free: np.ndarray) -> np.ndarray:
        inverse_weights = np.where(free, 1.0 / self.weights, 0.0)
        JW = J * inverse_weights  # J W^-1 (columns of locked joints zeroed)
        xdot = JW.T @ np.linalg.solve(JW @ J.T + DAMPING**2 * np.eye(3), v_ee)
        return xdot

    def _blocked(self, xdot: np.ndarray, q_arm: np.ndarray, lower, upper) -> np.ndarray:
        """Columns whose joint sits at a limit and would be pushed past it."""
        blocked = np.zeros(xdot.size, dtype=bool)
        arm = xdot[4:]
        tolerance = 1e-6
        blocked[4:] = ((q_arm <= np.asarray(lower) + tolerance) & (arm < 0.0)) | ((q_arm >= np.asarray(upper) - tolerance) & (arm > 0.0))
        return blocked


def tip_velocity(target_W, p_ee_W, max_speed: float) -> np.ndarray:
    """v_ee = EE_GAIN (target_W - p_ee_W), at most ``max_speed`` (m/s) long, (3,) m/s.

    Finite for any finite input: the error is formed from halves and normalised by its
    largest component, so neither the difference, the gain nor the norm can overflow
    (1e308 m away is flown toward at max_speed, not turned into inf * 0 = NaN).
    """
    half = 0.5 * np.asarray(target_W, dtype=float) - 0.5 * np.asarray(p_ee_W, dtype=float)
    scale = float(np.max(np.abs(half)))
    if scale == 0.0:
        return np.zeros(3)
    unit = half / scale  # largest component 1: its norm is in [1, sqrt(3)]
    length = float(np.linalg.norm(unit))
    speed = min(max_speed, EE_GAIN * 2.0 * scale * length)  # inf for a far target: then max_speed
    return unit * (speed / length)


def heading(quat_xyzw) -> float:
    """Yaw (rad) of an attitude quaternion (x, y, z, w)."""
    R_WB = frames.rotation_from_quat_xyzw(np.asarray(quat_xyzw))
    return math.atan2(R_WB[1, 0], R_WB[0, 0])
