"""The URDF's links as a tf tree: each link in its parent link, as robot_state_publisher publishes them.

From Pinocchio's frames: a BODY frame (a URDF link) hangs from a joint frame, which hangs
from the parent link's BODY frame; the free-flyer root hangs from ``world``.  Fixed joints
give constant transforms (/tf_static), moving joints one per sample (/tf).

A moving 1-DoF joint puts its child link at ``A exp(S q_j) B`` in its parent link, with
constant placements A (the parent link to the joint's frame at q_j = 0) and B (the joint's
frame to the child link) and the joint's motion subspace S.  For revolute and prismatic
joints (S a pure rotation about a unit axis, or a pure translation) every sample is
computed at once with quaternions in numpy; any other joint falls back to Pinocchio's
forward kinematics sample by sample.  Both give Pinocchio's placements to 1e-12
(``tests/test_mcap.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LinkJoint:
    """One URDF joint between two links: Pinocchio frame ids and the links' names."""

    parent: int
    child: int
    parent_name: str
    child_name: str


@dataclass(frozen=True)
class _Screw:
    """parent -> child = A exp(S q[index]) B for a revolute (``axis``) or prismatic (``direction``) joint."""

    index: int
    A: np.ndarray  # (7,) translation, quaternion (x, y, z, w)
    B: np.ndarray
    axis: np.ndarray | None  # unit rotation axis in the joint frame
    direction: np.ndarray | None  # translation per unit q in the joint frame


class LinkTree:
    """The robot's joints as tf frames (see the module)."""

    def __init__(self, robot):
        import pinocchio as pin

        self.robot, self.model = robot, robot.model
        self.data = self.model.createData()
        frames = self.model.frames
        self.static: list[LinkJoint] = []
        self.moving: list[LinkJoint] = []
        for child, frame in enumerate(frames):
            if frame.type != pin.FrameType.BODY or frame.name == robot.base_link:
                continue
            joint = frames[frame.parentFrame]
            parent = joint.parentFrame
            entry = LinkJoint(parent, child, frames[parent].name, frame.name)
            (self.static if joint.type == pin.FrameType.FIXED_JOINT else self.moving).append(entry)
        screws = [self._screw(entry) for entry in self.moving]
        self._screws = screws if all(s is not None for s in screws) else None

    def placements(self, q, joints: list[LinkJoint]) -> np.ndarray:
        """(len(joints), 7) [translation, quaternion x y z w] of each child link in its parent at q (nq,)."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        out = np.empty((len(joints), 7))
        for k, joint in enumerate(joints):
            out[k] = pin.SE3ToXYZQUAT(self.data.oMf[joint.parent].actInv(self.data.oMf[joint.child]))
        return out

    def static_placements(self) -> np.ndarray:
        """(len(static), 7) the fixed joints' transforms (any configuration: the neutral one)."""
        return self.placements(self.robot.neutral(), self.static)

    def link_transforms(self, q) -> np.ndarray:
        """(N, len(moving), 7) each moving joint's child link in its parent at every row of q (N, nq)."""
        q = np.asarray(q, dtype=float)
        if self._screws is not None:
            out = np.empty((len(q), len(self.moving), 7))
            for k, screw in enumerate(self._screws):
                out[:, k] = _screw_placements(screw, q[:, screw.index])
            return out
        return np.stack([self.placements(qi, self.moving) for qi in q]) if len(q) else np.zeros((0, len(self.moving), 7))

    def _screw(self, joint: LinkJoint) -> _Screw | None:
        """The joint's constant placements and axis, or None when it is not a 1-DoF revolute or
        prismatic joint attached as the module says (then Pinocchio's kinematics run per sample)."""
        import pinocchio as pin

        model, frames = self.model, self.model.frames
        joint_id, parent_joint = frames[joint.child].parentJoint, frames[joint.parent].parentJoint
        motion = model.joints[joint_id]
        if motion.nq != 1 or motion.nv != 1 or model.parents[joint_id] != parent_joint:
            return None
        motion_data = motion.createData()
        q = pin.neutral(model)  # a joint model's calc reads its entries of the whole configuration
        motion.calc(motion_data, q)
        S = np.asarray(motion_data.S, dtype=float).reshape(6)
        linear, angular = S[:3], S[3:]
        if np.allclose(linear, 0.0, atol=1e-15) and abs(np.linalg.norm(angular) - 1.0) < 1e-12:
            axis, direction = angular / np.linalg.norm(angular), None
        elif np.allclose(angular, 0.0, atol=1e-15):
            axis, direction = None, linear
        else:
            return None
        probe = 0.7  # the joint's own motion at one value must be exp(S q)
        q[model.idx_qs[joint_id]] = probe
        motion.calc(motion_data, q)
        if not np.allclose(motion_data.M.homogeneous, pin.exp6(pin.Motion(S * probe)).homogeneous, rtol=0, atol=1e-12):
            return None
        A = frames[joint.parent].placement.actInv(model.jointPlacements[joint_id])
        B = frames[joint.child].placement
        return _Screw(model.idx_qs[joint_id], np.asarray(pin.SE3ToXYZQUAT(A)), np.asarray(pin.SE3ToXYZQUAT(B)), axis, direction)


def _screw_placements(screw: _Screw, q_joint: np.ndarray) -> np.ndarray:
    """(N, 7) A exp(S q) B for every joint value of q_joint (N,)."""
    n = len(q_joint)
    motion_quat = np.zeros((n, 4))
    motion_translation = np.zeros((n, 3))
    if screw.axis is not None:
        motion_quat[:, :3] = np.sin(q_joint / 2)[:, None] * screw.axis
        motion_quat[:, 3] = np.cos(q_joint / 2)
    else:
        motion_quat[:, 3] = 1.0
        motion_translation[:] = q_joint[:, None] * screw.direction
    t_A, quat_A = screw.A[:3], np.broadcast_to(screw.A[3:], (n, 4))
    t_B, quat_B = np.broadcast_to(screw.B[:3], (n, 3)), np.broadcast_to(screw.B[3:], (n, 4))
    out = np.empty((n, 7))
    out[:, :3] = t_A + quat_rotate(quat_A, motion_translation + quat_rotate(motion_quat, t_B))
    out[:, 3:] = quat_multiply(quat_multiply(quat_A, motion_quat), quat_B)
    return out


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b of quaternions (N, 4) stored (x, y, z, w)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors (N, 3) rotated by unit quaternions (N, 4) (x, y, z, w): v + 2 w (u x v) + 2 u x (u x v)."""
    u, w = quat[..., :3], quat[..., 3:]
    uv = np.cross(u, v)
    return v + 2.0 * (w * uv + np.cross(u, uv))
