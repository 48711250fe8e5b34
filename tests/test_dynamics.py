"""Dynamics queries: the arm's reaction wrench and the thesis's disturbance terms.

Every check is run on the shipped vehicle and on example-robot-data's borinot.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import dynamics, frames

RTOL = 1e-10  # relative agreement of two formulations in double precision
ATOL = 1e-10


@pytest.fixture(params=["robot", "borinot"])
def any_robot(request):
    return request.getfixturevalue(request.param)


def test_base_newton_euler_balance_closes(any_robot, rng, random_state):
    """Rotor wrench (rnea's base entries) = the body's own inertia terms - the arm's reaction."""
    for _ in range(10):
        q, v, a = random_state(any_robot, rng)
        tau = any_robot.inverse_dynamics(q, v, a)
        f_arm_B, tau_arm_B = any_robot.arm_reaction(q, v, a)
        f_body_B, tau_body_B = dynamics.base_inertia_terms(any_robot, q, v, a)
        np.testing.assert_allclose(tau[:3], f_body_B - f_arm_B, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(tau[3:6], tau_body_B - tau_arm_B, rtol=RTOL, atol=ATOL)


def test_arm_only_model_needs_the_opposite_wrench(any_robot, rng, random_state):
    """With the body's inertia zeroed, the base wrench rnea asks for is minus the arm's reaction."""
    arm_only = any_robot.model.copy()
    arm_only.inertias[1] = pin.Inertia.Zero()
    data = arm_only.createData()
    for _ in range(10):
        q, v, a = random_state(any_robot, rng)
        wrench_to_move_arm = pin.rnea(arm_only, data, q, v, a)[:6]
        f_arm_B, tau_arm_B = any_robot.arm_reaction(q, v, a)
        np.testing.assert_allclose(wrench_to_move_arm, -np.concatenate([f_arm_B, tau_arm_B]), rtol=RTOL, atol=ATOL)


def test_zero_motion_gives_the_arms_weight_and_its_moment(any_robot, rng):
    zero = np.zeros(any_robot.nv)
    for _ in range(5):
        q = any_robot.random_configuration(rng)
        f_arm_B, tau_arm_B = any_robot.arm_reaction(q, zero, zero)
        R_WB = any_robot.R_WB(q)
        weight_B = R_WB.T @ (any_robot.arm_mass * frames.G_W)
        np.testing.assert_allclose(f_arm_B, weight_B, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(tau_arm_B, np.cross(_arm_com_B(any_robot, q), weight_B), rtol=1e-10, atol=1e-12)


def _arm_com_B(robot, q) -> np.ndarray:
    """Centre of mass of the arm alone, in B, from the world CoM of the whole system."""
    com_W = robot.center_of_mass(q)
    p_WB, R_WB = robot.p_WB(q), robot.R_WB(q)
    com_B = R_WB.T @ (com_W - p_WB)
    base_part = robot.base_mass * robot.base_com_B
    return (robot.total_mass * com_B - base_part) / robot.arm_mass


def test_arm_reaction_of_the_vehicle_is_that_of_its_two_links(robot):
    """Hand check at hover: arm straight forward (q1 = 90 deg), moment = sum of m g x_i."""
    q = robot.configuration(q_arm=[np.pi / 2, 0.0])
    zero = np.zeros(robot.nv)
    f_arm_B, tau_arm_B = robot.arm_reaction(q, zero, zero)
    np.testing.assert_allclose(f_arm_B, [0, 0, -0.2 * frames.GRAVITY], rtol=0, atol=1e-12)
    # link CoMs at x = -0.03 + 0.0625 and -0.03 + 0.125 + 0.05; weight -z: torque_y = +m g x
    expected_tau_y = 0.1 * frames.GRAVITY * ((-0.03 + 0.0625) + (-0.03 + 0.175))
    np.testing.assert_allclose(tau_arm_B, [0, expected_tau_y, 0], rtol=0, atol=1e-12)


def test_disturbance_terms_close_the_thesis_equations(robot, rng, random_state):
    """Eqs 3.2 and 3.4 (ENU) hold exactly for the simulated body with F_a and T from the arm."""
    m_B, J_B = dynamics.body_mass_and_inertia(robot)
    for _ in range(10):
        q, v, _ = random_state(robot, rng)
        thrust, torque_B = 30.0 * rng.random(), rng.normal(size=3)
        tau = np.concatenate([[0.0, 0.0, thrust], torque_B, rng.normal(size=robot.n_arm)])
        a = robot.forward_dynamics(q, v, tau)
        F_a_W, T_B = robot.disturbance_terms(q, v, a)
        R_WB, v_B, w_B = robot.R_WB(q), v[:3], v[3:6]
        dv_W = R_WB @ (a[:3] + np.cross(w_B, v_B))  # classical acceleration of the base origin
        np.testing.assert_allclose(dv_W, frames.G_W + thrust / m_B * R_WB @ frames.E3 + F_a_W, rtol=1e-10, atol=1e-10)
        dw_B = np.linalg.solve(J_B, torque_B - np.cross(w_B, J_B @ w_B)) + T_B
        np.testing.assert_allclose(a[3:6], dw_B, rtol=1e-10, atol=1e-10)


def test_forward_and_inverse_dynamics_agree_with_external_wrench(any_robot, rng, random_state):
    for _ in range(5):
        q, v, _ = random_state(any_robot, rng)
        tau = rng.normal(size=any_robot.nv)
        f_ext = any_robot.base_wrench(f_B=rng.normal(size=3), tau_B=rng.normal(size=3))
        a = any_robot.forward_dynamics(q, v, tau, f_ext)
        np.testing.assert_allclose(any_robot.inverse_dynamics(q, v, a, f_ext), tau, rtol=1e-9, atol=1e-9)


def test_mass_matrix_gravity_and_bias_are_consistent(any_robot, rng, random_state):
    for _ in range(5):
        q, v, a = random_state(any_robot, rng)
        M = any_robot.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=0)
        assert np.linalg.eigvalsh(M)[0] > 0.0
        np.testing.assert_allclose(M @ a + any_robot.bias(q, v), any_robot.inverse_dynamics(q, v, a), rtol=1e-10, atol=1e-10)
        zero = np.zeros(any_robot.nv)
        np.testing.assert_allclose(any_robot.gravity(q), any_robot.inverse_dynamics(q, zero, zero), rtol=1e-12, atol=1e-12)


def test_arm_lagrangian_reproduces_rnea_on_a_moving_base(any_robot, rng, random_state):
    for _ in range(10):
        q, v, a = random_state(any_robot, rng)
        arm = any_robot.v_arm_slice
        terms = any_robot.arm_lagrangian(any_robot.q_arm(q), v[arm], any_robot.R_WB(q), v[:6], a[:6])
        np.testing.assert_allclose(terms.torque(v[arm], a[arm]), any_robot.inverse_dynamics(q, v, a)[arm], rtol=1e-10, atol=1e-10)
        M = any_robot.mass_matrix(q)
        np.testing.assert_allclose(terms.M, M[arm, arm], rtol=1e-12, atol=1e-15)


def test_arm_lagrangian_on_a_fixed_level_base(any_robot, rng):
    q_arm = any_robot.q_arm(any_robot.random_configuration(rng))
    dq = rng.normal(size=any_robot.n_arm)
    terms = any_robot.arm_lagrangian(q_arm, dq)
    np.testing.assert_allclose(terms.base, np.zeros(any_robot.n_arm), rtol=0, atol=1e-12)
    # dM/dt - 2C is skew-symmetric; dM/dt by central differences along dq.
    step = 1e-6
    M_plus = any_robot.arm_lagrangian(q_arm + step * dq, dq).M
    M_minus = any_robot.arm_lagrangian(q_arm - step * dq, dq).M
    dM = (M_plus - M_minus) / (2 * step)
    N = dM - 2 * terms.C
    np.testing.assert_allclose(N + N.T, np.zeros_like(N), rtol=0, atol=1e-8)


def test_ee_jacobian_matches_finite_differences_on_the_manifold(any_robot, rng):
    step = 1e-6
    for _ in range(5):
        q = any_robot.random_configuration(rng)
        v = rng.normal(size=any_robot.nv)
        J = any_robot.ee_jacobian(q)
        plus = any_robot.ee_placement(pin.integrate(any_robot.model, q, step * v))
        minus = any_robot.ee_placement(pin.integrate(any_robot.model, q, -step * v))
        linear = (plus.translation - minus.translation) / (2 * step)
        angular = pin.log3(plus.rotation @ minus.rotation.T) / (2 * step)
        np.testing.assert_allclose(J @ v, np.concatenate([linear, angular]), rtol=1e-6, atol=1e-7)


def test_linear_momentum_is_mass_times_com_velocity(any_robot, rng, random_state):
    step = 1e-6
    q, v, _ = random_state(any_robot, rng)
    linear, _ = any_robot.centroidal_momentum(q, v)
    com_plus = any_robot.center_of_mass(pin.integrate(any_robot.model, q, step * v))
    com_minus = any_robot.center_of_mass(pin.integrate(any_robot.model, q, -step * v))
    com_velocity = (com_plus - com_minus) / (2 * step)
    np.testing.assert_allclose(linear, any_robot.total_mass * com_velocity, rtol=1e-7, atol=1e-8)


def test_unnormalised_quaternions_are_normalised_before_dynamics(robot, rng, random_state):
    q, v, _ = random_state(robot, rng)
    tau = rng.normal(size=robot.nv)
    scaled = q.copy()
    scaled[frames.QUAT_WB] *= 3.0
    np.testing.assert_allclose(robot.forward_dynamics(scaled, v, tau), robot.forward_dynamics(q, v, tau), rtol=1e-12, atol=1e-12)


def test_robot_without_arm_has_no_end_effector():
    import aerialmanip

    iris = aerialmanip.load("iris")
    with pytest.raises(aerialmanip.ModelError, match="has no arm"):
        iris.ee_placement(iris.neutral())
    f_arm_B, tau_arm_B = iris.arm_reaction(iris.neutral(), np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(np.concatenate([f_arm_B, tau_arm_B]), np.zeros(6), rtol=0, atol=0)


def test_arm_lagrangian_g_and_C_are_each_what_the_energies_say(any_robot, rng):
    """g and C checked on their own, not as the remainder of RNEA: g = dU/dq_arm from
    Pinocchio's potential energy, and C dq = dM/dt dq - 1/2 d(dq^T M dq)/dq (Lagrange's
    equations with the base at rest), both by central differences."""
    model, data, arm = any_robot.model, any_robot.model.createData(), any_robot.v_arm_slice
    step = 1e-6
    for _ in range(5):
        q = any_robot.random_configuration(rng)
        R_WB, q_arm = any_robot.R_WB(q), any_robot.q_arm(q)
        dq = rng.normal(size=any_robot.n_arm)
        terms = any_robot.arm_lagrangian(q_arm, dq, R_WB)

        def at(joints):
            return any_robot.configuration(R_WB=R_WB, q_arm=joints)

        def kinetic(joints):
            return 0.5 * dq @ any_robot.mass_matrix(at(joints))[arm, arm] @ dq

        g_fd, grad_T = np.zeros(any_robot.n_arm), np.zeros(any_robot.n_arm)
        for i in range(any_robot.n_arm):
            e = np.zeros(any_robot.n_arm)
            e[i] = step
            g_fd[i] = (pin.computePotentialEnergy(model, data, at(q_arm + e))
                       - pin.computePotentialEnergy(model, data, at(q_arm - e))) / (2 * step)
            grad_T[i] = (kinetic(q_arm + e) - kinetic(q_arm - e)) / (2 * step)
        dM = (any_robot.mass_matrix(at(q_arm + step * dq))[arm, arm] - any_robot.mass_matrix(at(q_arm - step * dq))[arm, arm]) / (2 * step)
        np.testing.assert_allclose(terms.g, g_fd, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(terms.C @ dq, dM @ dq - grad_T, rtol=1e-6, atol=1e-7)
