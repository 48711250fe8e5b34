"""The SE(3) geometric tracking controller (Lee, Leok & McClamroch 2010), ENU form.

The closed-loop tests fly a single rigid free-flyer body with the shipped vehicle's
m_B and J_B (no arm, no rotors: the thrust acts along body z, the moment is applied
as commanded), integrated with aerialmanip's RK4 at dt = 1e-3 s, the controller
running every step with a zero-order hold.  Flatness (W_d, dW_d) is checked against
finite differences of a reference attitude built here with numpy, independently of
the controller's float code.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import frames
from aerialmanip.control import SE3Controller, SE3Gains, attitude_error_deg, reference_attitude
from aerialmanip.errors import ConfigError
from aerialmanip.sim.integrators import RungeKutta4
from aerialmanip.trajectories import Lissajous, Sinusoids

M_B = 2.5
J_B = np.diag([0.028, 0.053, 0.029])
G = frames.GRAVITY
DT = 1e-3


# -- a rigid body and a closed loop ---------------------------------------------------------
def _rigid_body():
    """A free-flyer with one body: mass M_B, inertia J_B about its origin (the CoM)."""
    model = pin.Model()
    model.gravity = pin.Motion(np.r_[frames.G_W, np.zeros(3)])
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(joint, pin.Inertia(M_B, np.zeros(3), J_B), pin.SE3.Identity())
    return model, model.createData()


def _fly(controller, R0, p0, duration, reference, f_ext_W=None, tau_ext_B=None, F_hat_W=None, T_hat_B=None, log=None):
    """Simulate from rest at (p0, R0); ``reference(t) -> (p_ref (5, 3), yaw_ref (5,))``.

    f_ext_W (N, W) and tau_ext_B (N m, B) are constant external loads on the body.
    ``log(t, q, v, R_WB)`` is called after each control update.  Returns (q, v).
    """
    model, data = _rigid_body()
    integrator = RungeKutta4(model, data)
    q = np.r_[p0, frames.quat_xyzw_from_rotation(R0)]
    v = np.zeros(6)
    f_ext_W = np.zeros(3) if f_ext_W is None else np.asarray(f_ext_W, dtype=float)
    tau_ext_B = np.zeros(3) if tau_ext_B is None else np.asarray(tau_ext_B, dtype=float)
    tau = np.zeros(6)
    for k in range(int(round(duration / DT))):
        t = k * DT
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        p_ref, yaw_ref = reference(t)
        f, M = controller.update(q[:3], R @ v[:3], R, v[3:6], p_ref, yaw_ref, F_hat_W, T_hat_B)
        tau[:3] = R.T @ f_ext_W
        tau[2] += f
        tau[3:] = M + tau_ext_B
        if log is not None:
            log(t, q, v, R)
        q, v, _ = integrator.step(q, v, tau, None, DT)
    return q, v


def _hover(p=(0.0, 0.0, 1.0), yaw=0.0):
    p_ref = np.zeros((5, 3))
    p_ref[0] = p
    yaw_ref = np.zeros(5)
    yaw_ref[0] = yaw
    return lambda t: (p_ref, yaw_ref)


def _settle_time(times, values, tolerance):
    """First time after which values stay below tolerance."""
    above = np.nonzero(np.asarray(values) >= tolerance)[0]
    return times[0] if above.size == 0 else times[min(above[-1] + 1, len(times) - 1)]


def _numpy_heading_frame(t_W, yaw):
    """R = [b1 b2 b3] from a thrust vector and a yaw, written plainly (np.cross)."""
    b3 = t_W / np.linalg.norm(t_W)
    b1_c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    b2 = np.cross(b3, b1_c)
    b2 /= np.linalg.norm(b2)
    return np.column_stack([np.cross(b2, b3), b2, b3])


# -- gains ----------------------------------------------------------------------------------
def test_default_gains_are_the_shipped_vehicles_3_and_20_rad_s_critically_damped(robot):
    gains = SE3Gains()
    assert gains == SE3Gains.default() == SE3Gains.for_vehicle(M_B, J_B) == SE3Gains.for_robot(robot)
    np.testing.assert_allclose(gains.k_x, [22.5] * 3, rtol=1e-14)
    np.testing.assert_allclose(gains.k_v, [15.0] * 3, rtol=1e-14)
    np.testing.assert_allclose(gains.k_R, [11.2, 21.2, 11.6], rtol=1e-14)
    np.testing.assert_allclose(gains.k_W, [1.12, 2.12, 1.16], rtol=1e-14)
    # hover-linearised loops: m s^2 + k_v s + k_x and J_ii s^2 + k_W s + k_R
    np.testing.assert_allclose(np.sqrt(np.array(gains.k_x) / M_B), 3.0, rtol=1e-14)
    np.testing.assert_allclose(np.array(gains.k_v) / (2.0 * np.sqrt(np.array(gains.k_x) * M_B)), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.sqrt(np.array(gains.k_R) / np.diag(J_B)), 20.0, rtol=1e-14)
    np.testing.assert_allclose(np.array(gains.k_W) / (2.0 * np.sqrt(np.array(gains.k_R) * np.diag(J_B))), 1.0, rtol=1e-14)


def test_for_vehicle_scales_with_mass_inertia_bandwidth_and_damping():
    gains = SE3Gains.for_vehicle(4.0, np.diag([0.1, 0.2, 0.3]), position_bandwidth=(2.0, 2.0, 4.0),
                                 attitude_bandwidth=10.0, damping=0.7)
    np.testing.assert_allclose(gains.k_x, [16.0, 16.0, 64.0], rtol=1e-14)
    np.testing.assert_allclose(gains.k_v, [11.2, 11.2, 22.4], rtol=1e-14)
    np.testing.assert_allclose(gains.k_R, [10.0, 20.0, 30.0], rtol=1e-14)
    np.testing.assert_allclose(gains.k_W, [1.4, 2.8, 4.2], rtol=1e-14)
    assert SE3Controller(4.0, np.diag([0.1, 0.2, 0.3])).gains == SE3Gains.for_vehicle(4.0, np.diag([0.1, 0.2, 0.3]))
    assert SE3Gains(k_x=3.0).k_x == (3.0, 3.0, 3.0)  # a scalar applies to the three axes


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: SE3Gains(k_x=-1.0), "SE3Gains.k_x"),
        (lambda: SE3Gains(k_v=0.0), "SE3Gains.k_v"),
        (lambda: SE3Gains(k_R=(1.0, float("nan"), 1.0)), "SE3Gains.k_R"),
        (lambda: SE3Gains(k_W=float("inf")), "SE3Gains.k_W"),
        (lambda: SE3Gains(k_R=(1.0, 2.0)), "SE3Gains.k_R"),
        (lambda: SE3Gains(k_x="stiff"), "SE3Gains.k_x"),
        (lambda: SE3Gains.for_vehicle(M_B, J_B, position_bandwidth=-3.0), "position_bandwidth"),
        (lambda: SE3Gains.for_vehicle(M_B, J_B, attitude_bandwidth=float("nan")), "attitude_bandwidth"),
        (lambda: SE3Gains.for_vehicle(M_B, J_B, damping=0.0), "damping"),
        (lambda: SE3Gains.for_vehicle(-2.5, J_B), "m_B"),
        (lambda: SE3Gains.for_vehicle(M_B, -J_B), "J_B"),
        (lambda: SE3Controller(float("nan"), J_B), "m_B"),
        (lambda: SE3Controller(M_B, np.ones((3, 2))), "J_B"),
        (lambda: SE3Controller(M_B, J_B, gains={"k_x": 1.0}), "gains"),
    ],
)
def test_bad_gains_and_parameters_are_refused_in_one_line_naming_the_field(build, field):
    with pytest.raises(ConfigError) as error:
        build()
    message = str(error.value)
    assert field in message and "\n" not in message


# -- one step -------------------------------------------------------------------------------
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.9])
def test_hover_at_zero_error_gives_exactly_m_g_and_zero_moment(yaw):
    controller = SE3Controller(M_B, J_B)
    p = np.array([1.0, -2.0, 3.0])
    R = pin.exp3(np.array([0.0, 0.0, yaw]))
    p_ref, yaw_ref = _hover(p, yaw)(0.0)
    f, M = controller.update(p, np.zeros(3), R, np.zeros(3), p_ref, yaw_ref)
    assert f == pytest.approx(M_B * G, rel=1e-15)
    np.testing.assert_allclose(M, 0.0, atol=1e-15)
    np.testing.assert_array_equal(controller.W_d, 0.0)  # hover reference: exactly zero, not just small
    np.testing.assert_array_equal(controller.dW_d, 0.0)
    np.testing.assert_allclose(controller.R_d, R, atol=1e-15)
    np.testing.assert_allclose(controller.e_R, 0.0, atol=1e-15)
    assert controller.attitude_error_deg == pytest.approx(0.0, abs=1e-12)
    assert not controller.singular


def test_one_step_matches_the_matrix_form_of_the_equations():
    """The float code against Lee et al.'s equations written with matrices (non-diagonal J)."""
    rng = np.random.default_rng(7)
    J = np.array([[0.03, 0.002, -0.001], [0.002, 0.05, 0.003], [-0.001, 0.003, 0.04]])
    gains = SE3Gains(k_x=(20.0, 25.0, 30.0), k_v=(10.0, 12.0, 14.0), k_R=(8.0, 9.0, 3.0), k_W=(0.8, 0.9, 0.3))
    controller = SE3Controller(M_B, J, gains)
    for _ in range(20):
        p, v_W, w = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        R = pin.exp3(rng.normal(size=3))
        p_ref = rng.normal(size=(5, 3))
        yaw_ref = rng.normal(size=5)
        F_hat, T_hat = rng.normal(size=3), rng.normal(size=3)
        f, M = controller.update(p, v_W, R, w, p_ref, yaw_ref, F_hat, T_hat)

        F_des = (-np.diag(gains.k_x) @ (p - p_ref[0]) - np.diag(gains.k_v) @ (v_W - p_ref[1])
                 + M_B * G * frames.E3 + M_B * p_ref[2] - M_B * F_hat)
        R_d = _numpy_heading_frame(F_des, yaw_ref[0])
        W_d, dW_d = controller.W_d, controller.dW_d  # checked against finite differences below
        e_R = 0.5 * frames.vee(R_d.T @ R - R.T @ R_d)
        e_W = w - R.T @ R_d @ W_d
        M_expected = (-np.diag(gains.k_R) @ e_R - np.diag(gains.k_W) @ e_W + np.cross(w, J @ w)
                      - J @ (frames.skew(w) @ R.T @ R_d @ W_d - R.T @ R_d @ dW_d) - J @ T_hat)
        assert f == pytest.approx(max(0.0, F_des @ R[:, 2]), rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(controller.R_d, R_d, atol=1e-12)
        np.testing.assert_allclose(controller.F_des_W, F_des, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(controller.e_R, e_R, atol=1e-12)
        np.testing.assert_allclose(controller.e_W, e_W, atol=1e-12)
        np.testing.assert_allclose(controller.w_ref_B, R.T @ R_d @ W_d, atol=1e-12)
        np.testing.assert_allclose(M, M_expected, rtol=1e-11, atol=1e-11)
        assert controller.attitude_error_deg == pytest.approx(attitude_error_deg(R, R_d), abs=1e-9)


def test_thrust_is_the_projection_on_body_z_and_never_negative():
    controller = SE3Controller(M_B, J_B)
    p_ref, yaw_ref = _hover()(0.0)
    tilted = pin.exp3(np.array([math.radians(30.0), 0.0, 0.0]))
    f, _ = controller.update(p_ref[0], np.zeros(3), tilted, np.zeros(3), p_ref, yaw_ref)
    assert f == pytest.approx(M_B * G * math.cos(math.radians(30.0)), rel=1e-14)
    upside_down = pin.exp3(np.array([math.radians(150.0), 0.0, 0.0]))
    f, M = controller.update(p_ref[0], np.zeros(3), upside_down, np.zeros(3), p_ref, yaw_ref)
    assert f == 0.0 and np.all(np.isfinite(M))


def test_yaw_and_position_references_accept_short_forms():
    controller = SE3Controller(M_B, J_B)
    p_ref = np.array([[0.1, 0.2, 1.0], [0.3, -0.1, 0.0], [1.0, 0.5, -0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    state = (np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    f5, M5 = controller.update(*state, p_ref, np.array([0.4, 0.0, 0.0, 0.0, 0.0]))
    f3, M3 = controller.update(*state, p_ref[:3], np.array([0.4, 0.0, 0.0]))
    f1, M1 = controller.update(*state, p_ref.tolist(), 0.4)
    f51, M51 = controller.update(*state, p_ref, np.array([[0.4], [0.0], [0.0], [0.0], [0.0]]))  # Profile's (5, 1)
    assert f5 == f3 == f1 == f51
    np.testing.assert_array_equal(M5, M51)
    np.testing.assert_array_equal(M5, M3)
    np.testing.assert_array_equal(M5, M1)


def test_singular_heading_falls_back_to_nose_down_and_stays_finite():
    """b3_d along b1_c (thrust horizontal, towards the heading): R_d is still a rotation."""
    controller = SE3Controller(M_B, J_B)
    p_ref, yaw_ref = _hover()(0.0)
    along = np.array([-4.0, 0.0, G])  # F_hat cancels gravity and pushes back: F_des = (4 m, 0, 0)
    f, M = controller.update(p_ref[0], np.zeros(3), np.eye(3), np.zeros(3), p_ref, yaw_ref, F_hat_W=along)
    R_d = controller.R_d
    assert controller.singular
    np.testing.assert_allclose(R_d.T @ R_d, np.eye(3), atol=1e-15)
    assert np.linalg.det(R_d) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(R_d[:, 2], [1.0, 0.0, 0.0], atol=1e-15)  # thrust where asked
    np.testing.assert_allclose(R_d[:, 0], [0.0, 0.0, -1.0], atol=1e-15)  # nose down
    np.testing.assert_array_equal(controller.W_d, 0.0)
    assert np.all(np.isfinite(M)) and f == 0.0
    # the fallback is the limit of the regular construction when approaching from level flight
    controller.update(p_ref[0], np.zeros(3), np.eye(3), np.zeros(3), p_ref, yaw_ref, F_hat_W=along - [0, 0, 0.01])
    assert not controller.singular
    assert attitude_error_deg(controller.R_d, R_d) < 0.2


def test_attitude_error_angle():
    axis = np.array([1.0, -2.0, 0.5]) / math.sqrt(5.25)
    R_d = pin.exp3(np.array([0.3, 0.2, -1.0]))
    for degrees in (1e-7, 1.0, 90.0, 150.0, 179.999):
        R = R_d @ pin.exp3(math.radians(degrees) * axis)
        assert attitude_error_deg(R, R_d) == pytest.approx(degrees, rel=1e-9)
    assert attitude_error_deg(R_d, R_d) == 0.0


# -- closed loop ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "axis, degrees, p0",
    [
        ((1.0, 0.0, 0.0), 150.0, (0.0, 0.0, 1.0)),
        ((1.0, -2.0, 0.0), 150.0, (0.0, 0.0, 1.0)),
        ((0.0, 1.0, 0.0), 175.0, (0.0, 0.0, 1.0)),
        ((1.0, 1.0, 0.0), 150.0, (2.0, -1.5, 0.0)),  # position error too
    ],
)
def test_large_attitude_errors_converge(axis, degrees, p0):
    """Almost-global attraction: from 150-175 deg off about a horizontal axis, hovering at (0, 0, 1).

    Measured (all four cases): below 5 deg after 0.92-1.40 s, below 1 deg after
    1.44-1.81 s; at 5 s |e_R| <= 1.2e-5, |e_W| <= 1.2e-4 rad/s, |e_x| <= 1.5e-4 m.
    """
    controller = SE3Controller(M_B, J_B)
    axis = np.array(axis) / np.linalg.norm(axis)
    times, angles = [], []

    def log(t, q, v, R):
        times.append(t)
        angles.append(controller.attitude_error_deg)

    R0 = pin.exp3(math.radians(degrees) * axis)
    _fly(controller, R0, p0, 5.0, _hover(), log=log)
    assert attitude_error_deg(R0, np.eye(3)) == pytest.approx(degrees, abs=1e-9)
    assert angles[0] > 145.0  # from R_d (tilted towards the target when there is a position error)
    assert _settle_time(times, angles, 5.0) < 2.0
    assert _settle_time(times, angles, 1.0) < 2.5
    assert np.linalg.norm(controller.e_R) < 5e-5
    assert np.linalg.norm(controller.e_W) < 5e-4
    assert np.linalg.norm(controller.e_x) < 5e-4


def test_a_position_error_of_metres_converges_without_overshoot():
    """From 3.9 m away (3, -2, -1.5): measured |e_x| = 3.6e-7 m at 8 s, never above the initial 3.91 m."""
    controller = SE3Controller(M_B, J_B)
    start = np.array([3.0, -2.0, -0.5])
    errors, tilts = [], []

    def log(t, q, v, R):
        errors.append(controller.e_x)
        tilts.append(math.degrees(math.acos(R[2, 2])))

    _fly(controller, np.eye(3), start, 8.0, _hover(), log=log)
    errors = np.array(errors)
    e0 = errors[0]
    assert np.linalg.norm(e0) == pytest.approx(math.sqrt(3.0**2 + 2.0**2 + 1.5**2), rel=1e-12)
    assert np.linalg.norm(errors[-1]) < 1e-5
    assert np.max(np.linalg.norm(errors, axis=1)) <= np.linalg.norm(e0) + 1e-9
    assert np.min(errors @ e0) / (e0 @ e0) > -0.01  # critically damped: no swing through the target
    assert max(tilts) < 80.0  # the thrust keeps a vertical component throughout


@pytest.fixture(scope="module")
def figure_eight_flight():
    """A 5 x 3 m figure-eight in 4 s with a swinging yaw, from 0.5 m off and tilted."""
    eight = Lissajous(center=(0.0, 0.0, 1.5), half_length=2.5, half_width=1.5, period=4.0, ramp=2.0)
    yaw = Sinusoids(amplitude=(0.6,), frequency=(0.2,), phase=(0.0,), offset=(0.2,))

    def reference(t):
        return eight.derivatives(t), yaw.derivatives(t)[:, 0]

    controller = SE3Controller(M_B, J_B)
    log = {key: [] for key in ("t", "e_x", "W_d", "dW_d", "w_ref_B", "w_B", "R", "R_ref", "singular")}

    def record(t, q, v, R):
        for key, value in (("t", t), ("e_x", controller.e_x), ("W_d", controller.W_d), ("dW_d", controller.dW_d),
                           ("w_ref_B", controller.w_ref_B), ("w_B", v[3:6].copy()), ("R", R.copy()),
                           ("R_ref", controller.R_ref), ("singular", controller.singular)):
            log[key].append(value)

    R0 = pin.exp3(np.array([0.2, 0.1, 0.3]))
    _fly(controller, R0, (0.4, -0.3, 1.2), 12.0, reference, log=record)

    def R_ref(t):
        p_ref, yaw_ref = reference(t)
        return _numpy_heading_frame(p_ref[2] + G * frames.E3, yaw_ref[0])

    return {key: np.array(value) for key, value in log.items()}, R_ref


def test_figure_eight_is_tracked_after_the_transient(figure_eight_flight):
    """Measured: max |e_x| 1.5e-4 m after 5 s; R vs R_ref <= 0.066 deg and |w - w_ref| <= 4.1e-3 rad/s after 3 s."""
    log, _ = figure_eight_flight
    t = log["t"]
    assert np.linalg.norm(log["e_x"][0]) > 0.5  # there is a transient to recover from
    assert np.max(np.linalg.norm(log["e_x"][t >= 5.0], axis=1)) < 1e-3
    late = np.nonzero(t >= 3.0)[0]
    assert max(attitude_error_deg(log["R"][i], log["R_ref"][i]) for i in late) < 0.3
    assert np.max(np.linalg.norm(log["w_B"][late] - log["w_ref_B"][late], axis=1)) < 0.02
    assert np.max(np.abs(log["W_d"])) > 2.0  # an aggressive reference: the rates are not negligible
    assert not log["singular"].any()


def test_W_d_and_dW_d_are_the_rates_of_the_reference_attitude(figure_eight_flight):
    """Central differences of R_ref(t) at h = 1e-4 s, every 50 ms after the ramp.

    Measured: |W_d - W_fd| <= 1.4e-7 rad/s (|W| up to 2.6), |dW_d - dW_fd| <= 1.9e-6
    rad/s^2 (|dW| up to 6.4): the finite differences' own truncation error.  Mellinger's
    approximation w_z = dyaw z_W . z_B is off by 1.5 rad/s here, so the check can tell.
    """
    log, R_ref = figure_eight_flight
    h = 1e-4

    def W_fd(s):
        return pin.log3(R_ref(s - h).T @ R_ref(s + h)) / (2.0 * h)

    errors_W, errors_dW, mellinger = [], [], []
    for i in np.nonzero(log["t"] >= 2.2)[0][::50]:  # the phase ramp ends at 2 s (its snap jumps there)
        t = log["t"][i]
        np.testing.assert_allclose(log["R_ref"][i], R_ref(t), atol=1e-12)
        errors_W.append(np.max(np.abs(log["W_d"][i] - W_fd(t))))
        errors_dW.append(np.max(np.abs(log["dW_d"][i] - (W_fd(t + h) - W_fd(t - h)) / (2.0 * h))))
        dyaw = 0.6 * 2.0 * math.pi * 0.2 * math.cos(2.0 * math.pi * 0.2 * t)
        mellinger.append(abs(log["W_d"][i][2] - dyaw * log["R_ref"][i][2, 2]))
    assert max(errors_W) < 1e-5
    assert max(errors_dW) < 1e-4
    assert max(mellinger) > 0.1


def test_reference_attitude_matches_the_controller_and_includes_F_hat():
    eight = Lissajous(center=(0.0, 0.0, 1.0), half_length=2.0, half_width=1.0, period=5.0, ramp=1.0)
    p_ref, yaw_ref = eight.derivatives(3.1), np.array([0.5, 0.3, -0.2, 0.0, 0.0])
    F_hat = np.array([0.4, -0.2, -0.785])
    R, W, dW = reference_attitude(p_ref, yaw_ref, F_hat)
    np.testing.assert_allclose(R, _numpy_heading_frame(p_ref[2] + G * frames.E3 - F_hat, 0.5), atol=1e-14)
    controller = SE3Controller(M_B, J_B)
    controller.update(p_ref[0], p_ref[1], R, W, p_ref, yaw_ref, F_hat)  # on the reference: R_d = R_ref
    np.testing.assert_allclose(controller.R_d, R, atol=1e-14)
    np.testing.assert_allclose(controller.W_d, W, atol=1e-15)
    np.testing.assert_allclose(controller.dW_d, dW, atol=1e-15)
    np.testing.assert_allclose(controller.e_W, 0.0, atol=1e-14)


F_EXT_W = np.array([1.5, -1.0, -2.0])  # N, world
TAU_EXT_B = np.array([0.2, -0.15, 0.05])  # N m, body


@pytest.mark.parametrize("compensated", [True, False])
def test_constant_disturbance_exactly_compensated_leaves_no_steady_state_error(compensated):
    """Measured at 10 s: compensated |e_x| 1e-9 m, |e_R| 8e-11 (max after 8 s: 4.6e-8 m, 4.5e-9);
    uncompensated |e_x| = 0.128 m and e_R = tau_ext / k_R (0.019 rad)."""
    controller = SE3Controller(M_B, J_B)
    hats = dict(F_hat_W=F_EXT_W / M_B, T_hat_B=np.linalg.solve(J_B, TAU_EXT_B)) if compensated else {}
    R0 = pin.exp3(np.array([0.3, -0.2, 0.4]))
    _, v = _fly(controller, R0, (0.5, -0.4, 0.7), 10.0, _hover(yaw=0.3), F_EXT_W, TAU_EXT_B, **hats)
    e_x, e_R = np.linalg.norm(controller.e_x), np.linalg.norm(controller.e_R)
    assert np.max(np.abs(v)) < 1e-6  # at rest: this is the steady state
    if compensated:
        assert e_x < 1e-6 and e_R < 1e-6
        assert np.linalg.norm(controller.e_v) < 1e-6 and np.linalg.norm(controller.e_W) < 1e-6
    else:
        assert e_x > 0.05
        # at rest the moment balances the torque: k_R e_R = tau_ext
        np.testing.assert_allclose(controller.e_R, TAU_EXT_B / np.array(controller.gains.k_R), rtol=1e-4)
        assert e_R > 0.01
