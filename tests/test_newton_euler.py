"""The hand-written DH + Newton-Euler of the thesis against the URDF + Pinocchio.

`aerialmanip.newton_euler` takes its numbers from ``ThesisArm`` (the thesis's tables),
never from the Pinocchio model, so each comparison here checks two independent
derivations.  Tests named ``test_erratum_*`` are those cited in ``docs/errata.md``:
each shows that the thesis's printed form disagrees with Pinocchio and ours agrees.

Tolerances: ``RTOL = 1e-9`` relative for two formulations that are both exact (the
URDF rounds the rod inertias to 11 digits, about 3e-11 relative); absolute floors
are far below the quantities compared (torques ~1e-2 to 1 N m, inertias ~1e-4 kg m^2).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import dynamics, frames
from aerialmanip import newton_euler as ne
from aerialmanip.errors import ConfigError

RTOL = 1e-9
TORQUE_ATOL = 1e-12  # N m
FORCE_ATOL = 1e-12  # N
INERTIA_ATOL = 1e-15  # kg m^2 (entries ~1e-4 .. 4e-3)
LENGTH_ATOL = 1e-12  # m
WRONG = 1e-2  # a printed form must be off by more than this, relative to the true value
N_SAMPLES = 20

ARM = ne.ThesisArm()
DH_FRAME_NAMES = ("arm_mount", "arm_joint_1", "arm_joint_2", "ee")  # URDF frames of DH frames 0..3


# -- helpers ---------------------------------------------------------------------------------


def draw_state(robot, rng, moving_base: bool = True, rate_scale: float = 1.0):
    """A random (q, v, a): random base pose, arm inside its limits; base at rest if not moving_base.

    Velocities and accelerations are standard normal; rate_scale multiplies the angular
    ones (base and joints), to make terms quadratic in the rates count against gravity.
    """
    q = robot.random_configuration(rng)
    v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    v[3:] *= rate_scale
    a[3:] *= rate_scale
    if not moving_base:
        v[:6] = 0.0
        a[:6] = 0.0
    return q, v, a


def body_motion(robot, q, v, a) -> dict:
    """Keyword arguments of ne.rnea_body for a Pinocchio free-flyer state.

    Pinocchio's a[:3] is d/dt of the body-frame velocity; the classical acceleration
    of the base origin adds w_B x v_B.
    """
    w_B = v[frames.W_B]
    return dict(
        R_WB=robot.R_WB(q),
        w_B=w_B,
        dw_B=a[frames.W_B],
        a_B=a[frames.V_B] + np.cross(w_B, v[frames.V_B]),
    )


def ne_state(robot, q, v, a, printed=ne.CORRECTED, **tip) -> ne.NewtonEulerResult:
    arm = robot.v_arm_slice
    return ne.rnea_body(ARM, robot.q_arm(q), v[arm], a[arm], **body_motion(robot, q, v, a), printed=printed, **tip)


def pin_arm_torques(robot, q, v, a, fext=None) -> np.ndarray:
    return dynamics.inverse_dynamics(robot, q, v, a, fext)[robot.v_arm_slice]


def relative_error(value, reference) -> float:
    return float(np.max(np.abs(np.asarray(value) - reference)) / np.max(np.abs(reference)))


def fixed_base_arm_model(robot) -> pin.Model:
    """The URDF with its base welded to the world (level, at the origin): nq = nv = 2."""
    return pin.buildModelFromUrdf(str(robot.urdf_path))


def rz(theta: float) -> np.ndarray:
    return pin.exp3(np.array([0.0, 0.0, theta]))


def random_dh_chain(rng, n_links: int = 3) -> list:
    """A spatial (non-planar) DH chain: alpha and d non-zero, random mass properties."""
    links = []
    for _ in range(n_links):
        moments = rng.uniform(0.5, 1.5, size=3) * 1e-3
        R = pin.exp3(rng.normal(size=3))
        links.append(
            ne.DHLink(
                theta_offset=rng.uniform(-math.pi, math.pi),
                d=rng.uniform(-0.1, 0.1),
                a=rng.uniform(0.05, 0.2),
                alpha=rng.uniform(-math.pi, math.pi),
                active=True,
                mass=rng.uniform(0.05, 0.5),
                com=rng.uniform(-0.1, 0.1, size=3),
                inertia=R @ np.diag(moments) @ R.T,
            )
        )
    return links


def pinocchio_dh_chain(links, g0) -> pin.Model:
    """A fixed-base Pinocchio model of a DH chain, universe = DH frame 0, gravity g0 (frame 0)."""
    model = pin.Model()
    model.gravity = pin.Motion(np.asarray(g0, dtype=float), np.zeros(3))
    parent, previous_to_frame = 0, pin.SE3.Identity()
    for index, link in enumerate(links, start=1):
        # Joint i turns frame i-1 about its z by theta = offset + q; frame i follows by Tz Tx Rx.
        joint_placement = previous_to_frame * pin.SE3(rz(link.theta_offset), np.zeros(3))
        joint_id = model.addJoint(parent, pin.JointModelRZ(), joint_placement, f"joint_{index}")
        joint_to_frame = pin.SE3(ne.dh_transform(0.0, link.d, link.a, link.alpha))
        inertia = joint_to_frame.act(pin.Inertia(link.mass, link.com, link.inertia))
        model.appendBodyToJoint(joint_id, inertia, pin.SE3.Identity())
        parent, previous_to_frame = joint_id, joint_to_frame
    return model


# -- parameters --------------------------------------------------------------------------------


def test_thesis_arm_defaults_are_the_thesis_and_urdf_values():
    assert (ARM.l1, ARM.l2, ARM.m1, ARM.m2) == (0.125, 0.10, 0.1, 0.1)  # Table 4.1
    assert (ARM.a0, ARM.rod_radius) == (0.03, 0.01)
    np.testing.assert_array_equal(ARM.p_B0_array, [0.0, 0.0, -0.05])
    np.testing.assert_array_equal(ARM.R_B0_array[:, 0], [-1, 0, 0])  # x0 = -x_B
    np.testing.assert_array_equal(ARM.R_B0_array[:, 1], [0, 0, -1])  # y0 = -z_B
    np.testing.assert_array_equal(ARM.R_B0_array[:, 2], [0, -1, 0])  # z0 = -y_B


@pytest.mark.parametrize(
    "bad",
    [
        pytest.param(dict(l1=0.0), id="l1_zero"),
        pytest.param(dict(l2=-0.1), id="l2_negative"),
        pytest.param(dict(m1=float("nan")), id="m1_nan"),
        pytest.param(dict(m2=float("inf")), id="m2_inf"),
        pytest.param(dict(a0=-0.03), id="a0_negative"),
        pytest.param(dict(rod_radius=0.0), id="radius_zero"),
        pytest.param(dict(p_B0=(0.0, float("nan"), 0.0)), id="p_B0_nan"),
        pytest.param(dict(p_B0=(0.0, 0.0)), id="p_B0_short"),
        pytest.param(dict(R_B0=((1, 0, 0), (0, 1, 0), (0, 0, -1))), id="R_B0_reflection"),
        pytest.param(dict(R_B0=((2, 0, 0), (0, 1, 0), (0, 0, 1))), id="R_B0_not_orthonormal"),
    ],
)
def test_thesis_arm_rejects_invalid_parameters(bad):
    with pytest.raises(ConfigError):
        ne.ThesisArm(**bad)


def test_link_inertias_are_the_urdf_rods(robot):
    """Mass, centre of mass and inertia of each ThesisArm link equal the URDF's, once moved to its frame."""
    _, link_1, link_2 = ARM.links()
    for joint_id, link in zip(robot.arm_joint_ids, (link_1, link_2)):
        urdf = robot.model.inertias[joint_id]  # in the URDF link frame (x_B, y_B, z_B axes at q = 0)
        # DH frame i at q = 0: x_i points down (-z_B), z_i = -y_B; its origin is the link's far end.
        R_link_dh = ARM.R_B0_array @ rz(math.pi / 2)
        p_link_dh = np.array([0.0, 0.0, -link.a])
        ours = pin.SE3(R_link_dh, p_link_dh).act(pin.Inertia(link.mass, link.com, link.inertia))
        np.testing.assert_allclose(ours.mass, urdf.mass, rtol=1e-15, atol=0.0)
        np.testing.assert_allclose(ours.lever, urdf.lever, rtol=0.0, atol=LENGTH_ATOL)
        np.testing.assert_allclose(ours.inertia, urdf.inertia, rtol=1e-9, atol=INERTIA_ATOL)


# -- kinematics ------------------------------------------------------------------------------------


def test_dh_transform_is_the_product_of_eq_2_12(rng):
    """The closed form of A_i equals Rz(theta) Tz(d) Tx(a) Rx(alpha) multiplied out."""
    for _ in range(N_SAMPLES):
        theta, alpha = rng.uniform(-math.pi, math.pi, size=2)
        d, a = rng.normal(size=2)
        product = (
            pin.SE3(rz(theta), np.zeros(3))
            * pin.SE3(np.eye(3), np.array([0.0, 0.0, d]))
            * pin.SE3(np.eye(3), np.array([a, 0.0, 0.0]))
            * pin.SE3(pin.exp3(np.array([alpha, 0.0, 0.0])), np.zeros(3))
        )
        np.testing.assert_allclose(ne.dh_transform(theta, d, a, alpha), product.homogeneous, rtol=0.0, atol=1e-14)


def test_dh_frames_match_the_urdf_frames(robot, rng):
    """DH frames 0..3 sit where the URDF's arm_mount, joints and ee are, for random poses and q."""
    frame_ids = [robot.model.getFrameId(name) for name in DH_FRAME_NAMES]
    carrier_ids = [robot.model.getFrameId(name) for name in ("base_link", "link_1", "link_2")]
    orientation_offsets = None
    for _ in range(N_SAMPLES):
        q = robot.random_configuration(rng)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        placements_W = [robot.data.oMf[i] for i in frame_ids]
        T_WB = pin.SE3(robot.R_WB(q), robot.p_WB(q))
        ours_W = [T_WB * pin.SE3(T) for T in ne.dh_frames_in_body(ARM, robot.q_arm(q))]
        for theirs, mine in zip(placements_W, ours_W):
            np.testing.assert_allclose(mine.translation, theirs.translation, rtol=0.0, atol=LENGTH_ATOL)
        np.testing.assert_allclose(ours_W[0].rotation, placements_W[0].rotation, rtol=0.0, atol=1e-12)
        # DH frame i turns with the link that carries it (frame 1 with the body, 2 with link_1,
        # 3 with link_2), so each differs from that link's URDF frame by a constant rotation.
        carriers = [robot.data.oMf[i] for i in carrier_ids]
        offsets = [theirs.rotation.T @ mine.rotation for theirs, mine in zip(carriers, ours_W[1:])]
        if orientation_offsets is None:
            orientation_offsets = offsets
        for offset, first in zip(offsets, orientation_offsets):
            np.testing.assert_allclose(offset, first, rtol=0.0, atol=1e-12)


def test_dh_geometry_is_the_urdf_header():
    """q = 0 hangs straight down from a shoulder at (-0.03, 0, -0.05); positive q swings to +x_B.

    Table 3.1's numbering: A12 carries q1 (+90 deg), A23 carries q2.
    """
    _, T_B1, T_B2, T_B3 = ne.dh_frames_in_body(ARM, [0.0, 0.0])
    np.testing.assert_allclose(T_B1[:3, 3], [-0.03, 0.0, -0.05], rtol=0.0, atol=LENGTH_ATOL)
    np.testing.assert_allclose(T_B2[:3, 3], [-0.03, 0.0, -0.175], rtol=0.0, atol=LENGTH_ATOL)
    np.testing.assert_allclose(T_B3[:3, 3], [-0.03, 0.0, -0.275], rtol=0.0, atol=LENGTH_ATOL)
    np.testing.assert_allclose(T_B1[:3, 2], [0.0, -1.0, 0.0], rtol=0.0, atol=1e-15)  # joint axes: -y_B
    shoulder_only = ne.dh_frames_in_body(ARM, [math.pi / 2, 0.0])
    np.testing.assert_allclose(shoulder_only[3][:3, 3], [-0.03 + 0.225, 0.0, -0.05], rtol=0.0, atol=LENGTH_ATOL)
    elbow_only = ne.dh_frames_in_body(ARM, [0.0, math.pi / 2])
    np.testing.assert_allclose(elbow_only[2][:3, 3], T_B2[:3, 3], rtol=0.0, atol=LENGTH_ATOL)
    np.testing.assert_allclose(elbow_only[3][:3, 3], [-0.03 + 0.10, 0.0, -0.175], rtol=0.0, atol=LENGTH_ATOL)


def test_mount_motion_matches_pinocchio(robot, rng):
    """base_motion_from_body gives the mount's angular velocity and classical acceleration as Pinocchio does."""
    mount = robot.model.getFrameId("arm_mount")
    for _ in range(N_SAMPLES):
        q, v, a = draw_state(robot, rng)
        base = ne.base_motion_from_body(ARM, **body_motion(robot, q, v, a))
        pin.forwardKinematics(robot.model, robot.data, q, v, a)
        pin.updateFramePlacements(robot.model, robot.data)
        velocity = pin.getFrameVelocity(robot.model, robot.data, mount, pin.LOCAL)
        classical = pin.getFrameClassicalAcceleration(robot.model, robot.data, mount, pin.LOCAL)
        acceleration = pin.getFrameAcceleration(robot.model, robot.data, mount, pin.LOCAL)
        np.testing.assert_allclose(base.w0, velocity.angular, rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(base.dw0, acceleration.angular, rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(base.a_e0, classical.linear, rtol=RTOL, atol=1e-12)
        gravity_0 = robot.data.oMf[mount].rotation.T @ frames.G_W
        np.testing.assert_allclose(base.g0, gravity_0, rtol=RTOL, atol=1e-12)


# -- Newton-Euler ------------------------------------------------------------------------------------


@pytest.mark.parametrize("moving_base", [False, True], ids=["fixed_base", "moving_base"])
def test_rnea_matches_pinocchio(robot, rng, moving_base):
    """Joint torques = pin.rnea's arm entries; reaction at the base = dynamics.arm_reaction."""
    for _ in range(N_SAMPLES):
        q, v, a = draw_state(robot, rng, moving_base=moving_base)
        result = ne_state(robot, q, v, a)
        np.testing.assert_allclose(result.joint_torques, pin_arm_torques(robot, q, v, a), rtol=RTOL, atol=TORQUE_ATOL)
        f_arm_B, tau_arm_B = ne.arm_reaction_on_base(ARM, result)
        f_ref, tau_ref = dynamics.arm_reaction(robot, q, v, a)
        np.testing.assert_allclose(f_arm_B, f_ref, rtol=RTOL, atol=FORCE_ATOL)
        np.testing.assert_allclose(tau_arm_B, tau_ref, rtol=RTOL, atol=TORQUE_ATOL)


def test_rnea_frame_0_entry_point_equals_the_body_one(robot, rng):
    """ne.rnea with hand-made frame-0 inputs gives pin.rnea's torques (the brief's signature)."""
    for _ in range(5):
        q, v, a = draw_state(robot, rng)
        base = ne.base_motion_from_body(ARM, **body_motion(robot, q, v, a))
        arm = robot.v_arm_slice
        result = ne.rnea(ARM, robot.q_arm(q), v[arm], a[arm], base.w0, base.dw0, base.a_e0, base.g0)
        np.testing.assert_allclose(result.joint_torques, pin_arm_torques(robot, q, v, a), rtol=RTOL, atol=TORQUE_ATOL)


def test_rnea_with_a_tip_wrench_matches_pinocchio_fext(robot, rng):
    """f_tip, tau_tip (the wrench the tip exerts on its environment) = minus Pinocchio's external force on ee."""
    ee = robot.model.frames[robot.ee_frame_id]
    for _ in range(N_SAMPLES):
        q, v, a = draw_state(robot, rng)
        f_tip, tau_tip = rng.normal(size=3), rng.normal(size=3) * 0.1
        result = ne_state(robot, q, v, a, f_tip=f_tip, tau_tip=tau_tip)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        R_W3 = robot.R_WB(q) @ ne.dh_frames_in_body(ARM, robot.q_arm(q))[3][:3, :3]
        R_joint_3 = robot.data.oMi[ee.parentJoint].rotation.T @ R_W3
        on_arm = pin.SE3(R_joint_3, ee.placement.translation).act(pin.Force(-f_tip, -tau_tip))
        fext = [pin.Force.Zero() for _ in range(robot.model.njoints)]
        fext[ee.parentJoint] = on_arm
        reference = pin_arm_torques(robot, q, v, a, fext)
        np.testing.assert_allclose(result.joint_torques, reference, rtol=RTOL, atol=TORQUE_ATOL)


def test_rnea_chain_matches_pinocchio_on_a_spatial_dh_chain(rng):
    """The generic recursion on a non-planar chain (alpha, d != 0) equals pin.rnea on the same DH model."""
    for _ in range(N_SAMPLES):
        links = random_dh_chain(rng)
        g0 = rng.normal(size=3) * 5.0
        model = pinocchio_dh_chain(links, g0)
        q, dq, ddq = (rng.normal(size=3) for _ in range(3))
        reference = pin.rnea(model, model.createData(), q, dq, ddq)
        ours = ne.rnea_chain(links, q, dq, ddq, ne.BaseMotion.fixed(g0)).joint_torques
        np.testing.assert_allclose(ours, reference, rtol=RTOL, atol=TORQUE_ATOL)


# -- Lagrangian form ------------------------------------------------------------------------------------


def test_mass_matrix_matches_crba(robot, rng):
    for _ in range(N_SAMPLES):
        q = robot.random_configuration(rng)
        reference = dynamics.mass_matrix(robot, q)[robot.v_arm_slice, robot.v_arm_slice]
        np.testing.assert_allclose(ne.mass_matrix(ARM, robot.q_arm(q)), reference, rtol=RTOL, atol=INERTIA_ATOL)


def test_gravity_matches_pinocchio(robot, rng):
    for _ in range(N_SAMPLES):
        q = robot.random_configuration(rng)
        reference = dynamics.gravity(robot, q)[robot.v_arm_slice]
        ours = ne.gravity_torques(ARM, robot.q_arm(q), robot.R_WB(q))
        np.testing.assert_allclose(ours, reference, rtol=RTOL, atol=TORQUE_ATOL)


def test_coriolis_matches_pinocchio(robot, rng):
    """C dq equals Pinocchio's (fixed base); C itself equals pin.computeCoriolisMatrix's arm block."""
    arm = robot.v_arm_slice
    for _ in range(N_SAMPLES):
        q = robot.configuration(q_arm=rng.uniform(robot.q_arm_lower, robot.q_arm_upper))
        v = robot.velocity(dq_arm=rng.normal(size=robot.n_arm) * 3.0)
        C = ne.coriolis_matrix(ARM, robot.q_arm(q), v[arm])
        C_pin = dynamics.coriolis_matrix(robot, q, v)[arm, arm]
        velocity_product = dynamics.bias(robot, q, v)[arm] - dynamics.gravity(robot, q)[arm]
        np.testing.assert_allclose(C @ v[arm], velocity_product, rtol=RTOL, atol=TORQUE_ATOL)
        np.testing.assert_allclose(C, C_pin, rtol=RTOL, atol=1e-14)


def test_dM_dt_minus_2C_is_skew_symmetric(rng):
    """dM/dt (central differences along dq, h = 1e-6 s) - 2C is skew to 1e-7 of |M| |dq|.

    |M| |dq| (kg m^2/s) is the scale of dM/dt.  The difference's truncation error is
    ~h^2 |d3M/dq3| |dq|^3 and its round-off ~eps |M| / h, both ~1e-12 kg m^2/s here,
    ~2e-9 of the scale at worst (measured over 1000 states).  A C that only
    reproduces C dq fails the check.
    """
    step = 1e-6
    for _ in range(N_SAMPLES):
        q, dq = rng.uniform(-1.5, 1.5, size=2), rng.normal(size=2) * 3.0
        dM_dt = (ne.mass_matrix(ARM, q + step * dq) - ne.mass_matrix(ARM, q - step * dq)) / (2 * step)
        tolerance = 1e-7 * np.max(np.abs(ne.mass_matrix(ARM, q))) * np.linalg.norm(dq)
        S = dM_dt - 2 * ne.coriolis_matrix(ARM, q, dq)
        np.testing.assert_allclose(S + S.T, np.zeros((2, 2)), rtol=0.0, atol=tolerance)
        h = ne.velocity_torques(ARM, q, dq)
        C_rank_one = np.outer(h, dq) / (dq @ dq)  # same C dq, not Christoffel
        S_wrong = dM_dt - 2 * C_rank_one
        assert np.max(np.abs(S_wrong + S_wrong.T)) > 1e3 * tolerance


def test_moving_base_lagrangian_matches_dynamics_arm_lagrangian(robot, rng):
    """M, C, g and the base term equal aerialmanip.dynamics.arm_lagrangian's; tau = pin.rnea's."""
    arm = robot.v_arm_slice
    for _ in range(N_SAMPLES):
        q, v, a = draw_state(robot, rng)
        q_arm, dq_arm, ddq_arm = robot.q_arm(q), v[arm], a[arm]
        motion = body_motion(robot, q, v, a)
        ours = ne.arm_lagrangian(ARM, q_arm, dq_arm, **motion)
        theirs = dynamics.arm_lagrangian(robot, q_arm, dq_arm, robot.R_WB(q), v[:6], a[:6])
        np.testing.assert_allclose(ours.M, theirs.M, rtol=RTOL, atol=INERTIA_ATOL)
        np.testing.assert_allclose(ours.C, theirs.C, rtol=RTOL, atol=1e-14)
        np.testing.assert_allclose(ours.g, theirs.g, rtol=RTOL, atol=TORQUE_ATOL)
        np.testing.assert_allclose(ours.base, theirs.base, rtol=RTOL, atol=TORQUE_ATOL)
        total = ours.torque(dq_arm, ddq_arm)
        np.testing.assert_allclose(total, pin_arm_torques(robot, q, v, a), rtol=RTOL, atol=TORQUE_ATOL)


def test_fixed_base_lagrangian_has_no_base_term(rng):
    for _ in range(5):
        q, dq = rng.uniform(-1.5, 1.5, size=2), rng.normal(size=2)
        L = ne.arm_lagrangian(ARM, q, dq, R_WB=pin.exp3(rng.normal(size=3)))
        np.testing.assert_allclose(L.base, np.zeros(2), rtol=0.0, atol=1e-15)


# -- errata (docs/errata.md) -------------------------------------------------------------------------------


ERRATA_RATE_SCALE = 4.0  # rad/s and rad/s^2 of a few units: brisk but plausible flight and arm motion


def assert_printed_is_wrong_and_ours_right(robot, rng, printed, moving_base=True, samples=N_SAMPLES):
    """Over random states: ours matches pin.rnea to RTOL; the printed form is off by > WRONG somewhere."""
    worst = 0.0
    for _ in range(samples):
        q, v, a = draw_state(robot, rng, moving_base=moving_base, rate_scale=ERRATA_RATE_SCALE)
        reference = pin_arm_torques(robot, q, v, a)
        np.testing.assert_allclose(ne_state(robot, q, v, a).joint_torques, reference, rtol=RTOL, atol=TORQUE_ATOL)
        worst = max(worst, relative_error(ne_state(robot, q, v, a, printed=printed).joint_torques, reference))
    assert worst > WRONG, f"printed form agrees with Pinocchio to {worst:.1e}"
    return worst


def test_erratum_eq_2_14_torque_needs_inertia_times_alpha(robot, rng):
    """Eqs 2.14, 3.45-3.47 print '+ alpha_i' (rad/s^2, not even a torque) where I_i alpha_i belongs."""
    assert_printed_is_wrong_and_ours_right(robot, rng, ne.Printed(eq_2_14_alpha_without_inertia=True), moving_base=False)


def test_erratum_eq_3_54_tangential_term_uses_angular_acceleration(robot, rng):
    """Eq 3.54 prints omega_1 x r_12 where domega_1 x r_12 belongs (seen when the UAV rotates).

    Checked on a_e,1 itself (the shoulder's classical acceleration, which Pinocchio
    gives) and on the joint torques.
    """
    printed = ne.Printed(eq_3_54_omega_for_domega=True)
    shoulder = robot.model.getFrameId("arm_joint_1")
    worst = 0.0
    for _ in range(N_SAMPLES):
        q, v, a = draw_state(robot, rng, rate_scale=ERRATA_RATE_SCALE)
        pin.forwardKinematics(robot.model, robot.data, q, v, a)
        pin.updateFramePlacements(robot.model, robot.data)
        a_W = pin.getFrameClassicalAcceleration(robot.model, robot.data, shoulder, pin.LOCAL_WORLD_ALIGNED).linear
        R_W1 = robot.R_WB(q) @ ne.dh_frames_in_body(ARM, robot.q_arm(q))[1][:3, :3]
        reference = R_W1.T @ a_W
        np.testing.assert_allclose(ne_state(robot, q, v, a).motions[0].a_e, reference, rtol=RTOL, atol=1e-12)
        worst = max(worst, relative_error(ne_state(robot, q, v, a, printed=printed).motions[0].a_e, reference))
    assert worst > WRONG
    assert_printed_is_wrong_and_ours_right(robot, rng, printed)


def test_erratum_eq_3_59_angular_velocity_needs_joint_rates(robot, rng):
    """Eqs 3.59-3.61 print '+ R e3' with no dq: a constant 1 rad/s about each joint axis."""
    assert_printed_is_wrong_and_ours_right(robot, rng, ne.Printed(eq_3_59_no_joint_rates=True), moving_base=False)


def test_erratum_eq_3_59_rotation_must_be_transposed(robot, rng):
    """Eqs 3.59-3.61 print R_{i-1,i} omega_{i-1}; frame i needs R_{i-1,i}^T omega_{i-1} (as 3.51-3.58 do)."""
    assert_printed_is_wrong_and_ours_right(robot, rng, ne.Printed(eq_3_59_untransposed=True))


def test_erratum_eq_3_61_uses_omega_2(robot, rng):
    """Eq 3.61 prints R_23 omega_0; the second link turns with omega_2 (shoulder rate included)."""
    assert_printed_is_wrong_and_ours_right(robot, rng, ne.Printed(eq_3_61_omega_0=True), moving_base=False)


def test_erratum_eq_3_56_joint_axis_is_z_i_minus_1_in_frame_i(robot, rng):
    """Eqs 3.56-3.58 print R_0i^T e3 (z_0 in frame i) for the axis of joint i, which is z_{i-1}.

    Harmless for Table 3.1 (every alpha_i = 0 keeps all z axes parallel); wrong for a
    spatial chain, where Pinocchio tells them apart.
    """
    printed = ne.Printed(eq_3_56_axis_from_frame_0=True)
    for _ in range(5):
        q, v, a = draw_state(robot, rng)
        printed_torques = ne_state(robot, q, v, a, printed=printed).joint_torques
        np.testing.assert_allclose(printed_torques, pin_arm_torques(robot, q, v, a), rtol=RTOL, atol=TORQUE_ATOL)
    worst = 0.0
    for _ in range(N_SAMPLES):
        links = random_dh_chain(rng)
        g0 = rng.normal(size=3) * 5.0
        model = pinocchio_dh_chain(links, g0)
        q, dq, ddq = (rng.normal(size=3) for _ in range(3))
        reference = pin.rnea(model, model.createData(), q, dq, ddq)
        printed_torques = ne.rnea_chain(links, q, dq, ddq, ne.BaseMotion.fixed(g0), printed=printed).joint_torques
        worst = max(worst, relative_error(printed_torques, reference))
    assert worst > WRONG


def test_erratum_section_3_6_2_uav_needs_force_and_torque_moved_to_its_origin(robot, rng):
    """'For the UAV controller it is only required tau_1': the UAV feels f_1 too, and tau_1 is about the mount.

    Minus tau_1 in B is not the arm's torque at the base origin: p_B0 x f_1 is missing.
    """
    worst = 0.0
    for _ in range(N_SAMPLES):
        q, v, a = draw_state(robot, rng)
        result = ne_state(robot, q, v, a)
        _, tau_ref = dynamics.arm_reaction(robot, q, v, a)
        np.testing.assert_allclose(ne.arm_reaction_on_base(ARM, result)[1], tau_ref, rtol=RTOL, atol=TORQUE_ATOL)
        printed = -ARM.R_B0_array @ result.tau_mount_0
        worst = max(worst, relative_error(printed, tau_ref))
    assert worst > WRONG


def test_erratum_section_3_6_2_base_inputs_are_the_mounts_motion(robot, rng):
    """omega_0, alpha_0, a_e,0 'coming from the UAV' must be the mount's, not the UAV centre's.

    The mount is 5 cm from the body origin: a_e,0 needs dw_B x p_B0 + w_B x (w_B x p_B0).
    Taking the body origin's acceleration (rotated into frame 0) as a_e,0 is off.
    """
    worst = 0.0
    R_0B = ARM.R_B0_array.T
    for _ in range(N_SAMPLES):
        q, v, a = draw_state(robot, rng, rate_scale=ERRATA_RATE_SCALE)
        motion = body_motion(robot, q, v, a)
        base = ne.base_motion_from_body(ARM, **motion)
        arm = robot.v_arm_slice
        args = (ARM, robot.q_arm(q), v[arm], a[arm])
        reference = pin_arm_torques(robot, q, v, a)
        ours = ne.rnea(*args, base.w0, base.dw0, base.a_e0, base.g0).joint_torques
        np.testing.assert_allclose(ours, reference, rtol=RTOL, atol=TORQUE_ATOL)
        printed = ne.rnea(*args, base.w0, base.dw0, R_0B @ motion["a_B"], base.g0)  # body origin's acceleration
        worst = max(worst, relative_error(printed.joint_torques, reference))
    assert worst > WRONG


def simulate_pd(robot, printed: ne.Printed, kp, kd, q_start, q_goal, duration=2.0, step=1e-3):
    """Eq 3.65 on the fixed-base arm (pin.aba), semi-implicit Euler; returns the Lyapunov V (eq 3.66) per step."""
    model = fixed_base_arm_model(robot)
    data = model.createData()
    q, dq = np.array(q_start, dtype=float), np.zeros(2)
    lyapunov = []
    for _ in range(int(round(duration / step))):
        u = ne.pd_gravity_compensation(ARM, q, dq, q_goal, kp, kd, printed=printed)
        ddq = pin.aba(model, data, q, dq, u)
        dq = dq + step * ddq
        q = q + step * dq
        error = q_goal - q
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        lyapunov.append(0.5 * dq @ M @ dq + 0.5 * error @ kp @ error)
        if not np.isfinite(lyapunov[-1]) or lyapunov[-1] > 1e6 * lyapunov[0]:
            break
    return np.array(lyapunov), q


def test_erratum_eq_3_65_kd_sign_simulated(robot):
    """u = Kp e + Kd dq + g (printed) blows the arm up; u = Kp e - Kd dq + g settles at q_d.

    Gains Kp = diag(1, 0.5) N m/rad, Kd = diag(0.06, 0.02) N m s/rad: poles near
    -8 and -30 1/s, which a 1 ms step resolves (Table 4.1's Kd/M ~ 6e4 1/s needs the
    thesis's 1e-5 s step; see the linearised test).  q_d = (40, 30) deg as in section 4.1.
    The gravity compensation is ours (Newton-Euler), the plant Pinocchio's.
    """
    kp, kd = np.diag([1.0, 0.5]), np.diag([0.06, 0.02])
    q_goal = np.radians([40.0, 30.0])
    V, q_end = simulate_pd(robot, ne.CORRECTED, kp, kd, [0.0, 0.0], q_goal)
    assert V[-1] < 1e-10 * V[0]
    np.testing.assert_allclose(q_end, q_goal, rtol=0.0, atol=1e-5)
    V_printed, _ = simulate_pd(robot, ne.Printed(eq_3_65_plus_kd=True), kp, kd, [0.0, 0.0], q_goal)
    assert V_printed[-1] > 1e3 * V_printed[0]


def test_erratum_eq_3_65_kd_sign_linearised_with_table_4_1_gains(rng):
    """With Table 4.1's Kp = 100, Kd = 20: the closed loop M e'' = -Kp e -/+ Kd e' has
    eigenvalues with positive real part for +Kd (printed) and all negative for -Kd.

    (Gravity is compensated exactly and C dq is second order, so this is the linearisation at q_d.)
    """
    kp, kd = 100.0 * np.eye(2), 20.0 * np.eye(2)
    for _ in range(N_SAMPLES):
        M_inv = np.linalg.inv(ne.mass_matrix(ARM, rng.uniform(-1.5, 1.5, size=2)))
        for sign, stable in ((-1.0, True), (+1.0, False)):
            A = np.block([[np.zeros((2, 2)), np.eye(2)], [-M_inv @ kp, sign * M_inv @ kd]])
            largest_real_part = np.max(np.linalg.eigvals(A).real)
            assert (largest_real_part < -1.0) if stable else (largest_real_part > 1.0)


OSMIUM_DENSITY = 22_590.0  # kg/m^3, the densest element


def smallest_inertia_trace(mass: float, max_density: float = OSMIUM_DENSITY) -> float:
    """The least trace(J) (kg m^2) of any body of this mass and density <= max_density.

    trace J = 2 integral |r|^2 dm about the CoM, least for the mass packed in a ball of
    the highest density: a ball of radius R has integral |r|^2 dm = 3/5 m R^2.
    """
    radius = (3 * mass / (4 * math.pi * max_density)) ** (1 / 3)
    return 2 * 0.6 * mass * radius**2


def test_erratum_table_4_1_body_inertia_is_physically_impossible(robot):
    """J = diag(2.8e-7, 5.3e-7, 2.9e-7) kg m^2 for 2.5 kg: radii of gyration ~0.3-0.5 mm.

    Even 2.5 kg of osmium packed in a ball (3 cm radius) has trace J >= 2.7e-3 kg m^2,
    2000 times the printed trace; the URDF's diag(0.028, 0.053, 0.029) passes.
    """
    mass = 2.5
    printed = np.array([2.8e-7, 5.3e-7, 2.9e-7])
    radii_of_gyration = np.sqrt(printed / mass)
    assert np.all((radii_of_gyration > 3e-4) & (radii_of_gyration < 5e-4))
    assert printed.sum() < smallest_inertia_trace(mass) / 1000
    assert robot.base_mass == mass
    ours = np.diag(robot.base_inertia_B)
    np.testing.assert_allclose(ours, [0.028, 0.053, 0.029], rtol=1e-15, atol=0.0)
    assert ours.sum() > smallest_inertia_trace(mass)
    for i in range(3):  # the triangle inequalities every real inertia satisfies
        assert ours[i] <= ours[(i + 1) % 3] + ours[(i + 2) % 3]


def test_eq_2_3_is_the_zyx_euler_rotation(rng):
    """Not an error: eq 2.3 is Rz(psi) Ry(theta) Rx(phi), the usual ZYX (roll-pitch-yaw) rotation."""
    for _ in range(N_SAMPLES):
        phi, theta, psi = rng.uniform(-math.pi, math.pi, size=3)
        c, s = math.cos, math.sin
        printed = np.array(
            [
                [c(theta) * c(psi), s(phi) * s(theta) * c(psi) - c(phi) * s(psi), c(phi) * s(theta) * c(psi) + s(phi) * s(psi)],
                [c(theta) * s(psi), s(phi) * s(theta) * s(psi) + c(phi) * c(psi), c(phi) * s(theta) * s(psi) - s(phi) * c(psi)],
                [-s(theta), s(phi) * c(theta), c(phi) * c(theta)],
            ]
        )
        np.testing.assert_allclose(printed, pin.rpy.rpyToMatrix(phi, theta, psi), rtol=0.0, atol=1e-14)
