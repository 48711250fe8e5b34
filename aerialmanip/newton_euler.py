"""The thesis's arm model, written out by hand: DH kinematics and Newton-Euler.

This module follows the seed thesis section by section so that it can be read next
to it, with the thesis's mistakes corrected (``docs/errata.md`` lists each one and
the test that tells the printed form from ours).  It does not use Pinocchio: the
tests compare it with the URDF + Pinocchio model, which is an independent derivation.

Numbering (Table 3.1, Spong's convention, the thesis's reference [33])
    DH frame 0 is the arm mount (URDF frame ``arm_mount``).  Link i runs from the
    origin o_{i-1} of frame i-1 to o_i and carries frame i; joint i turns about
    z_{i-1}.  Link 1 is the thesis's static "joint 0" (the offset a0, no mass);
    link 2 is the first arm link (joint angle q1, frame 2 at the elbow) and link 3
    the second (q2, frame 3 at the tip, URDF frame ``ee``).  Every link vector is
    expressed in its own frame i.
Base motion
    The recursion starts from frame 0's angular velocity ``w0`` (rad/s), angular
    acceleration ``dw0`` (rad/s^2), classical linear acceleration of its origin
    ``a_e0`` (m/s^2) and gravity ``g0`` (m/s^2), all in frame 0 axes;
    :func:`base_motion_from_body` builds them from the UAV's body-frame motion.
Printed forms
    :class:`Printed` switches individual equations back to what the thesis prints,
    so that the errata tests can show that the printed form is wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .dynamics import ArmLagrangian
from .errors import ConfigError
from .frames import E3, G_W, cross

R_B0_THESIS = ((-1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0))
"""Rows of R_B0 for the shipped URDF: x0 = -x_B, y0 = -z_B, z0 = -y_B."""


# -- parameters -------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DHLink:
    """One link of a DH chain (one row of Table 3.1 plus the link's mass properties).

    Joint angle ``theta = theta_offset + q`` (rad); ``d``, ``a`` in m; ``alpha`` rad.
    ``active`` is False for a static joint (q = dq = ddq = 0 always).
    ``mass`` kg; ``com`` (3,) m: the centre of mass from o_i, in frame i;
    ``inertia`` (3, 3) kg m^2: about the centre of mass, frame i axes.
    """

    theta_offset: float
    d: float
    a: float
    alpha: float
    active: bool
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))


@dataclass(frozen=True)
class ThesisArm:
    """The thesis's 2-DoF arm (Table 3.1, Table 4.1) and where it is mounted on the UAV.

    Defaults are the thesis's values plus what the thesis leaves open, chosen to
    match ``urdf/aerial_manipulator.urdf``.
    """

    l1: float = 0.125
    """Link 1 length a1 (shoulder to elbow), m (Table 4.1: 12.5 cm)."""
    l2: float = 0.10
    """Link 2 length a2 (elbow to tip), m (Table 4.1: 10 cm)."""
    m1: float = 0.1
    """Link 1 mass, kg (Table 4.1: 100 g)."""
    m2: float = 0.1
    """Link 2 mass, kg (Table 4.1: 100 g)."""
    a0: float = 0.03
    """Static DH offset a0 from the mount to the shoulder along x0, m (not in the thesis)."""
    rod_radius: float = 0.01
    """Radius of the uniform rods that model both links, m (not in the thesis)."""
    p_B0: tuple = (0.0, 0.0, -0.05)
    """Origin of DH frame 0 (the mount) in the body frame B, m."""
    R_B0: tuple = R_B0_THESIS
    """Rotation DH frame 0 -> B, as three rows (columns are x0, y0, z0 in B)."""

    def __post_init__(self):
        for name in ("l1", "l2", "m1", "m2", "a0", "rod_radius"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"ThesisArm.{name} must be positive and finite, got {value!r}")
        if np.shape(self.p_B0) != (3,) or not np.all(np.isfinite(self.p_B0)):
            raise ConfigError(f"ThesisArm.p_B0 must be 3 finite numbers (m), got {self.p_B0!r}")
        R = np.asarray(self.R_B0, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ConfigError(f"ThesisArm.R_B0 must be a rotation matrix (3 rows of 3), got {self.R_B0!r}")

    @property
    def p_B0_array(self) -> np.ndarray:
        """Mount origin in B, (3,) m."""
        return np.array(self.p_B0, dtype=float)

    @property
    def R_B0_array(self) -> np.ndarray:
        """Rotation DH frame 0 -> B, (3, 3)."""
        return np.array(self.R_B0, dtype=float)

    def links(self) -> tuple[DHLink, DHLink, DHLink]:
        """The three DH links of Table 3.1: static offset, link 1 (q1 + 90 deg), link 2 (q2)."""
        static_offset = DHLink(theta_offset=0.0, d=0.0, a=self.a0, alpha=0.0, active=False)
        return (
            static_offset,
            self._rod(theta_offset=math.pi / 2, length=self.l1, mass=self.m1),
            self._rod(theta_offset=0.0, length=self.l2, mass=self.m2),
        )

    def _rod(self, theta_offset: float, length: float, mass: float) -> DHLink:
        # The rod lies along x_i and ends at o_i: its centre is half a length back.
        axial = mass * self.rod_radius**2 / 2
        transverse = mass * (3 * self.rod_radius**2 + length**2) / 12
        return DHLink(
            theta_offset=theta_offset,
            d=0.0,
            a=length,
            alpha=0.0,
            active=True,
            mass=mass,
            com=np.array([-length / 2, 0.0, 0.0]),
            inertia=np.diag([axial, transverse, transverse]),
        )


@dataclass(frozen=True)
class Printed:
    """Switches that put one equation back to its printed (wrong) form.

    All False (the default, :data:`CORRECTED`) is the corrected algorithm.  Used by
    the errata tests; see ``docs/errata.md``.
    """

    eq_2_14_alpha_without_inertia: bool = False
    """Eqs 2.14, 3.45-3.47 add alpha_i where I_i alpha_i belongs."""
    eq_3_54_omega_for_domega: bool = False
    """Eq 3.54 has omega_1 x r_12 where domega_1 x r_12 belongs."""
    eq_3_56_axis_from_frame_0: bool = False
    """Eqs 3.56-3.58 take the joint axis as R_0i^T e3 instead of R_{i-1,i}^T e3."""
    eq_3_59_untransposed: bool = False
    """Eqs 3.59-3.61 rotate omega_{i-1} with R_{i-1,i} instead of its transpose."""
    eq_3_59_no_joint_rates: bool = False
    """Eqs 3.59-3.61 add the joint axis without the joint rate dq."""
    eq_3_61_omega_0: bool = False
    """Eq 3.61 builds omega_3 from omega_0 instead of omega_2."""
    eq_3_65_plus_kd: bool = False
    """Eq 3.65 has +Kd dq (destabilising) where -Kd dq belongs."""


CORRECTED = Printed()
"""No printed form: the corrected equations."""


# -- kinematics (section 2.4, 3.6.1) ------------------------------------------------------


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha) of eq 2.12, (4, 4); angles rad, lengths m."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def chain_transforms(links, q_joints) -> list[np.ndarray]:
    """A_{i-1,i} (4, 4) of each link; q_joints (n_links,) rad, ignored for static links."""
    return [
        dh_transform(link.theta_offset + (q if link.active else 0.0), link.d, link.a, link.alpha)
        for link, q in zip(links, q_joints)
    ]


def forward_kinematics(arm: ThesisArm, q_arm) -> list[np.ndarray]:
    """[T_01, T_02, T_03] (4, 4) each, in DH frame 0 (eq 3.44: T_03 = A01 A12 A23).

    q_arm : (2,) rad, (q1, q2) of Table 3.1.  T_03 is the end effector's pose.
    """
    poses, T = [], np.eye(4)
    for A in chain_transforms(arm.links(), full_joint_vector(arm.links(), q_arm)):
        T = T @ A
        poses.append(T)
    return poses


def dh_frames_in_body(arm: ThesisArm, q_arm) -> list[np.ndarray]:
    """[T_B0, T_B1, T_B2, T_B3] (4, 4): every DH frame in the UAV body frame B (m)."""
    T_B0 = np.eye(4)
    T_B0[:3, :3] = arm.R_B0_array
    T_B0[:3, 3] = arm.p_B0_array
    return [T_B0] + [T_B0 @ T_0i for T_0i in forward_kinematics(arm, q_arm)]


def full_joint_vector(links, q_active) -> np.ndarray:
    """(n_links,) joint values with the static links' zeros inserted."""
    values = iter(np.asarray(q_active, dtype=float).reshape(-1))
    return np.array([next(values) if link.active else 0.0 for link in links])


# -- base motion --------------------------------------------------------------------------


@dataclass(frozen=True)
class BaseMotion:
    """The recursion's initial conditions (all in DH frame 0 axes).

    w0 (3,) rad/s; dw0 (3,) rad/s^2; a_e0 (3,) m/s^2, the classical acceleration of
    frame 0's origin; g0 (3,) m/s^2, gravity.
    """

    w0: np.ndarray
    dw0: np.ndarray
    a_e0: np.ndarray
    g0: np.ndarray

    @classmethod
    def fixed(cls, g0=None) -> BaseMotion:
        """A base at rest, with gravity g0 (3,) in frame 0 (none by default)."""
        zero = np.zeros(3)
        return cls(zero, zero, zero, zero if g0 is None else np.asarray(g0, dtype=float))


def base_motion_from_body(
    arm: ThesisArm, R_WB=None, w_B=None, dw_B=None, a_B=None, gravity: bool = True
) -> BaseMotion:
    """Frame-0 initial conditions from the UAV's motion in body terms.

    R_WB (3, 3) body orientation (level by default); w_B (3,) rad/s and dw_B (3,)
    rad/s^2 in B; a_B (3,) m/s^2 the CLASSICAL acceleration of the base origin in B
    (for Pinocchio's free-flyer ``a``: ``a[:3] + w_B x v_B``).  ``gravity=False``
    drops gravity.  The mount is rigid on the body, so (rigid-body transport)
    ``a_e0 = R_0B (a_B + dw_B x p_B0 + w_B x (w_B x p_B0))``.
    """
    R_0B = arm.R_B0_array.T
    p_B0 = arm.p_B0_array
    w_B, dw_B, a_B = (np.zeros(3) if x is None else np.asarray(x, dtype=float) for x in (w_B, dw_B, a_B))
    R_WB = np.eye(3) if R_WB is None else np.asarray(R_WB, dtype=float)
    a_mount_B = a_B + cross(dw_B, p_B0) + cross(w_B, cross(w_B, p_B0))
    g_B = R_WB.T @ G_W if gravity else np.zeros(3)
    return BaseMotion(w0=R_0B @ w_B, dw0=R_0B @ dw_B, a_e0=R_0B @ a_mount_B, g0=R_0B @ g_B)


# -- recursive Newton-Euler (section 2.5.1, 3.6.2) -----------------------------------------


@dataclass(frozen=True)
class LinkMotion:
    """Forward-pass results of one link, in frame i: omega_i (rad/s), alpha_i (rad/s^2),
    a_c,i (m/s^2, centre of mass), a_e,i (m/s^2, origin o_i), g_i (m/s^2), all (3,)."""

    omega: np.ndarray
    alpha: np.ndarray
    a_c: np.ndarray
    a_e: np.ndarray
    g: np.ndarray


@dataclass(frozen=True)
class NewtonEulerResult:
    """What the recursion gives.

    joint_torques (n_active,) N m: the active joints' torques (q1, q2 for the thesis arm).
    f, tau (n_links, 3): f_i (N) and tau_i (N m, about o_{i-1}) that link i-1 exerts
    on link i, in frame i.  f[0], tau[0] is the wrench the UAV exerts on the arm at
    the mount.  R_01 (3, 3) rotates frame 1 into frame 0.  motions: the forward pass.
    """

    joint_torques: np.ndarray
    f: np.ndarray
    tau: np.ndarray
    R_01: np.ndarray
    motions: tuple

    @property
    def f_mount_0(self) -> np.ndarray:
        """Force of the UAV on the arm, at the mount, in frame 0, (3,) N."""
        return self.R_01 @ self.f[0]

    @property
    def tau_mount_0(self) -> np.ndarray:
        """Torque of the UAV on the arm about the mount origin, in frame 0, (3,) N m."""
        return self.R_01 @ self.tau[0]


def rnea_chain(
    links, q_joints, dq_joints, ddq_joints, base: BaseMotion, f_tip=None, tau_tip=None, printed=CORRECTED
) -> NewtonEulerResult:
    """Newton-Euler on a DH chain (any number of links), Spong's algorithm.

    q_joints, dq_joints, ddq_joints : (n_links,) rad, rad/s, rad/s^2 (static entries
    ignored).  f_tip, tau_tip : (3,) N, N m, in the last frame: the wrench the end
    effector exerts ON its environment at o_n (Spong's f_{n+1}, tau_{n+1}; the thesis's
    f_4, tau_4); zero by default.  Returns a :class:`NewtonEulerResult`.
    """
    transforms = chain_transforms(links, q_joints)
    rates = [(dq, ddq) if link.active else (0.0, 0.0) for link, dq, ddq in zip(links, dq_joints, ddq_joints)]
    motions = _forward_pass(links, transforms, rates, base, printed)
    f, tau = _backward_pass(links, transforms, motions, _vec3(f_tip), _vec3(tau_tip), printed)
    # A joint's torque is tau_i along ITS axis z_{i-1}: the z component of tau_i in frame
    # i-1, not in frame i (the two agree here only because every alpha_i = 0).
    axes = [_joint_axis(A) for A in transforms]
    torques = np.array([tau_i @ axis for link, tau_i, axis in zip(links, tau, axes) if link.active])
    R_01 = transforms[0][:3, :3]
    return NewtonEulerResult(joint_torques=torques, f=f, tau=tau, R_01=R_01, motions=tuple(motions))


def _joint_axis(A: np.ndarray) -> np.ndarray:
    # Joint i turns about z_{i-1}; in frame i that is R_{i-1,i}^T e3 (Spong's b_i).
    return A[:3, :3].T @ E3


def _link_vectors(link: DHLink, A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """r_{i,i+1} (o_{i-1} to o_i), r_{i,ci} (o_{i-1} to the CoM), r_{i+1,ci} (o_i to the CoM), frame i."""
    R, p = A[:3, :3], A[:3, 3]
    r_to_next = R.T @ p
    return r_to_next, r_to_next + link.com, link.com


def _forward_pass(links, transforms, rates, base: BaseMotion, printed: Printed) -> list[LinkMotion]:
    """Eqs 3.51-3.61 (corrected): omega_i, alpha_i, a_c,i, a_e,i from link 1 outward."""
    omega, alpha, a_e = base.w0, base.dw0, base.a_e0
    R_0i = np.eye(3)
    motions = []
    for i, (link, A, (dq, ddq)) in enumerate(zip(links, transforms, rates), start=1):
        R = A[:3, :3]  # R_{i-1,i}: frame i -> frame i-1
        R_0i = R_0i @ R
        axis = _joint_axis(A)
        omega_before = base.w0 if (printed.eq_3_61_omega_0 and i == 3) else omega
        omega = _angular_velocity(R, R_0i, axis, omega_before, dq, printed)
        alpha_axis = R_0i.T @ E3 if printed.eq_3_56_axis_from_frame_0 else axis
        alpha = R.T @ alpha + alpha_axis * ddq + cross(omega, alpha_axis * dq)  # eqs 3.56-3.58
        r_to_next, r_to_com, _ = _link_vectors(link, A)
        a_prev = R.T @ a_e
        a_c = a_prev + cross(alpha, r_to_com) + cross(omega, cross(omega, r_to_com))  # eqs 3.51-3.53
        tangential = omega if (printed.eq_3_54_omega_for_domega and i == 1) else alpha
        a_e = a_prev + cross(tangential, r_to_next) + cross(omega, cross(omega, r_to_next))  # eqs 3.54-3.55
        motions.append(LinkMotion(omega=omega, alpha=alpha, a_c=a_c, a_e=a_e, g=R_0i.T @ base.g0))
    return motions


def _angular_velocity(R, R_0i, axis, omega_before, dq, printed: Printed) -> np.ndarray:
    """Eqs 3.59-3.61 corrected: omega_i = R_{i-1,i}^T omega_{i-1} + b_i dq_i."""
    if printed.eq_3_59_untransposed:
        rotated, axis = R @ omega_before, R_0i @ E3  # as printed: R_{i-1,i} omega_{i-1} + R_0i e3
    else:
        rotated = R.T @ omega_before
    rate = 1.0 if printed.eq_3_59_no_joint_rates else dq
    return rotated + axis * rate


def _backward_pass(links, transforms, motions, f_tip, tau_tip, printed: Printed):
    """Eqs 3.45-3.50 (corrected): f_i, tau_i from the tip inward, in frame i."""
    n = len(links)
    f, tau = np.zeros((n, 3)), np.zeros((n, 3))
    f_next, tau_next, R_next = f_tip, tau_tip, np.eye(3)  # no frame n+1: R_{n,n+1} = I
    for i in reversed(range(n)):
        link, motion = links[i], motions[i]
        _, r_to_com, r_next_to_com = _link_vectors(link, transforms[i])
        f_from_next = R_next @ f_next  # f_{i+1} in frame i
        f[i] = f_from_next + link.mass * motion.a_c - link.mass * motion.g
        inertia_term = motion.alpha if printed.eq_2_14_alpha_without_inertia else link.inertia @ motion.alpha
        tau[i] = (
            R_next @ tau_next
            - cross(f[i], r_to_com)
            + cross(f_from_next, r_next_to_com)
            + inertia_term
            + cross(motion.omega, link.inertia @ motion.omega)
        )
        f_next, tau_next, R_next = f[i], tau[i], transforms[i][:3, :3]
    return f, tau


def rnea(
    arm: ThesisArm, q_arm, dq_arm, ddq_arm, w0, dw0, a_e0, g0, f_tip=None, tau_tip=None, printed=CORRECTED
) -> NewtonEulerResult:
    """Newton-Euler of the thesis arm on a moving base (eqs 3.45-3.61, corrected).

    q_arm, dq_arm, ddq_arm : (2,) rad, rad/s, rad/s^2.  w0 (3,) rad/s, dw0 (3,)
    rad/s^2, a_e0 (3,) m/s^2 (classical acceleration of the mount origin), g0 (3,)
    m/s^2: frame-0 quantities (see :class:`BaseMotion`).  f_tip, tau_tip: see
    :func:`rnea_chain`.  Returns a :class:`NewtonEulerResult`: ``joint_torques`` (2,)
    N m, and the UAV's wrench on the arm at the mount, ``f_mount_0``, ``tau_mount_0``.
    """
    base = BaseMotion(*(np.asarray(x, dtype=float) for x in (w0, dw0, a_e0, g0)))
    return _rnea_arm(arm, q_arm, dq_arm, ddq_arm, base, f_tip, tau_tip, printed)


def rnea_body(
    arm: ThesisArm,
    q_arm,
    dq_arm,
    ddq_arm,
    R_WB=None,
    w_B=None,
    dw_B=None,
    a_B=None,
    f_tip=None,
    tau_tip=None,
    printed=CORRECTED,
) -> NewtonEulerResult:
    """:func:`rnea` with the base motion in body terms (see :func:`base_motion_from_body`)."""
    base = base_motion_from_body(arm, R_WB=R_WB, w_B=w_B, dw_B=dw_B, a_B=a_B)
    return _rnea_arm(arm, q_arm, dq_arm, ddq_arm, base, f_tip, tau_tip, printed)


def _rnea_arm(arm, q_arm, dq_arm, ddq_arm, base, f_tip=None, tau_tip=None, printed=CORRECTED):
    links = arm.links()
    q, dq, ddq = (full_joint_vector(links, x) for x in (q_arm, dq_arm, ddq_arm))
    return rnea_chain(links, q, dq, ddq, base, f_tip, tau_tip, printed)


def _joint_torques(arm, q_arm, dq_arm, ddq_arm, base: BaseMotion) -> np.ndarray:
    """Corrected Newton-Euler torques (2,) N m, free tip."""
    return _rnea_arm(arm, q_arm, dq_arm, ddq_arm, base).joint_torques


def arm_reaction_on_base(arm: ThesisArm, result: NewtonEulerResult) -> tuple[np.ndarray, np.ndarray]:
    """The arm's wrench ON the UAV at the base origin, in B: (f_arm_B (3,) N, tau_arm_B (3,) N m).

    Minus the UAV's wrench on the arm (action and reaction), moved from the mount to
    the base origin: tau_origin = tau_mount + p_B0 x f.
    """
    R_B0 = arm.R_B0_array
    f_on_arm_B = R_B0 @ result.f_mount_0
    tau_on_arm_B = R_B0 @ result.tau_mount_0 + cross(arm.p_B0_array, f_on_arm_B)
    return -f_on_arm_B, -tau_on_arm_B


# -- Lagrangian form (eq 3.62) --------------------------------------------------------------


def mass_matrix(arm: ThesisArm, q_arm) -> np.ndarray:
    """M(q) (2, 2) kg m^2: column j is the torque for ddq = e_j at rest, no gravity, fixed base."""
    zero = np.zeros(2)
    return np.column_stack([_joint_torques(arm, q_arm, zero, unit, BaseMotion.fixed()) for unit in np.eye(2)])


def gravity_torques(arm: ThesisArm, q_arm, R_WB=None) -> np.ndarray:
    """g(q) (2,) N m: the torques that hold the arm still against gravity, body at rest, orientation R_WB."""
    zero = np.zeros(2)
    return _joint_torques(arm, q_arm, zero, zero, base_motion_from_body(arm, R_WB=R_WB))


def velocity_torques(arm: ThesisArm, q_arm, dq_arm) -> np.ndarray:
    """h(q, dq) = C(q, dq) dq (2,) N m: fixed base, no gravity, ddq = 0; quadratic in dq."""
    zero = np.zeros(2)
    return _joint_torques(arm, q_arm, dq_arm, zero, BaseMotion.fixed())


def coriolis_matrix(arm: ThesisArm, q_arm, dq_arm) -> np.ndarray:
    """The Christoffel Coriolis matrix C(q, dq) (2, 2) N m s, exactly, by polarization.

    h is a quadratic form in dq, h_i = sum_jk c_ijk dq_j dq_k with Christoffel symbols
    c_ijk symmetric in (j, k), so (h(dq + e_j) - h(dq - e_j)) / 4 = sum_k c_ijk dq_k,
    which is column j of C.  With this C, dM/dt - 2C is skew-symmetric.
    """
    dq_arm = np.asarray(dq_arm, dtype=float)
    columns = [
        (velocity_torques(arm, q_arm, dq_arm + unit) - velocity_torques(arm, q_arm, dq_arm - unit)) / 4
        for unit in np.eye(len(dq_arm))
    ]
    return np.column_stack(columns)


def arm_lagrangian(arm: ThesisArm, q_arm, dq_arm, R_WB=None, w_B=None, dw_B=None, a_B=None) -> ArmLagrangian:
    """tau = M ddq + C dq + g + base, as :class:`aerialmanip.dynamics.ArmLagrangian`.

    M, C, g: fixed base with orientation R_WB; ``base`` (2,) N m: the torques due to
    the base's motion (w_B rad/s, dw_B rad/s^2, classical acceleration a_B m/s^2 of
    the base origin, all in B); zero on a fixed base.
    """
    zero = np.zeros(2)
    M = mass_matrix(arm, q_arm)
    C = coriolis_matrix(arm, q_arm, dq_arm)
    g = gravity_torques(arm, q_arm, R_WB)
    moving = base_motion_from_body(arm, R_WB=R_WB, w_B=w_B, dw_B=dw_B, a_B=a_B)
    total = _joint_torques(arm, q_arm, dq_arm, zero, moving)
    base = total - C @ np.asarray(dq_arm, dtype=float) - g
    return ArmLagrangian(M=M, C=C, g=g, base=base)


# -- joint control (section 3.6.3) -----------------------------------------------------------


def pd_gravity_compensation(
    arm: ThesisArm, q_arm, dq_arm, q_desired, kp, kd, R_WB=None, printed=CORRECTED
) -> np.ndarray:
    """Eq 3.65 corrected: u = Kp e_q - Kd dq + g(q), e_q = q_d - q; (2,) N m.

    kp (2, 2) N m/rad and kd (2, 2) N m s/rad, positive diagonal.  The damping term
    must oppose the motion: that is what makes dV/dt = -dq^T Kd dq (eq 3.70).
    """
    e_q = np.asarray(q_desired, dtype=float) - np.asarray(q_arm, dtype=float)
    damping_sign = 1.0 if printed.eq_3_65_plus_kd else -1.0
    damping = damping_sign * (kd @ np.asarray(dq_arm, dtype=float))
    return kp @ e_q + damping + gravity_torques(arm, q_arm, R_WB)


def _vec3(value) -> np.ndarray:
    return np.zeros(3) if value is None else np.asarray(value, dtype=float).reshape(3)
