"""Force and torque observers (eqs 3.7-3.10): convergence, the l1/l2 ceiling, eq 3.9
equivalence, discretization, parameters.

Plants are simulated here in the simplest way that is exact enough: a point mass for
the force observer, the rigid body's Euler equations for the torque observer, both by
forward Euler with the input held over the step.  Call order as documented in
aerialmanip.observers: plant step with the applied input, then ``update`` with the new
measurement and that input.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import aerialmanip
from aerialmanip.control import AngularVelocityController, AngularVelocityGains, ThrustController
from aerialmanip.errors import ConfigError
from aerialmanip.frames import GRAVITY, cross
from aerialmanip.observers import ForceObserver, ForceObserverGains, TorqueObserver, TorqueObserverGains

M_B = 2.5
J_B = np.diag([0.028, 0.053, 0.029])
J_INV = np.linalg.inv(J_B)
E3 = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def robot():
    return aerialmanip.load()


# -- plants --------------------------------------------------------------------------
def run_force_observer(F_of_t, gains=None, dt=1e-3, t_end=3.0, integrator="implicit", thrust=None, R_WB=None):
    """Point mass ``dv/dt = -g e3 + f/m R e3 + F(t)``; returns times, F_hat history, F history."""
    observer = ForceObserver(M_B, gains, integrator=integrator)
    R = np.eye(3) if R_WB is None else R_WB
    v = np.zeros(3)
    times, estimates, truth = [], [], []
    for k in range(int(round(t_end / dt))):
        t = k * dt
        f = M_B * GRAVITY * (1.0 + 0.2 * math.sin(3.0 * t)) if thrust is None else thrust
        v = v + dt * (-GRAVITY * E3 + (f / M_B) * R[:, 2] + F_of_t(t))
        _, F_hat = observer.update(v, f, R, dt)
        times.append(t + dt)
        estimates.append(F_hat)
        truth.append(F_of_t(t + dt))
    return np.array(times), np.array(estimates), np.array(truth)


def run_torque_loop(T_of_t, gains=None, dt=1e-3, t_end=1.0, integrator="implicit", K1=30.0, tau_max=None,
                    w_ref=(0.2, -0.1, 0.05)):
    """Rigid body ``dw/dt = J^-1 (tau - w x J w) + T(t)`` under eq 3.6 fed by the observer.

    tau_max clips the applied torque (a saturated actuator); the observer gets the
    applied torque.  Returns dict of arrays: t, T_hat, T, e (= w_hat - w), w.
    """
    observer = TorqueObserver(J_B, gains, integrator=integrator)
    controller = AngularVelocityController(J_B, AngularVelocityGains(K1))
    w_ref = np.asarray(w_ref, dtype=float)
    w = np.zeros(3)
    tau = np.zeros(3)
    log = {"t": [], "T_hat": [], "T": [], "e": [], "w": []}
    for k in range(int(round(t_end / dt))):
        t = k * dt
        w = w + dt * (J_INV @ (tau - cross(w, J_B @ w)) + T_of_t(t))
        w_hat, T_hat = observer.update(w, tau, dt)
        tau = controller.update(w, w_ref, T_hat_B=T_hat, w_hat_B=w_hat)
        if tau_max is not None:
            tau = np.minimum(np.maximum(tau, -tau_max), tau_max)
        log["t"].append(t + dt)
        log["T_hat"].append(T_hat)
        log["T"].append(T_of_t(t + dt))
        log["e"].append(w_hat - w)
        log["w"].append(w)
    return {key: np.array(value) for key, value in log.items()}


# -- force observer --------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["implicit", "explicit"])
def test_force_observer_converges_on_constant_force_with_defaults(integrator):
    F = np.array([0.3, -0.2, -0.785])  # the arm's weight is -0.785 m/s^2 along z (0.2 kg / 2.5 kg)
    t, F_hat, _ = run_force_observer(lambda t: F, dt=1e-3, t_end=2.0, integrator=integrator)
    # defaults: double pole at 5 rad/s; error (1 + 5t) e^{-5t} is 0.4 % at t = 1.5 s
    after = t >= 1.5
    assert np.max(np.abs(F_hat[after] - F)) < 0.01 * np.linalg.norm(F)
    assert np.max(np.abs(F_hat[-1] - F)) < 1e-3


def test_force_observer_converges_with_table_4_1_gains():
    F = np.array([0.0, 0.0, -0.785])
    t, F_hat, _ = run_force_observer(lambda t: F, ForceObserverGains.table_4_1(), dt=1e-3, t_end=8.0)
    # Table 4.1: wn = 1.41 rad/s, zeta = 0.71: envelope e^{-t}, 2 % of the step by ~5 s
    assert np.abs(F_hat[t >= 5.0] - F).max() < 0.02 * 0.785
    assert np.abs(F_hat[-1] - F).max() < 1e-3


def test_force_observer_tracks_a_slowly_varying_force_on_a_tilted_vehicle():
    R = aerialmanip.frames.rotation_from_quat_xyzw(np.array([0.1, -0.05, 0.2, 1.0]))
    amplitude = np.array([0.3, 0.2, 0.4])

    def F(t):
        return np.array([0.1, 0.0, -0.785]) + amplitude * np.sin(0.5 * t)

    t, F_hat, truth = run_force_observer(F, dt=1e-3, t_end=8.0, R_WB=R)
    # lag of K_F/(s^2 + K_ve s + K_F) at 0.5 rad/s: |1 - H| = 0.2, so error <= 0.2 * amplitude
    error = np.abs(F_hat - truth)[t >= 2.0]
    assert np.all(error.max(axis=0) < 0.22 * amplitude)


def test_force_observer_in_the_thesis_z_loop_removes_the_arm_weight_offset():
    """z-only thrust controller with F_hat from the observer: the hover offset F/Kp goes to 0."""
    F = np.array([0.0, 0.0, -0.785])

    def hover(use_observer: bool):
        observer = ForceObserver(M_B)
        controller = ThrustController(M_B)
        p, v, f, dt = np.array([0.0, 0.0, 2.9]), np.zeros(3), M_B * GRAVITY, 1e-3
        for _ in range(4000):
            v = v + dt * (-GRAVITY * E3 + (f / M_B) * E3 + F)
            p = p + dt * v
            _, F_hat = observer.update(v, f, np.eye(3), dt)
            f, _ = controller.update(p, v, np.eye(3), np.array([0.0, 0.0, 3.0]),
                                     F_hat_W=F_hat if use_observer else None)
        return p[2] - 3.0

    assert hover(False) == pytest.approx(F[2] / 100.0, rel=0.01)  # the offset F / Kp, -7.85 mm
    assert abs(hover(True)) < 1e-4


def test_force_observer_implicit_and_explicit_agree_at_small_steps():
    F = np.array([0.2, 0.1, -0.5])
    _, implicit, _ = run_force_observer(lambda t: F, dt=1e-4, t_end=1.0)
    _, explicit, _ = run_force_observer(lambda t: F, dt=1e-4, t_end=1.0, integrator="explicit")
    assert np.abs(implicit - explicit).max() < 2e-3


def test_force_observer_rates_are_eqs_3_7_and_3_8_in_enu():
    observer = ForceObserver(M_B, ForceObserverGains(K_ve=(1.0, 2.0, 3.0), K_F=(4.0, 5.0, 6.0)),
                             v_hat_W=[0.1, 0.2, 0.3], F_hat_W=[0.0, 0.1, -0.7])
    v, f, R = np.array([0.2, 0.0, 0.1]), 30.0, np.eye(3)
    dv, dF = observer.rates(v, f, R)
    error = v - observer.v_hat_W
    expected = -GRAVITY * E3 + (f / M_B) * E3 + observer.F_hat_W + np.array([1.0, 2.0, 3.0]) * error
    np.testing.assert_allclose(dv, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(dF, np.array([4.0, 5.0, 6.0]) * error, rtol=0, atol=1e-14)


# -- torque observer ---------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["implicit", "explicit"])
def test_torque_observer_converges_on_a_constant_torque_with_defaults(integrator):
    T = np.array([0.5, 5.0, -1.0])  # 5 rad/s^2 about y: the static arm with a payload
    log = run_torque_loop(lambda t: T, dt=1e-3, t_end=0.6, integrator=integrator)
    after = log["t"] >= 0.3
    # defaults: linear loop 50 rad/s, zeta 0.75 (decay 37.6 1/s), steady bias T/(1 + 0.0075)
    np.testing.assert_allclose(log["T_hat"][-1], T / (1.0 + 75 * 0.25 * 0.2 / 500), rtol=1e-4)
    assert np.all(np.abs(log["T_hat"][after] - T) <= 0.01 * np.abs(T))
    # the body follows the reference (the controller feeds back w_hat) up to the bias's
    # effect: w - w_ref = (T - T_hat)/K1 + (l2 eps / l1) T_hat, 1.7e-3 rad/s about y
    T_hat = log["T_hat"][-1]
    expected = (T - T_hat) / 30.0 + 0.25 * 0.2 / 500 * T_hat
    np.testing.assert_allclose(log["w"][-1] - [0.2, -0.1, 0.05], expected, atol=1e-5)


def test_torque_observer_tracks_a_slowly_varying_torque():
    amplitude = np.array([1.0, 2.0, 0.5])

    def T(t):
        return np.array([0.5, 5.0, -1.0]) + amplitude * np.sin(2.0 * t)

    log = run_torque_loop(T, dt=1e-3, t_end=4.0)
    error = np.abs(log["T_hat"] - log["T"])[log["t"] >= 1.0]
    # phase lag ~ w (K2 + l2) / wn^2 = 0.06 rad at 2 rad/s, plus the 0.75 % bias
    assert np.all(error.max(axis=0) < 0.09 * amplitude + 0.01 * 5.0)


def test_table_4_1_torque_observer_saturates_at_its_ceiling_l1_over_l2():
    gains = TorqueObserverGains.table_4_1()
    assert gains.ceiling == pytest.approx([0.25, 0.25, 0.25])
    T_y = 1.0  # above 0.25 rad/s^2
    log = run_torque_loop(lambda t: np.array([0.0, T_y, 0.0]), gains, dt=1e-5, t_end=0.03, K1=1000.0)
    T_hat_y = log["T_hat"][-1, 1]
    assert T_hat_y == pytest.approx(0.25, rel=2e-3)
    # above the ceiling the observer's velocity error settles at (l1/l2 - T) / K2
    assert log["e"][-1, 1] == pytest.approx((0.25 - T_y) / 1000.0, rel=1e-2)
    # below it the estimate is T / (1 + K2 l2 eps / l1) ... approximately (|e| ~ eps here)
    below = run_torque_loop(lambda t: np.array([0.0, 0.1, 0.0]), gains, dt=1e-5, t_end=0.03, K1=1000.0)
    assert below["T_hat"][-1, 1] == pytest.approx(0.1, rel=0.01)


def test_default_torque_observer_tracks_5_rad_s2_that_table_4_1_cannot():
    T = np.array([0.0, 5.0, 0.0])
    ours = run_torque_loop(lambda t: T, dt=1e-3, t_end=0.5)
    assert ours["T_hat"][-1, 1] == pytest.approx(5.0, rel=0.01)
    thesis = run_torque_loop(lambda t: T, TorqueObserverGains.table_4_1(), dt=1e-5, t_end=0.02, K1=1000.0)
    assert thesis["T_hat"][-1, 1] == pytest.approx(0.25, rel=0.01)


def test_default_ceiling_covers_this_arm_with_margin(robot):
    """Static arm + 100 g payload at q = (40, 30) deg is ~4.7 rad/s^2; the default ceiling is 2000."""
    q = robot.configuration(q_arm=np.deg2rad([40.0, 30.0]))
    _, T_arm = robot.disturbance_terms(q, robot.velocity(), np.zeros(robot.nv))
    assert 1.5 < T_arm[1] < 2.5  # the arm alone, rad/s^2
    ceiling = TorqueObserverGains.default().ceiling
    assert np.all(ceiling >= 100 * 5.0)


def test_literal_table_4_1_explicit_mode_runs_and_chatters_implicit_does_not():
    gains = TorqueObserverGains.table_4_1()
    T = lambda t: np.array([0.0, 0.01, 0.0])  # noqa: E731  small torque: near e = 0 the slope is l1/eps
    explicit = run_torque_loop(T, gains, dt=1e-5, t_end=0.02, integrator="explicit", K1=1000.0)
    implicit = run_torque_loop(T, gains, dt=1e-5, t_end=0.02, integrator="implicit", K1=1000.0)
    tail = slice(-500, None)
    jumps_explicit = np.abs(np.diff(explicit["T_hat"][tail, 1])).max()
    jumps_implicit = np.abs(np.diff(implicit["T_hat"][tail, 1])).max()
    l1_dt = 500.0 * 1e-5
    assert np.all(np.isfinite(explicit["T_hat"]))
    assert jumps_explicit > 0.2 * l1_dt  # chatter: jumps of the order of l1 dt per step
    assert jumps_implicit < 1e-6
    assert explicit["T_hat"][tail, 1].mean() == pytest.approx(0.01, rel=0.05)  # right on average
    assert implicit["T_hat"][-1, 1] == pytest.approx(0.01, rel=0.01)


def test_plant_model_form_equals_eq_3_9_under_the_thesis_controller():
    """With tau = eq 3.6 (from the same w_hat, T_hat, w), the plant-model observer IS eq 3.9.

    Both forward Euler, step by step, in the same closed loop; also the right-hand sides.
    """
    gains = TorqueObserverGains(K2=(900.0, 1000.0, 1100.0), l1=500.0, l2=2000.0, eps=1e-5)
    K1 = np.array([800.0, 1000.0, 1200.0])
    J = np.array([[0.028, 0.001, 0.0], [0.001, 0.053, 0.002], [0.0, 0.002, 0.029]])
    J_inv = np.linalg.inv(J)
    observer = TorqueObserver(J, gains, integrator="explicit")
    controller = AngularVelocityController(J, AngularVelocityGains(K1))
    K2, l1, l2, eps = (np.array(getattr(gains, name)) for name in ("K2", "l1", "l2", "eps"))
    w_hat_39, T_hat_39 = np.zeros(3), np.zeros(3)
    w, dt = np.array([0.3, -0.2, 0.1]), 1e-5
    observer.reset(w_B=w)
    for k in range(3000):
        t = k * dt
        w_d = np.array([0.05 * math.sin(math.pi * t), 0.05 * math.cos(math.pi * t), 0.0])
        dw_d = np.array([0.05 * math.pi * math.cos(math.pi * t), -0.05 * math.pi * math.sin(math.pi * t), 0.0])
        tau = controller.update(w, w_d, dw_ref_B=dw_d, T_hat_B=observer.T_hat_B, w_hat_B=observer.w_hat_B)
        if k == 1000:  # same right-hand sides at a state away from equilibrium
            dw_plant, dT_plant = observer.rates(w, tau)
            expected = -K1 * (w_hat_39 - w_d) + dw_d - K2 * (w_hat_39 - w)
            np.testing.assert_allclose(dw_plant, expected, rtol=1e-9, atol=1e-9)
        # eq 3.9 / 3.10 verbatim, forward Euler
        e = w_hat_39 - w
        w_hat_39, T_hat_39 = (w_hat_39 + dt * (-K1 * (w_hat_39 - w_d) + dw_d - K2 * e),
                              T_hat_39 + dt * (-l1 * e / (np.abs(e) + eps) - l2 * T_hat_39))
        # plant with an arm torque
        w = w + dt * (J_inv @ (tau - cross(w, J @ w)) + np.array([0.1, 0.2, -0.05]))
        observer.update(w, tau, dt)
        np.testing.assert_allclose(observer.w_hat_B, w_hat_39, rtol=0, atol=1e-12)
        np.testing.assert_allclose(observer.T_hat_B, T_hat_39, rtol=0, atol=1e-9)
    assert 0.15 < T_hat_39[1] < 0.2  # it did estimate T_y = 0.2 (near the ceiling 0.25, so a bit low)


def test_plant_model_form_stays_right_under_torque_saturation_and_eq_3_9_does_not():
    T = np.array([0.0, 3.0, 0.0])
    tau_max = 0.1  # N m: less than J_yy T_y = 0.159 N m, so the controller cannot cancel T
    log = run_torque_loop(lambda t: T, dt=1e-3, t_end=1.0, tau_max=tau_max)
    assert log["T_hat"][-1, 1] == pytest.approx(3.0, rel=0.01)  # the applied torque is in the model
    # eq 3.9 verbatim assumes tau is the unsaturated command: its estimate is wrong
    gains = TorqueObserverGains()
    K2, l1, l2, eps = (np.array(getattr(gains, n)) for n in ("K2", "l1", "l2", "eps"))
    controller = AngularVelocityController(J_B)
    K1 = np.array(controller.gains.K1)
    w, w_hat, T_hat, dt, w_ref = np.zeros(3), np.zeros(3), np.zeros(3), 1e-3, np.array([0.2, -0.1, 0.05])
    for _ in range(1000):
        tau = np.clip(controller.update(w, w_ref, T_hat_B=T_hat, w_hat_B=w_hat), -tau_max, tau_max)
        e = w_hat - w
        w_hat, T_hat = (w_hat + dt * (-K1 * (w_hat - w_ref) - K2 * e),
                        T_hat + dt * (-l1 * e / (np.abs(e) + eps) - l2 * T_hat))
        w = w + dt * (J_INV @ (tau - cross(w, J_B @ w)) + T)
    assert abs(T_hat[1] - 3.0) > 0.5


def test_update_with_zero_dt_is_a_no_op_and_reset_sets_the_state():
    observer = TorqueObserver(J_B, w_hat_B=[0.1, 0.2, 0.3], T_hat_B=[1.0, 2.0, 3.0])
    w_hat, T_hat = observer.update(np.array([0.1, 0.2, 0.3]), np.zeros(3), 0.0)
    np.testing.assert_allclose(w_hat, [0.1, 0.2, 0.3], atol=1e-15)
    np.testing.assert_allclose(T_hat, [1.0, 2.0, 3.0], atol=1e-15)
    observer.reset()
    assert np.all(observer.w_hat_B == 0.0) and np.all(observer.T_hat_B == 0.0)
    force = ForceObserver(M_B)
    force.reset(v_hat_W=[1.0, 0.0, 0.0], F_hat_W=[0.0, 0.0, -0.7])
    np.testing.assert_array_equal(force.F_hat_W, [0.0, 0.0, -0.7])
    v_hat, F_hat = force.update(np.array([1.0, 0.0, 0.0]), M_B * GRAVITY, np.eye(3), 0.0)
    np.testing.assert_allclose(v_hat, [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(F_hat, [0.0, 0.0, -0.7], atol=1e-15)


def test_observers_for_robot_use_the_body_without_the_arm(robot):
    assert ForceObserver.for_robot(robot).m_B == pytest.approx(2.5)
    np.testing.assert_allclose(TorqueObserver.for_robot(robot).J_B, J_B, atol=1e-12)


def test_update_accepts_lists():
    observer = TorqueObserver(J_B)
    observer.update([0.0, 0.1, 0.0], [0.0, 0.0, 0.0], 1e-3)
    force = ForceObserver(M_B)
    force.update([0.0, 0.0, 0.1], 24.5, np.eye(3).tolist(), 1e-3)
    assert np.all(np.isfinite(observer.T_hat_B)) and np.all(np.isfinite(force.F_hat_W))


# -- parameters ----------------------------------------------------------------------------
def test_gain_sets_hold_the_documented_values():
    assert ForceObserverGains.table_4_1() == ForceObserverGains(K_ve=(2.0, 2.0, 2.0), K_F=2.0)
    thesis = TorqueObserverGains.table_4_1()
    assert (thesis.K2, thesis.l1, thesis.l2, thesis.eps) == ((1000.0,) * 3, (500.0,) * 3, (2000.0,) * 3, (1e-6,) * 3)
    ours = TorqueObserverGains.default()
    assert ours == TorqueObserverGains()
    K2, l1, l2, eps = ours.K2[0], ours.l1[0], ours.l2[0], ours.eps[0]
    # usable at dt = 1e-3: every rate below 0.2 / dt
    wn = math.sqrt(K2 * l2 + l1 / eps)
    assert K2 <= 200 and wn <= 200
    assert 0.7 <= (K2 + l2) / (2 * wn) <= 0.8  # damping
    assert K2 * l2 * eps / l1 < 0.01  # bias below the ceiling
    force = ForceObserverGains.default()
    assert math.sqrt(force.K_F[0]) == pytest.approx(5.0) and force.K_ve[0] / (2 * math.sqrt(force.K_F[0])) == 1.0


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: ForceObserverGains(K_ve=-1.0), "K_ve"),
        (lambda: ForceObserverGains(K_F=float("nan")), "K_F"),
        (lambda: ForceObserverGains(K_F=(1.0, 2.0)), "K_F"),
        (lambda: TorqueObserverGains(eps=0.0), "eps"),
        (lambda: TorqueObserverGains(l2=float("inf")), "l2"),
        (lambda: TorqueObserverGains(K2="fast"), "K2"),
        (lambda: ForceObserver(-2.5), "m_B"),
        (lambda: TorqueObserver(np.eye(2)), "J_B"),
        (lambda: TorqueObserver(-np.eye(3)), "J_B"),
        (lambda: TorqueObserver(J_B, integrator="rk4"), "integrator"),
        (lambda: ForceObserver(M_B).update(np.zeros(3), 1.0, np.eye(3), -1e-3), "dt"),
    ],
)
def test_invalid_parameters_raise_one_line_config_errors(make, field):
    with pytest.raises(ConfigError) as error:
        make()
    message = str(error.value)
    assert field in message and "\n" not in message
