"""Controllers: thrust (eq 3.5), angular velocity (eq 3.6), arm PD (eq 3.65, correct sign)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import aerialmanip
from aerialmanip.control import (
    AngularVelocityController,
    AngularVelocityGains,
    JointPDController,
    JointPDGains,
    PositionGains,
    ThrustController,
)
from aerialmanip.errors import ConfigError
from aerialmanip.frames import GRAVITY

M_B = 2.5
J_B = np.diag([0.028, 0.053, 0.029])
LEVEL = np.eye(3)


@pytest.fixture(scope="module")
def robot():
    return aerialmanip.load()


@pytest.fixture(scope="module")
def fixed_arm(robot):
    """The arm alone on a fixed, level base (no free flyer)."""
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    return model, model.createData()


# -- thrust controller ---------------------------------------------------------------------
def test_hover_with_zero_errors_needs_exactly_m_B_g():
    controller = ThrustController(M_B)
    p = np.array([1.0, 2.0, 3.0])
    f, F_des_W = controller.update(p, np.zeros(3), LEVEL, p)
    assert f == pytest.approx(M_B * GRAVITY, rel=1e-15)
    np.testing.assert_allclose(F_des_W, [0.0, 0.0, M_B * GRAVITY], rtol=1e-15)


def test_the_estimated_force_is_compensated_as_m_B_g_minus_F_hat_z():
    controller = ThrustController(M_B)
    p = np.array([0.0, 0.0, 3.0])
    F_hat = np.array([0.0, 0.0, -0.785])  # the arm's weight per unit body mass, m/s^2
    f, _ = controller.update(p, np.zeros(3), LEVEL, p, F_hat_W=F_hat)
    assert f == pytest.approx(M_B * (GRAVITY - F_hat[2]), rel=1e-14)
    # eq 3.5 takes the norm, so horizontal estimates add to the magnitude; projection does not
    F_hat = np.array([0.3, -0.4, -0.785])
    f_norm, _ = controller.update(p, np.zeros(3), LEVEL, p, F_hat_W=F_hat)
    assert f_norm == pytest.approx(M_B * math.sqrt(0.25 + (GRAVITY + 0.785) ** 2), rel=1e-14)
    f_projection, _ = ThrustController(M_B, thrust_mode="projection").update(p, np.zeros(3), LEVEL, p, F_hat_W=F_hat)
    assert f_projection == pytest.approx(M_B * (GRAVITY + 0.785), rel=1e-14)


def test_enu_signs_and_the_default_z_only_mask():
    controller = ThrustController(M_B, PositionGains.table_4_1())
    target = np.array([0.0, 0.0, 3.0])
    below, _ = controller.update(np.array([0.0, 0.0, 2.9]), np.zeros(3), LEVEL, target)
    assert below == pytest.approx(M_B * (GRAVITY + 100.0 * 0.1))  # too low: more thrust
    rising, _ = controller.update(target, np.array([0.0, 0.0, 0.2]), LEVEL, target)
    assert rising == pytest.approx(M_B * (GRAVITY - 5.0 * 0.2))  # going up: less thrust
    # x, y errors and references are ignored by default (the thesis's §4.1 controls z only)
    f, F_des = controller.update(np.array([5.0, -3.0, 3.0]), np.array([1.0, 1.0, 0.0]), LEVEL, target,
                                 a_ref_W=np.array([2.0, 2.0, 0.0]))
    assert f == pytest.approx(M_B * GRAVITY) and F_des[0] == 0.0 and F_des[1] == 0.0
    full = ThrustController(M_B, PositionGains.table_4_1(), axes="xyz")
    _, F_des = full.update(np.array([0.1, 0.0, 3.0]), np.zeros(3), LEVEL, target)
    assert F_des[0] == pytest.approx(-M_B * 100.0 * 0.1)


def test_thrust_is_never_negative_and_zero_when_the_command_points_down():
    controller = ThrustController(M_B)
    f, F_des = controller.update(np.array([0.0, 0.0, 5.0]), np.zeros(3), LEVEL, np.zeros(3))
    assert F_des[2] < 0.0 and f == 0.0  # 5 m too high: faster than free fall wanted; rotors cannot pull
    upside_down = np.diag([1.0, -1.0, -1.0])
    f, _ = controller.update(np.zeros(3), np.zeros(3), upside_down, np.zeros(3))
    assert f == 0.0
    rng = np.random.default_rng(3)
    for _ in range(200):
        R = pin.exp3(rng.normal(size=3))
        f, _ = ThrustController(M_B, axes="xyz", thrust_mode="projection").update(
            rng.normal(size=3), rng.normal(size=3), R, rng.normal(size=3), F_hat_W=rng.normal(size=3))
        assert f >= 0.0


def _z_step_response(gains, step=0.1, t_end=3.0, dt=1e-3):
    controller = ThrustController(M_B, gains)
    p, v = np.zeros(3), np.zeros(3)
    target = np.array([0.0, 0.0, step])
    heights = []
    for _ in range(int(t_end / dt)):
        f, _ = controller.update(p, v, LEVEL, target)
        v = v + dt * np.array([0.0, 0.0, f / M_B - GRAVITY])
        p = p + dt * v
        heights.append(p[2])
    return np.array(heights)


def test_default_position_gains_are_well_damped_and_table_4_1_overshoots():
    ours = _z_step_response(PositionGains.default())
    thesis = _z_step_response(PositionGains.table_4_1())
    # zeta = 1 (ours) vs 0.25 (Table 4.1: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 44 %)
    assert ours.max() < 0.1 * 1.01
    assert (thesis.max() - 0.1) / 0.1 == pytest.approx(0.44, abs=0.03)
    assert abs(ours[-1] - 0.1) < 1e-4  # both 10 rad/s; ours settles (2 %) in ~0.6 s
    assert np.all(np.abs(ours[1000:] - 0.1) < 0.002)


# -- angular velocity controller -------------------------------------------------------------
def _free_body(mass=M_B, J=J_B):
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "body")
    model.appendBodyToJoint(joint, pin.Inertia(mass, np.zeros(3), np.asarray(J)), pin.SE3.Identity())
    model.gravity = pin.Motion.Zero()
    return model, model.createData()


def _spin_up(controller, w_ref, T, T_hat, t_end, dt=1e-4, J=J_B):
    model, data = _free_body(J=J)
    q, v = pin.neutral(model), np.zeros(6)
    tau_arm = np.asarray(J) @ T  # T = J^-1 tau_arm
    history = []
    for _ in range(int(round(t_end / dt))):
        w = v[3:]
        tau_B = controller.update(w, w_ref, T_hat_B=T_hat)
        a = pin.aba(model, data, q, v, np.concatenate([np.zeros(3), tau_B + tau_arm]))
        v = v + dt * a
        q = pin.integrate(model, q, v * dt)
        history.append(v[3:].copy())
    return np.array(history)


def test_angular_velocity_loop_converges_at_rate_K1_on_a_rigid_body():
    controller = AngularVelocityController(J_B)  # K1 = 30 1/s
    w_ref = np.array([2.0, -1.0, 3.0])  # large: the gyroscopic term matters
    T = np.array([0.5, 5.0, -1.0])
    w = _spin_up(controller, w_ref, T, T_hat=T, t_end=0.2)
    # error e^{-K1 t}: 0.25 % of the initial error at t = 0.2 s (first-order Euler at dt = 1e-4)
    error = np.linalg.norm(w[-1] - w_ref) / np.linalg.norm(w_ref)
    assert error < math.exp(-30 * 0.2) * 1.1
    at_0_1_s = np.linalg.norm(w[int(0.1 / 1e-4) - 1] - w_ref) / np.linalg.norm(w_ref)
    assert at_0_1_s == pytest.approx(math.exp(-3.0), rel=0.05)


def test_unestimated_torque_leaves_the_offset_T_over_K1():
    controller = AngularVelocityController(J_B, AngularVelocityGains(K1=30.0))
    T = np.array([0.0, 3.0, 0.0])
    w = _spin_up(controller, np.zeros(3), T, T_hat=None, t_end=0.4)
    np.testing.assert_allclose(w[-1], T / 30.0, atol=1e-4)


def test_angular_velocity_controller_with_a_full_inertia_and_w_hat_fallback():
    J = np.array([[0.028, 0.002, -0.001], [0.002, 0.053, 0.003], [-0.001, 0.003, 0.029]])
    controller = AngularVelocityController(J, AngularVelocityGains(K1=(20.0, 30.0, 40.0)))
    w_ref = np.array([1.0, 0.5, -2.0])
    w = _spin_up(controller, w_ref, np.zeros(3), T_hat=None, t_end=0.3, J=J)
    np.testing.assert_allclose(w[-1], w_ref, atol=3e-3 * np.linalg.norm(w_ref))
    w_now = np.array([0.3, 0.2, 0.1])
    np.testing.assert_array_equal(controller.update(w_now, w_ref), controller.update(w_now, w_ref, w_hat_B=w_now))
    # eq 3.6 term by term
    tau = controller.update(w_now, w_ref, dw_ref_B=[0.1, 0.0, 0.2], T_hat_B=[1.0, 2.0, 3.0], w_hat_B=[0.0, 0.1, 0.2])
    K1 = np.array([20.0, 30.0, 40.0])
    feedback = -K1 * (np.array([0.0, 0.1, 0.2]) - w_ref) + [0.1, 0.0, 0.2] - np.array([1.0, 2.0, 3.0])
    expected = J @ feedback + np.cross(w_now, J @ w_now)
    np.testing.assert_allclose(tau, expected, rtol=1e-13, atol=1e-15)


# -- joint PD ----------------------------------------------------------------------------------
def _arm_run(robot, fixed_arm, controller, q_ref, t_end=2.0, dt=1e-3, printed_sign=False):
    model, data = fixed_arm
    q_arm, dq = np.zeros(robot.n_arm), np.zeros(robot.n_arm)
    for _ in range(int(round(t_end / dt))):
        q_full = robot.configuration(q_arm=q_arm)
        if printed_sign:  # eq 3.65 as printed: u = Kp e_q + Kd dq + g(q)
            u = controller.Kp * (q_ref - q_arm) + controller.Kd * dq + controller.gravity(q_full)
        else:
            u = controller.update(q_full, dq, q_ref)
        dq = dq + dt * pin.aba(model, data, q_arm, dq, u)
        q_arm = q_arm + dt * dq
        if not np.all(np.abs(q_arm) < 100.0):
            break
    return q_arm, dq


def test_joint_pd_holds_the_arm_against_gravity_at_the_target(robot, fixed_arm):
    controller = JointPDController(robot)
    q_ref = np.deg2rad([40.0, 30.0])
    q_arm, dq = _arm_run(robot, fixed_arm, controller, q_ref, t_end=2.0)
    # slowest closed-loop pole ~7.8 1/s at home: the error is ~1e-6 of the step after 2 s
    np.testing.assert_allclose(q_arm, q_ref, atol=1e-3)
    np.testing.assert_allclose(dq, 0.0, atol=1e-3)
    # at the target and at rest the command is exactly the gravity torque
    q_full = robot.configuration(q_arm=q_ref)
    np.testing.assert_allclose(controller.update(q_full, np.zeros(2), q_ref), controller.gravity(q_full), atol=1e-15)
    assert np.all(np.abs(controller.gravity(q_full)) > 0.03)  # there is gravity to hold


def test_printed_sign_of_eq_3_65_is_unstable(robot, fixed_arm):
    controller = JointPDController(robot)
    q_ref = np.deg2rad([40.0, 30.0])
    q_arm, _ = _arm_run(robot, fixed_arm, controller, q_ref, t_end=1.0, printed_sign=True)
    assert not np.all(np.abs(q_arm - q_ref) < 0.5)  # diverged (|q| > 100 rad, or far off)


def test_gravity_compensation_follows_the_base_orientation(robot):
    """g(q) on the moving base: the arm's gravity with gravity expressed in the tilted base frame."""
    controller = JointPDController(robot)
    R_WB = pin.exp3(np.array([0.2, -0.6, 0.3]))
    q_arm = np.deg2rad([20.0, -45.0])
    q_full = robot.configuration(R_WB=R_WB, q_arm=q_arm)
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    model.gravity = pin.Motion(R_WB.T @ np.array([0.0, 0.0, -GRAVITY]), np.zeros(3))
    expected = pin.computeGeneralizedGravity(model, model.createData(), q_arm)
    np.testing.assert_allclose(controller.gravity(q_full), expected, atol=1e-12)
    level = controller.gravity(robot.configuration(q_arm=q_arm))
    assert np.abs(level - expected).max() > 0.01


def test_table_4_1_arm_gains_need_a_tiny_step(robot, fixed_arm):
    """Kd = 20 on a ~3e-4 kg m^2 link: a pole near 2.5e5 1/s, unstable for Euler at dt = 1e-4."""
    controller = JointPDController(robot, JointPDGains.table_4_1())
    q_arm, _ = _arm_run(robot, fixed_arm, controller, np.deg2rad([40.0, 30.0]), t_end=0.02, dt=1e-4)
    assert not np.all(np.abs(q_arm) < 100.0)
    demand = controller.update(robot.configuration(), np.zeros(2), np.deg2rad([40.0, 30.0]))
    assert demand[0] > 40 * robot.arm_effort_limit[0]  # ~70 N m asked from a 1.5 N m servo


def test_default_arm_gains_hold_a_payload(robot):
    """Defaults = for_payload: 100 g at the stretched-out tip sags 2 deg; each joint critically damped."""
    derived = JointPDGains.for_payload(robot)
    np.testing.assert_allclose(derived.Kp, JointPDGains.default().Kp, rtol=0.01)
    np.testing.assert_allclose(derived.Kd, JointPDGains.default().Kd, rtol=0.01)
    np.testing.assert_allclose(JointPDController(robot).Kp, derived.Kp)
    lever_arms = np.array([0.225, 0.10])  # m: shoulder and elbow to the tip, arm straight
    np.testing.assert_allclose(np.array(derived.Kp) * np.radians(2.0), 0.1 * 9.81 * lever_arms, rtol=1e-9)
    M = robot.mass_matrix(robot.neutral())[6:, 6:]
    np.testing.assert_allclose(np.array(derived.Kd), 2.0 * np.sqrt(np.array(derived.Kp) * np.diag(M)), rtol=1e-12)
    gentle = JointPDGains.from_inertia(robot)
    assert gentle.Kp[1] / M[1, 1] == pytest.approx(15.0**2)
    thesis = JointPDController(robot, JointPDGains.table_4_1())
    np.testing.assert_array_equal(thesis.Kp, [100.0, 100.0])
    np.testing.assert_array_equal(thesis.Kd, [20.0, 20.0])


def test_control_gain_sets():
    assert PositionGains.table_4_1() == PositionGains(Kp=100.0, Kv=5.0)
    assert PositionGains.default().Kv == (20.0, 20.0, 20.0)
    assert AngularVelocityGains.table_4_1().K1 == (1000.0,) * 3
    assert AngularVelocityGains.default().K1 == (30.0,) * 3


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: PositionGains(Kp=0.0), "Kp"),
        (lambda: PositionGains(Kv=(1.0, float("nan"), 1.0)), "Kv"),
        (lambda: AngularVelocityGains(K1=-30.0), "K1"),
        (lambda: AngularVelocityGains(K1=np.ones((3, 3))), "K1"),
        (lambda: JointPDGains(Kp=-1.0), "Kp"),
        (lambda: JointPDGains(Kd=(0.1, float("inf"))), "Kd"),
        (lambda: ThrustController(0.0), "m_B"),
        (lambda: ThrustController(M_B, axes="w"), "axes"),
        (lambda: ThrustController(M_B, thrust_mode="magic"), "thrust_mode"),
        (lambda: AngularVelocityController(np.diag([1.0, -1.0, 1.0])), "J_B"),
    ],
)
def test_invalid_parameters_raise_one_line_config_errors(make, field):
    with pytest.raises(ConfigError) as error:
        make()
    assert field in str(error.value) and "\n" not in str(error.value)


def test_joint_gains_must_match_the_arm(robot):
    with pytest.raises(ConfigError, match="3 entries"):
        JointPDController(robot, JointPDGains(Kp=(1.0, 2.0, 3.0), Kd=0.1))
    with pytest.raises(ConfigError, match="no arm"):
        JointPDController(aerialmanip.load("iris"))
