"""Dynamics queries on a :class:`~aerialmanip.model.RobotModel`, all by Pinocchio.

Every function takes the robot description and works in its scratch ``data``.  State
layout and frames are those of :mod:`aerialmanip.frames`: q (nq,), v (nv,) with the
base twist in B, a = dv/dt (nv,), generalized forces tau (nv,) whose first six entries
are the wrench on the base at its origin, in B (force N, torque N m).

The arm's reaction on the UAV
-----------------------------
After ``pin.rnea(model, data, q, v, a)``, ``data.f[j]`` is the spatial force that the
parent of joint j transmits to the subtree of j, in joint j's frame.  For each arm
joint j attached to the base, ``data.liMi[j].act(data.f[j])`` is that wrench at the
base origin, in B.  The arm pushes back with the opposite: summed over the arm's
root joints, that is :func:`arm_reaction`.  It contains the arm's weight and every
inertial effect of its motion and of the base's motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from . import frames
from .errors import ModelError
from .jit import kernel
from .model import RobotModel


def mass_matrix(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Joint-space inertia M(q), (nv, nv), symmetric (``pin.crba``)."""
    M = pin.crba(robot.model, robot.data, q)
    return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle in older releases


def bias(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bias forces h(q, v) = C(q, v) v + g(q), (nv,) (``pin.nonLinearEffects``)."""
    return np.array(pin.nonLinearEffects(robot.model, robot.data, q, v))


def gravity(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Generalized gravity g(q), (nv,): the forces that hold the robot still against gravity."""
    return np.array(pin.computeGeneralizedGravity(robot.model, robot.data, q))


def coriolis_matrix(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Coriolis matrix C(q, v), (nv, nv), with dM/dt - 2C skew-symmetric."""
    return np.array(pin.computeCoriolisMatrix(robot.model, robot.data, q, v))


def base_wrench(robot: RobotModel, f_B=None, tau_B=None) -> list:
    """External forces for ``forward_dynamics``: a wrench on the base at its origin, in B.

    f_B : (3,) N; tau_B : (3,) N m.  Returns Pinocchio's list of ``pin.Force``, one per
    joint, in each joint's frame.
    """
    f_ext = [pin.Force.Zero() for _ in range(robot.model.njoints)]
    f_ext[1] = pin.Force(_vec3(f_B), _vec3(tau_B))
    return f_ext


def forward_dynamics(robot: RobotModel, q, v, tau, f_ext=None) -> np.ndarray:
    """Acceleration a (nv,) under generalized forces tau (nv,) (``pin.aba``).

    f_ext : optional list of ``pin.Force`` (one per joint, joint frame), e.g. from
    :func:`base_wrench`.
    """
    q = _normalized(q)
    if f_ext is None:
        return np.array(pin.aba(robot.model, robot.data, q, v, tau))
    return np.array(pin.aba(robot.model, robot.data, q, v, tau, f_ext))


def inverse_dynamics(robot: RobotModel, q, v, a, f_ext=None) -> np.ndarray:
    """Generalized forces tau (nv,) that produce acceleration a (``pin.rnea``)."""
    q = _normalized(q)
    if f_ext is None:
        return np.array(pin.rnea(robot.model, robot.data, q, v, a))
    return np.array(pin.rnea(robot.model, robot.data, q, v, a, f_ext))


def arm_reaction(robot: RobotModel, q, v, a) -> tuple[np.ndarray, np.ndarray]:
    """The force and torque the arm exerts on the UAV body, at the base origin, in B.

    For the whole system moving with (q, v, a).  Returns ``(f_B, tau_B)``, (3,) N and
    (3,) N m.  Zero motion gives the arm's static weight and its moment.
    """
    pin.rnea(robot.model, robot.data, _normalized(q), v, a)
    return arm_reaction_from_rnea(robot)


def arm_reaction_from_rnea(robot: RobotModel, data: pin.Data | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`arm_reaction` from the forces of the last ``pin.rnea`` on ``data`` (default ``robot.data``)."""
    data = robot.data if data is None else data
    wrench = pin.Force.Zero()
    for joint_id in robot.arm_root_joint_ids:
        wrench += data.liMi[joint_id].act(data.f[joint_id])
    return -np.array(wrench.linear), -np.array(wrench.angular)


def base_inertia_terms(robot: RobotModel, q, v, a) -> tuple[np.ndarray, np.ndarray]:
    """The base body's own Newton-Euler terms, at its origin in B: I a + v x* I v - I a_g.

    What the rotors plus the arm's reaction must supply to move the body alone as
    (q, v, a) says, gravity included.  Returns (force (3,) N, torque (3,) N m).
    """
    wrench = np.empty(6)
    base_wrench_terms(np.asarray(q, dtype=float), 0, np.asarray(v, dtype=float), 0, np.asarray(a, dtype=float), 0,
                      inertia_params(robot.model.inertias[1]), 0, wrench, 0)
    return wrench[:3], wrench[3:]


INERTIA_PARAMS = 13
"""Floats of a spatial inertia for :func:`base_wrench_terms`: mass (kg), centre of mass c
(3,) m in the body frame, rotational inertia about c (3, 3) kg m^2, row-major."""


def inertia_params(inertia: pin.Inertia) -> np.ndarray:
    """(13,) floats of a ``pin.Inertia``, as :data:`INERTIA_PARAMS` lays them out."""
    return np.concatenate([[inertia.mass], inertia.lever, np.asarray(inertia.inertia).ravel()])


@kernel
def base_wrench_terms(q, qo, v, vo, a, ao, inertia, io, out, oo):
    """out[oo:oo+6] <- I (a - a_g) + v x* (I v) for the base's twist v[vo:vo+6] and
    acceleration a[ao:ao+6] (body frame, linear first), I = inertia[io:io+13]
    (:data:`INERTIA_PARAMS`), gravity G_W seen in B at the attitude q[qo+3:qo+7].

    Pinocchio's spatial algebra on floats, for the sweeps' batched truth (rnea's
    internal forces have no batched form); :func:`base_inertia_terms` is its facade and
    tests hold both to ``pin.rnea``.
    """
    m = inertia[io]
    c0, c1, c2 = inertia[io + 1], inertia[io + 2], inertia[io + 3]
    # gravity in B: R_WB^T G_W = -g (third row of R_WB) for the normalised quaternion
    x, y, z, w = q[qo + 3], q[qo + 4], q[qo + 5], q[qo + 6]
    n2 = x * x + y * y + z * z + w * w
    gB0 = -frames.GRAVITY * 2.0 * (x * z - w * y) / n2
    gB1 = -frames.GRAVITY * 2.0 * (y * z + w * x) / n2
    gB2 = -frames.GRAVITY * (1.0 - 2.0 * (x * x + y * y) / n2)
    al0, al1, al2 = a[ao] - gB0, a[ao + 1] - gB1, a[ao + 2] - gB2
    aw0, aw1, aw2 = a[ao + 3], a[ao + 4], a[ao + 5]
    vl0, vl1, vl2 = v[vo], v[vo + 1], v[vo + 2]
    vw0, vw1, vw2 = v[vo + 3], v[vo + 4], v[vo + 5]
    # I * motion: f = m (lin - c x ang), n = I_c ang + c x f
    f0 = m * (al0 - (c1 * aw2 - c2 * aw1))
    f1 = m * (al1 - (c2 * aw0 - c0 * aw2))
    f2 = m * (al2 - (c0 * aw1 - c1 * aw0))
    n0, n1, n2_ = _inertia_times(inertia, io + 4, aw0, aw1, aw2)
    n0, n1, n2_ = n0 + c1 * f2 - c2 * f1, n1 + c2 * f0 - c0 * f2, n2_ + c0 * f1 - c1 * f0
    # h = I v (momentum), then v x* h = (w x h_f, w x h_n + v_lin x h_f)
    h0 = m * (vl0 - (c1 * vw2 - c2 * vw1))
    h1 = m * (vl1 - (c2 * vw0 - c0 * vw2))
    h2 = m * (vl2 - (c0 * vw1 - c1 * vw0))
    k0, k1, k2 = _inertia_times(inertia, io + 4, vw0, vw1, vw2)
    k0, k1, k2 = k0 + c1 * h2 - c2 * h1, k1 + c2 * h0 - c0 * h2, k2 + c0 * h1 - c1 * h0
    out[oo] = f0 + vw1 * h2 - vw2 * h1
    out[oo + 1] = f1 + vw2 * h0 - vw0 * h2
    out[oo + 2] = f2 + vw0 * h1 - vw1 * h0
    out[oo + 3] = n0 + vw1 * k2 - vw2 * k1 + vl1 * h2 - vl2 * h1
    out[oo + 4] = n1 + vw2 * k0 - vw0 * k2 + vl2 * h0 - vl0 * h2
    out[oo + 5] = n2_ + vw0 * k1 - vw1 * k0 + vl0 * h1 - vl1 * h0


@kernel
def _inertia_times(inertia, o, x, y, z):
    """The row-major 3x3 at inertia[o:o+9] times (x, y, z)."""
    return (inertia[o] * x + inertia[o + 1] * y + inertia[o + 2] * z,
            inertia[o + 3] * x + inertia[o + 4] * y + inertia[o + 5] * z,
            inertia[o + 6] * x + inertia[o + 7] * y + inertia[o + 8] * z)


def body_mass_and_inertia(robot: RobotModel) -> tuple[float, np.ndarray]:
    """m_B (kg) and J_B (3, 3) kg m^2 of the UAV body without the arm (about the base origin, B)."""
    return robot.base_mass, robot.base_inertia_B


def disturbance_terms(robot: RobotModel, q, v, a, m_B: float | None = None, J_B=None):
    """The thesis's disturbances F_a and T for a motion of the whole system.

    Eq 3.2 (ENU): ``dv_W/dt = -g e3 + (f / m_B) R_WB e3 + F_a`` with
    ``F_a = R_WB f_arm_B / m_B`` in m/s^2, world frame.
    Eq 3.4: ``dw_B/dt = J_B^-1 (-w_B x J_B w_B + tau) + T`` with ``T = J_B^-1 tau_arm_B``
    in rad/s^2, body frame.  m_B and J_B default to the body's own (without the arm);
    the two equations are exact when the body's centre of mass is at the base origin.

    Returns ``(F_a_W (3,), T_B (3,))``.
    """
    f_arm_B, tau_arm_B = arm_reaction(robot, q, v, a)
    default_mass, default_inertia = body_mass_and_inertia(robot)
    m_B = default_mass if m_B is None else m_B
    J_B = default_inertia if J_B is None else np.asarray(J_B)
    F_a_W = robot.R_WB(q) @ f_arm_B / m_B
    T_B = np.linalg.solve(J_B, tau_arm_B)
    return F_a_W, T_B


@dataclass(frozen=True)
class ArmLagrangian:
    """The arm's dynamics in Lagrangian form (eq 3.62), for given base motion.

    ``tau_arm = M ddq + C dq + g + base``, where M (n, n) kg m^2, C (n, n) and g (n,)
    are those of the arm on a fixed base with the given orientation (``C`` the
    Christoffel-consistent Coriolis matrix, so dM/dt - 2C is skew-symmetric), and
    ``base`` (n,) N m collects the torques due to the base's velocity and
    acceleration (zero on a fixed base).
    """

    M: np.ndarray
    C: np.ndarray
    g: np.ndarray
    base: np.ndarray

    def torque(self, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """tau_arm = M ddq + C dq + g + base, (n,) N m."""
        return self.M @ ddq + self.C @ dq + self.g + self.base


def arm_lagrangian(
    robot: RobotModel, q_arm, dq_arm, R_WB=None, v_base=None, a_base=None
) -> ArmLagrangian:
    """The arm's M, C, g on a fixed base (default) or on a moving base.

    q_arm, dq_arm : (n,) rad, rad/s.  R_WB : (3, 3) base orientation (level by
    default).  v_base : (6,) base twist in B [v_B, w_B]; a_base : (6,) its derivative
    (Pinocchio's spatial acceleration; the classical acceleration of the base origin
    is ``a_base[:3] + w_B x v_B``).
    """
    q = robot.configuration(R_WB=np.eye(3) if R_WB is None else R_WB, q_arm=q_arm)
    arm = robot.v_arm_slice
    v_base = np.zeros(6) if v_base is None else np.asarray(v_base, dtype=float)
    a_base = np.zeros(6) if a_base is None else np.asarray(a_base, dtype=float)
    v_arm_only = robot.velocity(dq_arm=dq_arm)
    M = mass_matrix(robot, q)[arm, arm]
    C = coriolis_matrix(robot, q, v_arm_only)[arm, arm]
    g = gravity(robot, q)[arm]
    v = np.concatenate([v_base, np.asarray(dq_arm, dtype=float)])
    a = np.concatenate([a_base, np.zeros(robot.n_arm)])
    total = inverse_dynamics(robot, q, v, a)[arm]
    base = total - C @ np.asarray(dq_arm, dtype=float) - g
    return ArmLagrangian(M=M, C=C, g=g, base=base)


def ee_placement(robot: RobotModel, q) -> pin.SE3:
    """Pose of the end-effector frame in W (``pin.SE3``: rotation, translation in m)."""
    _require_end_effector(robot)
    pin.framesForwardKinematics(robot.model, robot.data, _normalized(q))
    return pin.SE3(robot.data.oMf[robot.ee_frame_id])


def ee_jacobian(robot: RobotModel, q, reference=pin.LOCAL_WORLD_ALIGNED) -> np.ndarray:
    """Frame Jacobian (6, nv) of the end effector: [linear; angular] velocity = J v.

    ``reference`` is Pinocchio's: LOCAL_WORLD_ALIGNED (at the frame origin, world
    axes; default), LOCAL or WORLD.
    """
    _require_end_effector(robot)
    q = _normalized(q)
    return np.array(pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame_id, reference))


def center_of_mass(robot: RobotModel, q) -> np.ndarray:
    """Centre of mass of the whole system in W, (3,) m."""
    return np.array(pin.centerOfMass(robot.model, robot.data, _normalized(q)))


def centroidal_momentum(robot: RobotModel, q, v) -> tuple[np.ndarray, np.ndarray]:
    """Linear (kg m/s) and angular (kg m^2/s) momentum about the CoM, world axes."""
    h = pin.computeCentroidalMomentum(robot.model, robot.data, _normalized(q), v)
    return np.array(h.linear), np.array(h.angular)


def mechanical_energy(robot: RobotModel, q, v) -> float:
    """Kinetic plus potential energy, J (potential zero at z = 0)."""
    q = _normalized(q)
    kinetic = pin.computeKineticEnergy(robot.model, robot.data, q, v)
    potential = pin.computePotentialEnergy(robot.model, robot.data, q)
    return float(kinetic + potential)


def _require_end_effector(robot: RobotModel) -> None:
    if robot.ee_frame_id is None:
        raise ModelError(f"{robot.urdf_path}: robot '{robot.name}' has no arm, hence no end effector")


def _normalized(q) -> np.ndarray:
    # pin.aba silently accepts an unnormalised quaternion and returns wrong numbers.
    q = np.array(q, dtype=float)
    q[frames.QUAT_WB] /= np.linalg.norm(q[frames.QUAT_WB])
    return q


def _vec3(value) -> np.ndarray:
    return np.zeros(3) if value is None else np.asarray(value, dtype=float).reshape(3)
