"""The one statement of aerialmanip's conventions.

World W
    ENU: x east, y north, z up.  Gravity is ``G_W = (0, 0, -9.81)`` m/s^2.
Body B
    FLU (x forward, y left, z up), origin at the base link's origin, which for the
    shipped vehicle is the UAV body's centre of mass.
State (Pinocchio's free-flyer layout)
    ``q = [p_WB (3), quat_WB (x, y, z, w) (4), q_arm (n)]``
    ``v = [v_B (3), w_B (3), dq_arm (n)]``: the base twist is expressed in B.
    ``a = dv/dt`` in the same layout (Pinocchio's spatial acceleration of the base).
    Configurations are integrated with ``pin.integrate``, never ``q + v dt``.
Names
    ``R_WB`` rotates B coordinates into W; ``p_WB`` is B's origin in W; a trailing
    frame letter names the expressed-in frame (``f_arm_B``, ``w_B``).

The thesis writes its equations with z down (``a = g e3 - f/m R e3``) and a z-down
body frame.  We translate with a rotation by pi about x, applied to world and body
vectors alike (``THESIS_TO_FLU``): x is kept, y and z change sign.  Every translated
equation states its ENU/FLU form where it is implemented.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

GRAVITY = 9.81
"""Standard gravity used throughout, m/s^2 (the thesis's g)."""

E3 = np.array([0.0, 0.0, 1.0])
"""Unit vector z (up in W, up in B)."""

G_W = np.array([0.0, 0.0, -GRAVITY])
"""Gravity acceleration in the world frame, m/s^2, shape (3,)."""

THESIS_TO_FLU = np.diag([1.0, -1.0, -1.0])
"""Maps a thesis (z-down) vector to aerialmanip's ENU world / FLU body frame."""

P_WB = slice(0, 3)
"""Slice of q holding p_WB, m."""
QUAT_WB = slice(3, 7)
"""Slice of q holding the base quaternion (x, y, z, w)."""
V_B = slice(0, 3)
"""Slice of v holding the base linear velocity in B, m/s."""
W_B = slice(3, 6)
"""Slice of v holding the base angular velocity in B, rad/s."""


def quat_xyzw_from_rotation(R_WB: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), shape (4,), of a rotation matrix (3, 3)."""
    quat = pin.Quaternion(np.asarray(R_WB, dtype=float))
    quat.normalize()
    return np.array(quat.coeffs())  # Eigen stores (x, y, z, w)


def rotation_from_quat_xyzw(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion given as (x, y, z, w), normalised first."""
    x, y, z, w = (float(c) for c in quat_xyzw)
    quat = pin.Quaternion(w, x, y, z)  # pin.Quaternion's scalar constructor takes w first
    quat.normalize()
    return quat.toRotationMatrix()


def world_z_of_body_z(quats_xyzw: np.ndarray) -> np.ndarray:
    """R_WB[2, 2] (the world z component of the body's z axis, the tilt's cosine), shape (N,),
    of N quaternions (N, 4) given as (x, y, z, w), each normalised first: Eigen's
    ``1 - 2 (x^2 + y^2)``, as :func:`rotation_from_quat_xyzw` computes it, for a whole log at once."""
    quats = np.asarray(quats_xyzw, dtype=float)
    unit = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    return 1.0 - 2.0 * (unit[:, 0] * unit[:, 0] + unit[:, 1] * unit[:, 1])


def skew(vector: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix (3, 3) with ``skew(a) @ b == a x b`` (hat map)."""
    return pin.skew(np.asarray(vector, dtype=float))


def vee(matrix: np.ndarray) -> np.ndarray:
    """Inverse of :func:`skew`: the vector (3,) of a skew-symmetric matrix."""
    return pin.unSkew(np.asarray(matrix, dtype=float))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors.

    ``np.cross``'s per-call cost dwarfs the arithmetic on 3-vectors; this is several
    times cheaper, which matters in the simulator's inner loop (docs/se3.md).
    """
    return np.array(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


# -- MAVLink's frames: NED world, FRD body (aerospace convention) -----------------------
# PX4 and MAVLink state positions in a local NED frame (x north, y east, z down) and
# attitudes of an FRD body (x forward, y right, z down).  Both are reflections of ours:
# NED swaps ENU's x and y and flips z; FRD flips FLU's y and z.  Each matrix is its own
# inverse, so one matrix converts both ways.

R_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Maps ENU world coordinates to NED (and, being an involution, NED to ENU)."""

R_FLU_FRD = np.diag([1.0, -1.0, -1.0])
"""Maps FRD body coordinates to FLU (and FLU to FRD)."""


def ned_from_enu(vector_W: np.ndarray) -> np.ndarray:
    """A world vector (3,) in ENU -> the same vector in NED (any unit)."""
    return R_NED_ENU @ np.asarray(vector_W, dtype=float)


def enu_from_ned(vector_NED: np.ndarray) -> np.ndarray:
    """A world vector (3,) in NED -> the same vector in ENU (any unit)."""
    return R_NED_ENU @ np.asarray(vector_NED, dtype=float)


def frd_from_flu(vector_B: np.ndarray) -> np.ndarray:
    """A body vector (3,) in FLU -> FRD (angular rates, forces, torques)."""
    return R_FLU_FRD @ np.asarray(vector_B, dtype=float)


def flu_from_frd(vector_FRD: np.ndarray) -> np.ndarray:
    """A body vector (3,) in FRD -> FLU."""
    return R_FLU_FRD @ np.asarray(vector_FRD, dtype=float)


def R_NED_FRD_from_R_WB(R_WB: np.ndarray) -> np.ndarray:
    """Attitude (3, 3) of the FRD body in NED, from ours (FLU body in ENU world)."""
    return R_NED_ENU @ np.asarray(R_WB, dtype=float) @ R_FLU_FRD


def R_WB_from_R_NED_FRD(R_NED_FRD: np.ndarray) -> np.ndarray:
    """Inverse of :func:`R_NED_FRD_from_R_WB`: our attitude R_WB (3, 3)."""
    return R_NED_ENU @ np.asarray(R_NED_FRD, dtype=float) @ R_FLU_FRD


def yaw_ned_from_enu(yaw_enu: float) -> float:
    """Heading, rad: ENU's (from east, counter-clockwise) -> NED's (from north,
    clockwise), wrapped to [-pi, pi).  Its own inverse."""
    return float((0.5 * np.pi - yaw_enu + np.pi) % (2.0 * np.pi) - np.pi)


yaw_enu_from_ned = yaw_ned_from_enu
"""Heading, rad: NED's -> ENU's (the same map; see :func:`yaw_ned_from_enu`)."""
